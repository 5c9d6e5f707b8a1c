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
//! ray_weight = 100                       # each traced ray stands for this many (virtual clock)
//! block_scale = 1.0                      # blocks declare this many times their bytes
//! stand_in = ["wgpu"]                    # simulated devices running the host kernels
//! clients = 1                            # image requests per run
//! peak_clients = [1, 2, 4]               # or: raise clients until throughput stops rising
//!                                        #   (under 5% above the best, twice in a row)
//! series_bin = 1.0                       # record throughput over time in bins of this many s
//! master = "D"                           # the node whose disk holds the scene (fig9)
//! window_s = 10                          # slave-to-slave share over transfers begun this early
//! reference_spp = 256                    # relMSE against a render at this many spp
//! stream = 20                            # closed-loop clients for 20 s; then throughput is
//! warmup = 5                             #   measured after the warm-up (steady state)
//! sweep = { param = "horizon", values = [0.05, 0.2, 2] }   # horizon | predict_depth | clients | spp
//! # or: sweep = { param = "mem_budget", values = [1.0, 0.5, 0.25, 0.1] }: the host memory
//! #     capped at each share of the scene's bytes (the cluster keeps the scene on its
//! #     disk), after an in-core run with the scene loaded into RAM first (`vs_in_core`)
//! # or: sweep = { param = "nodes", node_sets = [["A1"], ["A1", "A2"]] }  (charted by set size)
//! # or: sweep = { param = "condition" } with [[conditions]] (conditions.rs; charted by index)
//! chart = { y = "rays_per_s", log_x = true }   # also x = "makespan_s" (a run field), log_y, series = true
//! ```

pub mod chart;
pub mod conditions;
pub mod efficiency;
pub mod measure;

use crate::block::SceneBlock;
use crate::render::{Blocks, RenderSettings, Rendered, Request, SceneView, render_requests};
use conditions::Condition;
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
    #[serde(default = "one_u64")]
    pub ray_weight: u64,
    #[serde(default = "one_f64")]
    pub block_scale: f64,
    #[serde(default)]
    pub stand_in: Vec<String>,
    #[serde(default = "one")]
    pub clients: u32,
    #[serde(default)]
    pub peak_clients: Vec<u32>,
    pub series_bin: Option<f64>,
    pub master: Option<String>,
    /// The early window over which the slave-to-slave share is measured (the paper: 10 s).
    #[serde(default = "ten_seconds")]
    pub window_s: f64,
    pub reference_spp: Option<u32>,
    /// Streaming clients for this many seconds of the run's clock (`kairos render --stream`);
    /// throughput is then measured after `warmup` (`steady_rays_per_s`), and the peak
    /// search and charts use it.
    pub stream: Option<f64>,
    #[serde(default)]
    pub warmup: f64,
    /// Planning's wall time is charged to the virtual clock times this (default 1).
    #[serde(default = "one_f64")]
    pub sched_time_scale: f64,
    pub sweep: Sweep,
    #[serde(default)]
    pub conditions: Vec<Condition>,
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
fn one_u64() -> u64 {
    1
}
fn one_f64() -> f64 {
    1.0
}
fn ten_seconds() -> f64 {
    10.0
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
    /// A run field for the x axis instead of the sweep's value (e.g. `makespan_s`).
    pub x: Option<String>,
    #[serde(default)]
    pub log_x: bool,
    #[serde(default)]
    pub log_y: bool,
    /// Chart each scheduler's throughput over time (needs `series_bin`) instead.
    #[serde(default)]
    pub series: bool,
}

