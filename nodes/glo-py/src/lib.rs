//! PyO3 bindings of the GLo system model: `glo_env._core`.
//!
//! Nothing here computes an equation: every number comes from `glo-model`. Errors of the model
//! (bad config keys, wrong shapes, out-of-range actions) become `ValueError` with the model's
//! message.

use std::sync::Arc;

use glo_model::association;
use glo_model::channel::{self, GainMatrix};
use glo_model::config::{sf_index, tp_index};
use glo_model::lora::LinkMetrics;
use glo_model::nalgebra::Vector2;
use glo_model::{
    energy, propulsion, Action, BatchEnv, Env, EpisodeSummary, LayoutSchedule, MetricValue, Model,
    EPISODE_METRICS,
};
use numpy::{
    PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadwriteArrayDyn,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A validated scenario (defaults, an optional TOML file or text, then `key=value` overrides).
#[pyclass(name = "Scenario", module = "glo_env._core", frozen)]
#[derive(Clone)]
struct PyScenario {
    model: Arc<Model>,
}

#[pymethods]
impl PyScenario {
    #[new]
    #[pyo3(signature = (path=None, toml=None, sets=Vec::new()))]
    fn new(path: Option<String>, toml: Option<String>, sets: Vec<String>) -> PyResult<Self> {
        let sc = match (path, toml) {
            (Some(_), Some(_)) => {
                return Err(value_error("scenario: give a path or TOML text, not both"))
            }
            (Some(p), None) => {
                let text = std::fs::read_to_string(&p)
                    .map_err(|e| value_error(format!("scenario file {p}: {e}")))?;
                glo_model::Scenario::from_toml_str(&text, &p).map_err(value_error)?
            }
            (None, Some(t)) => {
                glo_model::Scenario::from_toml_str(&t, "scenario TOML text").map_err(value_error)?
            }
            (None, None) => glo_model::Scenario::default(),
        };
        let sc = if sets.is_empty() {
            sc
        } else {
            sc.with_overrides(&sets).map_err(value_error)?
        };
        Ok(PyScenario {
            model: Arc::new(Model::new(sc).map_err(value_error)?),
        })
    }

    /// The full scenario as TOML text.
    #[getter]
    fn toml(&self) -> String {
        self.model.scenario.to_toml_string()
    }
    #[getter]
    fn seed(&self) -> u64 {
        self.model.scenario.seed
    }
    #[getter]
    fn n_agents(&self) -> usize {
        self.model.n_uavs()
    }
    #[getter]
    fn n_eds(&self) -> usize {
        self.model.n_eds()
    }
    #[getter]
    fn steps(&self) -> usize {
        self.model.steps()
    }
    #[getter]
    fn dt(&self) -> f64 {
        self.model.scenario.dt()
    }
    #[getter]
    fn obs_dim(&self) -> usize {
        self.model.obs.dim()
    }
    /// The (direction, speed) indices of the move from `pos` that ends closest to `target`
    /// (the model's `Mobility::best_move`: eqs. 1-2, the P_max clamp, the area clip).
    fn best_move(&self, pos: [f64; 2], target: [f64; 2]) -> (usize, usize) {
        self.model.mobility.best_move(
            &Vector2::new(pos[0], pos[1]),
            &Vector2::new(target[0], target[1]),
        )
    }
    /// The observation layout version of this scenario (`observation.version`).
    #[getter]
    fn obs_version(&self) -> u32 {
        self.model.obs.version
    }
    #[getter]
    fn state_dim(&self) -> usize {
        self.model.state.dim()
    }
    #[getter]
    fn action_nvec(&self) -> Vec<usize> {
        self.model.actions.nvec.to_vec()
    }
    #[getter]
    fn flat_action_len(&self) -> usize {
        self.model.actions.flat_len()
    }
    /// ED positions [V, 2].
    #[getter]
    fn ed_positions(&self) -> Vec<[f64; 2]> {
        self.model.eds.iter().map(|g| [g.x, g.y]).collect()
    }
    /// UAV start positions [U, 2].
    #[getter]
    fn start_positions(&self) -> Vec<[f64; 2]> {
        self.model.starts.iter().map(|g| [g.x, g.y]).collect()
    }
    /// The observation layout: list of (name, offset, length, normalisation).
    #[getter]
    fn obs_fields(&self) -> Vec<(String, usize, usize, String)> {
        self.model
            .obs
            .fields()
            .into_iter()
            .map(|f| (f.name, f.offset, f.len, f.normalisation))
            .collect()
    }
    /// Action tables: direction angles (deg), speeds (m/s), SFs, TPs (dBm).
    #[getter]
    fn action_tables<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let m = &self.model;
        let d = PyDict::new(py);
        d.set_item(
            "direction_deg",
            m.mobility
                .directions_rad
                .iter()
                .map(|r| r.to_degrees())
                .collect::<Vec<_>>(),
        )?;
        d.set_item("speed_mps", m.mobility.speeds_mps.clone())?;
        d.set_item("sf", m.link.spreading_factors.clone())?;
        d.set_item("tp_dbm", m.link.tp_dbm.clone())?;
        Ok(d)
    }
}

