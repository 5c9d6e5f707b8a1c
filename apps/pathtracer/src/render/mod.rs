//! Path tracing as jobs on the runtime (Fig. 3): every ray batch is a job the scheduler
//! placed. `kernels` lists the jobs and their inputs; `queues` the SoA ray queues;
//! `predictor` the job predictor of Sec. 5.2.
//!
//! Rays visit the blocks their path crosses in order of entry distance; a hit is final once
//! no later block can be entered before it. Random numbers are keyed by (pixel, sample,
//! depth, purpose) and the client's seed, so an image does not depend on scheduling, blocks
//! or devices. Several image requests (clients), each with its own camera, sample count and
//! seed, can be in flight in one run; each has its own film.

mod kernels;
mod paths;
pub mod predictor;
pub mod queues;
mod sampling;
pub mod top;

pub use kernels::RAY_BYTES;

use crate::block::SceneBlock;
use crate::camera::Camera;
use crate::device::tracer::Tracer;
use crate::partition::partition;
use crate::scene::{Lights, Material, Scene};
use crate::store::Manifest;
use glam::Vec3;
use kairos_runtime::*;
use kernels::{Classes, Kinds, Shared};
use queues::TOKENS_PER_SAMPLE;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(Clone, Debug)]
pub struct RenderSettings {
    pub spp: u32,
    /// Maximum path segments, Mitsuba's `max_depth` (-1: unlimited).
    pub max_depth: i32,
    /// Russian roulette from this path depth on (Mitsuba's `rr_depth`, 5 by default).
    pub rr_depth: u32,
    pub blocks: usize,
    pub seed: u64,
    /// Pixels per `generate` job.
    pub tile: u32,
    /// Each ray stands for this many rays of the modelled workload: queues declare this
    /// many times their bytes, so their transfers and (per-byte) costs scale with it. A
    /// scale for the virtual clock, where a simulated cluster traces more rays per second
    /// than this machine can; images do not depend on it.
    pub ray_weight: u64,
    /// Scene blocks declare this many times their bytes (to memories' capacities and to
    /// channels), to model blocks of the paper's sizes with a smaller real scene.
    pub block_scale: f64,
    /// Counts samples whose paths have ended, as the films receive them (for progress bars).
    pub progress: Option<Arc<std::sync::atomic::AtomicU64>>,
    /// Closed-loop clients: each asks for its next frame when the last is composed, until
    /// the stream's time is up (`None`: one frame per client).
    pub stream: Option<Stream>,
    /// Build the Chrome/Perfetto trace of the run ([`Rendered::trace`]). Off by default: it
    /// holds an event per job and transfer, gigabytes for a long run.
    pub trace: bool,
}

/// Streaming clients: each requests its next frame when the last is composed. Throughput
/// is measured over a window of `duration - warmup` seconds of the run's clock that opens
/// at `warmup`, or later, once as many frames as there are clients have been composed (the
/// clients' first requests, all made at once, have been served once over): before that
/// the first frames' camera rays are still filling the pipeline, and a window over that
/// burst reads a backlog as lost throughput (node A, 128 clients, `--stream 10 --warmup 3`:
/// 10.5 M weighted rays/s; the same window from 15 s: 15.5). Clients request frames until
/// the window closes. A window still unopened at `duration` opens then and is reported as
/// not steady.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stream {
    pub duration: f64,
    pub warmup: f64,
}

impl Stream {
    /// The window's length.
    pub fn window(&self) -> f64 {
        self.duration - self.warmup
    }
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            spp: 16,
            max_depth: 5,
            rr_depth: 5,
            blocks: 8,
            seed: 0,
            tile: 4096,
            ray_weight: 1,
            block_scale: 1.0,
            progress: None,
            stream: None,
            trace: false,
        }
    }
}

/// One client's image request.
#[derive(Clone, Debug)]
pub struct Request {
    pub camera: Camera,
    pub spp: u32,
    pub seed: u64,
}

