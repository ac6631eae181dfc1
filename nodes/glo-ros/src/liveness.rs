//! Liveness: every node publishes a heartbeat every [`PERIOD`] (and a last one with `leaving`
//! set when it stops in order), the sim and the association node on `/heartbeat`, gateway N on
//! `/uavN/gateway_heartbeat` (only the sim watches the gateways); a peer silent for longer than
//! its lease ([`lease`]: [`LEASE`] for small fleets, longer for large ones) is dead.
//!
//! A heartbeat topic rather than DDS liveliness QoS: RustDDS does not report liveliness changes
//! through ros2-client, and a topic also carries who the peer is (node kind, UAV, mission) to
//! any DDS peer, a Cyclone gateway included. Only peers that send heartbeats are watched: one
//! that never did (an older or foreign node) is neither lost nor waited for by this module.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use glo_msgs::glo_msgs::Heartbeat;

use crate::mission::{Dropped, MissionId, Participant, Tally};

/// How often a node says it is alive.
pub const PERIOD: Duration = Duration::from_millis(100);
/// How long a peer of a small fleet may be silent before it counts as dead (ten periods).
pub const LEASE: Duration = Duration::from_secs(1);

/// The lease of a mission of `uavs` UAVs and `eds` EDs: `LEASE`, or 50 ms per process of the
/// suite (U + 2) plus 20 us per UAV-ED pair if that is longer, so (20, 5000) 3.1 s and
/// (50, 10,000) 12.6 s. Every node beats from its one event loop, which also serialises its
/// step's samples (the U x V gains: 4 MB at (50, 10,000)) and shares the CPU with the other
/// U + 1 processes; with the 1 s lease a (50, 10,000) mission on a loaded 2-core machine lost
/// every peer at step 0. All nodes compile the same scenario, so they agree on it.
pub fn lease(uavs: usize, eds: usize) -> Duration {
    let scaled = 0.05 * (uavs as f64 + 2.0) + 20e-6 * uavs as f64 * eds as f64;
    LEASE.max(Duration::from_secs_f64(scaled.min(60.0)))
}

/// The default lock-step start timeout of a mission of `uavs` x `eds` (how long the sim waits
/// for step 0's answers while the nodes start): 300 s, plus 3 ms per UAV-ED pair (a gateway
/// builds the scenario and its observation tables before its first answer: about 55 s at
/// (20, 5000) on a loaded machine), so (20, 5000) 600 s and (50, 10,000) 1,800 s.
pub fn start_timeout(uavs: usize, eds: usize) -> Duration {
    Duration::from_secs_f64(300.0 + 3e-3 * uavs as f64 * eds as f64)
}

/// A node of the suite, as its heartbeat names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Peer {
    Sim,
    Association,
    Gateway(u32),
}

impl Peer {
    /// The peer a heartbeat names, if it names one of the suite's nodes.
    pub fn of(hb: &Heartbeat) -> Option<Peer> {
        match (hb.node.as_str(), hb.uav) {
            ("sim", -1) => Some(Peer::Sim),
            ("association", -1) => Some(Peer::Association),
            ("gateway", u) if u >= 0 => Some(Peer::Gateway(u as u32)),
            _ => None,
        }
    }

    /// The heartbeat this node sends, number `seq`, of mission `mission`.
    pub fn heartbeat(self, mission: MissionId, seq: u64, leaving: bool) -> Heartbeat {
        let (node, uav) = match self {
            Peer::Sim => ("sim", -1),
            Peer::Association => ("association", -1),
            Peer::Gateway(u) => ("gateway", u as i32),
        };
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap_or_default();
        Heartbeat {
            header: glo_msgs::std_msgs::Header {
                stamp: glo_msgs::builtin_interfaces::Time {
                    sec: i32::try_from(now.as_secs()).unwrap_or(i32::MAX),
                    nanosec: now.subsec_nanos(),
                },
                frame_id: String::new(),
            },
            mission: mission.0,
            node: node.into(),
            uav,
            seq,
            leaving,
        }
    }
}

impl std::fmt::Display for Peer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Peer::Sim => write!(f, "the sim node"),
            Peer::Association => write!(f, "the association node"),
            Peer::Gateway(u) => write!(f, "gateway {u}"),
        }
    }
}

/// What changed about a peer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Change {
    /// First heard, or heard again after it was lost or left (a restarted node).
    Joined(Peer),
    /// It said it stops in order.
    Left(Peer),
    /// Silent for longer than the lease.
    Lost(Peer),
}

#[derive(Debug, Clone, Copy)]
struct Seen {
    last: Instant,
    participant: Participant,
    alive: bool,
}

/// The peers heard so far and whether each is alive.
#[derive(Debug, Clone, Default)]
pub struct Peers {
    seen: BTreeMap<Peer, Seen>,
}

