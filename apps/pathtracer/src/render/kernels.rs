//! The jobs of Fig. 3 and their CPU kernels. Inputs by position:
//!
//! | kind | inputs | spawns |
//! |---|---|---|
//! | `image-request` | request (movable) | `generate` per tile |
//! | `generate` | tile (movable) | `intersect` per first block, `accumulate` |
//! | `intersect` | block, ray queue | `intersect` (rays going on), `shade` (final hits), `accumulate` |
//! | `shade` | hit queue | `intersect` (bounces), `shadow` (next-event estimation), `accumulate` |
//! | `shadow` | block, shadow queue | `shadow` (rays going on), `accumulate` |
//! | `accumulate` | this node's film of the client (anchored), splats | `flush` of each film once the client has every token |
//! | `flush` | a node's film of the client (anchored) | `compose` of what the film held (the film is cleared) |
//! | `compose` | the client's frame (movable), what films held (merged) | the next frame's `image-request` (streams) |
//!
//! Queues are merged per (kind, block) where they wait; hit queues and splats per client
//! film, films' flushes per client. Each client has a film on every node with compute
//! devices, and splats go to the film of the node where they were made; films never move
//! (Sec. 5.1's framebuffers, kept where they are: what they hold travels to compose), so a
//! streaming client's next frame finds every film at home.

use super::queues::{Partial, PathRay, Rays, ShadowRay, Shadows, Splats, TOKENS_PER_SAMPLE};
use super::sampling::{Draws, cosine_dir, power_heuristic};
use super::top::TopLevel;
use super::{Film, Frame, RenderSettings, Request};
use crate::block::SceneBlock;
use crate::device::tracer::{BatchRay, Tracer};
use crate::scene::{Lights, Material};
use glam::Vec3;
use kairos_runtime::*;
use std::f32::consts::PI;
use std::sync::{Arc, OnceLock};

/// Bytes a ray occupies in a queue (what the timing model and the predictor see): a path
/// ray holds 86, a shadow ray 60, and a merged queue up to 10% more (`queues::append_tight`).
pub const RAY_BYTES: u64 = 96;
/// Bytes of a client's frame request.
pub(super) const REQUEST_BYTES: Bytes = Bytes(16);
/// Whole-path jobs a frame is cut into per compute device, at most (tiles of 16 pixels at least).
const PATH_JOBS_PER_DEVICE: u32 = 32;
/// A splat's declared bytes, and a splat set's besides them.
const SPLAT_BYTES: u64 = 16;
const SPLATS_HEADER: u64 = 32;
/// Offset of secondary ray origins along the normal, and camera rays' near clip.
pub(super) const EPS: f32 = 1e-4;

/// A tile of one client's pixels for `generate`, in the client's frame `frame`.
#[derive(Clone, Debug)]
pub struct Tile {
    pub client: u16,
    pub frame: u32,
    pub first_pixel: u32,
    pub pixels: u32,
}

/// An image request: a client's frame (0 for the first; a streaming client asks for the
/// next when the last is composed).
#[derive(Clone, Copy, Debug)]
pub struct FrameRequest {
    pub client: u16,
    pub frame: u32,
}

/// A streaming client's camera turns this many degrees about its target per frame.
pub const STREAM_ORBIT_DEG: f32 = 1.0;

/// What streaming clients did, counted as frames are composed and splats accumulated.
#[derive(Clone, Debug, Default)]
pub struct StreamStats {
    pub frames_completed: u64,
    /// Samples requested and accumulated over every composed frame.
    pub samples_requested: u64,
    pub samples_accumulated: u64,
    /// Rays shot by every frame (as films receive them); rays whose tracing ended, in every
    /// job (each ray once: equal to `rays` once the run is over) and in jobs that started
    /// inside the measurement window.
    pub rays: u64,
    pub traced: u64,
    pub window_rays: u64,
    /// Clients that have had their first frame composed, and when the last of them had it.
    pub first_frames: usize,
    pub all_first_frames: Option<f64>,
    /// When the measurement window opened, and whether as many frames as clients had been
    /// composed by then (see [`crate::render::Stream`]).
    pub window_open: Option<(f64, bool)>,
}

impl StreamStats {
    /// Whether a job started at `t` is inside the window, opening it at `duration` if it is
    /// still shut then.
    fn in_window(&mut self, st: &crate::render::Stream, t: f64) -> bool {
        if self.window_open.is_none() && t >= st.duration {
            self.window_open = Some((st.duration, false));
        }
        self.window_open.is_some_and(|(o, _)| t >= o && t < o + st.window())
    }

    /// Whether clients still request frames at `t`: until the window closes.
    fn streaming(&self, st: &crate::render::Stream, t: f64) -> bool {
        self.window_open.is_none_or(|(o, _)| t < o + st.window())
    }
}

