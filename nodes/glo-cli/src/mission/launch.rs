//! The plain launcher and supervisor behind `glo mission`: it starts the recorder of
//! `--record` (an observer: started first, ready once it writes its ready file, stopped last)
//! and the processes of the suite description (sim, association, one gateway per UAV), waits
//! for the main node (the sim) to finish the mission, then stops the other nodes with SIGINT,
//! then the observers, and collects the summary.
//!
//! Each node runs its binary (`sim_node`, ...) from the directory beside `glo` or `--bin-dir`;
//! when the binary is not beside `glo`, `glo` itself runs the node (`glo node sim ...`, the
//! same code: see `glo_nodes::cli`), so `cargo run -- mission`, which builds only `glo`, flies
//! a whole mission (`Binaries`). An explicit `--bin-dir` must hold every binary.
//!
//! The suite description is `nodes/glo-cli/suite.toml`, embedded at build time from this crate
//! (`DEFAULT_SUITE`), so `glo` needs no file beside it; `glo mission --suite FILE` reads another
//! one at run time, and `launch_scripts/glo.launch.py` reads the same file when it runs.
//!
//! A node that dies early stops the mission (the others are stopped and the error names the
//! node, its exit status and the tail of its log), unless the suite description has it
//! `respawn`, as ROS 2 launch's `respawn`, `respawn_delay` and `respawn_max_retries`: it is
//! started again after its delay, with the same arguments, its stderr appended to the same
//! log, and every exit is reported in the run's `respawns` (`Respawned`). The built-in suite
//! respawns the gateways (the sim counts a lost gateway's steps and re-associates its EDs
//! meanwhile; see docs/node-suite.md, "Liveness and gateway loss"); a dead sim or association node stops the
//! suite. A node that has used up its retries stays down and the mission goes on without it.
//! An instance that exits within `MIN_UPTIME` (2 s) of its start is not respawned: it failed to
//! start (a policy its card refuses, a bad config), and the suite stops naming it.
//!
//! Supervision: no child outlives the launcher.
//! - SIGINT, SIGTERM or SIGHUP to the launcher (`catch_stop_signals`, which `Supervisor::new`
//!   installs) stop everything as the mission's end does: SIGINT to every node (SIGKILL after a
//!   grace period), then to the observers, and the run fails with `Interrupted`, naming the
//!   signal and the processes it stopped.
//! - If the launcher dies without a chance to do so (SIGKILL, a crash), the kernel sends every
//!   child SIGTERM (`die_with_parent`: Linux `PR_SET_PDEATHSIG`, set between fork and exec, so
//!   there is no window in which the child runs without it; a child whose launcher died before
//!   that point does not start). The nodes stop on SIGTERM as on SIGINT, and the recorder closes
//!   its bag. This watches the launching *thread*: launch from a thread that lives as long as
//!   the launcher (glo uses its main thread).
//! - Each child's name and pid are appended to `RUN_DIR/pids` (`record_pid`), one `NAME PID`
//!   line each, for tools and tests; its stderr goes to `RUN_DIR/NAME.log`.
//! - A `Supervisor` dropped with processes still running (an error path) stops them.

use std::fs::File;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicI32, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use serde::Deserialize;

/// The suite description shipped with glo (`nodes/glo-cli/suite.toml`).
pub const DEFAULT_SUITE: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/suite.toml"));

/// Where `DEFAULT_SUITE` comes from, for messages.
pub const DEFAULT_SUITE_ORIGIN: &str = "nodes/glo-cli/suite.toml (built in)";

/// How long the nodes get to exit after SIGINT when the run is cut short (a failure, a signal).
const ABORT_GRACE: Duration = Duration::from_secs(2);

/// How long the nodes get to exit after SIGINT at the mission's end.
const END_GRACE: Duration = Duration::from_secs(5);

/// The launcher was asked to stop by a signal; the processes it had started were stopped.
#[derive(Debug, Clone, thiserror::Error)]
#[error("interrupted by {signal}: stopped {}", names(.stopped))]
pub struct Interrupted {
    /// The signal's name (SIGINT, SIGTERM, SIGHUP).
    pub signal: &'static str,
    /// The processes that were stopped.
    pub stopped: Vec<String>,
}

fn names(stopped: &[String]) -> String {
    if stopped.is_empty() {
        "nothing (no process had started)".into()
    } else {
        stopped.join(", ")
    }
}

static STOP_SIGNAL: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_stop_signal(sig: libc::c_int) {
    // Only an atomic store: async-signal-safe.
    STOP_SIGNAL.store(sig, Ordering::SeqCst);
}

/// Makes SIGINT, SIGTERM and SIGHUP request a stop (`stop_requested`) instead of killing the
/// process at once, so that it can stop its children first; idempotent.
pub fn catch_stop_signals() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        for sig in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
            // SAFETY: the handler only stores to an atomic; the sigaction is fully initialised.
            unsafe {
                let mut sa: libc::sigaction = std::mem::zeroed();
                sa.sa_sigaction = on_stop_signal as extern "C" fn(libc::c_int) as usize;
                sa.sa_flags = libc::SA_RESTART;
                libc::sigemptyset(&mut sa.sa_mask);
                libc::sigaction(sig, &sa, std::ptr::null_mut());
            }
        }
    });
}

/// The name of the signal that requested a stop since `catch_stop_signals`, if one did.
pub fn stop_requested() -> Option<&'static str> {
    match STOP_SIGNAL.load(Ordering::SeqCst) {
        0 => None,
        libc::SIGINT => Some("SIGINT"),
        libc::SIGTERM => Some("SIGTERM"),
        libc::SIGHUP => Some("SIGHUP"),
        _ => Some("a signal"),
    }
}

/// Makes the process `cmd` starts receive SIGTERM when the calling thread (the launcher) dies
/// (Linux `PR_SET_PDEATHSIG`; elsewhere a no-op).
pub fn die_with_parent(cmd: &mut Command) {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::process::CommandExt;
        let parent = std::process::id() as libc::pid_t;
        // SAFETY: the closure runs between fork and exec and calls only async-signal-safe
        // functions (prctl, getppid) without allocating.
        unsafe {
            cmd.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                // The launcher died before the prctl: do not start an orphan.
                if libc::getppid() != parent {
                    return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
                }
                Ok(())
            });
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = cmd;
}

