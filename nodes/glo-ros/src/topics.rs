//! The topic table: every topic of the suite, one row each (`topic_table!` below): its name,
//! message type and QoS. The nodes, the recorder and the plots take all three from here.
//!
//! Names are relative to a suite namespace (`--namespace`, default `/`): `/eds`, `/gains`,
//! `/association`, `/metrics`, `/heartbeat` and, per UAV N, `/uavN/pose`, `/uavN/status`,
//! `/uavN/neighbours`, `/uavN/associated_eds`, `/uavN/setpoint`, `/uavN/lora_config`,
//! `/uavN/gateway_heartbeat`, `/uavN/vehicle_pose`. `/clock` is always global, as
//! ROS 2 expects. On the wire (DDS) ROS 2 prefixes `rt`: `rt/uav0/pose`. The QoS of each kind
//! is documented in `qos`.
//!
//! A node asks for a topic by its row, `topics.pose(u)`, and gets a [`Topic<M>`] whose Rust
//! type is the row's message type: a node cannot publish or subscribe a topic with another type
//! or another QoS than the table's. A tool that handles every topic (the recorder) iterates
//! [`Topics::all`]; one that reads a bag finds the namespace it was recorded under with
//! [`Topics::infer_namespace`].

use std::marker::PhantomData;

use glo_msgs::geometry_msgs::{PoseArray, PoseStamped};
use glo_msgs::glo_msgs::{
    AssociatedEds, Association, EdPositions, GainMatrix, Heartbeat, LoraConfig, StepMetrics,
    UavStatus,
};
use glo_msgs::rosgraph_msgs::Clock;
use ros2_client::names::NameError;
use ros2_client::{Name, QosProfile};

use crate::msg::{MsgType, SuiteMessage};
use crate::qos::QosKind;
use crate::{Error, Result};

/// Where a topic of the table lives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Scope {
    /// At the root, whatever the suite namespace (`/clock`).
    Global,
    /// Under the suite namespace: `<ns>/base`.
    Suite,
    /// One per UAV N: `<ns>/uavN/base`.
    Uav,
}

/// One row of the topic table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Row {
    /// The base name, e.g. `pose`.
    pub base: &'static str,
    /// Where it lives.
    pub scope: Scope,
    /// Its message type.
    pub ty: MsgType,
    /// Its QoS.
    pub qos: QosKind,
}