/// `n` environments of one scenario stepped together (glo-model's `BatchEnv`).
#[pyclass(name = "BatchEnv", module = "glo_env._core")]
struct PyBatchEnv {
    inner: BatchEnv,
}

/// The `info` key of an episode metric once its episode has finished.
fn final_key(name: &str) -> String {
    format!("final_{name}")
}

/// The `info` key of the number of episodes an environment has finished.
const EPISODES_DONE: &str = "episodes_done";

/// A real metric's value (a count as a real number).
fn real(v: MetricValue) -> f64 {
    match v {
        MetricValue::Real(x) => x,
        MetricValue::Count(c) => c as f64,
    }
}

/// A count metric's value (a real number truncated towards zero).
fn count(v: MetricValue) -> u64 {
    match v {
        MetricValue::Real(x) => x as u64,
        MetricValue::Count(c) => c,
    }
}

/// The episode metrics as Python sees them: (name, `info` key, doc) for each, in order.
fn episode_metrics() -> Vec<(&'static str, String, &'static str)> {
    EPISODE_METRICS
        .iter()
        .map(|m| (m.name, final_key(m.name), m.doc))
        .collect()
}

fn array<'py, T: numpy::Element + Copy>(
    py: Python<'py>,
    data: &[T],
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_slice(py, data).reshape(shape)?.into_any())
}

/// Copies `data` into a writable C-contiguous numpy array of the same number of elements.
fn copy_into<T: numpy::Element + Copy>(
    what: &str,
    mut out: PyReadwriteArrayDyn<'_, T>,
    data: &[T],
) -> PyResult<()> {
    let dst = out
        .as_slice_mut()
        .map_err(|e| value_error(format!("{what}: {e} (a C-contiguous array is needed)")))?;
    if dst.len() != data.len() {
        return Err(value_error(format!(
            "{what} has {} elements, expected {}",
            dst.len(),
            data.len()
        )));
    }
    dst.copy_from_slice(data);
    Ok(())
}

