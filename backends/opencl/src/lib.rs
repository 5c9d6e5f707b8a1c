//! The OpenCL backend (`opencl`): one OpenCL device per node (PoCL on a machine without a
//! GPU), shared by
//! - memories of kind `opencl`: the device's memory, blocks held as [`ClBuffer`]s;
//! - channels of kind `opencl`: host RAM ↔ device memory (blocking buffer writes and reads);
//! - compute devices of backend `opencl`, running kernels of format `opencl-c`: a job kind's
//!   [`DeviceKernel`](kairos_runtime::DeviceKernel) gets a [`ClCtx`] (the device, its queue,
//!   programs built once) and its inputs as `ClBuffer`s.
//!
//! libOpenCL is loaded at run time, so a build with this backend starts where OpenCL is not
//! installed; opening it there is an error that says what to install. A host block crosses
//! to the device as its bytes (a `Vec<u8>`). Options (`[backend.opencl]`): `platform` and
//! `device`, parts of their names to choose them by.

#![allow(unsafe_code)] // OpenCL's buffer and kernel calls are FFI; each use says why it is sound.

mod cl;

pub use cl::{Cl, ClBuffer, ClCtx};
pub use kairos_backend_sdk::HostCopies;
pub use opencl3;

use kairos_backend_sdk::{DeviceStore, check_options, copy_channel, device_compute};
use kairos_runtime::backend::{
    Backend, BackendError, ChannelUnit, ComputeUnit, Ends, EventSender, MemoryProps, MemoryStore, NodeBackend, NodeInfo, Offers,
};
use kairos_runtime::dcg::{Channel, ComputeDevice, MemoryDevice};
use kairos_runtime::kernel::KernelFormat;
use kairos_runtime::{Registry, RegistryError};
use std::sync::Arc;

const NAME: &str = "opencl";

/// Registers the backend.
pub fn register(r: &mut Registry) -> Result<(), RegistryError> {
    r.add(env!("CARGO_PKG_NAME"), Arc::new(OpenCl))
}

#[derive(Debug)]
pub struct OpenCl;

impl Backend for OpenCl {
    fn name(&self) -> &str {
        NAME
    }
    fn describe(&self) -> &str {
        "an OpenCL device (PoCL without a GPU): its memory, host<->device copies, OpenCL C kernels"
    }
    fn offers(&self) -> Offers {
        Offers {
            memories: vec![(NAME.into(), MemoryProps::DEVICE)],
            computes: vec![(NAME.into(), vec![KernelFormat::OPENCL_C])],
            channels: vec![NAME.into()],
        }
    }
    fn check_options(&self, options: &toml::Table) -> Result<(), String> {
        options_of(options).map(|_| ())
    }
    fn open(&self, node: &NodeInfo<'_>) -> Result<Box<dyn NodeBackend>, BackendError> {
        let (platform, device) = options_of(node.options).map_err(|e| BackendError::new(NAME, e))?;
        let cl = Cl::open(platform, device).map_err(|e| BackendError::new(NAME, e))?;
        Ok(Box::new(ClNode { cl: Arc::new(cl) }))
    }
}

/// The `[backend.opencl]` options: parts of the platform's and the device's names.
fn options_of(options: &toml::Table) -> Result<(Option<&str>, Option<&str>), String> {
    check_options(NAME, options, &["platform", "device"]).map_err(|e| e.message)?;
    let text = |k: &str| -> Result<Option<&str>, String> {
        match options.get(k) {
            None => Ok(None),
            Some(toml::Value::String(s)) => Ok(Some(s.as_str())),
            Some(v) => Err(format!("[backend.opencl] {k} = {v} should be a string")),
        }
    };
    Ok((text("platform")?, text("device")?))
}

struct ClNode {
    cl: Arc<Cl>,
}

impl NodeBackend for ClNode {
    fn memory(&mut self, mem: &MemoryDevice) -> Result<Box<dyn MemoryStore>, BackendError> {
        Ok(Box::new(DeviceStore::<ClBuffer, Cl>::new(mem, self.cl.clone())))
    }
    fn compute(&mut self, dev: &ComputeDevice, events: EventSender) -> Result<Box<dyn ComputeUnit>, BackendError> {
        device_compute(NAME, dev, ClCtx::new(self.cl.clone()), events)
    }
    fn channel(&mut self, ch: &Channel, ends: Ends<'_>, events: EventSender) -> Result<Box<dyn ChannelUnit>, BackendError> {
        copy_channel::<Cl>(NAME, ch, &ends, events)
    }
}
