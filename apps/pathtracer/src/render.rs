//! Path tracing as jobs on the runtime (Fig. 3): every ray batch is a job the scheduler
//! placed. `generate` turns a tile of pixel samples into camera rays; `intersect(block)`
//! traces a block's ray queue, forwards rays whose hit cannot be final yet to the next block
//! along them, and shades final hits (next-event estimation, cosine-weighted bounce,
//! Russian roulette); `shadow(block)` traces shadow rays block by block; `accumulate` adds
//! contributions into the film.
//!
//! Rays visit the blocks their path crosses in order of entry distance; a hit is final once
//! no later block can be entered before it. Random numbers are keyed by (pixel, sample,
//! depth, purpose), so the image does not depend on scheduling, blocks or devices.

use crate::block::SceneBlock;
use crate::camera::Camera;
use crate::partition::partition;
use crate::scene::{Lights, Material, Scene};
use glam::Vec3;
use kairos_runtime::*;
use std::sync::Arc;

/// Bytes a ray occupies in a queue (what the timing model sees).
pub const RAY_BYTES: u64 = 96;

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
    /// Counts samples whose paths have ended, as the film receives them (for progress bars).
    pub progress: Option<Arc<std::sync::atomic::AtomicU64>>,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings { spp: 16, max_depth: 5, rr_depth: 5, blocks: 8, seed: 0, tile: 4096, progress: None }
    }
}

#[derive(Clone, Copy, Debug)]
struct PathRay {
    pixel: u32,
    sample: u32,
    /// Segments traced so far, this one included.
    depth: u32,
    origin: Vec3,
    dir: Vec3,
    throughput: Vec3,
    /// Solid-angle density with which the last bounce chose this direction (0 for camera
    /// rays), for weighting emission it hits against next-event estimation.
    bsdf_pdf: f32,
    /// The block the ray is at, with its entry distance: blocks are visited in order of
    /// (entry, index), the next one found from the bounds when needed.
    at: (f32, u16),
    /// The nearest hit so far: distance, shading normal (unflipped), material.
    best: Option<(f32, Vec3, u16)>,
}

#[derive(Clone, Copy, Debug)]
struct ShadowRay {
    pixel: u32,
    origin: Vec3,
    dir: Vec3,
    tmax: f32,
    contribution: Vec3,
    at: (f32, u16),
}

#[derive(Clone, Debug)]
struct Tile {
    first_pixel: u32,
    pixels: u32,
}

/// Per-pixel sums of contributions (f64: summation order changes only the last bits), and
/// the count of paths that have ended, each exactly once, and of rays shot.
#[derive(Clone, Debug)]
pub struct Film {
    pub width: u32,
    pub height: u32,
    pub sum: Vec<[f64; 3]>,
    pub finished: u64,
    pub rays: u64,
}

/// What jobs send the film: contributions, paths that ended, rays shot.
#[derive(Clone, Debug, Default)]
struct Splats {
    add: Vec<(u32, Vec3)>,
    finished: u64,
    rays: u64,
}

fn merge_splats(parts: Vec<Payload>) -> Payload {
    let mut it = parts.into_iter();
    let Some(first) = it.next() else { return Arc::new(Splats::default()) };
    let first = first.downcast::<Splats>().expect("splats");
    let mut all = Arc::try_unwrap(first).unwrap_or_else(|shared| (*shared).clone());
    for p in it {
        let s = p.downcast_ref::<Splats>().expect("splats");
        all.add.extend_from_slice(&s.add);
        all.finished += s.finished;
        all.rays += s.rays;
    }
    Arc::new(all)
}

/// A rendered image, linear radiance, row 0 at the top.
#[derive(Clone, Debug)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<[f32; 3]>,
}

fn uniform(seed: u64, pixel: u32, sample: u32, depth: u32, purpose: u64) -> f32 {
    rng::unit_f64(rng::hash(&[seed, pixel as u64, sample as u64, depth as u64, purpose])) as f32
}

