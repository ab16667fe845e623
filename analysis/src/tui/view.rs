//! Drawing the dashboard from borrowed state. Nothing here computes spectra: the traces are
//! cut to a min/max envelope of a few points per column, the spectra were made drawable when
//! their samples arrived.

use ratatui::buffer::Buffer;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style, Stylize};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Block, Borders, Chart, Clear, Dataset, GraphType, Paragraph, Widget, Wrap};

use super::app::{Dashboard, Panel, Stream};

pub(super) const MEASURED: Color = Color::Cyan;
pub(super) const SIMULATED: Color = Color::Yellow;
pub(super) const RESPONSE: Color = Color::Magenta;
const WARN: Color = Color::Red;
/// The second run of `analyze tui --compare`.
const COMPARED: Color = Color::LightBlue;

/// Below this the dashboard shows one line of text instead of panels.
const MIN_W: u16 = 40;
const MIN_H: u16 = 10;

/// Display scale and unit: angles in degrees, pressures in kPa, the rest in SI.
pub(crate) fn display_unit(unit: &str) -> (f64, &str) {
    match unit {
        "rad" => (180.0 / std::f64::consts::PI, "deg"),
        "rad/s" => (180.0 / std::f64::consts::PI, "deg/s"),
        "Pa" => (1e-3, "kPa"),
        u => (1.0, u),
    }
}

fn short(name: &str) -> &str {
    for suffix in ["_rad", "_pa", "_n_m", "_rad_s", "_s"] {
        if let Some(s) = name.strip_suffix(suffix) {
            return s;
        }
    }
    name
}

/// Three significant digits, compact.
pub(super) fn num(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    if (1e-3..1e4).contains(&a) {
        let digits = (2 - a.log10().floor() as i32).clamp(0, 6) as usize;
        format!("{v:.digits$}")
    } else {
        format!("{v:.2e}")
    }
}

/// log10 axis label: the power of ten as a plain number where short.
fn pow10(e: f64) -> String {
    let v = 10f64.powf(e);
    if (0.01..100_000.0).contains(&v) {
        num(v)
    } else {
        format!("1e{:.0}", e.round())
    }
}

pub(super) fn block<'a>(d: &Dashboard, panel: Panel, title: Line<'a>) -> Block<'a> {
    let focused = d.focus == panel;
    let b = Block::default().borders(Borders::ALL).title(title);
    if focused {
        b.border_style(Style::default().fg(Color::White).add_modifier(Modifier::BOLD))
    } else {
        b.border_style(Style::default().fg(Color::DarkGray))
    }
}

/// Draws `panel`'s block with its title over `area` and returns the area inside it.
fn titled_panel(d: &Dashboard, panel: Panel, area: Rect, buf: &mut Buffer) -> Rect {
    let b = block(d, panel, Line::from(format!(" {} ", panel.title())));
    let inner = b.inner(area);
    b.render(area, buf);
    inner
}

impl Widget for &Dashboard {
    fn render(self, area: Rect, buf: &mut Buffer) {
        if area.width < MIN_W || area.height < MIN_H {
            let text = format!(
                "{}: terminal too small ({}x{}, needs {MIN_W}x{MIN_H}); q quits",
                self.settings.title, area.width, area.height
            );
            Paragraph::new(text).wrap(Wrap { trim: true }).render(area, buf);
            return;
        }
        let [top, main, status] =
            Layout::vertical([Constraint::Length(1), Constraint::Min(1), Constraint::Length(1)]).areas(area);
        self.title_line(top, buf);
        self.status_line(status, buf);
        if self.expanded {
            self.panel(self.focus, main, buf);
        } else {
            let [left, right] =
                Layout::horizontal([Constraint::Percentage(58), Constraint::Percentage(42)]).areas(main);
            self.panel(Panel::Traces, left, buf);
            let health_h = 14.min(right.height / 3).max(3);
            let [psd, frf, health] = Layout::vertical([
                Constraint::Ratio(1, 2),
                Constraint::Ratio(1, 2),
                Constraint::Length(health_h),
            ])
            .areas(right);
            self.panel(Panel::Psd, psd, buf);
            // A platform run: its H1 matrix, the one path in detail while that is focused.
            let middle = if self.matrix.is_some() && self.focus != Panel::Frf {
                Panel::Matrix
            } else {
                Panel::Frf
            };
            self.panel(middle, frf, buf);
            self.panel(Panel::Health, health, buf);
        }
        if let Some(cursor) = self.chooser {
            self.chooser(cursor, main, buf);
        }
        if self.help {
            help(main, buf);
        }
    }
}