impl PyBatchEnv {
    /// Adds the last finished episode's figures of every environment to `info`.
    fn finals_into<'py>(&self, py: Python<'py>, info: &Bound<'py, PyDict>) -> PyResult<()> {
        let b = &self.inner;
        let n = b.len();
        for m in EPISODE_METRICS {
            let key = final_key(m.name);
            // A metric's kind is fixed by its definition: read it off an empty summary.
            match (m.get)(&EpisodeSummary::default()) {
                MetricValue::Real(_) => {
                    let v: Vec<f64> = b.finals.iter().map(|s| real((m.get)(s))).collect();
                    info.set_item(key, array(py, &v, &[n])?)?;
                }
                MetricValue::Count(_) => {
                    let v: Vec<u64> = b.finals.iter().map(|s| count((m.get)(s))).collect();
                    info.set_item(key, array(py, &v, &[n])?)?;
                }
            }
        }
        info.set_item(EPISODES_DONE, array(py, &b.episodes_done, &[n])?)?;
        Ok(())
    }

    fn obs_state<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let b = &self.inner;
        let m = b.model();
        let n = b.len();
        Ok((
            array(py, &b.obs, &[n, m.n_uavs(), m.obs.dim()])?,
            array(py, &b.state, &[n, m.state.dim()])?,
        ))
    }

    fn step_result<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let b = &self.inner;
        let n = b.len();
        let u = b.model().n_uavs();
        let (obs, state) = self.obs_state(py)?;
        let nu = [n, u];
        let info = PyDict::new(py);
        info.set_item("ee_sys", array(py, &b.ee_sys, &[n])?)?;
        info.set_item("ee_global", array(py, &b.ee_global, &[n])?)?;
        info.set_item("team_reward", array(py, &b.team_reward, &[n])?)?;
        info.set_item("rate_bps", array(py, &b.rate_bps, &nu)?)?;
        info.set_item("ed_power_w", array(py, &b.ed_power_w, &nu)?)?;
        info.set_item("ed_tx_power_w", array(py, &b.ed_tx_power_w, &nu)?)?;
        info.set_item("associated", array(py, &b.associated, &nu)?)?;
        info.set_item("decoded", array(py, &b.decoded, &nu)?)?;
        info.set_item("p_prop_w", array(py, &b.p_prop_w, &nu)?)?;
        info.set_item("collision", array(py, &b.collision, &nu)?)?;
        info.set_item("d_cs_m", array(py, &b.d_cs_m, &nu)?)?;
        self.finals_into(py, &info)?;
        let out = (
            obs,
            state,
            array(py, &b.reward, &nu)?,
            array(py, &b.done, &[n])?,
            info,
        );
        Ok(out.into_pyobject(py)?.into_any())
    }
}

