//! The paper's Fig. 6 for any mission, as PNG files: the UAVs' 2-D trajectories over the EDs
//! with the charging station (CS), a 3-D view of the UAVs, the EDs and the association links at
//! one step, and the number of EDs connected to each UAV over time with the quota line
//! (`association.quota`, Lambda_max).
//!
//! The mission comes from a bag (`/eds`, `/uavN/pose`, `/association`, `/metrics` under the
//! namespace it was recorded under, resolved through the topic table, `glo_ros::topics`; the
//! scenario from metadata.yaml's `custom_data` `glo.scenario`, which `glo record` writes) or from a
//! `glo episode --trace` file (its header and steps). Text uses DejaVu Sans, embedded (crate
//! `dejavu`), so no system font is needed.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use glo_model::episode::{TraceHeader, TraceStep};
use glo_model::Scenario;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;

use glo_ros::topics::{Topic, Topics};
use glo_ros::wire;

use crate::bag::Bag;
use crate::types::{from_cdr, MsgType, SuiteMessage};

/// One step of a mission as the plots need it.
#[derive(Debug, Clone, PartialEq)]
pub struct StepView {
    pub t: usize,
    /// Each UAV's horizontal position (where the step's association was computed).
    pub positions: Vec<[f64; 2]>,
    /// The UAV of each ED, -1 for none (empty when unknown).
    pub uav_of_ed: Vec<i32>,
    /// EDs connected to each UAV.
    pub connected: Vec<usize>,
    /// Whether the return guard flew each UAV this step (empty when unknown, as in a bag).
    pub returning: Vec<bool>,
}

/// A mission to plot.
#[derive(Debug, Clone)]
pub struct MissionView {
    pub scenario: Scenario,
    pub eds: Vec<[f64; 2]>,
    pub steps: Vec<StepView>,
    /// Where the UAVs ended (the positions after the last step), when known.
    pub final_positions: Option<Vec<[f64; 2]>>,
    /// What the mission was read from, for captions.
    pub source: String,
}

impl MissionView {
    /// The number of UAVs (of the first step).
    pub fn n_uavs(&self) -> usize {
        self.steps.first().map_or(0, |s| s.positions.len())
    }

