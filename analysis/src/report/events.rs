//! The run's `/events` in the report: a table (the first [`LISTED`], then how many more) and
//! vertical lines on the time traces (markers with their note; limit crossings, faults and
//! warnings each in their own colour).

use datasets::{Event, EventKind};

use super::{Mark, MarkKind, Section};

/// Events listed in the report's table; the rest are counted.
pub const LISTED: usize = 200;

fn kind_of(e: &Event) -> MarkKind {
    match e.kind {
        EventKind::Marker => MarkKind::Marker,
        EventKind::Limit | EventKind::AutoStop | EventKind::Overload => MarkKind::Limit,
        EventKind::Fault => MarkKind::Fault,
        EventKind::Warning | EventKind::Trigger => MarkKind::Warning,
    }
}

/// The events' lines on a time plot whose x is device time - `t0`, from 0 to `t_end`.
pub(super) fn marks(events: &[Event], times: &[Option<f64>], t0: f64, t_end: f64) -> Vec<Mark> {
    events
        .iter()
        .zip(times)
        .filter_map(|(e, t)| {
            let x = (*t)? - t0;
            (x >= 0.0 && x <= t_end).then(|| Mark {
                x,
                kind: kind_of(e),
                label: if e.kind == EventKind::Marker {
                    e.text.clone()
                } else {
                    String::new()
                },
            })
        })
        .collect()
}

/// The table of events: time from the first frame, kind, level and text (with the channel's
/// value where one).
pub(super) fn section(events: &[Event], times: &[Option<f64>], t0: Option<f64>) -> Section {
    let mut rows: Vec<(String, String)> = events
        .iter()
        .zip(times)
        .take(LISTED)
        .map(|(e, t)| {
            let when = match (t, t0) {
                (Some(t), Some(t0)) => format!("{:.3} s", t - t0),
                _ => datasets::utc_rfc3339(e.time_ns),
            };
            let mut what = format!("{} ({}): {}", e.kind, e.level.as_str(), e.text);
            if let (Some(ch), Some(v)) = (&e.channel, e.value)
                && !e.text.contains(ch.as_str())
            {
                what.push_str(&format!(" [{ch} = {v}]"));
            }
            (when, what)
        })
        .collect();
    if events.len() > LISTED {
        rows.push((
            "…".into(),
            format!(
                "{} more events not listed (the recording's /events holds them all)",
                events.len() - LISTED
            ),
        ));
    }
    let mut counts = std::collections::BTreeMap::new();
    for e in events {
        *counts.entry(e.kind).or_insert(0usize) += 1;
    }
    let summary: Vec<String> = counts.iter().map(|(k, n)| format!("{n} {k}")).collect();
    Section {
        title: format!("Events ({}; time from the first frame)", summary.join(", ")),
        rows,
    }
}
