//! `glo mission`: the node suite (sim_node, association_node, one gateway_node per UAV, as
//! separate processes talking DDS over loopback) flies the same mission as `glo episode`, and
//! refuses or reports what goes wrong.
//!
//! The node binaries must sit beside `glo` (`cargo test --workspace --all-targets` builds them),
//! except for the test of `glo` alone, which copies `glo` to a folder of its own.
//! Each test uses its own DDS domain so that tests running in parallel do not meet.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn glo() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_glo"));
    c.env("RUST_BACKTRACE", "0").env_remove("ROS_DOMAIN_ID");
    c
}

fn bin(name: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_BIN_EXE_glo")).with_file_name(name);
    assert!(
        p.is_file(),
        "{} is not built: run cargo test --workspace --all-targets",
        p.display()
    );
    p
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn run_json(cmd: &mut Command) -> Value {
    let out = cmd.output().expect("glo runs");
    assert!(
        out.status.success(),
        "failed ({:?}):\n{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object on stdout")
}

/// Asserts two summaries agree: every number to `rel` relative, everything else exactly.
fn assert_same(a: &Value, b: &Value, rel: f64, path: &str) {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            let tol = rel * x.abs().max(y.abs()).max(1e-300);
            assert!((x - y).abs() <= tol, "{path}: {x} vs {y}");
        }
        (Value::Object(x), Value::Object(y)) => {
            let kx: Vec<_> = x.keys().collect();
            let ky: Vec<_> = y.keys().collect();
            assert_eq!(kx, ky, "{path}: keys");
            for k in x.keys() {
                assert_same(&x[k], &y[k], rel, &format!("{path}.{k}"));
            }
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{path}: length");
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                assert_same(p, q, rel, &format!("{path}[{i}]"));
            }
        }
        _ => assert_eq!(a, b, "{path}"),
    }
}

/// A mission's summary without its isolation fields, after checking them: a 16-hex-digit
/// mission id, and no sample dropped (every node of a clean mission speaks only to its own).
fn clean(mission: &Value) -> Value {
    let id = mission["mission"]
        .as_str()
        .expect("the summary names its mission");
    assert!(
        id.len() == 16 && id.bytes().all(|b| b.is_ascii_hexdigit()),
        "mission id {id}"
    );
    assert_eq!(mission["dropped"], serde_json::json!({}), "dropped samples");
    // Every gateway flew every step.
    let g = &mission["gateways"];
    assert_eq!(g["events"], serde_json::json!([]), "gateway events");
    let steps = mission["steps"].as_u64().unwrap();
    let up = g["up_steps"].as_array().unwrap();
    assert_eq!(up.len() as u64, mission["uavs"].as_u64().unwrap());
    assert!(up.iter().all(|s| s.as_u64() == Some(steps)), "{g}");
    // No process had to be respawned.
    assert_eq!(mission["respawns"], serde_json::json!([]), "respawns");
    let mut m = mission.clone();
    let o = m.as_object_mut().unwrap();
    for k in ["mission", "dropped", "gateways", "respawns"] {
        o.remove(k);
    }
    m
}

fn mission_equals_episode(domain: u16, args: &[&str]) -> Value {
    let mission = run_json(
        glo()
            .current_dir(root())
            .args(["mission", "--json", "--domain-id", &domain.to_string()])
            .args(args),
    );
    let episode = run_json(
        glo()
            .current_dir(root())
            .args(["episode", "--json", "--guard", "on"])
            .args(args),
    );
    assert_same(&clean(&mission), &episode, 1e-9, "summary");
    assert_eq!(mission["steps"], 400);
    mission
}

#[test]
fn a_heuristic_mission_over_dds_equals_the_episode() {
    let s = mission_equals_episode(
        101,
        &[
            "--policy",
            "heuristic",
            "--uavs",
            "2",
            "--eds",
            "50",
            "--seed",
            "41",
        ],
    );
    // A real mission, not an idle one: EDs served and both UAVs home.
    assert!(s["associated_mean"].as_f64().unwrap() > 20.0, "{s}");
    assert_eq!(s["arrived"], 2);
}

