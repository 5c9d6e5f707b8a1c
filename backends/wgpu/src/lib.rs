//! The wgpu backend (`wgpu`): one GPU per node through wgpu (Vulkan or GL; lavapipe on a
//! machine without a GPU), shared by
//! - memories of kind `wgpu`: the GPU's memory, blocks held as [`GpuBuffer`]s;
//! - channels of kind `wgpu`: host RAM → GPU (`Queue::write_buffer`) and GPU → host RAM
//!   (a copy into a mappable staging buffer, mapped and read);
//! - compute devices of backend `wgpu`, running kernels of format `wgsl`: a job kind's
//!   [`DeviceKernel`](kairos_runtime::DeviceKernel) gets a [`WgpuCtx`] (the device, its
//!   queue, a pipeline cache) and its inputs as `GpuBuffer`s.
//!
//! A host block crosses to the GPU as its bytes: a payload of `Vec<u8>` (what apps that
//! give a class a device layout upload). Options (`[backend.wgpu]`): `adapter`, a part of
//! the adapter's name to choose it by; `backends`, `"vulkan"` or `"gl"` (default: both).

mod gpu;

pub use gpu::{Gpu, GpuBuffer, WgpuCtx};
pub use kairos_backend_sdk::HostCopies;
pub use wgpu;

use kairos_backend_sdk::{DeviceStore, check_options, copy_channel, device_compute};
use kairos_runtime::backend::{
    Backend, BackendError, ChannelUnit, ComputeUnit, Ends, EventSender, MemoryProps, MemoryStore, NodeBackend, NodeInfo, Offers,
};
use kairos_runtime::dcg::{Channel, ComputeDevice, MemoryDevice};
use kairos_runtime::kernel::KernelFormat;
use kairos_runtime::{Registry, RegistryError};
use std::sync::Arc;

const NAME: &str = "wgpu";

/// Registers the backend.
pub fn register(r: &mut Registry) -> Result<(), RegistryError> {
    r.add(env!("CARGO_PKG_NAME"), Arc::new(Wgpu))
}

#[derive(Debug)]
pub struct Wgpu;

impl Backend for Wgpu {
    fn name(&self) -> &str {
        NAME
    }
    fn describe(&self) -> &str {
        "a GPU through wgpu (Vulkan or GL; lavapipe without one): its memory, host<->GPU copies, WGSL kernels"
    }
    fn offers(&self) -> Offers {
        Offers {
            memories: vec![(NAME.into(), MemoryProps::DEVICE)],
            computes: vec![(NAME.into(), vec![KernelFormat::WGSL])],
            channels: vec![NAME.into()],
        }
    }
    fn check_options(&self, options: &toml::Table) -> Result<(), String> {
        options_of(options).map(|_| ())
    }
    fn open(&self, node: &NodeInfo<'_>) -> Result<Box<dyn NodeBackend>, BackendError> {
        let (backends, adapter) = options_of(node.options).map_err(|e| BackendError::new(NAME, e))?;
        let gpu = Gpu::open(backends, adapter).map_err(|e| BackendError::new(NAME, e))?;
        Ok(Box::new(WgpuNode { gpu: Arc::new(gpu) }))
    }
}

/// The `[backend.wgpu]` options: which backends to look on, and a part of the adapter's name.
fn options_of(options: &toml::Table) -> Result<(wgpu::Backends, Option<&str>), String> {
    check_options(NAME, options, &["adapter", "backends"]).map_err(|e| e.message)?;
    let text = |k: &str| -> Result<Option<&str>, String> {
        match options.get(k) {
            None => Ok(None),
            Some(toml::Value::String(s)) => Ok(Some(s.as_str())),
            Some(v) => Err(format!("[backend.wgpu] {k} = {v} should be a string")),
        }
    };
    let backends = match text("backends")? {
        None => wgpu::Backends::VULKAN | wgpu::Backends::GL,
        Some("vulkan") => wgpu::Backends::VULKAN,
        Some("gl") => wgpu::Backends::GL,
        Some(o) => return Err(format!("[backend.wgpu] backends = \"{o}\": use \"vulkan\" or \"gl\"")),
    };
    Ok((backends, text("adapter")?))
}

struct WgpuNode {
    gpu: Arc<Gpu>,
}

impl NodeBackend for WgpuNode {
    fn memory(&mut self, mem: &MemoryDevice) -> Result<Box<dyn MemoryStore>, BackendError> {
        Ok(Box::new(DeviceStore::<GpuBuffer, Gpu>::new(mem, self.gpu.clone())))
    }
    fn compute(&mut self, dev: &ComputeDevice, events: EventSender) -> Result<Box<dyn ComputeUnit>, BackendError> {
        device_compute(NAME, dev, WgpuCtx { gpu: self.gpu.clone() }, events)
    }
    fn channel(&mut self, ch: &Channel, ends: Ends<'_>, events: EventSender) -> Result<Box<dyn ChannelUnit>, BackendError> {
        copy_channel::<Gpu>(NAME, ch, &ends, events)
    }
}
