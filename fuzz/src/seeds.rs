//! Valid inputs of every target, made with the suite's own writers (so that they follow the
//! message types, the bag format and the card as they are now): the seeds of the AFL corpus
//! (`cargo run --release --example make_seeds` writes them to `corpus/<target>/seed-*`), and
//! inputs the corpus test replays on every run.

// The messages are built as `Type { fields.., ..Default::default() }`, so that the seeds keep
// building when a message type gains a field (the default fills it).
#![allow(clippy::needless_update)]

use std::path::Path;
use std::sync::Arc;

use glo_bag::plot::MissionView;
use glo_bag::{Bag, BagWriter, OfferedQos, WriteOptions};
use glo_model::episode::{TraceHeader, TraceStep};
use glo_model::{Action, Env, Model, Scenario};
use glo_msgs::builtin_interfaces::Time;
use glo_msgs::geometry_msgs::{Point, Pose, PoseArray, PoseStamped, Quaternion};
use glo_msgs::glo_msgs::{
    AssociatedEds, Association, EdPositions, GainMatrix, Heartbeat, LoraConfig, StepMetrics,
    UavStatus,
};
use glo_msgs::rosgraph_msgs::Clock;
use glo_msgs::std_msgs::Header;
use glo_policy::card::Decoding;
use glo_policy::ModelCard;
use glo_ros::msg::{to_cdr, MsgType, SuiteMessage};
use glo_ros::topics::{AnyTopic, Topics};
use glo_ros::wire;
use mavlink::dialects::common::{self as mc, MavMessage};
use mavlink::{MavHeader, SigningConfig, SigningData};

use crate::MAVLINK_KEY;

/// One seed input of a target.
#[derive(Debug, Clone)]
pub struct Seed {
    pub target: &'static str,
    /// The file name under `corpus/<target>/`.
    pub name: String,
    pub bytes: Vec<u8>,
}

fn seed(target: &'static str, name: impl Into<String>, bytes: Vec<u8>) -> Seed {
    Seed {
        target,
        name: name.into(),
        bytes,
    }
}

/// The seeds of every target.
pub fn all() -> Vec<Seed> {
    let mut s = cdr();
    s.extend(mavlink());
    s.extend(bag());
    s.extend(card());
    s.extend(scenario());
    s
}

// ---------------------------------------------------------------------------------------------

fn header() -> Header {
    Header {
        stamp: Time {
            sec: 12,
            nanosec: 500_000_000,
        },
        frame_id: "map".into(),
    }
}

fn cdr_of<M: SuiteMessage>(m: &M) -> Vec<u8> {
    let sel = MsgType::ALL
        .iter()
        .position(|&t| t == M::TYPE)
        .expect("a suite type") as u8;
    let mut b = vec![sel];
    b.extend(to_cdr(m).expect("CDR"));
    b
}

