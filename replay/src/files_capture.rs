//! `replay --capture K`: the frames of one capture of a triggered recording (`acquire
//! --trigger`), from its `trigger` record and the device time of its K-th `trigger` event.

use datasets::{Columns, EventKind, Recording, TimeRange, TriggerRecord};

use super::{FilesError, Result};

/// The device counter's range (inclusive) of capture `k` (1-based) on `topic`: the
/// `pre_samples` frames before its trigger sample, the trigger sample and the `post_samples -
/// 1` after it (fewer where the recording ends first).
pub fn capture_seqs(rec: &Recording, input: &std::path::Path, topic: &str, k: u32) -> Result<(u64, u64)> {
    let bad = |reason: String| FilesError::Capture {
        input: input.to_path_buf(),
        reason,
    };
    let Some(t) = rec.metadata::<TriggerRecord>()? else {
        return Err(bad(
            "no captures: not a triggered recording (acquire --trigger)".into()
        ));
    };
    let mut times: Vec<f64> = rec
        .events()?
        .iter()
        .filter(|e| e.kind == EventKind::Trigger)
        .filter_map(|e| e.device_time_s)
        .collect();
    times.sort_by(f64::total_cmp);
    let n = times.len();
    let Some(&at) = (k as usize).checked_sub(1).and_then(|i| times.get(i)) else {
        return Err(bad(format!(
            "--capture {k}: the recording has {n} captures (1 to {n})"
        )));
    };
    let (mut seqs, mut trigger) = (Vec::new(), None);
    for batch in rec.column_batches(topic, TimeRange::ALL)? {
        let cols = batch?;
        if let Some(i) = cols.device_time_s.iter().position(|&d| d == at) {
            trigger.get_or_insert(seqs.len() + i);
        }
        seqs.extend_from_slice(&cols.seq);
    }
    let Some(i) = trigger else {
        return Err(bad(format!("capture {k}: no frame at its trigger time {at} s")));
    };
    let first = i.saturating_sub(t.pre_samples as usize);
    let last = (i + t.post_samples.max(1) as usize - 1).min(seqs.len() - 1);
    Ok((seqs[first], seqs[last]))
}

/// The rows of `cols` whose counter lies in `range` (inclusive).
pub fn select(cols: Columns, range: Option<(u64, u64)>) -> Columns {
    let Some((lo, hi)) = range else { return cols };
    let keep: Vec<bool> = cols.seq.iter().map(|s| (lo..=hi).contains(s)).collect();
    if keep.iter().all(|&k| k) {
        return cols;
    }
    fn pick<T: Copy>(v: &[T], keep: &[bool]) -> Vec<T> {
        v.iter().zip(keep).filter(|(_, k)| **k).map(|(x, _)| *x).collect()
    }
    Columns {
        topic: cols.topic.clone(),
        log_time_ns: pick(&cols.log_time_ns, &keep),
        publish_time_ns: pick(&cols.publish_time_ns, &keep),
        seq: pick(&cols.seq, &keep),
        device_time_s: pick(&cols.device_time_s, &keep),
        fields: cols
            .fields
            .iter()
            .map(|(n, u, v)| (n.clone(), u.clone(), pick(v, &keep)))
            .collect(),
    }
}
