//! The traversals in OpenCL C, run through the OpenCL backend's [`ClCtx`].

use super::layout::{HIT_WORDS, RAY_WORDS};
use kairos_backend_opencl::{ClBuffer, ClCtx, HostCopies};

pub const SOURCE: &str = include_str!("trace.cl");

/// The block's words in device memory.
pub fn upload_block(cx: &ClCtx, words: &[u32]) -> Result<ClBuffer, String> {
    cx.cl.upload(bytemuck::cast_slice(words))
}

fn run(cx: &mut ClCtx, entry: &str, block: &ClBuffer, rays: &[u32], out_words: usize) -> Result<Vec<u32>, String> {
    let n = rays.len() / RAY_WORDS;
    if n == 0 {
        return Ok(Vec::new());
    }
    let rays = cx.cl.upload(bytemuck::cast_slice(rays))?;
    let out = cx.cl.scratch((n * out_words * 4) as u64)?;
    cx.dispatch(SOURCE, entry, &[&block.buffer, &rays.buffer, &out.buffer], &[n as u32], n)?;
    let bytes = cx.cl.download(&out)?;
    Ok(bytemuck::pod_collect_to_vec(&bytes))
}

/// Per ray (in [`ray_words`](super::layout::ray_words) form), its closest hit: 2 words, as
/// [`hits`](super::layout::hits) reads them.
pub fn closest(cx: &mut ClCtx, block: &ClBuffer, rays: &[u32]) -> Result<Vec<u32>, String> {
    run(cx, "closest", block, rays, HIT_WORDS)
}

/// Per ray, 1 where something blocks it.
pub fn occluded(cx: &mut ClCtx, block: &ClBuffer, rays: &[u32]) -> Result<Vec<u32>, String> {
    run(cx, "occluded", block, rays, 1)
}