/// One node's film of a client: per-pixel sums (f64: summation order changes only the last
/// bits) and the counts of paths that ended (each exactly once) and rays shot, for the frame
/// in flight. Anchored: it stays on its node; `flush` sends what it holds to compose.
/// Completion tokens are counted per client over all its films (`Shared::closed`).
#[derive(Clone, Debug)]
pub struct Film {
    pub client: u16,
    pub sum: Vec<[f64; 3]>,
    pub finished: u64,
    pub rays: u64,
}

impl Film {
    /// The same film, empty, for the client's next frame.
    pub fn cleared(&self) -> Film {
        Film { sum: vec![[0.0; 3]; self.sum.len()], finished: 0, rays: 0, ..self.clone() }
    }
}

/// A client's frame as compose builds it: the films' sums added in as they come (with how
/// many films are in), and the first frame composed (the client's image). Anchored in the
/// client's home memory: compose runs there, and so starts the client's next frame.
#[derive(Clone, Debug)]
pub struct Frame {
    pub client: u16,
    /// The frame being composed (a streaming client's count on from 0).
    pub index: u32,
    pub width: u32,
    pub height: u32,
    pub spp: u32,
    pub acc: queues::Partial,
    pub first: Option<Vec<[f32; 3]>>,
}

impl Frame {
    fn clear_for(&mut self, index: u32) {
        self.acc = queues::Partial { sum: vec![[0.0; 3]; self.acc.sum.len()], ..Default::default() };
        self.index = index;
    }
}

/// A rendered image, linear radiance, row 0 at the top.
#[derive(Clone, Debug)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<[f32; 3]>,
}

/// What kernels need of a scene besides its blocks.
#[derive(Clone, Debug)]
pub struct SceneView {
    pub materials: Vec<Material>,
    pub lights: Lights,
    pub camera: Camera,
}

/// What a render produced.
#[derive(Debug)]
pub struct Rendered {
    /// One frame per request, in request order.
    pub images: Vec<Image>,
    pub report: Report,
    /// Chrome/Perfetto trace of planned and actual timelines, when the settings asked for it.
    pub trace: Option<serde_json::Value>,
    /// What ran when, for experiments that chart a run over time.
    pub flow: Flow,
    /// The schedule as it ran, and the job kinds' names by id (for calibration).
    pub schedule: Schedule,
    pub kinds: Vec<String>,
}

/// A run over time: block traversals by the time they ended, and scene-block transfers.
#[derive(Clone, Debug, Default)]
pub struct Flow {
    /// (end, rays) of each `intersect` and `shadow` E-job, rays counted as traced (one ray
    /// crossing three blocks counts three times).
    pub traversals: Vec<(f64, f64)>,
    pub block_transfers: Vec<BlockTransfer>,
}

#[derive(Clone, Debug)]
pub struct BlockTransfer {
    pub from_node: String,
    pub to_node: String,
    /// The channel's kind (`disk`, `pcie`, `tcp`, ...).
    pub kind: String,
    pub start: f64,
    pub end: f64,
    /// Declared bytes (scaled by the block scale).
    pub bytes: u64,
}

impl Rendered {
    /// The first (for a single request, the only) frame.
    pub fn image(&self) -> &Image {
        &self.images[0]
    }
}

/// The scene's blocks as a render takes them.
#[derive(Clone, Debug)]
pub enum Blocks {
    /// Built (or read) into memory.
    InMemory(Vec<Arc<SceneBlock>>),
    /// A block store. A memory of kind `disk` that holds the scene keeps its files, and the
    /// disk channel reads a block when a job needs it; any other memory that holds the scene
    /// gets every block loaded before the run.
    Store { dir: PathBuf, manifest: Arc<Manifest> },
}

impl From<Vec<SceneBlock>> for Blocks {
    fn from(v: Vec<SceneBlock>) -> Blocks {
        Blocks::InMemory(v.into_iter().map(Arc::new).collect())
    }
}