#[test]
fn a_five_uav_heuristic_mission_with_400_eds_equals_the_episode() {
    mission_equals_episode(
        102,
        &[
            "--policy",
            "heuristic",
            "--uavs",
            "5",
            "--eds",
            "400",
            "--seed",
            "233",
        ],
    );
}

#[test]
fn the_shipped_onnx_policy_over_dds_equals_the_episode() {
    for (domain, seed) in [(103, "7"), (104, "490")] {
        let s = mission_equals_episode(
            domain,
            &["--policy", "policies/glo_mappo_u2_v50.onnx", "--seed", seed],
        );
        assert_eq!(s["policy"], "glo_mappo_u2_v50");
    }
}

/// Whether `pid` is a live process (a zombie, dead but not yet reaped, counts as gone).
fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|stat| {
        stat.rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X")
    })
}

#[test]
fn glo_alone_flies_the_shipped_mission_with_its_nodes_inside_glo() {
    // `cargo run --release -- mission` builds only glo: with no node binary beside it, glo
    // runs each node itself (`glo node sim ...`), still one process per node.
    let tmp = tempfile::tempdir().unwrap();
    let glo_alone = tmp.path().join("glo");
    std::fs::copy(env!("CARGO_BIN_EXE_glo"), &glo_alone).unwrap();
    let run_dir = tmp.path().join("run");
    let out = Command::new(&glo_alone)
        .env("RUST_BACKTRACE", "0")
        .env_remove("ROS_DOMAIN_ID")
        .current_dir(root())
        .args(["mission", "--json", "--domain-id", "110", "--seed", "7"])
        .arg("--log-dir")
        .arg(&run_dir)
        .output()
        .expect("glo runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    // Every process of the run is gone, whatever the verdict.
    let pids: Vec<(String, u32)> = std::fs::read_to_string(run_dir.join("pids"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| {
            let (name, pid) = l.split_once(' ')?;
            Some((name.to_string(), pid.parse().ok()?))
        })
        .collect();
    let left: Vec<_> = pids.iter().filter(|(_, p)| alive(*p)).collect();
    assert!(left.is_empty(), "still running after glo exited: {left:?}");
    assert!(
        out.status.success(),
        "failed ({:?}):\n{stderr}",
        out.status.code()
    );
    let names: Vec<&str> = pids.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["sim", "association", "gateway_0", "gateway_1"]);
    for node in ["sim", "association", "gateway"] {
        assert!(
            stderr.contains(&format!("running it inside glo (glo node {node})")),
            "{node}: {stderr}"
        );
    }
    let mission: Value = serde_json::from_slice(&out.stdout).expect("one JSON object on stdout");
    // The same mission as `glo episode` with the shipped policy.
    let episode = run_json(glo().current_dir(root()).args([
        "episode",
        "--json",
        "--guard",
        "on",
        "--policy",
        "policies/glo_mappo_u2_v50.onnx",
        "--seed",
        "7",
    ]));
    assert_same(&clean(&mission), &episode, 1e-9, "summary");
    assert_eq!(mission["policy"], "glo_mappo_u2_v50");
    assert_eq!(mission["steps"], 400);
    // The node logs are those of the nodes (the sim's summary went to glo, not to its log).
    assert!(run_dir.join("sim.log").is_file() && run_dir.join("gateway_1.log").is_file());
}

#[test]
fn glo_node_is_the_node_binary() {
    // The same help, the same usage error and exit code, in and out of glo.
    for (node, binary) in [
        ("sim", "sim_node"),
        ("association", "association_node"),
        ("gateway", "gateway_node"),
    ] {
        for args in [&["--help"][..], &["--version"], &["--bogus"]] {
            let a = glo().arg("node").arg(node).args(args).output().unwrap();
            let b = Command::new(bin(binary)).args(args).output().unwrap();
            assert_eq!(a.status.code(), b.status.code(), "{node} {args:?}");
            assert_eq!(a.stdout, b.stdout, "{node} {args:?}");
            assert_eq!(a.stderr, b.stderr, "{node} {args:?}");
        }
    }
    // An error of the node's own: exit 1, `Error: ...` on stderr, as the binary.
    let a = glo()
        .args(["node", "gateway", "--uav", "2", "--domain-id", "111"])
        .output()
        .unwrap();
    assert_eq!(a.status.code(), Some(1));
    let err = String::from_utf8_lossy(&a.stderr);
    assert!(err.contains("Error: --uav 2 is out of range"), "{err}");
    // Hidden from glo's help.
    let help = glo().arg("--help").output().unwrap();
    let help = String::from_utf8_lossy(&help.stdout);
    assert!(
        !help.lines().any(|l| l.trim_start().starts_with("node ")),
        "{help}"
    );
}

#[test]
fn a_mission_with_a_random_association_and_noisy_gains_equals_the_episode() {
    // The association node and the gateways draw the same random streams as the environment.
    mission_equals_episode(
        105,
        &[
            "--policy",
            "heuristic",
            "--ablation",
            "random-association",
            "--set",
            "observation.noisy_gains=true",
            "--seed",
            "688",
        ],
    );
}

fn fails(cmd: &mut Command, needles: &[&str]) -> String {
    let out: Output = cmd.output().expect("runs");
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "an error exit:\n{err}");
    assert!(out.stdout.is_empty(), "nothing on stdout");
    for n in needles {
        assert!(err.contains(n), "stderr does not mention `{n}`:\n{err}");
    }
    err
}