#[derive(Clone, Copy, Debug)]
pub struct Classes {
    pub rays: DataClassId,
    pub hits: DataClassId,
    pub shadows: DataClassId,
    pub splats: DataClassId,
    pub tiles: DataClassId,
    pub partials: DataClassId,
}

#[derive(Clone, Copy, Debug)]
pub struct Kinds {
    pub image_request: KindId,
    pub generate: KindId,
    /// Whole paths in the one block of a scene that has one (`paths`).
    pub path: KindId,
    pub intersect: KindId,
    pub shade: KindId,
    pub shadow: KindId,
    pub accumulate: KindId,
    pub flush: KindId,
    pub compose: KindId,
}

/// What every kernel shares: the scene's small data, the requests, the block bounds.
pub struct Shared {
    pub materials: Vec<Material>,
    pub lights: Lights,
    pub requests: Vec<Request>,
    pub top: TopLevel,
    pub settings: RenderSettings,
    pub classes: Classes,
    pub kinds: OnceLock<Kinds>,
    pub block_ids: OnceLock<Vec<DataId>>,
    /// Films by client, then by node slot (`node_slot`); each client's frame.
    pub film_ids: Vec<Vec<DataId>>,
    pub frame_ids: Vec<DataId>,
    /// The film slot of each DCG node (`None`: a node without compute devices).
    pub node_slot: Vec<Option<usize>>,
    /// Each client's frame in flight over all its films, and the completion tokens due.
    pub tally: Vec<parking_lot::Mutex<Tally>>,
    pub tokens: Vec<u128>,
    pub request_class: DataClassId,
    pub stats: parking_lot::Mutex<StreamStats>,
    /// Compute devices in the cluster.
    pub devices: usize,
    /// Blocks on GPU devices, for their kernels.
    pub device_blocks: crate::device::tracer::DeviceBlocks,
}

/// A client's frame in flight, over all its films: the completion tokens received, the
/// films (by slot) that received splats of it, and how many partials its compose waits for
/// (films that took none of the frame's work are not flushed: their node sends nothing).
#[derive(Debug)]
pub struct Tally {
    pub closed: u128,
    pub touched: Vec<bool>,
    pub due: u32,
}

impl std::fmt::Debug for Shared {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Shared").field("blocks", &self.top.bounds().len()).field("clients", &self.requests.len()).finish()
    }
}

/// The direction of a camera ray through pixel (x, y), jittered by the sample's numbers.
pub(super) fn camera_dir(cam: &crate::camera::Camera, seed: u64, x: u32, y: u32, sample: u32) -> Vec3 {
    let p = y * cam.width + x;
    let u = Draws::new(seed, p, sample, 0);
    cam.direction(x as f32 + u.uniform(1), y as f32 + u.uniform(2))
}

/// A sample's camera ray, holding all its tokens, not yet at a block.
pub(super) fn camera_ray(client: u16, pixel: u32, sample: u32, origin: Vec3, dir: Vec3) -> PathRay {
    PathRay {
        client,
        pixel,
        sample,
        depth: 1,
        origin,
        dir,
        throughput: Vec3::ONE,
        bsdf_pdf: 0.0,
        at_entry: 0.0,
        at_block: 0,
        hit_t: f32::INFINITY,
        hit_normal: Vec3::ZERO,
        hit_material: 0,
        tokens: TOKENS_PER_SAMPLE,
    }
}

/// What shading a hit gives (`Shared::scatter`).
pub(super) struct Scatter {
    /// Emission seen at the hit, weighted.
    pub emitted: Option<Vec3>,
    /// Next-event estimation: what the light adds if nothing lies on the segment.
    pub light: Option<LightTest>,
    pub bounce: Option<Bounce>,
}

/// A shadow ray: `contribution` counts if nothing lies within `tmax` of `origin` along `dir`.
pub(super) struct LightTest {
    pub origin: Vec3,
    pub dir: Vec3,
    pub tmax: f32,
    pub contribution: Vec3,
}

/// The path's next segment.
pub(super) struct Bounce {
    pub origin: Vec3,
    pub dir: Vec3,
    pub throughput: Vec3,
    pub bsdf_pdf: f32,
    pub depth: u32,
}

/// Splats per client, made as kernels need them.
pub(super) struct SplatSet(Vec<Splats>);

impl SplatSet {
    pub(super) fn new(clients: usize) -> SplatSet {
        SplatSet(vec![Splats::default(); clients])
    }
    pub(super) fn of(&mut self, client: u16) -> &mut Splats {
        &mut self.0[client as usize]
    }
}

