//! The model card `NAME.json` beside an exported policy `NAME.onnx` (written by
//! `policies/glo_train/export.py`), and its check against the scenario it is asked to fly.
//!
//! Version 2 (what this build writes) declares the policy's output heads (`heads: [{name, n}]`),
//! how an action is decoded from them (`decoding`: [`Decoding::FactorisedArgmax`], one head per
//! action component, or [`Decoding::FlatArgmax`], one head over the flat joint index of
//! [`ActionSpace::flatten`]) and whether the policy carries a recurrent state (`recurrent:
//! {hidden: H}`, or `null` for a feed-forward policy). Version-1 cards (four factorised heads and a
//! GRU state of `hidden` values, the first learner's cards) are read and upgraded to that form.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use glo_model::action::ACTION_COMPONENTS;
use glo_model::observation::Field;
use glo_model::{ActionSpace, Model};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use sha2::{Digest, Sha256};

use crate::error::{Difference, PolicyError};

/// `format` of a GLo model card.
pub const CARD_FORMAT: &str = "glo-policy";
/// The card `format_version` this build writes.
pub const CARD_VERSION: u32 = 2;
/// The card `format_version`s this build reads (1 is upgraded on read).
pub const CARD_VERSIONS: [u32; 2] = [1, 2];
/// The heads of a factorised policy, in action-component order (direction, speed, SF, TP).
pub const HEADS: [&str; 4] = ACTION_COMPONENTS;
/// The conventional name of a flat policy's single head (any name not reserved is accepted).
pub const FLAT_HEAD: &str = "q";
/// The observation input `[batch, obs_dim]` (f32).
pub const OBS_INPUT: &str = "obs";
/// The recurrent-state input `[batch, hidden]` (f32) of a recurrent policy.
pub const STATE_INPUT: &str = "h";
/// The UAV-index input `[batch]` (i64).
pub const AGENT_INPUT: &str = "agent";
/// The next recurrent state `[batch, hidden]` (f32) of a recurrent policy.
pub const STATE_OUTPUT: &str = "h_next";
/// Tolerance on the real-valued action tables (degrees, m/s, dBm).
pub const TABLE_TOLERANCE: f64 = 1e-9;

/// One dimension of an ONNX input or output: a symbol (the batch) or a size.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Dim {
    Fixed(u64),
    Named(String),
}

impl std::fmt::Display for Dim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Dim::Fixed(n) => write!(f, "{n}"),
            Dim::Named(s) => write!(f, "{s:?}"),
        }
    }
}

/// The `onnx` section: the file, its hash and its interface (every input and output with its
/// shape, `"batch"` first).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OnnxSection {
    pub file: String,
    pub sha256: String,
    pub opset: u32,
    pub inputs: BTreeMap<String, Vec<Dim>>,
    pub outputs: BTreeMap<String, Vec<Dim>>,
}

/// One declared output head: its ONNX output name and its length (logits or Q-values per row).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Head {
    pub name: String,
    pub n: usize,
}

impl Head {
    /// A head named `name` of `n` values.
    pub fn new(name: &str, n: usize) -> Head {
        Head {
            name: name.into(),
            n,
        }
    }
}

/// How an action is decoded from the heads (greedy: ties go to the lowest index).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Decoding {
    /// Four heads in action-component order (direction, speed, SF, TP); the argmax of each is
    /// that component's index.
    FactorisedArgmax,
    /// One head over the flat joint index (row-major over [direction, speed, SF, TP], TP
    /// fastest: [`ActionSpace::flatten`]); its argmax is decoded by [`ActionSpace::unflatten`].
    FlatArgmax,
}

impl Decoding {
    /// Every decoding this build knows.
    pub const ALL: [Decoding; 2] = [Decoding::FactorisedArgmax, Decoding::FlatArgmax];

    /// The card's name of the decoding.
    pub fn name(self) -> &'static str {
        match self {
            Decoding::FactorisedArgmax => "factorised_argmax",
            Decoding::FlatArgmax => "flat_argmax",
        }
    }

    /// The heads this decoding needs for the action space `nvec`, with the conventional names
    /// (the four components; `q` for the flat head).
    pub fn heads(self, nvec: [usize; 4]) -> Vec<Head> {
        match self {
            Decoding::FactorisedArgmax => HEADS
                .iter()
                .zip(nvec)
                .map(|(h, n)| Head::new(h, n))
                .collect(),
            Decoding::FlatArgmax => vec![Head::new(FLAT_HEAD, nvec.iter().product())],
        }
    }
}

impl std::fmt::Display for Decoding {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Decoding {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Decoding::ALL
            .into_iter()
            .find(|d| d.name() == s)
            .ok_or_else(|| {
                let known: Vec<&str> = Decoding::ALL.iter().map(|d| d.name()).collect();
                format!(
                    "`{s}` is not a decoding this build knows ({})",
                    known.join(", ")
                )
            })
    }
}

/// The `recurrent` section of a policy that carries a state between steps (a GRU's hidden
/// state): input `h` and output `h_next`, both `[batch, hidden]`, zeros at an episode's start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Recurrent {
    pub hidden: usize,
}

/// The `observation` section: the layout the policy was trained on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObservationSection {
    pub version: u32,
    pub dim: usize,
    #[serde(default)]
    pub fields: Vec<Field>,
}