    /// Reads a `glo episode --trace` file (episode `episode` of it).
    pub fn from_trace(path: &Path, episode: u64) -> Result<MissionView> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        MissionView::from_trace_str(&text, path, episode)
    }

    /// `from_trace` of a trace file's text (the fuzz targets' entry point, `fuzz/`); `path`
    /// names it in errors.
    pub fn from_trace_str(text: &str, path: &Path, episode: u64) -> Result<MissionView> {
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let (_, first) = lines
            .next()
            .with_context(|| format!("{} is empty (expected a glo trace)", path.display()))?;
        let header: TraceHeader = serde_json::from_str(first).with_context(|| {
            format!(
                "{} line 1 is no trace header {{\"eds\", \"cs\", \"scenario\"}}",
                path.display()
            )
        })?;
        header.scenario.validate().with_context(|| {
            format!(
                "{} line 1: the scenario of the trace header",
                path.display()
            )
        })?;
        let mut steps: Vec<StepView> = Vec::new();
        for (i, line) in lines {
            let s: TraceStep = serde_json::from_str(line)
                .with_context(|| format!("{} line {} is no trace step", path.display(), i + 1))?;
            if s.episode != episode {
                continue;
            }
            let n = steps.first().map_or(s.uav.len(), |f| f.positions.len());
            if s.uav.is_empty() || s.uav.len() != n {
                bail!(
                    "{} line {}: step {} has {} UAVs, but {}",
                    path.display(),
                    i + 1,
                    s.t,
                    s.uav.len(),
                    if s.uav.is_empty() {
                        "a mission has at least one".to_string()
                    } else {
                        format!("the episode's first step has {n}")
                    }
                );
            }
            let v = header.eds.len();
            let mut uav_of_ed = vec![-1; v];
            for (u, uav) in s.uav.iter().enumerate() {
                for &e in &uav.associated {
                    if e >= v {
                        bail!(
                            "{} line {}: UAV {u} is associated with ED {e}, but there are {v} EDs",
                            path.display(),
                            i + 1
                        );
                    }
                    uav_of_ed[e] = u as i32;
                }
            }
            steps.push(StepView {
                t: s.t,
                positions: s.uav.iter().map(|u| [u.x, u.y]).collect(),
                connected: s.uav.iter().map(|u| u.associated.len()).collect(),
                uav_of_ed,
                returning: s.uav.iter().map(|u| u.returning).collect(),
            });
        }
        if steps.is_empty() {
            bail!("{} has no step of episode {episode}", path.display());
        }
        Ok(MissionView {
            scenario: header.scenario,
            eds: header.eds,
            steps,
            final_positions: None,
            source: path.display().to_string(),
        })
    }

    /// Reads a recorded mission from a bag; `fallback` is the scenario when the bag carries
    /// none (a bag not written by `glo record`).
    pub fn from_bag(bag: &Bag, fallback: Option<Scenario>) -> Result<MissionView> {
        let origin = bag
            .dir
            .clone()
            .unwrap_or_else(|| bag.mcap.clone())
            .display()
            .to_string();
        let scenario = match bag.custom("glo.scenario") {
            Some(text) => {
                Scenario::from_toml_str(text, &format!("{origin}: custom_data glo.scenario"))?
            }
            None => match fallback {
                Some(s) => s,
                None => bail!(
                    "{origin} carries no scenario (custom_data glo.scenario); pass the scenario \
                     flags of the mission"
                ),
            },
        };
        // The names the suite had under the namespace the bag was recorded under.
        let ns = Topics::infer_namespace(
            bag.channels
                .values()
                .map(|c| (c.topic.as_str(), c.type_name.as_str())),
        )
        .with_context(|| format!("{origin}: which suite to plot"))?;
        let topics = Topics::new(ns.as_deref().unwrap_or("/"), scenario.time.steps)?;
        let eds_topic = topics.eds().ros();
        let eds: Vec<[f64; 2]> = match decode(bag, &origin, &topics.eds())?.into_iter().last() {
            Some(e) => e.positions.iter().map(|p| [p.x, p.y]).collect(),
            None => bail!("{origin} has no {eds_topic} message (the ED layout)"),
        };
        let dt = scenario.dt();
        // Every step index is bounded by the scenario's T (poses at 0..=T, the rest 0..T), so
        // a damaged or hostile stamp cannot size a buffer.
        let t_max = scenario.time.steps;
        // Poses by UAV, indexed by step (their stamps are t dt).
        let mut poses: Vec<Vec<Option<[f64; 2]>>> = Vec::new();
        for u in 0.. {
            let pose = topics.pose(u);
            let topic = pose.ros();
            if bag.channel(&topic).is_none() {
                break;
            }
            let mut by_step = Vec::new();
            for p in decode(bag, &origin, &pose)? {
                let Some(k) = wire::step_of(&p.header.stamp, dt) else {
                    bail!(
                        "{origin}: a pose of {topic} is stamped {:?}, no step's time",
                        p.header.stamp
                    );
                };
                let k = k as usize;
                if k > t_max {
                    bail!(
                        "{origin}: a pose of {topic} is stamped {:?}, step {k}, after the \
                         mission's last step {t_max} (time.steps)",
                        p.header.stamp
                    );
                }
                if by_step.len() <= k {
                    by_step.resize(k + 1, None);
                }
                by_step[k] = Some([p.pose.position.x, p.pose.position.y]);
            }
            poses.push(by_step);
        }
        if poses.is_empty() {
            bail!("{origin} has no {} topic", topics.pose(0).ros());
        }
        let n = poses.len();
        let step_in_range = |topic: &str, i: usize, step: u32| -> Result<usize> {
            let k = step as usize;
            if k >= t_max {
                bail!(
                    "{origin}: message {i} of {topic} is for step {step}, but the mission has \
                     steps 0..{t_max} (time.steps)"
                );
            }
            Ok(k)
        };
        let assoc_topic = topics.association().ros();
        let mut assoc: Vec<Option<Vec<i32>>> = Vec::new();
        for (i, a) in decode(bag, &origin, &topics.association())?
            .into_iter()
            .enumerate()
        {
            let k = step_in_range(&assoc_topic, i, a.step)?;
            if a.uav_of_ed.len() != eds.len() {
                bail!(
                    "{origin}: message {i} of {assoc_topic} (step {k}) assigns {} EDs, but \
                     {eds_topic} has {}",
                    a.uav_of_ed.len(),
                    eds.len()
                );
            }
            if let Some(bad) = a.uav_of_ed.iter().find(|&&u| u < -1 || u >= n as i32) {
                bail!(
                    "{origin}: message {i} of {assoc_topic} (step {k}) assigns an ED to UAV \
                     {bad}, but the bag has {n} UAVs (-1 for none)"
                );
            }
            if assoc.len() <= k {
                assoc.resize(k + 1, None);
            }
            assoc[k] = Some(a.uav_of_ed);
        }
        let metrics_topic = topics.metrics().ros();
        let poses_of = topics.pose(0).ros().replace("/uav0/", "/uavN/");
        let mut connected: Vec<Option<Vec<usize>>> = Vec::new();
        for (i, m) in decode(bag, &origin, &topics.metrics())?
            .into_iter()
            .enumerate()
        {
            let k = step_in_range(&metrics_topic, i, m.step)?;
            if m.associated.len() != n {
                bail!(
                    "{origin}: message {i} of {metrics_topic} (step {k}) counts the EDs of {} \
                     UAVs (associated), but the bag has {n} UAVs ({poses_of} topics)",
                    m.associated.len()
                );
            }
            if connected.len() <= k {
                connected.resize(k + 1, None);
            }
            connected[k] = Some(m.associated.iter().map(|&a| a as usize).collect());
        }
        let steps_flown = poses.iter().map(Vec::len).min().unwrap_or(0);
        let mut steps = Vec::new();
        for t in 0..steps_flown {
            let positions: Option<Vec<[f64; 2]>> = poses.iter().map(|p| p[t]).collect();
            let Some(positions) = positions else { continue };
            let uav_of_ed = assoc.get(t).cloned().flatten().unwrap_or_default();
            let conn = match connected.get(t).cloned().flatten() {
                Some(c) => c,
                None if !uav_of_ed.is_empty() => (0..n)
                    .map(|u| uav_of_ed.iter().filter(|&&a| a == u as i32).count())
                    .collect(),
                None => continue,
            };
            steps.push(StepView {
                t,
                positions,
                uav_of_ed,
                connected: conn,
                returning: Vec::new(),
            });
        }
        if steps.is_empty() {
            bail!("{origin} has no step with every UAV's pose and its association or metrics");
        }
        let last = steps.last().expect("non-empty").t;
        let final_positions = poses
            .iter()
            .map(|p| p.get(last + 1).copied().flatten())
            .collect::<Option<Vec<_>>>();
        Ok(MissionView {
            scenario,
            eds,
            steps,
            final_positions,
            source: origin,
        })
    }

    /// The step `t`, or the last one if the mission is shorter.
    pub fn at(&self, t: usize) -> &StepView {
        self.steps
            .iter()
            .find(|s| s.t == t)
            .unwrap_or_else(|| self.steps.last().expect("a mission has steps"))
    }
}