impl Peers {
    /// Files a heartbeat of this mission from participant `from` at `now`: `Joined` when the
    /// peer is new or comes back (another participant, or after it was lost or left), `Left`
    /// when it says it stops.
    pub fn heard(&mut self, hb: &Heartbeat, from: Participant, now: Instant) -> Option<Change> {
        let peer = Peer::of(hb)?;
        let before = self.seen.get(&peer).copied();
        if hb.leaving {
            // A leaving heartbeat of an old instance does not end a newer one.
            return match before {
                Some(s) if s.participant == from && s.alive => {
                    self.seen.insert(peer, Seen { alive: false, ..s });
                    Some(Change::Left(peer))
                }
                _ => None,
            };
        }
        self.seen.insert(
            peer,
            Seen {
                last: now,
                participant: from,
                alive: true,
            },
        );
        match before {
            Some(s) if s.alive && s.participant == from => None,
            _ => Some(Change::Joined(peer)),
        }
    }

    /// The peers alive until now that have been silent for longer than `lease` at `now`; they
    /// are marked lost.
    pub fn expire(&mut self, now: Instant, lease: Duration) -> Vec<Change> {
        let mut lost = Vec::new();
        for (peer, s) in self.seen.iter_mut() {
            if s.alive && now.saturating_duration_since(s.last) > lease {
                s.alive = false;
                lost.push(Change::Lost(*peer));
            }
        }
        lost
    }

    /// Files a heartbeat received on `topic` if it is of `mission` (else counts it in `tally`
    /// as another mission's); what changed, as [`Peers::heard`].
    pub fn heard_in(
        &mut self,
        mission: MissionId,
        tally: &mut Tally,
        topic: &str,
        hb: &Heartbeat,
        from: Participant,
    ) -> Option<Change> {
        if hb.mission != mission.0 {
            tally.count(
                topic,
                Dropped::OtherMission,
                &format_args!(
                    "ignored a heartbeat of mission {} (this is mission {mission})",
                    MissionId(hb.mission)
                ),
            );
            return None;
        }
        self.heard(hb, from, Instant::now())
    }

    /// Whether `peer` was heard and is alive; `None` when it never sent a heartbeat.
    pub fn alive(&self, peer: Peer) -> Option<bool> {
        self.seen.get(&peer).map(|s| s.alive)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lease_and_the_start_timeout_grow_with_the_fleet() {
        // Small fleets keep the 1 s lease (the liveness tests time it).
        assert_eq!(lease(2, 50), LEASE);
        assert_eq!(lease(5, 400), LEASE);
        // 0.05 * 22 + 20e-6 * 100,000 = 3.1 s; 0.05 * 52 + 20e-6 * 500,000 = 12.6 s.
        assert!((lease(20, 5000).as_secs_f64() - 3.1).abs() < 1e-9);
        assert!((lease(50, 10_000).as_secs_f64() - 12.6).abs() < 1e-9);
        assert_eq!(lease(1000, 1_000_000), Duration::from_secs(60));
        assert_eq!(start_timeout(2, 50), Duration::from_secs_f64(300.3));
        assert_eq!(start_timeout(50, 10_000), Duration::from_secs(1800));
    }

    #[test]
    fn peers_join_leave_are_lost_and_come_back() {
        let t0 = Instant::now();
        let (a, b) = (Participant([1; 12]), Participant([2; 12]));
        let m = MissionId(1);
        let gw = |seq, leaving| Peer::Gateway(3).heartbeat(m, seq, leaving);
        let mut p = Peers::default();
        assert_eq!(p.alive(Peer::Gateway(3)), None);
        assert_eq!(
            p.heard(&gw(0, false), a, t0),
            Some(Change::Joined(Peer::Gateway(3)))
        );
        assert_eq!(p.heard(&gw(1, false), a, t0 + PERIOD), None);
        // Silent for 1 s after its last heartbeat: still alive; a moment later lost, once.
        assert!(p.expire(t0 + PERIOD + LEASE, LEASE).is_empty());
        let later = t0 + PERIOD + LEASE + Duration::from_millis(1);
        assert_eq!(p.expire(later, LEASE), [Change::Lost(Peer::Gateway(3))]);
        assert!(p.expire(later + LEASE, LEASE).is_empty());
        assert_eq!(p.alive(Peer::Gateway(3)), Some(false));
        // A restarted gateway (another participant) joins again; the old one's goodbye does
        // not end it, its own does.
        assert_eq!(
            p.heard(&gw(0, false), b, later),
            Some(Change::Joined(Peer::Gateway(3)))
        );
        assert_eq!(p.heard(&gw(9, true), a, later), None);
        assert_eq!(
            p.heard(&gw(1, true), b, later),
            Some(Change::Left(Peer::Gateway(3)))
        );
        assert!(p.expire(later + 2 * LEASE, LEASE).is_empty());
        // Names that are no node of the suite are ignored.
        let mut odd = gw(0, false);
        odd.node = "gateway".into();
        odd.uav = -1;
        assert_eq!(p.heard(&odd, a, later), None);
        assert_eq!(Peer::of(&Peer::Sim.heartbeat(m, 0, false)), Some(Peer::Sim));
    }
}