#[pymethods]
impl PyBatchEnv {
    /// `num_envs` environments of `scenario`; with `layout_base` every episode flies a fresh
    /// layout (episode k of env i: scenario seed layout_base + k n + i), with `layout_seeds` the
    /// layouts cycle (seeds[(k n + i) mod len]).
    #[new]
    #[pyo3(signature = (scenario, num_envs, threads=1, layout_base=None, layout_seeds=None))]
    fn new(
        scenario: &PyScenario,
        num_envs: usize,
        threads: usize,
        layout_base: Option<u64>,
        layout_seeds: Option<Vec<u64>>,
    ) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(value_error("num_envs must be at least 1"));
        }
        let model = Arc::clone(&scenario.model);
        let mut inner = match (layout_base, layout_seeds) {
            (Some(_), Some(_)) => {
                return Err(value_error(
                    "give layout_base (fresh layouts) or layout_seeds (a cycle), not both",
                ))
            }
            (Some(base), None) => {
                BatchEnv::with_layouts(model, num_envs, LayoutSchedule::Fresh { base })
                    .map_err(value_error)?
            }
            (None, Some(seeds)) => {
                BatchEnv::with_layouts(model, num_envs, LayoutSchedule::Cycle(seeds))
                    .map_err(value_error)?
            }
            (None, None) => BatchEnv::new(model, num_envs),
        };
        inner.set_threads(threads).map_err(value_error)?;
        Ok(PyBatchEnv { inner })
    }

    /// The scenario seed of episode `episode` of environment `env` (None without a layout
    /// schedule: every episode on the scenario's own seed).
    fn layout_seed(&self, env: usize, episode: u64) -> Option<u64> {
        self.inner
            .layout_schedule()
            .map(|s| s.seed(env, episode, self.inner.len()))
    }

    /// The number of threads the environments are stepped on.
    #[getter]
    fn threads(&self) -> usize {
        self.inner.threads()
    }

    /// Restarts every environment at episode `episode` (0: the first); returns
    /// (obs [n, U, obs_dim], state [n, state_dim]).
    #[pyo3(signature = (episode=0))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        episode: u64,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        py.detach(|| self.inner.reset_to(episode))
            .map_err(value_error)?;
        self.obs_state(py)
    }

    /// Writes the current obs [n, U, obs_dim] and state [n, state_dim] (float32, C-contiguous)
    /// into the given arrays.
    fn observe_into(
        &self,
        obs: PyReadwriteArrayDyn<'_, f32>,
        state: PyReadwriteArrayDyn<'_, f32>,
    ) -> PyResult<()> {
        let b = &self.inner;
        copy_into("obs", obs, &b.obs)?;
        copy_into("state", state, &b.state)
    }

    /// Steps with MultiDiscrete actions [n, U, 4] (int64, C-contiguous) and writes the step's
    /// results into preallocated arrays: the next obs [n, U, obs_dim] and state [n, state_dim]
    /// (float32; an ended episode's row is its environment's next episode), reward R_u [n, U]
    /// (float32) and done [n] (bool). The GIL is released while stepping. Returns None, or, when
    /// an episode ended, {"final_*": [n] for each episode metric, "episodes_done": [n]} (rows of
    /// environments whose episode did not end hold their previous episode's figures).
    fn step_into<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray1<'py, i64>,
        obs: PyReadwriteArrayDyn<'py, f32>,
        state: PyReadwriteArrayDyn<'py, f32>,
        reward: PyReadwriteArrayDyn<'py, f32>,
        done: PyReadwriteArrayDyn<'py, bool>,
    ) -> PyResult<Option<Bound<'py, PyDict>>> {
        let a = actions.as_slice().map_err(value_error)?;
        let b = &self.inner;
        // Shapes first: nothing is stepped when an output cannot take the result.
        for (what, got, want) in [
            ("obs", obs.len(), b.obs.len()),
            ("state", state.len(), b.state.len()),
            ("reward", reward.len(), b.reward.len()),
            ("done", done.len(), b.done.len()),
        ] {
            if got != want {
                return Err(value_error(format!(
                    "step_into: {what} has {got} elements, expected {want}"
                )));
            }
        }
        py.detach(|| self.inner.step_multi(a))
            .map_err(value_error)?;
        let b = &self.inner;
        copy_into("obs", obs, &b.obs)?;
        copy_into("state", state, &b.state)?;
        copy_into("reward", reward, &b.reward)?;
        copy_into("done", done, &b.done)?;
        if !b.done.iter().any(|&d| d) {
            return Ok(None);
        }
        let info = PyDict::new(py);
        self.finals_into(py, &info)?;
        Ok(Some(info))
    }

    /// Steps with MultiDiscrete actions given flat as n * U * 4 int64 indices.
    fn step_multi<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray1<'py, i64>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let a = actions.as_slice().map_err(value_error)?;
        py.detach(|| self.inner.step_multi(a))
            .map_err(value_error)?;
        self.step_result(py)
    }

    /// Steps with flat Discrete actions, n * U int64 indices.
    fn step_flat<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray1<'py, i64>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let a = actions.as_slice().map_err(value_error)?;
        py.detach(|| self.inner.step_flat(a)).map_err(value_error)?;
        self.step_result(py)
    }

    /// Steps without building the results (for benchmarks, or callers that read `observe()`
    /// later): MultiDiscrete n * U * 4 indices, or flat n * U with `flat=True`.
    #[pyo3(signature = (actions, flat=false))]
    fn step_only(
        &mut self,
        py: Python<'_>,
        actions: PyReadonlyArray1<'_, i64>,
        flat: bool,
    ) -> PyResult<()> {
        let a = actions.as_slice().map_err(value_error)?;
        py.detach(|| {
            if flat {
                self.inner.step_flat(a)
            } else {
                self.inner.step_multi(a)
            }
        })
        .map_err(value_error)
    }

    /// Current observations and states without stepping.
    fn observe<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        self.obs_state(py)
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.inner.len()
    }
    /// The current step t of each environment.
    #[getter]
    fn t(&self) -> Vec<usize> {
        self.inner.envs().iter().map(|e| e.t()).collect()
    }
    /// UAV positions [n, U, 2].
    #[getter]
    fn positions(&self) -> Vec<Vec<[f64; 2]>> {
        self.inner
            .envs()
            .iter()
            .map(|e| e.positions().iter().map(|q| [q.x, q.y]).collect())
            .collect()
    }
    /// Current association of each environment [n, V] (-1: none).
    #[getter]
    fn association(&self) -> Vec<Vec<i32>> {
        self.inner
            .envs()
            .iter()
            .map(|e| e.association().to_vec())
            .collect()
    }
}

