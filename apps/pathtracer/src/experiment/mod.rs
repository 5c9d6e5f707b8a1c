//! `kairos experiment FILE --out DIR`: a sweep of renders, one parameter against every
//! scheduler named, written as `DIR/results.json` (schema in the README) and a chart
//! (`DIR/chart.svg`, `DIR/chart.png`). An experiment file (`specs/experiments/*.toml`):
//!
//! ```toml
//! name = "horizon"
//! title = "Throughput against the planning horizon k"
//! scene = "default"                      # or a scene file or block store, relative to the file
//! cluster = "../clusters/hpg17-fig7.toml"  # relative to the file
//! clock = "virtual"
//! resolution = [128, 128]
//! spp = 8
//! blocks = 8
//! schedulers = ["gmb"]
//! horizon = 2.0                          # k in seconds, where the sweep is not over it
//! repeats = 1
//! sweep = { param = "horizon", values = [0.05, 0.2, 2] }   # horizon | predict_depth | clients | spp
//! # or: sweep = { param = "nodes", node_sets = [["A1"], ["A1", "A2"]] }  (charted by set size)
//! chart = { y = "rays_per_s", log_x = true }
//! ```

pub mod chart;

use crate::block::SceneBlock;
use crate::render::{RenderSettings, Request, SceneView, render_requests};
use kairos_runtime::{ClockKind, ClusterSpec, Registry, RunOptions, Seconds};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The results schema version; fields are added, never renamed.
pub const SCHEMA: u32 = 1;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentSpec {
    pub name: String,
    pub title: String,
    #[serde(default = "default_scene")]
    pub scene: String,
    pub cluster: String,
    #[serde(default = "default_clock")]
    pub clock: String,
    pub resolution: [u32; 2],
    pub spp: u32,
    #[serde(default = "default_blocks")]
    pub blocks: usize,
    #[serde(default = "default_depth")]
    pub max_depth: i32,
    pub schedulers: Vec<String>,
    /// The planning horizon k in seconds where the sweep is not over it.
    #[serde(default = "two_seconds")]
    pub horizon: f64,
    #[serde(default = "one")]
    pub repeats: u32,
    pub sweep: Sweep,
    pub chart: ChartSpec,
}

