//! A compute device: one thread that runs each job's WGSL kernel on the node's GPU.

use crate::gpu::{Gpu, WgpuCtx};
use kairos_backend_sdk::Worker;
use kairos_runtime::backend::{BackendError, ComputeUnit, Event, EventSender, Work};
use kairos_runtime::dcg::ComputeDevice;
use kairos_runtime::kernel::Kernel;
use std::sync::Arc;
use std::time::Instant;

pub(crate) fn open(dev: &ComputeDevice, gpu: Arc<Gpu>, events: EventSender) -> Result<Box<dyn ComputeUnit>, BackendError> {
    let mut cx = WgpuCtx { gpu };
    let w = Worker::spawn(super::NAME, &dev.name, events, move |w: Work| {
        let Work { exec, mut ctx, format, kernel } = w;
        let started = Instant::now();
        let result = match kernel {
            Kernel::Device(f) => match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(&mut ctx, &mut cx))) {
                Ok(r) => r,
                Err(_) => Err(format!("the `{format}` kernel panicked on {}", ctx.device)),
            },
            Kernel::Host(_) => Err(format!("{} runs WGSL kernels; it was sent a host kernel", ctx.device)),
        };
        Event::Exec { exec, ctx, result, started, ended: Instant::now() }
    })?;
    Ok(Box::new(GpuDevice(w)))
}

struct GpuDevice(Worker<Work>);

impl ComputeUnit for GpuDevice {
    fn submit(&mut self, work: Work) {
        self.0.submit(work);
    }
}
