//! `metadata.yaml`, the rosbag2 bag description, and the offered QoS profiles it stores per
//! topic, in the layouts of rosbag2 metadata versions 8 and 9.
//!
//! Version 8 (Iron's; read by Humble, Iron, Jazzy and later) stores a topic's
//! `offered_qos_profiles` as one string holding a YAML list whose enums are the rmw integers
//! (history 1 = keep_last, reliability 1 = reliable / 2 = best_effort, durability
//! 1 = transient_local / 2 = volatile, liveliness 1 = automatic). Version 9 (Jazzy's) stores the
//! list itself, enums as lower-case names. Humble's parser reads the field as a string and fails
//! on version 9's list ("yaml-cpp: bad conversion", rosbag2 issue 2013), so GLo writes version 8
//! unless asked for 9. Infinite durations are rmw's `RMW_DURATION_INFINITE`,
//! `{sec: 9223372036, nsec: 854775807}`.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use ros2_client::qos::{Durability, History, Liveliness, Reliability};
use ros2_client::QosProfile;
use serde::{Deserialize, Serialize};

/// The rosbag2 metadata versions GLo writes.
pub const VERSIONS: [u32; 2] = [8, 9];
/// The version written by default: the newest one that Humble still reads.
pub const DEFAULT_VERSION: u32 = 8;
/// The newest version GLo reads.
pub const MAX_READ_VERSION: u32 = 9;

/// rmw's infinite duration (`RMW_DURATION_INFINITE`) as rosbag2 writes it.
pub const INFINITE: QosTime = QosTime {
    sec: 9_223_372_036,
    nsec: 854_775_807,
};

/// A duration of a QoS policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct QosTime {
    pub sec: i64,
    pub nsec: u64,
}

impl QosTime {
    fn of(d: Option<Duration>) -> QosTime {
        match d {
            None => INFINITE,
            Some(d) => QosTime {
                sec: d.as_secs() as i64,
                nsec: u64::from(d.subsec_nanos()),
            },
        }
    }
    /// `None` for infinite (or unset, `{0, 0}`, which rmw reads as the default: infinite).
    fn duration(&self) -> Option<Duration> {
        if *self == INFINITE || (self.sec == 0 && self.nsec == 0) || self.sec < 0 {
            None
        } else {
            Some(Duration::new(
                self.sec as u64,
                self.nsec.min(999_999_999) as u32,
            ))
        }
    }
}

/// One offered QoS profile, field for field as rosbag2 stores it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OfferedQos {
    /// rmw history: 0 system default, 1 keep_last, 2 keep_all, 3 unknown.
    pub history: u8,
    pub depth: u64,
    /// rmw reliability: 0 system default, 1 reliable, 2 best_effort, 3 unknown.
    pub reliability: u8,
    /// rmw durability: 0 system default, 1 transient_local, 2 volatile, 3 unknown.
    pub durability: u8,
    pub deadline: QosTime,
    pub lifespan: QosTime,
    /// rmw liveliness: 0 system default, 1 automatic, 3 manual_by_topic, 4 unknown.
    pub liveliness: u8,
    pub liveliness_lease_duration: QosTime,
    pub avoid_ros_namespace_conventions: bool,
}

const HISTORY: &[(u8, &str)] = &[
    (0, "system_default"),
    (1, "keep_last"),
    (2, "keep_all"),
    (3, "unknown"),
];
const RELIABILITY: &[(u8, &str)] = &[
    (0, "system_default"),
    (1, "reliable"),
    (2, "best_effort"),
    (3, "unknown"),
    (4, "best_available"),
];
const DURABILITY: &[(u8, &str)] = &[
    (0, "system_default"),
    (1, "transient_local"),
    (2, "volatile"),
    (3, "unknown"),
    (4, "best_available"),
];
const LIVELINESS: &[(u8, &str)] = &[
    (0, "system_default"),
    (1, "automatic"),
    (2, "manual_by_node"),
    (3, "manual_by_topic"),
    (4, "unknown"),
    (5, "best_available"),
];

