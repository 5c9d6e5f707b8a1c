//! Tracing batches of rays through a block on a GPU device: the block's device layout is
//! uploaded once per device (and kept there for the run), each batch's rays go in and its
//! answers come out with the job.

use super::layout;
use crate::block::SceneBlock;
use glam::Vec3;
use parking_lot::Mutex;
use std::any::Any;
use std::collections::HashMap;
use std::sync::Arc;

/// A ray for a batch: origin, direction, `tmin`, `tmax`.
pub type BatchRay = (Vec3, Vec3, f32, f32);

/// Closest and any hits of a batch of rays in one block.
pub trait Tracer {
    /// Per ray, `(t, local triangle)` of its nearest hit, or none.
    fn closest(&mut self, block: &SceneBlock, rays: &[BatchRay]) -> Result<Vec<Option<(f32, u32)>>, String>;
    /// Per ray, whether anything lies within its `(tmin, tmax)`.
    fn occluded(&mut self, block: &SceneBlock, rays: &[BatchRay]) -> Result<Vec<bool>, String>;
}

/// Blocks already on a device, by (device, block index): a device keeps the blocks it has
/// traced for the run. (Their memory is the device's, outside the runtime's accounting:
/// right for scenes that fit it, which are the ones these devices trace today.)
#[derive(Default)]
pub struct DeviceBlocks(Mutex<HashMap<(usize, usize), Arc<dyn Any + Send + Sync>>>);

impl std::fmt::Debug for DeviceBlocks {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DeviceBlocks").field("held", &self.0.lock().len()).finish()
    }
}

impl DeviceBlocks {
    /// The device copy of `block` on device `dev` (an address naming it), made by `upload`
    /// from the block's words the first time.
    fn get<B: Any + Send + Sync>(&self, dev: usize, block: &SceneBlock, upload: impl FnOnce(&[u32]) -> Result<B, String>) -> Result<Arc<B>, String> {
        let key = (dev, block.index);
        if let Some(b) = self.0.lock().get(&key) {
            return b.clone().downcast::<B>().map_err(|_| "a device block of another backend under this device's key (a bug)".to_string());
        }
        let b = Arc::new(upload(&layout::words(&block.kernel))?);
        self.0.lock().insert(key, b.clone());
        Ok(b)
    }
}

fn words(rays: &[BatchRay]) -> Vec<u32> {
    layout::ray_words(rays)
}

/// The WGSL kernels on a wgpu device.
#[cfg(feature = "wgpu")]
#[derive(Debug)]
pub struct Wgsl<'a> {
    pub cx: &'a kairos_backend_wgpu::WgpuCtx,
    pub blocks: &'a DeviceBlocks,
}

#[cfg(feature = "wgpu")]
impl Tracer for Wgsl<'_> {
    fn closest(&mut self, block: &SceneBlock, rays: &[BatchRay]) -> Result<Vec<Option<(f32, u32)>>, String> {
        let b = self.blocks.get(Arc::as_ptr(&self.cx.gpu) as usize, block, |w| super::wgsl::upload_block(self.cx, w))?;
        Ok(layout::hits(&super::wgsl::closest(self.cx, &b, &words(rays))?))
    }
    fn occluded(&mut self, block: &SceneBlock, rays: &[BatchRay]) -> Result<Vec<bool>, String> {
        let b = self.blocks.get(Arc::as_ptr(&self.cx.gpu) as usize, block, |w| super::wgsl::upload_block(self.cx, w))?;
        Ok(super::wgsl::occluded(self.cx, &b, &words(rays))?.into_iter().map(|x| x != 0).collect())
    }
}

/// The OpenCL C kernels on an OpenCL device.
#[cfg(feature = "opencl")]
#[derive(Debug)]
pub struct OpenClC<'a> {
    pub cx: &'a mut kairos_backend_opencl::ClCtx,
    pub blocks: &'a DeviceBlocks,
}

#[cfg(feature = "opencl")]
impl Tracer for OpenClC<'_> {
    fn closest(&mut self, block: &SceneBlock, rays: &[BatchRay]) -> Result<Vec<Option<(f32, u32)>>, String> {
        let b = self.blocks.get(Arc::as_ptr(&self.cx.cl) as usize, block, |w| super::opencl::upload_block(self.cx, w))?;
        Ok(layout::hits(&super::opencl::closest(self.cx, &b, &words(rays))?))
    }
    fn occluded(&mut self, block: &SceneBlock, rays: &[BatchRay]) -> Result<Vec<bool>, String> {
        let b = self.blocks.get(Arc::as_ptr(&self.cx.cl) as usize, block, |w| super::opencl::upload_block(self.cx, w))?;
        Ok(super::opencl::occluded(self.cx, &b, &words(rays))?.into_iter().map(|x| x != 0).collect())
    }
}

/// The tracer for a device kernel's context: the wgpu or OpenCL backend's.
pub fn for_device<'a>(dev: &'a mut dyn Any, blocks: &'a DeviceBlocks) -> Result<Box<dyn Tracer + 'a>, String> {
    #[cfg(feature = "wgpu")]
    if dev.is::<kairos_backend_wgpu::WgpuCtx>() {
        let cx = dev.downcast_ref::<kairos_backend_wgpu::WgpuCtx>().expect("checked");
        return Ok(Box::new(Wgsl { cx, blocks }));
    }
    #[cfg(feature = "opencl")]
    if let Some(cx) = dev.downcast_mut::<kairos_backend_opencl::ClCtx>() {
        return Ok(Box::new(OpenClC { cx, blocks }));
    }
    let _ = blocks;
    Err("a device kernel ran on a device this build has no tracer for".into())
}