/// One environment without auto-reset (glo-model's `Env`), for PettingZoo and Gymnasium.
#[pyclass(name = "Env", module = "glo_env._core")]
struct PyEnv {
    inner: Env,
    started: bool,
    actions: Vec<Action>,
}

impl PyEnv {
    fn obs_state<'py>(
        &mut self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let m = Arc::clone(self.inner.model());
        let obs = self.inner.observations();
        Ok((
            array(py, &obs, &[m.n_uavs(), m.obs.dim()])?,
            array(py, &self.inner.state(), &[m.state.dim()])?,
        ))
    }
}

#[pymethods]
impl PyEnv {
    #[new]
    #[pyo3(signature = (scenario, env_index=0))]
    fn new(scenario: &PyScenario, env_index: u64) -> Self {
        let m = Arc::clone(&scenario.model);
        let n = m.n_uavs();
        PyEnv {
            inner: Env::new(m, env_index),
            started: false,
            actions: vec![Action::default(); n],
        }
    }

    /// Starts episode `episode`, or the next one (episode 0 on the first call);
    /// returns (obs [U, obs_dim], state [state_dim]).
    #[pyo3(signature = (episode=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        episode: Option<u64>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        match (episode, self.started) {
            (Some(e), _) => self.inner.reset_to(e),
            (None, false) => self.inner.reset_to(0),
            (None, true) => self.inner.reset(),
        }
        self.started = true;
        self.obs_state(py)
    }

    /// Steps with U * 4 MultiDiscrete indices (`flat=False`) or U flat indices (`flat=True`);
    /// returns (obs, state, reward [U], done, info).
    #[pyo3(signature = (actions, flat=false))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray1<'py, i64>,
        flat: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let a = actions.as_slice().map_err(value_error)?;
        let m = Arc::clone(self.inner.model());
        let n = m.n_uavs();
        let per = if flat { 1 } else { 4 };
        if a.len() != n * per {
            return Err(value_error(format!(
                "actions: expected {} values ({n} UAVs x {per}), got {}",
                n * per,
                a.len()
            )));
        }
        for u in 0..n {
            let idx = |j: usize| -> PyResult<usize> {
                usize::try_from(a[u * per + j]).map_err(|_| {
                    value_error(format!(
                        "actions of UAV {u}: index {} is negative",
                        a[u * per + j]
                    ))
                })
            };
            self.actions[u] = if flat {
                m.actions.unflatten(u, idx(0)?).map_err(value_error)?
            } else {
                Action {
                    direction: idx(0)?,
                    speed: idx(1)?,
                    sf: idx(2)?,
                    tp: idx(3)?,
                }
            };
        }
        let s = self.inner.step(&self.actions).map_err(value_error)?.clone();
        let info = PyDict::new(py);
        info.set_item("t", s.t)?;
        info.set_item("ee_sys", s.ee_sys)?;
        info.set_item("ee_global", s.ee_global)?;
        info.set_item("team_reward", s.team_reward)?;
        info.set_item("rate_bps", PyArray1::from_slice(py, &s.links.rate_bps))?;
        info.set_item("ed_power_w", PyArray1::from_slice(py, &s.links.ed_power_w))?;
        info.set_item(
            "ed_tx_power_w",
            PyArray1::from_slice(py, &s.links.ed_tx_power_w),
        )?;
        info.set_item("associated", PyArray1::from_slice(py, &s.links.associated))?;
        info.set_item("decoded", PyArray1::from_slice(py, &s.links.decoded))?;
        info.set_item("p_prop_w", PyArray1::from_slice(py, &s.p_prop_w))?;
        info.set_item("collision", PyArray1::from_slice(py, &s.collision))?;
        info.set_item("d_cs_m", PyArray1::from_slice(py, &s.d_cs_m))?;
        if s.done {
            for (name, v) in self.inner.summary().metrics() {
                match v {
                    MetricValue::Real(x) => info.set_item(final_key(name), x)?,
                    MetricValue::Count(c) => info.set_item(final_key(name), c)?,
                }
            }
            // As in the batch: the episodes finished, counting from episode 0.
            info.set_item(EPISODES_DONE, self.inner.episode() + 1)?;
        }
        let (obs, state) = self.obs_state(py)?;
        let out = (
            obs,
            state,
            PyArray1::from_vec(py, s.reward.iter().map(|&r| r as f32).collect::<Vec<f32>>()),
            s.done,
            info,
        );
        Ok(out.into_pyobject(py)?.into_any())
    }

    /// The global state s[t].
    fn state<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        array(py, &self.inner.state(), &[self.inner.model().state.dim()])
    }
    /// The current step t.
    #[getter]
    fn t(&self) -> usize {
        self.inner.t()
    }
    #[getter]
    fn episode(&self) -> u64 {
        self.inner.episode()
    }
    #[getter]
    fn done(&self) -> bool {
        self.inner.done()
    }
    /// UAV positions [U, 2].
    #[getter]
    fn positions(&self) -> Vec<[f64; 2]> {
        self.inner.positions().iter().map(|q| [q.x, q.y]).collect()
    }
    /// Current association [V] (-1: none).
    #[getter]
    fn association(&self) -> Vec<i32> {
        self.inner.association().to_vec()
    }
}