/// The messages of `topic` in `bag`, decoded as the table's type (none when the bag lacks the
/// topic); a channel of another type is refused.
fn decode<M: SuiteMessage>(bag: &Bag, origin: &str, topic: &Topic<M>) -> Result<Vec<M>> {
    let name = topic.ros();
    let Some(ch) = bag.channel(&name) else {
        return Ok(Vec::new());
    };
    if MsgType::from_ros_name(&ch.type_name) != Some(M::TYPE) {
        bail!(
            "{origin}: {name} has type {}, expected {}",
            ch.type_name,
            M::TYPE
        );
    }
    bag.messages_of(&name)
        .enumerate()
        .map(|(i, m)| {
            from_cdr::<M>(&m.data).with_context(|| format!("{origin}: message {i} of {name}"))
        })
        .collect()
}

/// The PNG files `plot` writes.
#[derive(Debug, Clone)]
pub struct Plots {
    pub trajectories: PathBuf,
    pub links_3d: PathBuf,
    pub connected: PathBuf,
}

const FONT: &str = "sans-serif";

fn register_font() -> Result<()> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *ONCE.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok()
            && plotters::style::register_font(FONT, FontStyle::Bold, dejavu::sans::bold()).is_ok()
    });
    if !ok {
        bail!("the embedded DejaVu Sans font could not be loaded");
    }
    Ok(())
}

fn uav_color(u: usize) -> RGBColor {
    const C: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(23, 190, 207),
    ];
    C[u % C.len()]
}

fn err<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> anyhow::Error + '_ {
    move |e| anyhow::anyhow!("drawing {}: {e}", path.display())
}

