//! Drawing a platform run's H1 matrix ([`super::matrix`]): a table of the band means (|H| and
//! partial coherence of each path, the multiple coherence of each output), over it the
//! direct paths' |H| in colour and the cross terms' in grey, or (expanded) one chart per path.

use ratatui::buffer::Buffer;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Block, Borders, Chart, Dataset, GraphType, Paragraph, Widget, Wrap};
use vocab::field::{PLATFORM_INPUTS, PLATFORM_OUTPUTS};

use super::app::{Dashboard, Panel};
use super::matrix::MatrixView;
use super::view::{MEASURED, RESPONSE, SIMULATED, block, log_axis, num, within, y_range};

/// Each output row's colour (its direct path).
const ROW: [Color; 3] = [MEASURED, RESPONSE, SIMULATED];
const CROSS: Color = Color::DarkGray;

/// `base_pitch_rad` → `pitch`.
fn label(name: &str) -> &str {
    let s = name
        .strip_prefix("base_")
        .or_else(|| name.strip_prefix("bed_"))
        .unwrap_or(name);
    s.strip_suffix("_rad")
        .or_else(|| s.strip_suffix("_m"))
        .unwrap_or(s)
}

/// `|H|` of a path: its output's and input's SI units.
fn unit(o: usize, i: usize) -> String {
    let u = |n: &str| if n.ends_with("_m") { "m" } else { "rad" };
    format!("{}/{}", u(PLATFORM_OUTPUTS[o]), u(PLATFORM_INPUTS[i]))
}

impl Dashboard {
    pub(super) fn matrix_panel(&self, area: Rect, buf: &mut Buffer) {
        let Some(m) = &self.matrix else { return };
        let (lo, hi) = self.settings.band_hz;
        let title = match &m.view {
            Some(v) => {
                let mut t = format!(
                    " H1 matrix  {}–{} Hz  {:.0} averages",
                    num(lo),
                    num(hi),
                    v.averages
                );
                if v.flagged > 0 {
                    t.push_str(&format!(
                        "  {} of {} bins ill-conditioned",
                        v.flagged, v.band_bins
                    ));
                }
                t + " "
            }
            None => format!(" {} ", Panel::Matrix.title()),
        };
        let b = block(self, Panel::Matrix, Line::from(title));
        let inner = b.inner(area);
        b.render(area, buf);
        let Some(v) = &m.view else {
            Paragraph::new(m.note.as_str())
                .wrap(Wrap { trim: true })
                .render(inner, buf);
            return;
        };
        let table_h = v.outputs.len() as u16 + 2;
        if inner.height < table_h + 5 {
            self.matrix_table(v, inner, buf);
            return;
        }
        let [charts, table] =
            Layout::vertical([Constraint::Min(4), Constraint::Length(table_h)]).areas(inner);
        if self.expanded && self.focus == Panel::Matrix {
            self.matrix_grid(v, charts, buf);
        } else {
            self.matrix_chart(v, charts, buf);
        }
        self.matrix_table(v, table, buf);
    }

    fn x_range(&self, v: &MatrixView) -> (f64, f64) {
        if self.all_frequencies {
            v.f_range
        } else {
            v.band_range
        }
    }

    /// The band means: rows the outputs, columns the inputs, then the multiple coherence.
    fn matrix_table(&self, v: &MatrixView, area: Rect, buf: &mut Buffer) {
        const CELL: usize = 17;
        let mut head = vec![Span::raw(format!("{:<7}", "out\\in"))];
        head.extend(
            PLATFORM_INPUTS
                .iter()
                .map(|n| Span::raw(format!("{:>CELL$}", label(n)))),
        );
        head.push(Span::raw("  γ²y:x"));
        let mut lines = vec![Line::from(head)];
        for (r, &o) in v.outputs.iter().enumerate() {
            let mut row = vec![Span::styled(
                format!("{:<7}", label(PLATFORM_OUTPUTS[o])),
                Style::default().fg(ROW[o]),
            )];
            for (i, p) in v.band[r].iter().enumerate() {
                let text = format!("{:>10} ({:.2})", num(p.abs), p.partial);
                let style = if MatrixView::direct(o, i) {
                    Style::default().fg(ROW[o]).add_modifier(Modifier::BOLD)
                } else {
                    Style::default()
                };
                row.push(Span::styled(format!("{text:>CELL$}"), style));
            }
            row.push(Span::raw(format!("  {:.2}", v.band_multiple[r])));
            lines.push(Line::from(row));
        }
        let kappa = if v.max_condition.is_finite() {
            format!("κ ≤ {}", num(v.max_condition))
        } else {
            "κ ∞".into()
        };
        lines.push(Line::from(Span::styled(
            format!("band mean |H| SI (partial γ²); direct paths bold; {kappa}"),
            Style::default().fg(Color::DarkGray),
        )));
        Paragraph::new(lines).render(area, buf);
    }

    /// Every path's |H| on one chart: the direct ones in their row's colour, the cross terms grey.
    fn matrix_chart(&self, v: &MatrixView, area: Rect, buf: &mut Buffer) {
        let x = self.x_range(v);
        let mut sets = Vec::new();
        let mut cross_named = false;
        for (r, &o) in v.outputs.iter().enumerate() {
            for (i, c) in v.curves[r].iter().enumerate() {
                let data = within(c, x);
                let direct = MatrixView::direct(o, i);
                let mut d = Dataset::default()
                    .marker(Marker::Braille)
                    .graph_type(GraphType::Line)
                    .style(Style::default().fg(if direct { ROW[o] } else { CROSS }))
                    .data(data);
                if direct {
                    d = d.name(format!("{0}→{0}", label(PLATFORM_OUTPUTS[o])));
                } else if !cross_named {
                    d = d.name("cross");
                    cross_named = true;
                }
                sets.push(d);
            }
        }
        let (lo, hi) = y_range(
            v.curves
                .iter()
                .flat_map(|c| c.iter())
                .flat_map(|c| within(c, x).iter()),
        );
        Chart::new(sets)
            .x_axis(log_axis(x, "Hz"))
            .y_axis(log_axis((lo, hi), "|H|"))
            .render(area, buf);
    }

    /// One chart per path, rows the outputs, columns the inputs.
    fn matrix_grid(&self, v: &MatrixView, area: Rect, buf: &mut Buffer) {
        let x = self.x_range(v);
        let n = v.outputs.len().max(1) as u32;
        let rows = Layout::vertical((0..n).map(|_| Constraint::Ratio(1, n))).split(area);
        for (r, &o) in v.outputs.iter().enumerate() {
            let cells = Layout::horizontal([Constraint::Ratio(1, 3); 3]).split(rows[r]);
            for i in 0..3 {
                let direct = MatrixView::direct(o, i);
                let color = if direct { ROW[o] } else { Color::Gray };
                let title = format!(
                    " {}←{} {} {} ",
                    label(PLATFORM_OUTPUTS[o]),
                    label(PLATFORM_INPUTS[i]),
                    num(v.band[r][i].abs),
                    unit(o, i)
                );
                let data = within(&v.curves[r][i], x);
                let (lo, hi) = y_range(data.iter());
                Chart::new(vec![
                    Dataset::default()
                        .marker(Marker::Braille)
                        .graph_type(GraphType::Line)
                        .style(Style::default().fg(color))
                        .data(data),
                ])
                .block(
                    Block::default()
                        .borders(Borders::TOP)
                        .title(Span::styled(title, Style::default().fg(color))),
                )
                .x_axis(Axis::default().bounds([x.0, x.1]))
                .y_axis(log_axis((lo, hi), ""))
                .render(cells[i], buf);
            }
        }
    }
}
