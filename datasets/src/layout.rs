//! Channel layouts: which fields a channel's frames carry, their SI units, and the one message
//! encoding (ROS 2 `ros2msg` schema, CDR little-endian messages) that every gyrorig channel uses.
//!
//! A frame message is the 4-byte CDR encapsulation header followed by `uint64 seq`,
//! `float64 device_time_s` and one `float64` per field, all little-endian and 8-byte aligned, so
//! a message has a fixed size and every value a fixed offset.

use crate::error::{DatasetError, Result};

/// The schema encoding of every gyrorig channel.
pub const SCHEMA_ENCODING: &str = "ros2msg";
/// The message encoding of every gyrorig channel.
pub const MESSAGE_ENCODING: &str = "cdr";
/// CDR encapsulation header: plain CDR, little-endian.
const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
/// Bytes before the first field value: header, `seq`, `device_time_s`.
const PREFIX_BYTES: usize = 4 + 8 + 8;

/// One field of a channel: a name (with its unit as suffix by convention, `frame_angle_rad`),
/// its SI unit, and a short description.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Field {
    pub name: String,
    pub unit: String,
    pub description: String,
}

impl Field {
    pub fn new(name: &str, unit: &str, description: &str) -> Self {
        Self {
            name: name.to_owned(),
            unit: unit.to_owned(),
            description: description.to_owned(),
        }
    }
}

/// What one channel carries: its topic (`/rig/...`, `/sim/...`, `/excitation/...`), the schema
/// name, and its value fields in message order. Every message also carries the device sample
/// counter `seq` and the device sample time `device_time_s`.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ChannelLayout {
    pub topic: String,
    pub schema_name: String,
    pub fields: Vec<Field>,
}

impl ChannelLayout {
    /// The layout of one of gyrorig's own channels ([`vocab::layout`]).
    pub fn from_spec(spec: &vocab::layout::LayoutSpec) -> Result<Self> {
        let fields = spec
            .fields
            .iter()
            .map(|f| Field::new(f.name, f.unit, f.description))
            .collect();
        Self::new(spec.topic, spec.schema, fields)
    }

    /// A layout, with topic and field names checked.
    pub fn new(topic: &str, schema_name: &str, fields: Vec<Field>) -> Result<Self> {
        check_topic(topic)?;
        for field in &fields {
            check_field_name(&field.name)?;
            if field.name == "seq" || field.name == "device_time_s" {
                return Err(DatasetError::BadFieldName {
                    name: field.name.clone(),
                });
            }
        }
        if let Some(dup) = fields
            .iter()
            .enumerate()
            .find(|(i, f)| fields[..*i].iter().any(|g| g.name == f.name))
        {
            return Err(DatasetError::BadFieldName {
                name: format!("{} (duplicate)", dup.1.name),
            });
        }
        if !schema_name.contains("/msg/") {
            return Err(DatasetError::BadTopic {
                topic: topic.to_owned(),
                reason: format!("schema name {schema_name:?} must look like package/msg/Name"),
            });
        }
        Ok(Self {
            topic: topic.to_owned(),
            schema_name: schema_name.to_owned(),
            fields,
        })
    }

    /// Index of the field called `name`.
    pub fn field_index(&self, name: &str) -> Option<usize> {
        self.fields.iter().position(|f| f.name == name)
    }

    pub fn field_names(&self) -> impl Iterator<Item = &str> {
        self.fields.iter().map(|f| f.name.as_str())
    }

    /// Size in bytes of one encoded frame message.
    pub fn message_len(&self) -> usize {
        PREFIX_BYTES + 8 * self.fields.len()
    }

    /// The `ros2msg` schema text: one line per field, the unit in brackets in its comment.
    pub fn schema_text(&self) -> String {
        let mut text = format!(
            "# gyrorig frame on {}: device counter, device time, then one value per field.\n\
             # Units in brackets are SI.\n\
             uint64 seq # device sample counter [1]\n\
             float64 device_time_s # device sample time on the device clock [s]\n",
            self.topic
        );
        for f in &self.fields {
            text.push_str(&format!(
                "float64 {} # {} [{}]\n",
                f.name,
                f.description.replace('\n', " "),
                f.unit
            ));
        }
        text
    }