/// One render of the sweep.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct RunResult {
    pub scheduler: String,
    pub param: String,
    pub value: f64,
    pub repeat: u32,
    /// The cluster the run used (a subset's name lists its nodes).
    pub cluster: String,
    /// The stability condition's name (empty outside that sweep).
    pub condition: String,
    pub clients: u32,
    /// Whether this run is its point's peak (the best of the client counts tried; every run
    /// is its own peak without `peak_clients`).
    pub peak: bool,
    /// Whether the run finished; `error` says why not.
    pub finished: bool,
    pub error: Option<String>,
    pub makespan_s: f64,
    pub rays: u64,
    pub rays_per_s: f64,
    /// `rays_per_s` times the ray weight: rays of the modelled workload per second (with
    /// `stream`, over the window after the warm-up).
    pub weighted_rays_per_s: f64,
    /// With `stream`: traced rays per second after the warm-up, and frames composed.
    pub steady_rays_per_s: f64,
    pub frames_completed: u64,
    /// With `stream`: when the window opened (`crate::render::Stream`), and whether a frame
    /// per client had been composed by then; a window that is not steady measured the
    /// first frames' fill, not a steady state (the stream is too short for the clients).
    pub window_start_s: f64,
    pub window_unsteady: bool,
    /// Whether the peak search saw throughput stop rising (less than 5% above the best, at two
    /// client counts in a row) before it ran out of client counts to try; meaningful on a
    /// point's peak run.
    pub peak_reached: bool,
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
    /// This run's makespan over GMB's at the same point and repeat (0 where GMB did not run
    /// or did not finish).
    pub makespan_vs_gmb: f64,
    /// This run's `weighted_rays_per_s` over GMB's at the same point and repeat (above 1:
    /// more than GMB's; 0 where GMB did not run or traced nothing).
    pub throughput_vs_gmb: f64,
    /// relMSE of the first client's image against the reference (with `reference_spp`).
    pub rel_mse: Option<f64>,
    /// Weighted rays per second over time, `[bin end (s), rays/s]` (with `series_bin`).
    pub series: Vec<[f64; 2]>,
    /// When the series first reached 90% of its peak; streaming, when the mean of its last
    /// three bins first reached 90% of its mean over the window.
    pub time_to_90_s: f64,
    /// Share of the scene bytes on the LAN that went slave to slave (between nodes other
    /// than `master`) in transfers that began in the first `window_s` seconds.
    pub slave_to_slave_share: f64,
    pub window_s: f64,
    pub wall_s: f64,
    /// The cap on host memory (`mem_budget` sweeps; 0 in core or elsewhere).
    pub mem_budget_bytes: u64,
    /// Bytes read from disk memories, the disk channels' busy time and its share of the
    /// makespan, and the rate read over the makespan.
    pub disk_bytes_read: u64,
    pub disk_busy_s: f64,
    pub disk_utilization: f64,
    pub disk_read_mb_s: f64,
    /// Host memory as a cache of scene blocks: reads that found the block there.
    pub hit_rate: f64,
    pub peak_rss_bytes: u64,
    /// `rays_per_s` over the in-core run's at the same scheduler and repeat (`mem_budget`).
    pub vs_in_core: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Results {
    pub schema: u32,
    pub experiment: String,
    pub title: String,
    /// What was rendered and at what scale: the scene, its triangles, blocks and their bytes
    /// (real), the scale the blocks declare, and the weight of each ray.
    pub scene: String,
    pub scene_triangles: u64,
    pub blocks: usize,
    pub block_bytes: u64,
    pub block_scale: f64,
    pub declared_block_bytes: u64,
    pub ray_weight: u64,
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
    let param = spec.sweep.param.as_str();
    if !matches!(param, "horizon" | "predict_depth" | "clients" | "spp" | "nodes" | "condition" | "mem_budget") {
        return Err(err(path, format!("sweep param `{param}` is not one of horizon, predict_depth, clients, spp, nodes, condition, mem_budget")));
    }
    if param == "mem_budget" && spec.sweep.values.iter().any(|&v| !(v > 0.0 && v.is_finite())) {
        return Err(err(path, "mem_budget values are positive shares of the scene's bytes, e.g. 0.25"));
    }
    if param == "nodes" && (spec.sweep.node_sets.is_empty() || !spec.sweep.values.is_empty()) {
        return Err(err(path, "a sweep over nodes gives `node_sets` (lists of node names) and no `values`"));
    }
    if param != "nodes" && !spec.sweep.node_sets.is_empty() {
        return Err(err(path, "`node_sets` belongs to a sweep over nodes"));
    }
    if param == "condition" && (spec.conditions.is_empty() || !spec.sweep.values.is_empty()) {
        return Err(err(path, "a sweep over conditions gives `[[conditions]]` and no `values`"));
    }
    if param != "condition" && !spec.conditions.is_empty() {
        return Err(err(path, "`[[conditions]]` belong to a sweep over conditions"));
    }
    for c in &spec.conditions {
        c.check().map_err(|e| err(path, e))?;
    }
    if !(spec.horizon > 0.0 && spec.horizon.is_finite()) {
        return Err(err(path, format!("horizon {} is not a positive number of seconds", spec.horizon)));
    }
    if spec.ray_weight == 0 || !(spec.block_scale > 0.0 && spec.block_scale.is_finite()) {
        return Err(err(path, "`ray_weight` is at least 1 and `block_scale` a positive number"));
    }
    if spec.series_bin.is_some_and(|b| !(b > 0.0 && b.is_finite())) || (spec.chart.series && spec.series_bin.is_none()) {
        return Err(err(path, "`series_bin` is a positive number of seconds, and `chart.series` needs it"));
    }
    if spec.clients == 0 || spec.peak_clients.contains(&0) || spec.peak_clients.windows(2).any(|w| w[0] >= w[1]) {
        return Err(err(path, "`clients` is at least 1 and `peak_clients` rises from 1 up"));
    }
    if let Some(d) = spec.stream
        && !(d > 0.0 && d.is_finite() && spec.warmup >= 0.0 && spec.warmup < d)
    {
        return Err(err(path, "`stream` is a positive number of seconds and `warmup` is shorter than it"));
    }
    if !spec.peak_clients.is_empty() && param == "clients" {
        return Err(err(path, "a sweep over clients has no `peak_clients`"));
    }
    let no_values = spec.sweep.values.is_empty() && spec.sweep.node_sets.is_empty() && spec.conditions.is_empty();
    if no_values || spec.schedulers.is_empty() {
        return Err(err(path, "an experiment needs at least one scheduler and one sweep value"));
    }
    Ok(spec)
}