/// A default and a filled message of every type.
pub fn cdr() -> Vec<Seed> {
    let p = |x: f64| Point { x, y: 2.0, z: -1.0 };
    let mut out = Vec::new();
    let mut add = |name: &str, b: Vec<u8>| out.push(seed("cdr", format!("seed-{name}"), b));
    add("clock-default", cdr_of(&Clock::default()));
    add(
        "clock",
        cdr_of(&Clock {
            clock: Time { sec: 3, nanosec: 5 },
        }),
    );
    // Big-endian CDR (representation id CDR_BE), as a big-endian peer sends it.
    add("clock-be", vec![0, 0, 0, 0, 0, 0, 0, 3, 0, 0, 0, 5]);
    add("eds-default", cdr_of(&EdPositions::default()));
    add(
        "eds",
        cdr_of(&EdPositions {
            header: header(),
            positions: vec![p(1.0), p(2.0), p(3.0)],
            ..Default::default()
        }),
    );
    add("gains-default", cdr_of(&GainMatrix::default()));
    add(
        "gains",
        cdr_of(&GainMatrix {
            header: header(),
            step: 4,
            n_uavs: 2,
            n_eds: 2,
            gain_db: vec![-90.0, -95.5, -100.25, -80.0],
            ..Default::default()
        }),
    );
    add("association-default", cdr_of(&Association::default()));
    add(
        "association",
        cdr_of(&Association {
            header: header(),
            step: 7,
            uav_of_ed: vec![0, 1, -1, 0],
            load: vec![2, 1],
            ..Default::default()
        }),
    );
    add("associated-default", cdr_of(&AssociatedEds::default()));
    add(
        "associated",
        cdr_of(&AssociatedEds {
            header: header(),
            step: 7,
            uav: 1,
            ed_ids: vec![1, 3],
            positions: vec![p(5.0), p(6.0)],
            gain_db: vec![-91.0, -92.0],
            ..Default::default()
        }),
    );
    add("pose-default", cdr_of(&PoseStamped::default()));
    let mut pose = PoseStamped {
        header: header(),
        ..Default::default()
    };
    pose.pose.position = p(10.0);
    pose.pose.orientation = Quaternion::from_yaw(0.3);
    add("pose", cdr_of(&pose));
    add("neighbours-default", cdr_of(&PoseArray::default()));
    add(
        "neighbours",
        cdr_of(&PoseArray {
            header: header(),
            poses: vec![
                Pose {
                    position: p(20.0),
                    orientation: Quaternion::from_yaw(-1.0),
                },
                Pose {
                    position: p(30.0),
                    ..Default::default()
                },
            ],
        }),
    );
    add("status-default", cdr_of(&UavStatus::default()));
    add(
        "status",
        cdr_of(&UavStatus {
            header: header(),
            step: 3,
            propulsion_power_w: 150.0,
            speed_mps: 10.0,
            returning: true,
            collision: false,
            arrived: true,
            ..Default::default()
        }),
    );
    add("lora-default", cdr_of(&LoraConfig::default()));
    add(
        "lora",
        cdr_of(&LoraConfig {
            header: header(),
            step: 12,
            spreading_factor: 9,
            tx_power_dbm: 8.0,
            ..Default::default()
        }),
    );
    add("metrics-default", cdr_of(&StepMetrics::default()));
    add(
        "metrics",
        cdr_of(&StepMetrics {
            header: header(),
            step: 9,
            ee_sys_bit_per_j: 1e3,
            ee_global_bit_per_j: 2e3,
            team_reward: -1.5,
            zeta_bit_per_j: vec![1.0, 2.0],
            rate_bps: vec![5470.0, 0.0],
            ed_tx_power_w: vec![0.01, 0.0],
            associated: vec![2, 0],
            decoded: vec![2, 0],
            reward: vec![0.5, -0.5],
            done: true,
            ..Default::default()
        }),
    );
    add("heartbeat-default", cdr_of(&Heartbeat::default()));
    add(
        "heartbeat",
        cdr_of(&Heartbeat {
            header: header(),
            mission: 42,
            node: "gateway".into(),
            uav: 1,
            seq: 17,
            leaving: true,
        }),
    );
    out
}

// ---------------------------------------------------------------------------------------------

fn mav_header(seq: u8) -> MavHeader {
    MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: seq,
    }
}

/// MAVLink 1 and 2 frames, signed and unsigned, in each scanner mode.
pub fn mavlink() -> Vec<Seed> {
    let hb = MavMessage::HEARTBEAT(mc::HEARTBEAT_DATA::default());
    let target =
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(mc::SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: 500,
            x: 2.0,
            y: 1.0,
            z: -150.0,
            yaw: 0.3,
            target_system: 1,
            target_component: 1,
            coordinate_frame: mc::MavFrame::MAV_FRAME_LOCAL_NED,
            type_mask: mc::PositionTargetTypemask::from_bits_truncate(2552),
            ..Default::default()
        });
    let local = MavMessage::LOCAL_POSITION_NED(mc::LOCAL_POSITION_NED_DATA {
        time_boot_ms: 1000,
        x: 1.0,
        y: 2.0,
        z: -3.0,
        vx: 0.5,
        ..Default::default()
    });
    let ack = MavMessage::COMMAND_ACK(mc::COMMAND_ACK_DATA {
        command: mc::MavCmd::MAV_CMD_DO_SET_MODE,
        result: mc::MavResult::MAV_RESULT_ACCEPTED,
        ..Default::default()
    });
    let v1 = |m: &MavMessage, seq| {
        let mut v = Vec::new();
        mavlink::write_v1_msg(&mut v, mav_header(seq), m).expect("v1");
        v
    };
    let v2 = |m: &MavMessage, seq, signed: bool| {
        let sd = signed
            .then(|| SigningData::from_config(SigningConfig::new(MAVLINK_KEY, 0, true, false)));
        let mut v = Vec::new();
        mavlink::write_v2_msg_signed(&mut v, mav_header(seq), m, sd.as_ref()).expect("v2");
        v
    };
    let with_mode = |mode: u8, frames: &[Vec<u8>]| {
        let mut b = vec![mode];
        for f in frames {
            b.extend_from_slice(f);
        }
        b
    };
    let mut garbage = vec![1u8, 2, 0xFD, 3];
    garbage.extend(v2(&local, 4, false));
    garbage.extend([9, 9, 0xFE]);
    vec![
        seed("mavlink", "seed-v1-heartbeat", with_mode(1, &[v1(&hb, 0)])),
        seed(
            "mavlink",
            "seed-v2-stream",
            with_mode(
                0,
                &[
                    v2(&hb, 1, false),
                    v2(&target, 2, false),
                    v2(&local, 3, false),
                ],
            ),
        ),
        seed(
            "mavlink",
            "seed-v2-datagram",
            with_mode(1, &[v2(&ack, 5, false)]),
        ),
        seed(
            "mavlink",
            "seed-v2-signed",
            with_mode(3, &[v2(&hb, 6, true), v2(&target, 7, true)]),
        ),
        seed(
            "mavlink",
            "seed-v2-split",
            with_mode(4 * 3, &[v2(&target, 8, false), v1(&hb, 9)]),
        ),
        seed("mavlink", "seed-garbage", with_mode(0, &[garbage])),
    ]
}