/// The block the ray enters next after `after` (an (entry, index) pair; `None`: the first),
/// in order of entry distance then index, among those it crosses before `tmax`.
fn next_block(blocks: &[(Vec3, Vec3)], origin: Vec3, dir: Vec3, tmax: f32, after: Option<(f32, u16)>) -> Option<(f32, u16)> {
    let inv = dir.recip();
    let later = |c: (f32, u16)| after.is_none_or(|a| c.0.total_cmp(&a.0).then(c.1.cmp(&a.1)).is_gt());
    let mut best: Option<(f32, u16)> = None;
    for (i, &(lo, hi)) in blocks.iter().enumerate() {
        let t0 = (lo - origin) * inv;
        let t1 = (hi - origin) * inv;
        let near = t0.min(t1).max_element().max(0.0);
        let far = t0.max(t1).min_element().min(tmax);
        let c = (near, i as u16);
        if near <= far && later(c) && best.is_none_or(|b| c.0.total_cmp(&b.0).then(c.1.cmp(&b.1)).is_lt()) {
            best = Some(c);
        }
    }
    best
}

/// Veach's power heuristic for a sample drawn with density `a` against one with `b`.
fn power_heuristic(a: f32, b: f32) -> f32 {
    let (a2, b2) = (a * a, b * b);
    if a2 + b2 > 0.0 { a2 / (a2 + b2) } else { 0.0 }
}

/// Cosine-weighted direction around `n`.
fn cosine_dir(n: Vec3, u1: f32, u2: f32) -> Vec3 {
    let (t, b) = n.any_orthonormal_pair();
    let r = u1.sqrt();
    let phi = std::f32::consts::TAU * u2;
    (t * (r * phi.cos()) + b * (r * phi.sin()) + n * (1.0 - u1).max(0.0).sqrt()).normalize()
}

/// What kernels share: the scene-wide small data (materials, lights, camera, block bounds).
struct Shared {
    scene: SceneView,
    bounds: Vec<(Vec3, Vec3)>,
    settings: RenderSettings,
    classes: Classes,
    kinds: std::sync::OnceLock<Kinds>,
    block_ids: std::sync::OnceLock<Vec<DataId>>,
}

#[derive(Clone, Copy)]
struct Classes {
    rays: DataClassId,
    shadows: DataClassId,
    splats: DataClassId,
}

#[derive(Clone, Copy)]
struct Kinds {
    intersect: KindId,
    shadow: KindId,
    accumulate: KindId,
}

const EPS: f32 = 1e-4;

impl Shared {
    fn kinds(&self) -> Kinds {
        *self.kinds.get().expect("kinds registered before the run")
    }
    fn blocks(&self) -> &[DataId] {
        self.block_ids.get().expect("blocks added before the run")
    }
    fn max_depth(&self) -> u32 {
        if self.settings.max_depth < 0 { u32::MAX } else { self.settings.max_depth as u32 }
    }

    /// Sends rays to their blocks' queues and shadow rays to theirs, and splats to the film.
    fn emit(&self, ctx: &mut JobCtx, rays: Vec<PathRay>, shadows: Vec<ShadowRay>, splats: Splats) {
        let k = self.kinds();
        self.queue_by_block(ctx, rays, |r| r.at.1, "rays", self.classes.rays, k.intersect, 2);
        self.queue_by_block(ctx, shadows, |r| r.at.1, "shadows", self.classes.shadows, k.shadow, 1);
        if !splats.add.is_empty() || splats.finished > 0 || splats.rays > 0 {
            let size = Bytes(splats.add.len() as u64 * 16 + 16);
            let info = DataInfo { name: "splats".into(), class: self.classes.splats, size, merge_key: 0, tag: None };
            let s = ctx.create(info, Arc::new(splats));
            ctx.spawn(SpawnReq { kind: k.accumulate, inputs: vec![DataRef::Existing(FILM), s], after: vec![], output_estimate: Bytes::ZERO });
        }
    }

