//! `association_node`: on every gain update G[t] (with the UAV poses of the same step) it runs the
//! scenario's association scheme (Algorithm 1 by default; `glo_model::association::Associator`)
//! and broadcasts A[t] on `/association`, and each gateway's share of it (its EDs' positions and
//! gains, what the gateway observes) on `/uavN/associated_eds`.

use std::collections::BTreeMap;
use std::pin::Pin;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Result};
use futures::{Stream, StreamExt};
use glo_model::association::{loads, Associator, UNASSOCIATED};
use glo_model::channel::GainMatrix as ModelGains;
use glo_model::nalgebra::Vector2;
use glo_model::Model;
use glo_msgs::geometry_msgs::PoseStamped;
use glo_msgs::glo_msgs::{AssociatedEds, Association, EdPositions, GainMatrix};
use ros2_client::Node;

use glo_ros::liveness::{self, Change, Peer, Peers};
use glo_ros::mission::{self, Dropped, MissionId, Offer, Participant, Tally, Vouched};
use glo_ros::topics::Topics;
use glo_ros::{dds, wire};

enum Incoming {
    Heartbeat(Participant, glo_msgs::glo_msgs::Heartbeat),
    Eds(Participant, EdPositions),
    Gains(Participant, GainMatrix),
    Pose(Participant, usize, PoseStamped),
    ReadError(String, String),
}

/// Why an input was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum InputError {
    #[error("ED positions: {got} EDs, the scenario has {expected}")]
    EdCount { got: usize, expected: usize },
    #[error("ED positions: ED {0} is not finite")]
    EdNotFinite(usize),
    #[error(
        "ED positions: a second, different layout (ED {ed} moved); a mission has one ED layout"
    )]
    EdLayoutChanged { ed: usize },
    #[error("ignored a sample of mission {key} (this is mission {mission})")]
    OtherMission { key: MissionId, mission: MissionId },
    #[error(
        "gains of step {step}: shape {got_u} x {got_v} ({len} values), the scenario is {u} x {v}"
    )]
    GainShape {
        step: u32,
        got_u: u32,
        got_v: u32,
        len: usize,
        u: usize,
        v: usize,
    },
    #[error("gains of step {step}: gateway_up has {len} entries, the scenario has {u} UAVs")]
    GatewayMask { step: u32, len: usize, u: usize },
    #[error("pose of UAV {uav}: stamp is no step's sim time")]
    PoseStamp { uav: usize },
    #[error("pose of UAV {uav} at step {step} is not finite or not in frame `map`")]
    PoseValue { uav: usize, step: u32 },
    #[error("gains of step {step}: {source}")]
    Model {
        step: u32,
        source: glo_model::ModelError,
    },
}

impl InputError {
    /// The column of the drop tally it counts in.
    pub fn kind(&self) -> Dropped {
        match self {
            InputError::OtherMission { .. } => Dropped::OtherMission,
            _ => Dropped::Refused,
        }
    }
}

/// The association node's state: ED positions, and per step the gains and the UAV poses.
pub struct AssociationState {
    model: Arc<Model>,
    associator: Associator,
    eds: Option<Vec<Vector2<f64>>>,
    gains: BTreeMap<u32, (Vec<f64>, Vec<bool>)>,
    poses: BTreeMap<u32, Vec<Option<Vector2<f64>>>>,
    assoc: Vec<i32>,
    last_done: Option<u32>,
    mission: MissionId,
}

/// One step's output.
#[derive(Debug, Clone, PartialEq)]
pub struct Assigned {
    pub association: Association,
    pub cells: Vec<AssociatedEds>,
}

impl AssociationState {
    /// A fresh state for mission `mission` of the scenario (environment 0, episode 0).
    pub fn new(model: Arc<Model>, mission: MissionId) -> Self {
        let v = model.n_eds();
        AssociationState {
            associator: Associator::new(&model.scenario, 0),
            model,
            eds: None,
            gains: BTreeMap::new(),
            poses: BTreeMap::new(),
            assoc: vec![UNASSOCIATED; v],
            last_done: None,
            mission,
        }
    }

