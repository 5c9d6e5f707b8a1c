//! Whole paths in one job. When one block holds the whole scene a path never leaves it, so
//! the wavefront's round trips (intersect → shade → shadow → intersect, each a job the
//! scheduler places) buy nothing: a `path` job traces its tile's samples from the camera to
//! their end, with the numbers and shading of the wavefront jobs (`Shared::scatter`), so the
//! image is the same, and sends the film one splat per pixel.

use super::Shared;
use super::kernels::{EPS, Tile, camera_dir, camera_ray};
use super::queues::{PathRay, Splats, TOKENS_PER_SAMPLE};
use crate::block::SceneBlock;
use crate::device::tracer::{BatchRay, Tracer};
use glam::DVec3;
use kairos_runtime::JobCtx;

impl Shared {
    /// TracePaths(block, tile): every sample of the tile, traced to its end in the block.
    pub fn paths(&self, ctx: &mut JobCtx) -> Result<(), String> {
        let block = ctx.input::<SceneBlock>(0);
        let tile = ctx.input::<Tile>(1).clone();
        let req = &self.requests[tile.client as usize];
        let cam = self.camera(tile.client, tile.frame);
        // Frames of a stream draw other numbers: their samples are numbered on from the last.
        let first_sample = tile.frame.wrapping_mul(req.spp);
        let mut s = Splats::default();
        s.add.reserve(tile.pixels as usize);
        let samples = tile.pixels as u64 * req.spp as u64;
        s.finished = samples;
        s.closed = samples as u128 * TOKENS_PER_SAMPLE as u128;
        for p in tile.first_pixel..tile.first_pixel + tile.pixels {
            if self.max_depth() == 0 {
                break;
            }
            let (x, y) = (p % cam.width, p / cam.width);
            let mut sum = DVec3::ZERO;
            for sample in (0..req.spp).map(|k| first_sample.wrapping_add(k)) {
                let dir = camera_dir(&cam, req.seed, x, y, sample);
                s.rays += 1;
                let mut r = camera_ray(tile.client, p, sample, cam.origin, dir);
                loop {
                    let Some(h) = block.kernel.closest(r.origin, r.dir, EPS, f32::INFINITY) else {
                        if let Some(e) = self.escaped(r.throughput, r.depth, r.bsdf_pdf) {
                            sum += e.as_dvec3();
                        }
                        break;
                    };
                    r.hit_t = h.t;
                    r.hit_normal = block.normal(h.local as usize);
                    r.hit_material = block.material[h.local as usize];
                    let sc = self.scatter(&r);
                    if let Some(e) = sc.emitted {
                        sum += e.as_dvec3();
                    }
                    if let Some(l) = sc.light {
                        s.rays += 1;
                        if !block.kernel.occluded(l.origin, l.dir, 0.0, l.tmax) {
                            sum += l.contribution.as_dvec3();
                        }
                    }
                    let Some(b) = sc.bounce else { break };
                    s.rays += 1;
                    r = PathRay {
                        depth: b.depth,
                        origin: b.origin,
                        dir: b.dir,
                        throughput: b.throughput,
                        bsdf_pdf: b.bsdf_pdf,
                        hit_t: f32::INFINITY,
                        ..r
                    };
                }
            }
            if sum != DVec3::ZERO {
                s.add.push((p, sum.as_vec3()));
            }
        }
        ctx.consume(1);
        self.traced(ctx, s.rays as usize);
        let mut set = super::kernels::SplatSet::new(self.requests.len());
        *set.of(tile.client) = s;
        self.emit_splats(ctx, set);
        Ok(())
    }

    /// TracePaths on a device that traces batches (a GPU): the tile's samples advance
    /// together, a bounce at a time, each bounce's rays and then its shadow rays traced as
    /// one batch, and shaded here with the numbers of (pixel, sample, depth). The same
    /// image as [`Shared::paths`] where the tracer finds the same hits, up to the order in
    /// which a pixel's contributions are summed.
    pub fn paths_on(&self, ctx: &mut JobCtx, tracer: &mut dyn Tracer) -> Result<(), String> {
        let block = ctx.input::<SceneBlock>(0);
        let tile = ctx.input::<Tile>(1).clone();
        let req = &self.requests[tile.client as usize];
        let cam = self.camera(tile.client, tile.frame);
        let first_sample = tile.frame.wrapping_mul(req.spp);
        let mut s = Splats::default();
        let samples = tile.pixels as u64 * req.spp as u64;
        s.finished = samples;
        s.closed = samples as u128 * TOKENS_PER_SAMPLE as u128;
        let mut sums = vec![DVec3::ZERO; tile.pixels as usize];
        // (pixel of the tile, its ray)
        let mut live: Vec<(u32, PathRay)> = Vec::new();
        if self.max_depth() != 0 {
            live.reserve(samples as usize);
            for p in tile.first_pixel..tile.first_pixel + tile.pixels {
                let (x, y) = (p % cam.width, p / cam.width);
                for sample in (0..req.spp).map(|k| first_sample.wrapping_add(k)) {
                    let dir = camera_dir(&cam, req.seed, x, y, sample);
                    live.push((p - tile.first_pixel, camera_ray(tile.client, p, sample, cam.origin, dir)));
                }
            }
        }
        s.rays += live.len() as u64;
        while !live.is_empty() {
            let batch: Vec<BatchRay> = live.iter().map(|(_, r)| (r.origin, r.dir, EPS, f32::INFINITY)).collect();
            let hits = tracer.closest(block, &batch)?;
            let (mut next, mut lights) = (Vec::new(), Vec::new());
            for ((px, mut r), h) in live.into_iter().zip(hits) {
                let Some((t, local)) = h else {
                    if let Some(e) = self.escaped(r.throughput, r.depth, r.bsdf_pdf) {
                        sums[px as usize] += e.as_dvec3();
                    }
                    continue;
                };
                r.hit_t = t;
                r.hit_normal = block.normal(local as usize);
                r.hit_material = block.material[local as usize];
                let sc = self.scatter(&r);
                if let Some(e) = sc.emitted {
                    sums[px as usize] += e.as_dvec3();
                }
                if let Some(l) = sc.light {
                    lights.push((px, l));
                }
                if let Some(b) = sc.bounce {
                    let hit_t = f32::INFINITY;
                    next.push((
                        px,
                        PathRay { depth: b.depth, origin: b.origin, dir: b.dir, throughput: b.throughput, bsdf_pdf: b.bsdf_pdf, hit_t, ..r },
                    ));
                }
            }
            s.rays += (lights.len() + next.len()) as u64;
            let batch: Vec<BatchRay> = lights.iter().map(|(_, l)| (l.origin, l.dir, 0.0, l.tmax)).collect();
            let blocked = tracer.occluded(block, &batch)?;
            for ((px, l), b) in lights.into_iter().zip(blocked) {
                if !b {
                    sums[px as usize] += l.contribution.as_dvec3();
                }
            }
            live = next;
        }
        s.add = sums.iter().enumerate().filter(|(_, v)| **v != DVec3::ZERO).map(|(i, v)| (tile.first_pixel + i as u32, v.as_vec3())).collect();
        ctx.consume(1);
        self.traced(ctx, s.rays as usize);
        let mut set = super::kernels::SplatSet::new(self.requests.len());
        *set.of(tile.client) = s;
        self.emit_splats(ctx, set);
        Ok(())
    }
}
