//! The command line of `association_node` (and `glo node association`): Algorithm 1 on every
//! gain update (see `crate::associator`).

use std::ffi::OsString;
use std::process::ExitCode;
use std::sync::Arc;

use crate::associator;
use crate::config::NodeArgs;
use anyhow::Result;
use clap::Parser;
use glo_model::Model;
use glo_ros::dds;

#[derive(Parser)]
#[command(
    name = "association_node",
    version,
    about = "GLo association node: runs the gain-based association (Algorithm 1, or the \
             scenario's ablation scheme) on every /gains update and broadcasts /association and \
             each gateway's /uavN/associated_eds",
    long_about = None
)]
pub(super) struct Cli {
    #[command(flatten)]
    node: NodeArgs,
}

/// `association_node`'s `main` on `args` (the first is the program name): parses them, runs
/// the node and gives the binary's exit code (see the module documentation of `cli`).
pub fn main_from<I, T>(args: I) -> ExitCode
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    super::exit_code(super::Node::Association.status_from(args))
}

/// The node's body, once its flags are parsed.
pub(super) fn run(cli: Cli) -> Result<()> {
    let r = cli.node.resolve()?;
    // The suite's one scenario: as the gateways resolve it (a policy card's when [gateway]
    // policy is an ONNX file and no scenario file is given).
    let model = Arc::new(Model::new(r.scenario.load_for(&r.policy(None)?)?)?);
    let topics = r.topics(model.steps())?;
    dds::run_node(
        r.domain_id,
        r.loopback,
        &topics.namespace,
        "association",
        async |node| associator::run(model, &topics, node, r.mission).await,
    )
}