/// Writes the three plots of `m` into `out` (created if missing), the 3-D view at step `at_step`.
pub fn plot(m: &MissionView, out: &Path, at_step: usize) -> Result<Plots> {
    register_font()?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let plots = Plots {
        trajectories: out.join("trajectories.png"),
        links_3d: out.join("links_3d.png"),
        connected: out.join("connected_eds.png"),
    };
    {
        let root = BitMapBackend::new(&plots.trajectories, (900, 860)).into_drawing_area();
        trajectories(m, &root).map_err(err(&plots.trajectories))?;
        root.present().map_err(err(&plots.trajectories))?;
    }
    {
        let root = BitMapBackend::new(&plots.links_3d, (1000, 800)).into_drawing_area();
        links_3d(m, &root, at_step).map_err(err(&plots.links_3d))?;
        root.present().map_err(err(&plots.links_3d))?;
    }
    {
        let root = BitMapBackend::new(&plots.connected, (1000, 560)).into_drawing_area();
        connected(m, &root).map_err(err(&plots.connected))?;
        root.present().map_err(err(&plots.connected))?;
    }
    Ok(plots)
}

type DrawResult = std::result::Result<(), Box<dyn std::error::Error>>;

fn caption(m: &MissionView) -> String {
    format!(
        "U = {}, V = {}, seed {}",
        m.n_uavs(),
        m.eds.len(),
        m.scenario.seed
    )
}

fn trajectories(m: &MissionView, root: &DrawingArea<BitMapBackend, Shift>) -> DrawResult {
    root.fill(&WHITE)?;
    let (xm, ym) = (m.scenario.area.x_max_m, m.scenario.area.y_max_m);
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!("UAV trajectories over the EDs ({})", caption(m)),
            (FONT, 22),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..xm, 0f64..ym)?;
    chart
        .configure_mesh()
        .x_desc("x (m, east)")
        .y_desc("y (m, north)")
        .label_style((FONT, 15))
        .draw()?;
    chart
        .draw_series(
            m.eds
                .iter()
                .map(|p| Circle::new((p[0], p[1]), 3, BLACK.mix(0.55).filled())),
        )?
        .label(format!("EDs ({})", m.eds.len()))
        .legend(|(x, y)| Circle::new((x + 10, y), 3, BLACK.mix(0.55).filled()));
    for u in 0..m.n_uavs() {
        let c = uav_color(u);
        let mut path: Vec<(f64, f64)> = m
            .steps
            .iter()
            .map(|s| (s.positions[u][0], s.positions[u][1]))
            .collect();
        if let Some(f) = &m.final_positions {
            path.push((f[u][0], f[u][1]));
        }
        // Where it ended, and how far from the CS (issue 25: arrived or a few metres late).
        let cs = m.scenario.uav.cs;
        let end = path.last().copied().unwrap_or((cs[0], cs[1]));
        let d_cs = (end.0 - cs[0]).hypot(end.1 - cs[1]);
        let home = if d_cs <= m.scenario.uav.arrival_radius_m {
            "home"
        } else {
            "not home"
        };
        chart
            .draw_series(LineSeries::new(path.clone(), c.stroke_width(2)))?
            .label(format!("UAV {u}: ended {d_cs:.1} m from the CS ({home})"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        // The steps the return guard flew, drawn over the path in black.
        let guarded: Vec<usize> = (0..m.steps.len())
            .filter(|&k| m.steps[k].returning.get(u).copied().unwrap_or(false))
            .collect();
        if let (Some(&first), Some(&last)) = (guarded.first(), guarded.last()) {
            let seg: Vec<(f64, f64)> = path[first..(last + 2).min(path.len())].to_vec();
            chart
                .draw_series(LineSeries::new(seg, BLACK.stroke_width(4)))?
                .label(format!(
                    "UAV {u}: return guard ({} steps from step {first})",
                    guarded.len()
                ))
                .legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(4))
                });
        }
        if let (Some(first), Some(last)) = (path.first(), path.last()) {
            chart.draw_series([
                TriangleMarker::new(*first, 9, c.filled()),
                TriangleMarker::new(*last, 9, c.stroke_width(2)),
            ])?;
        }
    }
    let cs = m.scenario.uav.cs;
    chart
        .draw_series([Cross::new((cs[0], cs[1]), 10, RED.stroke_width(3))])?
        .label("CS")
        .legend(|(x, y)| Cross::new((x + 10, y), 6, RED.stroke_width(3)));
    chart
        .configure_series_labels()
        .label_font((FONT, 15))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()?;
    Ok(())
}