// ---------------------------------------------------------------------------------------------

/// The small mission of the plot tests (2 UAVs, 4 EDs, 10 steps): `crate::bag_scenario`.
fn small_scenario() -> Scenario {
    Scenario::default()
        .with_overrides(&["time.steps=10", "time.t_total_s=5", "ed.count=4"])
        .expect("the small mission's scenario")
}

/// The MCAP file and metadata.yaml of a small mission bag written by `BagWriter`.
fn mission_bag(dir: &Path, zstd: bool, steps: usize) -> (Vec<u8>, String) {
    let sc = small_scenario();
    let dt = sc.dt();
    let opts = WriteOptions {
        zstd,
        // Several chunks.
        chunk_size: 1024,
        custom_data: [("glo.scenario".to_string(), sc.to_toml_string())].into(),
        ..WriteOptions::default()
    };
    let mut w = BagWriter::create(dir, opts).expect("a bag");
    let mut ns = 1_000_000_000u64;
    let mut put = |w: &mut BagWriter, topic: usize, data: Vec<u8>| {
        ns += 1000;
        w.write(topic, 0, ns, ns, &data).expect("a message");
    };
    let add = |w: &mut BagWriter, t: AnyTopic| {
        w.add_topic(
            &t.name.ros(),
            &t.ty.ros_name(),
            &[OfferedQos::from_profile(&t.qos)],
        )
        .expect("a topic")
    };
    let topics = Topics::new("/", sc.time.steps).expect("topics");
    let eds = add(&mut w, topics.eds().erased());
    put(
        &mut w,
        eds,
        to_cdr(&EdPositions {
            positions: (0..4)
                .map(|i| Point {
                    x: 100.0 * f64::from(i),
                    y: 10.0,
                    z: 0.0,
                })
                .collect(),
            ..Default::default()
        })
        .expect("CDR"),
    );
    for (u, y) in [0.0, 50.0].into_iter().enumerate() {
        let i = add(&mut w, topics.pose(u).erased());
        for t in 0..=steps {
            let mut p = PoseStamped {
                header: wire::header(t, dt, wire::MAP_FRAME),
                ..Default::default()
            };
            p.pose.position.x = 10.0 * t as f64;
            p.pose.position.y = y;
            put(&mut w, i, to_cdr(&p).expect("CDR"));
        }
    }
    let a = add(&mut w, topics.association().erased());
    for t in 0..steps {
        let m = Association {
            step: t as u32,
            uav_of_ed: vec![0, 1, -1, 0],
            load: vec![2, 1],
            ..Default::default()
        };
        put(&mut w, a, to_cdr(&m).expect("CDR"));
    }
    let k = add(&mut w, topics.metrics().erased());
    for t in 0..steps {
        let m = StepMetrics {
            step: t as u32,
            associated: vec![2, 1],
            ..Default::default()
        };
        put(&mut w, k, to_cdr(&m).expect("CDR"));
    }
    let summary = w.finish().expect("the bag finishes");
    let mcap = std::fs::read(&summary.mcap).expect("the MCAP file");
    let yaml = std::fs::read_to_string(dir.join("metadata.yaml")).expect("metadata.yaml");
    (mcap, yaml)
}

/// A `glo episode --trace` file of the small mission (3 steps), as `glo episode` writes it.
fn trace() -> String {
    let sc = small_scenario()
        .with_overrides(&["time.steps=3"])
        .expect("3 steps");
    let model = Arc::new(Model::new(sc).expect("a model"));
    let mut env = Env::new(model.clone(), 0);
    env.reset_to(0);
    let mut lines = vec![serde_json::to_string(&TraceHeader::of(&env)).expect("JSON")];
    let actions = vec![Action::default(); model.n_uavs()];
    while !env.done() {
        env.step(&actions).expect("a step");
        lines.push(serde_json::to_string(&TraceStep::of(&env)).expect("JSON"));
    }
    lines.join("\n") + "\n"
}

