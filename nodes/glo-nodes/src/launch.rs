//! The plain launcher behind `glo mission`: starts the processes of `launch_scripts/suite.toml`
//! (sim, association, one gateway per UAV) on one config file, waits for the main node (the
//! sim) to finish the mission, then stops the others with SIGINT and collects the summary.
//!
//! A node that dies early stops the mission: the others are stopped and the error names the
//! node, its exit status and the tail of its log.

use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use serde::Deserialize;

/// The suite description shipped in `launch_scripts/suite.toml`.
pub const DEFAULT_SUITE: &str = include_str!("../../../launch_scripts/suite.toml");

/// One process of the suite.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeSpec {
    /// Process name for logs; `{uav}` is replaced for per-UAV nodes.
    pub name: String,
    /// Binary name, looked up in the launcher's binary directory.
    pub executable: String,
    /// Arguments; `{config}` and `{uav}` are replaced.
    #[serde(default)]
    pub args: Vec<String>,
    /// One process per UAV.
    #[serde(default)]
    pub per_uav: bool,
    /// The node whose exit ends the mission and whose stdout is the summary.
    #[serde(default)]
    pub main: bool,
}

/// The whole suite.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuiteSpec {
    pub node: Vec<NodeSpec>,
}

impl SuiteSpec {
    /// Parses a suite description; exactly one node must be `main`.
    pub fn parse(text: &str, origin: &str) -> Result<SuiteSpec> {
        let s: SuiteSpec =
            toml::from_str(text).with_context(|| format!("suite description {origin}"))?;
        let mains = s.node.iter().filter(|n| n.main).count();
        if mains != 1 {
            bail!("suite description {origin}: {mains} nodes are marked main, exactly one must be");
        }
        if s.node.iter().any(|n| n.main && n.per_uav) {
            bail!("suite description {origin}: the main node cannot be per_uav");
        }
        Ok(s)
    }
}

/// One process to start.
#[derive(Debug, Clone)]
pub struct Process {
    pub name: String,
    pub program: PathBuf,
    pub args: Vec<String>,
    pub main: bool,
}

/// The processes of a suite for `uavs` UAVs on `config`, binaries from `bin_dir`; `main_args`
/// are appended to the main node's arguments.
pub fn plan(
    spec: &SuiteSpec,
    bin_dir: &Path,
    config: &Path,
    uavs: usize,
    main_args: &[String],
) -> Result<Vec<Process>> {
    let mut out = Vec::new();
    for n in &spec.node {
        let program = bin_dir.join(format!("{}{}", n.executable, std::env::consts::EXE_SUFFIX));
        if !program.is_file() {
            bail!(
                "{} not found in {} (build the workspace: cargo build --release)",
                n.executable,
                bin_dir.display()
            );
        }
        let instances: Vec<Option<usize>> = if n.per_uav {
            (0..uavs).map(Some).collect()
        } else {
            vec![None]
        };
        for u in instances {
            let sub = |s: &str| {
                let s = s.replace("{config}", &config.display().to_string());
                match u {
                    Some(u) => s.replace("{uav}", &u.to_string()),
                    None => s,
                }
            };
            let mut args: Vec<String> = n.args.iter().map(|a| sub(a)).collect();
            if n.main {
                args.extend(main_args.iter().cloned());
            }
            out.push(Process {
                name: sub(&n.name),
                program: program.clone(),
                args,
                main: n.main,
            });
        }
    }
    Ok(out)
}

/// What a finished suite produced.
#[derive(Debug)]
pub struct Outcome {
    /// The main node's stdout.
    pub main_stdout: String,
    /// Where each process's stderr went.
    pub logs: Vec<(String, PathBuf)>,
}

struct Running {
    name: String,
    child: Child,
    log: PathBuf,
    main: bool,
}

fn tail(path: &Path, lines: usize) -> String {
    let mut s = String::new();
    if let Ok(mut f) = File::open(path) {
        let _ = f.read_to_string(&mut s);
    }
    let v: Vec<&str> = s.lines().collect();
    v[v.len().saturating_sub(lines)..].join("\n")
}

fn interrupt(child: &Child) {
    // SAFETY: kill(2) with a pid we own and a valid signal number has no memory effects.
    unsafe {
        libc::kill(child.id() as libc::pid_t, libc::SIGINT);
    }
}

