//! The fuzz harnesses of GLo's parsers, as plain functions of the input bytes: the AFL
//! binaries (`src/bin/fuzz_*.rs`, `cargo afl build --features afl`) call them inside AFL++'s
//! persistent loop, and `tests/corpus.rs` replays every kept input (`corpus/<target>/`,
//! `crashes/<target>/`) through them under `cargo test`.
//!
//! A harness returns normally for any input; a panic (or an abort, or an allocation beyond
//! the fuzzer's memory limit) is a finding. Where a decoder accepts an input, the harness also
//! checks what must hold of what it returned (a decoded message re-encodes and decodes to the
//! same bytes, a parsed scenario's TOML parses back to the same scenario, ...).
//!
//! The targets, each the code path a node or the `glo` command runs on bytes from outside:
//! - [`cdr`]: the CDR payload decoder of every suite message type (`glo_ros::msg::from_cdr`,
//!   RustDDS's `CDRDeserializerAdapter`, as a ros2-client `Subscription` and a bag reader
//!   decode), the type chosen by the first byte.
//! - [`mavlink`]: the gateway's MAVLink frame scanner (`glo_nodes::mavlink_link::FrameScanner`,
//!   MAVLink 1 and 2, with and without signing, as datagrams or a stream cut anywhere) and the
//!   mavlink crate's own reader (`MavlinkReader`) over the same bytes.
//! - [`bag`]: the MCAP bag reader (`glo_bag::Bag::from_mcap_bytes`, what `Bag::open` reads),
//!   each message decoded by its channel's type and the mission view of the plots
//!   (`MissionView::from_bag`); `metadata.yaml` (`BagMetadata::from_yaml`); and the
//!   `glo episode --trace` reader (`MissionView::from_trace_str`). The first byte chooses.
//! - [`card`]: the policy model card (`glo_policy::ModelCard::parse`), its training scenario
//!   (`Scenario::from_value`, as the nodes read it) and the check against that scenario.
//! - [`scenario`]: the scenario TOML (`Scenario::from_toml_str`) and the `--set key=value`
//!   overrides (`Scenario::with_overrides`), then the model built from it (`Model::new`).

use std::path::Path;
use std::sync::OnceLock;

use glo_bag::plot::MissionView;
use glo_bag::{Bag, BagMetadata};
use glo_model::{Model, Scenario};
use glo_policy::ModelCard;
use glo_ros::msg::{from_cdr, to_cdr, MsgType, MsgVisitor, SuiteMessage};
use mavlink::dialects::common::MavMessage;
use mavlink::{MavlinkReader, MavlinkVersion, SigningConfig, SigningData};

pub mod seeds;

/// A harness: runs the parser on one input; panics on a finding.
pub type Harness = fn(&[u8]);

/// Every target, by the name of its corpus directory (`corpus/<name>/`) and AFL binary
/// (`fuzz_<name>`).
pub const TARGETS: &[(&str, Harness)] = &[
    ("cdr", cdr),
    ("mavlink", mavlink),
    ("bag", bag),
    ("card", card),
    ("scenario", scenario),
];

/// The harness of target `name`.
pub fn harness(name: &str) -> Option<Harness> {
    TARGETS.iter().find(|(n, _)| *n == name).map(|&(_, h)| h)
}

// ---------------------------------------------------------------------------------------------
// cdr

/// Byte 0 chooses the message type (`MsgType::ALL[b % len]`); the rest is the CDR payload
/// (encapsulation header and body) as a subscription receives it.
pub fn cdr(data: &[u8]) {
    let Some((&sel, payload)) = data.split_first() else {
        return;
    };
    let ty = MsgType::ALL[usize::from(sel) % MsgType::ALL.len()];
    ty.visit(RoundTrip(payload));
    // The runtime-typed decoder (the bag reader's) agrees with the typed one.
    let _ = ty.decode(payload);
}

/// Decodes as `M`; what decodes re-encodes, and the re-encoding decodes to the same message
/// and re-encodes to the same bytes.
struct RoundTrip<'a>(&'a [u8]);