    /// Refuses a keyed sample of another mission.
    fn check_mission<M: mission::Keyed>(&self, m: &M) -> Result<(), InputError> {
        mission::check(self.mission, m).map_err(|key| InputError::OtherMission {
            key,
            mission: self.mission,
        })
    }

    /// Files the ED positions (once: the same layout again is fine, another one is refused).
    pub fn on_eds(&mut self, m: &EdPositions) -> Result<(), InputError> {
        self.check_mission(m)?;
        let expected = self.model.n_eds();
        if m.positions.len() != expected {
            return Err(InputError::EdCount {
                got: m.positions.len(),
                expected,
            });
        }
        if let Some(i) = m
            .positions
            .iter()
            .position(|p| !(p.x.is_finite() && p.y.is_finite()))
        {
            return Err(InputError::EdNotFinite(i));
        }
        let layout: Vec<Vector2<f64>> =
            m.positions.iter().map(|p| Vector2::new(p.x, p.y)).collect();
        if let Some(old) = &self.eds {
            if let Some(ed) = (0..old.len()).find(|&i| old[i] != layout[i]) {
                return Err(InputError::EdLayoutChanged { ed });
            }
        }
        self.eds = Some(layout);
        Ok(())
    }

    /// Files a gain matrix.
    pub fn on_gains(&mut self, m: GainMatrix) -> Result<(), InputError> {
        self.check_mission(&m)?;
        let (u, v) = (self.model.n_uavs(), self.model.n_eds());
        if m.n_uavs as usize != u || m.n_eds as usize != v || m.gain_db.len() != u * v {
            return Err(InputError::GainShape {
                step: m.step,
                got_u: m.n_uavs,
                got_v: m.n_eds,
                len: m.gain_db.len(),
                u,
                v,
            });
        }
        if !(m.gateway_up.is_empty() || m.gateway_up.len() == u) {
            return Err(InputError::GatewayMask {
                step: m.step,
                len: m.gateway_up.len(),
                u,
            });
        }
        if self.last_done.is_none_or(|d| m.step > d) {
            self.gains.insert(m.step, (m.gain_db, m.gateway_up));
        }
        Ok(())
    }

    /// Files UAV `uav`'s pose.
    pub fn on_pose(&mut self, uav: usize, m: &PoseStamped) -> Result<(), InputError> {
        let dt = self.model.scenario.dt();
        let step = wire::step_of(&m.header.stamp, dt).ok_or(InputError::PoseStamp { uav })?;
        let p = wire::horizontal(m);
        if !(p.x.is_finite() && p.y.is_finite() && wire::in_map_frame(&m.header)) {
            return Err(InputError::PoseValue { uav, step });
        }
        if self.last_done.is_none_or(|d| step > d) {
            let n = self.model.n_uavs();
            self.poses.entry(step).or_insert_with(|| vec![None; n])[uav] = Some(p);
        }
        Ok(())
    }

    /// The assignment of the newest step whose gains and poses are all in, if any; older
    /// pending steps are dropped (in lock step there is only ever one).
    pub fn poll(&mut self) -> Option<Result<Assigned, InputError>> {
        let eds = self.eds.as_ref()?;
        let step = *self.gains.keys().rev().find(|s| {
            self.poses
                .get(s)
                .is_some_and(|p| p.iter().all(Option::is_some))
        })?;
        let (g, up) = self.gains.remove(&step).expect("found above");
        // The gateways the sim says are up at this step (empty: all); the others take no ED.
        self.associator.set_up(&if up.is_empty() {
            vec![true; self.model.n_uavs()]
        } else {
            up
        });
        let uavs: Vec<Vector2<f64>> = self.poses[&step]
            .iter()
            .map(|p| p.expect("checked"))
            .collect();
        let (u, v) = (self.model.n_uavs(), self.model.n_eds());
        let gains = ModelGains {
            n_uavs: u,
            n_eds: v,
            db: g,
        };
        self.gains.retain(|&s, _| s > step);
        self.poses.retain(|&s, _| s > step);
        self.last_done = Some(step);
        if let Err(source) =
            self.associator
                .assign(step as usize, &gains, &uavs, eds, &mut self.assoc)
        {
            return Some(Err(InputError::Model { step, source }));
        }
        let dt = self.model.scenario.dt();
        let cells = (0..u)
            .map(|k| {
                let ids: Vec<u32> = (0..v)
                    .filter(|&e| self.assoc[e] == k as i32)
                    .map(|e| e as u32)
                    .collect();
                AssociatedEds {
                    header: wire::header(step as usize, dt, wire::MAP_FRAME),
                    mission: self.mission.0,
                    step,
                    uav: k as u32,
                    positions: ids
                        .iter()
                        .map(|&e| wire::point(&eds[e as usize], 0.0))
                        .collect(),
                    gain_db: ids.iter().map(|&e| gains.get_db(k, e as usize)).collect(),
                    ed_ids: ids,
                }
            })
            .collect();
        Some(Ok(Assigned {
            association: Association {
                header: wire::header(step as usize, dt, ""),
                mission: self.mission.0,
                step,
                load: loads(&self.assoc, u),
                uav_of_ed: self.assoc.clone(),
            },
            cells,
        }))
    }
}