/// The `actions` section: the MultiDiscrete sizes and the value of every index.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActionTables {
    pub nvec: Vec<usize>,
    pub direction_deg: Vec<f64>,
    pub speed_mps: Vec<f64>,
    pub sf: Vec<u32>,
    pub tp_dbm: Vec<f64>,
}

/// A GLo model card, in the version-2 form (a version-1 card is upgraded when read).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelCard {
    pub format: String,
    pub format_version: u32,
    pub name: String,
    pub onnx: OnnxSection,
    /// The output heads, in the order decoding reads them.
    pub heads: Vec<Head>,
    pub decoding: Decoding,
    /// The recurrent state; `None` (`null` or absent) for a feed-forward policy.
    #[serde(default)]
    pub recurrent: Option<Recurrent>,
    pub n_agents: usize,
    #[serde(default)]
    pub parameter_sharing: bool,
    pub observation: ObservationSection,
    pub actions: ActionTables,
    /// The training scenario, as the TOML `glo scenario` prints, in JSON.
    #[serde(default)]
    pub scenario: Value,
    #[serde(default)]
    pub training: Value,
    #[serde(default)]
    pub evaluation: Value,
    /// The `format_version` of the file the card was read from (1 for an upgraded card); not
    /// written.
    #[serde(skip)]
    pub file_version: u32,
}

/// A version-1 card as written: four factorised heads named by `HEADS` with sizes `actions.nvec`,
/// a GRU state of `hidden` values (`onnx.decoding` was free text, and is ignored).
#[derive(Deserialize)]
struct CardV1 {
    format: String,
    name: String,
    onnx: OnnxSection,
    n_agents: usize,
    hidden: usize,
    #[serde(default)]
    parameter_sharing: bool,
    observation: ObservationSection,
    actions: ActionTables,
    #[serde(default)]
    scenario: Value,
    #[serde(default)]
    training: Value,
    #[serde(default)]
    evaluation: Value,
}

/// What the check of a card against a scenario found that is not a reason to refuse it.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CardCheck {
    /// Dotted scenario keys whose value differs between the card's training scenario and the
    /// scenario flown (e.g. `seed`, `ed.count`), sorted. Callers log them as a warning.
    pub scenario_differences: Vec<String>,
}

/// The card beside an ONNX file: the same path with the extension `.json`.
pub fn card_path(onnx: &Path) -> PathBuf {
    onnx.with_extension("json")
}