impl Dashboard {
    fn panel(&self, p: Panel, area: Rect, buf: &mut Buffer) {
        match p {
            Panel::Traces => self.traces(area, buf),
            Panel::Psd => self.psd(area, buf),
            Panel::Matrix => self.matrix_panel(area, buf),
            Panel::Frf => self.frf(area, buf),
            Panel::Health => self.health_panel(area, buf),
        }
    }

    fn title_line(&self, area: Rect, buf: &mut Buffer) {
        let state = if self.paused {
            Span::styled(" PAUSED ", Style::default().fg(Color::Black).bg(Color::Yellow))
        } else if let Some(why) = &self.ended {
            Span::styled(
                format!(" ENDED: {why} "),
                Style::default().fg(Color::Black).bg(Color::Gray),
            )
        } else if let Some(p) = &self.settings.playback {
            Span::styled(
                format!(" PLAYBACK ×{} ", p.rate),
                Style::default().fg(Color::Black).bg(Color::Cyan),
            )
        } else {
            Span::styled(" LIVE ", Style::default().fg(Color::Black).bg(Color::Green))
        };
        let mut spans = vec![
            Span::styled(format!(" {} ", self.settings.title), Style::default().bold()),
            state,
            Span::raw(format!("  window {} s", num(self.window_s))),
        ];
        match (self.view_end(), &self.settings.playback) {
            (Some(t), Some(p)) => spans.push(Span::raw(format!("  t = {t:.2} s of {:.2} s", p.duration_s))),
            (Some(t), None) => spans.push(Span::raw(format!("  t = {t:.2} s"))),
            (None, _) => {}
        }
        if !self.simulated.channels.is_empty() {
            spans.push(Span::styled("  measured", Style::default().fg(MEASURED)));
            spans.push(Span::raw(" vs "));
            spans.push(Span::styled("simulated", Style::default().fg(SIMULATED)));
        }
        if let Some(n) = self.live_numbers() {
            spans.push(Span::styled(
                format!(
                    "  model fit {:.1} % · FRF error {:.3} ({} avg)",
                    n.fit_percent, n.frf_error, n.averages
                ),
                Style::default().fg(SIMULATED),
            ));
        } else if let Some(why) = self.live_stopped() {
            spans.push(Span::styled(format!("  {why}"), Style::default().fg(WARN)));
        }
        let warnings: Vec<String> = self.warnings().into_iter().map(|w| w.text).collect();
        if let Some(h) = &self.health
            && !h.limits.is_empty()
        {
            let alarm = h.limits.iter().any(|l| l.starts_with("ALARM"));
            spans.push(Span::raw("  "));
            spans.push(Span::styled(
                format!(" {} ", h.limits.join(" · ")),
                if alarm {
                    Style::default().fg(Color::White).bg(WARN).bold()
                } else {
                    Style::default().fg(Color::Black).bg(Color::Yellow).bold()
                },
            ));
        }
        // The latest event passed in the last 3 s, a marker before anything else.
        let recent = self.recent_events(3.0);
        let shown = recent
            .iter()
            .find(|(_, e)| e.kind == datasets::EventKind::Marker)
            .or(recent.first());
        if let Some((t, e)) = shown {
            spans.push(Span::raw("  "));
            spans.push(Span::styled(
                format!(" {t:.2} s {}: {} ", e.kind, e.text),
                Style::default().fg(Color::Black).bg(Color::Magenta),
            ));
        }
        if !warnings.is_empty() {
            spans.push(Span::raw("  "));
            spans.push(Span::styled(
                format!(" {} ", warnings.join(" · ")),
                Style::default().fg(Color::White).bg(WARN).bold(),
            ));
        }
        Line::from(spans).render(area, buf);
    }