/// The error when the sim is among `changes` (after a silence of `lease`) as lost: a node without its sim has nothing to do
/// (a sim that leaves in order ends its mission, and the node stays up until stopped).
pub fn sim_lost(changes: Vec<Change>, lease: Duration) -> Option<String> {
    changes.contains(&Change::Lost(Peer::Sim)).then(|| {
        format!(
            "the sim node is gone: no heartbeat for {:.1} s (it died, or the network to it did)",
            lease.as_secs_f64()
        )
    })
}

/// Runs the association node on `node` until SIGINT/SIGTERM.
pub async fn run(
    model: Arc<Model>,
    topics: &Topics,
    node: &mut Node,
    mission: MissionId,
) -> Result<()> {
    let n = model.n_uavs();
    let lease = liveness::lease(n, model.n_eds());
    let eds_sub = dds::subscription(node, &topics.eds())?;
    let gains_sub = dds::subscription(node, &topics.gains())?;
    let pose_subs = (0..n)
        .map(|u| dds::subscription(node, &topics.pose(u)))
        .collect::<Result<Vec<_>, _>>()?;
    let assoc_pub = dds::publisher(node, &topics.association())?;
    let hb_sub = dds::subscription(node, &topics.heartbeat())?;
    let hb_pub = dds::publisher(node, &topics.heartbeat())?;
    let cell_pubs = (0..n)
        .map(|u| dds::publisher(node, &topics.associated_eds(u)))
        .collect::<Result<Vec<_>, _>>()?;
    let mut streams: Vec<Pin<Box<dyn Stream<Item = Incoming> + '_>>> = vec![
        Box::pin(hb_sub.async_stream().map(|r| match r {
            Ok((m, i)) => Incoming::Heartbeat(Participant::of(&i), m),
            Err(e) => Incoming::ReadError(topics.heartbeat().ros(), format!("{e:?}")),
        })),
        Box::pin(eds_sub.async_stream().map(|r| match r {
            Ok((m, i)) => Incoming::Eds(Participant::of(&i), m),
            Err(e) => Incoming::ReadError(topics.eds().ros(), format!("{e:?}")),
        })),
        Box::pin(gains_sub.async_stream().map(|r| match r {
            Ok((m, i)) => Incoming::Gains(Participant::of(&i), m),
            Err(e) => Incoming::ReadError(topics.gains().ros(), format!("{e:?}")),
        })),
    ];
    for (u, s) in pose_subs.iter().enumerate() {
        streams.push(Box::pin(s.async_stream().map(move |r| match r {
            Ok((m, i)) => Incoming::Pose(Participant::of(&i), u, m),
            Err(e) => Incoming::ReadError(topics.pose(u).ros(), format!("{e:?}")),
        })));
    }
    let mut incoming = futures::stream::select_all(streams);
    let mut state = AssociationState::new(Arc::clone(&model), mission);
    // Poses are taken from the participants that sent this mission's ED layout or gains.
    let mut vouched: Vouched<(usize, PoseStamped)> = Vouched::default();
    let mut tally = Tally::default();
    let mut peers = Peers::default();
    let mut beat = tokio::time::interval(liveness::PERIOD);
    let mut seq = 0u64;
    let shutdown = dds::shutdown_signal();
    tokio::pin!(shutdown);
    tracing::info!(
        uavs = n,
        eds = model.n_eds(),
        scheme = ?model.scenario.association.scheme,
        mission = %mission,
        "association node up"
    );
    loop {
        let msg = tokio::select! {
            m = incoming.next() => m.ok_or_else(|| anyhow!("subscriptions closed"))?,
            _ = beat.tick() => {
                hb_pub
                    .async_publish(Peer::Association.heartbeat(mission, seq, false))
                    .await
                    .map_err(|e| anyhow!("publishing the heartbeat: {e:?}"))?;
                seq += 1;
                if let Some(lost) = sim_lost(peers.expire(Instant::now(), lease), lease) {
                    bail!("{lost}");
                }
                continue;
            }
            _ = &mut shutdown => break,
        };
        // (topic, result) of each sample filed.
        let mut filed: Vec<(String, Result<(), InputError>)> = Vec::new();
        let mut poses = Vec::new();
        match msg {
            Incoming::Heartbeat(p, hb) => {
                let topic = topics.heartbeat().ros();
                if let Some(Change::Joined(peer)) =
                    peers.heard_in(mission, &mut tally, &topic, &hb, p)
                {
                    tracing::debug!(%peer, "heard");
                }
            }
            Incoming::Eds(p, m) => {
                let r = state.on_eds(&m);
                if r.is_ok() {
                    poses = vouched.vouch(p);
                }
                filed.push((topics.eds().ros(), r));
            }
            Incoming::Gains(p, m) => {
                let r = state.on_gains(m);
                if r.is_ok() {
                    poses = vouched.vouch(p);
                }
                filed.push((topics.gains().ros(), r));
            }
            Incoming::Pose(p, u, m) => match vouched.offer(p, (u, m)) {
                Offer::Taken(pose) => poses.push(pose),
                Offer::Waiting { evicted } => {
                    for _ in 0..evicted {
                        tally.count(
                            &topics.pose(u).ros(),
                            Dropped::Unvouched,
                            &"no ED layout or gains of this mission came from its participant",
                        );
                    }
                }
            },
            Incoming::ReadError(topic, e) => tally.count(&topic, Dropped::Undecodable, &e),
        }
        for (u, m) in poses {
            filed.push((topics.pose(u).ros(), state.on_pose(u, &m)));
        }
        for (topic, r) in filed {
            if let Err(e) = r {
                tally.count(&topic, e.kind(), &e);
            }
        }
        while let Some(out) = state.poll() {
            match out {
                Ok(a) => {
                    for (u, c) in a.cells.into_iter().enumerate() {
                        cell_pubs[u]
                            .async_publish(c)
                            .await
                            .map_err(|e| anyhow!("publishing uav{u}'s associated EDs: {e:?}"))?;
                    }
                    tracing::debug!(step = a.association.step, load = ?a.association.load, "assigned");
                    assoc_pub
                        .async_publish(a.association)
                        .await
                        .map_err(|e| anyhow!("publishing the association: {e:?}"))?;
                }
                Err(e) => tracing::error!(error = %e, "no association for this step"),
            }
        }
    }
    let _ = hb_pub
        .async_publish(Peer::Association.heartbeat(mission, seq, true))
        .await;
    tally.log_totals("association");
    tracing::info!("association node stopped");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use glo_model::{Action, Env, Scenario};
    use glo_msgs::geometry_msgs::Point;

    #[test]
    fn the_node_assigns_as_the_environment_and_refuses_bad_inputs() {
        let sets: Vec<String> = ["uav.count=3", "ed.count=60", "seed=41"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let m = Arc::new(Model::new(Scenario::default().with_overrides(&sets).unwrap()).unwrap());
        let (dt, v) = (m.scenario.dt(), m.n_eds());
        let mut st = AssociationState::new(Arc::clone(&m), MissionId::default());
        let eds = EdPositions {
            positions: m.eds.iter().map(|g| wire::point(g, 0.0)).collect(),
            ..Default::default()
        };
        assert_eq!(
            st.on_eds(&EdPositions::default()),
            Err(InputError::EdCount {
                got: 0,
                expected: 60
            })
        );
        let mut nan = eds.clone();
        nan.positions[7] = Point {
            x: f64::NAN,
            ..Default::default()
        };
        assert_eq!(st.on_eds(&nan), Err(InputError::EdNotFinite(7)));
        st.on_eds(&eds).unwrap();
        let mut env = Env::new(Arc::clone(&m), 0);
        for _ in 0..5 {
            let t = env.t();
            let g = GainMatrix {
                step: t as u32,
                n_uavs: 3,
                n_eds: v as u32,
                gain_db: env.gains().db.clone(),
                ..Default::default()
            };
            let mut short = g.clone();
            short.gain_db.pop();
            assert!(matches!(
                st.on_gains(short),
                Err(InputError::GainShape { .. })
            ));
            st.on_gains(g).unwrap();
            for (w, p) in env.positions().iter().enumerate() {
                assert!(st.poll().is_none(), "waits for every pose");
                st.on_pose(w, &wire::pose_stamped(p, 150.0, 0.0, t, dt))
                    .unwrap();
            }
            let a = st.poll().expect("complete").unwrap();
            assert_eq!(a.association.uav_of_ed, env.association());
            assert_eq!(a.association.step, t as u32);
            for (u, c) in a.cells.iter().enumerate() {
                assert_eq!(c.ed_ids.len() as u32, a.association.load[u]);
                for (k, &e) in c.ed_ids.iter().enumerate() {
                    assert_eq!(env.association()[e as usize], u as i32);
                    assert_eq!(c.gain_db[k], env.gains().get_db(u, e as usize));
                }
            }
            env.step(&[Action::default(); 3]).unwrap();
        }
        // A matrix with a NaN gain is refused by the model's Algorithm 1, naming the entry.
        let t = env.t();
        let mut g = env.gains().db.clone();
        g[4] = f64::NAN;
        st.on_gains(GainMatrix {
            step: t as u32,
            n_uavs: 3,
            n_eds: v as u32,
            gain_db: g,
            ..Default::default()
        })
        .unwrap();
        for (w, p) in env.positions().iter().enumerate() {
            st.on_pose(w, &wire::pose_stamped(p, 150.0, 0.0, t, dt))
                .unwrap();
        }
        let e = st.poll().expect("complete").unwrap_err();
        assert!(e.to_string().contains("gain of UAV 0 to ED 4"), "{e}");
    }

    #[test]
    fn one_layout_per_mission_and_no_sample_of_another_mission() {
        let m = Arc::new(Model::new(Scenario::default()).unwrap());
        let mut st = AssociationState::new(Arc::clone(&m), MissionId(3));
        let eds = EdPositions {
            mission: 3,
            positions: m.eds.iter().map(|g| wire::point(g, 0.0)).collect(),
            ..Default::default()
        };
        st.on_eds(&eds).unwrap();
        // The same layout again (a late joiner's transient-local copy) is fine.
        st.on_eds(&eds).unwrap();
        let mut fake = eds.clone();
        fake.positions[12].x += 1.0;
        assert_eq!(
            st.on_eds(&fake),
            Err(InputError::EdLayoutChanged { ed: 12 })
        );
        let mut other = eds.clone();
        other.mission = 4;
        other.positions[0].x += 5.0;
        let e = st.on_eds(&other).unwrap_err();
        assert_eq!(e.kind(), Dropped::OtherMission);
        assert_eq!(
            e.to_string(),
            "ignored a sample of mission 0000000000000004 (this is mission 0000000000000003)"
        );
        let g = GainMatrix {
            mission: 4,
            n_uavs: m.n_uavs() as u32,
            n_eds: m.n_eds() as u32,
            gain_db: Env::new(Arc::clone(&m), 0).gains().db.clone(),
            ..Default::default()
        };
        assert_eq!(st.on_gains(g).unwrap_err().kind(), Dropped::OtherMission);
        // The layout in use is still the first one.
        assert_eq!(st.eds.as_ref().unwrap()[12], m.eds[12]);
    }
}