impl Shared {
    fn kinds(&self) -> Kinds {
        *self.kinds.get().expect("kinds registered before the run")
    }
    fn blocks(&self) -> &[DataId] {
        self.block_ids.get().expect("blocks added before the run")
    }
    /// Declared bytes per ray in a queue: `RAY_BYTES` times the ray weight.
    pub fn ray_bytes(&self) -> u64 {
        RAY_BYTES * self.weight()
    }
    fn weight(&self) -> u64 {
        self.settings.ray_weight.max(1)
    }
    pub(super) fn max_depth(&self) -> u32 {
        if self.settings.max_depth < 0 { u32::MAX } else { self.settings.max_depth as u32 }
    }

    /// Indices of `at_block` by block, for splitting a queue with `gather`.
    fn by_block(&self, at_block: &[u16], pick: impl Fn(usize) -> bool) -> Vec<Vec<u32>> {
        let mut lists = vec![Vec::new(); self.top.bounds().len()];
        for (i, &b) in at_block.iter().enumerate() {
            if pick(i) {
                lists[b as usize].push(i as u32);
            }
        }
        lists
    }

    /// Queues `rays[idx]` for each block's `intersect`.
    fn emit_rays(&self, ctx: &mut JobCtx, rays: &Rays, lists: Vec<Vec<u32>>) {
        let k = self.kinds();
        for (b, idx) in lists.into_iter().enumerate().filter(|(_, l)| !l.is_empty()) {
            let size = Bytes(idx.len() as u64 * self.ray_bytes());
            let info = DataInfo { name: format!("rays{b}"), class: self.classes.rays, size, merge_key: b as u64, tag: None };
            let q = ctx.create(info, Arc::new(rays.gather(&idx)));
            ctx.spawn(SpawnReq {
                kind: k.intersect,
                inputs: vec![DataRef::Existing(self.blocks()[b]), q],
                after: vec![],
                // Hits and forwarded rays, and the queue's working copy.
                output_estimate: self.output_bound(idx.len() as u64, 3),
            });
        }
    }

    fn emit_hits(&self, ctx: &mut JobCtx, hits: Rays) {
        if hits.is_empty() {
            return;
        }
        let n = hits.len() as u64;
        let size = Bytes(n * self.ray_bytes());
        let info = DataInfo { name: "hits".into(), class: self.classes.hits, size, merge_key: 0, tag: None };
        let q = ctx.create(info, Arc::new(hits));
        ctx.spawn(SpawnReq { kind: self.kinds().shade, inputs: vec![q], after: vec![], output_estimate: self.output_bound(n, 2) });
    }

    /// Queues `shadows[idx]` for each block's `shadow`.
    fn emit_shadows(&self, ctx: &mut JobCtx, shadows: &Shadows, lists: Vec<Vec<u32>>) {
        let k = self.kinds();
        for (b, idx) in lists.into_iter().enumerate().filter(|(_, l)| !l.is_empty()) {
            let size = Bytes(idx.len() as u64 * self.ray_bytes());
            let info = DataInfo { name: format!("shadows{b}"), class: self.classes.shadows, size, merge_key: b as u64, tag: None };
            let q = ctx.create(info, Arc::new(shadows.gather(&idx)));
            ctx.spawn(SpawnReq {
                kind: k.shadow,
                inputs: vec![DataRef::Existing(self.blocks()[b]), q],
                after: vec![],
                // The queue's working copy, and splats.
                output_estimate: self.output_bound(idx.len() as u64, 2),
            });
        }
    }

    /// What a job over `n` rays can create at most: `rays_each` rays per ray (hits,
    /// forwarded, shadow or continued rays) and a splat per ray, in a set per client.
    /// Memory is granted against it, so it must bound what really comes out.
    fn output_bound(&self, n: u64, rays_each: u64) -> Bytes {
        Bytes(rays_each * n * self.ray_bytes() + (n * SPLAT_BYTES + SPLATS_HEADER * self.requests.len() as u64) * self.weight())
    }

    /// Counts `n` rays whose tracing ended in this job (a final hit, an escape, a blocked or
    /// a clear shadow ray) toward the measurement window. Counted where tracing ends, not
    /// where rays are shot (a growing backlog would count as throughput) nor where films
    /// receive them (accumulations are merged and run in bursts).
    pub(super) fn traced(&self, ctx: &JobCtx, n: usize) {
        if n == 0 {
            return;
        }
        let mut stats = self.stats.lock();
        stats.traced += n as u64;
        if self.settings.stream.is_some_and(|st| stats.in_window(&st, ctx.started.0)) {
            stats.window_rays += n as u64;
        }
    }