    fn status_line(&self, area: Rect, buf: &mut Buffer) {
        if let Some(note) = &self.note {
            let line = Line::from(vec![
                Span::styled(
                    " marker note: ",
                    Style::default().fg(Color::Black).bg(Color::Magenta),
                ),
                Span::raw(format!(" {note}▏")),
                Span::styled(
                    "  enter records, esc cancels",
                    Style::default().fg(Color::DarkGray),
                ),
            ]);
            line.render(area, buf);
            return;
        }
        let keys = "q quit  ? help  space pause  +/- zoom  ←/→ pan  tab panel  e expand  c channels  m mark";
        let mut spans = vec![Span::styled(keys, Style::default().fg(Color::DarkGray))];
        let mut msg = self.status.clone();
        if self.display_drops > 0 {
            if !msg.is_empty() {
                msg.push_str("  ");
            }
            msg.push_str(&format!("display skipped {} batches", self.display_drops));
        }
        if self.bad_samples > 0 {
            msg.push_str(&format!(
                "  {} non-finite samples left out of the spectra",
                self.bad_samples
            ));
        }
        if !msg.is_empty() {
            spans.push(Span::raw("  "));
            spans.push(Span::styled(msg, Style::default().fg(Color::Yellow)));
        }
        Line::from(spans).render(area, buf);
    }

    fn traces(&self, area: Rect, buf: &mut Buffer) {
        let m = &self.measured;
        let inner = titled_panel(self, Panel::Traces, area, buf);
        if m.channels.is_empty() || m.t.is_empty() {
            Paragraph::new("waiting for samples…").render(inner, buf);
            return;
        }
        let Some(t1) = self.view_end() else { return };
        let t0 = t1 - self.window_s;
        // At least 4 rows per trace: show as many of the chosen as fit.
        let fit = (inner.height / 4).max(1) as usize;
        let shown: Vec<usize> = self.chosen.iter().copied().take(fit).collect();
        if shown.is_empty() {
            return;
        }
        let rows = Layout::vertical(vec![Constraint::Ratio(1, shown.len() as u32); shown.len()]).split(inner);
        for (k, (&ch, &r)) in shown.iter().zip(rows.iter()).enumerate() {
            let last = k + 1 == shown.len();
            self.trace(ch, t0, t1, r, last, buf);
        }
    }

