//! `gateway_node --uav N`: one UAV's gateway flying a policy (see `glo_nodes::gateway`).

use std::sync::Arc;

use anyhow::{bail, Result};
use clap::Parser;
use glo_model::policy::builtin_agent;
use glo_model::{AgentPolicy, Model};
use glo_nodes::config::{NodeArgs, PolicyArg};
use glo_nodes::topics::Topics;
use glo_nodes::{dds, gateway, logging};
use glo_policy::{BackendChoice, OnnxPolicy};

#[derive(Parser)]
#[command(
    name = "gateway_node",
    version,
    about = "GLo gateway node: UAV N's LoRa gateway. Builds its observation from what it \
             observes over DDS, runs its policy (an exported ONNX actor keeping its GRU state, \
             or a built-in one) and publishes /uavN/setpoint and /uavN/lora_config",
    long_about = "GLo gateway node: UAV N's LoRa gateway.\n\n\
        Subscribes to /uavN/pose, /uavN/status, /uavN/associated_eds and the other UAVs' poses, \
        builds the observation with the model's builder (the same code as training), runs the \
        policy and publishes the move's end point on /uavN/setpoint (geometry_msgs/PoseStamped, \
        frame map, ENU) and the SF and TP for its EDs on /uavN/lora_config.\n\n\
        An exported policy must fit the scenario: its model card (PATH.json) is checked \
        (observation layout and version, U, action tables, the ONNX file's sha256) and the node \
        refuses to start on a mismatch. With PATH.onnx and no scenario file, the scenario starts \
        from the card's training scenario (as `glo episode` does)."
)]
struct Cli {
    #[command(flatten)]
    node: NodeArgs,
    /// The UAV this gateway flies (0-based).
    #[arg(long, value_name = "N")]
    uav: usize,
    /// Policy: `heuristic`, `random`, or an exported policy PATH.onnx; default from the config
    /// file's [gateway] policy, else heuristic.
    #[arg(long, value_name = "random|heuristic|PATH.onnx")]
    policy: Option<PolicyArg>,
    /// ONNX backend: auto (ONNX Runtime when its library is found, else tract), ort, tract.
    #[arg(long)]
    onnx_backend: Option<BackendChoice>,
}

fn main() -> Result<()> {
    logging::init();
    let cli = Cli::parse();
    let r = cli.node.resolve()?;
    let policy = r.policy(cli.policy.as_ref())?;
    let model = Arc::new(Model::new(r.scenario.load_for(&policy)?)?);
    if cli.uav >= model.n_uavs() {
        bail!(
            "--uav {} is out of range: the scenario has {} UAVs (0..{})",
            cli.uav,
            model.n_uavs(),
            model.n_uavs()
        );
    }
    let mut onnx = None;
    let agent: Box<dyn AgentPolicy> = match &policy {
        PolicyArg::Builtin(kind) => builtin_agent(*kind, &model, 0, cli.uav),
        PolicyArg::Onnx(path) => {
            let (p, check) = OnnxPolicy::load(path, &model, r.onnx_backend(cli.onnx_backend)?)
                .map_err(|e| anyhow::anyhow!("refusing to start gateway {}: {e}", cli.uav))?;
            if !check.scenario_differences.is_empty() {
                tracing::warn!(
                    policy = %p.name(),
                    keys = ?check.scenario_differences,
                    "the policy was trained on a scenario that differs in these keys"
                );
            }
            tracing::info!(policy = %p.name(), backend = p.backend_name(), "policy loaded");
            let a = Box::new(p.agent(cli.uav));
            onnx = Some(p);
            a
        }
    };
    let topics = Topics::new(&r.namespace)?;
    dds::run_node(
        r.domain_id,
        r.loopback,
        &topics.uav_namespace(cli.uav),
        "gateway",
        async |node| gateway::run(model, &topics, node, cli.uav, agent).await,
    )?;
    if let Some(p) = onnx {
        if p.failures() > 0 {
            bail!(
                "the policy failed at {} steps (logged above; the UAV hovered there)",
                p.failures()
            );
        }
    }
    Ok(())
}
