//! `glo record`, `glo replay` and `glo plot`: thin commands over `glo_bag` (`glo mission
//! --record` runs `glo record` beside the suite, `mission::launch`).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{bail, Result};
use clap::{Args, ValueEnum};
use glo_bag::plot::{self, MissionView};
use glo_bag::record::{self, RecordOptions};
use glo_bag::replay::{self, ReplayOptions};
use glo_bag::{metadata, Bag, BagWriter, WriteOptions};
use glo_model::Model;
use glo_nodes::config::{NodeArgs, PolicyArg, ScenarioArgs};
use glo_ros::dds;
use glo_ros::topics::Topics;
use serde_json::json;

/// Chunk compression of the MCAP file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Compression {
    /// zstd (rosbag2's MCAP default).
    Zstd,
    /// No compression.
    None,
}

#[derive(Args)]
#[command(after_help = "\
The bag: DIR/metadata.yaml and DIR/<DIR name>_0.mcap (MCAP profile ros2, schemas ros2msg with \
full definitions, messages cdr, log_time = receive time, publish_time = the writer's source \
timestamp), the format `ros2 bag record -s mcap` writes. Topics: /clock, /eds, /gains, \
/association, /metrics, /heartbeat and each UAV's pose, neighbours, status, associated_eds, setpoint \
and lora_config, \
with the suite's QoS (the step topics keep the whole mission, so a late recorder still gets \
every step; /clock is best effort and volatile).

--bag-version 8 (default) is read by ROS 2 Humble, Iron and Jazzy; 9 is Jazzy's own layout, \
which Humble cannot parse (its offered_qos_profiles is a list; rosbag2 issue 2013).

A recorder that dies leaves its complete chunks readable (chunks close every --chunk-size bytes \
and every --flush-interval-s) but no metadata.yaml and no MCAP summary: `glo record --reindex \
DIR` (or `ros2 bag reindex DIR` for the metadata alone) makes it a complete bag again.

Examples:
  glo record /tmp/bag --uavs 2 --domain-id 7        # then start the suite; Ctrl-C closes the bag
  glo record --reindex /tmp/bag")]
pub struct RecordArgs {
    /// The bag directory to create (it must not exist or be empty); with --reindex, the bag to
    /// repair.
    #[arg(value_name = "DIR")]
    dir: PathBuf,
    #[command(flatten)]
    node: NodeArgs,
    /// The suite's policy, only to resolve its scenario as the nodes do (an ONNX policy with no
    /// --scenario flies its card's training scenario); default: the config file's, else the
    /// scenario flags alone.
    #[arg(long, value_name = "random|heuristic|PATH.onnx")]
    policy: Option<PolicyArg>,
    /// rosbag2 metadata version: 8 (read by Humble and later) or 9 (Jazzy's).
    #[arg(long, default_value_t = metadata::DEFAULT_VERSION, value_name = "8|9")]
    bag_version: u32,
    /// Close an MCAP chunk once it holds this many bytes of messages.
    #[arg(long, default_value_t = 256 * 1024, value_name = "BYTES")]
    chunk_size: u64,
    /// Close the open chunk at least this often, seconds (bounds what a crash loses).
    #[arg(long, default_value_t = 1.0, value_name = "S")]
    flush_interval_s: f64,
    /// Chunk compression.
    #[arg(long, value_enum, default_value = "zstd")]
    compression: Compression,
    /// Write this file once every subscription exists (for scripts that start the suite next).
    #[arg(long, value_name = "FILE")]
    ready_file: Option<PathBuf>,
    /// Repair DIR instead of recording: rewrite a truncated MCAP file complete (the damaged one
    /// is kept as NAME.mcap.truncated) and rebuild metadata.yaml from it.
    #[arg(long)]
    reindex: bool,
}

/// `glo record`: records the running suite into a new bag (or repairs one, `--reindex`).
pub fn record(args: RecordArgs) -> Result<()> {
    if !metadata::VERSIONS.contains(&args.bag_version) {
        bail!(
            "--bag-version {} is not supported: 8 (read by Humble and later) or 9 (Jazzy's)",
            args.bag_version
        );
    }
    if args.reindex {
        let r = glo_bag::reindex(&args.dir, args.bag_version)?;
        tracing::info!(
            bag = %args.dir.display(),
            messages = r.messages,
            kept = ?r.kept_original,
            "reindexed"
        );
        println!(
            "{}",
            serde_json::to_string_pretty(&json!({
                "bag": args.dir,
                "mcap": r.summary.mcap,
                "messages": r.messages,
                "version": args.bag_version,
                "rewritten": r.kept_original.is_some(),
                "kept_original": r.kept_original,
            }))?
        );
        return Ok(());
    }
    if !(args.flush_interval_s > 0.0 && args.chunk_size > 0) {
        bail!("--flush-interval-s and --chunk-size must be > 0");
    }
    let r = args.node.resolve()?;
    let policy = r.policy(args.policy.as_ref())?;
    let sc = r.scenario.load_for(&policy)?;
    let model = Model::new(sc.clone())?;
    let topics = Topics::new(&r.namespace, model.steps())?;
    let plan = topics.all(model.n_uavs());
    let writer = BagWriter::create(
        &args.dir,
        WriteOptions {
            version: args.bag_version,
            chunk_size: args.chunk_size,
            flush_interval: Duration::from_secs_f64(args.flush_interval_s),
            zstd: args.compression == Compression::Zstd,
            custom_data: [
                ("glo.scenario".to_string(), sc.to_toml_string()),
                (
                    "glo.recorder".to_string(),
                    format!("glo record {}", env!("CARGO_PKG_VERSION")),
                ),
            ]
            .into(),
            file_name: None,
        },
    )?;
    let opts = RecordOptions {
        ready_file: args.ready_file.clone(),
        ..RecordOptions::default()
    };
    let rec = dds::run_node(
        r.domain_id,
        r.loopback,
        &topics.namespace,
        "glo_recorder",
        async |node| record::record(node, &plan, writer, &opts).await,
    )?;
    println!(
        "{}",
        serde_json::to_string_pretty(&json!({
            "bag": rec.summary.dir,
            "mcap": rec.summary.mcap,
            "version": rec.summary.metadata.version,
            "messages": rec.summary.metadata.message_count,
            "bytes": rec.summary.bytes,
            "errors": rec.errors,
            "topics": rec.counts,
        }))?
    );
    Ok(())
}

#[derive(Args)]
#[command(after_help = "\
Plays every topic of the bag (or those given with --topic) on its recorded name and type with the \
QoS its publishers offered, message i at (log_time_i - log_time_0) / --rate after the start, as \
`ros2 bag play --rate` does. Any one-file MCAP bag of the suite's types plays, whoever wrote it \
(glo record, rosbags' Writer, ...). Prints what it published as JSON.