    fn trace(&self, ch: usize, t0: f64, t1: f64, area: Rect, x_labels: bool, buf: &mut Buffer) {
        let m = &self.measured;
        let info = &m.channels[ch];
        let (scale, unit) = display_unit(&info.unit);
        let cols = usize::from(area.width.saturating_sub(10)).max(1);
        let meas = envelope(m, ch, t0, t1, cols, scale);
        let sim_ch = self.simulated.index(&info.name);
        let sim = sim_ch
            .map(|i| envelope(&self.simulated, i, t0, t1, cols, scale))
            .unwrap_or_default();
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for &(_, v) in meas.iter().chain(&sim) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if !lo.is_finite() {
            (lo, hi) = (-1.0, 1.0);
        }
        let pad = ((hi - lo) * 0.05).max(hi.abs().max(lo.abs()) * 1e-6).max(1e-12);
        let (lo, hi) = (lo - pad, hi + pad);
        let last = m.cols[ch].back().map_or(f64::NAN, |v| v * scale);
        let mut title = vec![
            Span::styled(
                short(&info.name).to_string(),
                Style::default().fg(MEASURED).bold(),
            ),
            Span::raw(format!(" [{unit}] {}", num(last))),
        ];
        if let Some(i) = sim_ch
            && let Some(v) = self.simulated.cols[i].back()
        {
            title.push(Span::styled(
                format!("  sim {}", num(v * scale)),
                Style::default().fg(SIMULATED),
            ));
        }
        let mut sets = vec![
            Dataset::default()
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::default().fg(MEASURED))
                .data(&meas),
        ];
        if !sim.is_empty() {
            sets.push(
                Dataset::default()
                    .marker(Marker::Braille)
                    .graph_type(GraphType::Line)
                    .style(Style::default().fg(SIMULATED))
                    .data(&sim),
            );
        }
        let x = Axis::default().bounds([t0, t1]);
        let x = if x_labels && area.height >= 4 {
            x.labels([format!("{t0:.1} s"), format!("{t1:.1} s")])
        } else {
            x
        };
        Chart::new(sets)
            .block(Block::default().title(Line::from(title)))
            .x_axis(x)
            .y_axis(Axis::default().bounds([lo, hi]).labels([num(lo), num(hi)]))
            .render(area, buf);
    }

    fn psd(&self, area: Rect, buf: &mut Buffer) {
        let m = &self.measured;
        let exc = m.index(&self.settings.excitation);
        let unit = |i: Option<usize>| i.map_or("", |i| m.channels[i].unit.as_str());
        let title = match &self.spectra {
            Some(s) => match self.settings.average {
                crate::spectral::Average::Exponential { tau_s } => format!(
                    " PSD  exp τ {} s, {} eq. averages  Δf {} Hz ",
                    num(tau_s),
                    s.averages,
                    num(s.resolution_hz)
                ),
                _ => format!(" PSD  {} averages  Δf {} Hz ", s.averages, num(s.resolution_hz)),
            },
            None => " PSD ".to_string(),
        };
        let b = block(self, Panel::Psd, Line::from(title));
        let Some(s) = &self.spectra else {
            let inner = b.inner(area);
            b.render(area, buf);
            Paragraph::new(self.spectra_wait())
                .wrap(Wrap { trim: true })
                .render(inner, buf);
            return;
        };
        let (lo, hi) = y_range(s.pxx.iter().chain(&s.pyy));
        let sets = vec![
            Dataset::default()
                .name(format!(
                    "{} [{}²/Hz]",
                    short(&self.settings.excitation),
                    unit(exc)
                ))
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::default().fg(MEASURED))
                .data(&s.pxx),
            Dataset::default()
                .name(short(&self.settings.response).to_string())
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::default().fg(RESPONSE))
                .data(&s.pyy),
        ];
        Chart::new(sets)
            .block(b)
            .x_axis(log_axis(s.f_range, "Hz"))
            .y_axis(log_axis((lo, hi), ""))
            .legend_position(Some(ratatui::widgets::LegendPosition::TopRight))
            .render(area, buf);
    }

    fn spectra_wait(&self) -> String {
        let m = &self.measured;
        if m.channels.is_empty() {
            return "waiting for the channels…".into();
        }
        for name in [&self.settings.excitation, &self.settings.response] {
            if m.index(name).is_none() {
                return format!("no channel {name}: no spectra");
            }
        }
        "collecting the first segment…".into()
    }

    fn frf(&self, area: Rect, buf: &mut Buffer) {
        let title = match &self.spectra {
            Some(s) => {
                let (lo, hi) = self.settings.band_hz;
                let mut t = format!(
                    " |H1| {}→{}  {}–{} Hz: |H1| {}  γ² {:.2}",
                    short(&self.settings.excitation),
                    short(&self.settings.response),
                    num(lo),
                    num(hi),
                    num(s.band_h1),
                    s.band_coherence
                );
                if let Some(sim) = &self.sim_spectra {
                    t.push_str(&format!("  sim {}", num(sim.band_h1)));
                }
                if let Some((kept, of)) = s.kept {
                    t.push_str(&format!("  kept {kept} of {of}"));
                }
                if let Some(c) = &self.compared {
                    // Both run ids, each one's band values (the channel names give way).
                    t = format!(
                        " |H1| {} vs {}  {}–{} Hz: {} {}  γ² {:.2}  {} {}  γ² {:.2}",
                        c.reference,
                        c.label,
                        num(lo),
                        num(hi),
                        c.reference,
                        num(s.band_h1),
                        s.band_coherence,
                        c.label,
                        num(c.view.band_h1),
                        c.view.band_coherence
                    );
                }
                t.push(' ');
                t
            }
            None => format!(" {} ", Panel::Frf.title()),
        };
        let mut b = block(self, Panel::Frf, Line::from(title));
        if self.coherence_low() {
            b = b.title_bottom(Line::from(Span::styled(
                " coherence too low ",
                Style::default().fg(Color::White).bg(WARN),
            )));
        }
        let inner = b.inner(area);
        b.render(area, buf);
        let Some(s) = &self.spectra else {
            Paragraph::new(self.spectra_wait())
                .wrap(Wrap { trim: true })
                .render(inner, buf);
            return;
        };
        let [top, middle, bottom] = Layout::vertical([
            Constraint::Percentage(50),
            Constraint::Percentage(22),
            Constraint::Percentage(28),
        ])
        .areas(inner);
        // The excited band by default (`f`: every bin), and only what falls in it.
        let x = if self.all_frequencies {
            s.f_range
        } else {
            s.band_range
        };
        // The model's |H1| from its own estimate (measured excitation, simulated response).
        let h1_sim = within(self.sim_spectra.as_ref().map_or(&[], |v| &v.h1), x);
        let h1_cmp = within(self.compared.as_ref().map_or(&[], |c| &c.view.h1), x);
        let coherent: Vec<&[(f64, f64)]> = s.h1_coherent.iter().map(|r| within(r, x)).collect();
        let grey = within(&s.h1_incoherent, x);
        let (lo, hi) = y_range(
            coherent
                .iter()
                .flat_map(|r| r.iter())
                .chain(grey)
                .chain(h1_sim)
                .chain(h1_cmp),
        );
        let line = |name: &'static str, data, color| {
            Dataset::default()
                .name(name)
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::default().fg(color))
                .data(data)
        };
        // Bins below the coherence limit in grey points, the coherent ones in runs of lines:
        // what is drawn bright is what was measured.
        let mut sets = vec![
            Dataset::default()
                .name(format!("γ² < {}", self.settings.min_coherence))
                .marker(Marker::Braille)
                .graph_type(GraphType::Scatter)
                .style(Style::default().fg(Color::DarkGray))
                .data(grey),
        ];
        let kind = if s.coherent_as_points {
            GraphType::Scatter
        } else {
            GraphType::Line
        };
        for (k, run) in coherent.iter().enumerate().filter(|(_, r)| !r.is_empty()) {
            let mut d = Dataset::default()
                .marker(Marker::Braille)
                .graph_type(kind)
                .style(Style::default().fg(MEASURED))
                .data(run);
            if k == 0 {
                d = d.name("measured");
            }
            sets.push(d);
        }
        if !h1_sim.is_empty() {
            sets.push(line("simulated", h1_sim, SIMULATED));
        }
        if let Some(c) = &self.compared {
            sets.push(
                Dataset::default()
                    .name(c.label.as_str())
                    .marker(Marker::Braille)
                    .graph_type(GraphType::Line)
                    .style(Style::default().fg(COMPARED))
                    .data(h1_cmp),
            );
        }
        Chart::new(sets)
            .x_axis(Axis::default().bounds([x.0, x.1]))
            .y_axis(log_axis((lo, hi), ""))
            .render(top, buf);
        // Wrapped phase of the coherent bins: points, since a wrap is a jump, not a line.
        Chart::new(vec![
            Dataset::default()
                .name("∠H1")
                .marker(Marker::Braille)
                .graph_type(GraphType::Scatter)
                .style(Style::default().fg(MEASURED))
                .data(within(&s.phase_deg, x)),
        ])
        .x_axis(Axis::default().bounds([x.0, x.1]))
        .y_axis(
            Axis::default()
                .bounds([-180.0, 180.0])
                .labels(["-180°", "0", "180°"]),
        )
        .render(middle, buf);
        let mut coh = vec![line("γ²", within(&s.coherence, x), Color::Green)];
        if let Some(c) = &self.compared {
            coh.push(
                Dataset::default()
                    .name(format!("γ² {}", c.label))
                    .marker(Marker::Braille)
                    .graph_type(GraphType::Line)
                    .style(Style::default().fg(COMPARED))
                    .data(within(&c.view.coherence, x)),
            );
        }
        Chart::new(coh)
            .x_axis(log_axis(x, "Hz"))
            .y_axis(Axis::default().bounds([0.0, 1.0]).labels(["0", "γ² 1"]))
            .render(bottom, buf);
    }

    fn health_panel(&self, area: Rect, buf: &mut Buffer) {
        let inner = titled_panel(self, Panel::Health, area, buf);
        let warn = Style::default().fg(Color::White).bg(WARN).bold();
        let ok = Style::default();
        let flag = |bad: bool| if bad { warn } else { ok };
        let row = |k: &str, v: String, s: Style| {
            Line::from(vec![
                Span::styled(format!("{k:<11}"), Style::default().fg(Color::DarkGray)),
                Span::styled(v, s),
            ])
        };
        // The sensors, under the counters: the expired calibrations first.
        let mut sensors = Vec::new();
        if let Some((v, warnings)) = &self.sensors {
            sensors.extend(warnings.iter().map(|w| Line::from(Span::styled(w.clone(), warn))));
            let expired = self.expired_sensors();
            sensors.extend(v.sensors.iter().map(|(field, s)| {
                let bad = expired.contains(&field.as_str());
                row(
                    "sensor",
                    format!("{field}: {}", crate::sensors::describe(s)),
                    flag(bad),
                )
            }));
        }
        let Some(h) = &self.health else {
            let m = &self.measured;
            let text = if m.frames > 0 {
                format!("{} frames (no acquisition health: a recording)", m.frames)
            } else {
                "no data yet".into()
            };
            let mut lines = vec![Line::from(text)];
            lines.extend(sensors);
            Paragraph::new(lines).render(inner, buf);
            return;
        };
        let mut lines = vec![
            row(
                "elapsed",
                format!("{:.1} s   frames {}", h.elapsed_s, h.frames),
                ok,
            ),
            row(
                "rate",
                if h.drift_ppm.is_finite() {
                    format!(
                        "{:.3} Hz (device)   drift {:+.1} ppm",
                        h.fs_device_hz, h.drift_ppm
                    )
                } else {
                    format!("{:.3} Hz (device)", h.fs_device_hz)
                },
                ok,
            ),
            row(
                "jitter",
                format!(
                    "rms {:.1} µs   max {:.1} µs",
                    h.jitter_rms_s * 1e6,
                    h.jitter_max_s * 1e6
                ),
                ok,
            ),
            row(
                "gaps",
                format!("{}   missing {}", h.gaps, h.frames_missing),
                flag(self.gap_just_now()),
            ),
            row(
                "crc",
                format!(
                    "{} failures   framing {}   resyncs {}",
                    h.crc_failures, h.framing_errors, h.resyncs
                ),
                flag(self.crc_just_now()),
            ),
            row("drops", format!("{}", h.drops), flag(h.drops > 0)),
            row(
                "overload",
                if h.overloads.is_empty() && h.stuck_runs.is_empty() {
                    "none".to_string()
                } else {
                    let list = |m: &std::collections::BTreeMap<String, u64>| {
                        m.iter()
                            .map(|(k, n)| format!("{k} {n}"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    };
                    format!("{}   stuck {}", list(&h.overloads), list(&h.stuck_runs))
                },
                flag(!h.overloads.is_empty() || !h.stuck_runs.is_empty()),
            ),
            row(
                "link",
                format!(
                    "{}   disconnects {}",
                    if h.connected { "connected" } else { "DISCONNECTED" },
                    h.disconnects
                ),
                flag(!h.connected),
            ),
            row(
                "file",
                format!(
                    "{}   {:.2} MB",
                    h.file.as_deref().unwrap_or("-"),
                    h.file_bytes as f64 / 1e6
                ),
                ok,
            ),
        ];
        if !h.limits.is_empty() {
            lines.push(row("limits", h.limits.join("   "), warn));
        }
        if let Some((t, what)) = &h.last_fault {
            lines.push(row(
                "last fault",
                format!("{t:.1} s: {what}"),
                flag(self.gap_just_now() || self.crc_just_now()),
            ));
        }
        lines.extend(self.confidence_rows(&row, warn));
        lines.extend(sensors);
        Paragraph::new(lines).render(inner, buf);
    }

    /// The confidence meter: per band ε against its limit, the 95 % band and the time to go.
    fn confidence_rows<'a>(
        &self,
        row: &dyn Fn(&str, String, Style) -> Line<'a>,
        warn: Style,
    ) -> Vec<Line<'a>> {
        use crate::confidence::percent;
        let Some(c) = self.confidence.as_deref() else {
            return Vec::new();
        };
        let (s, t) = (&c.0, &c.1);
        let mut lines: Vec<Line<'a>> = s
            .bands
            .iter()
            .map(|b| {
                let e = &b.error;
                let low = !e.coherent(t.min_coherence);
                row(
                    "confidence",
                    format!(
                        "{}-{} Hz  ε {} (limit {})  ±{} at 95 %  γ² {:.3}{}",
                        e.band.lo_hz,
                        e.band.hi_hz,
                        percent(e.error),
                        percent(t.max_error),
                        percent(b.half_width_95),
                        e.mean_coherence,
                        match (b.met, b.needed_s) {
                            (true, _) => "  met".to_owned(),
                            (false, Some(n)) => format!("  ~{:.0} s to go", (n - s.data_s).max(0.0)),
                            (false, None) => "  coherence below its limit".to_owned(),
                        }
                    ),
                    if low { warn } else { Style::default() },
                )
            })
            .collect();
        lines.push(row(
            "",
            match (s.met, s.remaining_s()) {
                (true, _) => format!("confident after {:.1} s ({} averages)", s.data_s, s.segments),
                (false, Some(r)) => format!(
                    "~{r:.0} s to go ({:.1} s, {} averages so far)",
                    s.data_s, s.segments
                ),
                (false, None) => format!("no prediction ({:.1} s, {} averages)", s.data_s, s.segments),
            },
            Style::default(),
        ));
        lines
    }

    fn chooser(&self, cursor: usize, area: Rect, buf: &mut Buffer) {
        let n = self.measured.channels.len() as u16;
        let w = 44.min(area.width);
        let h = (n + 3).min(area.height);
        let r = centered(area, w, h);
        Clear.render(r, buf);
        let lines: Vec<Line<'_>> = self
            .measured
            .channels
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let mark = if self.chosen.contains(&i) { "[x]" } else { "[ ]" };
                let (_, unit) = display_unit(&c.unit);
                let text = format!("{mark} {} [{unit}]", c.name);
                if i == cursor {
                    Line::from(Span::styled(
                        text,
                        Style::default().add_modifier(Modifier::REVERSED),
                    ))
                } else {
                    Line::from(text)
                }
            })
            .collect();
        Paragraph::new(lines)
            .block(
                Block::default()
                    .borders(Borders::ALL)
                    .title(" channels: ↑/↓ move, space toggle, esc done "),
            )
            .render(r, buf);
    }
}

