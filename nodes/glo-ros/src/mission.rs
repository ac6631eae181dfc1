//! Isolation of one mission from every other sample on its DDS domain.
//!
//! RustDDS has no partition QoS, so a mission is told apart by a key and by who sent what:
//!
//! - Every `glo_msgs` message carries `mission`, the [`MissionId`] the launcher chose (`glo
//!   mission` prints it; `--mission-id` sets it). A node takes a keyed sample only when the key
//!   is its own; any other is ignored and counted ([`Tally`]).
//! - The two standard messages, `geometry_msgs/PoseStamped` on `/uavN/pose` and
//!   `/uavN/setpoint`, have no room for a key. A node takes them only from a DDS participant
//!   that has sent it a keyed sample of its mission on the topic that vouches for them
//!   ([`Vouched`]): poses from the participant of the sim's `/gains` (association node) or
//!   `/uavN/status` (gateway), setpoints of UAV N from the participant of `/uavN/lora_config`
//!   (sim). A pose or setpoint that arrives before its voucher waits (a few per participant);
//!   one whose participant never vouches is dropped and counted.
//!
//! An orphan node of an earlier mission, a second mission on the same domain and a replayed bag
//! all carry another key, so none of their samples reach this mission; they show in the counts.

use std::collections::{BTreeMap, VecDeque};
use std::fmt;
use std::str::FromStr;

use glo_msgs::glo_msgs::{
    AssociatedEds, Association, EdPositions, GainMatrix, Heartbeat, LoraConfig, StepMetrics,
    UavStatus,
};
use ros2_client::MessageInfo;

/// A mission's id, the `mission` key of every `glo_msgs` sample; written as 16 hex digits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct MissionId(pub u64);

impl MissionId {
    /// A fresh id, unlikely to equal any other mission's: the process's randomly keyed hasher
    /// over the time and the process id.
    pub fn random() -> MissionId {
        use std::hash::{BuildHasher, Hasher};
        let mut h = std::collections::hash_map::RandomState::new().build_hasher();
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or_default();
        h.write_u128(now);
        h.write_u32(std::process::id());
        MissionId(h.finish())
    }
}

impl fmt::Display for MissionId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:016x}", self.0)
    }
}

/// Why a mission id does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "mission id `{0}`: expected 1 to 16 hex digits (e.g. 3f9a0c17d2b4e605), optionally after 0x"
)]
pub struct BadMissionId(pub String);

impl FromStr for MissionId {
    type Err = BadMissionId;
    /// 1 to 16 hex digits, optionally after `0x`.
    fn from_str(s: &str) -> Result<MissionId, BadMissionId> {
        let t = s.trim();
        let digits = t
            .strip_prefix("0x")
            .or_else(|| t.strip_prefix("0X"))
            .unwrap_or(t);
        if digits.is_empty() || digits.len() > 16 || !digits.bytes().all(|b| b.is_ascii_hexdigit())
        {
            return Err(BadMissionId(s.to_string()));
        }
        u64::from_str_radix(digits, 16)
            .map(MissionId)
            .map_err(|_| BadMissionId(s.to_string()))
    }
}

/// A message that carries the mission key.
pub trait Keyed {
    /// Its `mission` field.
    fn mission(&self) -> u64;
}

macro_rules! keyed {
    ($($t:ty),+) => {
        $(impl Keyed for $t {
            fn mission(&self) -> u64 {
                self.mission
            }
        })+
    };
}
keyed!(
    EdPositions,
    GainMatrix,
    Association,
    AssociatedEds,
    LoraConfig,
    UavStatus,
    StepMetrics,
    Heartbeat
);

/// The DDS participant a sample came from: the GUID prefix of its writer (the first 12 bytes
/// of the publisher GID; all writers of one participant share it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Participant(pub [u8; 12]);

impl Participant {
    /// The participant of the writer of a received sample.
    pub fn of(info: &MessageInfo) -> Participant {
        let g = info.publisher_gid();
        let mut p = [0u8; 12];
        p.copy_from_slice(&g.as_bytes()[..12]);
        Participant(p)
    }
}

impl fmt::Display for Participant {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for b in self.0 {
            write!(f, "{b:02x}")?;
        }
        Ok(())
    }
}

/// Why a sample was not taken, by kind (the columns of a [`Tally`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Dropped {
    /// It carried another mission's key.
    OtherMission,
    /// A pose or setpoint from a participant that never vouched for it with a keyed sample.
    Unvouched,
    /// It decoded and was of this mission, but failed validation against the scenario.
    Refused,
    /// A good answer for a step already flown (or older than one already taken).
    Stale,
    /// It did not decode.
    Undecodable,
}

