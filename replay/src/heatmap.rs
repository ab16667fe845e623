//! The stability map as an SVG heat map (feature `cli`, plotters).

use crate::linear;
use crate::tune::{Cell, Gain, Objective, Plant};

/// Drawing the map failed (plotters' reason).
#[derive(Debug, thiserror::Error)]
#[error("{reason}")]
pub struct PlotError {
    pub reason: String,
}

impl PlotError {
    fn from_plotters(e: impl std::fmt::Display) -> Self {
        Self {
            reason: e.to_string(),
        }
    }
}

/// The map as an SVG heat map: the objective (log colour scale) where stable, grey where not,
/// black on the cells at the stable region's edge, and the analytic boundary dashed.
pub fn heat_map(
    plant: &Plant,
    gx: Gain,
    gy: Gain,
    xs: &[f64],
    ys: &[f64],
    cells: &[Cell],
    obj: &Objective,
) -> Result<String, PlotError> {
    use plotters::prelude::*;
    let n = xs.len();
    let (x0, x1, y0, y1) = (xs[0], xs[n - 1], ys[0], ys[ys.len() - 1]);
    let (dx, dy) = ((x1 - x0) / (n - 1) as f64, (y1 - y0) / (ys.len() - 1) as f64);
    let finite: Vec<f64> = cells
        .iter()
        .filter(|c| c.objective.is_finite() && c.objective > 0.0)
        .map(|c| c.objective.log10())
        .collect();
    let (lo, hi) = finite
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    const LEVELS: usize = 32;
    let level = |c: &Cell| -> Option<usize> {
        if !c.stable || !c.objective.is_finite() || c.objective <= 0.0 {
            return None;
        }
        let u = if hi > lo {
            (c.objective.log10() - lo) / (hi - lo)
        } else {
            0.0
        };
        Some(((u * (LEVELS - 1) as f64).round() as usize).min(LEVELS - 1))
    };
    let colour = |l: usize| {
        // From dark blue (low, good) through green to yellow (high).
        let u = l as f64 / (LEVELS - 1) as f64;
        RGBColor(
            (40.0 + 215.0 * u) as u8,
            (40.0 + 180.0 * u.sqrt()) as u8,
            (140.0 * (1.0 - u)) as u8,
        )
    };
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, (900, 760)).into_drawing_area();
        root.fill(&WHITE).map_err(PlotError::from_plotters)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "{} (grey: unstable, black: edge of the stable region, red dashed: analytic boundary)",
                    obj.describe()
                ),
                ("sans-serif", 15),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x0 - dx / 2.0..x1 + dx / 2.0, y0 - dy / 2.0..y1 + dy / 2.0)
            .map_err(PlotError::from_plotters)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(format!("{} [{}]", gx.name(), gx.key()))
            .y_desc(format!("{} [{}]", gy.name(), gy.key()))
            .draw()
            .map_err(PlotError::from_plotters)?;
        let grey = RGBColor(200, 200, 200);
        for (j, &y) in ys.iter().enumerate() {
            let row = &cells[j * n..(j + 1) * n];
            let mut i = 0;
            while i < n {
                let l = level(&row[i]);
                let mut k = i + 1;
                while k < n && level(&row[k]) == l {
                    k += 1;
                }
                let fill = l.map_or(grey, colour);
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [
                            (xs[i] - dx / 2.0, y - dy / 2.0),
                            (xs[k - 1] + dx / 2.0, y + dy / 2.0),
                        ],
                        fill.filled(),
                    )))
                    .map_err(PlotError::from_plotters)?;
                i = k;
            }
        }
        // The edge: stable cells with an unstable neighbour.
        let edge: Vec<(f64, f64)> = (0..cells.len())
            .filter(|&k| {
                let (i, j) = (k % n, k / n);
                cells[k].stable
                    && [
                        (i.wrapping_sub(1), j),
                        (i + 1, j),
                        (i, j.wrapping_sub(1)),
                        (i, j + 1),
                    ]
                    .iter()
                    .any(|&(a, b)| a < n && b < ys.len() && !cells[b * n + a].stable)
            })
            .map(|k| (cells[k].x, cells[k].y))
            .collect();
        chart
            .draw_series(edge.iter().map(|&(x, y)| {
                Rectangle::new(
                    [(x - dx / 2.0, y - dy / 2.0), (x + dx / 2.0, y + dy / 2.0)],
                    BLACK.filled(),
                )
            }))
            .map_err(PlotError::from_plotters)?;
        // The analytic boundary where one exists in closed form.
        let line: Option<Vec<(f64, f64)>> = match (plant, gx, gy) {
            // MODEL.md 2.7's rule (exact for the ideal vertical, a guide with the pendulum).
            (Plant::Tandem(p), Gain::Kc, Gain::Kk) | (Plant::Tandem(p), Gain::Kk, Gain::Kc) => {
                let (_, rhs) = linear::tandem_stability_rule(p);
                let sum = 2.0 * p.h_n_m_s * rhs;
                Some(vec![(sum - y0, y0), (sum - y1, y1)])
            }
            (Plant::Force(p), Gain::Kp, Gain::Kd) => Some(
                ys.iter()
                    .map(|&kd| {
                        let mut q = p.clone();
                        q.k_d_n_m_s_per_rad = kd;
                        (linear::force_kp_max(&q).0, kd)
                    })
                    .collect(),
            ),
            _ => None,
        };
        if let Some(line) = line {
            chart
                .draw_series(DashedLineSeries::new(line, 8, 5, RED.stroke_width(2)))
                .map_err(PlotError::from_plotters)?;
        }
        root.present().map_err(PlotError::from_plotters)?;
    }
    Ok(s)
}