#[test]
fn a_gateway_refuses_a_policy_whose_card_does_not_fit_the_scenario() {
    let onnx = root().join("policies/glo_mappo_u2_v50.onnx");
    // The card says U = 2.
    fails(
        Command::new(bin("gateway_node"))
            .args([
                "--uav",
                "0",
                "--uavs",
                "3",
                "--domain-id",
                "106",
                "--policy",
            ])
            .arg(&onnx),
        &["refusing to start gateway 0", "U"],
    );
    // Through glo mission: the launcher stops the suite and shows a gateway's refusal.
    fails(
        glo()
            .args(["mission", "--uavs", "3", "--domain-id", "106", "--policy"])
            .arg(&onnx),
        // Whichever of the three gateways exits first is named.
        &[
            "exited (exit status: 1) before the mission ended",
            "refusing to start gateway",
        ],
    );
    fails(
        Command::new(bin("gateway_node")).args(["--uav", "2", "--domain-id", "106"]),
        &["--uav 2 is out of range", "2 UAVs"],
    );
}

#[test]
fn a_node_that_dies_stops_the_mission_with_its_name_and_log() {
    let dir = std::env::temp_dir().join(format!("glo-mission-dies-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let suite = dir.join("suite.toml");
    // Gateway 1 gets a flag it does not know and exits at once.
    std::fs::write(
        &suite,
        r#"
[[node]]
name = "sim"
executable = "sim_node"
args = ["--config", "{config}"]
main = true
[[node]]
name = "association"
executable = "association_node"
args = ["--config", "{config}"]
[[node]]
name = "gateway_{uav}"
executable = "gateway_node"
args = ["--config", "{config}", "--uav", "{uav}", "--bogus-{uav}"]
per_uav = true
"#,
    )
    .unwrap();
    fails(
        glo()
            .args(["mission", "--policy", "heuristic", "--domain-id", "107"])
            .arg("--suite")
            .arg(&suite),
        &["exited", "before the mission ended", "--bogus-"],
    );
}

#[test]
fn lock_step_names_what_it_waited_for_when_no_gateway_answers() {
    // A sim and an association node, but no gateways: step 0 cannot complete.
    let mut assoc = Command::new(bin("association_node"))
        .args(["--domain-id", "108", "--loopback"])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let r = std::panic::catch_unwind(|| {
        fails(
            Command::new(bin("sim_node")).args([
                "--domain-id",
                "108",
                "--loopback",
                "--step-timeout-s",
                "1",
                "--start-timeout-s",
                "3",
            ]),
            &[
                // Step 0 waits the start timeout (the nodes may still be starting).
                "within 3.0 s",
                "step 0: nothing from",
                "/uav0/setpoint",
                "/uav1/lora_config",
                "domain 108",
            ],
        )
    });
    let _ = assoc.kill();
    let _ = assoc.wait();
    let err = r.unwrap();
    // The association node answered, so it is not in the list.
    assert!(!err.contains("/association,"), "{err}");
}

#[test]
fn bad_node_parameters_are_named() {
    fails(
        Command::new(bin("sim_node")).env("ROS_DOMAIN_ID", "abc"),
        &["ROS_DOMAIN_ID=`abc`"],
    );
    fails(
        Command::new(bin("sim_node")).env("ROS_DOMAIN_ID", "300"),
        &["domain id 300 is out of range"],
    );
    let dir = std::env::temp_dir().join(format!("glo-mission-cfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("bad.toml");
    std::fs::write(&cfg, "[suite]\nrealtim = true\n").unwrap();
    fails(
        Command::new(bin("sim_node")).arg("--config").arg(&cfg),
        &["bad.toml", "realtim"],
    );
}

#[test]
fn a_mission_over_mavlink_with_the_sim_as_px4_equals_the_episode() {
    // Gateways stream setpoints as float32 NED over MAVLink 2 (signed), the sim plays each
    // UAV's PX4 (offboard handshake) and flies them: the float32 rounding (6e-5 m at 1000 m)
    // is far below the 0.39 m that separates the nearest moves, so the same moves are flown.
    let dir = std::env::temp_dir().join(format!("glo-mission-mav-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let key = dir.join("key");
    std::fs::write(&key, "a passphrase").unwrap();
    let mission = run_json(
        glo()
            .current_dir(root())
            .args([
                "mission",
                "--json",
                "--domain-id",
                "109",
                "--policy",
                "heuristic",
            ])
            .args([
                "--mavlink",
                "udpin:127.0.0.1:14650",
                "--mavlink-signing-key",
            ])
            .arg(&key),
    );
    let episode = run_json(glo().current_dir(root()).args([
        "episode",
        "--json",
        "--guard",
        "on",
        "--policy",
        "heuristic",
    ]));
    assert_same(&clean(&mission), &episode, 1e-9, "summary");
}

#[test]
fn stray_udp_senders_do_not_take_over_a_gateways_mavlink_link() {
    // Issue 14's reproduction: random datagrams (and valid, unsigned MAVLink claiming to be
    // the vehicle) sent to the gateways' MAVLink ports during the mission used to make their
    // sender the gateway's peer, and the mission died. The link now locks its peer to the
    // first sender of valid (signed) MAVLink of the vehicle's system and ignores the rest.
    let dir = std::env::temp_dir().join(format!("glo-mission-mav-stray-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let key = dir.join("key");
    std::fs::write(&key, "a passphrase").unwrap();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let noise = {
        let stop = std::sync::Arc::clone(&stop);
        std::thread::spawn(move || {
            let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
            let mut x = 0x9e37_79b9_7f4a_7c15u64;
            let mut sent = 0u64;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                for port in [14670u16, 14671] {
                    let bytes: Vec<u8> = (0..64)
                        .map(|_| {
                            x ^= x << 13;
                            x ^= x >> 7;
                            x ^= x << 17;
                            x as u8
                        })
                        .collect();
                    let _ = sock.send_to(&bytes, ("127.0.0.1", port));
                    sent += 1;
                }
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
            sent
        })
    };
    let mission = run_json(
        glo()
            .current_dir(root())
            .args([
                "mission",
                "--json",
                "--domain-id",
                "112",
                "--policy",
                "heuristic",
            ])
            .args([
                "--mavlink",
                "udpin:127.0.0.1:14670",
                "--mavlink-signing-key",
            ])
            .arg(&key)
            .args(["--log-dir"])
            .arg(dir.join("run")),
    );
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let sent = noise.join().unwrap();
    assert!(sent >= 100, "{sent} stray datagrams");
    let episode = run_json(glo().current_dir(root()).args([
        "episode",
        "--json",
        "--guard",
        "on",
        "--policy",
        "heuristic",
    ]));
    assert_same(&clean(&mission), &episode, 1e-9, "summary");
    let log = std::fs::read_to_string(dir.join("run").join("gateway_0.log")).unwrap();
    assert!(log.contains("MAVLink peer locked"), "{log}");
    let _ = std::fs::remove_dir_all(&dir);
}
