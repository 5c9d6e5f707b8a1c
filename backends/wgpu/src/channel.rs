//! Copies between host RAM and the GPU's memory: one thread per channel, in order.

use crate::gpu::{Gpu, GpuBuffer};
use kairos_backend_sdk::Worker;
use kairos_runtime::backend::{BackendError, ChannelUnit, Endpoint, Ends, Event, EventSender, TransferWork};
use kairos_runtime::data::Payload;
use kairos_runtime::dcg::Channel;
use std::sync::Arc;
use std::time::Instant;

fn gpu_of(end: &Endpoint<'_>) -> Option<Arc<Gpu>> {
    end.store.as_ref()?.clone().downcast::<Gpu>().ok()
}

enum Way {
    Up,
    Down,
}

pub(crate) fn open(ch: &Channel, ends: &Ends<'_>, events: EventSender) -> Result<Box<dyn ChannelUnit>, BackendError> {
    let unit = format!("{}: {}", super::NAME, ch.name);
    let (way, gpu) = match (gpu_of(&ends.from), gpu_of(&ends.to)) {
        (None, Some(g)) if ends.from.memory.props.host_visible => (Way::Up, g),
        (Some(g), None) if ends.to.memory.props.host_visible => (Way::Down, g),
        (Some(a), Some(b)) if Arc::ptr_eq(&a, &b) => return Err(BackendError::new(unit, "both ends are the same GPU's memory")),
        _ => {
            return Err(BackendError::new(
                unit,
                format!(
                    "a wgpu channel joins host RAM and a wgpu memory; {} is kind `{}` and {} kind `{}`",
                    ends.from.memory.name, ends.from.memory.kind, ends.to.memory.name, ends.to.memory.kind
                ),
            ));
        }
    };
    let w = Worker::spawn(super::NAME, &ch.name, events, move |w: TransferWork| {
        let started = Instant::now();
        let (payload, io_bytes) = match move_block(&gpu, &way, &w.payload) {
            Ok((p, n)) => (Ok(p), n),
            Err(e) => (Err(e), 0),
        };
        Event::Transfer { transfer: w.transfer, payload, io_bytes, started, ended: Instant::now() }
    })?;
    Ok(Box::new(GpuChannel(w)))
}

fn move_block(gpu: &Gpu, way: &Way, payload: &Payload) -> Result<(Payload, u64), String> {
    match way {
        Way::Up => {
            let bytes =
                payload.downcast_ref::<Vec<u8>>().ok_or("a block crosses to the GPU as its bytes (a Vec<u8>); this one has no device layout")?;
            Ok((Arc::new(gpu.upload(bytes)?), bytes.len() as u64))
        }
        Way::Down => {
            let b = payload.downcast_ref::<GpuBuffer>().ok_or("the block leaving GPU memory is not a GPU buffer")?;
            let bytes = gpu.download(b)?;
            let n = bytes.len() as u64;
            Ok((Arc::new(bytes), n))
        }
    }
}

struct GpuChannel(Worker<TransferWork>);

impl ChannelUnit for GpuChannel {
    fn submit(&mut self, work: TransferWork) {
        self.0.submit(work);
    }
}