macro_rules! topic_table {
    (
        global { $($(#[$gdoc:meta])* $gkey:ident: $gbase:literal, $gty:ty, $gqos:ident;)* }
        suite { $($(#[$sdoc:meta])* $skey:ident: $sbase:literal, $sty:ty, $sqos:ident;)* }
        uav { $($(#[$udoc:meta])* $ukey:ident: $ubase:literal, $uty:ty, $uqos:ident;)* }
    ) => {
        /// Every topic of the suite, in the order of docs/node-suite.md's topic graph: the global and suite topics, then
        /// those of each UAV.
        pub const TABLE: &[Row] = &[
            $(Row { base: $gbase, scope: Scope::Global, ty: <$gty as SuiteMessage>::TYPE, qos: QosKind::$gqos },)*
            $(Row { base: $sbase, scope: Scope::Suite, ty: <$sty as SuiteMessage>::TYPE, qos: QosKind::$sqos },)*
            $(Row { base: $ubase, scope: Scope::Uav, ty: <$uty as SuiteMessage>::TYPE, qos: QosKind::$uqos },)*
        ];

        impl Topics {
            $(
                $(#[$gdoc])*
                pub fn $gkey(&self) -> Topic<$gty> {
                    self.typed(Scope::Global, $gbase, QosKind::$gqos, 0)
                }
            )*
            $(
                $(#[$sdoc])*
                pub fn $skey(&self) -> Topic<$sty> {
                    self.typed(Scope::Suite, $sbase, QosKind::$sqos, 0)
                }
            )*
            $(
                $(#[$udoc])*
                pub fn $ukey(&self, u: usize) -> Topic<$uty> {
                    self.typed(Scope::Uav, $ubase, QosKind::$uqos, u)
                }
            )*
        }
    };
}

topic_table! {
    global {
        /// `/clock`, rosgraph_msgs/Clock: sim time (global, never namespaced); clock QoS.
        clock: "clock", Clock, Clock;
    }
    suite {
        /// `/eds`, glo_msgs/EdPositions: the ED layout, sent once; latched.
        eds: "eds", EdPositions, Latched;
        /// `/gains`, glo_msgs/GainMatrix: G[t], dB, U x V; bulk step QoS.
        gains: "gains", GainMatrix, BulkStep;
        /// `/association`, glo_msgs/Association: A[t]; bulk step QoS.
        association: "association", Association, BulkStep;
        /// `/metrics`, glo_msgs/StepMetrics; step QoS.
        metrics: "metrics", StepMetrics, Step;
        /// `/heartbeat`, glo_msgs/Heartbeat: the sim's and the association node's sign of
        /// life, every 100 ms; heartbeat QoS.
        heartbeat: "heartbeat", Heartbeat, Heartbeat;
    }
    uav {
        /// `/uavN/pose`, geometry_msgs/PoseStamped (frame `map`); step QoS.
        pose: "pose", PoseStamped, Step;
        /// `/uavN/neighbours`, geometry_msgs/PoseArray (frame `map`): what UAV N senses of the
        /// other UAVs at step t, those within its sensing radius plus one step of flight, in UAV
        /// index order (the gateway keeps those within the radius of its own pose); step QoS.
        neighbours: "neighbours", PoseArray, Step;
        /// `/uavN/status`, glo_msgs/UavStatus; step QoS.
        status: "status", UavStatus, Step;
        /// `/uavN/associated_eds`, glo_msgs/AssociatedEds: gateway N's share of A[t]; step QoS.
        associated_eds: "associated_eds", AssociatedEds, Step;
        /// `/uavN/setpoint`, geometry_msgs/PoseStamped (frame `map`); step QoS.
        setpoint: "setpoint", PoseStamped, Step;
        /// `/uavN/lora_config`, glo_msgs/LoraConfig: SF and TP dBm; step QoS.
        lora_config: "lora_config", LoraConfig, Step;
        /// `/uavN/gateway_heartbeat`, glo_msgs/Heartbeat: gateway N's sign of life, every 100 ms, to
        /// the sim only (a gateway needs no other gateway's: on one `/heartbeat` every node
        /// would read every node's, (U + 2)^2 samples a period); heartbeat QoS.
        gateway_heartbeat: "gateway_heartbeat", Heartbeat, Heartbeat;
        /// `/uavN/vehicle_pose`, geometry_msgs/PoseStamped (ENU about the vehicle's local
        /// origin, frame `map`): where UAV N's vehicle is, as its autopilot's ROS driver says
        /// (remap it onto MAVROS's `local_position/pose`); read by the sim with
        /// `--vehicle-source ros-pose`; sensor QoS.
        vehicle_pose: "vehicle_pose", PoseStamped, Sensor;
    }
}

/// A topic's ROS 2 namespace and base name (`Name::new(namespace, base)`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicName {
    /// `/` or `/a/b` (no trailing slash).
    pub namespace: String,
    /// The last component, e.g. `pose`.
    pub base: String,
}

impl TopicName {
    /// The name of a fully qualified topic: `/uav0/pose` -> (`/uav0`, `pose`).
    pub fn parse(topic: &str) -> Result<TopicName> {
        let Some(rest) = topic.strip_prefix('/') else {
            return Err(Error::NotQualified(topic.to_string()));
        };
        let (namespace, base) = match rest.rsplit_once('/') {
            Some((ns, base)) => (format!("/{ns}"), base.to_string()),
            None => ("/".to_string(), rest.to_string()),
        };
        Ok(TopicName { namespace, base })
    }
    /// The ros2-client name.
    pub fn name(&self) -> Result<Name, NameError> {
        Name::new(&self.namespace, &self.base)
    }
    /// The fully qualified ROS 2 name, e.g. `/uav0/pose`.
    pub fn ros(&self) -> String {
        join(&self.namespace, &self.base)
    }
    /// The DDS topic name, e.g. `rt/uav0/pose`.
    pub fn dds(&self) -> String {
        format!("rt{}", self.ros())
    }
}

/// `ns/base`, with the root namespace `/` giving `/base`.
fn join(ns: &str, base: &str) -> String {
    if ns == "/" {
        format!("/{base}")
    } else {
        format!("{ns}/{base}")
    }
}

/// A topic of the table with its Rust message type `M`: name and QoS.
pub struct Topic<M> {
    /// Its name under the suite namespace.
    pub name: TopicName,
    /// The table's QoS for it.
    pub qos: QosProfile,
    ty: PhantomData<fn() -> M>,
}

impl<M> Clone for Topic<M> {
    fn clone(&self) -> Self {
        Topic {
            name: self.name.clone(),
            qos: self.qos.clone(),
            ty: PhantomData,
        }
    }
}

impl<M> std::fmt::Debug for Topic<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Topic")
            .field("name", &self.name)
            .field("qos", &self.qos)
            .finish()
    }
}

impl<M: SuiteMessage> Topic<M> {
    /// The fully qualified ROS 2 name, e.g. `/uav0/pose`.
    pub fn ros(&self) -> String {
        self.name.ros()
    }
    /// The DDS topic name, e.g. `rt/uav0/pose`.
    pub fn dds(&self) -> String {
        self.name.dds()
    }
    /// The same topic with its type as a runtime tag.
    pub fn erased(&self) -> AnyTopic {
        AnyTopic {
            name: self.name.clone(),
            ty: M::TYPE,
            qos: self.qos.clone(),
        }
    }
}

/// A topic of the table with its message type as a runtime tag (for tools that handle every
/// topic, such as the recorder).
#[derive(Debug, Clone)]
pub struct AnyTopic {
    /// Its name under the suite namespace.
    pub name: TopicName,
    /// Its message type.
    pub ty: MsgType,
    /// The QoS the suite's writer offers (and a reader of the whole mission requests).
    pub qos: QosProfile,
}

/// Where a fully qualified name sits in the table.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Resolved {
    /// The suite namespace it is under (`None` for a global topic).
    pub namespace: Option<String>,
    /// Its row.
    pub row: Row,
    /// The UAV of a per-UAV topic.
    pub uav: Option<usize>,
}

/// The suite's topics under one namespace, for a mission of `steps` steps (the depth of the
/// step QoS).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topics {
    /// The suite namespace, `/` or `/a/b` (no trailing slash).
    pub namespace: String,
    /// The mission's number of steps T.
    pub steps: usize,
    /// Remapping rules, fully qualified `from` -> `to` (see [`Topics::with_remaps`]).
    remaps: Vec<(String, TopicName)>,
}

/// A ROS 2 remapping rule `FROM:=TO` (`--ros-args -r FROM:=TO`): the topic named FROM is used
/// under the name TO. Names are fully qualified (`/uav0/setpoint`) or relative to the suite
/// namespace (`uav0/setpoint`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Remap {
    pub from: String,
    pub to: String,
}

impl std::str::FromStr for Remap {
    type Err = String;

    /// Parses `FROM:=TO`; refuses what ROS 2 allows but the suite does not (node-targeted
    /// rules `node:FROM:=TO`, private `~` names, the special `__node`/`__ns` keys, which have
    /// their own flags).
    fn from_str(rule: &str) -> std::result::Result<Remap, String> {
        let Some((from, to)) = rule.split_once(":=") else {
            return Err(format!("remapping rule `{rule}` is not FROM:=TO"));
        };
        if from.is_empty() || to.is_empty() {
            return Err(format!("remapping rule `{rule}` has an empty side"));
        }
        if from.contains(':') {
            return Err(format!(
                "remapping rule `{rule}`: node-targeted rules (node:FROM:=TO) are not supported"
            ));
        }
        if from.starts_with("__") {
            return Err(format!(
                "remapping rule `{rule}`: {from} is not supported (use --namespace for the namespace)"
            ));
        }
        if from.starts_with('~') || to.starts_with('~') {
            return Err(format!(
                "remapping rule `{rule}`: private names (~) are not supported"
            ));
        }
        Ok(Remap {
            from: from.to_string(),
            to: to.to_string(),
        })
    }
}

impl Topics {
    /// The topics under `namespace` (`""` or `/` for the root) of a mission of `steps` steps;
    /// refuses a malformed namespace.
    pub fn new(namespace: &str, steps: usize) -> Result<Topics> {
        let ns = namespace.trim_end_matches('/');
        let ns = if ns.is_empty() {
            "/".to_string()
        } else if ns.starts_with('/') {
            ns.to_string()
        } else {
            format!("/{ns}")
        };
        // Validate once, with a real topic under it.
        Name::new(&ns, "eds").map_err(|source| Error::Namespace {
            namespace: namespace.to_string(),
            source,
        })?;
        Ok(Topics {
            namespace: ns,
            steps,
            remaps: Vec::new(),
        })
    }

    /// These topics with the remapping rules `remaps` applied (the first rule that names a
    /// topic wins, as in ROS 2); refuses a rule whose names are malformed.
    pub fn with_remaps(mut self, remaps: &[Remap]) -> Result<Topics> {
        for r in remaps {
            let qualify = |n: &str| {
                let q = if n.starts_with('/') {
                    n.to_string()
                } else {
                    join(&self.namespace, n)
                };
                let name = TopicName::parse(q.trim_end_matches('/'))?;
                name.name().map_err(|source| Error::TopicName {
                    topic: format!("{q} (in the remapping rule {}:={})", r.from, r.to),
                    source,
                })?;
                Ok::<TopicName, Error>(name)
            };
            let from = qualify(&r.from)?.ros();
            let to = qualify(&r.to)?;
            if !self.remaps.iter().any(|(f, _)| *f == from) {
                self.remaps.push((from, to));
            }
        }
        Ok(self)
    }

    /// The namespace of UAV `u`: `<ns>/uav<u>`.
    pub fn uav_namespace(&self, u: usize) -> String {
        join(&self.namespace, &format!("uav{u}"))
    }

    /// The name of `row` (for UAV `u` when the row is per UAV).
    pub fn name_of(&self, row: &Row, u: usize) -> TopicName {
        self.name_in(row.scope, row.base, u)
    }

    fn name_in(&self, scope: Scope, base: &str, u: usize) -> TopicName {
        let namespace = match scope {
            Scope::Global => "/".to_string(),
            Scope::Suite => self.namespace.clone(),
            Scope::Uav => self.uav_namespace(u),
        };
        let name = TopicName {
            namespace,
            base: base.to_string(),
        };
        match self.remaps.iter().find(|(from, _)| *from == name.ros()) {
            Some((_, to)) => to.clone(),
            None => name,
        }
    }

    fn typed<M: SuiteMessage>(&self, scope: Scope, base: &str, qos: QosKind, u: usize) -> Topic<M> {
        Topic {
            name: self.name_in(scope, base, u),
            qos: qos.profile(self.steps),
            ty: PhantomData,
        }
    }

    /// Every topic of the table for `uavs` UAVs, in the table's order: the global and suite
    /// topics, then per UAV its topics.
    pub fn all(&self, uavs: usize) -> Vec<AnyTopic> {
        let any = |row: &Row, u: usize| AnyTopic {
            name: self.name_of(row, u),
            ty: row.ty,
            qos: row.qos.profile(self.steps),
        };
        let mut v: Vec<AnyTopic> = TABLE
            .iter()
            .filter(|r| r.scope != Scope::Uav)
            .map(|r| any(r, 0))
            .collect();
        for u in 0..uavs {
            v.extend(
                TABLE
                    .iter()
                    .filter(|r| r.scope == Scope::Uav)
                    .map(|r| any(r, u)),
            );
        }
        v
    }

    /// Where the fully qualified name `topic` of type `type_name` (`pkg/msg/Name`) sits in the
    /// table, under any namespace; `None` when no row has that base name and type.
    pub fn resolve(topic: &str, type_name: &str) -> Option<Resolved> {
        let ty = MsgType::from_ros_name(type_name)?;
        let name = TopicName::parse(topic).ok()?;
        let row = *TABLE.iter().find(|r| r.base == name.base && r.ty == ty)?;
        let (namespace, uav) = match row.scope {
            Scope::Global => (name.namespace == "/").then_some((None, None))?,
            Scope::Suite => (Some(name.namespace), None),
            Scope::Uav => {
                let (parent, last) = match name.namespace.rsplit_once('/') {
                    Some(("", last)) => ("/".to_string(), last),
                    Some((parent, last)) => (parent.to_string(), last),
                    None => return None,
                };
                let n = last.strip_prefix("uav")?;
                let canonical = n == "0" || !n.starts_with('0');
                if n.is_empty() || !canonical || !n.bytes().all(|b| b.is_ascii_digit()) {
                    return None;
                }
                (Some(parent), Some(n.parse().ok()?))
            }
        };
        Some(Resolved {
            namespace,
            row,
            uav,
        })
    }

    /// The one suite namespace that the topics `(name, type)` were published under (a bag's
    /// channels): `None` when none of them is a topic of the table (global topics say nothing),
    /// an error naming them when they come from several namespaces.
    pub fn infer_namespace<'a>(
        topics: impl IntoIterator<Item = (&'a str, &'a str)>,
    ) -> Result<Option<String>> {
        let mut found = std::collections::BTreeSet::new();
        for (name, ty) in topics {
            if let Some(Resolved {
                namespace: Some(ns),
                ..
            }) = Topics::resolve(name, ty)
            {
                found.insert(ns);
            }
        }
        match found.len() {
            0 => Ok(None),
            1 => Ok(found.pop_first()),
            _ => Err(Error::Namespaces(found.into_iter().collect())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::qos;

    #[test]
    fn names_follow_ros2_conventions() {
        let t = Topics::new("", 400).unwrap();
        assert_eq!(t.pose(0).ros(), "/uav0/pose");
        assert_eq!(t.pose(0).dds(), "rt/uav0/pose");
        assert_eq!(t.gains().ros(), "/gains");
        let t = Topics::new("glo/", 400).unwrap();
        assert_eq!(t.setpoint(3).ros(), "/glo/uav3/setpoint");
        assert_eq!(t.clock().ros(), "/clock");
        assert!(Topics::new("/bad name", 400).is_err());
    }

    #[test]
    fn remapping_rules_rename_topics_as_ros_2_does() {
        let r = |s: &str| s.parse::<Remap>();
        let t = Topics::new("/glo", 400)
            .unwrap()
            .with_remaps(&[
                r("/glo/uav0/setpoint:=/uav0/mavros/setpoint_position/local").unwrap(),
                // Relative names are under the suite namespace.
                r("uav1/setpoint:=uav1/sp").unwrap(),
                r("/clock:=/sim/clock").unwrap(),
                // A later rule for the same topic does not override the first.
                r("/glo/uav0/setpoint:=/other").unwrap(),
            ])
            .unwrap();
        assert_eq!(t.setpoint(0).ros(), "/uav0/mavros/setpoint_position/local");
        assert_eq!(
            t.setpoint(0).dds(),
            "rt/uav0/mavros/setpoint_position/local"
        );
        assert_eq!(t.setpoint(1).ros(), "/glo/uav1/sp");
        assert_eq!(t.clock().ros(), "/sim/clock");
        // Everything else keeps its name, and the table's QoS stays with the topic.
        assert_eq!(t.pose(0).ros(), "/glo/uav0/pose");
        assert_eq!(
            t.setpoint(0).qos,
            Topics::new("/", 400).unwrap().setpoint(0).qos
        );
        assert_eq!(
            t.all(2)
                .iter()
                .filter(|a| a.name.ros().contains("mavros"))
                .count(),
            1
        );
        // Malformed and unsupported rules are named.
        for (bad, why) in [
            ("/a", "not FROM:=TO"),
            (":=/b", "empty side"),
            ("gateway:/a:=/b", "node-targeted"),
            ("__ns:=/x", "use --namespace"),
            ("~/a:=/b", "private names"),
        ] {
            let e = r(bad).unwrap_err();
            assert!(e.contains(why), "{bad}: {e}");
        }
        let e = Topics::new("/", 400)
            .unwrap()
            .with_remaps(&[r("/uav0/setpoint:=/bad name").unwrap()])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("/bad name") && e.contains("remapping rule"),
            "{e}"
        );
    }

    #[test]
    fn topics_split_into_namespace_and_name() {
        let p = |s: &str| TopicName::parse(s).map(|n| (n.namespace, n.base));
        assert_eq!(p("/clock").unwrap(), ("/".into(), "clock".into()));
        assert_eq!(
            p("/glo/uav1/pose").unwrap(),
            ("/glo/uav1".into(), "pose".into())
        );
        assert!(p("uav0/pose").is_err());
    }

    #[test]
    fn the_table_gives_each_topic_its_type_and_qos() {
        let t = Topics::new("/", 400).unwrap();
        let all = t.all(2);
        let names: Vec<String> = all.iter().map(|a| a.name.ros()).collect();
        assert_eq!(
            names,
            [
                "/clock",
                "/eds",
                "/gains",
                "/association",
                "/metrics",
                "/heartbeat",
                "/uav0/pose",
                "/uav0/neighbours",
                "/uav0/status",
                "/uav0/associated_eds",
                "/uav0/setpoint",
                "/uav0/lora_config",
                "/uav0/gateway_heartbeat",
                "/uav0/vehicle_pose",
                "/uav1/pose",
                "/uav1/neighbours",
                "/uav1/status",
                "/uav1/associated_eds",
                "/uav1/setpoint",
                "/uav1/lora_config",
                "/uav1/gateway_heartbeat",
                "/uav1/vehicle_pose",
            ]
        );
        // The typed accessors and the runtime list agree, name, type and QoS.
        let typed = [
            t.clock().erased(),
            t.eds().erased(),
            t.gains().erased(),
            t.association().erased(),
            t.metrics().erased(),
            t.heartbeat().erased(),
            t.pose(1).erased(),
            t.neighbours(1).erased(),
            t.status(1).erased(),
            t.associated_eds(1).erased(),
            t.setpoint(1).erased(),
            t.lora_config(1).erased(),
            t.gateway_heartbeat(1).erased(),
            t.vehicle_pose(1).erased(),
        ];
        for x in typed {
            let a = all.iter().find(|a| a.name == x.name).unwrap();
            assert_eq!((a.ty, &a.qos), (x.ty, &x.qos), "{}", a.name.ros());
        }
        assert_eq!(t.clock().qos, qos::clock());
        assert_eq!(t.eds().qos, qos::latched());
        assert_eq!(t.setpoint(0).qos, qos::step(400));
        assert_eq!(t.setpoint(0).erased().ty, MsgType::PoseStamped);
        assert_eq!(t.lora_config(0).erased().ty, MsgType::LoraConfig);
        assert_eq!(t.heartbeat().qos, qos::heartbeat());
        assert_eq!(t.heartbeat().erased().ty, MsgType::Heartbeat);
        assert_eq!(t.vehicle_pose(0).qos, qos::sensor());
        assert_eq!(t.neighbours(0).erased().ty, MsgType::PoseArray);
        assert_eq!(t.neighbours(0).qos, qos::step(400));
        // The history is bounded by what a node needs, not by the mission's length.
        assert_eq!(t.gains().qos, qos::bulk_step(400));
        assert_eq!(t.association().qos, qos::bulk_step(400));
        assert_eq!(qos::step(400), qos::step(100_000));
        assert_eq!(
            (
                qos::step_depth(5),
                qos::step_depth(400),
                qos::bulk_step_depth(5),
                qos::bulk_step_depth(400)
            ),
            (6, 64, 6, 8)
        );
        assert_eq!(t.gateway_heartbeat(3).ros(), "/uav3/gateway_heartbeat");
        assert_eq!(t.gateway_heartbeat(3).qos, qos::heartbeat());
    }

    #[test]
    fn names_resolve_back_to_their_rows_under_any_namespace() {
        for ns in ["/", "/glo", "/a/uav3"] {
            let t = Topics::new(ns, 10).unwrap();
            for a in t.all(12) {
                let r = Topics::resolve(&a.name.ros(), &a.ty.ros_name()).unwrap();
                assert_eq!(r.row.ty, a.ty);
                if r.row.scope == Scope::Global {
                    assert_eq!(r.namespace, None);
                } else {
                    assert_eq!(r.namespace.as_deref(), Some(t.namespace.as_str()));
                }
                assert_eq!(t.name_of(&r.row, r.uav.unwrap_or(0)), a.name);
            }
        }
        // A known name with another type, an unknown name, a malformed UAV: not the table's.
        assert_eq!(Topics::resolve("/eds", "glo_msgs/msg/GainMatrix"), None);
        assert_eq!(Topics::resolve("/foo", "glo_msgs/msg/EdPositions"), None);
        assert_eq!(
            Topics::resolve("/uavx/pose", "geometry_msgs/msg/PoseStamped"),
            None
        );
        assert_eq!(
            Topics::resolve("/uav01/pose", "geometry_msgs/msg/PoseStamped"),
            None
        );
        assert_eq!(
            Topics::resolve("/glo/clock", "rosgraph_msgs/msg/Clock"),
            None
        );
    }

    #[test]
    fn a_namespace_is_inferred_from_topics_or_refused_when_there_are_several() {
        let of = |ns: &str| {
            Topics::new(ns, 10)
                .unwrap()
                .all(2)
                .into_iter()
                .map(|a| (a.name.ros(), a.ty.ros_name()))
                .collect::<Vec<_>>()
        };
        let pairs = |v: &[(String, String)]| {
            Topics::infer_namespace(v.iter().map(|(a, b)| (a.as_str(), b.as_str())))
        };
        assert_eq!(pairs(&of("/")).unwrap().as_deref(), Some("/"));
        assert_eq!(pairs(&of("/fleet/a")).unwrap().as_deref(), Some("/fleet/a"));
        // Only /clock: nothing to tell the namespace by.
        assert_eq!(pairs(&of("/")[..1]).unwrap(), None);
        let mut both = of("/a");
        both.extend(of("/b"));
        let e = pairs(&both).unwrap_err().to_string();
        assert!(e.contains("/a, /b"), "{e}");
    }
}