Example: replay a mission's sim outputs into a running association_node and gateway_node:
  glo replay /tmp/bag --topic /eds --topic /gains --topic /uav0/pose --topic /uav0/status \\
      --domain-id 7 --wait-for-subscribers-s 10 --rate 0.5")]
pub struct ReplayArgs {
    /// The bag directory (or its .mcap file).
    #[arg(value_name = "DIR")]
    bag: PathBuf,
    /// Speed factor: 1 the recorded pace, 2 twice as fast.
    #[arg(long, default_value_t = 1.0, value_name = "R")]
    rate: f64,
    /// Play only this topic; repeatable.
    #[arg(long = "topic", value_name = "TOPIC")]
    topics: Vec<String>,
    /// Seconds to wait after the publishers exist before the first message.
    #[arg(long, default_value_t = 0.0, value_name = "S")]
    delay_s: f64,
    /// Wait at most this long for every topic to have a subscriber before playing.
    #[arg(long, value_name = "S")]
    wait_for_subscribers_s: Option<f64>,
    /// Seconds to stay up after the last message, so that reliable readers get it.
    #[arg(long, default_value_t = 1.0, value_name = "S")]
    linger_s: f64,
    /// DDS domain id; default ROS_DOMAIN_ID, else 0.
    #[arg(long, value_name = "ID")]
    domain_id: Option<u16>,
    /// Use the loopback interface only for DDS.
    #[arg(long)]
    loopback: bool,
}