    pub(super) fn emit_splats(&self, ctx: &mut JobCtx, splats: SplatSet) {
        let k = self.kinds();
        let slot = self.node_slot.get(ctx.node).copied().flatten().expect("jobs run on nodes with compute devices, which have films");
        for (c, s) in splats.0.into_iter().enumerate().filter(|(_, s)| !s.is_empty()) {
            let size = Bytes((s.add.len() as u64 * SPLAT_BYTES + SPLATS_HEADER) * self.weight());
            let info = DataInfo { name: format!("splats{c}"), class: self.classes.splats, size, merge_key: c as u64, tag: None };
            let s = ctx.create(info, Arc::new(s));
            ctx.spawn(SpawnReq {
                kind: k.accumulate,
                inputs: vec![DataRef::Existing(self.film_ids[c][slot]), s],
                after: vec![],
                output_estimate: Bytes::ZERO,
            });
        }
    }

    /// The camera of a client's frame: a streaming client's turns about its target.
    pub(super) fn camera(&self, client: u16, frame: u32) -> std::borrow::Cow<'_, crate::camera::Camera> {
        let base = &self.requests[client as usize].camera;
        match frame {
            0 => std::borrow::Cow::Borrowed(base),
            f => base.orbited(f as f32 * STREAM_ORBIT_DEG).map_or(std::borrow::Cow::Borrowed(base), std::borrow::Cow::Owned),
        }
    }

    /// ImageRequest: a client's frame, cut into tiles for `generate`.
    pub fn image_request(&self, ctx: &mut JobCtx) -> Result<(), String> {
        let FrameRequest { client, frame } = *ctx.input::<FrameRequest>(0);
        let cam = &self.requests[client as usize].camera;
        let (total, tile) = (cam.width * cam.height, self.settings.tile.max(1));
        let spp = self.requests[client as usize].spp as u64;
        let whole = self.blocks().len() == 1;
        // Whole-path jobs are the run's only big work: cut so that every device gets many
        // (the last ones end together), each still far above its setup.
        let tile = if whole { tile.min(total.div_ceil(PATH_JOBS_PER_DEVICE * self.devices.max(1) as u32).max(16)) } else { tile };
        let mut first = 0;
        while first < total {
            let pixels = tile.min(total - first);
            let t = Tile { client, frame, first_pixel: first, pixels };
            let name = format!("tile{client}.{first}");
            if whole {
                // A byte per sample: the measure of its work that the timing model sees.
                let info = DataInfo { name, class: self.classes.tiles, size: Bytes(pixels as u64 * spp), merge_key: 0, tag: None };
                let t = ctx.create(info, Arc::new(t));
                let splats = Bytes((pixels as u64 * SPLAT_BYTES + SPLATS_HEADER) * self.weight());
                ctx.spawn(SpawnReq {
                    kind: self.kinds().path,
                    inputs: vec![DataRef::Existing(self.blocks()[0]), t],
                    after: vec![],
                    output_estimate: splats,
                });
            } else {
                let info = DataInfo { name, class: self.classes.tiles, size: Bytes(16), merge_key: 0, tag: None };
                let t = ctx.create(info, Arc::new(t));
                ctx.spawn(SpawnReq {
                    kind: self.kinds().generate,
                    inputs: vec![t],
                    after: vec![],
                    output_estimate: self.output_bound(pixels as u64 * spp, 1),
                });
            }
            first += pixels;
        }
        ctx.consume(0);
        Ok(())
    }

    /// GenerateRays: camera rays for a tile's pixel samples.
    pub fn generate(&self, ctx: &mut JobCtx) -> Result<(), String> {
        let tile = ctx.input::<Tile>(0).clone();
        let req = &self.requests[tile.client as usize];
        let cam = self.camera(tile.client, tile.frame);
        // Frames of a stream draw other numbers: their samples are numbered on from the last.
        let first_sample = tile.frame.wrapping_mul(req.spp);
        let mut rays = Rays::with_capacity((tile.pixels * req.spp) as usize);
        let mut splats = SplatSet::new(self.requests.len());
        let s = splats.of(tile.client);
        for p in tile.first_pixel..tile.first_pixel + tile.pixels {
            let (x, y) = (p % cam.width, p / cam.width);
            for sample in (0..req.spp).map(|k| first_sample.wrapping_add(k)) {
                if self.max_depth() == 0 {
                    s.finished += 1;
                    s.closed += TOKENS_PER_SAMPLE as u128;
                    continue;
                }
                let dir = camera_dir(&cam, req.seed, x, y, sample);
                s.rays += 1;
                let Some((at_entry, at_block)) = self.top.next(cam.origin, dir, f32::INFINITY, None) else {
                    if let Some(e) = self.escaped(Vec3::ONE, 1, 0.0) {
                        s.add.push((p, e));
                    }
                    s.finished += 1;
                    s.closed += TOKENS_PER_SAMPLE as u128;
                    continue;
                };
                rays.push(PathRay { at_entry, at_block, ..camera_ray(tile.client, p, sample, cam.origin, dir) });
            }
        }
        ctx.consume(0);
        self.traced(ctx, splats.0.iter().map(|s| s.rays as usize).sum::<usize>() - rays.len());
        let lists = self.by_block(&rays.at_block, |_| true);
        self.emit_rays(ctx, &rays, lists);
        self.emit_splats(ctx, splats);
        Ok(())
    }

    /// RayIntersect(block): the nearest hit in this block; rays whose hit cannot be final yet
    /// go on to the next block along them, final hits to shading, misses end.
    pub fn intersect(&self, ctx: &mut JobCtx) -> Result<(), String> {
        let block = ctx.input::<SceneBlock>(0);
        let q = ctx.input::<Rays>(1);
        let mut hits = vec![None; q.len()];
        block.kernel.closest_many(q.len(), |i| (q.origin[i], q.dir[i], EPS, q.hit_t[i]), &mut hits);
        let hits = hits.into_iter().map(|h| h.map(|h| (h.t, h.local))).collect();
        self.intersected(ctx, hits)
    }

    /// RayIntersect(block) on a device that traces batches (a GPU): the queue's rays as one
    /// batch, then as [`Shared::intersect`].
    pub fn intersect_on(&self, ctx: &mut JobCtx, tracer: &mut dyn Tracer) -> Result<(), String> {
        let block = ctx.input::<SceneBlock>(0);
        let q = ctx.input::<Rays>(1);
        let batch: Vec<BatchRay> = (0..q.len()).map(|i| (q.origin[i], q.dir[i], EPS, q.hit_t[i])).collect();
        let hits = tracer.closest(block, &batch)?;
        self.intersected(ctx, hits)
    }

    /// The rest of RayIntersect, given each queued ray's nearest hit in the block (`(t,
    /// local triangle)`, nearer than its hit so far).
    fn intersected(&self, ctx: &mut JobCtx, hits: Vec<Option<(f32, u32)>>) -> Result<(), String> {
        let block = ctx.input::<SceneBlock>(0);
        // The queue with its hits and positions brought up to date, then split by gathering.
        let mut q = ctx.input::<Rays>(1).clone();
        let mut splats = SplatSet::new(self.requests.len());
        let (mut going, mut final_hits) = (vec![false; q.len()], Vec::new());
        for (i, h) in hits.into_iter().enumerate() {
            debug_assert_eq!(q.at_block[i] as usize, block.index);
            let (o, d) = (q.origin[i], q.dir[i]);
            if let Some((t, local)) = h {
                q.hit_t[i] = t;
                q.hit_normal[i] = block.normal(local as usize);
                q.hit_material[i] = block.material[local as usize];
            }
            let t = q.hit_t[i];
            if let Some((e, b)) = self.top.next(o, d, t, Some((q.at_entry[i], q.at_block[i]))).filter(|n| n.0 < t) {
                (q.at_entry[i], q.at_block[i]) = (e, b);
                going[i] = true;
            } else if t.is_finite() {
                final_hits.push(i as u32);
            } else {
                let s = splats.of(q.client[i]);
                if let Some(e) = self.escaped(q.throughput[i], q.depth[i], q.bsdf_pdf[i]) {
                    s.add.push((q.pixel[i], e));
                }
                s.finished += 1;
                s.closed += q.tokens[i] as u128;
            }
        }
        ctx.consume(1);
        self.traced(ctx, going.iter().filter(|g| !**g).count());
        let lists = self.by_block(&q.at_block, |i| going[i]);
        self.emit_rays(ctx, &q, lists);
        self.emit_hits(ctx, q.gather(&final_hits));
        self.emit_splats(ctx, splats);
        Ok(())
    }

    /// Shade: emission, next-event estimation and the bounce of every final hit.
    pub fn shade(&self, ctx: &mut JobCtx) -> Result<(), String> {
        let queue = ctx.input::<Rays>(0);
        let (mut next, mut shadows) = (Rays::with_capacity(queue.len()), Shadows::with_capacity(queue.len()));
        let mut splats = SplatSet::new(self.requests.len());
        for i in 0..queue.len() {
            let mut r = queue.get(i);
            let s = splats.of(r.client);
            let goes_on = self.shade_one(&mut r, &mut next, &mut shadows, s);
            if !goes_on {
                s.finished += 1;
                s.closed += r.tokens as u128;
            }
        }
        ctx.consume(0);
        self.traced(ctx, splats.0.iter().map(|s| s.rays as usize).sum::<usize>() - next.len() - shadows.len());
        let lists = self.by_block(&next.at_block, |_| true);
        self.emit_rays(ctx, &next, lists);
        let lists = self.by_block(&shadows.at_block, |_| true);
        self.emit_shadows(ctx, &shadows, lists);
        self.emit_splats(ctx, splats);
        Ok(())
    }

    /// Shades one hit; returns whether the path goes on (its bounce was queued, holding the
    /// path's remaining tokens; otherwise `r.tokens` is what the path returns).
    fn shade_one(&self, r: &mut PathRay, next: &mut Rays, shadows: &mut Shadows, splats: &mut Splats) -> bool {
        let sc = self.scatter(r);
        if let Some(e) = sc.emitted {
            splats.add.push((r.pixel, e));
            // The splat returns one token, so the film knows to wait for it.
            splats.closed += 1;
            r.tokens -= 1;
        }
        if let Some(l) = sc.light {
            splats.rays += 1;
            match self.top.next(l.origin, l.dir, l.tmax, None) {
                None => {
                    splats.add.push((r.pixel, l.contribution));
                    splats.closed += 1;
                }
                Some((at_entry, at_block)) => shadows.push(ShadowRay {
                    client: r.client,
                    pixel: r.pixel,
                    origin: l.origin,
                    dir: l.dir,
                    tmax: l.tmax,
                    contribution: l.contribution,
                    at_entry,
                    at_block,
                    tokens: 1,
                }),
            }
            r.tokens -= 1;
        }
        let Some(b) = sc.bounce else { return false };
        splats.rays += 1;
        let Some((at_entry, at_block)) = self.top.next(b.origin, b.dir, f32::INFINITY, None) else {
            if let Some(e) = self.escaped(b.throughput, b.depth, b.bsdf_pdf) {
                splats.add.push((r.pixel, e));
            }
            return false;
        };
        debug_assert!(r.tokens > 2, "a path ran out of completion tokens");
        next.push(PathRay {
            depth: b.depth,
            origin: b.origin,
            dir: b.dir,
            throughput: b.throughput,
            bsdf_pdf: b.bsdf_pdf,
            at_entry,
            at_block,
            hit_t: f32::INFINITY,
            hit_normal: Vec3::ZERO,
            hit_material: 0,
            ..*r
        });
        true
    }

    /// What the hit of `r` (its `hit_t`, normal and material) gives: the emission it sees,
    /// a light sample to test for occlusion, and the bounce, each drawn with the numbers of
    /// (pixel, sample, depth) whoever traces it.
    pub(super) fn scatter(&self, r: &PathRay) -> Scatter {
        let mut out = Scatter { emitted: None, light: None, bounce: None };
        let (t, n, m) = (r.hit_t, r.hit_normal, r.hit_material);
        let mat = self.materials[m as usize];
        let x = r.origin + r.dir * t;
        let front = n.dot(r.dir) < 0.0;
        let lights_area = self.lights.area;
        let seed = self.requests[r.client as usize].seed;
        // Emission reached by the camera counts in full; reached by a bounce, it shares the
        // estimate with next-event estimation (multiple importance sampling, power heuristic).
        if front && mat.emission.max_element() > 0.0 {
            let w = if r.depth == 1 {
                1.0
            } else {
                let light_pdf = (1.0 - self.lights.environment_share()) * t * t / (lights_area * (-n.dot(r.dir)));
                power_heuristic(r.bsdf_pdf, light_pdf)
            };
            out.emitted = Some(r.throughput * mat.emission * w);
        }
        let ns = if front { n } else { -n };
        let max_depth = self.max_depth();
        // A one-sided surface (Mitsuba's bare `diffuse`) reflects nothing from its back.
        if r.depth >= max_depth || mat.albedo.max_element() <= 0.0 || !(front || mat.two_sided) {
            return out;
        }
        let u = Draws::new(seed, r.pixel, r.sample, r.depth);
        // Next-event estimation: the environment or a point on the triangles (by area).
        let (u0, u1, u2) = (u.uniform(10), u.uniform(11), u.uniform(12));
        // Shadow rays (and the bounce) leave from just off the surface.
        let origin = x + ns * EPS;
        let env_share = self.lights.environment_share();
        let to_env = env_share >= 1.0 || (env_share > 0.0 && u.uniform(13) < env_share);
        out.light = if to_env {
            // Cosine-weighted about the normal: the environment's density is the bounce's.
            let wi = cosine_dir(ns, u1, u2);
            let cos_x = ns.dot(wi);
            let light_pdf = env_share * cos_x / PI;
            (cos_x > 0.0).then(|| {
                let w = power_heuristic(light_pdf, cos_x / PI);
                let contribution = r.throughput * mat.albedo * (1.0 / PI) * self.lights.environment * (cos_x / light_pdf * w);
                LightTest { origin, dir: wi, tmax: f32::INFINITY, contribution }
            })
        } else {
            self.lights.sample(u0, u1, u2).and_then(|(p, nl, le)| {
                let to = p - x;
                let d2 = to.length_squared();
                let wi = to / d2.sqrt();
                let (cos_x, cos_l) = (ns.dot(wi), -nl.dot(wi));
                (cos_x > 0.0 && cos_l > 0.0 && d2 > 0.0).then(|| {
                    let light_pdf = (1.0 - env_share) * d2 / (lights_area * cos_l);
                    let w = power_heuristic(light_pdf, cos_x / PI);
                    let dist = (p - origin).length();
                    let contribution = r.throughput * mat.albedo * (1.0 / PI) * le * (cos_x / light_pdf * w);
                    LightTest { origin, dir: (p - origin) / dist, tmax: dist * (1.0 - 1e-4), contribution }
                })
            })
        };
        // The bounce is one more segment: its hit's emission still counts.
        if r.depth + 1 > max_depth {
            return out;
        }
        let dir = cosine_dir(ns, u.uniform(20), u.uniform(21));
        let mut throughput = r.throughput * mat.albedo;
        let depth = r.depth + 1;
        if depth >= self.settings.rr_depth {
            let q = throughput.max_element().min(0.95);
            if u.uniform(30) >= q {
                return out;
            }
            throughput /= q;
        }
        if throughput.max_element() <= 0.0 {
            return out;
        }
        let bsdf_pdf = ns.dot(dir).max(0.0) / PI;
        out.bounce = Some(Bounce { origin, dir, throughput, bsdf_pdf, depth });
        out
    }

    /// A path segment that leaves the scene sees the environment: in full from the camera,
    /// shared with next-event estimation (power heuristic) after a bounce sampled with
    /// density `bsdf_pdf`. The caller ends the path, returning its tokens with this splat.
    pub(super) fn escaped(&self, throughput: Vec3, depth: u32, bsdf_pdf: f32) -> Option<Vec3> {
        if !self.lights.has_environment() {
            return None;
        }
        let w = if depth == 1 { 1.0 } else { power_heuristic(bsdf_pdf, self.lights.environment_share() * bsdf_pdf) };
        Some(throughput * self.lights.environment * w)
    }

    /// ShadowIntersect(block): blocked rays end; the others go on, or add their
    /// contribution once past the last block.
    pub fn shadow(&self, ctx: &mut JobCtx) -> Result<(), String> {
        let block = ctx.input::<SceneBlock>(0);
        let q = ctx.input::<Shadows>(1);
        let mut blocked = vec![false; q.len()];
        block.kernel.occluded_many(q.len(), |i| (q.origin[i], q.dir[i], 0.0, q.tmax[i]), &mut blocked);
        self.shadowed(ctx, blocked)
    }

    /// ShadowIntersect(block) on a device that traces batches: the queue as one batch, then
    /// as [`Shared::shadow`].
    pub fn shadow_on(&self, ctx: &mut JobCtx, tracer: &mut dyn Tracer) -> Result<(), String> {
        let block = ctx.input::<SceneBlock>(0);
        let q = ctx.input::<Shadows>(1);
        let batch: Vec<BatchRay> = (0..q.len()).map(|i| (q.origin[i], q.dir[i], 0.0, q.tmax[i])).collect();
        let blocked = tracer.occluded(block, &batch)?;
        self.shadowed(ctx, blocked)
    }

    /// The rest of ShadowIntersect, given whether the block blocks each queued ray.
    fn shadowed(&self, ctx: &mut JobCtx, blocked: Vec<bool>) -> Result<(), String> {
        let mut q = ctx.input::<Shadows>(1).clone();
        let mut splats = SplatSet::new(self.requests.len());
        let mut going = vec![false; q.len()];
        for (i, b) in blocked.into_iter().enumerate() {
            let s = splats.of(q.client[i]);
            if b {
                s.closed += q.tokens[i] as u128;
                continue;
            }
            match self.top.next(q.origin[i], q.dir[i], q.tmax[i], Some((q.at_entry[i], q.at_block[i]))) {
                Some((e, b)) => {
                    (q.at_entry[i], q.at_block[i]) = (e, b);
                    going[i] = true;
                }
                None => {
                    s.add.push((q.pixel[i], q.contribution[i]));
                    s.closed += q.tokens[i] as u128;
                }
            }
        }
        ctx.consume(1);
        self.traced(ctx, going.iter().filter(|g| !**g).count());
        let lists = self.by_block(&q.at_block, |i| going[i]);
        self.emit_shadows(ctx, &q, lists);
        self.emit_splats(ctx, splats);
        Ok(())
    }

    /// Accumulate: adds splats into this node's film of the client (in place: the film is
    /// movable, so accumulations of one film never overlap); when the client's last token
    /// arrives, spawns the compose of all its films.
    pub fn accumulate(&self, ctx: &mut JobCtx) -> Result<(), String> {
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
        if let Some(p) = &self.settings.progress {
            p.fetch_add(splats.finished, std::sync::atomic::Ordering::Relaxed);
        }
        let c = film.client as usize;
        let slot = self.node_slot.get(ctx.node).copied().flatten().expect("a film is on a node with compute devices");
        let (received, flush) = {
            let mut t = self.tally[c].lock();
            t.closed += splats.closed;
            t.touched[slot] = true;
            // Every splat set carries completion tokens, so once all are in, every film that
            // received some splat of the frame is marked: only those are flushed.
            let flush: Vec<usize> = if t.closed == self.tokens[c] && splats.closed > 0 {
                let films: Vec<usize> = (0..t.touched.len()).filter(|&f| t.touched[f]).collect();
                t.due = films.len() as u32;
                t.touched.fill(false);
                films
            } else {
                Vec::new()
            };
            (t.closed, flush)
        };
        if received > self.tokens[c] {
            return Err(format!("client {c} received {received} completion tokens of {}", self.tokens[c]));
        }
        ctx.consume(1);
        let bytes = Bytes(film.sum.len() as u64 * 24);
        ctx.replace(0, Arc::new(film));
        for f in flush {
            ctx.spawn(SpawnReq {
                kind: self.kinds().flush,
                inputs: vec![DataRef::Existing(self.film_ids[c][f])],
                after: vec![],
                output_estimate: bytes,
            });
        }
        Ok(())
    }

    /// Flush: what a node's film of the client holds, for compose; the film is cleared in
    /// place for the client's next frame.
    pub fn flush(&self, ctx: &mut JobCtx) -> Result<(), String> {
        let film = ctx.input::<Film>(0);
        let c = film.client;
        let partial = Partial { sum: film.sum.clone(), finished: film.finished, rays: film.rays, films: 1 };
        let next = film.cleared();
        let size = Bytes(partial.sum.len() as u64 * 24);
        ctx.replace(0, Arc::new(next));
        let info = DataInfo { name: format!("partial{c}"), class: self.classes.partials, size, merge_key: c as u64, tag: None };
        let p = ctx.create(info, Arc::new(partial));
        ctx.spawn(SpawnReq {
            kind: self.kinds().compose,
            inputs: vec![DataRef::Existing(self.frame_ids[c as usize]), p],
            after: vec![],
            // A stream's last compose of a frame creates the client's next request.
            output_estimate: if self.settings.stream.is_some() { REQUEST_BYTES } else { Bytes::ZERO },
        });
        Ok(())
    }

    /// AdditiveCompose: adds what films held into the client's frame; once every film is in,
    /// turns the sums into radiance (the first frame is kept), and a streaming client whose
    /// stream is still on asks for its next frame: a closed loop, one frame in flight per
    /// client.
    pub fn compose(&self, ctx: &mut JobCtx) -> Result<(), String> {
        let mut frame = ctx.input::<Frame>(0).clone();
        frame.acc.append(ctx.input::<Partial>(1));
        ctx.consume(1);
        if frame.acc.films < self.tally[frame.client as usize].lock().due {
            ctx.replace(0, Arc::new(frame));
            return Ok(());
        }
        let (c, index) = (frame.client, frame.index);
        let streaming = {
            let mut st = self.stats.lock();
            st.frames_completed += 1;
            st.samples_requested += frame.acc.sum.len() as u64 * frame.spp as u64;
            st.samples_accumulated += frame.acc.finished;
            st.rays += frame.acc.rays;
            let t = ctx.started.0;
            match self.settings.stream {
                Some(stream) => {
                    if frame.first.is_none() {
                        st.first_frames += 1;
                        if st.first_frames == self.requests.len() {
                            st.all_first_frames = Some(t);
                        }
                    }
                    if st.frames_completed >= self.requests.len() as u64 && st.window_open.is_none() && t < stream.duration {
                        st.window_open = Some((t.max(stream.warmup), true));
                    }
                    st.in_window(&stream, t);
                    st.streaming(&stream, t)
                }
                None => false,
            }
        };
        if frame.first.is_none() {
            let k = 1.0 / frame.spp.max(1) as f64;
            frame.first = Some(frame.acc.sum.iter().map(|s| [(s[0] * k) as f32, (s[1] * k) as f32, (s[2] * k) as f32]).collect());
        }
        frame.clear_for(index + 1);
        ctx.replace(0, Arc::new(frame));
        if !streaming {
            return Ok(());
        }
        self.tally[c as usize].lock().closed = 0;
        let info = DataInfo { name: format!("request{c}.{}", index + 1), class: self.request_class, size: REQUEST_BYTES, merge_key: 0, tag: None };
        let r = ctx.create(info, Arc::new(FrameRequest { client: c, frame: index + 1 }));
        ctx.spawn(SpawnReq { kind: self.kinds().image_request, inputs: vec![r], after: vec![], output_estimate: Bytes(64) });
        Ok(())
    }
}