fn links_3d(
    m: &MissionView,
    root: &DrawingArea<BitMapBackend, Shift>,
    at_step: usize,
) -> DrawResult {
    root.fill(&WHITE)?;
    let s = m.at(at_step);
    let (xm, ym) = (m.scenario.area.x_max_m, m.scenario.area.y_max_m);
    let h = m.scenario.uav.altitude_m;
    let dt = m.scenario.dt();
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!(
                "Association links at step {} (t = {:.1} s; {})",
                s.t,
                s.t as f64 * dt,
                caption(m)
            ),
            (FONT, 22),
        )
        .margin(20)
        .build_cartesian_3d(0f64..xm, 0f64..(h * 1.2), 0f64..ym)?;
    chart.with_projection(|mut p| {
        p.yaw = 0.6;
        p.pitch = 0.35;
        p.scale = 0.85;
        p.into_matrix()
    });
    chart
        .configure_axes()
        .label_style((FONT, 13))
        .light_grid_style(BLACK.mix(0.12))
        .max_light_lines(3)
        .draw()?;
    // Links first, so the markers sit on top.
    for (e, p) in m.eds.iter().enumerate() {
        if let Some(&u) = s.uav_of_ed.get(e) {
            if u >= 0 && (u as usize) < s.positions.len() {
                let q = s.positions[u as usize];
                chart.draw_series(LineSeries::new(
                    [(p[0], 0.0, p[1]), (q[0], h, q[1])],
                    uav_color(u as usize).mix(0.55).stroke_width(1),
                ))?;
            }
        }
    }
    chart
        .draw_series(m.eds.iter().enumerate().map(|(e, p)| {
            let c = match s.uav_of_ed.get(e) {
                Some(&u) if u >= 0 => uav_color(u as usize).filled(),
                _ => BLACK.mix(0.4).filled(),
            };
            Circle::new((p[0], 0.0, p[1]), 3, c)
        }))?
        .label("EDs (coloured by their UAV; grey: none)")
        .legend(|(x, y)| Circle::new((x + 10, y), 3, BLACK.mix(0.4).filled()));
    for u in 0..s.positions.len() {
        let c = uav_color(u);
        let path: Vec<(f64, f64, f64)> = m
            .steps
            .iter()
            .take_while(|k| k.t <= s.t)
            .map(|k| (k.positions[u][0], h, k.positions[u][1]))
            .collect();
        chart.draw_series(LineSeries::new(path, c.mix(0.5).stroke_width(1)))?;
        let q = s.positions[u];
        chart
            .draw_series([Circle::new((q[0], h, q[1]), 7, c.filled())])?
            .label(format!(
                "UAV {u}: {} EDs",
                s.connected.get(u).copied().unwrap_or(0)
            ))
            .legend(move |(x, y)| Circle::new((x + 10, y), 6, c.filled()));
    }
    root.draw(&Text::new(
        format!("axes in m: east (front left), north (front right), altitude (up; UAVs at {h} m)"),
        (20, 775),
        (FONT, 15),
    ))?;
    let cs = m.scenario.uav.cs;
    chart
        .draw_series([Cross::new((cs[0], 0.0, cs[1]), 9, RED.stroke_width(3))])?
        .label("CS")
        .legend(|(x, y)| Cross::new((x + 10, y), 6, RED.stroke_width(3)));
    chart
        .configure_series_labels()
        .label_font((FONT, 15))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()?;
    Ok(())
}