/// One point of the sweep: its value, and the cluster, camera and options it changes.
struct Point {
    value: f64,
    cluster: Option<ClusterSpec>,
    condition: Option<Condition>,
    budget: Option<kairos_runtime::Bytes>,
}

/// The condition name of a `mem_budget` sweep's in-core run.
const IN_CORE: &str = "in-core";

/// `cluster` with the scene loaded into its host memory before the run, not kept on disk.
fn in_core(cluster: &ClusterSpec) -> ClusterSpec {
    let mut c = cluster.clone();
    for m in &mut c.memories {
        if m.kind == "host" {
            if !m.holds.iter().any(|h| h == "scene") {
                m.holds.push("scene".into());
            }
        } else {
            m.holds.retain(|h| h != "scene");
        }
    }
    c.name = format!("{} (in core)", c.name);
    c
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
    let (view, template, scene_triangles) = scene_blocks(&spec, &resolve)?;
    let camera = view.camera.clone();
    let block_bytes: u64 = (0..template.len()).map(|i| template.bytes(i)).sum();
    let largest = (0..template.len()).map(|i| template.bytes(i)).max().unwrap_or(0);
    let declared = |b: u64| (b as f64 * spec.block_scale).ceil() as u64;
    let mut results = Results {
        schema: SCHEMA,
        experiment: spec.name.clone(),
        title: spec.title.clone(),
        scene: spec.scene.clone(),
        scene_triangles,
        blocks: template.len(),
        block_bytes,
        block_scale: spec.block_scale,
        declared_block_bytes: declared(block_bytes),
        ray_weight: spec.ray_weight,
        cluster: cluster.name.clone(),
        clock: spec.clock.clone(),
        resolution: spec.resolution,
        spp: spec.spp,
        runs: Vec::new(),
    };
    let points: Vec<Point> = match spec.sweep.param.as_str() {
        "nodes" => spec
            .sweep
            .node_sets
            .iter()
            .map(|set| {
                cluster
                    .subset(set)
                    .map(|c| Point { value: set.len() as f64, cluster: Some(c), condition: None, budget: None })
                    .map_err(|e| err(path, e))
            })
            .collect::<Result<_, _>>()?,
        "condition" => spec
            .conditions
            .iter()
            .enumerate()
            .map(|(i, c)| Point { value: i as f64, cluster: None, condition: Some(c.clone()), budget: None })
            .collect(),
        "mem_budget" => {
            let mut v = vec![Point { value: 0.0, cluster: Some(in_core(&cluster)), condition: None, budget: None }];
            for &share in &spec.sweep.values {
                let mut c = cluster.clone();
                let b = kairos_runtime::Bytes((share * declared(block_bytes) as f64).ceil() as u64);
                crate::render::cap_host_memory(&mut c, b).map_err(|e| err(path, e))?;
                v.push(Point { value: share, cluster: Some(c), condition: None, budget: Some(b) });
            }
            v
        }
        _ => spec.sweep.values.iter().map(|&v| Point { value: v, cluster: None, condition: None, budget: None }).collect(),
    };
    let reference = match spec.reference_spp {
        Some(spp) => Some(reference_image(&spec, &view, &template, spp, registry)?),
        None => None,
    };
    for sched in &spec.schedulers {
        for point in &points {
            for repeat in 0..spec.repeats {
                let tries: Vec<u32> = if spec.peak_clients.is_empty() { vec![spec.clients] } else { spec.peak_clients.clone() };
                let mut best: Option<(usize, f64)> = None;
                let mut reached = false;
                let mut flat = 0;
                for clients in tries {
                    let base = point.cluster.as_ref().unwrap_or(&cluster);
                    let mut opts = RunOptions { clock, scheduler: sched.clone(), stand_in: spec.stand_in.clone(), ..RunOptions::default() };
                    opts.sched.horizon = Seconds(spec.horizon);
                    opts.sched_time_scale = spec.sched_time_scale;
                    let (mut spp, mut clients) = (spec.spp, clients);
                    match spec.sweep.param.as_str() {
                        "horizon" => opts.sched.horizon = Seconds(point.value),
                        "predict_depth" => opts.predict_depth = point.value as usize,
                        "clients" => clients = (point.value as u32).max(1),
                        "spp" => spp = (point.value as u32).max(1),
                        _ => {}
                    }
                    let (run_cluster, cam) = match &point.condition {
                        Some(c) => c.apply(base, &mut opts, &camera, declared(largest)).map_err(|e| err(path, e))?,
                        None => (base.clone(), camera.clone()),
                    };
                    let requests = (0..clients)
                        .map(|k| {
                            Ok(Request {
                                camera: if k == 0 { cam.clone() } else { cam.orbited(5.0 * k as f32)? },
                                spp,
                                seed: repeat as u64 * 1000 + k as u64,
                            })
                        })
                        .collect::<Result<Vec<_>, crate::camera::CameraError>>()
                        .map_err(|e| e.to_string())?;
                    let settings = RenderSettings {
                        spp,
                        max_depth: spec.max_depth,
                        blocks: template.len(),
                        ray_weight: spec.ray_weight,
                        block_scale: spec.block_scale,
                        stream: spec.stream.map(|duration| crate::render::Stream { duration, warmup: spec.warmup }),
                        ..RenderSettings::default()
                    };
                    let requested = requests.iter().map(|r| r.camera.width as u64 * r.camera.height as u64 * r.spp as u64).sum();
                    let t = std::time::Instant::now();
                    let rendered = render_requests(view.clone(), template.clone(), requests, settings, &run_cluster, registry, &opts);
                    let mut run = RunResult {
                        scheduler: sched.clone(),
                        param: spec.sweep.param.clone(),
                        value: point.value,
                        repeat,
                        cluster: run_cluster.name.clone(),
                        condition: match (&point.condition, spec.sweep.param.as_str(), point.budget) {
                            (Some(c), _, _) => c.name.clone(),
                            (None, "mem_budget", None) => IN_CORE.into(),
                            _ => String::new(),
                        },
                        mem_budget_bytes: point.budget.map_or(0, |b| b.0),
                        clients,
                        samples_requested: requested,
                        // Until the run says otherwise (a run that does not finish loses all).
                        samples_lost: requested,
                        window_s: spec.window_s,
                        ..RunResult::default()
                    };
                    match rendered {
                        Ok(r) => fill(&mut run, &r, &spec, reference.as_ref())?,
                        // Under an adversarial condition a failed run is a result; elsewhere it
                        // stops the experiment.
                        Err(e) if point.condition.is_some() => run.error = Some(e.to_string()),
                        Err(e) => return Err(format!("{sched} at {} = {}: {e}", spec.sweep.param, point.value)),
                    }
                    run.wall_s = t.elapsed().as_secs_f64();
                    progress(&run);
                    let y = run.weighted_rays_per_s;
                    let unsteady = run.window_unsteady;
                    results.runs.push(run);
                    // More clients would fill the window's start still longer: the search
                    // ends, unreached, and this run is the peak only if no steady run was
                    // had (it stays marked unsteady).
                    if unsteady {
                        best = best.or(Some((results.runs.len() - 1, y)));
                        break;
                    }
                    // Throughput stopped rising: less than 5% above the best so far, at two
                    // client counts in a row (one seed's noise, ±10% here, would otherwise end
                    // the search below the peak). The best run so far is the peak.
                    match best {
                        Some((_, b)) if y < b * 1.05 => {
                            if y > b {
                                best = Some((results.runs.len() - 1, y));
                            }
                            flat += 1;
                            if flat == 2 {
                                reached = true;
                                break;
                            }
                        }
                        _ => {
                            best = Some((results.runs.len() - 1, y));
                            flat = 0;
                        }
                    }
                }
                if let Some((i, _)) = best {
                    results.runs[i].peak = true;
                    results.runs[i].peak_reached = reached;
                }
            }
        }
    }
    relate_to_gmb(&mut results.runs);
    relate_to_in_core(&mut results.runs);
    write(&spec, &results, out)?;
    Ok(results)
}