    /// One queue per block for `items`, each the input of a `kind` job on that block, whose
    /// output is estimated at `out_factor` times the queue.
    #[allow(clippy::too_many_arguments)]
    fn queue_by_block<T: Send + Sync + 'static>(
        &self,
        ctx: &mut JobCtx,
        items: Vec<T>,
        block: impl Fn(&T) -> u16,
        name: &str,
        class: DataClassId,
        kind: KindId,
        out_factor: u64,
    ) {
        let mut by_block: Vec<Vec<T>> = (0..self.bounds.len()).map(|_| Vec::new()).collect();
        for r in items {
            let b = block(&r) as usize;
            by_block[b].push(r);
        }
        for (b, rs) in by_block.into_iter().enumerate() {
            if rs.is_empty() {
                continue;
            }
            let size = Bytes(rs.len() as u64 * RAY_BYTES);
            let info = DataInfo { name: format!("{name}{b}"), class, size, merge_key: b as u64, tag: None };
            let q = ctx.create(info, Arc::new(rs));
            ctx.spawn(SpawnReq {
                kind,
                inputs: vec![DataRef::Existing(self.blocks()[b]), q],
                after: vec![],
                output_estimate: Bytes(size.0 * out_factor),
            });
        }
    }

    fn generate(&self, ctx: &mut JobCtx) -> Result<(), String> {
        let tile = ctx.input::<Tile>(0).clone();
        let cam = &self.scene.camera;
        let mut rays = Vec::new();
        let mut splats = Splats::default();
        for p in tile.first_pixel..tile.first_pixel + tile.pixels {
            let (x, y) = (p % cam.width, p / cam.width);
            for s in 0..self.settings.spp {
                if self.max_depth() == 0 {
                    splats.finished += 1;
                    continue;
                }
                let px = x as f32 + uniform(self.settings.seed, p, s, 0, 1);
                let py = y as f32 + uniform(self.settings.seed, p, s, 0, 2);
                let dir = cam.direction(px, py);
                splats.rays += 1;
                let Some(at) = next_block(&self.bounds, cam.origin, dir, f32::INFINITY, None) else {
                    splats.finished += 1;
                    continue;
                };
                rays.push(PathRay { pixel: p, sample: s, depth: 1, origin: cam.origin, dir, throughput: Vec3::ONE, bsdf_pdf: 0.0, at, best: None });
            }
        }
        ctx.consume(0);
        self.emit(ctx, rays, Vec::new(), splats);
        Ok(())
    }

    fn intersect(&self, ctx: &mut JobCtx) -> Result<(), String> {
        let block = ctx.input::<SceneBlock>(0);
        let (mut next, mut shadows, mut splats) = (Vec::new(), Vec::new(), Splats::default());
        for mut r in ctx.input::<Vec<PathRay>>(1).iter().copied() {
            debug_assert_eq!(r.at.1 as usize, block.index);
            let tmax = r.best.map_or(f32::INFINITY, |b| b.0);
            if let Some(h) = block.kernel.closest(r.origin, r.dir, EPS, tmax) {
                r.best = Some((h.t, block.normal[h.local as usize], block.material[h.local as usize]));
            }
            let best_t = r.best.map_or(f32::INFINITY, |b| b.0);
            if let Some(n) = next_block(&self.bounds, r.origin, r.dir, best_t, Some(r.at)).filter(|n| n.0 < best_t) {
                r.at = n;
                next.push(r);
                continue;
            }
            let goes_on = match r.best {
                Some((t, n, m)) => self.shade(&r, t, n, m, &mut next, &mut shadows, &mut splats),
                None => false,
            };
            if !goes_on {
                splats.finished += 1;
            }
        }
        ctx.consume(1);
        self.emit(ctx, next, shadows, splats);
        Ok(())
    }

    /// Shades a final hit; returns whether the path goes on (a bounce was queued).
    #[allow(clippy::too_many_arguments)]
    fn shade(&self, r: &PathRay, t: f32, n: Vec3, m: u16, next: &mut Vec<PathRay>, shadows: &mut Vec<ShadowRay>, splats: &mut Splats) -> bool {
        let mat = self.scene.materials[m as usize];
        let x = r.origin + r.dir * t;
        let front = n.dot(r.dir) < 0.0;
        let lights_area = self.scene.lights.area;
        // Emission reached by the camera counts in full; reached by a bounce, it shares the
        // estimate with next-event estimation (multiple importance sampling, power heuristic).
        if front && mat.emission.max_element() > 0.0 {
            let w = if r.depth == 1 {
                1.0
            } else {
                let light_pdf = t * t / (lights_area * (-n.dot(r.dir)));
                power_heuristic(r.bsdf_pdf, light_pdf)
            };
            splats.add.push((r.pixel, r.throughput * mat.emission * w));
        }
        let ns = if front { n } else { -n };
        let max_depth = self.max_depth();
        // A one-sided surface (Mitsuba's bare `diffuse`) reflects nothing from its back.
        if r.depth >= max_depth || mat.albedo.max_element() <= 0.0 || !(front || mat.two_sided) {
            return false;
        }
        let seed = self.settings.seed;
        // Next-event estimation: one point on the lights, by area.
        let (u0, u1, u2) = (
            uniform(seed, r.pixel, r.sample, r.depth, 10),
            uniform(seed, r.pixel, r.sample, r.depth, 11),
            uniform(seed, r.pixel, r.sample, r.depth, 12),
        );
        if let Some((p, nl, le)) = self.scene.lights.sample(u0, u1, u2) {
            let to = p - x;
            let d2 = to.length_squared();
            let wi = to / d2.sqrt();
            let (cos_x, cos_l) = (ns.dot(wi), -nl.dot(wi));
            if cos_x > 0.0 && cos_l > 0.0 && d2 > 0.0 {
                let light_pdf = d2 / (lights_area * cos_l);
                let w = power_heuristic(light_pdf, cos_x / std::f32::consts::PI);
                let contribution = r.throughput * mat.albedo * (1.0 / std::f32::consts::PI) * le * (cos_x / light_pdf * w);
                let origin = x + ns * EPS;
                let dist = (p - origin).length();
                let dir = (p - origin) / dist;
                let tmax = dist * (1.0 - 1e-4);
                splats.rays += 1;
                match next_block(&self.bounds, origin, dir, tmax, None) {
                    None => splats.add.push((r.pixel, contribution)),
                    Some(at) => shadows.push(ShadowRay { pixel: r.pixel, origin, dir, tmax, contribution, at }),
                }
            }
        }
        // The bounce is one more segment: its hit's emission still counts.
        if r.depth + 1 > max_depth {
            return false;
        }
        let dir = cosine_dir(ns, uniform(seed, r.pixel, r.sample, r.depth, 20), uniform(seed, r.pixel, r.sample, r.depth, 21));
        let mut throughput = r.throughput * mat.albedo;
        let depth = r.depth + 1;
        if depth >= self.settings.rr_depth {
            let q = throughput.max_element().min(0.95);
            if uniform(seed, r.pixel, r.sample, r.depth, 30) >= q {
                return false;
            }
            throughput /= q;
        }
        if throughput.max_element() <= 0.0 {
            return false;
        }
        let origin = x + ns * EPS;
        splats.rays += 1;
        let Some(at) = next_block(&self.bounds, origin, dir, f32::INFINITY, None) else {
            return false;
        };
        let bsdf_pdf = ns.dot(dir).max(0.0) / std::f32::consts::PI;
        next.push(PathRay { pixel: r.pixel, sample: r.sample, depth, origin, dir, throughput, bsdf_pdf, at, best: None });
        true
    }

    fn shadow(&self, ctx: &mut JobCtx) -> Result<(), String> {
        let block = ctx.input::<SceneBlock>(0);
        let (mut next, mut splats) = (Vec::new(), Splats::default());
        for mut r in ctx.input::<Vec<ShadowRay>>(1).iter().copied() {
            if block.kernel.occluded(r.origin, r.dir, 0.0, r.tmax) {
                continue;
            }
            match next_block(&self.bounds, r.origin, r.dir, r.tmax, Some(r.at)) {
                Some(n) => {
                    r.at = n;
                    next.push(r);
                }
                None => splats.add.push((r.pixel, r.contribution)),
            }
        }
        ctx.consume(1);
        self.emit(ctx, Vec::new(), next, splats);
        Ok(())
    }
}