/// Appends `NAME PID` to `dir/pids`, the list of the processes a launcher started.
pub fn record_pid(dir: &Path, name: &str, pid: u32) -> Result<()> {
    let path = dir.join("pids");
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .with_context(|| format!("opening {}", path.display()))?;
    writeln!(f, "{name} {pid}").with_context(|| format!("writing {}", path.display()))
}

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
    /// A command the node runs under, as ROS 2 launch's `prefix` (e.g. `["ip", "netns",
    /// "exec", "glo-uav{uav}"]` to run each gateway in its own network namespace); `{config}`
    /// and `{uav}` are replaced. It must exec the node (keep its pid), so that the supervisor
    /// stops the node itself.
    #[serde(default)]
    pub prefix: Vec<String>,
    /// Start the node again when it exits before the mission ends (ROS 2 launch's `respawn`);
    /// the main node cannot.
    #[serde(default)]
    pub respawn: bool,
    /// Seconds between an exit and the new start (ROS 2 launch's `respawn_delay`, default 0).
    #[serde(default)]
    pub respawn_delay: Option<f64>,
    /// How many times it is started again at most; -1 (the default) for no limit (ROS 2
    /// launch's `respawn_max_retries`).
    #[serde(default)]
    pub respawn_max_retries: Option<i64>,
}

/// Longest respawn delay a suite description may ask for, seconds.
const MAX_RESPAWN_DELAY_S: f64 = 3600.0;

impl NodeSpec {
    /// Its restart policy (`None`: an exit before the mission's end stops the suite); checks
    /// the respawn keys.
    fn respawn_policy(&self, origin: &str) -> Result<Option<Respawn>> {
        let n = &self.name;
        if !self.respawn {
            if self.respawn_delay.is_some() || self.respawn_max_retries.is_some() {
                bail!("suite description {origin}: node {n} sets respawn_delay or respawn_max_retries without respawn = true");
            }
            return Ok(None);
        }
        if self.main {
            bail!("suite description {origin}: node {n} is main and cannot respawn (its exit ends the mission)");
        }
        let delay = self.respawn_delay.unwrap_or(0.0);
        if !(0.0..=MAX_RESPAWN_DELAY_S).contains(&delay) {
            bail!("suite description {origin}: node {n}: respawn_delay {delay} must be 0 to {MAX_RESPAWN_DELAY_S} s");
        }
        let max_retries = match self.respawn_max_retries.unwrap_or(-1) {
            -1 => None,
            r if (0..=i64::from(u32::MAX)).contains(&r) => Some(r as u32),
            r => bail!("suite description {origin}: node {n}: respawn_max_retries {r} must be -1 (no limit) or >= 0"),
        };
        Ok(Some(Respawn {
            delay: Duration::from_secs_f64(delay),
            max_retries,
        }))
    }
}

/// When and how often a node that exits early is started again.
#[derive(Debug, Clone, PartialEq)]
pub struct Respawn {
    /// Between the exit and the new start.
    pub delay: Duration,
    /// At most this many new starts (`None`: no limit).
    pub max_retries: Option<u32>,
}

/// One early exit of a respawning node (the run's `respawns`, in the order they happened).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Respawned {
    /// The process's name.
    pub process: String,
    /// Its exit status, as `std::process::ExitStatus` prints it.
    pub exit: String,
    /// Seconds from the start of the suite to the exit.
    pub exited_at_s: f64,
    /// Seconds from the start of the suite to the new start; `None` when it was not started
    /// again (its retries used up, the new start failed, or the mission ended first).
    pub restarted_at_s: Option<f64>,
    /// Its new pid.
    pub pid: Option<u32>,
}

/// What a run returns: the main node's stdout and the respawns.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOutput {
    /// The main node's stdout (the mission summary).
    pub stdout: String,
    /// Every early exit of a respawning node.
    pub respawns: Vec<Respawned>,
}

/// The whole suite.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuiteSpec {
    /// Its processes, in start order.
    pub node: Vec<NodeSpec>,
    /// Where it was read from, for messages.
    #[serde(skip)]
    pub origin: String,
}

impl SuiteSpec {
    /// Parses a suite description; exactly one node must be `main`.
    pub fn parse(text: &str, origin: &str) -> Result<SuiteSpec> {
        let mut s: SuiteSpec =
            toml::from_str(text).with_context(|| format!("suite description {origin}"))?;
        s.origin = origin.to_string();
        let mains = s.node.iter().filter(|n| n.main).count();
        if mains != 1 {
            bail!("suite description {origin}: {mains} nodes are marked main, exactly one must be");
        }
        if s.node.iter().any(|n| n.main && n.per_uav) {
            bail!("suite description {origin}: the main node cannot be per_uav");
        }
        for n in &s.node {
            n.respawn_policy(origin)?;
        }
        Ok(s)
    }

    /// The suite description in `path`, or the built-in one.
    pub fn load(path: Option<&Path>) -> Result<SuiteSpec> {
        match path {
            Some(p) => SuiteSpec::parse(
                &std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
                &p.display().to_string(),
            ),
            None => SuiteSpec::parse(DEFAULT_SUITE, DEFAULT_SUITE_ORIGIN),
        }
    }
}

/// What a process is to a run.
#[derive(Debug, Clone, PartialEq)]
pub enum Role {
    /// The node whose exit ends the run; its stdout is the run's output.
    Main,
    /// A node of the suite: its early exit stops the run; stopped when the main one has ended.
    Node,
    /// Watches the suite (the recorder): started before it, ready once `ready_file` exists
    /// (within `ready_within`), stopped after it with `stop_within` to exit, successfully.
    Observer {
        ready_file: PathBuf,
        ready_within: Duration,
        stop_within: Duration,
    },
}

/// One process to start.
#[derive(Debug, Clone)]
pub struct Process {
    /// Its name: logs, `pids`, messages.
    pub name: String,
    /// The program.
    pub program: PathBuf,
    /// Its arguments.
    pub args: Vec<String>,
    /// What it is to the run.
    pub role: Role,
    /// Its restart policy (nodes only; `None`: its early exit stops the run).
    pub respawn: Option<Respawn>,
}

/// Where the suite's programs come from.
#[derive(Debug, Clone)]
pub struct Binaries {
    /// The directory of the node binaries (`sim_node`, ...).
    pub dir: PathBuf,
    /// `glo` itself, which runs a node whose binary `dir` lacks as `glo node KIND` (see
    /// `glo_nodes::cli`); `None` when `dir` was given explicitly (`--bin-dir`) and must hold
    /// every binary.
    pub fallback: Option<PathBuf>,
}