/// Lower-case hex sha256 of a file.
pub fn sha256_file(path: &Path) -> Result<String, PolicyError> {
    let io = |source| PolicyError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut f = std::fs::File::open(path).map_err(io)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = f.read(&mut buf).map_err(io)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// The scenario of a model as the card stores it (TOML of `glo scenario`, as JSON).
pub fn scenario_json(model: &Model) -> Value {
    let table: toml::Value =
        toml::from_str(&model.scenario.to_toml_string()).expect("a scenario's TOML parses back");
    serde_json::to_value(table).expect("TOML values are JSON values")
}

impl CardV1 {
    /// The version-2 form: heads `HEADS` x `actions.nvec`, `factorised_argmax`, a recurrent
    /// state of `hidden` values. A zero `hidden` is named as the version-1 field.
    fn upgrade(self, path: &Path) -> Result<ModelCard, PolicyError> {
        if self.hidden == 0 {
            return Err(PolicyError::CardInconsistent {
                path: path.to_path_buf(),
                field: "hidden".into(),
                reason: "is 0".into(),
            });
        }
        Ok(ModelCard {
            format: self.format,
            format_version: CARD_VERSION,
            name: self.name,
            onnx: self.onnx,
            heads: HEADS
                .iter()
                .zip(&self.actions.nvec)
                .map(|(h, &n)| Head::new(h, n))
                .collect(),
            decoding: Decoding::FactorisedArgmax,
            recurrent: Some(Recurrent {
                hidden: self.hidden,
            }),
            n_agents: self.n_agents,
            parameter_sharing: self.parameter_sharing,
            observation: self.observation,
            actions: self.actions,
            scenario: self.scenario,
            training: self.training,
            evaluation: self.evaluation,
            file_version: 1,
        })
    }
}

impl ModelCard {
    /// Reads and parses a card; the format and version are checked first, so a card of another
    /// format or a newer version is named as such rather than as a missing field.
    pub fn read(path: &Path) -> Result<ModelCard, PolicyError> {
        let text = std::fs::read_to_string(path).map_err(|source| PolicyError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        ModelCard::parse(&text, path)
    }

    /// Parses a card's text (version 1 or 2; version 1 is upgraded); `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<ModelCard, PolicyError> {
        let parse_err = |message: String| PolicyError::CardParse {
            path: path.to_path_buf(),
            message,
        };
        let v: Value = serde_json::from_str(text).map_err(|e| parse_err(e.to_string()))?;
        let format = v.get("format").and_then(Value::as_str);
        if format != Some(CARD_FORMAT) {
            return Err(PolicyError::CardFormat {
                path: path.to_path_buf(),
                found: format.map_or_else(
                    || v.get("format").map_or("none".into(), |x| x.to_string()),
                    str::to_string,
                ),
            });
        }
        let version = v.get("format_version").and_then(Value::as_u64);
        let mut card = match version {
            Some(1) => serde_json::from_value::<CardV1>(v)
                .map_err(|e| parse_err(e.to_string()))?
                .upgrade(path)?,
            Some(2) => {
                // An unknown decoding is named as such, not as serde's "unknown variant".
                if let Some(d) = v.get("decoding") {
                    let reason = match d.as_str().map(str::parse::<Decoding>) {
                        Some(Ok(_)) => None,
                        Some(Err(reason)) => Some(reason),
                        None => Some(format!("is {d}, expected a string")),
                    };
                    if let Some(reason) = reason {
                        return Err(PolicyError::CardInconsistent {
                            path: path.to_path_buf(),
                            field: "decoding".into(),
                            reason,
                        });
                    }
                }
                let mut card: ModelCard =
                    serde_json::from_value(v).map_err(|e| parse_err(e.to_string()))?;
                card.file_version = 2;
                card
            }
            other => {
                return Err(PolicyError::CardVersion {
                    path: path.to_path_buf(),
                    found: other.unwrap_or(0),
                    supported: "1 and 2",
                })
            }
        };
        card.pin_observation_version();
        card.check_consistency(path)?;
        Ok(card)
    }

    /// Cards written before `observation.version` existed were trained on the version-1
    /// layout: their training scenario gets `observation.version = 1`, so that flying them
    /// from their card's scenario rebuilds the layout they saw.
    fn pin_observation_version(&mut self) {
        if let Some(obs) = self
            .scenario
            .get_mut("observation")
            .and_then(Value::as_object_mut)
        {
            obs.entry("version")
                .or_insert_with(|| Value::from(self.observation.version));
        }
    }

    /// A card describing a model's interface for the GRU MAPPO actor (four factorised heads, a
    /// recurrent state of 128), as `export.py` writes it less the training record, for tools
    /// and tests.
    pub fn describe(model: &Model, name: &str, onnx_file: &str, sha256: &str) -> ModelCard {
        ModelCard::describe_as(
            model,
            name,
            onnx_file,
            sha256,
            Decoding::FactorisedArgmax,
            Some(128),
        )
    }

    /// A card describing a model's interface for a policy of `decoding` (its conventional
    /// heads, [`Decoding::heads`]) with a recurrent state of `hidden` values, or none.
    pub fn describe_as(
        model: &Model,
        name: &str,
        onnx_file: &str,
        sha256: &str,
        decoding: Decoding,
        hidden: Option<usize>,
    ) -> ModelCard {
        let d = model.obs.dim();
        let heads = decoding.heads(model.actions.nvec);
        let recurrent = hidden.map(|hidden| Recurrent { hidden });
        let mut card = ModelCard {
            format: CARD_FORMAT.into(),
            format_version: CARD_VERSION,
            name: name.into(),
            onnx: OnnxSection {
                file: onnx_file.into(),
                sha256: sha256.into(),
                opset: 17,
                inputs: BTreeMap::new(),
                outputs: BTreeMap::new(),
            },
            heads,
            decoding,
            recurrent,
            n_agents: model.n_uavs(),
            parameter_sharing: false,
            observation: ObservationSection {
                version: model.obs.version,
                dim: d,
                fields: model.obs.fields(),
            },
            actions: ActionTables {
                nvec: model.actions.nvec.to_vec(),
                direction_deg: model
                    .mobility
                    .directions_rad
                    .iter()
                    .map(|r| r.to_degrees())
                    .collect(),
                speed_mps: model.mobility.speeds_mps.clone(),
                sf: model
                    .link
                    .spreading_factors
                    .iter()
                    .map(|&s| u32::from(s))
                    .collect(),
                tp_dbm: model.link.tp_dbm.clone(),
            },
            scenario: scenario_json(model),
            training: Value::Object(Default::default()),
            evaluation: Value::Object(Default::default()),
            file_version: CARD_VERSION,
        };
        card.set_onnx_interface();
        card
    }

    /// Rewrites `onnx.inputs` and `onnx.outputs` from the observation dim, the heads and the
    /// recurrent state (the interface [`ModelCard::check_consistency`] expects).
    pub fn set_onnx_interface(&mut self) {
        let shape = |size: Option<usize>| -> Vec<Dim> {
            std::iter::once(Dim::Named("batch".into()))
                .chain(size.map(|s| Dim::Fixed(s as u64)))
                .collect()
        };
        self.onnx.inputs = self
            .expected_inputs()
            .into_iter()
            .map(|(k, s)| (k.to_string(), shape(s)))
            .collect();
        self.onnx.outputs = self
            .expected_outputs()
            .into_iter()
            .map(|(k, s)| (k, shape(Some(s))))
            .collect();
    }

    /// The recurrent state's length, if the policy has one.
    pub fn hidden(&self) -> Option<usize> {
        self.recurrent.map(|r| r.hidden)
    }

    /// The recurrent state's length, 0 for a feed-forward policy (the length of `h` per row).
    pub fn state_len(&self) -> usize {
        self.hidden().unwrap_or(0)
    }

    /// The action space of the card's tables.
    pub fn action_space(&self) -> ActionSpace {
        ActionSpace { nvec: self.nvec() }
    }

    /// The ONNX inputs the card declares, in order, each with its size after the batch (`None`:
    /// `[batch]` only): `obs`, `h` (recurrent only), `agent`.
    pub fn expected_inputs(&self) -> Vec<(&'static str, Option<usize>)> {
        let mut v = vec![(OBS_INPUT, Some(self.observation.dim))];
        if let Some(h) = self.hidden() {
            v.push((STATE_INPUT, Some(h)));
        }
        v.push((AGENT_INPUT, None));
        v
    }

    /// The ONNX outputs the card declares, in order, each with its size after the batch: every
    /// head, then `h_next` (recurrent only).
    pub fn expected_outputs(&self) -> Vec<(String, usize)> {
        let mut v: Vec<(String, usize)> =
            self.heads.iter().map(|h| (h.name.clone(), h.n)).collect();
        if let Some(h) = self.hidden() {
            v.push((STATE_OUTPUT.to_string(), h));
        }
        v
    }

    /// The action-table sizes as an array (after `check_consistency`, `nvec` has 4 entries).
    pub fn nvec(&self) -> [usize; 4] {
        let mut n = [0; 4];
        for (i, v) in self.actions.nvec.iter().take(4).enumerate() {
            n[i] = *v;
        }
        n
    }

    /// Checks that the card agrees with itself: table lengths against `nvec`, the heads against
    /// the decoding and `nvec`, the ONNX interface against the observation dim, the heads and
    /// the recurrent state.
    pub fn check_consistency(&self, path: &Path) -> Result<(), PolicyError> {
        let bad = |field: &str, reason: String| {
            Err(PolicyError::CardInconsistent {
                path: path.to_path_buf(),
                field: field.into(),
                reason,
            })
        };
        if self.n_agents == 0 {
            return bad("n_agents", "is 0".into());
        }
        if self.recurrent.is_some_and(|r| r.hidden == 0) {
            return bad("recurrent.hidden", "is 0".into());
        }
        if self.observation.dim == 0 {
            return bad("observation.dim", "is 0".into());
        }
        let a = &self.actions;
        if a.nvec.len() != 4 {
            return bad(
                "actions.nvec",
                format!(
                    "has {} entries, expected 4 (direction, speed, sf, tp)",
                    a.nvec.len()
                ),
            );
        }
        for (k, (name, len)) in [
            ("actions.direction_deg", a.direction_deg.len()),
            ("actions.speed_mps", a.speed_mps.len()),
            ("actions.sf", a.sf.len()),
            ("actions.tp_dbm", a.tp_dbm.len()),
        ]
        .into_iter()
        .enumerate()
        {
            if a.nvec[k] == 0 || a.nvec[k] != len {
                return bad(
                    name,
                    format!("has {len} values but actions.nvec[{k}] is {}", a.nvec[k]),
                );
            }
        }
        self.check_heads(path)?;
        let want_in: Vec<(String, Option<usize>)> = self
            .expected_inputs()
            .into_iter()
            .map(|(k, s)| (k.to_string(), s))
            .collect();
        let want_out: Vec<(String, Option<usize>)> = self
            .expected_outputs()
            .into_iter()
            .map(|(k, s)| (k, Some(s)))
            .collect();
        for (section, map, want) in [
            ("onnx.inputs", &self.onnx.inputs, &want_in),
            ("onnx.outputs", &self.onnx.outputs, &want_out),
        ] {
            for (name, size) in want {
                let field = format!("{section}.{name}");
                let Some(dims) = map.get(name) else {
                    return bad(&field, "is missing".into());
                };
                let expected: Vec<String> = std::iter::once("batch".to_string())
                    .chain(size.map(|s| s.to_string()))
                    .collect();
                let ok = dims.len() == expected.len()
                    && matches!(dims[0], Dim::Named(_))
                    && size.is_none_or(|s| dims[1] == Dim::Fixed(s as u64));
                if !ok {
                    let got: Vec<String> = dims.iter().map(|d| d.to_string()).collect();
                    return bad(
                        &field,
                        format!(
                            "is [{}], expected [{}] (a symbolic batch dimension first)",
                            got.join(", "),
                            expected.join(", ")
                        ),
                    );
                }
            }
            if let Some(extra) = map
                .keys()
                .find(|k| !want.iter().any(|(name, _)| name == *k))
            {
                let reason = match (extra.as_str(), self.recurrent) {
                    (STATE_INPUT | STATE_OUTPUT, None) => {
                        "is a recurrent state, but the card declares none (recurrent: null)"
                    }
                    _ => "is not part of the interface the card declares (its heads and state)",
                };
                return bad(&format!("{section}.{extra}"), reason.into());
            }
        }
        let sha = &self.onnx.sha256;
        if sha.len() != 64 || !sha.bytes().all(|b| b.is_ascii_hexdigit()) {
            return bad(
                "onnx.sha256",
                format!("{sha:?} is not a hex sha256 (64 hex digits)"),
            );
        }
        Ok(())
    }

    /// The heads: at least one, unique names that are not the interface's other names, sizes
    /// above 0, and what the decoding needs (four component heads of sizes `nvec`, or one head
    /// of the flat action count).
    fn check_heads(&self, path: &Path) -> Result<(), PolicyError> {
        let bad = |field: String, reason: String| {
            Err(PolicyError::CardInconsistent {
                path: path.to_path_buf(),
                field,
                reason,
            })
        };
        if self.heads.is_empty() {
            return bad("heads".into(), "is empty".into());
        }
        for (k, h) in self.heads.iter().enumerate() {
            if [OBS_INPUT, STATE_INPUT, AGENT_INPUT, STATE_OUTPUT].contains(&h.name.as_str()) {
                return bad(
                    format!("heads[{k}].name"),
                    format!("`{}` is reserved for the policy's inputs and state", h.name),
                );
            }
            if self.heads[..k].iter().any(|o| o.name == h.name) {
                return bad(
                    format!("heads[{k}].name"),
                    format!("`{}` names two heads", h.name),
                );
            }
            if h.n == 0 {
                return bad(format!("heads[{k}].n"), "is 0".into());
            }
        }
        let nvec = self.nvec();
        match self.decoding {
            Decoding::FactorisedArgmax => {
                if self.heads.len() != 4 {
                    return bad(
                        "heads".into(),
                        format!(
                            "has {} heads, but factorised_argmax needs 4 (direction, speed, sf, tp)",
                            self.heads.len()
                        ),
                    );
                }
                for (k, h) in self.heads.iter().enumerate() {
                    if h.name != HEADS[k] {
                        return bad(
                            format!("heads[{k}].name"),
                            format!(
                                "is `{}`, but factorised_argmax reads the heads in the order \
                                 direction, speed, sf, tp (expected `{}`)",
                                h.name, HEADS[k]
                            ),
                        );
                    }
                    if h.n != nvec[k] {
                        return bad(
                            format!("heads[{k}].n"),
                            format!("is {} but actions.nvec[{k}] is {}", h.n, nvec[k]),
                        );
                    }
                }
            }
            Decoding::FlatArgmax => {
                if self.heads.len() != 1 {
                    return bad(
                        "heads".into(),
                        format!(
                            "has {} heads, but flat_argmax needs 1 (over the flat joint action)",
                            self.heads.len()
                        ),
                    );
                }
                let flat = self.action_space().flat_len();
                if self.heads[0].n != flat {
                    return bad(
                        "heads[0].n".into(),
                        format!(
                            "is {}, but flat_argmax needs the product of actions.nvec {:?} = {flat}",
                            self.heads[0].n, nvec
                        ),
                    );
                }
            }
        }
        Ok(())
    }
    /// Checks the card against the scenario to fly: the observation version, dim and fields,
    /// U, and the action tables must match, or the card is refused with every differing field
    /// named. Any other difference of the training scenario is returned, not refused.
    pub fn check_against(&self, path: &Path, model: &Model) -> Result<CardCheck, PolicyError> {
        let mut d = Vec::new();
        let mut differ = |field: &str, card: String, scenario: String| {
            d.push(Difference {
                field: field.into(),
                card,
                scenario,
            })
        };
        let o = &self.observation;
        if o.version != model.obs.version {
            differ(
                "observation.version",
                o.version.to_string(),
                model.obs.version.to_string(),
            );
        }
        if o.dim != model.obs.dim() {
            differ(
                "observation.dim",
                o.dim.to_string(),
                model.obs.dim().to_string(),
            );
        }
        if !o.fields.is_empty() {
            // name[offset..offset + len] of each field.
            let brief = |f: &[Field]| -> String {
                let v: Vec<String> = f
                    .iter()
                    .map(|x| format!("{}[{}..{}]", x.name, x.offset, x.offset + x.len))
                    .collect();
                v.join(" ")
            };
            let (card, ours) = (brief(&o.fields), brief(&model.obs.fields()));
            if card != ours {
                differ("observation.fields", card, ours);
            }
        }
        if self.n_agents != model.n_uavs() {
            differ(
                "n_agents",
                self.n_agents.to_string(),
                format!("U = {}", model.n_uavs()),
            );
        }
        let a = &self.actions;
        if a.nvec != model.actions.nvec {
            differ(
                "actions.nvec",
                format!("{:?}", a.nvec),
                format!("{:?}", model.actions.nvec),
            );
        }
        let directions: Vec<f64> = model
            .mobility
            .directions_rad
            .iter()
            .map(|r| r.to_degrees())
            .collect();
        let reals: [(&str, &[f64], &[f64]); 3] = [
            ("actions.direction_deg", &a.direction_deg, &directions),
            (
                "actions.speed_mps",
                &a.speed_mps,
                &model.mobility.speeds_mps,
            ),
            ("actions.tp_dbm", &a.tp_dbm, &model.link.tp_dbm),
        ];
        for (field, card, ours) in reals {
            let same = card.len() == ours.len()
                && card
                    .iter()
                    .zip(ours)
                    .all(|(x, y)| (x - y).abs() <= TABLE_TOLERANCE);
            if !same {
                differ(field, format!("{card:?}"), format!("{ours:?}"));
            }
        }
        let sf: Vec<u32> = model
            .link
            .spreading_factors
            .iter()
            .map(|&s| u32::from(s))
            .collect();
        if a.sf != sf {
            differ("actions.sf", format!("{:?}", a.sf), format!("{sf:?}"));
        }
        if !d.is_empty() {
            return Err(PolicyError::Mismatch {
                path: path.to_path_buf(),
                differences: d,
            });
        }
        Ok(CardCheck {
            scenario_differences: scenario_differences(&self.scenario, &scenario_json(model)),
        })
    }

    /// Checks the ONNX file's sha256 against `onnx.sha256`.
    pub fn verify_onnx(&self, onnx: &Path) -> Result<(), PolicyError> {
        let actual = sha256_file(onnx)?;
        if !actual.eq_ignore_ascii_case(&self.onnx.sha256) {
            return Err(PolicyError::Sha256 {
                path: onnx.to_path_buf(),
                card: self.onnx.sha256.clone(),
                actual,
            });
        }
        Ok(())
    }
}

/// Dotted keys whose values differ between two scenarios (tables are walked, arrays and scalars
/// compared whole; numbers compare by value, so `1` equals `1.0`); a key present in only one
/// of them counts as differing.
pub fn scenario_differences(card: &Value, ours: &Value) -> Vec<String> {
    let (mut a, mut b) = (BTreeMap::new(), BTreeMap::new());
    flatten("", card, &mut a);
    flatten("", ours, &mut b);
    let mut keys: Vec<String> = a
        .keys()
        .chain(b.keys())
        .filter(|k| match (a.get(*k), b.get(*k)) {
            (Some(x), Some(y)) => !same_value(x, y),
            _ => true,
        })
        .cloned()
        .collect();
    keys.sort();
    keys.dedup();
    keys
}

fn flatten<'a>(prefix: &str, v: &'a Value, out: &mut BTreeMap<String, &'a Value>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, x, out);
            }
        }
        _ => {
            out.insert(prefix.to_string(), v);
        }
    }
}

