//! TDMS (NI LabVIEW/DAQmx) files as a [`Source`]: written from NI's "TDMS File Format Internal
//! Structure". `open_source` reads every segment's lead-in and metadata (from the
//! `.tdms_index` when it agrees with the file), never raw data; `read_rows` streams the
//! selected channels across segments with positioned reads into reused windows.
//!
//! Invariants: memory is bounded by the structure (a few words per segment and channel) plus
//! at most 32 MiB of windows, whatever the file's size; every length and offset read from the
//! file is checked against the file's size before it sizes an allocation or a read, so a
//! corrupt file is an error, never an out-of-memory or a panic.

mod daqmx;
mod metadata;
mod read;
mod segments;
mod types;

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::path::{Path, PathBuf};

use read::{Scaling, Windows};
use segments::Structure;
use types::DataType;

use super::source::{Source, SourceChannel, SourceInfo, TimeBase};
use crate::error::{DatasetError, IoContext, Result, open_input};

/// Rows converted at a time: 256 rows of 16 channels are 32 KiB.
const ROW_BLOCK: usize = 256;

/// A TDMS file open for import.
pub struct TdmsSource {
    path: PathBuf,
    file: File,
    info: SourceInfo,
    structure: Structure,
    /// `info.channels[i]` is `structure.objects[channel_objects[i]]`.
    channel_objects: Vec<usize>,
    /// Per channel: (segment, entry) of each segment holding its values, in file order.
    pieces: Vec<Vec<(u32, u32)>>,
    state: Option<ReadState>,
}

/// Where each selected channel's reading stands.
struct ReadState {
    selected: Vec<usize>,
    cursors: Vec<Cursor>,
    scalings: Vec<Scaling>,
    rows_left: u64,
    windows: Windows,
}

#[derive(Debug, Clone, Copy, Default)]
struct Cursor {
    piece: usize,
    chunk: u64,
    within: u64,
}

/// Opens the TDMS file at `path` and reads its structure (no raw data).
pub fn open_source(path: &Path) -> Result<TdmsSource> {
    let file = open_input(path)?;
    let file_len = file.metadata().at(path)?.len();
    let structure = segments::read_structure(&file, path, file_len)?;
    // Group by group (in the order groups first appear), as NI's tools and nptdms list them.
    let objects = &structure.objects;
    let mut group_rank: HashMap<&Option<String>, usize> = HashMap::new();
    for (i, o) in objects.iter().enumerate() {
        group_rank.entry(&o.group).or_insert(i);
    }
    let mut channel_objects: Vec<usize> = (0..objects.len())
        .filter(|&i| objects[i].channel.is_some())
        .collect();
    channel_objects.sort_by_key(|&i| (group_rank.get(&objects[i].group).copied().unwrap_or(0), i));
    let mut pieces = vec![Vec::new(); structure.objects.len()];
    for (s, seg) in structure.segments.iter().enumerate() {
        for (e, entry) in seg.layout.entries.iter().enumerate() {
            pieces[entry.object].push((s as u32, e as u32));
        }
    }
    let pieces = channel_objects
        .iter()
        .map(|&o| std::mem::take(&mut pieces[o]))
        .collect();
    let info = make_info(&structure, &channel_objects);
    Ok(TdmsSource {
        path: path.to_path_buf(),
        file,
        info,
        structure,
        channel_objects,
        pieces,
        state: None,
    })
}

fn make_info(st: &Structure, channel_objects: &[usize]) -> SourceInfo {
    let name_of = |o: usize| st.objects[o].channel.as_deref().unwrap_or_default();
    let mut uses: HashMap<&str, usize> = HashMap::new();
    for &o in channel_objects {
        *uses.entry(name_of(o)).or_insert(0) += 1;
    }
    let channels: Vec<SourceChannel> = channel_objects
        .iter()
        .map(|&o| {
            let obj = &st.objects[o];
            let plain = name_of(o).to_string();
            let repeated = uses.get(plain.as_str()).is_some_and(|&n| n > 1);
            let mut properties = obj.properties.clone();
            let unit = properties.remove("unit_string");
            SourceChannel {
                name: if repeated {
                    format!("{}/{plain}", obj.group.clone().unwrap_or_default())
                } else {
                    plain
                },
                unit,
                len: Some(obj.len),
                properties,
            }
        })
        .collect();
    let mut properties = BTreeMap::new();
    for obj in st.objects.iter().filter(|o| o.channel.is_none()) {
        for (k, v) in &obj.properties {
            let key = match &obj.group {
                Some(g) => format!("{g}/{k}"),
                None => k.clone(),
            };
            properties.insert(key, v.clone());
        }
    }
    for (i, note) in st.notes.iter().enumerate() {
        properties.insert(format!("tdms_import_note_{i}"), note.clone());
    }
    // The time base of the channels a read can select (numeric, not refused).
    let readable: Vec<usize> = (0..channels.len())
        .filter(|&i| {
            let o = &st.objects[channel_objects[i]];
            o.unsupported.is_none() && !o.void_values && o.types.iter().all(|t| t.is_numeric())
        })
        .collect();
    let mut info = SourceInfo {
        format: "tdms",
        channels,
        time: TimeBase::Unknown,
        start_time_ns: None,
        properties,
    };
    info.time = time_base_of(&info, &readable);
    info.start_time_ns = start_of(st, channel_objects, &readable);
    info
}