fn help(area: Rect, buf: &mut Buffer) {
    let keys = [
        ("q, Ctrl-C", "quit (a live run stops and its file is completed)"),
        ("?", "this help"),
        ("space", "pause / resume the display (playback pauses too)"),
        ("+ / -", "zoom the time window in / out"),
        ("← / →", "pan a quarter window (paused); PgUp/PgDn a window"),
        ("Home / End", "start / end of the kept history (paused)"),
        (
            "tab, shift-tab",
            "next / previous panel (a platform run: its H1 matrix)",
        ),
        ("e, enter", "expand the panel / back"),
        ("f", "FRF frequency axis: the excited band / every bin"),
        ("c", "choose the channels shown as traces"),
        (
            "m",
            "add a marker to the run's /events, with an optional note (live runs)",
        ),
        ("esc", "close help, leave the expanded panel"),
    ];
    let lines: Vec<Line<'_>> = keys
        .iter()
        .map(|(k, v)| {
            Line::from(vec![
                Span::styled(format!("{k:<15}"), Style::default().bold()),
                Span::raw(*v),
            ])
        })
        .collect();
    let r = centered(area, 72.min(area.width), (keys.len() as u16 + 2).min(area.height));
    Clear.render(r, buf);
    Paragraph::new(lines)
        .block(Block::default().borders(Borders::ALL).title(" keys "))
        .render(r, buf);
}