/// The film's data id: the first block added to a render's runtime.
const FILM: DataId = DataId(0);

fn accumulate(ctx: &mut JobCtx, progress: Option<&std::sync::atomic::AtomicU64>) -> Result<(), String> {
    let mut film = ctx.input::<Film>(0).clone();
    let splats = ctx.input::<Splats>(1);
    for &(p, c) in &splats.add {
        let s = &mut film.sum[p as usize];
        for k in 0..3 {
            s[k] += c[k] as f64;
        }
    }
    film.finished += splats.finished;
    film.rays += splats.rays;
    if let Some(p) = progress {
        p.fetch_add(splats.finished, std::sync::atomic::Ordering::Relaxed);
    }
    ctx.consume(1);
    // The film is updated in place: a new payload under the same id.
    ctx.replace(0, Arc::new(film));
    Ok(())
}

/// What a render produced.
#[derive(Debug)]
pub struct Rendered {
    pub image: Image,
    pub report: Report,
    /// Chrome/Perfetto trace of planned and actual timelines.
    pub trace: serde_json::Value,
}

/// What kernels need of a scene besides its blocks.
#[derive(Clone, Debug)]
pub struct SceneView {
    pub materials: Vec<Material>,
    pub lights: Lights,
    pub camera: Camera,
}