fn xy_rows(what: &str, a: &PyReadonlyArray2<'_, f64>) -> PyResult<Vec<Vector2<f64>>> {
    let shape = a.shape();
    if shape[1] != 2 {
        return Err(value_error(format!(
            "{what}: expected shape [N, 2], got {shape:?}"
        )));
    }
    let view = a.as_array();
    let mut out = Vec::with_capacity(shape[0]);
    for (i, r) in view.rows().into_iter().enumerate() {
        if !(r[0].is_finite() && r[1].is_finite()) {
            return Err(value_error(format!(
                "{what}[{i}] is not finite ({}, {})",
                r[0], r[1]
            )));
        }
        out.push(Vector2::new(r[0], r[1]));
    }
    Ok(out)
}

/// P^LoS for each elevation angle in degrees (eq. 8).
#[pyfunction]
fn los_probability<'py>(
    py: Python<'py>,
    scenario: &PyScenario,
    elevation_deg: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let cfg = &scenario.model.scenario.channel;
    Ok(map_array(py, &elevation_deg, |e| {
        channel::los_probability(cfg, e)
    }))
}

/// `f` applied to each element of a float array.
fn map_array<'py>(
    py: Python<'py>,
    a: &PyReadonlyArray1<'py, f64>,
    f: impl Fn(f64) -> f64,
) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_vec(py, a.as_array().iter().map(|&x| f(x)).collect())
}

/// L^G2A in dB between every UAV and every ED (eq. 10), [U, V].
#[pyfunction]
fn path_loss_db<'py>(
    py: Python<'py>,
    scenario: &PyScenario,
    uav_xy: PyReadonlyArray2<'py, f64>,
    ed_xy: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyAny>> {
    let g = gains(scenario, &uav_xy, &ed_xy)?;
    let loss: Vec<f64> = g.db.iter().map(|d| -d).collect();
    array(py, &loss, &[g.n_uavs, g.n_eds])
}

fn gains(
    scenario: &PyScenario,
    uav_xy: &PyReadonlyArray2<'_, f64>,
    ed_xy: &PyReadonlyArray2<'_, f64>,
) -> PyResult<GainMatrix> {
    let uavs = xy_rows("uav_xy", uav_xy)?;
    let eds = xy_rows("ed_xy", ed_xy)?;
    let sc = &scenario.model.scenario;
    let mut g = GainMatrix::new(uavs.len(), eds.len());
    g.fill(&sc.channel, sc.uav.altitude_m, &uavs, &eds);
    Ok(g)
}

