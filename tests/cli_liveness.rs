//! Liveness and gateway loss: every node sends a heartbeat every 100 ms; a peer silent for 1 s
//! is dead. A lost gateway's EDs are re-associated to the remaining UAVs at the next step and
//! the mission goes on; a restarted gateway rejoins; a dead sim or association node stops the
//! nodes that remain, with a clear error, within 2 s. The nodes are started by hand here (no
//! supervisor), each test on its own DDS domain (65-69, 72).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

mod common;
use common::{gateway_events, lost_then_rejoined};

fn node(name: &str) -> Command {
    let p = Path::new(env!("CARGO_BIN_EXE_glo")).with_file_name(name);
    assert!(p.is_file(), "{} is not built", p.display());
    let mut c = Command::new(p);
    c.env_remove("ROS_DOMAIN_ID").env_remove("GLO_MISSION_ID");
    c
}

/// The tests time detections of 1 to 2 s: they run one at a time, so that their suites do not
/// compete for the CPU with each other.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// The nodes of one test, stopped (SIGKILL if SIGINT does not do) when dropped.
struct Suite {
    _turn: std::sync::MutexGuard<'static, ()>,
    dir: tempfile::TempDir,
    common: Vec<String>,
    procs: Vec<(String, Child)>,
}

impl Suite {
    fn new(domain: u16, extra: &[&str]) -> Suite {
        let mut common: Vec<String> = ["--domain-id", &domain.to_string(), "--loopback"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        common.extend(["--mission-id".into(), format!("{domain:x}")]);
        common.extend(extra.iter().map(|s| s.to_string()));
        Suite {
            _turn: ONE_AT_A_TIME
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner),
            dir: tempfile::tempdir().unwrap(),
            common,
            procs: Vec::new(),
        }
    }

    fn log(&self, name: &str) -> PathBuf {
        self.dir.path().join(format!("{name}.log"))
    }

    /// Starts `exe` with the common flags and `args`, stderr to NAME.log, stdout to NAME.out.
    fn start(&mut self, name: &str, exe: &str, args: &[&str]) {
        let err = std::fs::File::create(self.log(name)).unwrap();
        let out = std::fs::File::create(self.dir.path().join(format!("{name}.out"))).unwrap();
        let c = node(exe)
            .args(&self.common)
            .args(args)
            .stdout(Stdio::from(out))
            .stderr(Stdio::from(err))
            .spawn()
            .unwrap();
        self.procs.push((name.to_string(), c));
    }

    fn child(&mut self, name: &str) -> &mut Child {
        &mut self
            .procs
            .iter_mut()
            .find(|(n, _)| n == name)
            .expect("started")
            .1
    }

    fn kill(&mut self, name: &str) {
        let c = self.child(name);
        c.kill().unwrap();
        c.wait().unwrap();
    }