impl Binaries {
    /// The node binaries beside `glo` (the executable `glo`), else `glo` itself.
    pub fn beside(glo: &Path) -> Result<Binaries> {
        Ok(Binaries {
            dir: glo
                .parent()
                .with_context(|| format!("the directory of {}", glo.display()))?
                .to_path_buf(),
            fallback: Some(glo.to_path_buf()),
        })
    }

    /// The node binaries in `dir` and nowhere else.
    pub fn only_in(dir: &Path) -> Binaries {
        Binaries {
            dir: dir.to_path_buf(),
            fallback: None,
        }
    }

    /// The program that runs `executable` and the arguments that come before the node's own:
    /// `DIR/EXECUTABLE`, else (for a node of the suite, with a fallback) `glo node KIND`.
    fn find(&self, executable: &str) -> Result<(PathBuf, Vec<String>)> {
        let program = self
            .dir
            .join(format!("{executable}{}", std::env::consts::EXE_SUFFIX));
        let node = glo_nodes::cli::Node::from_executable(executable);
        if program.is_file() {
            // Beside glo (no --bin-dir), a node binary older than glo itself is stale (e.g.
            // `cargo run -- mission` rebuilt only glo): glo's own copy of the node is used.
            let stale = match (&self.fallback, node) {
                (Some(glo), Some(_)) => older_than(&program, glo),
                _ => false,
            };
            if !stale {
                tracing::info!(node = executable, program = %program.display(), "node binary");
                return Ok((program, Vec::new()));
            }
            tracing::warn!(
                node = executable,
                program = %program.display(),
                "{executable} is older than glo: running glo's own copy of the node instead"
            );
        }
        match (&self.fallback, node) {
            (Some(glo), Some(node)) => {
                tracing::info!(
                    node = executable,
                    program = %glo.display(),
                    "{executable} is not in {}: running it inside glo (glo node {})",
                    self.dir.display(),
                    node.name()
                );
                Ok((glo.clone(), vec!["node".into(), node.name().into()]))
            }
            _ => bail!(
                "{executable} not found in {} (build the node binaries: cargo build --workspace --release)",
                self.dir.display()
            ),
        }
    }
}

/// Whether file `a` was modified before file `b` (false when either time is unknown).
fn older_than(a: &Path, b: &Path) -> bool {
    let m = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    matches!((m(a), m(b)), (Some(x), Some(y)) if x < y)
}

/// The processes of a suite for `uavs` UAVs on `config`, programs from `bins`; `main_args`
/// are appended to the main node's arguments.
pub fn plan(
    spec: &SuiteSpec,
    bins: &Binaries,
    config: &Path,
    uavs: usize,
    main_args: &[String],
) -> Result<Vec<Process>> {
    let mut out = Vec::new();
    for n in &spec.node {
        let (program, prefix) = bins.find(&n.executable)?;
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
            let mut args = prefix.clone();
            args.extend(n.args.iter().map(|a| sub(a)));
            if n.main {
                args.extend(main_args.iter().cloned());
            }
            let (program, args) = match n.prefix.split_first() {
                None => (program.clone(), args),
                Some((wrapper, before)) => {
                    let mut all: Vec<String> = before.iter().map(|a| sub(a)).collect();
                    all.push(program.display().to_string());
                    all.extend(args);
                    (PathBuf::from(sub(wrapper)), all)
                }
            };
            out.push(Process {
                name: sub(&n.name),
                program,
                args,
                role: if n.main { Role::Main } else { Role::Node },
                respawn: n.respawn_policy(&spec.origin)?,
            });
        }
    }
    Ok(out)
}

/// The `vehicle_node` process of a closed-loop mission (`glo mission --vehicle`): the stand-in
/// autopilots, configured by the `[vehicle]` table of `config`.
pub fn vehicle_process(bins: &Binaries, config: &Path) -> Result<Process> {
    let (program, mut args) = bins.find(glo_nodes::cli::Node::Vehicle.executable())?;
    args.extend(["--config".to_string(), config.display().to_string()]);
    Ok(Process {
        name: "vehicle".into(),
        program,
        args,
        role: Role::Node,
        respawn: None,
    })
}

struct Running {
    name: String,
    child: Child,
    log: PathBuf,
    role: Role,
    /// What it was started as (to start it again).
    process: Process,
    /// When this instance started.
    started: Instant,
    /// How many times it has been started again.
    respawns: u32,
}

/// A respawning node waiting for its new start.
struct Pending {
    process: Process,
    due: Instant,
    respawns: u32,
    /// Its entry in the run's `respawns`.
    event: usize,
}

impl Running {
    fn is_observer(&self) -> bool {
        matches!(self.role, Role::Observer { .. })
    }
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

/// SIGINT to each of `running` (children not yet waited for: an exited one is a zombie that
/// keeps its pid, so signalling is safe), then waits for each until `grace` has passed and
/// kills what is left.
fn stop_all(running: &mut [Running], grace: Duration) -> Vec<(String, Option<ExitStatus>)> {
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
                    tracing::warn!(process = %r.name, "did not stop on SIGINT; killing it");
                    let _ = r.child.kill();
                    break r.child.wait().ok();
                }
            }
        };
        out.push((r.name.clone(), status));
    }
    out
}

/// Starts processes, watches them and stops them in order: the nodes of the suite, then the
/// observers (see the module documentation).
pub struct Supervisor {
    run_dir: PathBuf,
    /// In start order; a process leaves once it has been waited for.
    running: Vec<Running>,
    /// How long an instance of a respawning node must have run for its exit to be respawned
    /// (`MIN_UPTIME`).
    min_uptime: Duration,
}

/// A respawning node whose instance exits sooner than this after its start failed to start
/// (a bad policy, a bad config: a respawn would only repeat it) and stops the suite like any
/// other node, as supervisord's `startsecs`; only an instance that was up this long is
/// respawned.
pub const MIN_UPTIME: Duration = Duration::from_secs(2);

