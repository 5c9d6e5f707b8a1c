//! The path tracer's kernels for GPU backends: a block's device layout ([`layout`]) and the
//! closest-hit and any-hit traversals over it in WGSL ([`wgsl`], for the wgpu backend) and
//! OpenCL C ([`opencl`], for the OpenCL backend). Both give the CPU kernel's hits (tested on
//! the dragon).

pub mod layout;
#[cfg(feature = "opencl")]
pub mod opencl;
pub mod tracer;
#[cfg(feature = "wgpu")]
pub mod wgsl;

use crate::kernel::Block;
use glam::Vec3;

/// The near end of every ray the tests and benchmarks trace.
pub const TMIN: f32 = 1e-4;

/// How many of `rays` a kernel's closest hits (`(t, local)` per ray, as
/// [`layout::hits`] reads them) give as the CPU kernel does: both miss, or both hit the
/// same triangle at a `t` within 1e-4 of each other (relative, past 1).
pub fn agreeing_closest(block: &Block, rays: &[(Vec3, Vec3)], hits: &[Option<(f32, u32)>]) -> usize {
    rays.iter()
        .zip(hits)
        .filter(|((o, d), h)| match (block.closest(*o, *d, TMIN, f32::INFINITY), h) {
            (None, None) => true,
            (Some(c), Some((t, local))) => c.local == *local && (c.t - t).abs() <= 1e-4 * c.t.max(1.0),
            _ => false,
        })
        .count()
}

/// How many of `rays` a kernel's any-hit answers (1: blocked) give as the CPU kernel does,
/// each ray ending at `tmax`.
pub fn agreeing_occluded(block: &Block, rays: &[(Vec3, Vec3)], tmax: f32, blocked: &[u32]) -> usize {
    rays.iter().zip(blocked).filter(|((o, d), b)| block.occluded(*o, *d, TMIN, tmax) == (**b != 0)).count()
}

/// Rays in kernel form, from `TMIN` to `tmax`.
pub fn kernel_rays(rays: &[(Vec3, Vec3)], tmax: f32) -> Vec<u32> {
    layout::ray_words(&rays.iter().map(|&(o, d)| (o, d, TMIN, tmax)).collect::<Vec<_>>())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bench_trace;

    /// One GPU driver at a time in this test process: lavapipe and PoCL both run on the one
    /// libLLVM-15 here, and the two drivers used at once from two test threads corrupted the heap
    /// (glibc's `malloc_consolidate(): unaligned fastbin chunk detected`, three times in some 290 runs of
    /// `gpu_render` with other work on the machine, never in 50 runs of either backend alone).
    static ONE_DRIVER_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

    fn on_a_sphere() -> (Block, Vec<u32>, Vec<(Vec3, Vec3)>) {
        let mesh = layout::tests::sphere(60);
        let block = Block::build(&mesh, &crate::partition::partition(&mesh, 1).remove(0));
        let words = layout::words(&block);
        (block, words, bench_trace::rays(&mesh, 5000, false))
    }

    /// In CI a device is required; elsewhere a missing one is said and the test returns.
    fn required<T>(r: Result<T, String>) -> Option<T> {
        match r {
            Ok(x) => Some(x),
            Err(e) => {
                assert!(std::env::var("CI").as_deref() != Ok("true"), "no device in CI: {e}");
                eprintln!("skipped: {e}");
                None
            }
        }
    }

    #[cfg(feature = "wgpu")]
    #[test]
    fn the_wgsl_kernels_find_the_cpu_kernels_hits() {
        let _one = ONE_DRIVER_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
        use kairos_backend_wgpu::{Gpu, WgpuCtx};
        let Some(gpu) = required(Gpu::open(wgpu_backends(), None)) else { return };
        let cx = WgpuCtx { gpu: std::sync::Arc::new(gpu) };
        let (block, words, rays) = on_a_sphere();
        let b = wgsl::upload_block(&cx, &words).unwrap();
        let hits = layout::hits(&wgsl::closest(&cx, &b, &kernel_rays(&rays, f32::INFINITY)).unwrap());
        let same = agreeing_closest(&block, &rays, &hits);
        assert!(same as f64 >= 0.999 * rays.len() as f64, "{same} of {} closest hits agree", rays.len());
        let blocked = wgsl::occluded(&cx, &b, &kernel_rays(&rays, 0.5)).unwrap();
        let same = agreeing_occluded(&block, &rays, 0.5, &blocked);
        assert!(same as f64 >= 0.999 * rays.len() as f64, "{same} of {} any-hit answers agree", rays.len());
    }

    #[cfg(feature = "wgpu")]
    fn wgpu_backends() -> kairos_backend_wgpu::wgpu::Backends {
        kairos_backend_wgpu::wgpu::Backends::VULKAN | kairos_backend_wgpu::wgpu::Backends::GL
    }

    #[cfg(feature = "opencl")]
    #[test]
    fn the_opencl_kernels_find_the_cpu_kernels_hits() {
        let _one = ONE_DRIVER_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
        use kairos_backend_opencl::{Cl, ClCtx};
        let Some(cl) = required(Cl::open(None, None)) else { return };
        let mut cx = ClCtx::new(std::sync::Arc::new(cl));
        let (block, words, rays) = on_a_sphere();
        let b = opencl::upload_block(&cx, &words).unwrap();
        let hits = layout::hits(&opencl::closest(&mut cx, &b, &kernel_rays(&rays, f32::INFINITY)).unwrap());
        let same = agreeing_closest(&block, &rays, &hits);
        assert!(same as f64 >= 0.999 * rays.len() as f64, "{same} of {} closest hits agree", rays.len());
        let blocked = opencl::occluded(&mut cx, &b, &kernel_rays(&rays, 0.5)).unwrap();
        let same = agreeing_occluded(&block, &rays, 0.5, &blocked);
        assert!(same as f64 >= 0.999 * rays.len() as f64, "{same} of {} any-hit answers agree", rays.len());
    }
}