    /// Waits for `name` to exit; its exit code and how long it took.
    fn wait(&mut self, name: &str, within: Duration) -> (Option<i32>, Duration) {
        let t0 = Instant::now();
        let c = self.child(name);
        loop {
            if let Some(s) = c.try_wait().unwrap() {
                return (s.code(), t0.elapsed());
            }
            assert!(t0.elapsed() < within, "{name} still runs after {within:?}");
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn text(&self, name: &str) -> String {
        std::fs::read_to_string(self.log(name)).unwrap_or_default()
    }

    fn summary(&self) -> Value {
        let s = std::fs::read_to_string(self.dir.path().join("sim.out")).unwrap();
        serde_json::from_str(&s).unwrap_or_else(|e| panic!("{e}: {s}\n{}", self.text("sim")))
    }
}

impl Drop for Suite {
    fn drop(&mut self) {
        for (_, c) in &mut self.procs {
            let _ = Command::new("kill")
                .args(["-INT", &c.id().to_string()])
                .status();
        }
        let t0 = Instant::now();
        for (_, c) in &mut self.procs {
            while t0.elapsed() < Duration::from_secs(10) && c.try_wait().unwrap().is_none() {
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// A lock-step mission of 8000 steps (a few seconds on loopback) with the heuristic.
const LONG: &[&str] = &["--set", "time.steps=8000", "--set", "time.t_total_s=4000"];

/// A real-time mission of 150 steps of dt = 0.2 s (30 s).
const REALTIME: &[&str] = &["--set", "time.steps=150", "--set", "time.t_total_s=30"];

/// Flies one mission of the two gateways; with `loss`, gateway 1 is killed after `loss.0`
/// and, with `loss.1`, started again that much later.
fn flown(domain: u16, scenario: &[&str], sim: &[&str], loss: Option<(u64, Option<u64>)>) -> Value {
    let mut s = Suite::new(domain, scenario);
    s.start("association", "association_node", &[]);
    s.start("gateway_0", "gateway_node", &["--uav", "0"]);
    s.start("gateway_1", "gateway_node", &["--uav", "1"]);
    std::thread::sleep(Duration::from_millis(500));
    s.start("sim", "sim_node", sim);
    if let Some((kill_after_ms, restart_after_ms)) = loss {
        std::thread::sleep(Duration::from_millis(kill_after_ms));
        s.kill("gateway_1");
        if let Some(ms) = restart_after_ms {
            std::thread::sleep(Duration::from_millis(ms));
            s.start("gateway_1b", "gateway_node", &["--uav", "1"]);
        }
    }
    let (code, _) = s.wait("sim", Duration::from_secs(120));
    assert_eq!(code, Some(0), "{}", s.text("sim"));
    let summary = s.summary();
    if loss.is_some() {
        let sim = s.text("sim");
        assert!(sim.contains("gateway 1 lost"), "{sim}");
    }
    summary
}

fn numbers(s: &Value) -> String {
    format!(
        "EE {:.3} Mbit/J, {:.2} EDs served, gateway steps {}",
        s["ee_mbit_per_j"].as_f64().unwrap(),
        s["associated_mean"].as_f64().unwrap(),
        s["gateways"]["up_steps"]
    )
}

#[test]
fn in_lock_step_a_lost_gateways_eds_are_re_associated_and_a_restarted_gateway_rejoins() {
    let clean = flown(66, LONG, &["--step-timeout-s", "60"], None);
    let lost_only = flown(67, LONG, &["--step-timeout-s", "60"], Some((1500, None)));
    let rejoined = flown(
        65,
        LONG,
        &["--step-timeout-s", "60"],
        Some((1500, Some(2000))),
    );
    let steps = 8000u64;
    assert_eq!(clean["gateways"]["events"], serde_json::json!([]));
    assert_eq!(
        clean["gateways"]["up_steps"],
        serde_json::json!([steps, steps])
    );
    let ev = gateway_events(&lost_only);
    assert_eq!(ev.len(), 1, "{ev:?}");
    let (lost, uav, what) = ev[0].clone();
    assert_eq!((uav, what.as_str()), (1, "lost"));
    assert!(0 < lost && lost < steps, "{ev:?}");
    // Gateway 1 flew the steps before its loss, gateway 0 all of them.
    assert_eq!(
        lost_only["gateways"]["up_steps"],
        serde_json::json!([steps, lost])
    );
    // Without gateway 1 its EDs went to UAV 0 as far as range and quota allow: fewer EDs were
    // served on average, and no step failed.
    let (a_clean, a_lost) = (
        clean["associated_mean"].as_f64().unwrap(),
        lost_only["associated_mean"].as_f64().unwrap(),
    );
    assert!(a_lost < a_clean, "{a_lost} vs {a_clean}");
    assert_eq!(lost_only["steps"], steps);
    assert_eq!(lost_only["collisions"], 0);
    // Started again 2 s later, it gets the newest steps of the history, answers a current
    // step and flies again from the next one.
    let (lost2, back) = lost_then_rejoined(&rejoined, 1);
    assert_eq!(
        rejoined["gateways"]["up_steps"],
        serde_json::json!([steps, steps - (back - lost2)])
    );
    println!(
        "lock step, 8000 steps: clean {}; gateway 1 lost at step {lost}: {}; lost at {lost2} \
         and back at {back}: {}",
        numbers(&clean),
        numbers(&lost_only),
        numbers(&rejoined)
    );
}

#[test]
fn in_real_time_a_restarted_gateway_rejoins() {
    let lossy = flown(72, REALTIME, &["--realtime"], Some((8000, Some(8000))));
    let (lost, back) = lost_then_rejoined(&lossy, 1);
    // Killed about 8 s (40 steps) in, started again 8 s later: back after its start-up.
    assert!(
        (25..60).contains(&lost) && lost + 30 < back && back < 150,
        "lost at {lost}, back at {back}"
    );
    // Gateway 0 flew every step; gateway 1 the steps before its loss and after its rejoin (the
    // exact count of each step is the sim core's unit test; in real time the step a loss falls
    // in depends on timing, so only the bounds are checked here).
    let up = &lossy["gateways"]["up_steps"];
    assert_eq!(up[0], 150);
    let up1 = up[1].as_u64().unwrap();
    assert!(
        up1 >= lost && up1 <= 150 - (back - lost),
        "{up1}: lost at {lost}, back at {back}"
    );
    println!(
        "real time: up_steps {up1}, 150 - (back - lost) = {}",
        150 - (back - lost)
    );
    println!(
        "real time, 150 steps of 0.2 s: gateway 1 lost at step {lost}, back at {back}: {}",
        numbers(&lossy)
    );
}

#[test]
fn a_dead_association_node_stops_the_sim_within_2_s() {
    let mut s = Suite::new(68, LONG);
    s.start("association", "association_node", &[]);
    s.start("gateway_0", "gateway_node", &["--uav", "0"]);
    s.start("gateway_1", "gateway_node", &["--uav", "1"]);
    std::thread::sleep(Duration::from_millis(500));
    s.start("sim", "sim_node", &["--step-timeout-s", "60"]);
    std::thread::sleep(Duration::from_millis(1500));
    s.kill("association");
    let killed = Instant::now();
    let (code, _) = s.wait("sim", Duration::from_secs(10));
    let took = killed.elapsed();
    assert_eq!(code, Some(1));
    assert!(took < Duration::from_secs(2), "{took:?}");
    let sim = s.text("sim");
    assert!(sim.contains("the association node is gone"), "{sim}");
}

#[test]
fn a_dead_sim_stops_the_association_node_and_the_gateways_within_2_s() {
    let mut s = Suite::new(69, LONG);
    s.start("association", "association_node", &[]);
    s.start("gateway_0", "gateway_node", &["--uav", "0"]);
    s.start("gateway_1", "gateway_node", &["--uav", "1"]);
    std::thread::sleep(Duration::from_millis(500));
    s.start("sim", "sim_node", &["--step-timeout-s", "60"]);
    std::thread::sleep(Duration::from_millis(1500));
    s.kill("sim");
    let killed = Instant::now();
    for name in ["association", "gateway_0", "gateway_1"] {
        let (code, _) = s.wait(name, Duration::from_secs(10));
        assert_eq!(code, Some(1), "{name}");
        let took = killed.elapsed();
        assert!(took < Duration::from_secs(2), "{name}: {took:?}");
        let text = s.text(name);
        assert!(text.contains("the sim node is gone"), "{name}: {text}");
    }
}