fn default_scene() -> String {
    "default".into()
}
fn default_clock() -> String {
    "virtual".into()
}
fn default_blocks() -> usize {
    8
}
fn default_depth() -> i32 {
    5
}
fn one() -> u32 {
    1
}
fn two_seconds() -> f64 {
    2.0
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sweep {
    pub param: String,
    #[serde(default)]
    pub values: Vec<f64>,
    /// For `param = "nodes"`: the node sets to run on, each a subset of the cluster's nodes
    /// (the value charted is the set's size).
    #[serde(default)]
    pub node_sets: Vec<Vec<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChartSpec {
    pub y: String,
    #[serde(default)]
    pub log_x: bool,
}

/// One render of the sweep.
#[derive(Debug, Clone, Serialize)]
pub struct RunResult {
    pub scheduler: String,
    pub param: String,
    pub value: f64,
    pub repeat: u32,
    /// The cluster the run used (a subset's name lists its nodes).
    pub cluster: String,
    pub makespan_s: f64,
    pub rays: u64,
    pub rays_per_s: f64,
    pub samples_requested: u64,
    pub samples_accumulated: u64,
    /// Requested minus accumulated: zero in every correct run.
    pub samples_lost: u64,
    pub jobs_run: u64,
    pub transfers: u64,
    pub bytes_moved: u64,
    /// Mean utilisation of the shared links (the NICs of the LAN; 0 on a cluster without).
    pub lan_utilization: f64,
    pub scheduler_s: f64,
    pub prediction_accuracy: f64,
    pub wall_s: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Results {
    pub schema: u32,
    pub experiment: String,
    pub title: String,
    /// What was rendered and at what scale: the scene, its triangles, blocks and their bytes.
    pub scene: String,
    pub scene_triangles: u64,
    pub blocks: usize,
    pub block_bytes: u64,
    pub cluster: String,
    pub clock: String,
    pub resolution: [u32; 2],
    pub spp: u32,
    pub runs: Vec<RunResult>,
}

fn err(path: &Path, e: impl std::fmt::Display) -> String {
    format!("{}: {e}", path.display())
}

/// Reads an experiment file; errors name the file and the place.
pub fn load(path: &Path) -> Result<ExperimentSpec, String> {
    let text = std::fs::read_to_string(path).map_err(|e| err(path, format!("cannot read: {e}")))?;
    let spec: ExperimentSpec = toml::from_str(&text).map_err(|e| {
        let place = e.span().map_or_else(|| "file".to_string(), |s| crate::input_error::line_col(&text, s.start));
        format!("{}: {place}: {}\n  help: see specs/experiments/horizon.toml", path.display(), e.message().trim())
    })?;
    if !matches!(spec.sweep.param.as_str(), "horizon" | "predict_depth" | "clients" | "spp" | "nodes") {
        return Err(err(path, format!("sweep param `{}` is not one of horizon, predict_depth, clients, spp, nodes", spec.sweep.param)));
    }
    if spec.sweep.param == "nodes" && (spec.sweep.node_sets.is_empty() || !spec.sweep.values.is_empty()) {
        return Err(err(path, "a sweep over nodes gives `node_sets` (lists of node names) and no `values`"));
    }
    if spec.sweep.param != "nodes" && !spec.sweep.node_sets.is_empty() {
        return Err(err(path, "`node_sets` belongs to a sweep over nodes"));
    }
    if !(spec.horizon > 0.0 && spec.horizon.is_finite()) {
        return Err(err(path, format!("horizon {} is not a positive number of seconds", spec.horizon)));
    }
    if (spec.sweep.values.is_empty() && spec.sweep.node_sets.is_empty()) || spec.schedulers.is_empty() {
        return Err(err(path, "an experiment needs at least one scheduler and one sweep value"));
    }
    Ok(spec)
}

/// Runs every (scheduler, value, repeat) of the experiment in `path`, writing results and
/// charts to `out`. `progress` hears of each run.
pub fn run(path: &Path, out: &Path, registry: &Registry, progress: &dyn Fn(&RunResult)) -> Result<Results, String> {
    let spec = load(path)?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let resolve = |p: &str| -> PathBuf { dir.join(p) };
    let cluster = ClusterSpec::load(&resolve(&spec.cluster), registry).map_err(|e| e.to_string())?;
    let clock: ClockKind = spec.clock.parse()?;
    for s in &spec.schedulers {
        if registry.scheduler(s, &Default::default()).is_none() {
            return Err(err(path, format!("unknown scheduler `{s}`; `kairos render --scheduler help` lists them")));
        }
    }
    let scene = match spec.scene.as_str() {
        "default" => crate::scene::default_scene(spec.resolution[0], spec.resolution[1]).map_err(|e| e.to_string())?,
        p => crate::scene::load(&resolve(p), &[]).map_err(|e| e.to_string())?,
    };
    let camera = scene.camera.resized(spec.resolution[0], spec.resolution[1]).map_err(|e| e.to_string())?;
    let parts = crate::partition::partition(&scene.mesh, spec.blocks.max(1));
    let template: Vec<SceneBlock> = parts.iter().enumerate().map(|(i, p)| SceneBlock::build(&scene, i, p)).collect();
    let block_bytes = template.iter().map(|b| b.bytes()).sum();
    let mut results = Results {
        schema: SCHEMA,
        experiment: spec.name.clone(),
        title: spec.title.clone(),
        scene: spec.scene.clone(),
        scene_triangles: scene.mesh.triangles.len() as u64,
        blocks: template.len(),
        block_bytes,
        cluster: cluster.name.clone(),
        clock: spec.clock.clone(),
        resolution: spec.resolution,
        spp: spec.spp,
        runs: Vec::new(),
    };
    // The sweep's points: a value, and for a sweep over nodes the cluster cut to a set.
    let points: Vec<(f64, Option<ClusterSpec>)> = if spec.sweep.param == "nodes" {
        spec.sweep
            .node_sets
            .iter()
            .map(|set| cluster.subset(set).map(|c| (set.len() as f64, Some(c))).map_err(|e| err(path, e)))
            .collect::<Result<_, _>>()?
    } else {
        spec.sweep.values.iter().map(|&v| (v, None)).collect()
    };
    for sched in &spec.schedulers {
        for (value, subset) in &points {
            let (value, cluster) = (*value, subset.as_ref().unwrap_or(&cluster));
            for repeat in 0..spec.repeats {
                let mut opts = RunOptions { clock, scheduler: sched.clone(), ..RunOptions::default() };
                opts.sched.horizon = Seconds(spec.horizon);
                let (mut spp, mut clients) = (spec.spp, 1u32);
                match spec.sweep.param.as_str() {
                    "horizon" => opts.sched.horizon = Seconds(value),
                    "predict_depth" => opts.predict_depth = value as usize,
                    "clients" => clients = (value as u32).max(1),
                    "spp" => spp = (value as u32).max(1),
                    _ => {}
                }
                let requests = (0..clients)
                    .map(|k| {
                        Ok(Request {
                            camera: if k == 0 { camera.clone() } else { camera.orbited(5.0 * k as f32)? },
                            spp,
                            seed: repeat as u64 * 1000 + k as u64,
                        })
                    })
                    .collect::<Result<Vec<_>, crate::camera::CameraError>>()
                    .map_err(|e| e.to_string())?;
                let blocks = template.clone();
                let view = SceneView { materials: scene.materials.clone(), lights: scene.lights.clone(), camera: camera.clone() };
                let settings = RenderSettings { spp, max_depth: spec.max_depth, blocks: spec.blocks, ..RenderSettings::default() };
                let t = std::time::Instant::now();
                let r = render_requests(view, blocks, requests, settings, cluster, registry, &opts)
                    .map_err(|e| format!("{sched} at {} = {value}: {e}", spec.sweep.param))?;
                let app = |k: &str| r.report.app.get(k).and_then(|v| v.as_u64()).unwrap_or(0);
                let (req, acc) = (app("samples_requested"), app("samples_accumulated"));
                let run = RunResult {
                    scheduler: sched.clone(),
                    param: spec.sweep.param.clone(),
                    value,
                    repeat,
                    cluster: cluster.name.clone(),
                    makespan_s: r.report.makespan_s,
                    rays: app("rays"),
                    rays_per_s: r.report.app.get("rays_per_s").and_then(|v| v.as_f64()).unwrap_or(0.0),
                    samples_requested: req,
                    samples_accumulated: acc,
                    samples_lost: req.saturating_sub(acc),
                    jobs_run: r.report.jobs_run,
                    transfers: r.report.transfers,
                    bytes_moved: r.report.bytes_moved,
                    lan_utilization: if r.report.links.is_empty() {
                        0.0
                    } else {
                        r.report.links.iter().map(|l| l.utilization).sum::<f64>() / r.report.links.len() as f64
                    },
                    scheduler_s: r.report.scheduler_s,
                    prediction_accuracy: r.report.prediction.accuracy,
                    wall_s: t.elapsed().as_secs_f64(),
                };
                progress(&run);
                results.runs.push(run);
            }
        }
    }
    write(&spec, &results, out)?;
    Ok(results)
}

fn field(r: &RunResult, name: &str) -> Option<f64> {
    let v = serde_json::to_value(r).ok()?;
    v.get(name)?.as_f64()
}

fn write(spec: &ExperimentSpec, results: &Results, out: &Path) -> Result<(), String> {
    std::fs::create_dir_all(out).map_err(|e| err(out, e))?;
    let json = serde_json::to_string_pretty(results).expect("results serialise");
    std::fs::write(out.join("results.json"), json).map_err(|e| err(&out.join("results.json"), e))?;
    let mut series = Vec::new();
    for sched in &spec.schedulers {
        let mut points: Vec<(f64, f64)> = Vec::new();
        let mut xs: Vec<f64> = results.runs.iter().map(|r| r.value).collect();
        xs.sort_by(f64::total_cmp);
        xs.dedup();
        for v in xs {
            let ys: Vec<f64> =
                results.runs.iter().filter(|r| &r.scheduler == sched && r.value == v).filter_map(|r| field(r, &spec.chart.y)).collect();
            if !ys.is_empty() {
                points.push((v, ys.iter().sum::<f64>() / ys.len() as f64));
            }
        }
        series.push(chart::Series { name: sched.clone(), points });
    }
    let c =
        chart::Chart { title: spec.title.clone(), x_label: spec.sweep.param.clone(), y_label: spec.chart.y.clone(), log_x: spec.chart.log_x, series };
    let svg = c.svg()?;
    std::fs::write(out.join("chart.svg"), &svg).map_err(|e| err(&out.join("chart.svg"), e))?;
    std::fs::write(out.join("chart.png"), chart::png(&svg)?).map_err(|e| err(&out.join("chart.png"), e))?;
    Ok(())
}