/// Samples a node did not take, per topic and kind; logged at the first of each and in total
/// when the node stops, and part of the sim's mission summary.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
#[serde(transparent)]
pub struct Tally {
    counts: BTreeMap<String, BTreeMap<Dropped, u64>>,
}

impl Tally {
    /// Counts one dropped sample of `topic` and logs it: the first [`LOGGED`] of each topic and
    /// kind at warn, later ones at debug but for the 100th, 1000th, ... (with the count), so
    /// that a flood of hostile samples cannot flood the log.
    pub fn count(&mut self, topic: &str, kind: Dropped, why: &dyn fmt::Display) {
        let n = self
            .counts
            .entry(topic.to_string())
            .or_default()
            .entry(kind)
            .or_default();
        *n += 1;
        let n = *n;
        if n <= LOGGED || power_of_ten(n) {
            tracing::warn!(topic, ?kind, count = n, "{why}");
        } else {
            tracing::debug!(topic, ?kind, count = n, "{why}");
        }
    }
    /// How many samples of `topic` were dropped as `kind`.
    pub fn get(&self, topic: &str, kind: Dropped) -> u64 {
        self.counts
            .get(topic)
            .and_then(|c| c.get(&kind))
            .copied()
            .unwrap_or(0)
    }
    /// All samples dropped as `kind`, over every topic.
    pub fn total(&self, kind: Dropped) -> u64 {
        self.counts.values().filter_map(|c| c.get(&kind)).sum()
    }
    /// Whether nothing was dropped.
    pub fn is_empty(&self) -> bool {
        self.counts.is_empty()
    }
    /// The counts, topic -> kind -> count (the summary's `dropped`).
    pub fn counts(&self) -> &BTreeMap<String, BTreeMap<Dropped, u64>> {
        &self.counts
    }
    /// Logs the totals (when the node stops).
    pub fn log_totals(&self, node: &str) {
        for (topic, c) in &self.counts {
            tracing::warn!(node, topic, counts = ?c, "samples dropped during the mission");
        }
    }
}

/// How many dropped samples of each topic and kind are logged at warn before the rest go to
/// debug.
pub const LOGGED: u64 = 20;

/// Whether `n` is 10^k for some k >= 2 (the log's milestones).
fn power_of_ten(mut n: u64) -> bool {
    if n < 100 {
        return false;
    }
    while n % 10 == 0 {
        n /= 10;
    }
    n == 1
}

/// Checks a keyed sample's mission: `Ok` when it is `mission`'s, else the sample's key.
pub fn check<M: Keyed + ?Sized>(mission: MissionId, m: &M) -> Result<(), MissionId> {
    if m.mission() == mission.0 {
        Ok(())
    } else {
        Err(MissionId(m.mission()))
    }
}

/// How many unvouched samples wait, over all participants, before the oldest is dropped.
pub const MAX_WAITING: usize = 256;
/// How many participants may vouch (a restarted node vouches anew); the oldest is forgotten.
pub const MAX_VOUCHERS: usize = 16;

/// The participants vouched for by keyed samples of this mission, and the unkeyed samples
/// (poses, setpoints) waiting for their participant to vouch.
#[derive(Debug, Clone)]
pub struct Vouched<T> {
    vouchers: VecDeque<Participant>,
    waiting: VecDeque<(Participant, T)>,
}

impl<T> Default for Vouched<T> {
    fn default() -> Self {
        Vouched {
            vouchers: VecDeque::new(),
            waiting: VecDeque::new(),
        }
    }
}

impl<T> Vouched<T> {
    /// `p` sent a keyed sample of this mission: it is vouched for from now on; returns its
    /// samples that were waiting, oldest first.
    pub fn vouch(&mut self, p: Participant) -> Vec<T> {
        if !self.vouchers.contains(&p) {
            if self.vouchers.len() == MAX_VOUCHERS {
                self.vouchers.pop_front();
            }
            self.vouchers.push_back(p);
        }
        let mut released = Vec::new();
        let mut keep = VecDeque::with_capacity(self.waiting.len());
        for (q, s) in self.waiting.drain(..) {
            if q == p {
                released.push(s);
            } else {
                keep.push_back((q, s));
            }
        }
        self.waiting = keep;
        released
    }