/// `Uniform` where the channels (those with values) state one `wf_increment`.
fn time_base_of(info: &SourceInfo, selected: &[usize]) -> TimeBase {
    let mut dt: Option<f64> = None;
    for &i in selected {
        let Some(c) = info.channels.get(i) else { continue };
        if c.len == Some(0) {
            continue;
        }
        match c
            .properties
            .get("wf_increment")
            .and_then(|v| v.parse::<f64>().ok())
        {
            Some(d) if d > 0.0 && d.is_finite() && dt.is_none_or(|x| x == d) => dt = Some(d),
            _ => return TimeBase::Unknown,
        }
    }
    dt.map_or(TimeBase::Unknown, |dt_s| TimeBase::Uniform { dt_s })
}

/// The earliest `wf_start_time` + `wf_start_offset` (as nptdms's time track) of the channels.
fn start_of(st: &Structure, channel_objects: &[usize], selected: &[usize]) -> Option<i64> {
    selected
        .iter()
        .filter_map(|&i| {
            let obj = st.objects.get(*channel_objects.get(i)?)?;
            let offset_s = match obj.properties.get("wf_start_offset") {
                Some(v) => v.parse::<f64>().ok().filter(|x| x.is_finite())?,
                None => 0.0,
            };
            let offset_ns = (offset_s * 1e9).round();
            if offset_ns.abs() >= 9.0e18 {
                return None;
            }
            obj.start_ns?.checked_add(offset_ns as i64)
        })
        .min()
}

impl TdmsSource {
    /// The time base of these channels alone (`info().time` is that of all the numeric
    /// channels: `Unknown` where their `wf_increment`s differ).
    pub fn time_base_for(&self, selected: &[usize]) -> TimeBase {
        time_base_of(&self.info, selected)
    }

    /// The earliest `wf_start_time` (plus `wf_start_offset`) of these channels, ns since the
    /// Unix epoch.
    pub fn start_time_for(&self, selected: &[usize]) -> Option<i64> {
        start_of(&self.structure, &self.channel_objects, selected)
    }

    /// Whether the structure came from the `.tdms_index` file.
    pub fn used_index_file(&self) -> bool {
        self.structure.used_index_file
    }

    fn start(&self, selected: &[usize]) -> Result<ReadState> {
        let count = self.info.channels.len();
        let mut scalings = Vec::new();
        let mut lengths = Vec::new();
        let mut groups: HashMap<&str, usize> = HashMap::new();
        for (x, o) in self.structure.objects.iter().enumerate() {
            if let (Some(g), None) = (&o.group, &o.channel) {
                groups.entry(g.as_str()).or_insert(x);
            }
        }
        let file = self.structure.objects.iter().find(|x| x.group.is_none());
        for &i in selected {
            let (Some(c), Some(&o)) = (self.info.channels.get(i), self.channel_objects.get(i)) else {
                return Err(DatasetError::NoSourceChannel {
                    path: self.path.clone(),
                    index: i,
                    count,
                });
            };
            let obj = &self.structure.objects[o];
            let unsupported = |what: String| DatasetError::TdmsUnsupported {
                path: self.path.clone(),
                channel: c.name.clone(),
                what,
            };
            if let Some(why) = &obj.unsupported {
                return Err(unsupported(why.clone()));
            }
            if let Some(t) = obj
                .types
                .iter()
                .find(|t| !t.is_numeric() && (**t != DataType::Void || obj.void_values))
            {
                return Err(DatasetError::NotNumeric {
                    path: self.path.clone(),
                    channel: c.name.clone(),
                    kind: t.kind(),
                });
            }
            let group = obj
                .group
                .as_deref()
                .and_then(|g| self.structure.objects.get(*groups.get(g)?));
            let empty = BTreeMap::new();
            let levels = [
                &obj.properties,
                group.map_or(&empty, |g| &g.properties),
                file.map_or(&empty, |f| &f.properties),
            ];
            scalings.push(Scaling::from_properties(levels, obj.daqmx).map_err(unsupported)?);
            lengths.push((c.name.clone(), obj.len));
        }
        if lengths
            .iter()
            .any(|(_, n)| Some(*n) != lengths.first().map(|l| l.1))
        {
            let text: Vec<String> = lengths.iter().map(|(name, n)| format!("{name:?} {n}")).collect();
            return Err(DatasetError::UnequalLengths {
                path: self.path.clone(),
                lengths: text.join(", "),
            });
        }
        let file_len = self.file.metadata().at(&self.path)?.len();
        Ok(ReadState {
            selected: selected.to_vec(),
            cursors: vec![Cursor::default(); selected.len()],
            scalings,
            rows_left: lengths.first().map_or(0, |l| l.1),
            windows: Windows::new(selected.len(), file_len),
        })
    }
}

