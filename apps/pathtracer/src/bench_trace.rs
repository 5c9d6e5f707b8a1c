//! `kairos bench trace MESH`: closest-hit and any-hit rays per second of the CPU kernel on
//! one block holding the whole mesh. BVH build time is reported apart from the rates.

use crate::camera::{Camera, FovAxis};
use crate::kernel::Block;
use crate::mesh::Mesh;
use crate::partition::partition;
use glam::Vec3;
use kairos_runtime::rng;
use std::time::Instant;

#[derive(Debug, Clone, serde::Serialize)]
pub struct TraceBench {
    pub triangles: usize,
    pub rays: usize,
    pub threads: usize,
    pub coherent: bool,
    pub build_s: f64,
    pub closest_rays_per_s: f64,
    pub any_rays_per_s: f64,
    pub hit_fraction: f64,
    pub kernel: crate::kernel::Tracer,
    /// `cpu`, `wgpu` or `opencl`.
    pub backend: String,
    /// The GPU device's name; its rates include copying the rays in and the answers out.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub device: Option<String>,
    /// On a GPU backend: the share of rays whose closest hit (same triangle, `t` within 1e-4)
    /// and whose any-hit answer are the CPU kernel's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub agree_closest: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub agree_any: Option<f64>,
}

/// Rays for the benchmark: incoherent (origins uniform in the bounds, directions uniform on
/// the sphere, fixed seed) or coherent (a pinhole camera's primary rays framing the mesh).
pub fn rays(mesh: &Mesh, n: usize, coherent: bool) -> Vec<(Vec3, Vec3)> {
    let (lo, hi) = mesh.bounds();
    if coherent {
        let side = (n as f64).sqrt().ceil() as u32;
        let centre = (lo + hi) * 0.5;
        let eye = centre + Vec3::new(0.0, 0.0, (hi - lo).max_element() * 1.8);
        let cam = Camera::look_at(eye, centre, Vec3::Y, 40.0, FovAxis::X, side, side).expect("a valid framing camera");
        return (0..n as u32).map(|i| (eye, cam.direction((i % side) as f32 + 0.5, (i / side) as f32 + 0.5))).collect();
    }
    let mut s = 0x5EED;
    let mut u = || rng::unit_f64(rng::splitmix64(&mut s)) as f32;
    (0..n)
        .map(|_| {
            let o = lo + (hi - lo) * Vec3::new(u(), u(), u());
            let z = 2.0 * u() - 1.0;
            let phi = std::f32::consts::TAU * u();
            let r = (1.0 - z * z).max(0.0).sqrt();
            (o, Vec3::new(r * phi.cos(), r * phi.sin(), z))
        })
        .collect()
}

/// Rays a bench thread hands the kernel at once, about a traversal job's queue.
const STREAM: usize = 4096;

pub fn run(mesh: &Mesh, n: usize, coherent: bool, threads: usize) -> TraceBench {
    let t = Instant::now();
    let part = partition(mesh, 1).remove(0);
    let block = Block::build(mesh, &part);
    let build_s = t.elapsed().as_secs_f64();
    let rays = rays(mesh, n, coherent);
    let threads = threads.max(1);
    let chunk = rays.len().div_ceil(threads);
    type Trace<'a> = dyn Fn(&[(Vec3, Vec3)]) -> usize + Sync + 'a;
    let timed = |f: &Trace| -> (f64, usize) {
        let t = Instant::now();
        let hits: usize = std::thread::scope(|s| {
            let handles: Vec<_> = rays.chunks(chunk).map(|c| s.spawn(move || c.chunks(STREAM).map(f).sum::<usize>())).collect();
            handles.into_iter().map(|h| h.join().expect("bench thread")).sum()
        });
        (t.elapsed().as_secs_f64(), hits)
    };
    // Each thread traces its rays as the render's jobs trace a queue: a stream at a time.
    let (tc, hits) = timed(&|c| {
        let mut out = vec![None; c.len()];
        block.closest_many(c.len(), |i| (c[i].0, c[i].1, 0.0, f32::INFINITY), &mut out);
        out.iter().filter(|h| h.is_some()).count()
    });
    let (ta, _) = timed(&|c| {
        let mut out = vec![false; c.len()];
        block.occluded_many(c.len(), |i| (c[i].0, c[i].1, 0.0, f32::INFINITY), &mut out);
        out.iter().filter(|&&b| b).count()
    });
    TraceBench {
        triangles: mesh.triangles.len(),
        rays: rays.len(),
        threads,
        coherent,
        build_s,
        closest_rays_per_s: rays.len() as f64 / tc,
        any_rays_per_s: rays.len() as f64 / ta,
        hit_fraction: hits as f64 / rays.len() as f64,
        kernel: block.tracer(),
        backend: "cpu".into(),
        device: None,
        agree_closest: None,
        agree_any: None,
    }
}