/// The scene in blocks (a block store stays on disk, read as runs need it), what kernels
/// need of it besides, and its triangles.
fn scene_blocks(spec: &ExperimentSpec, resolve: &dyn Fn(&str) -> PathBuf) -> Result<(SceneView, Blocks, u64), String> {
    let (w, h) = (spec.resolution[0], spec.resolution[1]);
    if crate::store::is_store(&resolve(&spec.scene)) {
        let dir = resolve(&spec.scene);
        let m = crate::store::open(&dir).map_err(|e| e.to_string())?;
        let mut view = m.view()?;
        view.camera = view.camera.resized(w, h).map_err(|e| e.to_string())?;
        let triangles = m.triangles;
        return Ok((view, Blocks::Store { dir, manifest: std::sync::Arc::new(m) }, triangles));
    }
    let scene = match spec.scene.as_str() {
        "default" => crate::scene::default_scene(w, h).map_err(|e| e.to_string())?,
        p => crate::scene::load(&resolve(p), &[]).map_err(|e| e.to_string())?,
    };
    let camera = scene.camera.resized(w, h).map_err(|e| e.to_string())?;
    let parts = crate::partition::partition(&scene.mesh, spec.blocks.max(1));
    let blocks: Vec<SceneBlock> = parts.iter().enumerate().map(|(i, p)| SceneBlock::build(&scene, i, p)).collect();
    let triangles = scene.mesh.triangles.len() as u64;
    Ok((SceneView { materials: scene.materials, lights: scene.lights, camera }, blocks.into(), triangles))
}