impl Supervisor {
    /// A supervisor writing logs and `pids` to `run_dir` (created); catches stop signals.
    pub fn new(run_dir: &Path) -> Result<Supervisor> {
        catch_stop_signals();
        std::fs::create_dir_all(run_dir)
            .with_context(|| format!("creating the log directory {}", run_dir.display()))?;
        Ok(Supervisor {
            run_dir: run_dir.to_path_buf(),
            running: Vec::new(),
            min_uptime: MIN_UPTIME,
        })
    }

    /// The same with another minimum uptime for respawns (tests).
    #[cfg(test)]
    fn with_min_uptime(mut self, min_uptime: Duration) -> Supervisor {
        self.min_uptime = min_uptime;
        self
    }

    /// Starts `p` with stderr to `RUN_DIR/NAME.log` and its pid in `RUN_DIR/pids`; for an
    /// observer, waits until it is ready. On failure or a stop signal, everything started so
    /// far is stopped.
    pub fn start(&mut self, p: &Process) -> Result<()> {
        if let Some(signal) = stop_requested() {
            return Err(self.interrupted(signal).into());
        }
        if let Err(e) = self.spawn(p, 0) {
            return Err(self.abort(e));
        }
        if let Role::Observer {
            ready_file,
            ready_within,
            ..
        } = &p.role
        {
            self.wait_ready(ready_file, *ready_within)?;
            tracing::info!(process = %p.name, "ready");
        }
        Ok(())
    }

    /// Starts `p`, its `respawns`-th new start (0: the first one, which creates its log; a new
    /// start appends to it after a separating line).
    fn spawn(&mut self, p: &Process, respawns: u32) -> Result<u32> {
        let log = self.run_dir.join(format!("{}.log", p.name));
        let err = if respawns == 0 {
            File::create(&log).with_context(|| format!("creating {}", log.display()))?
        } else {
            let mut f = File::options()
                .append(true)
                .create(true)
                .open(&log)
                .with_context(|| format!("opening {}", log.display()))?;
            writeln!(f, "---- {} started again ({respawns}) ----", p.name)
                .with_context(|| format!("writing {}", log.display()))?;
            f
        };
        if let Role::Observer { ready_file, .. } = &p.role {
            let _ = std::fs::remove_file(ready_file);
        }
        let mut cmd = Command::new(&p.program);
        cmd.args(&p.args)
            .stdin(Stdio::null())
            .stderr(Stdio::from(err))
            .stdout(if p.role == Role::Main {
                Stdio::piped()
            } else {
                Stdio::null()
            });
        die_with_parent(&mut cmd);
        tracing::debug!(process = %p.name, program = %p.program.display(), args = ?p.args, "starting");
        let child = cmd
            .spawn()
            .with_context(|| format!("starting {}", p.program.display()))?;
        let pid = child.id();
        self.running.push(Running {
            name: p.name.clone(),
            child,
            log,
            role: p.role.clone(),
            process: p.clone(),
            started: Instant::now(),
            respawns,
        });
        record_pid(&self.run_dir, &p.name, pid)?;
        Ok(pid)
    }