/// The GPU kernels of `backend` (`wgpu` or `opencl`) on the same block and rays: the block's
/// device layout is built and uploaded once (in `build_s`); each rate covers one dispatch over
/// all rays with the copies of rays and answers. Agreement with the CPU kernel is measured on
/// the same rays.
pub fn run_device(mesh: &Mesh, n: usize, coherent: bool, backend: &str) -> Result<TraceBench, String> {
    use crate::device::{agreeing_closest, agreeing_occluded, kernel_rays, layout};
    let t = Instant::now();
    let part = partition(mesh, 1).remove(0);
    let block = Block::build(mesh, &part);
    let words = layout::words(&block);
    let rays = rays(mesh, n, coherent);
    let (closest_in, any_in) = (kernel_rays(&rays, f32::INFINITY), kernel_rays(&rays, f32::INFINITY));
    let (device, build_s, tc, hits, ta, blocked) = match backend {
        #[cfg(feature = "wgpu")]
        "wgpu" => {
            use crate::device::wgsl;
            use kairos_backend_wgpu::{Gpu, WgpuCtx, wgpu::Backends};
            let cx = WgpuCtx { gpu: std::sync::Arc::new(Gpu::open(Backends::VULKAN | Backends::GL, None)?) };
            let b = wgsl::upload_block(&cx, &words)?;
            let build_s = t.elapsed().as_secs_f64();
            // A first dispatch compiles the pipelines.
            wgsl::closest(&cx, &b, &closest_in[..layout::RAY_WORDS])?;
            wgsl::occluded(&cx, &b, &any_in[..layout::RAY_WORDS])?;
            let t = Instant::now();
            let hits = wgsl::closest(&cx, &b, &closest_in)?;
            let tc = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let blocked = wgsl::occluded(&cx, &b, &any_in)?;
            (cx.gpu.info.name.clone(), build_s, tc, hits, t.elapsed().as_secs_f64(), blocked)
        }
        #[cfg(feature = "opencl")]
        "opencl" => {
            use crate::device::opencl;
            use kairos_backend_opencl::{Cl, ClCtx};
            let mut cx = ClCtx::new(std::sync::Arc::new(Cl::open(None, None)?));
            let b = opencl::upload_block(&cx, &words)?;
            let build_s = t.elapsed().as_secs_f64();
            opencl::closest(&mut cx, &b, &closest_in[..layout::RAY_WORDS])?;
            opencl::occluded(&mut cx, &b, &any_in[..layout::RAY_WORDS])?;
            let t = Instant::now();
            let hits = opencl::closest(&mut cx, &b, &closest_in)?;
            let tc = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let blocked = opencl::occluded(&mut cx, &b, &any_in)?;
            (cx.cl.name.clone(), build_s, tc, hits, t.elapsed().as_secs_f64(), blocked)
        }
        other => {
            return Err(format!(
                "no `{other}` kernels in this build: use cpu{}{}",
                if cfg!(feature = "wgpu") { ", wgpu" } else { "" },
                if cfg!(feature = "opencl") { ", opencl" } else { "" }
            ));
        }
    };
    let hits = layout::hits(&hits);
    let found = hits.iter().filter(|h| h.is_some()).count();
    Ok(TraceBench {
        triangles: mesh.triangles.len(),
        rays: rays.len(),
        threads: 1,
        coherent,
        build_s,
        closest_rays_per_s: rays.len() as f64 / tc,
        any_rays_per_s: rays.len() as f64 / ta,
        hit_fraction: found as f64 / rays.len() as f64,
        kernel: block.tracer(),
        backend: backend.into(),
        device: Some(device),
        agree_closest: Some(agreeing_closest(&block, &rays, &hits) as f64 / rays.len().max(1) as f64),
        agree_any: Some(agreeing_occluded(&block, &rays, f32::INFINITY, &blocked) as f64 / rays.len().max(1) as f64),
    })
}

/// Writes the mesh's triangles and the benchmark's rays for another tracer
/// (`scripts/embree-bench.c` reads it): "KRTRACE1", u32 triangles, u32 rays, then 9 f32 per
/// triangle and 6 f32 per ray (origin, direction), little-endian.
pub fn dump(mesh: &Mesh, rays: &[(Vec3, Vec3)], path: &std::path::Path) -> std::io::Result<()> {
    let mut out = Vec::with_capacity(16 + mesh.triangles.len() * 36 + rays.len() * 24);
    out.extend_from_slice(b"KRTRACE1");
    out.extend_from_slice(&(mesh.triangles.len() as u32).to_le_bytes());
    out.extend_from_slice(&(rays.len() as u32).to_le_bytes());
    for t in 0..mesh.triangles.len() {
        for c in mesh.corners(t) {
            for v in c.to_array() {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    for (o, d) in rays {
        for v in o.to_array().into_iter().chain(d.to_array()) {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    std::fs::write(path, out)
}