/// The first client's image at `spp` on one core of this machine (the same image any
/// cluster and scheduler give: images do not depend on scheduling).
fn reference_image(spec: &ExperimentSpec, view: &SceneView, blocks: &Blocks, spp: u32, registry: &Registry) -> Result<crate::render::Image, String> {
    const SINGLE_CORE: &str = include_str!("../../../../specs/clusters/single-core.toml");
    let cluster = ClusterSpec::parse(SINGLE_CORE, "specs/clusters/single-core.toml".as_ref(), registry).map_err(|e| e.to_string())?;
    let settings = RenderSettings { spp, max_depth: spec.max_depth, blocks: blocks.len(), seed: 999_983, ..RenderSettings::default() };
    let req = Request { camera: view.camera.clone(), spp, seed: 999_983 };
    let opts = RunOptions { clock: ClockKind::Real, ..RunOptions::default() };
    let r = render_requests(view.clone(), blocks.clone(), vec![req], settings, &cluster, registry, &opts)
        .map_err(|e| format!("reference render: {e}"))?;
    Ok(r.images.into_iter().next().expect("one request, one image"))
}

/// A finished run's figures.
fn fill(run: &mut RunResult, r: &Rendered, spec: &ExperimentSpec, reference: Option<&crate::render::Image>) -> Result<(), String> {
    let app = |k: &str| r.report.app.get(k).and_then(|v| v.as_u64()).unwrap_or(0);
    run.finished = true;
    run.samples_accumulated = app("samples_accumulated");
    run.samples_requested = app("samples_requested");
    run.samples_lost = run.samples_requested.saturating_sub(run.samples_accumulated);
    run.makespan_s = r.report.makespan_s;
    run.rays = app("rays");
    run.rays_per_s = r.report.app.get("rays_per_s").and_then(|v| v.as_f64()).unwrap_or(0.0);
    run.frames_completed = app("frames_completed");
    run.steady_rays_per_s = r.report.app.get("steady_rays_per_s").and_then(|v| v.as_f64()).unwrap_or(0.0);
    run.window_start_s = r.report.app.get("window_start_s").and_then(|v| v.as_f64()).unwrap_or(0.0);
    run.window_unsteady = r.report.app.get("window_steady").is_some_and(|v| v == false);
    let measured = if spec.stream.is_some() { run.steady_rays_per_s } else { run.rays_per_s };
    run.weighted_rays_per_s = measured * spec.ray_weight as f64;
    run.jobs_run = r.report.jobs_run;
    run.transfers = r.report.transfers;
    run.bytes_moved = r.report.bytes_moved;
    run.lan_utilization =
        if r.report.links.is_empty() { 0.0 } else { r.report.links.iter().map(|l| l.utilization).sum::<f64>() / r.report.links.len() as f64 };
    run.scheduler_s = r.report.scheduler_s;
    run.prediction_accuracy = r.report.prediction.accuracy;
    if let Some(bin) = spec.series_bin {
        run.series =
            measure::throughput_series(&r.flow, run.rays, run.makespan_s, bin).into_iter().map(|[t, y]| [t, y * spec.ray_weight as f64]).collect();
        // Streaming, the peak is the steady state: the series' mean over the window.
        run.time_to_90_s = match spec.stream {
            Some(stream) => {
                let level = measure::mean_over(&run.series, run.window_start_s, run.window_start_s + stream - spec.warmup);
                measure::time_to_share_of_level(&run.series, level, 0.9)
            }
            None => measure::time_to_share_of_peak(&run.series, 0.9),
        };
    }
    if let Some(m) = &spec.master {
        run.slave_to_slave_share = measure::slave_to_slave_share(&r.flow, m, spec.window_s);
    }
    if let Some(reference) = reference {
        run.rel_mse = Some(crate::image_io::compare(reference, r.image())?.rel_mse);
    }
    for c in r.report.channels.iter().filter(|c| c.kind == "disk") {
        run.disk_bytes_read += c.io_bytes;
        run.disk_busy_s += c.busy_s;
    }
    if run.makespan_s > 0.0 {
        run.disk_utilization = run.disk_busy_s / run.makespan_s;
        run.disk_read_mb_s = run.disk_bytes_read as f64 / run.makespan_s / 1e6;
    }
    run.hit_rate = r.report.memories.iter().filter(|m| m.kind == "host" && m.block_reads > 0).map(|m| m.hit_rate).next().unwrap_or(0.0);
    run.peak_rss_bytes = r.report.peak_rss_bytes;
    Ok(())
}

