//! The model card `NAME.json` beside an exported policy `NAME.onnx` (written by
//! `policies/glo_train/export.py`), and its check against the scenario it is asked to fly.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use glo_model::observation::Field;
use glo_model::Model;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use sha2::{Digest, Sha256};

use crate::error::{Difference, PolicyError};

/// `format` of a GLo model card.
pub const CARD_FORMAT: &str = "glo-policy";
/// The card `format_version` this build reads.
pub const CARD_VERSION: u32 = 1;
/// The logit outputs, in action-component order (direction, speed, SF, TP).
pub const HEADS: [&str; 4] = ["direction", "speed", "sf", "tp"];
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

/// The `onnx` section: the file, its hash and its interface.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OnnxSection {
    pub file: String,
    pub sha256: String,
    pub opset: u32,
    pub inputs: BTreeMap<String, Vec<Dim>>,
    pub outputs: BTreeMap<String, Vec<Dim>>,
    #[serde(default)]
    pub decoding: String,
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

/// A GLo model card.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelCard {
    pub format: String,
    pub format_version: u32,
    pub name: String,
    pub onnx: OnnxSection,
    pub n_agents: usize,
    pub hidden: usize,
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

    /// Parses a card's text; `path` names it in errors.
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
        if version != Some(u64::from(CARD_VERSION)) {
            return Err(PolicyError::CardVersion {
                path: path.to_path_buf(),
                found: version.unwrap_or(0),
                supported: CARD_VERSION,
            });
        }
        let mut card: ModelCard =
            serde_json::from_value(v).map_err(|e| parse_err(e.to_string()))?;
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

    /// A card describing a model's interface (what `export.py` writes, less the training
    /// record), for tools and tests.
    pub fn describe(model: &Model, name: &str, onnx_file: &str, sha256: &str) -> ModelCard {
        let hidden = 128;
        let d = model.obs.dim();
        let batch = || Dim::Named("batch".into());
        let mut outputs: BTreeMap<String, Vec<Dim>> = HEADS
            .iter()
            .zip(model.actions.nvec)
            .map(|(h, n)| (h.to_string(), vec![batch(), Dim::Fixed(n as u64)]))
            .collect();
        outputs.insert("h_next".into(), vec![batch(), Dim::Fixed(hidden)]);
        ModelCard {
            format: CARD_FORMAT.into(),
            format_version: CARD_VERSION,
            name: name.into(),
            onnx: OnnxSection {
                file: onnx_file.into(),
                sha256: sha256.into(),
                opset: 17,
                inputs: [
                    ("obs".to_string(), vec![batch(), Dim::Fixed(d as u64)]),
                    ("h".to_string(), vec![batch(), Dim::Fixed(hidden)]),
                    ("agent".to_string(), vec![batch()]),
                ]
                .into_iter()
                .collect(),
                outputs,
                decoding:
                    "greedy: argmax of each logit vector gives the action index of that component"
                        .into(),
            },
            n_agents: model.n_uavs(),
            hidden: hidden as usize,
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
        }
    }

    /// The action-table sizes as an array (after `check_consistency`, `nvec` has 4 entries).
    pub fn nvec(&self) -> [usize; 4] {
        let mut n = [0; 4];
        for (i, v) in self.actions.nvec.iter().take(4).enumerate() {
            n[i] = *v;
        }
        n
    }

    /// Checks that the card agrees with itself: table lengths against `nvec`, the ONNX
    /// interface against the observation dim, the hidden size and `nvec`.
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
        if self.hidden == 0 {
            return bad("hidden", "is 0".into());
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
        let want_in: [(&str, Option<usize>); 3] = [
            ("obs", Some(self.observation.dim)),
            ("h", Some(self.hidden)),
            ("agent", None),
        ];
        let want_out: Vec<(&str, Option<usize>)> = HEADS
            .iter()
            .zip(&a.nvec)
            .map(|(h, &n)| (*h, Some(n)))
            .chain([("h_next", Some(self.hidden))])
            .collect();
        for (section, map, want) in [
            ("onnx.inputs", &self.onnx.inputs, &want_in[..]),
            ("onnx.outputs", &self.onnx.outputs, &want_out[..]),
        ] {
            for (name, size) in want {
                let field = format!("{section}.{name}");
                let Some(dims) = map.get(*name) else {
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
            if let Some(extra) = map.keys().find(|k| !want.iter().any(|(name, _)| name == k)) {
                return bad(
                    &format!("{section}.{extra}"),
                    "is not part of the GLo policy interface".into(),
                );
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
            parse(&serde_json::json!({"format": "glo-policy", "format_version": 2})).unwrap_err();
        assert!(
            e.to_string().contains("format_version 2 is not supported"),
            "{e}"
        );
        let e =
            parse(&serde_json::json!({"format": "glo-policy", "format_version": 1})).unwrap_err();
        assert!(e.to_string().contains("missing field"), "{e}");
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