fn name_of(table: &[(u8, &'static str)], code: u8) -> &'static str {
    table
        .iter()
        .find(|(c, _)| *c == code)
        .map_or("unknown", |(_, n)| n)
}

/// A QoS enum as stored: an rmw integer (version <= 8) or a name (version 9).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(untagged)]
enum EnumValue {
    Code(i64),
    Name(String),
}

impl EnumValue {
    fn code(&self, table: &[(u8, &str)], what: &str) -> Result<u8> {
        match self {
            EnumValue::Code(c) => u8::try_from(*c)
                .ok()
                .filter(|c| table.iter().any(|(k, _)| k == c))
                .with_context(|| format!("QoS {what} {c} is no rmw value")),
            EnumValue::Name(n) => table
                .iter()
                .find(|(_, k)| k.eq_ignore_ascii_case(n))
                .map(|(c, _)| *c)
                .with_context(|| format!("QoS {what} `{n}` is no rmw value")),
        }
    }
}

/// The stored form of one profile.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct QosDict {
    history: EnumValue,
    depth: u64,
    reliability: EnumValue,
    durability: EnumValue,
    deadline: QosTime,
    lifespan: QosTime,
    liveliness: EnumValue,
    liveliness_lease_duration: QosTime,
    avoid_ros_namespace_conventions: bool,
}

impl OfferedQos {
    /// The profile a ros2-client writer with `qos` offers.
    pub fn from_profile(qos: &QosProfile) -> OfferedQos {
        let (history, depth) = match qos.history {
            History::KeepLast { depth } => (1, depth as u64),
            History::KeepAll => (2, 0),
        };
        OfferedQos {
            history,
            depth,
            reliability: match qos.reliability {
                Reliability::Reliable { .. } => 1,
                Reliability::BestEffort => 2,
            },
            durability: match qos.durability {
                Durability::TransientLocal => 1,
                Durability::Volatile => 2,
            },
            deadline: QosTime::of(qos.deadline),
            lifespan: QosTime::of(qos.lifespan),
            liveliness: match qos.liveliness {
                Liveliness::Automatic => 1,
                Liveliness::ManualByTopic => 3,
            },
            liveliness_lease_duration: QosTime::of(qos.liveliness_lease),
            avoid_ros_namespace_conventions: false,
        }
    }

    /// A ros2-client profile that offers this one (what a replaying publisher uses); `depth`
    /// stands in for an unknown or zero history depth.
    pub fn to_profile(&self, depth: usize) -> QosProfile {
        let mut p = QosProfile::publisher_default();
        p.reliability = if self.reliability == 2 {
            Reliability::BestEffort
        } else {
            p.reliability
        };
        p.durability = if self.durability == 1 {
            Durability::TransientLocal
        } else {
            Durability::Volatile
        };
        p.history = match (self.history, self.depth) {
            (2, _) => History::KeepAll,
            (1, d) if d > 0 => History::KeepLast { depth: d as usize },
            _ => History::KeepLast {
                depth: depth.max(1),
            },
        };
        p.deadline = self.deadline.duration();
        p.lifespan = self.lifespan.duration();
        p.liveliness = if self.liveliness == 3 {
            Liveliness::ManualByTopic
        } else {
            Liveliness::Automatic
        };
        p.liveliness_lease = self.liveliness_lease_duration.duration();
        p
    }

    fn dict(&self, version: u32) -> QosDict {
        let e = |table: &[(u8, &'static str)], c: u8| {
            if version >= 9 {
                EnumValue::Name(name_of(table, c).to_string())
            } else {
                EnumValue::Code(i64::from(c))
            }
        };
        QosDict {
            history: e(HISTORY, self.history),
            depth: self.depth,
            reliability: e(RELIABILITY, self.reliability),
            durability: e(DURABILITY, self.durability),
            deadline: self.deadline,
            lifespan: self.lifespan,
            liveliness: e(LIVELINESS, self.liveliness),
            liveliness_lease_duration: self.liveliness_lease_duration,
            avoid_ros_namespace_conventions: self.avoid_ros_namespace_conventions,
        }
    }

    fn from_dict(d: &QosDict) -> Result<OfferedQos> {
        Ok(OfferedQos {
            history: d.history.code(HISTORY, "history")?,
            depth: d.depth,
            reliability: d.reliability.code(RELIABILITY, "reliability")?,
            durability: d.durability.code(DURABILITY, "durability")?,
            deadline: d.deadline,
            lifespan: d.lifespan,
            liveliness: d.liveliness.code(LIVELINESS, "liveliness")?,
            liveliness_lease_duration: d.liveliness_lease_duration,
            avoid_ros_namespace_conventions: d.avoid_ros_namespace_conventions,
        })
    }
}

/// Profiles as the YAML text that version `version` stores (in metadata.yaml for version <= 8,
/// and in the MCAP channel's `offered_qos_profiles` entry for every version); empty for none.
pub fn qos_to_yaml(profiles: &[OfferedQos], version: u32) -> String {
    if profiles.is_empty() {
        return String::new();
    }
    let dicts: Vec<QosDict> = profiles.iter().map(|p| p.dict(version)).collect();
    serde_norway::to_string(&dicts)
        .expect("QoS dictionaries serialize")
        .trim_end()
        .to_string()
}

/// Profiles from their stored YAML text (either version's enums).
pub fn qos_from_yaml(text: &str) -> Result<Vec<OfferedQos>> {
    if text.trim().is_empty() {
        return Ok(Vec::new());
    }
    let dicts: Vec<QosDict> =
        serde_norway::from_str(text).context("offered_qos_profiles is not a list of profiles")?;
    dicts.iter().map(OfferedQos::from_dict).collect()
}

/// `offered_qos_profiles` as stored in metadata.yaml: a string (version <= 8) or a list (9).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(untagged)]
enum StoredQos {
    Text(String),
    List(Vec<QosDict>),
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Nanoseconds {
    nanoseconds: u64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct SinceEpoch {
    nanoseconds_since_epoch: u64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct TopicMetadataYaml {
    name: String,
    #[serde(rename = "type")]
    type_name: String,
    serialization_format: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    offered_qos_profiles: Option<StoredQos>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    type_description_hash: Option<String>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct TopicWithCount {
    topic_metadata: TopicMetadataYaml,
    message_count: u64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct FileYaml {
    path: String,
    starting_time: SinceEpoch,
    duration: Nanoseconds,
    message_count: u64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct InfoYaml {
    version: u32,
    storage_identifier: String,
    duration: Nanoseconds,
    starting_time: SinceEpoch,
    message_count: u64,
    topics_with_message_count: Vec<TopicWithCount>,
    #[serde(default)]
    compression_format: String,
    #[serde(default)]
    compression_mode: String,
    relative_file_paths: Vec<String>,
    #[serde(default)]
    files: Vec<FileYaml>,
    #[serde(default)]
    custom_data: Option<BTreeMap<String, String>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    ros_distro: Option<String>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct MetadataYaml {
    rosbag2_bagfile_information: InfoYaml,
}

/// One topic of a bag.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    pub name: String,
    /// `pkg/msg/Name`.
    pub type_name: String,
    pub serialization_format: String,
    pub offered_qos: Vec<OfferedQos>,
    pub type_description_hash: String,
    pub message_count: u64,
}

/// What metadata.yaml says about a bag.
#[derive(Debug, Clone, PartialEq)]
pub struct BagMetadata {
    pub version: u32,
    pub storage_identifier: String,
    /// log_time of the first message, ns since the epoch.
    pub starting_time_ns: u64,
    /// last minus first log_time, ns.
    pub duration_ns: u64,
    pub message_count: u64,
    pub topics: Vec<TopicInfo>,
    pub relative_file_paths: Vec<String>,
    pub custom_data: BTreeMap<String, String>,
    pub ros_distro: String,
}

/// The `ros_distro` GLo's bags declare: the ROS 2 conventions ros2-client follows here.
pub const ROS_DISTRO: &str = "jazzy";

impl BagMetadata {
    /// The YAML text of metadata.yaml (rosbag2's layout for `self.version`).
    pub fn to_yaml(&self) -> Result<String> {
        if !VERSIONS.contains(&self.version) {
            bail!(
                "rosbag2 metadata version {} is not one GLo writes ({VERSIONS:?})",
                self.version
            );
        }
        let v = self.version;
        let info = InfoYaml {
            version: v,
            storage_identifier: self.storage_identifier.clone(),
            duration: Nanoseconds {
                nanoseconds: self.duration_ns,
            },
            starting_time: SinceEpoch {
                nanoseconds_since_epoch: self.starting_time_ns,
            },
            message_count: self.message_count,
            topics_with_message_count: self
                .topics
                .iter()
                .map(|t| TopicWithCount {
                    topic_metadata: TopicMetadataYaml {
                        name: t.name.clone(),
                        type_name: t.type_name.clone(),
                        serialization_format: t.serialization_format.clone(),
                        offered_qos_profiles: Some(if v >= 9 {
                            StoredQos::List(t.offered_qos.iter().map(|q| q.dict(v)).collect())
                        } else {
                            StoredQos::Text(qos_to_yaml(&t.offered_qos, v))
                        }),
                        type_description_hash: Some(t.type_description_hash.clone()),
                    },
                    message_count: t.message_count,
                })
                .collect(),
            compression_format: String::new(),
            compression_mode: String::new(),
            relative_file_paths: self.relative_file_paths.clone(),
            files: self
                .relative_file_paths
                .iter()
                .map(|p| FileYaml {
                    path: p.clone(),
                    starting_time: SinceEpoch {
                        nanoseconds_since_epoch: self.starting_time_ns,
                    },
                    duration: Nanoseconds {
                        nanoseconds: self.duration_ns,
                    },
                    message_count: self.message_count,
                })
                .collect(),
            custom_data: (!self.custom_data.is_empty()).then(|| self.custom_data.clone()),
            ros_distro: Some(self.ros_distro.clone()),
        };
        Ok(serde_norway::to_string(&MetadataYaml {
            rosbag2_bagfile_information: info,
        })?)
    }

    /// Parses metadata.yaml text (versions 1..=9); `origin` names it in errors.
    pub fn from_yaml(text: &str, origin: &str) -> Result<BagMetadata> {
        let m: MetadataYaml = serde_norway::from_str(text).with_context(|| {
            format!("{origin} is not rosbag2 metadata (rosbag2_bagfile_information)")
        })?;
        let i = m.rosbag2_bagfile_information;
        if i.version > MAX_READ_VERSION {
            bail!(
                "{origin}: rosbag2 metadata version {} is newer than GLo reads (<= {MAX_READ_VERSION})",
                i.version
            );
        }
        let topics = i
            .topics_with_message_count
            .into_iter()
            .map(|t| {
                let tm = t.topic_metadata;
                let offered_qos = match &tm.offered_qos_profiles {
                    None => Vec::new(),
                    Some(StoredQos::Text(s)) => qos_from_yaml(s)?,
                    Some(StoredQos::List(l)) => {
                        l.iter().map(OfferedQos::from_dict).collect::<Result<_>>()?
                    }
                };
                Ok(TopicInfo {
                    offered_qos,
                    name: tm.name,
                    type_name: tm.type_name,
                    serialization_format: tm.serialization_format,
                    type_description_hash: tm.type_description_hash.unwrap_or_default(),
                    message_count: t.message_count,
                })
            })
            .collect::<Result<Vec<_>>>()
            .with_context(|| format!("{origin}: a topic's offered_qos_profiles"))?;
        Ok(BagMetadata {
            version: i.version,
            storage_identifier: i.storage_identifier,
            starting_time_ns: i.starting_time.nanoseconds_since_epoch,
            duration_ns: i.duration.nanoseconds,
            message_count: i.message_count,
            topics,
            relative_file_paths: i.relative_file_paths,
            custom_data: i.custom_data.unwrap_or_default(),
            ros_distro: i.ros_distro.unwrap_or_default(),
        })
    }

    /// Reads `path` (a bag's metadata.yaml).
    pub fn read(path: &Path) -> Result<BagMetadata> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        BagMetadata::from_yaml(&text, &path.display().to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glo_ros::qos;

    fn sample(version: u32) -> BagMetadata {
        BagMetadata {
            version,
            storage_identifier: "mcap".into(),
            starting_time_ns: 1_700_000_000_123_456_789,
            duration_ns: 987_654_321,
            message_count: 402,
            topics: vec![
                TopicInfo {
                    name: "/uav0/pose".into(),
                    type_name: "geometry_msgs/msg/PoseStamped".into(),
                    serialization_format: "cdr".into(),
                    offered_qos: vec![OfferedQos::from_profile(&qos::step(400))],
                    type_description_hash: String::new(),
                    message_count: 401,
                },
                TopicInfo {
                    name: "/clock".into(),
                    type_name: "rosgraph_msgs/msg/Clock".into(),
                    serialization_format: "cdr".into(),
                    offered_qos: vec![OfferedQos::from_profile(&qos::clock())],
                    type_description_hash: String::new(),
                    message_count: 1,
                },
            ],
            relative_file_paths: vec!["bag_0.mcap".into()],
            custom_data: [("glo.seed".to_string(), "7".to_string())].into(),
            ros_distro: ROS_DISTRO.into(),
        }
    }

    #[test]
    fn the_suite_qos_is_stored_as_rosbag2_stores_it() {
        let step = OfferedQos::from_profile(&qos::step(400));
        assert_eq!(
            (step.history, step.depth, step.reliability, step.durability),
            (1, 64, 1, 1)
        );
        assert_eq!(step.deadline, INFINITE);
        let clock = OfferedQos::from_profile(&qos::clock());
        assert_eq!(
            (
                clock.history,
                clock.depth,
                clock.reliability,
                clock.durability
            ),
            (1, 1, 2, 2)
        );
        // Version 8: rmw integers; version 9: names. Both parse back to the same profile.
        let v8 = qos_to_yaml(std::slice::from_ref(&step), 8);
        assert!(v8.starts_with("- history: 1\n  depth: 64\n  reliability: 1\n  durability: 1\n"));
        assert!(
            v8.contains("deadline:\n    sec: 9223372036\n    nsec: 854775807\n"),
            "{v8}"
        );
        let v9 = qos_to_yaml(std::slice::from_ref(&clock), 9);
        assert!(
            v9.contains("reliability: best_effort\n  durability: volatile"),
            "{v9}"
        );
        assert_eq!(qos_from_yaml(&v8).unwrap(), vec![step.clone()]);
        assert_eq!(qos_from_yaml(&v9).unwrap(), vec![clock]);
        assert_eq!(step.to_profile(3), qos::step(400));
        assert!(qos_from_yaml("- history: 9\n").is_err());
    }

    #[test]
    fn metadata_round_trips_in_both_versions() {
        for v in VERSIONS {
            let m = sample(v);
            let text = m.to_yaml().unwrap();
            assert!(text.starts_with(&format!(
                "rosbag2_bagfile_information:\n  version: {v}\n  storage_identifier: mcap\n"
            )));
            assert_eq!(BagMetadata::from_yaml(&text, "test").unwrap(), m);
            let qos_line = text
                .lines()
                .find(|l| l.trim_start().starts_with("offered_qos_profiles:"))
                .unwrap();
            if v == 8 {
                // One YAML string (Humble reads the field as a string).
                assert!(!qos_line.trim_end().ends_with(':'), "{qos_line}");
            } else {
                // A YAML list on the following lines.
                assert!(qos_line.trim_end().ends_with(':'), "{qos_line}");
            }
        }
        assert!(sample(5).to_yaml().is_err());
    }

    #[test]
    fn bad_metadata_is_refused_with_the_file_named() {
        let e = BagMetadata::from_yaml("foo: 1", "x/metadata.yaml").unwrap_err();
        assert!(format!("{e:#}").contains("x/metadata.yaml"), "{e:#}");
        let mut text = sample(9).to_yaml().unwrap();
        text = text.replace("version: 9", "version: 10");
        let e = BagMetadata::from_yaml(&text, "y.yaml").unwrap_err();
        assert!(e.to_string().contains("version 10"), "{e}");
    }
}
