//! The traversals in WGSL, run through the wgpu backend's [`WgpuCtx`].

use super::layout::{HIT_WORDS, RAY_WORDS};
use kairos_backend_wgpu::{GpuBuffer, HostCopies, WgpuCtx};

pub const SOURCE: &str = include_str!("trace.wgsl");

/// Workgroups for `n` invocations of 64, as a grid within the 65,535-per-axis limit.
fn groups(n: usize) -> (u32, u32, u32) {
    let g = n.div_ceil(64).max(1);
    let x = g.min(65_535);
    (x as u32, g.div_ceil(x) as u32, 1)
}

/// The block's words in GPU memory.
pub fn upload_block(cx: &WgpuCtx, words: &[u32]) -> Result<GpuBuffer, String> {
    cx.gpu.upload(bytemuck::cast_slice(words))
}

fn run(cx: &WgpuCtx, entry: &str, block: &GpuBuffer, rays: &[u32], out_words: usize) -> Result<Vec<u32>, String> {
    let n = rays.len() / RAY_WORDS;
    if n == 0 {
        return Ok(Vec::new());
    }
    let rays = cx.gpu.upload(bytemuck::cast_slice(rays))?;
    let out = cx.gpu.scratch((n * out_words * 4) as u64);
    cx.dispatch(SOURCE, entry, &[&block.buffer, &rays.buffer, &out.buffer], groups(n))?;
    let bytes = cx.gpu.download(&out)?;
    Ok(bytemuck::pod_collect_to_vec(&bytes))
}

/// Per ray (in [`ray_words`](super::layout::ray_words) form), its closest hit: 2 words, as
/// [`hits`](super::layout::hits) reads them.
pub fn closest(cx: &WgpuCtx, block: &GpuBuffer, rays: &[u32]) -> Result<Vec<u32>, String> {
    run(cx, "closest", block, rays, HIT_WORDS)
}

/// Per ray, 1 where something blocks it.
pub fn occluded(cx: &WgpuCtx, block: &GpuBuffer, rays: &[u32]) -> Result<Vec<u32>, String> {
    run(cx, "occluded", block, rays, 1)
}
