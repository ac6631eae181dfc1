//! Helpers shared by the mission tests (`mod common;` in each).

use serde_json::Value;

/// The JSON object a successful command printed; on failure, its exit code and stderr.
#[allow(dead_code)] // not every test binary that shares this module calls it
pub fn json_of(out: std::process::Output, what: &str) -> Value {
    assert!(
        out.status.success(),
        "{what} failed ({:?}):\n{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object on stdout")
}

/// The summary's numbers that `glo episode` also gives, to 1e-9 relative.
#[allow(dead_code)] // not every test binary that shares this module calls it
pub fn assert_equals_episode(mission: &Value, episode: &Value) {
    assert_equals_episode_within(mission, episode, 1e-9);
}

/// The summary's numbers that `glo episode` also gives, to `rel` relative (counts exactly,
/// as they are integers).
pub fn assert_equals_episode_within(mission: &Value, episode: &Value, rel: f64) {
    for k in [
        "ee_mbit_per_j",
        "ee_global_mbit_per_j",
        "ee_sys_sum_bit_per_j",
        "associated_mean",
        "decoded_mean",
        "reward_sum",
        "collisions",
        "arrived",
        "steps",
    ] {
        let (a, b) = (mission[k].as_f64().unwrap(), episode[k].as_f64().unwrap());
        assert!(
            (a - b).abs() <= rel * a.abs().max(b.abs()),
            "{k}: mission {a} vs episode {b}"
        );
    }
}

/// The gateway events of a mission summary as (step, uav, event).
#[allow(dead_code)]
pub fn gateway_events(summary: &Value) -> Vec<(u64, u64, String)> {
    summary["gateways"]["events"]
        .as_array()
        .expect("the summary's gateway events")
        .iter()
        .map(|e| {
            (
                e["step"].as_u64().unwrap(),
                e["uav"].as_u64().unwrap(),
                e["event"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

/// The steps at which gateway `uav` was lost and rejoined, when those are a summary's only two
/// gateway events (in that order, the loss inside the mission).
#[allow(dead_code)]
pub fn lost_then_rejoined(summary: &Value, uav: u64) -> (u64, u64) {
    let ev = gateway_events(summary);
    assert_eq!(ev.len(), 2, "{ev:?}");
    let ((lost, u0, e0), (back, u1, e1)) = (ev[0].clone(), ev[1].clone());
    assert_eq!(
        (u0, e0.as_str(), u1, e1.as_str()),
        (uav, "lost", uav, "rejoined")
    );
    let steps = summary["steps"].as_u64().unwrap();
    assert!(0 < lost && lost < back && back < steps, "{ev:?}");
    (lost, back)
}
