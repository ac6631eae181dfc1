//! UAVs on separate hosts (issue 16, item 4): each gateway in its own Linux network namespace,
//! the sim and the association node in another, joined by veth pairs on a bridge. Multicast is
//! switched off on every interface and `ROS_AUTOMATIC_DISCOVERY_RANGE=OFF` keeps DDS from
//! using it, so the participants find each other only through the unicast peers of
//! `ROS_STATIC_PEERS`, as on a network that does not carry multicast.
//!
//! The test creates the namespaces, the bridge and the links itself and removes them when it
//! ends, passed or failed. It needs the rights to do so (root, or CAP_NET_ADMIN and
//! CAP_SYS_ADMIN) and `ip` (iproute2); where they are missing it says so and passes without
//! flying, unless `GLO_REQUIRE_NETNS=1` makes that a failure.
//!
//! The lossy test also drops 5 % of the outgoing UDP datagrams on every link with nftables
//! (the kernel here has no netem); without `nft` it says so and passes without flying, unless
//! `GLO_REQUIRE_NETNS=1`.
//!
//! Each test uses its own DDS domain (64, 65, 66) and its own address block.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

mod common;
use common::{assert_equals_episode, json_of};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn glo() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_glo"));
    c.env("RUST_BACKTRACE", "0")
        .env_remove("ROS_DOMAIN_ID")
        .env_remove("GLO_MISSION_ID")
        .env_remove("ROS_STATIC_PEERS")
        .env_remove("ROS_AUTOMATIC_DISCOVERY_RANGE");
    c
}

fn ip(args: &[&str]) -> std::io::Result<Output> {
    Command::new("ip").args(args).stdin(Stdio::null()).output()
}

fn ok(args: &[&str]) {
    let out = ip(args).expect("running ip");
    assert!(
        out.status.success(),
        "ip {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Hosts made of network namespaces on one bridge, multicast off on every link: host 0 for
/// the sim and the association node, host 1 + N for gateway N. Dropping it removes them all.
struct Hosts {
    tag: String,
    bridge: String,
    namespaces: Vec<String>,
    addresses: Vec<String>,
}

impl Hosts {
    /// The host of the sim and the association node and one host per gateway of `uavs`, on
    /// the block 10.213.`block`.0/24; or why they cannot be made here.
    fn new(uavs: usize, block: u8) -> Result<Hosts, String> {
        let tag = format!("g{}b{block}", std::process::id() % 100_000);
        let probe = format!("{tag}p");
        match ip(&["netns", "add", &probe]) {
            Ok(o) if o.status.success() => {
                let _ = ip(&["netns", "del", &probe]);
            }
            Ok(o) => return Err(String::from_utf8_lossy(&o.stderr).trim().to_string()),
            Err(e) => return Err(format!("ip: {e}")),
        }
        let mut h = Hosts {
            bridge: format!("{tag}br"),
            tag,
            namespaces: Vec::new(),
            addresses: Vec::new(),
        };
        ok(&["link", "add", &h.bridge, "type", "bridge"]);
        ok(&["link", "set", &h.bridge, "multicast", "off"]);
        ok(&["link", "set", &h.bridge, "up"]);
        for i in 0..=uavs {
            let ns = h.host(i);
            let (outer, inner) = (format!("{}v{i}", h.tag), format!("{}i{i}", h.tag));
            let addr = format!("10.213.{block}.{}", i + 1);
            ok(&["netns", "add", &ns]);
            h.namespaces.push(ns.clone());
            ok(&[
                "link", "add", &outer, "type", "veth", "peer", "name", &inner,
            ]);
            ok(&["link", "set", &outer, "master", &h.bridge]);
            ok(&["link", "set", &outer, "multicast", "off"]);
            ok(&["link", "set", &outer, "up"]);
            ok(&["link", "set", &inner, "netns", &ns]);
            let x = |a: &[&str]| {
                let mut v = vec!["-n", ns.as_str()];
                v.extend_from_slice(a);
                ok(&v);
            };
            x(&["link", "set", "lo", "up"]);
            x(&["addr", "add", &format!("{addr}/24"), "dev", &inner]);
            x(&["link", "set", &inner, "multicast", "off"]);
            x(&["link", "set", &inner, "up"]);
            h.addresses.push(addr);
        }
        Ok(h)
    }

    /// Drops `pct` % of the UDP datagrams every host sends, at random (nftables `numgen`).
    fn drop_udp(&self, pct: u32) -> Result<(), String> {
        for ns in &self.namespaces {
            for rule in [
                "add table inet glo".to_string(),
                "add chain inet glo out { type filter hook output priority 0 ; }".to_string(),
                format!(
                    "add rule inet glo out udp dport 1-65535 numgen random mod 100 < {pct} drop"
                ),
            ] {
                let out = Command::new("ip")
                    .args(["netns", "exec", ns, "nft", &rule])
                    .output()
                    .map_err(|e| format!("nft: {e}"))?;
                if !out.status.success() {
                    return Err(format!(
                        "nft {rule}: {}",
                        String::from_utf8_lossy(&out.stderr).trim()
                    ));
                }
            }
        }
        Ok(())
    }

    /// The namespace of host `i`: `{tag}h0` for the sim and association, `{tag}g{N}` for
    /// gateway N (host N + 1).
    fn host(&self, i: usize) -> String {
        match i {
            0 => format!("{}h0", self.tag),
            i => format!("{}g{}", self.tag, i - 1),
        }
    }

    /// launch_scripts/suite_hosts.toml (every node in its host, see `glo mission --suite`)
    /// with this test's namespaces.
    fn suite(&self, dir: &Path) -> PathBuf {
        let text = std::fs::read_to_string(root().join("launch_scripts/suite_hosts.toml")).unwrap();
        let text = text
            .replace("\"glo-h0\"", &format!("\"{}\"", self.host(0)))
            .replace("\"glo-g{uav}\"", &format!("\"{}g{{uav}}\"", self.tag));
        assert!(
            !text.contains("\"glo-"),
            "a namespace of suite_hosts.toml was not replaced"
        );
        let p = dir.join("suite.toml");
        std::fs::write(&p, text).unwrap();
        p
    }

    /// `ROS_STATIC_PEERS`: every host.
    fn peers(&self) -> String {
        self.addresses.join(";")
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for ns in &self.namespaces {
            let _ = ip(&["netns", "del", ns]);
        }
        let _ = ip(&["link", "del", &self.bridge]);
        for ns in &self.namespaces {
            let _ = std::fs::remove_file(format!("/run/netns/{ns}"));
        }
    }
}

fn hosts_or_skip(n: usize, block: u8) -> Option<Hosts> {
    match Hosts::new(n, block) {
        Ok(h) => Some(h),
        Err(why) if std::env::var("GLO_REQUIRE_NETNS").as_deref() != Ok("1") => {
            eprintln!("SKIPPED: no network namespaces here ({why}); set GLO_REQUIRE_NETNS=1 to fail instead");
            None
        }
        Err(why) => panic!("GLO_REQUIRE_NETNS=1 but no network namespaces: {why}"),
    }
}

/// `glo episode --json` of the missions here (heuristic, seed 7) with `extra`.
fn episode(extra: &[&str]) -> serde_json::Value {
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
                "7",
            ])
            .args(extra)
            .output()
            .unwrap(),
        "glo episode",
    )
}

