//! Whole paths in one job. When one block holds the whole scene a path never leaves it, so
//! the wavefront's round trips (intersect → shade → shadow → intersect, each a job the
//! scheduler places) buy nothing: a `path` job traces its tile's samples from the camera to
//! their end, with the numbers and shading of the wavefront jobs (`Shared::scatter`), so the
//! image is the same, and sends the film one splat per pixel.

use super::Shared;
use super::kernels::{EPS, Tile, camera_dir, camera_ray};
use super::queues::{PathRay, Splats, TOKENS_PER_SAMPLE};
use crate::block::SceneBlock;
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
}