/// Fills `vs_in_core` for a `mem_budget` sweep: over the in-core run of the same scheduler
/// and repeat.
fn relate_to_in_core(runs: &mut [RunResult]) {
    let base: Vec<(String, u32, f64)> =
        runs.iter().filter(|r| r.condition == IN_CORE && r.finished).map(|r| (r.scheduler.clone(), r.repeat, r.rays_per_s)).collect();
    for r in runs.iter_mut().filter(|r| r.finished) {
        if let Some(b) = base.iter().find(|b| b.0 == r.scheduler && b.1 == r.repeat).filter(|b| b.2 > 0.0) {
            r.vs_in_core = r.rays_per_s / b.2;
        }
    }
}

/// Fills `makespan_vs_gmb` and `throughput_vs_gmb` for peak runs: over GMB's peak run at
/// the same point and repeat.
fn relate_to_gmb(runs: &mut [RunResult]) {
    let gmb: Vec<(f64, u32, f64, f64)> = runs
        .iter()
        .filter(|r| r.scheduler == "gmb" && r.peak && r.finished)
        .map(|r| (r.value, r.repeat, r.makespan_s, r.weighted_rays_per_s))
        .collect();
    for r in runs.iter_mut().filter(|r| r.finished) {
        if let Some(g) = gmb.iter().find(|g| g.0 == r.value && g.1 == r.repeat) {
            if g.2 > 0.0 {
                r.makespan_vs_gmb = r.makespan_s / g.2;
            }
            if g.3 > 0.0 {
                r.throughput_vs_gmb = r.weighted_rays_per_s / g.3;
            }
        }
    }
}

fn field(r: &RunResult, name: &str) -> Option<f64> {
    let v = serde_json::to_value(r).ok()?;
    v.get(name)?.as_f64()
}