    /// Parses a schema this crate wrote. Anything else is an [`DatasetError::UnknownSchema`].
    pub fn from_schema(topic: &str, schema_name: &str, encoding: &str, text: &str) -> Result<Self> {
        let unknown = |reason: String| DatasetError::UnknownSchema {
            topic: topic.to_owned(),
            schema_name: schema_name.to_owned(),
            encoding: encoding.to_owned(),
            reason,
        };
        if encoding != SCHEMA_ENCODING {
            return Err(unknown(format!("schema encoding is not {SCHEMA_ENCODING}")));
        }
        let mut lines = text
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty() && !l.starts_with('#'));
        let mut next_decl = |want_type: &str| -> Result<Option<(String, String, String)>> {
            let Some(line) = lines.next() else {
                return Ok(None);
            };
            let (decl, comment) = line.split_once('#').unwrap_or((line, ""));
            let mut parts = decl.split_whitespace();
            let (Some(ty), Some(name), None) = (parts.next(), parts.next(), parts.next()) else {
                return Err(unknown(format!("cannot read line {line:?}")));
            };
            if ty != want_type {
                return Err(unknown(format!("field {name} is {ty}, expected {want_type}")));
            }
            let comment = comment.trim();
            let (description, unit) = match comment.rsplit_once('[') {
                Some((d, u)) if u.ends_with(']') => (d.trim().to_owned(), u.trim_end_matches(']').to_owned()),
                _ => (comment.to_owned(), String::new()),
            };
            Ok(Some((name.to_owned(), unit, description)))
        };
        match next_decl("uint64")? {
            Some((name, ..)) if name == "seq" => {}
            _ => return Err(unknown("first field must be `uint64 seq`".into())),
        }
        match next_decl("float64")? {
            Some((name, ..)) if name == "device_time_s" => {}
            _ => return Err(unknown("second field must be `float64 device_time_s`".into())),
        }
        let mut fields = Vec::new();
        while let Some((name, unit, description)) = next_decl("float64")? {
            fields.push(Field {
                name,
                unit,
                description,
            });
        }
        ChannelLayout::new(topic, schema_name, fields).map_err(|e| unknown(e.to_string()))
    }

    /// Channel metadata for viewers: the unit of each field (`unit.<field>` = unit).
    pub fn channel_metadata(&self) -> std::collections::BTreeMap<String, String> {
        let mut map = std::collections::BTreeMap::new();
        map.insert("unit.seq".to_owned(), "1".to_owned());
        map.insert("unit.device_time_s".to_owned(), "s".to_owned());
        for f in &self.fields {
            map.insert(format!("unit.{}", f.name), f.unit.clone());
        }
        map
    }

    /// Encodes one frame into `out` (cleared first).
    pub fn encode(&self, seq: u64, device_time_s: f64, values: &[f64], out: &mut Vec<u8>) -> Result<()> {
        if values.len() != self.fields.len() {
            return Err(DatasetError::FieldCount {
                topic: self.topic.clone(),
                expected: self.fields.len(),
                got: values.len(),
            });
        }
        out.clear();
        out.reserve(self.message_len());
        out.extend_from_slice(&CDR_LE_HEADER);
        out.extend_from_slice(&seq.to_le_bytes());
        out.extend_from_slice(&device_time_s.to_le_bytes());
        for v in values {
            out.extend_from_slice(&v.to_le_bytes());
        }
        Ok(())
    }

    /// Checks a message's size and header; then [`FrameView`] reads its values.
    pub fn view<'a>(&self, data: &'a [u8]) -> Result<FrameView<'a>> {
        if data.len() != self.message_len() {
            return Err(DatasetError::MessageSize {
                topic: self.topic.clone(),
                expected: self.message_len(),
                got: data.len(),
            });
        }
        if data[..4] != CDR_LE_HEADER {
            return Err(DatasetError::MessageHeader {
                topic: self.topic.clone(),
                got: format!("{:02x} {:02x} {:02x} {:02x}", data[0], data[1], data[2], data[3]),
            });
        }
        Ok(FrameView { data })
    }
}

/// A checked, encoded frame message; accessors read at fixed offsets.
#[derive(Debug, Clone, Copy)]
pub struct FrameView<'a> {
    data: &'a [u8],
}

impl<'a> FrameView<'a> {
    /// A view of bytes that [`ChannelLayout::view`] has already checked.
    pub(crate) fn new_unchecked(data: &'a [u8]) -> Self {
        Self { data }
    }
    fn word(&self, offset: usize) -> [u8; 8] {
        let mut w = [0u8; 8];
        w.copy_from_slice(&self.data[offset..offset + 8]);
        w
    }
    pub fn seq(&self) -> u64 {
        u64::from_le_bytes(self.word(4))
    }
    pub fn device_time_s(&self) -> f64 {
        f64::from_le_bytes(self.word(12))
    }
    pub fn value_count(&self) -> usize {
        (self.data.len() - PREFIX_BYTES) / 8
    }
    /// Value of field `index` (checked by `view` to exist for every index below `value_count`).
    pub fn value(&self, index: usize) -> f64 {
        f64::from_le_bytes(self.word(PREFIX_BYTES + 8 * index))
    }
    pub fn values(&self) -> impl Iterator<Item = f64> + '_ {
        self.data[PREFIX_BYTES..]
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
    }
}