impl Source for TdmsSource {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn time_for(&self, selected: &[usize]) -> (TimeBase, Option<i64>) {
        (self.time_base_for(selected), self.start_time_for(selected))
    }

    /// What `read_rows` would refuse of this channel alone: an unsupported layout or scaler,
    /// or values that are not numbers.
    fn unreadable(&self, index: usize) -> Option<String> {
        let obj = self.structure.objects.get(*self.channel_objects.get(index)?)?;
        if let Some(why) = &obj.unsupported {
            return Some(format!("{why} is not supported"));
        }
        obj.types
            .iter()
            .find(|t| !t.is_numeric() && (**t != DataType::Void || obj.void_values))
            .map(|t| format!("{} values, not numbers", t.kind()))
    }

    fn read_rows(
        &mut self,
        selected: &[usize],
        max_rows: usize,
        _times: &mut Vec<f64>,
        values: &mut Vec<f64>,
    ) -> Result<usize> {
        let mut state = match self.state.take() {
            Some(s) if s.selected == selected => s,
            Some(_) => {
                return Err(DatasetError::SelectionChanged {
                    path: self.path.clone(),
                });
            }
            None => self.start(selected)?,
        };
        let result = self.read_into(&mut state, max_rows, values);
        self.state = Some(state);
        result
    }
}

impl TdmsSource {
    fn read_into(&self, state: &mut ReadState, max_rows: usize, values: &mut Vec<f64>) -> Result<usize> {
        let k = state.selected.len();
        let rows = state.rows_left.min(max_rows as u64) as usize;
        if k == 0 || rows == 0 {
            return Ok(0);
        }
        let base = values.len();
        values.resize(base + rows * k, 0.0);
        let mut done = 0usize;
        while done < rows {
            // The rows every selected channel has left in its current piece, at most a block
            // whose rows stay in the L1 cache while each channel writes its column of them.
            let mut m = (rows - done).min(ROW_BLOCK);
            for (j, &ch) in state.selected.iter().enumerate() {
                let avail = self.available(ch, &mut state.cursors[j]);
                m = m.min(avail as usize);
            }
            if m == 0 {
                // The lengths agreed, so this is a structure that lies about its counts.
                values.truncate(base + done * k);
                return Err(DatasetError::TdmsFormat {
                    path: self.path.clone(),
                    offset: 0,
                    reason: "a channel's values end before its stated length".into(),
                });
            }
            for (j, &ch) in state.selected.iter().enumerate() {
                let cur = &mut state.cursors[j];
                let (s, e) = self.pieces[ch][cur.piece];
                let seg = &self.structure.segments[s as usize];
                let entry = &seg.layout.entries[e as usize];
                let size = entry.data_type.size().unwrap_or(0);
                let at = seg.data_pos
                    + cur.chunk * seg.layout.chunk_bytes
                    + entry.offset
                    + cur.within * entry.stride;
                let len = (m as u64 - 1) * entry.stride + size;
                let bytes = state.windows.get(&self.file, &self.path, at, len as usize)?;
                let start = base + done * k + j;
                let out = &mut values[start..start + (m - 1) * k + 1];
                read::decode(
                    entry.data_type,
                    seg.layout.big_endian,
                    bytes,
                    entry.stride as usize,
                    out,
                    k,
                );
                if let Some(bit) = entry.bit {
                    for v in out.iter_mut().step_by(k) {
                        *v = (((*v as i64) >> bit) & 1) as f64;
                    }
                }
                cur.within += m as u64;
            }
            done += m;
        }
        for (j, scaling) in state.scalings.iter().enumerate() {
            if !scaling.is_identity() {
                scaling.apply(&mut values[base + j..], k);
            }
        }
        state.rows_left -= rows as u64;
        Ok(rows)
    }

    /// Values left in the cursor's current chunk, moving it on past used-up chunks and pieces.
    fn available(&self, ch: usize, cur: &mut Cursor) -> u64 {
        while let Some(&(s, e)) = self.pieces[ch].get(cur.piece) {
            let seg = &self.structure.segments[s as usize];
            if cur.chunk < seg.chunks() {
                let n = seg.values_in_chunk(e as usize, cur.chunk);
                if cur.within < n {
                    return n - cur.within;
                }
                cur.chunk += 1;
                cur.within = 0;
            } else {
                cur.piece += 1;
                cur.chunk = 0;
                cur.within = 0;
            }
        }
        0
    }
}
