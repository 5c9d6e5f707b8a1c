//! What device backends (a GPU through wgpu, OpenCL) share: a store that holds the
//! device's buffers, and channels that copy blocks between host RAM and the device.

use crate::{HostStore, Worker};
use kairos_runtime::backend::{
    BackendError, ChannelUnit, ComputeUnit, Endpoint, Ends, Event, EventSender, MemoryStore, StoreHandle, TransferWork, Work,
};
use kairos_runtime::data::{DataId, Payload};
use kairos_runtime::dcg::{Channel, ComputeDevice, MemoryDevice};
use kairos_runtime::kernel::Kernel;
use kairos_runtime::units::Bytes;
use std::any::Any;
use std::marker::PhantomData;
use std::sync::Arc;
use std::time::Instant;

/// A device memory's store: it holds payloads of type `B` (the device's buffers) only,
/// within its capacity, and hands channels the device (`D`) as its handle.
pub struct DeviceStore<B, D> {
    blocks: HostStore,
    device: Arc<D>,
    _buffers: PhantomData<fn() -> B>,
}

impl<B, D> std::fmt::Debug for DeviceStore<B, D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DeviceStore").field("blocks", &self.blocks).finish()
    }
}

impl<B: Any, D: Any + Send + Sync> DeviceStore<B, D> {
    pub fn new(mem: &MemoryDevice, device: Arc<D>) -> Self {
        DeviceStore { blocks: HostStore::new(mem), device, _buffers: PhantomData }
    }
}

impl<B: Any, D: Any + Send + Sync> MemoryStore for DeviceStore<B, D> {
    fn put(&mut self, d: DataId, payload: Payload, size: Bytes) -> Result<(), BackendError> {
        if payload.downcast_ref::<B>().is_none() {
            return Err(BackendError::new(
                self.blocks.name(),
                format!("it holds device buffers; block {d:?} is not one (a block reaches device memory over its backend's channel)"),
            ));
        }
        self.blocks.put(d, payload, size)
    }
    fn get(&self, d: DataId) -> Option<Payload> {
        self.blocks.get(d)
    }
    fn remove(&mut self, d: DataId) -> Option<Payload> {
        self.blocks.remove(d)
    }
    fn bytes(&self) -> Bytes {
        self.blocks.bytes()
    }
    fn handle(&self) -> Option<StoreHandle> {
        Some(self.device.clone())
    }
}

/// Which way a channel between host RAM and a device's memory goes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Way {
    /// Host RAM → device memory.
    Up,
    /// Device memory → host RAM.
    Down,
}

fn device_of<D: Any + Send + Sync>(end: &Endpoint<'_>) -> Option<Arc<D>> {
    end.store.as_ref()?.clone().downcast::<D>().ok()
}

/// The direction of a channel of backend `backend` whose device is of type `D`, and that
/// device; an error naming both ends unless one end is host RAM and the other a memory of
/// this backend.
pub fn host_device_way<D: Any + Send + Sync>(backend: &str, channel: &str, ends: &Ends<'_>) -> Result<(Way, Arc<D>), BackendError> {
    match (device_of::<D>(&ends.from), device_of::<D>(&ends.to)) {
        (None, Some(d)) if ends.from.memory.props.host_visible => Ok((Way::Up, d)),
        (Some(d), None) if ends.to.memory.props.host_visible => Ok((Way::Down, d)),
        _ => Err(BackendError::new(
            format!("{backend}: {channel}"),
            format!(
                "a {backend} channel joins host RAM and a {backend} memory; {} is kind `{}` and {} kind `{}`",
                ends.from.memory.name, ends.from.memory.kind, ends.to.memory.name, ends.to.memory.kind
            ),
        )),
    }
}

/// A device whose memory host RAM copies blocks into and out of, as their bytes.
pub trait HostCopies: Any + Send + Sync {
    /// A block in the device's memory.
    type Buffer: Any + Send + Sync;
    fn upload(&self, bytes: &[u8]) -> Result<Self::Buffer, String>;
    fn download(&self, b: &Self::Buffer) -> Result<Vec<u8>, String>;
}

/// A channel of backend `backend` between host RAM and device `D`'s memory: one thread,
/// copies in order. A host block crosses as its bytes (a `Vec<u8>` payload).
pub fn copy_channel<D: HostCopies>(backend: &str, ch: &Channel, ends: &Ends<'_>, events: EventSender) -> Result<Box<dyn ChannelUnit>, BackendError> {
    let (way, dev) = host_device_way::<D>(backend, &ch.name, ends)?;
    let w = Worker::spawn(backend, &ch.name, events, move |w: TransferWork| {
        let started = Instant::now();
        let (payload, io_bytes) = match copy(dev.as_ref(), way, &w.payload) {
            Ok((p, n)) => (Ok(p), n),
            Err(e) => (Err(e), 0),
        };
        Event::Transfer { transfer: w.transfer, payload, io_bytes, started, ended: Instant::now() }
    })?;
    Ok(Box::new(CopyChannel(w)))
}

fn copy<D: HostCopies>(dev: &D, way: Way, payload: &Payload) -> Result<(Payload, u64), String> {
    match way {
        Way::Up => {
            let bytes = payload
                .downcast_ref::<Vec<u8>>()
                .ok_or("a block crosses to device memory as its bytes (a Vec<u8>); this one has no device layout")?;
            Ok((Arc::new(dev.upload(bytes)?), bytes.len() as u64))
        }
        Way::Down => {
            let b = payload.downcast_ref::<D::Buffer>().ok_or("the block leaving device memory is not one of its buffers")?;
            let bytes = dev.download(b)?;
            let n = bytes.len() as u64;
            Ok((Arc::new(bytes), n))
        }
    }
}

struct CopyChannel(Worker<TransferWork>);

impl ChannelUnit for CopyChannel {
    fn submit(&mut self, work: TransferWork) {
        self.0.submit(work);
    }
}

/// A compute device of backend `backend` that runs each job's [device
/// kernel](kairos_runtime::DeviceKernel) with `cx` (the device's context, what the kernel
/// downcasts its `&mut dyn Any` to), on one thread, in order. A panic in a kernel is
/// reported as the job's error.
pub fn device_compute<C: Any + Send + 'static>(
    backend: &str,
    dev: &ComputeDevice,
    mut cx: C,
    events: EventSender,
) -> Result<Box<dyn ComputeUnit>, BackendError> {
    let w = Worker::spawn(backend, &dev.name, events, move |w: Work| {
        let Work { exec, mut ctx, format, kernel } = w;
        let started = Instant::now();
        let result = match kernel {
            Kernel::Device(f) => match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(&mut ctx, &mut cx))) {
                Ok(r) => r,
                Err(p) => Err(format!("the `{format}` kernel panicked on {}: {}", ctx.device, crate::panic_message(&p))),
            },
            Kernel::Host(_) => Err(format!("{} runs device kernels; it was sent a host kernel", ctx.device)),
        };
        Event::Exec { exec, ctx, result, started, ended: Instant::now() }
    })?;
    Ok(Box::new(DeviceUnit(w)))
}

struct DeviceUnit(Worker<Work>);

impl ComputeUnit for DeviceUnit {
    fn submit(&mut self, work: Work) {
        self.0.submit(work);
    }
}