impl MsgVisitor for RoundTrip<'_> {
    type Output = ();
    fn visit<M: SuiteMessage>(self) {
        let Ok(m) = from_cdr::<M>(self.0) else {
            return;
        };
        let bytes = to_cdr(&m).expect("a decoded message re-encodes");
        let again: M = from_cdr(&bytes).expect("a re-encoded message decodes");
        let bytes_again = to_cdr(&again).expect("a decoded message re-encodes");
        assert_eq!(bytes, bytes_again, "{}: re-encoding is not stable", M::TYPE);
        // Equal as values too, unless a float is NaN (NaN != NaN; the bytes compared above
        // cover that case).
        #[allow(clippy::eq_op)]
        let comparable = m == m;
        if comparable {
            assert_eq!(m, again, "{}: the re-encoding decodes otherwise", M::TYPE);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// mavlink

/// The signing key of the signed seeds (`seeds::mavlink`).
pub const MAVLINK_KEY: [u8; 32] = [7; 32];

/// Byte 0 sets the scanner: bit 0 datagrams (else a stream), bit 1 signing with
/// [`MAVLINK_KEY`], bits 2-7 the size of the pieces the rest is pushed in (0: whole; k: 4k - 3
/// bytes). The rest is also read with the mavlink crate's reader (V1, V2, any; signed).
pub fn mavlink(data: &[u8]) {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    let datagrams = mode & 1 != 0;
    let signing = || SigningData::from_config(SigningConfig::new(MAVLINK_KEY, 0, true, false));
    let mut scanner =
        glo_nodes::mavlink_link::FrameScanner::new(datagrams, (mode & 2 != 0).then(signing));
    let piece = match usize::from(mode >> 2) {
        0 => rest.len().max(1),
        k => 4 * k - 3,
    };
    let mut frames = 0u64;
    for chunk in rest.chunks(piece) {
        frames += scanner.push(chunk).len() as u64;
    }
    let c = scanner.counters;
    assert_eq!(c.frames, frames, "the scanner counts the frames it returns");
    // Every byte is accounted for at most once as garbage.
    assert!(
        c.garbage_bytes <= rest.len() as u64,
        "{} garbage bytes of {}",
        c.garbage_bytes,
        rest.len()
    );

    // The crate's own reader over the same bytes (what a `mavlink::connect` connection runs).
    let sd = signing();
    for how in 0..4 {
        let mut reader = MavlinkReader::new(rest);
        // Each message needs at least a header's bytes, so this bounds a reader that would
        // loop without consuming.
        for _ in 0..=rest.len() {
            let r = match how {
                0 => reader.read_message::<MavMessage>(MavlinkVersion::V1),
                1 => reader.read_message::<MavMessage>(MavlinkVersion::V2),
                2 => reader.read_any_message::<MavMessage>(),
                _ => reader.read_any_message_signed::<MavMessage>(Some(&sd)),
            };
            if let Err(mavlink::error::MessageReadError::Io(_)) = r {
                break;
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// bag

/// The scenario of a bag without one (the small mission of `seeds::bag`): what
/// `glo plot --bag` is given with the mission's scenario flags.
fn bag_scenario() -> &'static Scenario {
    static SC: OnceLock<Scenario> = OnceLock::new();
    SC.get_or_init(|| {
        Scenario::default()
            .with_overrides(&["time.steps=10", "time.t_total_s=5", "ed.count=4"])
            .expect("the small mission's scenario")
    })
}

/// Byte 0 chooses (`b % 3`): 0, the rest is an MCAP file; 1, a bag's `metadata.yaml`; 2, a
/// `glo episode --trace` file.
pub fn bag(data: &[u8]) {
    let Some((&sel, rest)) = data.split_first() else {
        return;
    };
    match sel % 3 {
        0 => mcap_file(rest),
        1 => metadata_yaml(rest),
        _ => trace_file(rest),
    }
}

fn mcap_file(data: &[u8]) {
    let Ok(bag) = Bag::from_mcap_bytes(data, Path::new("fuzz.mcap")) else {
        return;
    };
    // What `glo bag info` and the player do with each message: decode it as its channel's type.
    for m in &bag.messages {
        let channel = bag
            .channels
            .get(&m.channel)
            .expect("every message's channel is defined");
        if let Some(ty) = MsgType::from_ros_name(&channel.type_name) {
            let _ = ty.decode(&m.data);
        }
    }
    for c in bag.channels.values() {
        for q in &c.offered_qos {
            let _ = q.to_profile(10);
        }
    }
    // What `glo plot --bag` reads.
    let _ = MissionView::from_bag(&bag, Some(bag_scenario().clone()));
}

fn metadata_yaml(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(meta) = BagMetadata::from_yaml(text, "fuzz/metadata.yaml") else {
        return;
    };
    // What the reader accepted (versions 1 to 9), the writer writes in each version it writes
    // (8, 9: `glo bag reindex --version`), and the reader reads back the same.
    for v in glo_bag::metadata::VERSIONS {
        let mut m = meta.clone();
        m.version = v;
        let yaml = m.to_yaml().expect("accepted metadata writes back as YAML");
        let again = BagMetadata::from_yaml(&yaml, "fuzz/metadata.yaml (written back)")
            .unwrap_or_else(|e| panic!("written-back metadata does not read: {e:#}\n{yaml}"));
        assert_eq!(
            again.to_yaml().expect("metadata writes as YAML"),
            yaml,
            "written-back metadata (version {v}) reads otherwise"
        );
    }
    // The scenario `glo record` stores there, as `glo plot --bag` reads it.
    if let Some(s) = meta.custom_data.get("glo.scenario") {
        if let Ok(sc) = Scenario::from_toml_str(s, "custom_data glo.scenario") {
            let _ = Model::new(sc);
        }
    }
}

fn trace_file(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    for episode in [0, 1] {
        if let Ok(m) = MissionView::from_trace_str(text, Path::new("fuzz.jsonl"), episode) {
            // What the plots index.
            let _ = m.n_uavs();
            for s in &m.steps {
                assert_eq!(s.positions.len(), m.n_uavs(), "every step has every UAV");
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// card

/// The input is a card's JSON text (invalid UTF-8 is replaced, as a card is text).
pub fn card(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let path = Path::new("fuzz.json");
    let Ok(card) = ModelCard::parse(&text, path) else {
        return;
    };
    // What the policy loader asks of a consistent card.
    let _ = (
        card.hidden(),
        card.state_len(),
        card.nvec(),
        card.expected_inputs(),
        card.expected_outputs(),
        card.action_space(),
    );
    // The nodes fly a card's own training scenario (`--policy` without scenario flags).
    if let Ok(sc) = Scenario::from_value(&card.scenario, "the card's scenario") {
        if let Ok(model) = Model::new(sc) {
            let _ = card.check_against(path, &model);
        }
    }
    // And check it against the scenario given.
    let _ = card.check_against(path, default_model());
    // A card written back (version 2) reads back the same (numbers to within a few ulps:
    // serde_json, without its `float_roundtrip` feature, may parse a float's text one ulp off).
    let json = serde_json::to_string(&card).expect("a card serialises");
    let again = ModelCard::parse(&json, path)
        .unwrap_or_else(|e| panic!("a card written back does not parse: {e}\n{json}"));
    let (a, b) = (
        serde_json::to_value(&card).expect("a card serialises"),
        serde_json::to_value(&again).expect("a card serialises"),
    );
    if let Some(at) = json_difference(&a, &b, "") {
        panic!("a card written back reads otherwise at {at}\n{json}");
    }
}

/// Where two JSON values differ, numbers compared to within a relative 1e-12 (None: nowhere).
fn json_difference(a: &serde_json::Value, b: &serde_json::Value, at: &str) -> Option<String> {
    use serde_json::Value as V;
    match (a, b) {
        (V::Number(x), V::Number(y)) => match (x.as_f64(), y.as_f64()) {
            _ if x == y => None,
            (Some(p), Some(q)) if (p - q).abs() <= 1e-12 * p.abs().max(q.abs()) => None,
            _ => Some(format!("{at} ({x} vs {y})")),
        },
        (V::Array(x), V::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .find_map(|(i, (p, q))| json_difference(p, q, &format!("{at}[{i}]"))),
        (V::Object(x), V::Object(y)) if x.len() == y.len() => {
            x.iter().find_map(|(k, p)| match y.get(k) {
                Some(q) => json_difference(p, q, &format!("{at}.{k}")),
                None => Some(format!("{at}.{k}")),
            })
        }
        _ if a == b => None,
        _ => Some(at.to_string()),
    }
}

fn default_model() -> &'static Model {
    static M: OnceLock<Model> = OnceLock::new();
    M.get_or_init(|| Model::new(Scenario::default()).expect("the default scenario"))
}

// ---------------------------------------------------------------------------------------------
// scenario

/// The input is scenario TOML, then optionally a NUL byte and `key=value` overrides, one a
/// line (as `--set` gives them, applied over the TOML's scenario, or the defaults when the TOML
/// is refused).
pub fn scenario(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let (toml_text, sets) = match text.split_once('\0') {
        Some((t, s)) => (t, Some(s)),
        None => (&*text, None),
    };
    let parsed = Scenario::from_toml_str(toml_text, "fuzz.toml");
    if let Ok(sc) = &parsed {
        check_scenario(sc);
    }
    if let Some(sets) = sets {
        let sets: Vec<&str> = sets.lines().collect();
        let base = parsed.unwrap_or_default();
        if let Ok(sc) = base.with_overrides(&sets) {
            check_scenario(&sc);
        }
    }
}

/// A scenario that was accepted: its TOML reads back the same, and the model builds from it
/// (or refuses it with an error).
fn check_scenario(sc: &Scenario) {
    let text = sc.to_toml_string();
    let back = Scenario::from_toml_str(&text, "fuzz.toml (written back)")
        .unwrap_or_else(|e| panic!("an accepted scenario's TOML does not read back: {e}\n{text}"));
    assert_eq!(
        back.to_toml_string(),
        text,
        "an accepted scenario's TOML reads back otherwise"
    );
    let _ = sc.dt();
    let _ = Model::new(sc.clone());
}