    /// An unkeyed sample from `p`: `Taken(s)` when `p` is vouched for; else it waits, and the
    /// returned `Evicted` counts how many older waiting samples were dropped to make room.
    pub fn offer(&mut self, p: Participant, sample: T) -> Offer<T> {
        if self.vouchers.contains(&p) {
            return Offer::Taken(sample);
        }
        let mut evicted = 0;
        while self.waiting.len() >= MAX_WAITING {
            self.waiting.pop_front();
            evicted += 1;
        }
        self.waiting.push_back((p, sample));
        Offer::Waiting { evicted }
    }

    /// How many samples wait for a voucher.
    pub fn waiting(&self) -> usize {
        self.waiting.len()
    }
}

/// What [`Vouched::offer`] did with a sample.
#[derive(Debug, Clone, PartialEq)]
pub enum Offer<T> {
    /// Its participant is vouched for: take it.
    Taken(T),
    /// It waits for its participant to vouch; `evicted` older samples were dropped.
    Waiting { evicted: usize },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_print_as_16_hex_digits_and_parse_back() {
        let id = MissionId(0x3f9a_0c17_d2b4_e605);
        assert_eq!(id.to_string(), "3f9a0c17d2b4e605");
        assert_eq!("3f9a0c17d2b4e605".parse::<MissionId>(), Ok(id));
        assert_eq!("0x3F9A0C17D2B4E605".parse::<MissionId>(), Ok(id));
        assert_eq!("7".parse::<MissionId>(), Ok(MissionId(7)));
        for bad in ["", "0x", "g1", "1 2", "12345678901234567", "-1"] {
            assert_eq!(
                bad.parse::<MissionId>(),
                Err(BadMissionId(bad.to_string())),
                "{bad}"
            );
        }
        assert_ne!(MissionId::random(), MissionId::random());
    }

    #[test]
    fn keyed_samples_of_other_missions_are_told_apart() {
        let m = LoraConfig {
            mission: 5,
            ..Default::default()
        };
        assert_eq!(check(MissionId(5), &m), Ok(()));
        assert_eq!(check(MissionId(6), &m), Err(MissionId(5)));
    }

    #[test]
    fn unvouched_samples_wait_for_their_participant_only() {
        let (a, b) = (Participant([1; 12]), Participant([2; 12]));
        let mut v = Vouched::default();
        assert_eq!(v.offer(a, 1), Offer::Waiting { evicted: 0 });
        assert_eq!(v.offer(b, 2), Offer::Waiting { evicted: 0 });
        assert_eq!(v.offer(a, 3), Offer::Waiting { evicted: 0 });
        // a vouches: its two samples come out in order, b's keeps waiting.
        assert_eq!(v.vouch(a), vec![1, 3]);
        assert_eq!(v.waiting(), 1);
        assert_eq!(v.offer(a, 4), Offer::Taken(4));
        // The waiting room is bounded: b's flood evicts the oldest.
        for i in 0..MAX_WAITING {
            let r = v.offer(b, 10 + i);
            let expect = usize::from(i == MAX_WAITING - 1);
            assert_eq!(r, Offer::Waiting { evicted: expect });
        }
        assert_eq!(v.waiting(), MAX_WAITING);
        assert_eq!(v.vouch(b).len(), MAX_WAITING);
    }

    #[test]
    fn vouchers_are_bounded() {
        let mut v: Vouched<u8> = Vouched::default();
        for i in 0..=MAX_VOUCHERS as u8 {
            v.vouch(Participant([i; 12]));
        }
        // The first one was forgotten, the newest kept.
        assert_eq!(
            v.offer(Participant([0; 12]), 9),
            Offer::Waiting { evicted: 0 }
        );
        assert_eq!(
            v.offer(Participant([MAX_VOUCHERS as u8; 12]), 9),
            Offer::Taken(9)
        );
    }

    #[test]
    fn the_tally_counts_per_topic_and_kind() {
        let mut t = Tally::default();
        t.count("/uav0/setpoint", Dropped::Unvouched, &"x");
        t.count("/uav0/setpoint", Dropped::Unvouched, &"x");
        t.count("/gains", Dropped::OtherMission, &"y");
        assert_eq!(t.get("/uav0/setpoint", Dropped::Unvouched), 2);
        assert_eq!(t.get("/gains", Dropped::Refused), 0);
        assert_eq!(t.total(Dropped::Unvouched), 2);
        assert_eq!(t.total(Dropped::OtherMission), 1);
        let milestones: Vec<u64> = (1..=20_000).filter(|&n| power_of_ten(n)).collect();
        assert_eq!(milestones, [100, 1000, 10_000]);
    }
}