pub(crate) fn check_field_name(name: &str) -> Result<()> {
    let bad = || DatasetError::BadFieldName {
        name: name.to_owned(),
    };
    let mut chars = name.chars();
    if !chars.next().is_some_and(|c| c.is_ascii_lowercase()) {
        return Err(bad());
    }
    if !name
        .chars()
        .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        || name.contains("__")
        || name.ends_with('_')
    {
        return Err(bad());
    }
    Ok(())
}

fn check_topic(topic: &str) -> Result<()> {
    let bad = |reason: &str| DatasetError::BadTopic {
        topic: topic.to_owned(),
        reason: reason.to_owned(),
    };
    let Some(rest) = topic.strip_prefix('/') else {
        return Err(bad("must start with '/'"));
    };
    let root = rest.split('/').next().unwrap_or("");
    if !matches!(root, "rig" | "sim" | "excitation") {
        return Err(bad("must be under /rig, /sim or /excitation"));
    }
    if rest.split('/').any(str::is_empty) || rest.split('/').count() < 2 {
        return Err(bad("needs a name below its root, e.g. /rig/samples"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout() -> ChannelLayout {
        ChannelLayout::new(
            "/rig/samples",
            "gyrorig/msg/RigSamples",
            vec![
                Field::new("base_angle_rad", "rad", "base angle phi0"),
                Field::new("p1_pa", "Pa", "spring 1 pressure"),
            ],
        )
        .unwrap()
    }

    #[test]
    fn every_vocabulary_layout_is_a_valid_channel() {
        use vocab::layout::{SIM_FORCE, SIM_TANDEM, SIM_TWO_AXIS};
        for spec in [SIM_TANDEM, SIM_FORCE, SIM_TWO_AXIS] {
            let l = ChannelLayout::from_spec(&spec).unwrap();
            assert_eq!(l.topic, spec.topic);
            assert_eq!(l.fields.len(), spec.fields.len());
        }
    }

    #[test]
    fn schema_text_round_trips() {
        let l = layout();
        let back = ChannelLayout::from_schema(&l.topic, &l.schema_name, "ros2msg", &l.schema_text()).unwrap();
        assert_eq!(back, l);
    }

    #[test]
    fn encode_and_view_are_bit_exact() {
        let l = layout();
        let mut buf = Vec::new();
        let values = [-0.0, f64::MIN_POSITIVE / 3.0];
        l.encode(u64::MAX, 1.5e-9, &values, &mut buf).unwrap();
        assert_eq!(buf.len(), l.message_len());
        let v = l.view(&buf).unwrap();
        assert_eq!(v.seq(), u64::MAX);
        assert_eq!(v.device_time_s().to_bits(), 1.5e-9f64.to_bits());
        let got: Vec<u64> = v.values().map(f64::to_bits).collect();
        assert_eq!(got, values.map(f64::to_bits));
    }

    #[test]
    fn rejects_bad_names_and_sizes() {
        for name in ["Base", "1a", "a__b", "a_", "", "a-b", "seq"] {
            assert!(
                ChannelLayout::new("/rig/x", "g/msg/X", vec![Field::new(name, "1", "")]).is_err(),
                "{name}"
            );
        }
        for topic in ["rig/x", "/foo/x", "/rig", "/rig//x"] {
            assert!(ChannelLayout::new(topic, "g/msg/X", vec![]).is_err(), "{topic}");
        }
        let l = layout();
        assert!(matches!(
            l.view(&[0u8; 10]),
            Err(DatasetError::MessageSize { .. })
        ));
        // A right-sized message with a wrong encapsulation header says so (it once read
        // "message of 44 bytes, the schema needs 44").
        let e = l.view(&vec![0u8; l.message_len()]).unwrap_err().to_string();
        assert!(e.contains("CDR header 00 00 00 00"), "{e}");
        let mut buf = Vec::new();
        assert!(matches!(
            l.encode(0, 0.0, &[1.0], &mut buf),
            Err(DatasetError::FieldCount { .. })
        ));
    }

    #[test]
    fn foreign_schema_is_unknown() {
        let err = ChannelLayout::from_schema("/rig/x", "std_msgs/msg/String", "ros2msg", "string data\n")
            .unwrap_err();
        assert!(matches!(err, DatasetError::UnknownSchema { .. }), "{err}");
        let err = ChannelLayout::from_schema("/rig/x", "a/msg/B", "protobuf", "").unwrap_err();
        assert!(err.to_string().contains("schema encoding"), "{err}");
    }
}
