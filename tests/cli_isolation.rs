//! Missions on one DDS domain are their own: every keyed sample carries the mission id that
//! `glo mission` picks, poses and setpoints are taken only from the participants that vouched
//! for them, and what another mission (or an orphan node) sends is ignored and counted.
//!
//! The reproductions of issue 14: two missions at once on one domain used to exit 0 with EE
//! 36.4 and 22 collisions (right: 7.64 and 0), and a mission beside the orphan association
//! node and gateways of an earlier one exited 0 with EE 8.52 instead of 7.70.
//!
//! Each test uses its own DDS domain (61, 62) so that tests running in parallel do not meet.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

mod common;
use common::{assert_equals_episode, json_of};

fn glo() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_glo"));
    c.env("RUST_BACKTRACE", "0")
        .env_remove("ROS_DOMAIN_ID")
        .env_remove("GLO_MISSION_ID");
    c
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn node(name: &str) -> Command {
    let p = Path::new(env!("CARGO_BIN_EXE_glo")).with_file_name(name);
    assert!(p.is_file(), "{} is not built", p.display());
    let mut c = Command::new(p);
    c.env("RUST_LOG", "warn").env_remove("ROS_DOMAIN_ID");
    c
}

fn episode(seed: &str) -> Value {
    json_of(
        glo()
            .current_dir(root())
            .args([
                "episode",
                "--json",
                "--guard",
                "on",
                "--policy",
                "heuristic",
                "--seed",
                seed,
            ])
            .output()
            .unwrap(),
        "glo episode",
    )
}

/// The drop kinds of a summary's `dropped`, over all topics, with their totals.
fn dropped_kinds(summary: &Value) -> std::collections::BTreeMap<String, u64> {
    let mut kinds = std::collections::BTreeMap::new();
    for (_, by_kind) in summary["dropped"]
        .as_object()
        .expect("dropped is an object")
    {
        for (k, n) in by_kind.as_object().unwrap() {
            *kinds.entry(k.clone()).or_insert(0) += n.as_u64().unwrap();
        }
    }
    kinds
}

#[test]
fn two_missions_at_once_on_one_domain_both_equal_their_episodes() {
    let start = |seed: &str, mission: &str| {
        glo()
            .current_dir(root())
            .args(["mission", "--json", "--policy", "heuristic", "--seed", seed])
            .args(["--domain-id", "61", "--mission-id", mission])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let a = start("7", "a7");
    let b = start("8", "b8");
    let (a, b) = (
        json_of(a.wait_with_output().unwrap(), "mission a"),
        json_of(b.wait_with_output().unwrap(), "mission b"),
    );
    assert_eq!(a["mission"], "00000000000000a7");
    assert_eq!(b["mission"], "00000000000000b8");
    assert_equals_episode(&a, &episode("7"));
    assert_equals_episode(&b, &episode("8"));
    // Each sim saw the other's samples and took none: only other-mission and unvouched drops,
    // nothing refused (no sample of its own mission was bad).
    for s in [&a, &b] {
        let kinds = dropped_kinds(s);
        assert!(
            kinds
                .keys()
                .all(|k| k == "other_mission" || k == "unvouched"),
            "{kinds:?}"
        );
    }
    assert!(
        dropped_kinds(&a).values().sum::<u64>() + dropped_kinds(&b).values().sum::<u64>() > 0,
        "the missions ran at the same time and must have met"
    );
}

/// Stops a node with SIGINT (it shuts down cleanly), then SIGKILL if it lingers.
fn stop(mut c: Child) {
    let _ = Command::new("kill")
        .args(["-INT", &c.id().to_string()])
        .status();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(10) {
        if c.try_wait().unwrap().is_some() {
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = c.kill();
    let _ = c.wait();
}

#[test]
fn orphan_nodes_of_another_mission_are_ignored_and_counted() {
    // The association node and both gateways of an earlier mission, still up on domain 62.
    let dir = tempfile::tempdir().unwrap();
    let log = |name: &str| std::fs::File::create(dir.path().join(name)).unwrap();
    let common = ["--domain-id", "62", "--loopback", "--mission-id", "01d"];
    let mut orphans = vec![node("association_node")
        .args(common)
        .stderr(log("association.log"))
        .spawn()
        .unwrap()];
    for u in 0..2 {
        orphans.push(
            node("gateway_node")
                .args(common)
                .args(["--uav", &u.to_string(), "--policy", "random"])
                .stderr(log(&format!("gateway_{u}.log")))
                .spawn()
                .unwrap(),
        );
    }
    std::thread::sleep(Duration::from_secs(2));
    let mission = glo()
        .current_dir(root())
        .args(["mission", "--json", "--policy", "heuristic", "--seed", "7"])
        .args(["--domain-id", "62"])
        .output()
        .unwrap();
    for o in orphans {
        stop(o);
    }
    let mission = json_of(mission, "the mission beside the orphans");
    assert_equals_episode(&mission, &episode("7"));
    let kinds = dropped_kinds(&mission);
    assert!(!kinds.contains_key("refused"), "{kinds:?}");
    // Without isolation the orphans took the new mission's gains and poses and answered them;
    // now each of them saw the mission's samples and ignored them, by name.
    for name in ["association.log", "gateway_0.log", "gateway_1.log"] {
        let text = std::fs::read_to_string(dir.path().join(name)).unwrap();
        assert!(
            text.contains("ignored a sample of mission")
                && text.contains("(this is mission 000000000000001d)"),
            "{name}:\n{text}"
        );
    }
}
