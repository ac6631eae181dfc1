//! `association_node`: Algorithm 1 on every gain update (see `glo_nodes::associator`).

use std::sync::Arc;

use anyhow::Result;
use clap::Parser;
use glo_model::Model;
use glo_nodes::config::NodeArgs;
use glo_nodes::topics::Topics;
use glo_nodes::{associator, dds, logging};

#[derive(Parser)]
#[command(
    name = "association_node",
    version,
    about = "GLo association node: runs the gain-based association (Algorithm 1, or the \
             scenario's ablation scheme) on every /gains update and broadcasts /association and \
             each gateway's /uavN/associated_eds",
    long_about = None
)]
struct Cli {
    #[command(flatten)]
    node: NodeArgs,
}

fn main() -> Result<()> {
    logging::init();
    let cli = Cli::parse();
    let r = cli.node.resolve()?;
    // The suite's one scenario: as the gateways resolve it (a policy card's when [gateway]
    // policy is an ONNX file and no scenario file is given).
    let model = Arc::new(Model::new(r.scenario.load_for(&r.policy(None)?)?)?);
    let topics = Topics::new(&r.namespace)?;
    dds::run_node(
        r.domain_id,
        r.loopback,
        &topics.namespace,
        "association",
        async |node| associator::run(model, &topics, node).await,
    )
}