fn stop_all(running: &mut [Running], grace: Duration) -> Vec<(String, Option<ExitStatus>)> {
    // An exited child not yet waited for keeps its pid (a zombie), so signalling is safe.
    for r in running.iter() {
        interrupt(&r.child);
    }
    let until = Instant::now() + grace;
    let mut out = Vec::new();
    for r in running.iter_mut() {
        let status = loop {
            match r.child.try_wait() {
                Ok(Some(s)) => break Some(s),
                Ok(None) if Instant::now() < until => std::thread::sleep(Duration::from_millis(10)),
                _ => {
                    tracing::warn!(node = %r.name, "did not stop on SIGINT; killing it");
                    let _ = r.child.kill();
                    break r.child.wait().ok();
                }
            }
        };
        out.push((r.name.clone(), status));
    }
    out
}

/// Starts the processes with stderr to `log_dir/NAME.log`, waits for the main one (at most
/// `timeout`), stops the others, and returns the main node's stdout.
pub fn run(processes: &[Process], log_dir: &Path, timeout: Duration) -> Result<Outcome> {
    std::fs::create_dir_all(log_dir)
        .with_context(|| format!("creating the log directory {}", log_dir.display()))?;
    let mut running: Vec<Running> = Vec::new();
    for p in processes {
        let log = log_dir.join(format!("{}.log", p.name));
        let err = File::create(&log).with_context(|| format!("creating {}", log.display()))?;
        let mut cmd = Command::new(&p.program);
        cmd.args(&p.args)
            .stdin(Stdio::null())
            .stderr(Stdio::from(err))
            .stdout(if p.main {
                Stdio::piped()
            } else {
                Stdio::null()
            });
        tracing::debug!(node = %p.name, program = %p.program.display(), args = ?p.args, "starting");
        match cmd.spawn() {
            Ok(child) => running.push(Running {
                name: p.name.clone(),
                child,
                log,
                main: p.main,
            }),
            Err(e) => {
                stop_all(&mut running, Duration::from_secs(2));
                return Err(e).with_context(|| format!("starting {}", p.program.display()));
            }
        }
    }
    let logs: Vec<(String, PathBuf)> = running
        .iter()
        .map(|r| (r.name.clone(), r.log.clone()))
        .collect();
    let main_idx = running.iter().position(|r| r.main).expect("one main node");
    // The main node's stdout, read on a thread so that a large output cannot block it.
    let mut stdout = running[main_idx].child.stdout.take().expect("piped");
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stdout.read_to_string(&mut s);
        s
    });
    let deadline = Instant::now() + timeout;
    let main_status = loop {
        if let Some(s) = running[main_idx]
            .child
            .try_wait()
            .context("waiting for the main node")?
        {
            break s;
        }
        for (i, r) in running.iter_mut().enumerate() {
            if i == main_idx {
                continue;
            }
            if let Some(s) = r.child.try_wait().context("watching the nodes")? {
                let (name, log) = (r.name.clone(), r.log.clone());
                stop_all(&mut running, Duration::from_secs(2));
                bail!(
                    "{name} exited ({s}) before the mission ended; the suite was stopped. \
                     Its log ({}):\n{}",
                    log.display(),
                    tail(&log, 15)
                );
            }
        }
        if Instant::now() > deadline {
            stop_all(&mut running, Duration::from_secs(2));
            bail!(
                "the mission did not end within {:.0} s; the suite was stopped (logs in {})",
                timeout.as_secs_f64(),
                log_dir.display()
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let main_out = reader.join().unwrap_or_default();
    let (main_name, main_log) = (
        running[main_idx].name.clone(),
        running[main_idx].log.clone(),
    );
    let others: Vec<Running> = running.drain(..).filter(|r| !r.main).collect();
    let mut others = others;
    for (name, status) in stop_all(&mut others, Duration::from_secs(5)) {
        match status {
            Some(s) if s.success() => {}
            Some(s) => tracing::warn!(node = %name, status = %s, "node did not exit cleanly"),
            None => tracing::warn!(node = %name, "node's exit status is unknown"),
        }
    }
    if !main_status.success() {
        bail!(
            "{main_name} failed ({main_status}); its log ({}):\n{}",
            main_log.display(),
            tail(&main_log, 15)
        );
    }
    Ok(Outcome {
        main_stdout: main_out,
        logs,
    })
}