fn same_value(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => x == y || x.as_f64() == y.as_f64(),
        (Value::Array(x), Value::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(p, q)| same_value(p, q))
        }
        (Value::Object(x), Value::Object(y)) => {
            x.len() == y.len()
                && x.iter()
                    .all(|(k, p)| y.get(k).is_some_and(|q| same_value(p, q)))
        }
        _ => a == b,
    }
}

#[cfg(test)]
mod tests {
    use glo_model::Scenario;

    use super::*;

    fn model(sets: &[&str]) -> Model {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Model::new(Scenario::default().with_overrides(&sets).unwrap()).unwrap()
    }

    fn card() -> ModelCard {
        ModelCard::describe(&model(&[]), "t", "t.onnx", &"ab".repeat(32))
    }

    fn parse(v: &Value) -> Result<ModelCard, PolicyError> {
        ModelCard::parse(&v.to_string(), Path::new("t.json"))
    }

    fn refused(c: &ModelCard, m: &Model) -> Vec<String> {
        match c.check_against(Path::new("t.json"), m) {
            Err(PolicyError::Mismatch { differences, .. }) => {
                differences.into_iter().map(|d| d.field).collect()
            }
            other => panic!("expected a mismatch, got {other:?}"),
        }
    }

    #[test]
    fn a_described_card_round_trips_and_fits_its_model() {
        let c = card();
        let back = parse(&serde_json::to_value(&c).unwrap()).unwrap();
        assert_eq!(back, c);
        let check = c.check_against(Path::new("t.json"), &model(&[])).unwrap();
        assert!(check.scenario_differences.is_empty());
    }