/// Renders `scene`, partitioned into `settings.blocks` blocks in memory, on the cluster
/// `spec` with `opts`.
pub fn render(scene: Scene, settings: RenderSettings, spec: &ClusterSpec, registry: &Registry, opts: &RunOptions) -> Result<Rendered, RunError> {
    let parts = partition(&scene.mesh, settings.blocks.max(1));
    let blocks = parts.iter().enumerate().map(|(i, p)| SceneBlock::build(&scene, i, p)).collect();
    let view = SceneView { materials: scene.materials, lights: scene.lights, camera: scene.camera };
    render_blocks(view, blocks, settings, spec, registry, opts)
}

/// Renders a scene already in blocks (built in memory or read from a block store).
pub fn render_blocks(
    scene: SceneView,
    blocks: Vec<SceneBlock>,
    settings: RenderSettings,
    spec: &ClusterSpec,
    registry: &Registry,
    opts: &RunOptions,
) -> Result<Rendered, RunError> {
    let mut rt = Runtime::new(spec);
    let (w, h) = (scene.camera.width, scene.camera.height);
    let film_class = rt.add_data_class(DataClass { name: "film".into(), semantics: Semantics::Movable, merge: None });
    let home =
        *rt.dcg().holders("scene").first().ok_or_else(|| {
            RunError::Setup(format!("no memory of cluster `{}` holds data set `scene`: add `holds = [\"scene\"]` to one", spec.name))
        })?;
    let film = Film { width: w, height: h, sum: vec![[0.0; 3]; (w * h) as usize], finished: 0, rays: 0 };
    let film_bytes = Bytes(w as u64 * h as u64 * 24);
    let film_id =
        rt.add_data(DataInfo { name: "film".into(), class: film_class, size: film_bytes, merge_key: 0, tag: None }, Arc::new(film), &[home]);
    assert_eq!(film_id, FILM, "the film is the first block");
    let rays = rt.add_data_class(DataClass { name: "rays".into(), semantics: Semantics::Mergeable, merge: Some(Arc::new(merge_vec::<PathRay>)) });
    let shadows =
        rt.add_data_class(DataClass { name: "shadow-rays".into(), semantics: Semantics::Mergeable, merge: Some(Arc::new(merge_vec::<ShadowRay>)) });
    let splats = rt.add_data_class(DataClass { name: "splats".into(), semantics: Semantics::Mergeable, merge: Some(Arc::new(merge_splats)) });
    let tiles = rt.add_data_class(DataClass { name: "tile".into(), semantics: Semantics::Movable, merge: None });
    let scene_class = rt.add_data_class(DataClass { name: "block".into(), semantics: Semantics::Replicable, merge: None });

    let bounds: Vec<(Vec3, Vec3)> = blocks.iter().map(|b| (b.kernel.lo, b.kernel.hi)).collect();
    let shared = Arc::new(Shared {
        scene,
        bounds,
        settings: settings.clone(),
        classes: Classes { rays, shadows, splats },
        kinds: Default::default(),
        block_ids: Default::default(),
    });
    let mut ids = Vec::new();
    for (i, b) in blocks.into_iter().enumerate() {
        debug_assert_eq!(b.index, i);
        let info = DataInfo { name: format!("block{i}"), class: scene_class, size: Bytes(b.bytes()), merge_key: 0, tag: Some("scene".into()) };
        ids.push(rt.add_tagged(info, Arc::new(b))?);
    }
    let _ = shared.block_ids.set(ids);
    let backends: Vec<String> = vec!["cpu".into(), "empty".into()];
    // Costs on the reference core: ~1 µs per ray through a block, per shadow ray, per splat.
    let per_ray = 1e-6 / RAY_BYTES as f64;
    let s1 = shared.clone();
    let generate = rt.add_kind(JobKind {
        name: "generate".into(),
        backends: backends.clone(),
        host: Arc::new(move |c: &mut JobCtx| s1.generate(c)),
        cost: ExecParams { setup: Seconds(2e-5), per_byte: vec![1e-6] },
    });
    let s2 = shared.clone();
    let intersect = rt.add_kind(JobKind {
        name: "intersect".into(),
        backends: backends.clone(),
        host: Arc::new(move |c: &mut JobCtx| s2.intersect(c)),
        cost: ExecParams { setup: Seconds(2e-5), per_byte: vec![0.0, per_ray] },
    });
    let s3 = shared.clone();
    let shadow = rt.add_kind(JobKind {
        name: "shadow".into(),
        backends: backends.clone(),
        host: Arc::new(move |c: &mut JobCtx| s3.shadow(c)),
        cost: ExecParams { setup: Seconds(2e-5), per_byte: vec![0.0, per_ray * 0.5] },
    });
    let progress = settings.progress.clone();
    let accumulate = rt.add_kind(JobKind {
        name: "accumulate".into(),
        backends,
        host: Arc::new(move |c: &mut JobCtx| accumulate(c, progress.as_deref())),
        cost: ExecParams { setup: Seconds(1e-5), per_byte: vec![1e-10, 1e-8] },
    });
    let _ = shared.kinds.set(Kinds { intersect, shadow, accumulate });

    let tile = settings.tile.max(1);
    let mut first = 0;
    while first < w * h {
        let pixels = tile.min(w * h - first);
        let size = Bytes(pixels as u64 * settings.spp as u64);
        let t = rt.add_data(
            DataInfo { name: format!("tile{first}"), class: tiles, size: Bytes(16), merge_key: 0, tag: None },
            Arc::new(Tile { first_pixel: first, pixels }),
            &[home],
        );
        rt.submit(JobSpec { kind: generate, inputs: vec![t], output_estimate: Bytes(size.0 * RAY_BYTES), ..Default::default() });
        first += pixels;
    }
    let kind_names: Vec<String> = rt.kinds().iter().map(|k| k.name.clone()).collect();
    let dcg = rt.dcg().clone();
    let out = rt.run(registry, opts)?;
    let trace = kairos_runtime::trace::chrome_trace(&dcg, &out.schedule, &kind_names);
    let film = out.payload(FILM).ok_or_else(|| RunError::Internal("the film is nowhere at the end of the run".into()))?;
    let film = film.downcast_ref::<Film>().ok_or_else(|| RunError::Internal("the film block holds something else".into()))?;
    let k = 1.0 / settings.spp.max(1) as f64;
    let rgb = film.sum.iter().map(|s| [(s[0] * k) as f32, (s[1] * k) as f32, (s[2] * k) as f32]).collect();
    let mut report = out.report;
    let samples = w as u64 * h as u64 * settings.spp as u64;
    report.app.insert("samples_requested".into(), samples.into());
    report.app.insert("samples_accumulated".into(), film.finished.into());
    report.app.insert("rays".into(), film.rays.into());
    let per_s = if report.makespan_s > 0.0 { film.rays as f64 / report.makespan_s } else { 0.0 };
    report.app.insert("rays_per_s".into(), per_s.into());
    Ok(Rendered { image: Image { width: w, height: h, rgb }, report, trace })
}

/// Appends the later parts to the first, reusing the first's buffer when nobody else holds it.
fn merge_vec<T: Clone + Send + Sync + 'static>(parts: Vec<Payload>) -> Payload {
    let mut it = parts.into_iter();
    let Some(first) = it.next() else { return Arc::new(Vec::<T>::new()) };
    let first = first.downcast::<Vec<T>>().expect("mergeable blocks of one class hold one type");
    let mut all = Arc::try_unwrap(first).unwrap_or_else(|shared| (*shared).clone());
    for p in it {
        all.extend_from_slice(p.downcast_ref::<Vec<T>>().expect("mergeable blocks of one class hold one type"));
    }
    Arc::new(all)
}