fn connected(m: &MissionView, root: &DrawingArea<BitMapBackend, Shift>) -> DrawResult {
    root.fill(&WHITE)?;
    let dt = m.scenario.dt();
    let quota = m.scenario.association.quota as f64;
    let t_end = m.steps.last().map_or(1.0, |s| (s.t + 1) as f64 * dt);
    let y_max = m
        .steps
        .iter()
        .flat_map(|s| s.connected.iter().copied())
        .max()
        .unwrap_or(0)
        .max(m.scenario.association.quota) as f64
        * 1.15
        + 1.0;
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!("EDs connected to each UAV ({})", caption(m)),
            (FONT, 22),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(0f64..t_end, 0f64..y_max)?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc("connected EDs")
        .label_style((FONT, 15))
        .draw()?;
    for u in 0..m.n_uavs() {
        let c = uav_color(u);
        chart
            .draw_series(LineSeries::new(
                m.steps
                    .iter()
                    .map(|s| (s.t as f64 * dt, s.connected[u] as f64)),
                c.stroke_width(2),
            ))?
            .label(format!("UAV {u}"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .draw_series(DashedLineSeries::new(
            [(0.0, quota), (t_end, quota)],
            8,
            5,
            RED.stroke_width(2),
        ))?
        .label(format!(
            "quota Lambda_max = {}",
            m.scenario.association.quota
        ))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(2)));
    chart
        .configure_series_labels()
        .label_font((FONT, 15))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    use crate::bag::{BagWriter, WriteOptions};
    use crate::metadata::OfferedQos;
    use crate::types::to_cdr;
    use glo_msgs::geometry_msgs::{Point, PoseStamped};
    use glo_msgs::glo_msgs::{Association, EdPositions, StepMetrics};
    use glo_ros::topics::AnyTopic;

    /// What a small mission bag (2 UAVs, 4 EDs, 10 steps) holds before it is written.
    struct Msgs {
        poses: [Vec<PoseStamped>; 2],
        assoc: Vec<Association>,
        metrics: Vec<StepMetrics>,
    }

    /// Writes the small mission's bag into `dir`, after `damage` has changed its messages.
    fn mission_bag(dir: &Path, damage: impl FnOnce(&mut Msgs)) -> Bag {
        mission_bag_in(dir, &["/"], damage)
    }

    /// The small mission's bag with its topics under each of `namespaces` (as `glo record
    /// --namespace NS` names them), after `damage` has changed its messages.
    fn mission_bag_in(dir: &Path, namespaces: &[&str], damage: impl FnOnce(&mut Msgs)) -> Bag {
        let sc = Scenario::default()
            .with_overrides(&["time.steps=10", "time.t_total_s=5", "ed.count=4"])
            .unwrap();
        let (dt, t_n) = (sc.dt(), sc.time.steps);
        let mut m = Msgs {
            poses: [0.0, 50.0].map(|y| {
                (0..=t_n)
                    .map(|t| {
                        let mut p = PoseStamped {
                            header: wire::header(t, dt, wire::MAP_FRAME),
                            ..Default::default()
                        };
                        p.pose.position.x = 10.0 * t as f64;
                        p.pose.position.y = y;
                        p
                    })
                    .collect()
            }),
            assoc: (0..t_n)
                .map(|t| Association {
                    step: t as u32,
                    uav_of_ed: vec![0, 1, -1, 0],
                    load: vec![2, 1],
                    ..Default::default()
                })
                .collect(),
            metrics: (0..t_n)
                .map(|t| StepMetrics {
                    step: t as u32,
                    associated: vec![2, 1],
                    ..Default::default()
                })
                .collect(),
        };
        damage(&mut m);
        let opts = WriteOptions {
            custom_data: [("glo.scenario".to_string(), sc.to_toml_string())].into(),
            ..WriteOptions::default()
        };
        let mut w = BagWriter::create(dir, opts).unwrap();
        let mut ns = 1_000_000_000;
        let mut put = |w: &mut BagWriter, topic: usize, data: Vec<u8>| {
            ns += 1000;
            w.write(topic, 0, ns, ns, &data).unwrap();
        };
        let add = |w: &mut BagWriter, t: AnyTopic| {
            w.add_topic(
                &t.name.ros(),
                &t.ty.ros_name(),
                &[OfferedQos::from_profile(&t.qos)],
            )
            .unwrap()
        };
        let e = EdPositions {
            positions: (0..4)
                .map(|i| Point {
                    x: 100.0 * f64::from(i),
                    y: 10.0,
                    z: 0.0,
                })
                .collect(),
            ..Default::default()
        };
        for suite in namespaces {
            let topics = Topics::new(suite, t_n).unwrap();
            let eds = add(&mut w, topics.eds().erased());
            put(&mut w, eds, to_cdr(&e).unwrap());
            for (u, poses) in m.poses.iter().enumerate() {
                let i = add(&mut w, topics.pose(u).erased());
                for p in poses {
                    put(&mut w, i, to_cdr(p).unwrap());
                }
            }
            let a = add(&mut w, topics.association().erased());
            for x in &m.assoc {
                put(&mut w, a, to_cdr(x).unwrap());
            }
            let k = add(&mut w, topics.metrics().erased());
            for x in &m.metrics {
                put(&mut w, k, to_cdr(x).unwrap());
            }
        }
        w.finish().unwrap();
        Bag::open(dir).unwrap()
    }

    /// The error of reading (and, were it read, plotting) a damaged mission bag.
    fn refused(tmp: &Path, name: &str, damage: impl FnOnce(&mut Msgs)) -> String {
        refused_in(tmp, name, &["/"], damage)
    }

    /// `refused` for a bag with its topics under `namespaces`.
    fn refused_in(
        tmp: &Path,
        name: &str,
        namespaces: &[&str],
        damage: impl FnOnce(&mut Msgs),
    ) -> String {
        let bag = mission_bag_in(&tmp.join(name), namespaces, damage);
        match MissionView::from_bag(&bag, None) {
            Err(e) => format!("{e:#}"),
            Ok(m) => {
                let p = plot(&m, &tmp.join(format!("{name}_out")), 0);
                panic!("{name}: read, and plotted: {:?}", p.map(|_| ()));
            }
        }
    }

    #[test]
    fn hostile_bags_are_refused_with_the_message_named() {
        let tmp = tempfile::tempdir().unwrap();
        let tmp = tmp.path();
        // The undamaged bag reads and plots.
        let m = MissionView::from_bag(&mission_bag(&tmp.join("good"), |_| {}), None).unwrap();
        assert_eq!((m.steps.len(), m.n_uavs(), m.eds.len()), (10, 2, 4));
        plot(&m, &tmp.join("good_out"), 3).unwrap();
        // A pose stamped 2e9 s (step 4e9: a 96 GB buffer, were it sized by the stamp).
        let e = refused(tmp, "late_pose", |m| {
            m.poses[1][4].header.stamp.sec = 2_000_000_000;
        });
        assert!(e.contains("/uav1/pose") && e.contains("time.steps"), "{e}");
        let e = refused(tmp, "late_assoc", |m| m.assoc[2].step = u32::MAX - 1);
        assert!(
            e.contains("message 2 of /association") && e.contains("4294967294"),
            "{e}"
        );
        let e = refused(tmp, "late_metrics", |m| m.metrics[5].step = u32::MAX);
        assert!(e.contains("message 5 of /metrics"), "{e}");
        let e = refused(tmp, "no_counts", |m| m.metrics[3].associated.clear());
        assert!(
            e.contains("message 3 of /metrics") && e.contains("0 UAVs"),
            "{e}"
        );
        let e = refused(tmp, "short_assoc", |m| {
            m.assoc[1].uav_of_ed.pop().map(|_| ()).unwrap()
        });
        assert!(
            e.contains("message 1 of /association") && e.contains("3 EDs"),
            "{e}"
        );
        let e = refused(tmp, "bad_uav", |m| m.assoc[0].uav_of_ed[2] = 7);
        assert!(e.contains("UAV 7"), "{e}");
    }

    #[test]
    fn a_bag_recorded_under_a_namespace_plots() {
        let tmp = tempfile::tempdir().unwrap();
        let tmp = tmp.path();
        let root = MissionView::from_bag(&mission_bag(&tmp.join("root"), |_| {}), None).unwrap();
        for (name, ns) in [("fleet", "/fleet"), ("deep", "/glo/a")] {
            let bag = mission_bag_in(&tmp.join(name), &[ns], |_| {});
            // Only the namespaced names are in the bag.
            assert!(bag.channel("/eds").is_none() && bag.channel("/uav0/pose").is_none());
            assert!(bag.channel(&format!("{ns}/uav1/pose")).is_some());
            let m = MissionView::from_bag(&bag, None).unwrap();
            assert_eq!((m.steps.len(), m.n_uavs(), m.eds.len()), (10, 2, 4));
            assert_eq!(m.steps, root.steps);
            assert_eq!(m.eds, root.eds);
            assert_eq!(m.final_positions, root.final_positions);
            let p = plot(&m, &tmp.join(format!("{name}_out")), 3).unwrap();
            for f in [p.trajectories, p.links_3d, p.connected] {
                let b = std::fs::read(&f).unwrap();
                assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{}", f.display());
            }
            // Its errors name the namespaced topics.
            let e = refused_in(tmp, &format!("{name}_late_assoc"), &[ns], |m| {
                m.assoc[2].step = u32::MAX - 1
            });
            assert!(e.contains(&format!("message 2 of {ns}/association")), "{e}");
        }
        // Two suites in one bag: which to plot is not guessed.
        let bag = mission_bag_in(&tmp.join("two"), &["/a", "/b"], |_| {});
        let e = format!("{:#}", MissionView::from_bag(&bag, None).unwrap_err());
        assert!(e.contains("several namespaces: /a, /b"), "{e}");
    }

    #[test]
    fn a_trace_whose_steps_differ_in_uav_count_is_refused() {
        let sc = Scenario::default()
            .with_overrides(&["time.steps=6", "time.t_total_s=3"])
            .unwrap();
        let model = Arc::new(glo_model::Model::new(sc).unwrap());
        let mut env = glo_model::Env::new(Arc::clone(&model), 0);
        let mut agents =
            glo_model::policy::builtin_agents(glo_model::BuiltinPolicy::Heuristic, &model, 0);
        let mut lines = vec![serde_json::to_value(TraceHeader::of(&env)).unwrap()];
        glo_model::episode::run_episode(&mut env, &mut agents, 0, |e| {
            lines.push(serde_json::to_value(TraceStep::of(e)).unwrap());
        })
        .unwrap();
        let tmp = tempfile::tempdir().unwrap();
        let write = |name: &str, lines: &[serde_json::Value]| {
            let p = tmp.path().join(name);
            let text: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
            std::fs::write(&p, text.join("\n")).unwrap();
            p
        };
        let mut fewer = lines.clone();
        fewer[4]["uav"].as_array_mut().unwrap().pop();
        let e = format!(
            "{:#}",
            MissionView::from_trace(&write("fewer.jsonl", &fewer), 0).unwrap_err()
        );
        assert!(
            e.contains("fewer.jsonl line 5") && e.contains("1 UAVs") && e.contains("has 2"),
            "{e}"
        );
        let mut more = lines.clone();
        let extra = more[2]["uav"][0].clone();
        more[2]["uav"].as_array_mut().unwrap().push(extra);
        let e = format!(
            "{:#}",
            MissionView::from_trace(&write("more.jsonl", &more), 0).unwrap_err()
        );
        assert!(
            e.contains("more.jsonl line 3") && e.contains("3 UAVs"),
            "{e}"
        );
        let mut none = lines.clone();
        none[1]["uav"] = serde_json::json!([]);
        let e = format!(
            "{:#}",
            MissionView::from_trace(&write("none.jsonl", &none), 0).unwrap_err()
        );
        assert!(
            e.contains("none.jsonl line 2") && e.contains("0 UAVs"),
            "{e}"
        );
        let mut bad = lines.clone();
        bad[0]["scenario"]["area"]["x_max_m"] = serde_json::json!(-5.0);
        let e = format!(
            "{:#}",
            MissionView::from_trace(&write("bad.jsonl", &bad), 0).unwrap_err()
        );
        assert!(
            e.contains("bad.jsonl line 1") && e.contains("area.x_max_m"),
            "{e}"
        );
        // The undamaged trace still reads.
        assert_eq!(
            MissionView::from_trace(&write("ok.jsonl", &lines), 0)
                .unwrap()
                .steps
                .len(),
            6
        );
    }

    #[test]
    fn a_trace_plots_to_three_pngs() {
        let sc = Scenario::default()
            .with_overrides(&["time.steps=20", "time.t_total_s=10"])
            .unwrap();
        let model = Arc::new(glo_model::Model::new(sc).unwrap());
        let mut env = glo_model::Env::new(Arc::clone(&model), 0);
        let mut agents =
            glo_model::policy::builtin_agents(glo_model::BuiltinPolicy::Heuristic, &model, 0);
        let tmp = tempfile::tempdir().unwrap();
        let trace = tmp.path().join("t.jsonl");
        let mut text = serde_json::to_string(&TraceHeader::of(&env)).unwrap() + "\n";
        // The model's own association at step 5 and its decoded-link counts, read from the env
        // (not from the trace the view is built from).
        let mut at5: Option<(Vec<i32>, Vec<u32>, Vec<u32>)> = None;
        glo_model::episode::run_episode(&mut env, &mut agents, 0, |e| {
            if e.last().t == 5 {
                let l = &e.last().links;
                at5 = Some((
                    e.association_used().to_vec(),
                    l.associated.clone(),
                    l.decoded.clone(),
                ));
            }
            text += &(serde_json::to_string(&TraceStep::of(e)).unwrap() + "\n");
        })
        .unwrap();
        let (model_assoc, model_associated, model_decoded) = at5.unwrap();
        std::fs::write(&trace, text).unwrap();
        let m = MissionView::from_trace(&trace, 0).unwrap();
        assert_eq!((m.steps.len(), m.n_uavs(), m.eds.len()), (20, 2, 50));
        let s = m.at(5);
        assert_eq!(s.t, 5);
        // The view's per-ED association is the model's, and each UAV's connected count is the
        // model's own count of its associated EDs, all of them decoded here (reading 16:
        // decoding practically never fails at the default link budget).
        assert_eq!(s.uav_of_ed, model_assoc);
        for u in 0..2 {
            assert_eq!(s.connected[u] as u32, model_associated[u]);
            assert_eq!(s.connected[u] as u32, model_decoded[u]);
        }
        assert!(s.connected.iter().sum::<usize>() > 0);
        let p = plot(&m, &tmp.path().join("out"), 5).unwrap();
        for f in [p.trajectories, p.links_3d, p.connected] {
            let b = std::fs::read(&f).unwrap();
            assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{}", f.display());
        }
        assert!(MissionView::from_trace(&trace, 3).is_err());
    }
}