    #[test]
    fn format_and_version_are_checked_first() {
        let e = parse(&serde_json::json!({"format": "onnx"})).unwrap_err();
        assert!(e.to_string().contains("not a GLo model card"), "{e}");
        let e =
            parse(&serde_json::json!({"format": "glo-policy", "format_version": 3})).unwrap_err();
        assert!(
            e.to_string()
                .contains("format_version 3 is not supported (this build reads 1 and 2)"),
            "{e}"
        );
        for version in [1, 2] {
            let e = parse(&serde_json::json!({"format": "glo-policy", "format_version": version}))
                .unwrap_err();
            assert!(e.to_string().contains("missing field"), "{e}");
        }
    }

    /// A version-1 card of the described policy: no heads, decoding or recurrent; `hidden`,
    /// and the free-text `onnx.decoding`.
    fn v1(c: &ModelCard) -> Value {
        let mut v = serde_json::to_value(c).unwrap();
        let o = v.as_object_mut().unwrap();
        for k in ["heads", "decoding", "recurrent"] {
            o.remove(k).unwrap();
        }
        o.insert("format_version".into(), 1.into());
        o.insert("hidden".into(), c.state_len().into());
        v["onnx"]["decoding"] = "greedy: argmax of each logit vector".into();
        v
    }

    #[test]
    fn a_version_1_card_is_upgraded_to_heads_decoding_and_state() {
        let c = card();
        let back = parse(&v1(&c)).unwrap();
        assert_eq!(back.file_version, 1);
        assert_eq!(
            ModelCard {
                file_version: 2,
                ..back.clone()
            },
            c
        );
        assert_eq!(back.decoding, Decoding::FactorisedArgmax);
        assert_eq!(back.hidden(), Some(128));
        let heads: Vec<(&str, usize)> = back.heads.iter().map(|h| (h.name.as_str(), h.n)).collect();
        assert_eq!(
            heads,
            [("direction", 17), ("speed", 6), ("sf", 6), ("tp", 5)]
        );
        // Written back, it is a version-2 card.
        let v = serde_json::to_value(&back).unwrap();
        assert_eq!(v["format_version"], 2);
        assert_eq!(v["recurrent"]["hidden"], 128);
        assert!(v.get("hidden").is_none() && v.get("file_version").is_none());
        let mut bad = v1(&c);
        bad["hidden"] = 0.into();
        assert!(parse(&bad).unwrap_err().to_string().contains("hidden is 0"));
        // The committed version-1 cards read as the GRU MAPPO actor.
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../policies");
        let mut n = 0;
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "json") {
                let c = ModelCard::read(&p).unwrap();
                if c.file_version == 1 {
                    assert_eq!(c.decoding, Decoding::FactorisedArgmax, "{}", p.display());
                    assert_eq!(
                        (c.hidden(), c.heads.len()),
                        (Some(128), 4),
                        "{}",
                        p.display()
                    );
                    n += 1;
                }
            }
        }
        assert!(n >= 4, "{n} version-1 cards under {}", dir.display());
    }

    #[test]
    fn flat_and_feed_forward_cards_round_trip() {
        let m = model(&[]);
        for (decoding, hidden) in [
            (Decoding::FlatArgmax, None),
            (Decoding::FlatArgmax, Some(64)),
            (Decoding::FactorisedArgmax, None),
        ] {
            let c = ModelCard::describe_as(&m, "t", "t.onnx", &"ab".repeat(32), decoding, hidden);
            let v = serde_json::to_value(&c).unwrap();
            assert_eq!(v["decoding"], decoding.name());
            assert_eq!(parse(&v).unwrap(), c);
            c.check_against(Path::new("t.json"), &m).unwrap();
            let inputs: Vec<&String> = c.onnx.inputs.keys().collect();
            let outputs: Vec<&String> = c.onnx.outputs.keys().collect();
            match hidden {
                Some(_) => {
                    assert_eq!(inputs, ["agent", "h", "obs"]);
                    assert!(outputs.contains(&&"h_next".to_string()));
                }
                None => {
                    assert_eq!(inputs, ["agent", "obs"]);
                    assert!(!outputs.contains(&&"h_next".to_string()));
                    assert!(v["recurrent"].is_null());
                }
            }
        }
        let flat = ModelCard::describe_as(
            &m,
            "t",
            "t.onnx",
            &"ab".repeat(32),
            Decoding::FlatArgmax,
            None,
        );
        assert_eq!(flat.heads, [Head::new("q", 3060)]);
        // `recurrent` may be left out.
        let mut v = serde_json::to_value(&flat).unwrap();
        v.as_object_mut().unwrap().remove("recurrent");
        assert_eq!(parse(&v).unwrap(), flat);
    }

    #[test]
    fn an_unknown_decoding_or_field_is_refused_by_name() {
        let mut v = serde_json::to_value(card()).unwrap();
        v["decoding"] = "softmax_sample".into();
        let e = parse(&v).unwrap_err().to_string();
        assert!(
            e.contains("decoding `softmax_sample` is not a decoding this build knows (factorised_argmax, flat_argmax)"),
            "{e}"
        );
        v["decoding"] = 3.into();
        assert!(parse(&v)
            .unwrap_err()
            .to_string()
            .contains("decoding is 3, expected a string"));
        let mut v = serde_json::to_value(card()).unwrap();
        v["hidden"] = 128.into();
        let e = parse(&v).unwrap_err().to_string();
        assert!(e.contains("unknown field `hidden`"), "{e}");
        let mut v = serde_json::to_value(card()).unwrap();
        v["recurrent"] = serde_json::json!({"hidden": 128, "cell": "lstm"});
        assert!(parse(&v)
            .unwrap_err()
            .to_string()
            .contains("unknown field `cell`"));
    }

    #[test]
    fn heads_must_fit_the_decoding_and_the_action_tables() {
        let m = model(&[]);
        let err = |f: &dyn Fn(&mut ModelCard), decoding: Decoding| -> String {
            let mut c =
                ModelCard::describe_as(&m, "t", "t.onnx", &"ab".repeat(32), decoding, Some(8));
            f(&mut c);
            c.set_onnx_interface();
            parse(&serde_json::to_value(&c).unwrap())
                .unwrap_err()
                .to_string()
        };
        let f = Decoding::FactorisedArgmax;
        let e = err(
            &|c| {
                c.heads.pop();
            },
            f,
        );
        assert!(
            e.contains("heads has 3 heads, but factorised_argmax needs 4"),
            "{e}"
        );
        let e = err(&|c| c.heads[3].n = 4, f);
        assert!(
            e.contains("heads[3].n is 4 but actions.nvec[3] is 5"),
            "{e}"
        );
        let e = err(&|c| c.heads.swap(2, 3), f);
        assert!(
            e.contains("heads[2].name is `tp`") && e.contains("expected `sf`"),
            "{e}"
        );
        let e = err(&|c| c.heads[1].name = "h_next".into(), f);
        assert!(e.contains("heads[1].name `h_next` is reserved"), "{e}");
        let e = err(&|c| c.heads.clear(), f);
        assert!(e.contains("heads is empty"), "{e}");
        let e = err(&|c| c.recurrent = Some(Recurrent { hidden: 0 }), f);
        assert!(e.contains("recurrent.hidden is 0"), "{e}");
        let fl = Decoding::FlatArgmax;
        let e = err(&|c| c.heads[0].n = 3059, fl);
        assert!(
            e.contains("heads[0].n is 3059, but flat_argmax needs the product of actions.nvec [17, 6, 6, 5] = 3060"),
            "{e}"
        );
        let e = err(&|c| c.heads.push(Head::new("v", 3060)), fl);
        assert!(
            e.contains("heads has 2 heads, but flat_argmax needs 1"),
            "{e}"
        );
        let e = err(
            &|c| c.heads.push(Head::new("v", 1)),
            Decoding::FactorisedArgmax,
        );
        assert!(e.contains("heads has 5 heads"), "{e}");
        let e = err(
            &|c| c.heads = vec![Head::new("q", 3060), Head::new("q", 1)],
            fl,
        );
        assert!(e.contains("heads[1].name `q` names two heads"), "{e}");
    }

    #[test]
    fn the_onnx_interface_must_match_the_heads_and_the_state() {
        let m = model(&[]);
        // A feed-forward card whose interface still lists the GRU state.
        let mut c = ModelCard::describe_as(
            &m,
            "t",
            "t.onnx",
            &"ab".repeat(32),
            Decoding::FactorisedArgmax,
            None,
        );
        c.onnx.inputs.insert(
            "h".into(),
            vec![Dim::Named("batch".into()), Dim::Fixed(128)],
        );
        let e = parse(&serde_json::to_value(&c).unwrap())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("onnx.inputs.h is a recurrent state, but the card declares none"),
            "{e}"
        );
        // A recurrent card without the state's output.
        let mut c = card();
        c.onnx.outputs.remove("h_next");
        let e = parse(&serde_json::to_value(&c).unwrap())
            .unwrap_err()
            .to_string();
        assert!(e.contains("onnx.outputs.h_next is missing"), "{e}");
        // A flat card whose interface lists the factorised heads.
        let mut c = ModelCard::describe_as(
            &m,
            "t",
            "t.onnx",
            &"ab".repeat(32),
            Decoding::FlatArgmax,
            None,
        );
        c.onnx.outputs = card().onnx.outputs;
        let e = parse(&serde_json::to_value(&c).unwrap())
            .unwrap_err()
            .to_string();
        assert!(e.contains("onnx.outputs.q is missing"), "{e}");
        c.onnx.outputs.insert(
            "q".into(),
            vec![Dim::Named("batch".into()), Dim::Fixed(3060)],
        );
        let e = parse(&serde_json::to_value(&c).unwrap())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("onnx.outputs.direction is not part of the interface"),
            "{e}"
        );
    }

    #[test]
    fn the_card_must_agree_with_itself() {
        let mut v = serde_json::to_value(card()).unwrap();
        v["onnx"]["inputs"]["obs"][1] = 103.into();
        let e = parse(&v).unwrap_err();
        assert!(
            e.to_string()
                .contains("onnx.inputs.obs is [\"batch\", 103], expected [batch, 102]"),
            "{e}"
        );
        let mut v = serde_json::to_value(card()).unwrap();
        v["actions"]["nvec"][3] = 4.into();
        let e = parse(&v).unwrap_err();
        assert!(
            e.to_string()
                .contains("actions.tp_dbm has 5 values but actions.nvec[3] is 4"),
            "{e}"
        );
        let mut v = serde_json::to_value(card()).unwrap();
        v["onnx"]["sha256"] = "xyz".into();
        assert!(parse(&v).unwrap_err().to_string().contains("onnx.sha256"));
    }

    #[test]
    fn layout_u_and_action_tables_must_match_the_model() {
        let c = card();
        assert_eq!(
            refused(&c, &model(&["uav.count=3"])),
            ["observation.dim", "observation.fields", "n_agents"]
        );
        assert_eq!(
            refused(&c, &model(&["observation.mission_clock=false"])),
            ["observation.dim", "observation.fields"]
        );
        assert_eq!(
            refused(&c, &model(&["lora.tp_dbm=[2, 5, 8, 11, 13]"])),
            ["actions.tp_dbm"]
        );
        assert_eq!(
            refused(&c, &model(&["mobility.cone_deg=90"])),
            ["actions.direction_deg"]
        );
        assert_eq!(
            refused(&c, &model(&["uav.s_max_mps=25"])),
            ["actions.speed_mps"]
        );
        let mut v = c.clone();
        v.observation.version += 1;
        assert_eq!(refused(&v, &model(&[])), ["observation.version"]);
        let mut v = c.clone();
        v.actions.sf[5] = 13;
        assert_eq!(refused(&v, &model(&[])), ["actions.sf"]);
        // Real-valued tables compare within 1e-9.
        let mut v = c.clone();
        v.actions.direction_deg[2] += 1e-10;
        v.actions.tp_dbm[0] -= 1e-10;
        assert!(v.check_against(Path::new("t.json"), &model(&[])).is_ok());
        v.actions.tp_dbm[0] += 1e-6;
        assert_eq!(refused(&v, &model(&[])), ["actions.tp_dbm"]);
        let msg = c
            .check_against(Path::new("t.json"), &model(&["uav.count=3"]))
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("does not fit the scenario")
                && msg.contains("n_agents: card 2, scenario U = 3")
                && msg.contains("observation.dim: card 102, scenario 105"),
            "{msg}"
        );
    }

    #[test]
    fn other_scenario_keys_are_reported_not_refused() {
        let c = card();
        let check = c
            .check_against(Path::new("t.json"), &model(&["seed=41", "ed.count=60"]))
            .unwrap();
        assert_eq!(check.scenario_differences, ["ed.count", "seed"]);
        // 1 and 1.0 are the same value; a key only one side has differs.
        let a = serde_json::json!({"x": {"y": 1, "z": [1, 2.0]}, "w": true});
        let b = serde_json::json!({"x": {"y": 1.0, "z": [1.0, 2], "new": 0}, "w": true});
        assert_eq!(scenario_differences(&a, &b), ["x.new"]);
    }

    #[test]
    fn the_onnx_hash_is_checked() {
        let dir = std::env::temp_dir().join(format!("glo-policy-card-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("t.onnx");
        std::fs::write(&f, b"abc").unwrap();
        let sha = "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad";
        assert_eq!(sha256_file(&f).unwrap(), sha);
        let mut c = card();
        c.onnx.sha256 = sha.to_uppercase();
        c.verify_onnx(&f).unwrap();
        std::fs::write(&f, b"abd").unwrap();
        let e = c.verify_onnx(&f).unwrap_err().to_string();
        assert!(e.contains("sha256") && e.contains("t.onnx"), "{e}");
        assert!(matches!(
            c.verify_onnx(&dir.join("none.onnx")),
            Err(PolicyError::Io { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