    /// Waits until the last started process (an observer) has written `ready`.
    fn wait_ready(&mut self, ready: &Path, within: Duration) -> Result<()> {
        let until = Instant::now() + within;
        while !ready.exists() {
            if let Some(signal) = stop_requested() {
                return Err(self.interrupted(signal).into());
            }
            let r = self.running.last_mut().expect("just started");
            if let Some(s) = r.child.try_wait()? {
                let e = anyhow::anyhow!(
                    "{} exited ({s}) before it was ready; its log ({}):\n{}",
                    r.name,
                    r.log.display(),
                    tail(&r.log, 15)
                );
                self.running.pop();
                return Err(self.abort(e));
            }
            if Instant::now() > until {
                let _ = r.child.kill();
                let _ = r.child.wait();
                let e = anyhow::anyhow!(
                    "{} was not ready within {} s; its log ({})",
                    r.name,
                    within.as_secs_f64(),
                    r.log.display()
                );
                self.running.pop();
                return Err(self.abort(e));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        Ok(())
    }

    /// Stops the nodes (SIGINT, `grace`), then the observers; their names, in that order, and
    /// the first observer's failure.
    fn stop(&mut self, grace: Duration) -> (Vec<String>, Result<()>) {
        let (mut observers, mut nodes): (Vec<Running>, Vec<Running>) =
            self.running.drain(..).partition(Running::is_observer);
        let mut stopped: Vec<String> = stop_all(&mut nodes, grace)
            .into_iter()
            .map(|(name, _)| name)
            .collect();
        let mut verdict = Ok(());
        // The last started first.
        for r in observers.iter_mut().rev() {
            let r2 = stop_observer(r);
            stopped.push(r.name.clone());
            if verdict.is_ok() {
                verdict = r2;
            }
        }
        (stopped, verdict)
    }

    /// Stops everything after a failure; returns `e` (an observer's own failure is logged).
    fn abort(&mut self, e: anyhow::Error) -> anyhow::Error {
        if let (_, Err(o)) = self.stop(ABORT_GRACE) {
            tracing::warn!(error = %format!("{o:#}"), "while stopping after an error");
        }
        e
    }

    /// Stops everything after a stop signal.
    fn interrupted(&mut self, signal: &'static str) -> Interrupted {
        let (stopped, verdict) = self.stop(ABORT_GRACE);
        if let Err(o) = verdict {
            tracing::warn!(error = %format!("{o:#}"), "while stopping on {signal}");
        }
        Interrupted { signal, stopped }
    }

    /// Starts `processes` (the suite: one `Role::Main`), waits for the main one (at most
    /// `timeout`), then stops the other nodes and the observers, and returns the main node's
    /// stdout and the respawns. A node with a `respawn` policy that exits early is started
    /// again after its delay while its retries last; any other node that dies early fails the
    /// run naming it, as do the main one's failure and an observer that does not stop cleanly;
    /// a stop signal fails it with `Interrupted`.
    pub fn run(mut self, processes: &[Process], timeout: Duration) -> Result<RunOutput> {
        let mains = processes.iter().filter(|p| p.role == Role::Main).count();
        if mains != 1
            || processes
                .iter()
                .any(|p| matches!(p.role, Role::Observer { .. }))
        {
            bail!("a run needs exactly one main process and no observer among its nodes");
        }
        let started = Instant::now();
        for p in processes {
            self.start(p)?;
        }
        let main_idx = self
            .running
            .iter()
            .position(|r| r.role == Role::Main)
            .expect("one main node");
        // The main node's stdout, read on a thread so that a large output cannot block it.
        let mut stdout = self.running[main_idx].child.stdout.take().expect("piped");
        let reader = std::thread::spawn(move || {
            let mut s = String::new();
            let _ = stdout.read_to_string(&mut s);
            s
        });
        let mut respawns: Vec<Respawned> = Vec::new();
        let mut pending: Vec<Pending> = Vec::new();
        let deadline = Instant::now() + timeout;
        let main_status = loop {
            if let Some(signal) = stop_requested() {
                let e = self.interrupted(signal);
                let _ = reader.join();
                return Err(e.into());
            }
            let main = self
                .running
                .iter_mut()
                .find(|r| r.role == Role::Main)
                .expect("the main node runs until it has exited");
            if let Some(s) = main.child.try_wait().context("waiting for the main node")? {
                break s;
            }
            let mut died = None;
            for (i, r) in self.running.iter_mut().enumerate() {
                if r.role != Role::Node {
                    continue;
                }
                if let Some(s) = r.child.try_wait().context("watching the nodes")? {
                    died = Some((i, s));
                    break;
                }
            }
            if let Some((i, s)) = died {
                // Waited for: it leaves the list, its pid is no longer ours to signal.
                let r = self.running.remove(i);
                let up = r.started.elapsed();
                let policy = match r.process.respawn.clone() {
                    Some(p) if up >= self.min_uptime => p,
                    respawn => {
                        let why = if respawn.is_some() {
                            format!(
                                ", {:.1} s after it started (an instance must run {:.0} s to be \
                                 respawned)",
                                up.as_secs_f64(),
                                self.min_uptime.as_secs_f64()
                            )
                        } else {
                            String::new()
                        };
                        let e = anyhow::anyhow!(
                            "{} exited ({s}) before the mission ended{why}; the suite was \
                             stopped. Its log ({}):\n{}",
                            r.name,
                            r.log.display(),
                            tail(&r.log, 15)
                        );
                        return Err(self.abort(e));
                    }
                };
                respawns.push(Respawned {
                    process: r.name.clone(),
                    exit: s.to_string(),
                    exited_at_s: started.elapsed().as_secs_f64(),
                    restarted_at_s: None,
                    pid: None,
                });
                if policy.max_retries.is_some_and(|m| r.respawns >= m) {
                    tracing::warn!(process = %r.name, status = %s, retries = r.respawns,
                        "exited before the mission ended and has no respawn left; the mission goes on without it");
                } else {
                    tracing::warn!(process = %r.name, status = %s, delay_s = policy.delay.as_secs_f64(),
                        "exited before the mission ended; respawning it");
                    pending.push(Pending {
                        process: r.process,
                        due: Instant::now() + policy.delay,
                        respawns: r.respawns + 1,
                        event: respawns.len() - 1,
                    });
                }
            }
            let now = Instant::now();
            let (due, later): (Vec<Pending>, Vec<Pending>) =
                pending.drain(..).partition(|p| p.due <= now);
            pending = later;
            for p in due {
                match self.spawn(&p.process, p.respawns) {
                    Ok(pid) => {
                        let ev = &mut respawns[p.event];
                        ev.restarted_at_s = Some(started.elapsed().as_secs_f64());
                        ev.pid = Some(pid);
                        tracing::info!(process = %p.process.name, pid, respawns = p.respawns, "started again");
                    }
                    Err(e) => tracing::warn!(process = %p.process.name, error = %format!("{e:#}"),
                        "could not be started again; the mission goes on without it"),
                }
            }
            if Instant::now() > deadline {
                let e = anyhow::anyhow!(
                    "the mission did not end within {:.0} s; the suite was stopped (logs in {})",
                    timeout.as_secs_f64(),
                    self.run_dir.display()
                );
                return Err(self.abort(e));
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        let main_out = reader.join().unwrap_or_default();
        let main_idx = self
            .running
            .iter()
            .position(|r| r.role == Role::Main)
            .expect("one main node");
        let main = self.running.remove(main_idx);
        let mut nodes: Vec<Running> = Vec::new();
        let mut observers: Vec<Running> = Vec::new();
        for r in self.running.drain(..) {
            if r.is_observer() {
                observers.push(r);
            } else {
                nodes.push(r);
            }
        }
        for (name, status) in stop_all(&mut nodes, END_GRACE) {
            match status {
                Some(s) if s.success() => {}
                Some(s) => tracing::warn!(node = %name, status = %s, "node did not exit cleanly"),
                None => tracing::warn!(node = %name, "node's exit status is unknown"),
            }
        }
        self.running = observers;
        let (_, observed) = self.stop(END_GRACE);
        if !main_status.success() {
            if let Err(o) = observed {
                tracing::warn!(error = %format!("{o:#}"), "while stopping after the main node failed");
            }
            bail!(
                "{} failed ({main_status}); its log ({}):\n{}",
                main.name,
                main.log.display(),
                tail(&main.log, 15)
            );
        }
        observed?;
        Ok(RunOutput {
            stdout: main_out,
            respawns,
        })
    }
}

/// SIGINT to an observer, then waits for it to exit successfully within its `stop_within`
/// (killing it after that).
fn stop_observer(r: &mut Running) -> Result<()> {
    let Role::Observer { stop_within, .. } = r.role else {
        unreachable!("only observers")
    };
    interrupt(&r.child);
    let until = Instant::now() + stop_within;
    let status = loop {
        if let Some(s) = r.child.try_wait()? {
            break s;
        }
        if Instant::now() > until {
            let _ = r.child.kill();
            let _ = r.child.wait();
            bail!(
                "{} did not stop within {} s of SIGINT and was killed; its log ({}):\n{}",
                r.name,
                stop_within.as_secs_f64(),
                r.log.display(),
                tail(&r.log, 15)
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    if !status.success() {
        bail!(
            "{} failed ({status}); its log ({}):\n{}",
            r.name,
            r.log.display(),
            tail(&r.log, 15)
        );
    }
    tracing::info!(process = %r.name, "stopped");
    Ok(())
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        if !self.running.is_empty() {
            let _ = self.stop(ABORT_GRACE);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `/bin/sh -c SCRIPT` process.
    fn sh(name: &str, script: &str, role: Role) -> Process {
        Process {
            name: name.into(),
            program: "/bin/sh".into(),
            args: vec!["-c".into(), script.into()],
            role,
            respawn: None,
        }
    }

    /// The pids a run recorded.
    fn pids(dir: &Path) -> Vec<(String, i32)> {
        std::fs::read_to_string(dir.join("pids"))
            .unwrap_or_default()
            .lines()
            .map(|l| {
                let (n, p) = l.split_once(' ').unwrap();
                (n.to_string(), p.parse().unwrap())
            })
            .collect()
    }

    /// Whether `pid` is a live process (a zombie counts as gone).
    fn alive(pid: i32) -> bool {
        std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| {
            s.rsplit_once(')')
                .and_then(|(_, r)| r.split_whitespace().next())
                .is_some_and(|st| st != "Z" && st != "X")
        })
    }

    fn observer(dir: &Path) -> Process {
        let ready = dir.join("obs.ready");
        // Ready at once; on SIGINT it notes the time it stopped and exits 0.
        let script = format!(
            "trap 'date +%s%N > {d}/obs.stopped; exit 0' INT; touch {r}; while :; do sleep 0.05; done",
            d = dir.display(),
            r = ready.display()
        );
        sh(
            "obs",
            &script,
            Role::Observer {
                ready_file: ready,
                ready_within: Duration::from_secs(10),
                stop_within: Duration::from_secs(5),
            },
        )
    }

    fn node(dir: &Path, name: &str) -> Process {
        // NAME.up once its trap is set.
        let script = format!(
            "trap 'date +%s%N > {d}/{name}.stopped; exit 0' INT; touch {d}/{name}.up; \
             while :; do sleep 0.05; done",
            d = dir.display()
        );
        sh(name, &script, Role::Node)
    }

    #[test]
    fn the_suite_description_is_built_in_and_checked() {
        let s = SuiteSpec::load(None).unwrap();
        let names: Vec<&str> = s.node.iter().map(|n| n.executable.as_str()).collect();
        assert_eq!(names, ["sim_node", "association_node", "gateway_node"]);
        let e = SuiteSpec::parse("[[node]]\nname='a'\nexecutable='a'\n", "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.toml: 0 nodes are marked main"), "{e}");
        let e = SuiteSpec::parse(
            "[[node]]\nname='a'\nexecutable='a'\nmain=true\nper_uav=true\n",
            "y.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("cannot be per_uav"), "{e}");
        // The plan substitutes {config} and {uav} and finds the binaries.
        let tmp = tempfile::tempdir().unwrap();
        for b in ["sim_node", "association_node", "gateway_node"] {
            std::fs::write(tmp.path().join(b), "").unwrap();
        }
        let cfg = tmp.path().join("c.toml");
        let p = plan(&s, &Binaries::only_in(tmp.path()), &cfg, 2, &["--x".into()]).unwrap();
        let names: Vec<&str> = p.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names, ["sim", "association", "gateway_0", "gateway_1"]);
        assert_eq!(p[0].role, Role::Main);
        assert_eq!(p[0].args.last().unwrap(), "--x");
        assert_eq!(p[3].args, ["--config", cfg.to_str().unwrap(), "--uav", "1"]);
        assert_eq!(p[0].program, tmp.path().join("sim_node"));
        // An explicit directory must hold every binary.
        let e = plan(
            &s,
            &Binaries::only_in(&tmp.path().join("none")),
            &cfg,
            2,
            &[],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("sim_node not found"), "{e}");
    }

    #[test]
    fn a_node_with_a_prefix_runs_under_it() {
        let s = SuiteSpec::parse(
            "[[node]]\nname='sim'\nexecutable='sim_node'\nmain=true\nargs=['--config','{config}']\n\
             [[node]]\nname='gateway_{uav}'\nexecutable='gateway_node'\nper_uav=true\n\
             args=['--uav','{uav}']\nprefix=['ip','netns','exec','glo-uav{uav}']\n",
            "p.toml",
        )
        .unwrap();
        let tmp = tempfile::tempdir().unwrap();
        for b in ["sim_node", "gateway_node"] {
            std::fs::write(tmp.path().join(b), "").unwrap();
        }
        let cfg = tmp.path().join("c.toml");
        let p = plan(&s, &Binaries::only_in(tmp.path()), &cfg, 2, &[]).unwrap();
        assert_eq!(p[0].program, tmp.path().join("sim_node"));
        assert_eq!(p[0].args, ["--config", cfg.to_str().unwrap()]);
        let gw = tmp.path().join("gateway_node");
        assert_eq!(p[2].program, PathBuf::from("ip"));
        assert_eq!(
            p[2].args,
            [
                "netns",
                "exec",
                "glo-uav1",
                gw.to_str().unwrap(),
                "--uav",
                "1"
            ]
        );
    }

    #[test]
    fn a_node_binary_not_beside_glo_runs_inside_glo() {
        let s = SuiteSpec::load(None).unwrap();
        let tmp = tempfile::tempdir().unwrap();
        let glo = tmp.path().join("glo");
        std::fs::write(&glo, "").unwrap();
        // Only the association node's binary is beside glo.
        std::fs::write(tmp.path().join("association_node"), "").unwrap();
        let cfg = tmp.path().join("c.toml");
        let p = plan(
            &s,
            &Binaries::beside(&glo).unwrap(),
            &cfg,
            2,
            &["--x".into()],
        )
        .unwrap();
        let c = cfg.to_str().unwrap();
        assert_eq!(p[0].program, glo);
        assert_eq!(p[0].args, ["node", "sim", "--config", c, "--x"]);
        assert_eq!(p[0].role, Role::Main);
        assert_eq!(p[1].program, tmp.path().join("association_node"));
        assert_eq!(p[1].args, ["--config", c]);
        for (u, g) in p[2..].iter().enumerate() {
            assert_eq!(g.program, glo);
            let u = u.to_string();
            assert_eq!(g.args, ["node", "gateway", "--config", c, "--uav", &u]);
        }
        // A program that is no node of glo's is still looked for in the directory only.
        let other = SuiteSpec::parse(
            "[[node]]\nname='a'\nexecutable='other_node'\nmain=true\n",
            "x.toml",
        )
        .unwrap();
        let e = plan(&other, &Binaries::beside(&glo).unwrap(), &cfg, 2, &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("other_node not found in"), "{e}");
        // A node binary older than glo (stale after rebuilding glo alone) is passed over for
        // glo's own copy; under --bin-dir it is used whatever its age.
        let old = std::time::SystemTime::now() - std::time::Duration::from_secs(3600);
        std::fs::File::options()
            .write(true)
            .open(tmp.path().join("association_node"))
            .unwrap()
            .set_modified(old)
            .unwrap();
        let p = plan(&s, &Binaries::beside(&glo).unwrap(), &cfg, 2, &[]).unwrap();
        assert_eq!(p[1].program, glo);
        assert_eq!(p[1].args, ["node", "association", "--config", c]);
        for b in ["sim_node", "gateway_node"] {
            std::fs::write(tmp.path().join(b), "").unwrap();
        }
        let p = plan(&s, &Binaries::only_in(tmp.path()), &cfg, 2, &[]).unwrap();
        assert_eq!(p[1].program, tmp.path().join("association_node"));
    }

    #[test]
    fn a_run_stops_the_nodes_then_the_observer_and_returns_the_main_output() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        let mut sup = Supervisor::new(dir).unwrap();
        sup.start(&observer(dir)).unwrap();
        assert!(dir.join("obs.ready").exists());
        let suite = [
            sh("main", "sleep 0.3; echo done", Role::Main),
            node(dir, "a"),
            node(dir, "b"),
        ];
        let out = sup.run(&suite, Duration::from_secs(20)).unwrap();
        assert_eq!(out.stdout, "done\n");
        assert_eq!(out.respawns, []);
        for n in ["obs", "main", "a", "b"] {
            assert!(dir.join(format!("{n}.log")).is_file(), "{n}");
        }
        let t = |f: &str| -> u128 {
            std::fs::read_to_string(dir.join(f))
                .unwrap()
                .trim()
                .parse()
                .unwrap()
        };
        // Every node had stopped when the observer was told to.
        assert!(t("a.stopped") <= t("obs.stopped") && t("b.stopped") <= t("obs.stopped"));
        let p = pids(dir);
        assert_eq!(
            p.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>(),
            ["obs", "main", "a", "b"]
        );
        assert!(p.iter().all(|(_, pid)| !alive(*pid)), "{p:?}");
    }

    #[test]
    fn a_node_that_dies_stops_the_run_naming_it_with_its_log() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        let mut sup = Supervisor::new(dir).unwrap();
        sup.start(&observer(dir)).unwrap();
        let suite = [
            node(dir, "main").clone_as(Role::Main),
            node(dir, "a"),
            // It dies once the others can take SIGINT (their traps set), not before.
            sh(
                "b",
                &format!(
                    "while [ ! -e {d}/main.up ] || [ ! -e {d}/a.up ]; do sleep 0.01; done; \
                     echo 'b: bad flag --bogus' >&2; exit 3",
                    d = dir.display()
                ),
                Role::Node,
            ),
        ];
        let e = format!(
            "{:#}",
            sup.run(&suite, Duration::from_secs(20)).unwrap_err()
        );
        assert!(
            e.contains("b exited (exit status: 3) before the mission ended")
                && e.contains("b: bad flag --bogus"),
            "{e}"
        );
        // The others were stopped, the observer last.
        assert!(dir.join("main.stopped").exists() && dir.join("obs.stopped").exists());
        let p = pids(dir);
        assert_eq!(p.len(), 4);
        assert!(p.iter().all(|(_, pid)| !alive(*pid)), "{p:?}");
    }

    /// A node that dies on its first `fails` starts (exit 3, after the main node is up) and
    /// stays up after that; each start appends its pid to NAME.starts.
    fn flaky(dir: &Path, name: &str, fails: u32, respawn: Option<Respawn>) -> Process {
        let d = dir.display();
        let script = format!(
            "echo $$ >> {d}/{name}.starts; n=$(wc -l < {d}/{name}.starts); \
             while [ ! -e {d}/main.up ]; do sleep 0.01; done; \
             if [ $n -le {fails} ]; then sleep 0.3; echo \"{name}: crash $n\" >&2; exit 3; fi; \
             trap 'exit 0' INT; while :; do sleep 0.05; done"
        );
        Process {
            respawn,
            ..sh(name, &script, Role::Node)
        }
    }

    /// A main node that ends once NAME.starts has `n` lines (or after 10 s, printing `late`).
    fn main_until(dir: &Path, name: &str, n: u32) -> Process {
        let d = dir.display();
        let script = format!(
            "touch {d}/main.up; i=0; \
             while [ \"$(wc -l < {d}/{name}.starts 2>/dev/null || echo 0)\" -lt {n} ]; do \
             i=$((i+1)); [ $i -gt 300 ] && echo late && exit 0; sleep 0.01; done; \
             sleep 0.3; echo done"
        );
        sh("main", &script, Role::Main)
    }

    #[test]
    fn a_respawning_node_is_started_again_after_its_delay_and_reported() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        let policy = Respawn {
            delay: Duration::from_millis(300),
            max_retries: None,
        };
        let sup = Supervisor::new(dir)
            .unwrap()
            .with_min_uptime(Duration::from_millis(200));
        // Dies twice (each instance after 0.3 s), runs from its third start on.
        let suite = [main_until(dir, "a", 3), flaky(dir, "a", 2, Some(policy))];
        let out = sup.run(&suite, Duration::from_secs(20)).unwrap();
        assert_eq!(out.stdout, "done\n");
        assert_eq!(out.respawns.len(), 2, "{:?}", out.respawns);
        let starts: Vec<u32> = std::fs::read_to_string(dir.join("a.starts"))
            .unwrap()
            .lines()
            .map(|l| l.parse().unwrap())
            .collect();
        assert_eq!(starts.len(), 3);
        for (k, r) in out.respawns.iter().enumerate() {
            assert_eq!(r.process, "a");
            assert_eq!(r.exit, "exit status: 3");
            let again = r.restarted_at_s.expect("started again");
            // Not before its delay.
            assert!(again - r.exited_at_s >= 0.3, "{r:?}");
            assert_eq!(r.pid, Some(starts[k + 1]));
        }
        // One log, every start in it.
        let log = std::fs::read_to_string(dir.join("a.log")).unwrap();
        assert!(
            log.contains("a: crash 1") && log.contains("a: crash 2"),
            "{log}"
        );
        assert!(log.contains("---- a started again (2) ----"), "{log}");
        // Each start's pid is in `pids`, and none is left.
        let p: Vec<i32> = pids(dir)
            .into_iter()
            .filter(|(n, _)| n == "a")
            .map(|(_, p)| p)
            .collect();
        assert_eq!(p.len(), 3);
        assert!(pids(dir).iter().all(|(_, pid)| !alive(*pid)));
    }

    #[test]
    fn a_node_out_of_retries_stays_down_and_the_mission_goes_on() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        let policy = Respawn {
            delay: Duration::ZERO,
            max_retries: Some(1),
        };
        let sup = Supervisor::new(dir)
            .unwrap()
            .with_min_uptime(Duration::from_millis(200));
        // It always dies: started once, again once, then left down.
        let suite = [main_until(dir, "b", 3), flaky(dir, "b", 99, Some(policy))];
        let out = sup.run(&suite, Duration::from_secs(30)).unwrap();
        // The main node waited for a third start that never came.
        assert_eq!(out.stdout, "late\n");
        assert_eq!(out.respawns.len(), 2, "{:?}", out.respawns);
        assert!(out.respawns[0].restarted_at_s.is_some());
        assert_eq!(out.respawns[1].restarted_at_s, None);
        assert_eq!(out.respawns[1].pid, None);
        assert_eq!(
            std::fs::read_to_string(dir.join("b.starts"))
                .unwrap()
                .lines()
                .count(),
            2
        );
    }

    #[test]
    fn a_respawning_node_that_fails_at_its_start_stops_the_run() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        let policy = Respawn {
            delay: Duration::ZERO,
            max_retries: None,
        };
        // Its instances die 0.3 s after their start, sooner than the 2 s a respawn needs.
        let sup = Supervisor::new(dir).unwrap();
        let suite = [main_until(dir, "c", 3), flaky(dir, "c", 99, Some(policy))];
        let e = format!(
            "{:#}",
            sup.run(&suite, Duration::from_secs(30)).unwrap_err()
        );
        assert!(
            e.contains("c exited (exit status: 3) before the mission ended, 0.")
                && e.contains("s after it started (an instance must run 2 s to be respawned)")
                && e.contains("c: crash 1"),
            "{e}"
        );
        assert_eq!(
            std::fs::read_to_string(dir.join("c.starts"))
                .unwrap()
                .lines()
                .count(),
            1
        );
        assert!(pids(dir).iter().all(|(_, pid)| !alive(*pid)));
    }

    #[test]
    fn the_respawn_keys_are_checked() {
        let parse = |extra: &str| {
            SuiteSpec::parse(
                &format!(
                    "[[node]]\nname='sim'\nexecutable='s'\nmain=true\n\
                     [[node]]\nname='gw'\nexecutable='g'\n{extra}\n"
                ),
                "r.toml",
            )
        };
        let e = |extra: &str| format!("{:#}", parse(extra).unwrap_err());
        let ok = parse("respawn=true\nrespawn_delay=1.5\nrespawn_max_retries=3").unwrap();
        assert_eq!(
            ok.node[1].respawn_policy("r.toml").unwrap(),
            Some(Respawn {
                delay: Duration::from_millis(1500),
                max_retries: Some(3)
            })
        );
        let unlimited = parse("respawn=true").unwrap();
        assert_eq!(
            unlimited.node[1].respawn_policy("r.toml").unwrap(),
            Some(Respawn {
                delay: Duration::ZERO,
                max_retries: None
            })
        );
        assert!(e("respawn_delay=1")
            .contains("node gw sets respawn_delay or respawn_max_retries without respawn"));
        assert!(e("respawn=true\nrespawn_delay=-1")
            .contains("node gw: respawn_delay -1 must be 0 to 3600 s"));
        assert!(e("respawn=true\nrespawn_delay=nan").contains("respawn_delay NaN must be"));
        assert!(
            e("respawn=true\nrespawn_max_retries=-2").contains("respawn_max_retries -2 must be -1")
        );
        assert!(e("respawn='yes'").contains("r.toml"));
        let main = SuiteSpec::parse(
            "[[node]]\nname='sim'\nexecutable='s'\nmain=true\nrespawn=true\n",
            "m.toml",
        )
        .unwrap_err();
        assert!(format!("{main:#}").contains("node sim is main and cannot respawn"));
        // The built-in suite respawns the gateways after 1 s, and only them.
        let s = SuiteSpec::load(None).unwrap();
        let tmp = tempfile::tempdir().unwrap();
        for b in ["sim_node", "association_node", "gateway_node"] {
            std::fs::write(tmp.path().join(b), "").unwrap();
        }
        let p = plan(
            &s,
            &Binaries::only_in(tmp.path()),
            &tmp.path().join("c"),
            2,
            &[],
        )
        .unwrap();
        let gw = Some(Respawn {
            delay: Duration::from_secs(1),
            max_retries: None,
        });
        let policies: Vec<_> = p.iter().map(|p| p.respawn.clone()).collect();
        assert_eq!(policies, [None, None, gw.clone(), gw]);
    }

    #[test]
    fn an_observer_that_exits_before_it_is_ready_is_named() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        let mut sup = Supervisor::new(dir).unwrap();
        let obs = sh(
            "obs",
            "echo 'cannot open the bag' >&2; exit 1",
            Role::Observer {
                ready_file: dir.join("never"),
                ready_within: Duration::from_secs(10),
                stop_within: Duration::from_secs(5),
            },
        );
        let e = format!("{:#}", sup.start(&obs).unwrap_err());
        assert!(
            e.contains("obs exited (exit status: 1) before it was ready")
                && e.contains("cannot open the bag"),
            "{e}"
        );
        // One that never gets ready is killed after its time.
        let slow = sh(
            "slow",
            "while :; do sleep 0.05; done",
            Role::Observer {
                ready_file: dir.join("never"),
                ready_within: Duration::from_millis(200),
                stop_within: Duration::from_secs(5),
            },
        );
        let e = sup.start(&slow).unwrap_err().to_string();
        assert!(e.contains("slow was not ready within 0.2 s"), "{e}");
        let p = pids(dir);
        assert_eq!(p.len(), 2);
        assert!(p.iter().all(|(_, pid)| !alive(*pid)), "{p:?}");
    }

    impl Process {
        fn clone_as(&self, role: Role) -> Process {
            Process {
                role,
                ..self.clone()
            }
        }
    }
}