/// The gain matrix G (linear), [U, V] (eqs. 8-10 and the gain matrix of Sec. VI-A).
#[pyfunction]
fn gain_matrix<'py>(
    py: Python<'py>,
    scenario: &PyScenario,
    uav_xy: PyReadonlyArray2<'py, f64>,
    ed_xy: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyAny>> {
    let g = gains(scenario, &uav_xy, &ed_xy)?;
    array(py, &g.linear(), &[g.n_uavs, g.n_eds])
}

fn gain_input(gains: &PyReadonlyArray2<'_, f64>) -> PyResult<GainMatrix> {
    let shape = gains.shape();
    let data: Vec<f64> = gains.as_array().iter().copied().collect();
    GainMatrix::from_linear(shape[0], shape[1], data).map_err(value_error)
}

/// Gain-based association (Algorithm 1): the UAV of each ED, -1 where none, [V].
#[pyfunction]
fn associate<'py>(
    py: Python<'py>,
    scenario: &PyScenario,
    gains: PyReadonlyArray2<'py, f64>,
    uav_xy: PyReadonlyArray2<'py, f64>,
    ed_xy: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<i32>>> {
    let g = gain_input(&gains)?;
    let uavs = xy_rows("uav_xy", &uav_xy)?;
    let eds = xy_rows("ed_xy", &ed_xy)?;
    if uavs.len() != g.n_uavs || eds.len() != g.n_eds {
        return Err(value_error(format!(
            "gains has shape [{}, {}] but uav_xy has {} rows and ed_xy {}",
            g.n_uavs,
            g.n_eds,
            uavs.len(),
            eds.len()
        )));
    }
    let sc = &scenario.model.scenario;
    let mut load = vec![0; uavs.len()];
    let mut out = vec![association::UNASSOCIATED; eds.len()];
    association::gain_based(
        &sc.association,
        sc.uav.altitude_m,
        &g,
        &uavs,
        &eds,
        &mut load,
        &mut out,
    )
    .map_err(value_error)?;
    Ok(PyArray1::from_vec(py, out))
}

/// Per-UAV links of one step (eqs. 18-22): dict(rate_bps, ed_power_w, ed_tx_power_w, zeta,
/// associated, decoded, ee_sys, ee_global). `sf` are SF values (e.g. 7..12) and `tp_dbm`
/// powers in dBm, one per UAV, from the scenario's tables.
#[pyfunction]
fn link_metrics<'py>(
    py: Python<'py>,
    scenario: &PyScenario,
    gains: PyReadonlyArray2<'py, f64>,
    assoc: PyReadonlyArray1<'py, i64>,
    sf: PyReadonlyArray1<'py, i64>,
    tp_dbm: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let m = &scenario.model;
    let g = gain_input(&gains)?;
    let (n_u, n_v) = (g.n_uavs, g.n_eds);
    let assoc = assoc.as_array();
    if assoc.len() != n_v {
        return Err(value_error(format!(
            "assoc: expected {n_v} entries (one per ED), got {}",
            assoc.len()
        )));
    }
    let mut a = Vec::with_capacity(n_v);
    for (v, &x) in assoc.iter().enumerate() {
        if x < -1 || x >= n_u as i64 {
            return Err(value_error(format!(
                "assoc[{v}] = {x}: must be -1 or a UAV index in 0..{n_u}"
            )));
        }
        a.push(x as i32);
    }
    let sf = sf.as_array();
    let tp = tp_dbm.as_array();
    if sf.len() != n_u || tp.len() != n_u {
        return Err(value_error(format!(
            "sf and tp_dbm: expected {n_u} entries (one per UAV), got {} and {}",
            sf.len(),
            tp.len()
        )));
    }
    let mut sf_idx = Vec::with_capacity(n_u);
    let mut tp_idx = Vec::with_capacity(n_u);
    for u in 0..n_u {
        sf_idx.push(
            u8::try_from(sf[u])
                .ok()
                .and_then(|s| sf_index(&m.link.spreading_factors, s))
                .ok_or_else(|| {
                    value_error(format!(
                        "sf[{u}] = {} is not one of {:?}",
                        sf[u], m.link.spreading_factors
                    ))
                })?,
        );
        tp_idx.push(tp_index(&m.link.tp_dbm, tp[u]).ok_or_else(|| {
            value_error(format!(
                "tp_dbm[{u}] = {} is not one of {:?}",
                tp[u], m.link.tp_dbm
            ))
        })?);
    }
    let mut links = LinkMetrics::new(n_u, n_v);
    links.compute(&m.link, &g, &a, &sf_idx, &tp_idx);
    let d = PyDict::new(py);
    d.set_item("rate_bps", PyArray1::from_slice(py, &links.rate_bps))?;
    d.set_item("ed_power_w", PyArray1::from_slice(py, &links.ed_power_w))?;
    d.set_item(
        "ed_tx_power_w",
        PyArray1::from_slice(py, &links.ed_tx_power_w),
    )?;
    d.set_item("zeta", PyArray1::from_slice(py, &links.zeta))?;
    d.set_item("associated", PyArray1::from_slice(py, &links.associated))?;
    d.set_item("decoded", PyArray1::from_slice(py, &links.decoded))?;
    d.set_item("ee_sys", energy::system_energy_efficiency(&links.zeta))?;
    d.set_item(
        "ee_global",
        energy::global_energy_efficiency(&links.rate_bps, &links.ed_power_w),
    )?;
    Ok(d)
}