impl Blocks {
    pub fn len(&self) -> usize {
        match self {
            Blocks::InMemory(v) => v.len(),
            Blocks::Store { manifest, .. } => manifest.blocks.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    fn bounds(&self, i: usize) -> (Vec3, Vec3) {
        match self {
            Blocks::InMemory(v) => (v[i].kernel.lo, v[i].kernel.hi),
            Blocks::Store { manifest, .. } => (manifest.blocks[i].lo, manifest.blocks[i].hi),
        }
    }
    /// What block `i` costs to hold in memory.
    pub fn bytes(&self, i: usize) -> u64 {
        match self {
            Blocks::InMemory(v) => v[i].bytes(),
            Blocks::Store { manifest, .. } => manifest.blocks[i].bytes,
        }
    }
    /// Block `i` as a memory with `props` keeps it: an extent of the store's file where the
    /// memory is file-backed, else loaded.
    fn payload(&self, i: usize, props: MemoryProps, clock: ClockKind, loaded: &mut Option<Payload>) -> Result<Payload, RunError> {
        match (self, props.file_backed) {
            (Blocks::Store { dir, manifest }, true) => Ok(Arc::new(crate::store::on_disk(dir, manifest, i))),
            (Blocks::InMemory(_), true) if clock == ClockKind::Real => Err(RunError::Setup(
                "the cluster keeps the scene on a disk memory, and this scene is in memory: build a block store with \
                 `kairos scene build` and render the store, or use a cluster whose RAM holds the scene"
                    .into(),
            )),
            _ => {
                if loaded.is_none() {
                    let p: Payload = match self {
                        Blocks::InMemory(v) => v[i].clone(),
                        Blocks::Store { dir, manifest } => {
                            Arc::new(crate::store::load_block(dir, manifest, i).map_err(|e| RunError::Setup(e.to_string()))?)
                        }
                    };
                    *loaded = Some(p);
                }
                Ok(loaded.clone().expect("just set"))
            }
        }
    }
}

/// Renders `scene`, partitioned into `settings.blocks` blocks in memory, on the cluster
/// `spec` with `opts`.
pub fn render(scene: Scene, settings: RenderSettings, spec: &ClusterSpec, registry: &Registry, opts: &RunOptions) -> Result<Rendered, RunError> {
    let parts = partition(&scene.mesh, settings.blocks.max(1));
    let blocks: Vec<SceneBlock> = parts.iter().enumerate().map(|(i, p)| SceneBlock::build(&scene, i, p)).collect();
    let view = SceneView { materials: scene.materials, lights: scene.lights, camera: scene.camera };
    render_blocks(view, blocks, settings, spec, registry, opts)
}

/// Renders a scene already in blocks (built in memory or read from a block store), one
/// request: the view's camera at `settings.spp` and `settings.seed`.
pub fn render_blocks(
    scene: SceneView,
    blocks: impl Into<Blocks>,
    settings: RenderSettings,
    spec: &ClusterSpec,
    registry: &Registry,
    opts: &RunOptions,
) -> Result<Rendered, RunError> {
    let request = Request { camera: scene.camera.clone(), spp: settings.spp, seed: settings.seed };
    render_requests(scene, blocks, vec![request], settings, spec, registry, opts)
}

/// Renders several image requests at once on the same blocks. `settings.spp` and
/// `settings.seed` are not used: each request brings its own.
pub fn render_requests(
    scene: SceneView,
    blocks: impl Into<Blocks>,
    requests: Vec<Request>,
    settings: RenderSettings,
    spec: &ClusterSpec,
    registry: &Registry,
    opts: &RunOptions,
) -> Result<Rendered, RunError> {
    if requests.is_empty() || requests.len() > u16::MAX as usize {
        return Err(RunError::Setup(format!("{} image requests: give from 1 to 65535", requests.len())));
    }
    let blocks: Blocks = blocks.into();
    let mut rt = Runtime::new(spec);
    if rt.dcg().holders("scene").is_empty() {
        return Err(RunError::Setup(format!("no memory of cluster `{}` holds data set `scene`: add `holds = [\"scene\"]` to one", spec.name)));
    }
    let film_class = rt.add_data_class(DataClass { name: "film".into(), semantics: Semantics::Anchored, merge: None });
    // A film per client on every node with compute devices, in a memory of that node (its
    // host memory if it has one).
    let dcg = rt.dcg().clone();
    let mut node_slot = vec![None; dcg.nodes().len().max(1)];
    let mut film_homes: Vec<MemId> = Vec::new();
    for c in dcg.computes() {
        if node_slot[c.node].is_none() {
            let mems: Vec<MemId> = (0..dcg.memories().len() as u32).map(MemId).filter(|&m| dcg.memory(m).node == c.node).collect();
            let host = mems.iter().copied().find(|&m| dcg.memory(m).kind == "host").unwrap_or(c.memory);
            node_slot[c.node] = Some(film_homes.len());
            film_homes.push(host);
        }
    }
    let frame_class = rt.add_data_class(DataClass { name: "frame".into(), semantics: Semantics::Anchored, merge: None });
    let mut film_ids = Vec::new();
    let mut frame_ids = Vec::new();
    let mut tokens = Vec::new();
    for (c, r) in requests.iter().enumerate() {
        let (w, h) = (r.camera.width, r.camera.height);
        let pixels = w as u64 * h as u64;
        tokens.push(pixels as u128 * r.spp as u128 * TOKENS_PER_SAMPLE as u128);
        let mut per_node = Vec::new();
        for (slot, &m) in film_homes.iter().enumerate() {
            let film = Film { client: c as u16, sum: vec![[0.0; 3]; pixels as usize], finished: 0, rays: 0 };
            let info = DataInfo { name: format!("film{c}.{slot}"), class: film_class, size: Bytes(pixels * 24), merge_key: 0, tag: None };
            per_node.push(rt.add_data(info, Arc::new(film), &[m]));
        }
        film_ids.push(per_node);
        let frame = Frame {
            client: c as u16,
            index: 0,
            width: w,
            height: h,
            spp: r.spp,
            acc: queues::Partial { sum: vec![[0.0; 3]; pixels as usize], ..Default::default() },
            first: None,
        };
        let info = DataInfo { name: format!("frame{c}"), class: frame_class, size: Bytes(pixels * 36), merge_key: 0, tag: None };
        frame_ids.push(rt.add_data(info, Arc::new(frame), &[film_homes[0]]));
    }
    let merge = |f: fn(Vec<Payload>) -> Payload| -> Option<kairos_runtime::data::MergeFn> { Some(Arc::new(f)) };
    let classes = Classes {
        rays: rt.add_data_class(DataClass { name: "rays".into(), semantics: Semantics::Mergeable, merge: merge(queues::merge_rays) }),
        hits: rt.add_data_class(DataClass { name: "hits".into(), semantics: Semantics::Mergeable, merge: merge(queues::merge_rays) }),
        shadows: rt.add_data_class(DataClass { name: "shadow-rays".into(), semantics: Semantics::Mergeable, merge: merge(queues::merge_shadows) }),
        splats: rt.add_data_class(DataClass { name: "splats".into(), semantics: Semantics::Mergeable, merge: merge(queues::merge_splats) }),
        tiles: rt.add_data_class(DataClass { name: "tile".into(), semantics: Semantics::Movable, merge: None }),
        partials: rt.add_data_class(DataClass { name: "partial".into(), semantics: Semantics::Mergeable, merge: merge(queues::merge_partials) }),
    };
    let request_class = rt.add_data_class(DataClass { name: "image-request".into(), semantics: Semantics::Movable, merge: None });
    let scene_class = rt.add_data_class(DataClass { name: "block".into(), semantics: Semantics::Replicable, merge: None });

    let bounds: Vec<(Vec3, Vec3)> = (0..blocks.len()).map(|i| blocks.bounds(i)).collect();
    let shared = Arc::new(Shared {
        materials: scene.materials,
        lights: scene.lights,
        requests: requests.clone(),
        top: top::TopLevel::new(&bounds),
        settings: settings.clone(),
        classes,
        kinds: Default::default(),
        block_ids: Default::default(),
        film_ids: film_ids.clone(),
        frame_ids: frame_ids.clone(),
        node_slot,
        tally: (0..requests.len())
            .map(|_| parking_lot::Mutex::new(kernels::Tally { closed: 0, touched: vec![false; film_homes.len()], due: 0 }))
            .collect(),
        tokens,
        request_class,
        stats: Default::default(),
        devices: dcg.computes().len(),
        device_blocks: Default::default(),
    });
    let mut block_ids = Vec::new();
    let mut block_bytes = Vec::new();
    let holders = dcg.holders("scene");
    for i in 0..blocks.len() {
        let info = DataInfo {
            name: format!("block{i}"),
            class: scene_class,
            size: Bytes((blocks.bytes(i) as f64 * settings.block_scale.max(1e-9)).ceil() as u64),
            merge_key: 0,
            tag: Some("scene".into()),
        };
        block_bytes.push(info.size);
        let mut loaded = None;
        let copies =
            holders.iter().map(|&m| Ok((m, blocks.payload(i, dcg.memory(m).props, opts.clock, &mut loaded)?))).collect::<Result<_, RunError>>()?;
        block_ids.push(rt.add_data_at(info, copies));
    }
    check_room(&dcg, &block_bytes, &film_homes, &requests, &settings, shared.ray_bytes())?;
    let _ = shared.block_ids.set(block_ids.clone());

    // Costs on the reference core: ~1 µs per ray through a block, less to shade or shadow.
    let per_ray = 1e-6 / RAY_BYTES as f64;
    let kind = |rt: &mut Runtime, name: &str, f: fn(&Shared, &mut JobCtx) -> Result<(), String>, setup: f64, per_byte: Vec<f64>| {
        let s = shared.clone();
        rt.add_kind(JobKind {
            // Generating camera rays starts new paths: held back while memory is short.
            source: name == "generate" || name == "path",
            name: name.into(),
            // Films never move (anchored): flushes send what they hold.
            gathers: false,
            kernels: Kernels::host(Arc::new(move |c: &mut JobCtx| f(&s, c))),
            cost: ExecParams::linear(Seconds(setup), per_byte),
        })
    };
    // The GPU backends' devices run the jobs that trace: whole paths, intersect and shadow.
    let traced_on_device = |rt: &mut Runtime, k: KindId, f: fn(&Shared, &mut JobCtx, &mut dyn Tracer) -> Result<(), String>| {
        let s = shared.clone();
        let on: DeviceKernel =
            Arc::new(move |c: &mut JobCtx, dev: &mut dyn std::any::Any| f(&s, c, crate::device::tracer::for_device(dev, &s.device_blocks)?.as_mut()));
        let kernels = &mut rt.kind_mut(k).kernels;
        for format in [KernelFormat::WGSL, KernelFormat::OPENCL_C] {
            *kernels = std::mem::take(kernels).with(format, on.clone());
        }
    };
    let kinds = Kinds {
        image_request: kind(&mut rt, "image-request", Shared::image_request, 1e-5, vec![0.0]),
        generate: kind(&mut rt, "generate", Shared::generate, 2e-5, vec![1e-6]),
        // Per sample (a byte of the tile): a path of a few segments, each traced and shaded.
        path: kind(&mut rt, "path", Shared::paths, 2e-5, vec![0.0, 3e-6]),
        intersect: kind(&mut rt, "intersect", Shared::intersect, 2e-5, vec![0.0, per_ray]),
        shade: kind(&mut rt, "shade", Shared::shade, 2e-5, vec![per_ray * 0.5]),
        shadow: kind(&mut rt, "shadow", Shared::shadow, 2e-5, vec![0.0, per_ray * 0.5]),
        accumulate: kind(&mut rt, "accumulate", Shared::accumulate, 1e-5, vec![1e-10, 1e-8]),
        flush: kind(&mut rt, "flush", Shared::flush, 1e-5, vec![1e-9]),
        compose: kind(&mut rt, "compose", Shared::compose, 1e-5, vec![1e-10, 1e-9]),
    };
    traced_on_device(&mut rt, kinds.path, Shared::paths_on);
    traced_on_device(&mut rt, kinds.intersect, Shared::intersect_on);
    traced_on_device(&mut rt, kinds.shadow, Shared::shadow_on);
    let _ = shared.kinds.set(kinds);
    for c in 0..requests.len() {
        let info = DataInfo { name: format!("request{c}"), class: request_class, size: kernels::REQUEST_BYTES, merge_key: 0, tag: None };
        // Requests start where the first node's films are: a memory jobs run in.
        let r = rt.add_data(info, Arc::new(kernels::FrameRequest { client: c as u16, frame: 0 }), &[film_homes[0]]);
        rt.submit(JobSpec { kind: kinds.image_request, inputs: vec![r], output_estimate: Bytes(64), ..Default::default() });
    }
    let model = (opts.predict_depth > 0).then(|| predictor::RayFlow::new(&bounds, &block_ids, &block_bytes, kinds));
    if let Some(m) = &model {
        rt.set_predictor(Box::new(m.clone()));
    }

    let kind_names: Vec<String> = rt.kinds().iter().map(|k| k.name.clone()).collect();
    let out = rt.run(registry, opts)?;
    let trace = settings.trace.then(|| kairos_runtime::trace::chrome_trace(&dcg, &out.schedule, &kind_names));
    let mut flow = Flow::default();
    for e in &out.schedule.execs {
        if let (Some(at), true) = (e.actual, e.kind == kinds.intersect || e.kind == kinds.shadow) {
            let bytes = e.sizes.last().map_or(0, |b| b.0);
            flow.traversals.push((at.end.0, bytes as f64 / shared.ray_bytes() as f64));
        }
    }
    let is_block: std::collections::HashSet<DataId> = block_ids.iter().copied().collect();
    let node = |m: MemId| dcg.nodes().get(dcg.memory(m).node).cloned().unwrap_or_default();
    for t in out.schedule.transfers.iter().filter(|t| is_block.contains(&t.data)) {
        if let Some(at) = t.actual {
            let c = dcg.channel(t.chan);
            flow.block_transfers.push(BlockTransfer {
                from_node: node(c.from),
                to_node: node(c.to),
                kind: c.kind.clone(),
                start: at.start.0,
                end: at.end.0,
                bytes: t.size.0,
            });
        }
    }
    let mut images = Vec::new();
    for (c, &id) in frame_ids.iter().enumerate() {
        let frame = out.payload(id).ok_or_else(|| RunError::Internal(format!("the frame of client {c} is nowhere at the end of the run")))?;
        let film = frame.downcast_ref::<Frame>().ok_or_else(|| RunError::Internal("a frame block holds something else".into()))?;
        let frame = film.first.clone().ok_or_else(|| {
            RunError::Internal(format!(
                "client {c}'s frame was never composed: {} of {} completion tokens arrived",
                shared.tally[c].lock().closed,
                shared.tokens[c]
            ))
        })?;
        images.push(Image { width: film.width, height: film.height, rgb: frame });
    }
    let stats = shared.stats.lock().clone();
    let mut report = out.report;
    report.app.insert("blocks".into(), bounds.len().into());
    report.app.insert("kernel".into(), crate::kernel::selected().name().into());
    report.app.insert("clients".into(), requests.len().into());
    report.app.insert("samples_requested".into(), stats.samples_requested.into());
    report.app.insert("samples_accumulated".into(), stats.samples_accumulated.into());
    report.app.insert("rays".into(), stats.rays.into());
    report.app.insert("rays_traced".into(), stats.traced.into());
    let per_s = |n: f64, s: f64| if s > 0.0 { n / s } else { 0.0 };
    report.app.insert("rays_per_s".into(), per_s(stats.rays as f64, report.makespan_s).into());
    report.app.insert("frames_completed".into(), stats.frames_completed.into());
    if let Some(st) = settings.stream {
        report.app.insert("stream_s".into(), st.duration.into());
        report.app.insert("warmup_s".into(), st.warmup.into());
        let (open, steady) = stats.window_open.unwrap_or((st.duration, false));
        report.app.insert("window_start_s".into(), open.into());
        report.app.insert("window_steady".into(), steady.into());
        report.app.insert("all_first_frames_s".into(), stats.all_first_frames.into());
        report.app.insert("steady_rays_per_s".into(), per_s(stats.window_rays as f64, st.window()).into());
    }
    // The scale of the work, beside the paper's: jobs per second and rays per traversal job.
    let traversed: f64 = flow.traversals.iter().map(|t| t.1).sum();
    report.app.insert("jobs_per_s".into(), per_s(report.jobs_run as f64, report.makespan_s).into());
    report.app.insert("rays_per_traversal_job".into(), per_s(traversed, flow.traversals.len() as f64).into());
    report.app.insert("ray_weight".into(), settings.ray_weight.into());
    report.app.insert("block_scale".into(), settings.block_scale.into());
    if let Some(m) = &model {
        report.app.insert("ray_prediction".into(), serde_json::to_value(m.report()).expect("serialisable"));
    }
    Ok(Rendered { images, report, trace, flow, schedule: out.schedule, kinds: kind_names })
}

/// Refuses, before any work, a cluster where some memory that jobs run in cannot hold one
/// job's inputs: the largest scene block, a generated ray queue with room for what tracing
/// it produces, and the node's films.
fn check_room(
    dcg: &Dcg,
    block_bytes: &[Bytes],
    film_homes: &[MemId],
    requests: &[Request],
    settings: &RenderSettings,
    ray_bytes: u64,
) -> Result<(), RunError> {
    let (largest, block) = block_bytes.iter().enumerate().map(|(i, b)| (b.0, i)).max().unwrap_or((0, 0));
    let job = working_set(requests, settings, ray_bytes);
    let films = films(requests);
    let mut seen = std::collections::HashSet::new();
    for c in dcg.computes() {
        if !seen.insert(c.memory) {
            continue;
        }
        let m = dcg.memory(c.memory);
        let film = if film_homes.contains(&c.memory) { films } else { 0 };
        let need = largest + job + film;
        if m.capacity.0 < need {
            return Err(RunError::Setup(format!(
                "memory `{}` ({}) cannot hold one job's inputs: scene block {block} ({}), a ray queue of {} rays with room for its \
                 results ({}) and the films ({}) need {}; give it at least that (--mem-budget {}MiB), or cut the scene into more blocks",
                m.name,
                m.capacity,
                Bytes(largest),
                queue_rays(requests, settings),
                Bytes(job),
                Bytes(film),
                Bytes(need),
                need.div_ceil(1 << 20)
            )));
        }
    }
    Ok(())
}

/// Caps the cluster's host memory at `budget` (`--mem-budget`). Refused for a cluster with
/// no host memory or several, where one budget would not say which it caps.
pub fn cap_host_memory(spec: &mut ClusterSpec, budget: Bytes) -> Result<(), String> {
    let hosts: Vec<usize> = spec.memories.iter().enumerate().filter(|(_, m)| m.kind == "host").map(|(i, _)| i).collect();
    match hosts[..] {
        [i] => {
            spec.memories[i].capacity = budget;
            Ok(())
        }
        _ => Err(format!(
            "--mem-budget caps the cluster's one host memory, and `{}` has {}: drop --mem-budget and set the capacities in the spec",
            spec.name,
            hosts.len()
        )),
    }
}

/// How many blocks a scene is cut into, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct BlockChoice {
    pub blocks: usize,
    pub why: String,
}

/// The fewest blocks `scene` needs on `spec`: one when the whole scene fits, beside ray
/// queues for four jobs and the films, in every memory that devices run in and that fetches blocks
/// (one that holds the scene holds all of it, however cut); otherwise blocks of at most half
/// that room, so a block can arrive while another is in use. Block bytes are
/// [estimated](estimated_scene_bytes); `render` checks the blocks as built.
pub fn fitting_blocks(scene: &Scene, spec: &ClusterSpec, requests: &[Request], settings: &RenderSettings) -> BlockChoice {
    let tris = scene.mesh.triangles.len();
    if tris == 0 {
        return BlockChoice { blocks: 1, why: "the scene has no triangles".into() };
    }
    let whole = estimated_scene_bytes(scene, settings);
    let est = |n: usize| whole.div_ceil(n as u64);
    let ray_bytes = RAY_BYTES * settings.ray_weight.max(1);
    // Queues wait for other blocks beside the job that runs: room for four jobs' worth (the
    // smallest that rendered without stalling where memory was tight, tests/blocks.rs).
    let need = 4 * working_set(requests, settings, ray_bytes);
    // A memory that holds the scene holds all of it however it is cut: only memories that
    // fetch blocks bound their size.
    let room = spec
        .computes
        .iter()
        .map(|c| &spec.memories[c.memory])
        .filter(|m| !m.holds.iter().any(|h| h == "scene"))
        .map(|m| (m.capacity.0.saturating_sub(need + if m.kind == "host" { films(requests) } else { 0 }), &m.name))
        .min();
    let Some((room, name)) = room else {
        return BlockChoice { blocks: 1, why: "every memory that devices run in holds the whole scene".into() };
    };
    if est(1) <= room {
        return BlockChoice { blocks: 1, why: format!("the scene ({}) fits in `{name}` ({} free for it)", Bytes(est(1)), Bytes(room)) };
    }
    let mut n = (2 * est(1)).div_ceil(room.max(1)) as usize;
    while n < tris && est(n) > room / 2 {
        n += 1;
    }
    let n = n.clamp(2, tris);
    BlockChoice {
        blocks: n,
        why: format!("the scene ({}) does not fit in `{name}` ({} free for it): blocks of about {}", Bytes(est(1)), Bytes(room), Bytes(est(n))),
    }
}

/// What the whole scene as one block holds (triangles, BVH, ids and materials, times the
/// block scale), estimated from a sample of its triangles built as a block, with a tenth more
/// for a partition's imbalance.
pub fn estimated_scene_bytes(scene: &Scene, settings: &RenderSettings) -> u64 {
    let tris = scene.mesh.triangles.len();
    if tris == 0 {
        return 0;
    }
    let sample: Vec<usize> = (0..tris).step_by(tris.div_ceil(8192)).collect();
    let corners: Vec<[Vec3; 3]> = sample.iter().map(|&t| scene.mesh.corners(t)).collect();
    let ids: Vec<u32> = sample.iter().map(|&t| t as u32).collect();
    let materials: Vec<u16> = sample.iter().map(|&t| scene.material_of[t]).collect();
    let per_tri = SceneBlock::from_triangles(0, &corners, &ids, &materials).bytes() as f64 / sample.len() as f64;
    (tris as f64 * per_tri * 1.1 * settings.block_scale.max(1e-9)) as u64
}

/// Rays in the largest queue a tile generates.
fn queue_rays(requests: &[Request], settings: &RenderSettings) -> u64 {
    let max_spp = requests.iter().map(|r| r.spp as u64).max().unwrap_or(1);
    let pixels = requests.iter().map(|r| r.camera.width as u64 * r.camera.height as u64).max().unwrap_or(1);
    (settings.tile.max(1) as u64).min(pixels) * max_spp
}

/// What a job needs besides its block: the largest ray queue, its working copy, and the
/// hits and rays tracing it creates (four times the queue).
fn working_set(requests: &[Request], settings: &RenderSettings, ray_bytes: u64) -> u64 {
    4 * queue_rays(requests, settings) * ray_bytes
}

/// The films of every client on one node.
fn films(requests: &[Request]) -> u64 {
    requests.iter().map(|r| r.camera.width as u64 * r.camera.height as u64 * 24).sum()
}