/// `glo replay`: publishes a bag back onto DDS.
pub fn replay(args: ReplayArgs) -> Result<()> {
    for (name, v) in [("--delay-s", args.delay_s), ("--linger-s", args.linger_s)] {
        if !(v.is_finite() && v >= 0.0) {
            bail!("{name} must be >= 0, got {v}");
        }
    }
    let bag = Bag::open(&args.bag)?;
    if let Some(why) = &bag.truncated {
        tracing::warn!("{why}");
    }
    let opts = ReplayOptions {
        rate: args.rate,
        topics: args.topics.clone(),
        delay: Duration::from_secs_f64(args.delay_s),
        wait_for_subscribers: args
            .wait_for_subscribers_s
            .map(|s| Duration::from_secs_f64(s.max(0.0))),
        linger: Duration::from_secs_f64(args.linger_s),
    };
    let domain = dds::domain_id(args.domain_id)?;
    let r = dds::run_node(domain, args.loopback, "/", "glo_replay", async |node| {
        replay::replay(node, &bag, &opts).await
    })?;
    println!(
        "{}",
        serde_json::to_string_pretty(&json!({
            "bag": args.bag,
            "published": r.published,
            "wall_s": r.wall_s,
            "interrupted": r.interrupted,
            "topics": r.per_topic,
        }))?
    );
    if r.interrupted {
        bail!("interrupted after {} messages", r.published);
    }
    Ok(())
}

#[derive(Args)]
#[command(after_help = "\
Writes OUT/trajectories.png (2-D paths over the EDs, the CS), OUT/links_3d.png (UAVs at their \
altitude, the EDs and each ED's association link at --at-step) and OUT/connected_eds.png (EDs \
connected to each UAV over time, with the quota association.quota), as the paper's Fig. 6.

Example:
  glo mission --record /tmp/bag && glo plot /tmp/bag --out /tmp/fig6 --at-step 100")]
pub struct PlotArgs {
    /// A bag directory (or .mcap file) of a recorded mission, or a trace (.jsonl) of
    /// `glo episode --trace`.
    #[arg(value_name = "BAG|TRACE.jsonl")]
    input: PathBuf,
    /// Directory for the PNG files (created if missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Step of the 3-D view (default: the middle of the mission).
    #[arg(long, value_name = "T")]
    at_step: Option<usize>,
    /// Episode of a trace with several.
    #[arg(long, default_value_t = 0, value_name = "K")]
    episode: u64,
    /// The mission's scenario, for a bag that carries none (one not written by glo record).
    #[command(flatten)]
    scenario: ScenarioArgs,
}

/// `glo plot`: draws Fig. 6 of a bag or a trace.
pub fn plot(args: PlotArgs) -> Result<()> {
    let is_trace = args.input.is_file()
        && args
            .input
            .extension()
            .is_some_and(|e| e == "jsonl" || e == "json");
    let view = if is_trace {
        MissionView::from_trace(&args.input, args.episode)?
    } else {
        let bag = Bag::open(&args.input)?;
        if let Some(why) = &bag.truncated {
            tracing::warn!("{why}");
        }
        MissionView::from_bag(&bag, Some(args.scenario.load()?))?
    };
    let at = args
        .at_step
        .unwrap_or_else(|| view.steps.last().map_or(0, |s| s.t / 2));
    if view.steps.iter().all(|s| s.t != at) {
        bail!(
            "--at-step {at} is not a step of the mission (steps {}..={})",
            view.steps.first().map_or(0, |s| s.t),
            view.steps.last().map_or(0, |s| s.t)
        );
    }
    let p = plot::plot(&view, &args.out, at)?;
    println!(
        "{}",
        serde_json::to_string_pretty(&json!({
            "input": args.input,
            "steps": view.steps.len(),
            "uavs": view.n_uavs(),
            "eds": view.eds.len(),
            "at_step": at,
            "quota": view.scenario.association.quota,
            "trajectories": p.trajectories,
            "links_3d": p.links_3d,
            "connected_eds": p.connected,
        }))?
    );
    Ok(())
}
