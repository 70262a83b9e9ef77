//! `metadata.yaml`, the index rosbag2 writes next to the storage files when a recording ends.
//!
//! Only the fields the reader needs are parsed; unknown fields (which newer rosbag2 versions keep
//! adding) are ignored so that a version 10 file still opens.

use std::path::Path;

use serde::Deserialize;

use super::error::BagError;

/// Metadata versions this reader was written against (Humble writes 5, Jazzy 8/9).
pub(crate) const KNOWN_VERSIONS: std::ops::RangeInclusive<u32> = 1..=9;

#[derive(Debug, Deserialize)]
struct Root {
    rosbag2_bagfile_information: Metadata,
}

#[derive(Debug, Deserialize)]
pub(crate) struct Metadata {
    pub version: u32,
    pub storage_identifier: String,
    #[serde(default)]
    pub relative_file_paths: Vec<String>,
    #[serde(default)]
    pub duration: Option<Nanos>,
    #[serde(default)]
    pub starting_time: Option<SinceEpoch>,
    #[serde(default)]
    pub topics_with_message_count: Vec<TopicWithCount>,
    #[serde(default)]
    pub compression_format: Option<String>,
    #[serde(default)]
    pub compression_mode: Option<String>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct Nanos {
    pub nanoseconds: i64,
}

#[derive(Debug, Deserialize)]
pub(crate) struct SinceEpoch {
    pub nanoseconds_since_epoch: i64,
}

#[derive(Debug, Deserialize)]
pub(crate) struct TopicWithCount {
    pub topic_metadata: TopicMetadata,
    #[serde(default)]
    pub message_count: u64,
}

#[derive(Debug, Deserialize)]
pub(crate) struct TopicMetadata {
    pub name: String,
    #[serde(rename = "type")]
    pub type_name: String,
    pub serialization_format: String,
    /// A YAML string up to rosbag2 version 8, a YAML sequence from version 9 on.
    #[serde(default)]
    pub offered_qos_profiles: Option<serde_yaml_ng::Value>,
}

impl TopicMetadata {
    /// The QoS profiles as the raw YAML text rosbag2 stores in its sqlite `topics` table.
    pub fn offered_qos_raw(&self) -> String {
        match &self.offered_qos_profiles {
            None | Some(serde_yaml_ng::Value::Null) => String::new(),
            Some(serde_yaml_ng::Value::String(s)) => s.clone(),
            Some(other) => serde_yaml_ng::to_string(other).unwrap_or_default(),
        }
    }
}

/// Reads and validates `path` (a metadata.yaml).
pub(crate) fn read(path: &Path) -> Result<Metadata, BagError> {
    let text = std::fs::read_to_string(path).map_err(|source| BagError::Io { path: path.to_owned(), source })?;
    parse(&text, path)
}

pub(crate) fn parse(text: &str, path: &Path) -> Result<Metadata, BagError> {
    let root: Root = serde_yaml_ng::from_str(text)
        .map_err(|e| BagError::Metadata { path: path.to_owned(), reason: e.to_string() })?;
    let meta = root.rosbag2_bagfile_information;
    if meta.relative_file_paths.is_empty() {
        return Err(BagError::Metadata {
            path: path.to_owned(),
            reason: "`relative_file_paths` lists no storage files".into(),
        });
    }
    if let Some(bad) = meta.relative_file_paths.iter().find(|p| p.is_empty() || p.contains('\0')) {
        return Err(BagError::Metadata {
            path: path.to_owned(),
            reason: format!("`relative_file_paths` holds an invalid entry {bad:?}"),
        });
    }
    Ok(meta)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn humble_string_qos_and_jazzy_list_qos_both_parse() {
        let humble = "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: sqlite3\n  \
            relative_file_paths: [a.db3]\n  topics_with_message_count:\n    - topic_metadata:\n        \
            name: /scan\n        type: sensor_msgs/msg/LaserScan\n        serialization_format: cdr\n        \
            offered_qos_profiles: \"- depth: 0\\n\"\n      message_count: 3\n";
        let m = parse(humble, Path::new("m.yaml")).unwrap();
        assert_eq!(m.topics_with_message_count[0].topic_metadata.offered_qos_raw(), "- depth: 0\n");
        let jazzy = humble.replace("\"- depth: 0\\n\"", "\n          - depth: 0");
        let m = parse(&jazzy, Path::new("m.yaml")).unwrap();
        assert_eq!(m.topics_with_message_count[0].topic_metadata.offered_qos_raw(), "- depth: 0\n");
    }

    #[test]
    fn empty_file_list_is_an_error_naming_the_file() {
        let text = "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: sqlite3\n";
        let err = parse(text, Path::new("/x/metadata.yaml")).unwrap_err().to_string();
        assert!(err.contains("/x/metadata.yaml") && err.contains("relative_file_paths"), "{err}");
    }
}
