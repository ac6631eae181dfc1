//! The node binaries' command lines as library functions (busybox style): `sim_node`,
//! `association_node` and `gateway_node` are one-line wrappers around [`sim::main_from`],
//! [`association::main_from`] and [`gateway::main_from`], and `glo node KIND ARGS...` runs the
//! same functions inside `glo` (which `glo mission` falls back to when a node binary is not
//! beside it). Either way a node parses the same flags, prints the same help, logs the same way
//! (`glo_ros::logging`), writes the same stdout and exits with the same code: 0, 1 after an
//! error (printed on stderr as `Error: ...`, as a `main` returning `Result` does), or clap's
//! code for `--help`/`--version` (0) and a bad command line (2).

pub mod association;
pub mod gateway;
pub mod sim;
pub mod vehicle;

use std::ffi::OsString;
use std::io::Write;
use std::process::ExitCode;

/// One node of the suite.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Node {
    Sim,
    Association,
    Gateway,
    /// The stand-in autopilots (not part of every suite: `glo mission --vehicle`).
    Vehicle,
}

impl Node {
    /// Every node, in the suite's start order.
    pub const ALL: [Node; 4] = [Node::Sim, Node::Association, Node::Gateway, Node::Vehicle];

    /// Its name in `glo node NAME`: `sim`, `association`, `gateway`.
    pub fn name(self) -> &'static str {
        match self {
            Node::Sim => "sim",
            Node::Association => "association",
            Node::Gateway => "gateway",
            Node::Vehicle => "vehicle",
        }
    }

    /// Its binary's name (without `EXE_SUFFIX`): `sim_node`, `association_node`, `gateway_node`.
    pub fn executable(self) -> &'static str {
        match self {
            Node::Sim => "sim_node",
            Node::Association => "association_node",
            Node::Gateway => "gateway_node",
            Node::Vehicle => "vehicle_node",
        }
    }

    /// The node called `name` in `glo node NAME`.
    pub fn from_name(name: &str) -> Option<Node> {
        Node::ALL.into_iter().find(|n| n.name() == name)
    }

    /// The node whose binary is `executable`.
    pub fn from_executable(executable: &str) -> Option<Node> {
        Node::ALL.into_iter().find(|n| n.executable() == executable)
    }

    /// Runs the node's `main` on `args` (the first is the program name, as in `std::env::args_os`)
    /// and returns the exit code its binary would exit with (see the module documentation).
    pub fn status_from<I, T>(self, args: I) -> u8
    where
        I: IntoIterator<Item = T>,
        T: Into<OsString> + Clone,
    {
        match self {
            Node::Sim => run_main(args, sim::run),
            Node::Association => run_main(args, association::run),
            Node::Gateway => run_main(args, gateway::run),
            Node::Vehicle => run_main(args, vehicle::run),
        }
    }
}

/// A node's `main`: logging first, then `C` parsed from `args` (clap prints its help, version
/// or error and its exit code is returned), then `body`; an error is printed as a `main`
/// returning `anyhow::Result` prints it (`Error: {e:?}`, on stderr) and gives 1.
fn run_main<C, I, T>(args: I, body: fn(C) -> anyhow::Result<()>) -> u8
where
    C: clap::Parser,
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    glo_ros::logging::init();
    let args = match ros_args(args.into_iter().map(Into::into).collect()) {
        Ok(a) => a,
        Err(e) => {
            let _ = writeln!(std::io::stderr(), "error: {e}");
            return 2;
        }
    };
    let cli = match C::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            // Help and version on stdout, errors on stderr, as `clap::Error::exit` does.
            let _ = e.print();
            return u8::try_from(e.exit_code()).unwrap_or(1);
        }
    };
    match body(cli) {
        Ok(()) => 0,
        Err(e) => {
            let _ = writeln!(std::io::stderr(), "Error: {e:?}");
            1
        }
    }
}

/// The command line with ROS 2's `--ros-args ... [--]` section turned into the node's own
/// flags: `-r`/`--remap FROM:=TO` becomes `--remap FROM:=TO`; any other ROS argument is refused
/// by name (parameters come from the config file, logging from RUST_LOG).
fn ros_args(args: Vec<OsString>) -> Result<Vec<OsString>, String> {
    let mut out = Vec::with_capacity(args.len());
    let mut it = args.into_iter();
    while let Some(a) = it.next() {
        if a != "--ros-args" {
            out.push(a);
            continue;
        }
        while let Some(r) = it.next() {
            if r == "--" {
                break;
            }
            if r == "--ros-args" {
                continue;
            }
            let rs = r.to_string_lossy().into_owned();
            let rule = if rs == "-r" || rs == "--remap" {
                it.next()
                    .ok_or_else(|| format!("--ros-args {rs} needs a FROM:=TO rule"))?
            } else if let Some(rule) = rs.strip_prefix("--remap=") {
                OsString::from(rule)
            } else {
                return Err(format!(
                    "--ros-args {rs}: only remapping rules (-r FROM:=TO) are supported; \
                     parameters come from --config, logging from RUST_LOG"
                ));
            };
            out.push("--remap".into());
            out.push(rule);
        }
    }
    Ok(out)
}

/// The `ExitCode` of a status from [`Node::status_from`].
fn exit_code(status: u8) -> ExitCode {
    ExitCode::from(status)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn os(v: &[&str]) -> Vec<OsString> {
        v.iter().map(OsString::from).collect()
    }

    #[test]
    fn ros_args_become_the_nodes_remap_flags() {
        let got = ros_args(os(&[
            "gateway_node",
            "--uav",
            "0",
            "--ros-args",
            "-r",
            "/uav0/setpoint:=/mavros/setpoint_position/local",
            "--remap",
            "a:=b",
            "--remap=c:=d",
            "--",
            "--policy",
            "heuristic",
        ]))
        .unwrap();
        assert_eq!(
            got,
            os(&[
                "gateway_node",
                "--uav",
                "0",
                "--remap",
                "/uav0/setpoint:=/mavros/setpoint_position/local",
                "--remap",
                "a:=b",
                "--remap",
                "c:=d",
                "--policy",
                "heuristic",
            ])
        );
        // Without --ros-args nothing changes; a ROS argument the nodes do not take is named.
        assert_eq!(
            ros_args(os(&["x", "-r", "1"])).unwrap(),
            os(&["x", "-r", "1"])
        );
        let e = ros_args(os(&["x", "--ros-args", "-p", "a:=1"])).unwrap_err();
        assert!(e.contains("--ros-args -p") && e.contains("--config"), "{e}");
        let e = ros_args(os(&["x", "--ros-args", "-r"])).unwrap_err();
        assert!(e.contains("needs a FROM:=TO"), "{e}");
    }
}