/// Bags (zstd and uncompressed chunks, complete and cut), metadata.yaml and a trace.
pub fn bag() -> Vec<Seed> {
    let tmp = std::env::temp_dir().join(format!("glo-fuzz-seeds-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let (zstd, yaml) = mission_bag(&tmp.join("zstd"), true, 10);
    let (plain, _) = mission_bag(&tmp.join("plain"), false, 3);
    let _ = std::fs::remove_dir_all(&tmp);
    // Every seed reads, as the fuzzer must start from inputs that go deep.
    for b in [&zstd, &plain] {
        let bag = Bag::from_mcap_bytes(b, Path::new("seed.mcap")).expect("a seed bag reads");
        MissionView::from_bag(&bag, Some(small_scenario())).expect("a seed mission reads");
    }
    let with = |sel: u8, b: &[u8]| {
        let mut v = vec![sel];
        v.extend_from_slice(b);
        v
    };
    // A recorder killed mid-file: no summary and footer.
    let cut = &plain[..plain.len() * 2 / 3];
    let trace = trace();
    MissionView::from_trace_str(&trace, Path::new("seed.jsonl"), 0).expect("a seed trace reads");
    vec![
        seed("bag", "seed-mcap-zstd", with(0, &zstd)),
        seed("bag", "seed-mcap-plain", with(0, &plain)),
        seed("bag", "seed-mcap-cut", with(0, cut)),
        seed("bag", "seed-metadata-yaml", with(1, yaml.as_bytes())),
        seed("bag", "seed-trace", with(2, trace.as_bytes())),
    ]
}

// ---------------------------------------------------------------------------------------------

/// The shipped cards (`policies/*.json`) and cards written by `ModelCard::describe_as`.
pub fn card() -> Vec<Seed> {
    let mut out = Vec::new();
    let policies = Path::new(env!("CARGO_MANIFEST_DIR")).join("../policies");
    if let Ok(dir) = std::fs::read_dir(&policies) {
        let mut files: Vec<_> = dir
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "json"))
            .collect();
        files.sort();
        for f in files {
            let stem = f.file_stem().and_then(|s| s.to_str()).unwrap_or("card");
            out.push(seed(
                "card",
                format!("seed-shipped-{stem}"),
                std::fs::read(&f).expect("a shipped card"),
            ));
        }
    }
    let model = Model::new(small_scenario()).expect("a model");
    let sha = "ab".repeat(32);
    let gru = ModelCard::describe(&model, "gru", "gru.onnx", &sha);
    let flat = ModelCard::describe_as(
        &model,
        "flat",
        "flat.onnx",
        &sha,
        Decoding::FlatArgmax,
        None,
    );
    for (name, c) in [("gru", gru), ("flat", flat)] {
        out.push(seed(
            "card",
            format!("seed-described-{name}"),
            serde_json::to_vec(&c).expect("JSON"),
        ));
    }
    out
}

// ---------------------------------------------------------------------------------------------

/// The defaults, the presets, a partial file and overrides.
pub fn scenario() -> Vec<Seed> {
    let mut out = vec![
        seed(
            "scenario",
            "seed-default",
            Scenario::default().to_toml_string().into_bytes(),
        ),
        seed(
            "scenario",
            "seed-partial",
            b"seed = 7\n\n[uav]\ncount = 3\nstart = [[0.0, 10.0], [5.0, 5.0], [10.0, 0.0]]\n\n\
              [ed]\ncount = 4\n\n[time]\nsteps = 20\n"
                .to_vec(),
        ),
        seed(
            "scenario",
            "seed-overrides",
            b"[time]\nsteps = 50\n\0uav.count=3\nlora.tp_dbm=[2.0, 8.0, 14.0]\n\
              association.scheme=random\nmobility.return_to_home=true\n"
                .to_vec(),
        ),
        seed(
            "scenario",
            "seed-overrides-only",
            b"\0ed.count=5\nseed=3\nreward.w_ee=1e-5\n".to_vec(),
        ),
    ];
    for (name, sets) in glo_model::config::PRESETS
        .iter()
        .chain(glo_model::config::ABLATIONS)
    {
        let sc = Scenario::default()
            .with_overrides(sets)
            .expect("a preset applies");
        out.push(seed(
            "scenario",
            format!("seed-preset-{name}"),
            sc.to_toml_string().into_bytes(),
        ));
    }
    out
}