/// `glo mission` over the hosts, discovery by unicast peers only (`peers`, or none).
fn mission_on(
    hosts: &Hosts,
    dir: &Path,
    domain: &str,
    peers: Option<&str>,
    extra: &[&str],
) -> Output {
    let mut c = glo();
    c.current_dir(root())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")
        .env("RUST_LOG", "warn")
        .args(["mission", "--json", "--policy", "heuristic", "--seed", "7"])
        .args(["--network", "--domain-id", domain])
        .arg("--suite")
        .arg(hosts.suite(dir))
        .arg("--log-dir")
        .arg(dir.join("run"))
        .args(extra);
    if let Some(p) = peers {
        c.env("ROS_STATIC_PEERS", p);
    }
    c.output().unwrap()
}

#[test]
fn a_mission_with_every_gateway_on_its_own_host_equals_the_episode() {
    let Some(hosts) = hosts_or_skip(2, 64) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = mission_on(&hosts, dir.path(), "64", Some(&hosts.peers()), &[]);
    let logs = std::fs::read_dir(dir.path().join("run"))
        .map(|d| {
            d.flatten()
                .filter(|e| e.path().extension().is_some_and(|x| x == "log"))
                .map(|e| {
                    format!(
                        "--- {}\n{}",
                        e.path().display(),
                        std::fs::read_to_string(e.path()).unwrap_or_default()
                    )
                })
                .collect::<Vec<_>>()
                .join("\n")
        })
        .unwrap_or_default();
    assert!(
        out.status.success(),
        "the mission failed:\n{}\n{logs}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mission = json_of(out, "glo mission");
    assert_equals_episode(&mission, &episode(&[]));
    // Every gateway was up for the whole mission.
    let steps = mission["steps"].as_u64().unwrap();
    for g in mission["gateways"]["up_steps"]
        .as_array()
        .expect("up_steps")
    {
        assert_eq!(g.as_u64(), Some(steps), "{}", mission["gateways"]);
    }
}

#[test]
fn without_static_peers_the_hosts_do_not_find_each_other() {
    // The control: the same hosts and the same suite with no ROS_STATIC_PEERS. The sim and
    // the association node share a host (loopback peers), the gateways are reachable by
    // nothing but unicast discovery, so step 0 never completes. It shows that multicast is
    // really off and that the peers above are what joins the hosts.
    let Some(hosts) = hosts_or_skip(2, 65) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = mission_on(&hosts, dir.path(), "65", None, &["--start-timeout-s", "6"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success(),
        "a mission flew without peers:\n{err}"
    );
    for want in ["step 0: nothing from", "/uav0/setpoint", "/uav1/setpoint"] {
        assert!(err.contains(want), "no `{want}` in:\n{err}");
    }
    assert!(
        !err.contains("/association,"),
        "the association node answered on its own host:\n{err}"
    );
}

#[test]
fn a_lock_step_mission_over_links_that_drop_5_percent_equals_the_episode() {
    let Some(hosts) = hosts_or_skip(2, 66) else {
        return;
    };
    match hosts.drop_udp(5) {
        Ok(()) => {}
        Err(why) if std::env::var("GLO_REQUIRE_NETNS").as_deref() != Ok("1") => {
            eprintln!("SKIPPED: no nftables here ({why}); set GLO_REQUIRE_NETNS=1 to fail instead");
            return;
        }
        Err(why) => panic!("GLO_REQUIRE_NETNS=1 but nftables failed: {why}"),
    }
    let dir = tempfile::tempdir().unwrap();
    // 100 steps keep it short; every lost datagram is repaired (reliable step topics).
    let short = ["--set", "time.steps=100", "--set", "time.t_total_s=50"];
    let out = mission_on(&hosts, dir.path(), "66", Some(&hosts.peers()), &short);
    assert!(
        out.status.success(),
        "the mission failed over lossy links:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mission = json_of(out, "glo mission");
    assert_equals_episode(&mission, &episode(&short));
    assert_eq!(mission["gateways"]["events"], serde_json::json!([]));
    assert_eq!(mission["respawns"], serde_json::json!([]));
}