fn centered(area: Rect, w: u16, h: u16) -> Rect {
    Rect {
        x: area.x + (area.width - w) / 2,
        y: area.y + (area.height - h) / 2,
        width: w,
        height: h,
    }
}

/// Min/max per column of the samples in [t0, t1], scaled: what a column of pixels can show.
fn envelope(s: &Stream, ch: usize, t0: f64, t1: f64, cols: usize, scale: f64) -> Vec<(f64, f64)> {
    let r = s.range(t0, t1);
    let n = r.len();
    let col = &s.cols[ch];
    if n <= 2 * cols {
        return r.map(|i| (s.t[i], col[i] * scale)).collect();
    }
    let mut out = Vec::with_capacity(2 * cols);
    for b in 0..cols {
        let a = r.start + b * n / cols;
        let e = r.start + (b + 1) * n / cols;
        if a >= e {
            continue;
        }
        let (mut imin, mut imax) = (a, a);
        for i in a..e {
            if col[i] < col[imin] {
                imin = i;
            }
            if col[i] > col[imax] {
                imax = i;
            }
        }
        let (p, q) = if imin <= imax { (imin, imax) } else { (imax, imin) };
        out.push((s.t[p], col[p] * scale));
        if q != p {
            out.push((s.t[q], col[q] * scale));
        }
    }
    out
}

pub(super) fn y_range<'a>(pts: impl Iterator<Item = &'a (f64, f64)>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &(_, v) in pts {
        if v.is_finite() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    (lo.floor(), hi.ceil().max(lo.floor() + 1.0))
}

/// The points of `pts` (sorted by x) with x inside `range`.
pub(super) fn within(pts: &[(f64, f64)], range: (f64, f64)) -> &[(f64, f64)] {
    let a = pts.partition_point(|p| p.0 < range.0);
    let b = pts.partition_point(|p| p.0 <= range.1);
    &pts[a..b.max(a)]
}

pub(super) fn log_axis(range: (f64, f64), unit: &str) -> Axis<'static> {
    let (lo, hi) = range;
    let mid = (lo + hi) / 2.0;
    let last = if unit.is_empty() {
        pow10(hi)
    } else {
        format!("{} {unit}", pow10(hi))
    };
    Axis::default()
        .bounds([lo, hi])
        .labels([pow10(lo), pow10(mid), last])
}
