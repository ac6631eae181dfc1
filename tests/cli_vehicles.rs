//! `glo mission --vehicle mavlink|px4-dds`: the loop closed through autopilots. The stand-in
//! PX4s of `vehicle_node` fly the gateways' setpoints and report where they are
//! (LOCAL_POSITION_NED, or PX4's VehicleLocalPosition over uXRCE-DDS), and the sim takes the
//! UAVs' positions from those reports (`sim_node --vehicle-source`). With the ideal vehicle,
//! which lands exactly on each setpoint, the mission equals `glo episode` to the float32
//! rounding of the autopilots' positions; with dynamics it does not, and says what it cost.
//!
//! Each test uses its own DDS domain and MAVLink ports, so that tests running in parallel do
//! not meet.

mod common;

use std::path::Path;
use std::process::Command;

use common::{assert_equals_episode_within, json_of};
use serde_json::Value;

fn glo() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_glo"));
    c.env("RUST_BACKTRACE", "0").env_remove("ROS_DOMAIN_ID");
    c.current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."));
    c
}

const SCENARIO: [&str; 6] = ["--uavs", "2", "--eds", "50", "--seed", "3"];

fn episode() -> Value {
    json_of(
        glo()
            .args([
                "episode",
                "--json",
                "--guard",
                "on",
                "--policy",
                "heuristic",
            ])
            .args(SCENARIO)
            .output()
            .unwrap(),
        "glo episode",
    )
}

fn mission(domain: u16, extra: &[&str]) -> Value {
    json_of(
        glo()
            .args(["mission", "--json", "--policy", "heuristic", "--domain-id"])
            .arg(domain.to_string())
            .args(SCENARIO)
            .args(extra)
            .output()
            .unwrap(),
        "glo mission",
    )
}

/// The figures of `glo episode` agree to float32 rounding of positions (1e-6 relative); the
/// counts exactly; and every vehicle reported every step (none lost, none refused).
fn assert_equals_episode_to_f32(m: &Value, e: &Value, source: &str) {
    assert_equals_episode_within(m, e, 1e-6);
    assert_eq!(m["outside_area"], e["outside_area"], "{source}");
    assert_eq!(e["arrived"], 2, "the heuristic brings both UAVs home");
    let v = &m["vehicles"];
    assert_eq!(v["source"], source);
    assert_eq!(v["lost_steps"], serde_json::json!([0, 0]), "{v}");
    assert_eq!(v["refused_reports"], serde_json::json!([0, 0]), "{v}");
    assert_eq!(v["events"], serde_json::json!([]), "{v}");
    assert_eq!(m["dropped"], serde_json::json!({}), "{source}");
}

#[test]
fn a_mission_flown_by_ideal_mavlink_vehicles_equals_the_episode() {
    let m = mission(
        61,
        &["--vehicle", "mavlink", "--mavlink", "udpin:127.0.0.1:15740"],
    );
    assert_equals_episode_to_f32(&m, &episode(), "mavlink");
}

#[test]
fn a_mission_flown_by_ideal_px4_vehicles_over_dds_equals_the_episode() {
    let m = mission(62, &["--px4-dds"]);
    assert_equals_episode_to_f32(&m, &episode(), "px4-dds");
}

#[test]
fn a_vehicle_with_dynamics_does_not_land_on_its_setpoints_and_the_mission_says_so() {
    let m = mission(63, &["--px4-dds", "--vehicle-dynamics", "rough"]);
    let e = episode();
    assert_eq!(m["steps"], 400);
    assert_eq!(m["vehicles"]["lost_steps"], serde_json::json!([0, 0]));
    // Lag, bounded acceleration, wind and 2 m of position noise: the UAVs are not where the
    // model would have put them, so the channel and the EE differ.
    let (a, b) = (
        m["ee_mbit_per_j"].as_f64().unwrap(),
        e["ee_mbit_per_j"].as_f64().unwrap(),
    );
    assert!((a - b).abs() > 1e-4 * b, "EE {a} vs the ideal {b}");
    // Reproducible: the same seed flies the same mission (lock step on sim time).
    let again = mission(63, &["--px4-dds", "--vehicle-dynamics", "rough"]);
    assert_eq!(again["ee_mbit_per_j"], m["ee_mbit_per_j"]);
    assert_eq!(again["arrived"], m["arrived"]);
}

/// Train-deploy parity with dynamics (issue 25): `glo episode --dynamics mild` flies, inside the
/// model, the mission that stand-in PX4s with the same dynamics and seed fly over DDS: every
/// figure agrees to the float32 rounding of PX4's setpoints (1e-4 relative; the vehicle's noise
/// draws are the same), with the return guard (on in missions) both UAVs are home, and the
/// sim's summary counts the steps the gateways' guards flew (their LoRa configurations say so)
/// exactly as the episode does; without the guard nothing takes over.
#[test]
fn a_mission_flown_by_mild_px4_vehicles_equals_the_episode_with_those_dynamics() {
    let m = mission(
        64,
        &[
            "--px4-dds",
            "--vehicle-dynamics",
            "mild",
            "--vehicle-seed",
            "4",
        ],
    );
    let mild_episode = |guard: &str| {
        json_of(
            glo()
                .args([
                    "episode",
                    "--json",
                    "--guard",
                    guard,
                    "--policy",
                    "heuristic",
                ])
                .args(["--dynamics", "mild", "--set", "dynamics.seed=4"])
                .args(SCENARIO)
                .output()
                .unwrap(),
            "glo episode",
        )
    };
    let e = mild_episode("on");
    assert_equals_episode_within(&m, &e, 1e-4);
    assert_eq!(m["arrived"], 2, "{m}");
    let (dm, de) = (&m["final_d_cs_m"], &e["final_d_cs_m"]);
    for u in 0..2 {
        let (a, b) = (dm[u].as_f64().unwrap(), de[u].as_f64().unwrap());
        assert!(
            (a - b).abs() < 0.01,
            "UAV {u} ended {a} m vs {b} m from the CS"
        );
    }
    // The guard took both over in the episode.
    assert!(
        e["guard_steps"]
            .as_array()
            .unwrap()
            .iter()
            .all(|g| g.as_u64().unwrap() > 0),
        "{e}"
    );
    assert_eq!(
        m["guard_steps"], e["guard_steps"],
        "mission {m}\nepisode {e}"
    );
    let off = mild_episode("off");
    assert!(
        off["guard_steps"]
            .as_array()
            .unwrap()
            .iter()
            .all(|g| g.as_u64() == Some(0)),
        "{off}"
    );
}

#[test]
fn bad_vehicle_flags_are_refused_by_name() {
    let out = glo()
        .args(["mission", "--vehicle", "gazebo"])
        .args(SCENARIO)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--vehicle `gazebo`: use mavlink or px4-dds"),
        "{err}"
    );
    let out = glo()
        .args(["mission", "--px4-dds", "--vehicle-dynamics", "wobbly"])
        .args(SCENARIO)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("wobbly") && err.contains("mild"), "{err}");
}