/// Each scheduler's series: its peak, finished runs' `chart.y` against the sweep value (or
/// `chart.x`), averaged over repeats; or, with `chart.series`, its runs' throughput over time.
fn series(spec: &ExperimentSpec, results: &Results) -> Vec<chart::Series> {
    let mut out = Vec::new();
    for sched in &spec.schedulers {
        let runs: Vec<&RunResult> = results.runs.iter().filter(|r| &r.scheduler == sched && r.peak && r.finished && r.condition != IN_CORE).collect();
        let mut points: Vec<(f64, f64)> = Vec::new();
        if spec.chart.series {
            // Repeats and points side by side would tangle: the first run's series.
            points = runs.first().map(|r| r.series.iter().map(|p| (p[0], p[1])).collect()).unwrap_or_default();
        } else {
            let x_of = |r: &RunResult| spec.chart.x.as_deref().map_or(Some(r.value), |x| field(r, x));
            let mut xs: Vec<f64> = runs.iter().map(|r| r.value).collect();
            xs.sort_by(f64::total_cmp);
            xs.dedup();
            for v in xs {
                let at: Vec<&&RunResult> = runs.iter().filter(|r| r.value == v).collect();
                let ys: Vec<f64> = at.iter().filter_map(|r| field(r, &spec.chart.y)).collect();
                let xs: Vec<f64> = at.iter().filter_map(|r| x_of(r)).collect();
                if !ys.is_empty() && xs.len() == ys.len() {
                    points.push((xs.iter().sum::<f64>() / xs.len() as f64, ys.iter().sum::<f64>() / ys.len() as f64));
                }
            }
        }
        // A budget sweep's in-core run, drawn across the budgets for reference.
        let base: Vec<f64> = results
            .runs
            .iter()
            .filter(|r| &r.scheduler == sched && r.finished && r.condition == IN_CORE)
            .filter_map(|r| field(r, &spec.chart.y))
            .collect();
        if !base.is_empty() && !points.is_empty() {
            let y = base.iter().sum::<f64>() / base.len() as f64;
            let (lo, hi) = points.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| (a.0.min(p.0), a.1.max(p.0)));
            out.push(chart::Series { name: format!("{sched} in core"), points: vec![(lo, y), (hi, y)] });
        }
        out.push(chart::Series { name: sched.clone(), points });
    }
    out
}

/// Draws the chart of experiment `path` again from the results saved in `out`.
pub fn replot(path: &Path, out: &Path) -> Result<Results, String> {
    let spec = load(path)?;
    let file = out.join("results.json");
    let text = std::fs::read_to_string(&file).map_err(|e| err(&file, format!("cannot read: {e}; run the experiment first")))?;
    let results: Results = serde_json::from_str(&text).map_err(|e| err(&file, e))?;
    write(&spec, &results, out)?;
    Ok(results)
}

fn write(spec: &ExperimentSpec, results: &Results, out: &Path) -> Result<(), String> {
    let json = serde_json::to_string_pretty(results).expect("results serialise");
    // The runs are the expensive part: their results are saved elsewhere if `out` fails.
    crate::outputs::write_or_rescue(&out.join("results.json"), &|p| {
        std::fs::create_dir_all(p.parent().unwrap_or(Path::new("."))).map_err(|e| err(out, e))?;
        std::fs::write(p, &json).map_err(|e| err(p, e))
    })?;
    let x_label = if spec.chart.series { "time_s".to_string() } else { spec.chart.x.clone().unwrap_or_else(|| spec.sweep.param.clone()) };
    let y_label = if spec.chart.series { "weighted_rays_per_s".to_string() } else { spec.chart.y.clone() };
    let x_ticks = (spec.sweep.param == "condition" && spec.chart.x.is_none() && !spec.chart.series)
        .then(|| spec.conditions.iter().map(|c| c.name.clone()).collect());
    let c = chart::Chart {
        title: format!(
            "{} [scene {}, blocks x{}, rays x{}]",
            spec.title,
            Path::new(&spec.scene).file_stem().map_or(spec.scene.clone(), |s| s.to_string_lossy().into_owned()),
            spec.block_scale,
            spec.ray_weight
        ),
        x_label,
        y_label,
        log_x: spec.chart.log_x,
        log_y: spec.chart.log_y,
        x_ticks,
        series: series(spec, results),
    };
    let svg = c.svg()?;
    std::fs::write(out.join("chart.svg"), &svg).map_err(|e| err(&out.join("chart.svg"), e))?;
    std::fs::write(out.join("chart.png"), chart::png(&svg)?).map_err(|e| err(&out.join("chart.png"), e))?;
    Ok(())
}