/// Propulsion power in W at each speed in m/s (eq. 24, reading 7).
#[pyfunction]
fn propulsion_power<'py>(
    py: Python<'py>,
    scenario: &PyScenario,
    speed_mps: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let cfg = &scenario.model.scenario.propulsion;
    Ok(map_array(py, &speed_mps, |s| propulsion::power(cfg, s)))
}

/// The `key=value` overrides of a named reward/observation preset (`paper`, `mission`).
#[pyfunction]
fn preset_overrides(name: &str) -> PyResult<Vec<String>> {
    Ok(glo_model::config::preset(name)
        .map_err(value_error)?
        .iter()
        .map(|k| k.to_string())
        .collect())
}

/// The `key=value` overrides of a named ablation (Sec. VII-D: `fixed-sf`, `static`, ...).
#[pyfunction]
fn ablation_overrides(name: &str) -> PyResult<Vec<String>> {
    Ok(glo_model::config::ablation(name)
        .map_err(value_error)?
        .iter()
        .map(|k| k.to_string())
        .collect())
}

/// The names of the ablations.
#[pyfunction]
fn ablation_names() -> Vec<&'static str> {
    glo_model::config::ABLATIONS
        .iter()
        .map(|(n, _)| *n)
        .collect()
}

/// The names of the reward/observation presets.
#[pyfunction]
fn preset_names() -> Vec<&'static str> {
    glo_model::config::PRESETS.iter().map(|(n, _)| *n).collect()
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyScenario>()?;
    m.add_class::<PyBatchEnv>()?;
    m.add_class::<PyEnv>()?;
    m.add_function(wrap_pyfunction!(los_probability, m)?)?;
    m.add_function(wrap_pyfunction!(path_loss_db, m)?)?;
    m.add_function(wrap_pyfunction!(gain_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(associate, m)?)?;
    m.add_function(wrap_pyfunction!(link_metrics, m)?)?;
    m.add_function(wrap_pyfunction!(propulsion_power, m)?)?;
    m.add_function(wrap_pyfunction!(preset_overrides, m)?)?;
    m.add_function(wrap_pyfunction!(preset_names, m)?)?;
    m.add_function(wrap_pyfunction!(ablation_overrides, m)?)?;
    m.add_function(wrap_pyfunction!(ablation_names, m)?)?;
    m.add(
        "OBSERVATION_VERSION",
        glo_model::observation::OBSERVATION_VERSION,
    )?;
    m.add("EPISODE_METRICS", episode_metrics())?;
    m.add("EPISODES_DONE", EPISODES_DONE)?;
    Ok(())
}
