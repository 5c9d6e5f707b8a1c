//! The backend API: what a plugin implements to give the runtime memories, compute devices
//! and channels. Specs choose backends by name from the registry (`Registry`), which holds each backend with its origin.
//!
//! In the style of wgpu-hal: a [`Backend`] says what it offers (memory kinds with their
//! [`MemoryProps`], compute backends with the [kernel formats](KernelFormat) they run,
//! channel kinds) and is opened once per node that uses it, with its options from the spec
//! (`[backend.NAME]`). The [`NodeBackend`] it returns opens that node's units, so they can
//! share one device (one `wgpu::Device`, one OpenCL context). Memories are opened first: a
//! channel is opened with both [endpoints](Ends), each with its store's
//! [handle](MemoryStore::handle), so an upload can write into device memory. Each opened unit
//! reports completions on the executor's event channel; none of them blocks the executor.
//!
//! The runtime never names a backend: it reads a memory's properties, a device's formats,
//! and calls through these traits.

use crate::data::{DataId, Payload};
pub use crate::dcg::MemoryProps;
use crate::dcg::{Channel, ComputeDevice, MemoryDevice};
use crate::job_ctx::JobCtx;
use crate::kernel::{Kernel, KernelFormat};
use crate::units::Bytes;
use crossbeam::channel::Sender;
use std::any::Any;
use std::sync::Arc;
use std::time::Instant;

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Role {
    Compute,
    Memory,
    Channel,
}

impl Role {
    pub fn word(self) -> &'static str {
        match self {
            Role::Compute => "compute",
            Role::Memory => "memory",
            Role::Channel => "channel",
        }
    }
}

/// Whether this build can drive a backend named in a spec.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Availability {
    /// Linked in (or loaded) and usable on the real clock.
    Live,
    /// Known by name but not in this build: the virtual clock can simulate it.
    Known(String),
    Unknown,
}

/// What one backend offers, under the names specs use for each role.
#[derive(Clone, Debug, Default)]
pub struct Offers {
    /// Memory kinds (`kind` of a spec's memory) and what each is.
    pub memories: Vec<(String, MemoryProps)>,
    /// Compute backends (`backend` of a spec's compute device) and the kernel formats their
    /// devices run, preferred first.
    pub computes: Vec<(String, Vec<KernelFormat>)>,
    /// Channel kinds (`kind` of a spec's channel).
    pub channels: Vec<String>,
}

/// An error opening or driving a backend (device lost, out of memory, I/O). `backend` names
/// the backend and the unit (`cpu: A1.cpu3`).
#[derive(Debug, thiserror::Error)]
#[error("{backend}: {message}")]
pub struct BackendError {
    pub backend: String,
    pub message: String,
}

impl BackendError {
    pub fn new(backend: impl Into<String>, message: impl Into<String>) -> BackendError {
        BackendError { backend: backend.into(), message: message.into() }
    }
}

/// A finished E-job or T-job, reported by a unit to the executor.
#[derive(Debug)]
pub enum Event {
    Exec {
        exec: u32,
        ctx: JobCtx,
        result: Result<(), String>,
        started: Instant,
        ended: Instant,
    },
    /// `io_bytes`: what the backend really moved through a device (read from a disk, sent
    /// over a socket); 0 where it only hands a block over within this process.
    Transfer {
        transfer: u32,
        payload: Result<Payload, String>,
        io_bytes: u64,
        started: Instant,
        ended: Instant,
    },
}

/// Where units report completions.
pub type EventSender = Sender<Event>;

/// E-job work handed to a compute unit: the kernel in the format the device was chosen for.
pub struct Work {
    pub exec: u32,
    pub ctx: JobCtx,
    pub format: KernelFormat,
    pub kernel: Kernel,
}

impl std::fmt::Debug for Work {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Work").field("exec", &self.exec).field("ctx", &self.ctx).field("format", &self.format).finish()
    }
}

/// T-job work handed to a channel unit: `payload` as the source memory holds it.
#[derive(Debug)]
pub struct TransferWork {
    pub transfer: u32,
    pub data: DataId,
    pub size: Bytes,
    pub payload: Payload,
}

/// Where a backend is opened.
#[derive(Debug)]
pub struct NodeInfo<'a> {
    /// The node's name in the spec, and its index in the DCG.
    pub name: &'a str,
    pub index: usize,
    /// The spec's `[backend.NAME]` table (empty where it has none).
    pub options: &'a toml::Table,
}

/// A plugin: registered once, opened on every node whose spec uses what it offers.
pub trait Backend: Send + Sync {
    /// The name its options go under in a spec (`[backend.NAME]`) and that `kairos spec
    /// backends` lists.
    fn name(&self) -> &str;
    fn describe(&self) -> &str;
    fn offers(&self) -> Offers;
    /// Checks a spec's `[backend.NAME]` table without opening anything, so a spec's load
    /// reports a bad option at its line: the error names the option and the fix. The
    /// default takes any.
    fn check_options(&self, options: &toml::Table) -> Result<(), String> {
        let _ = options;
        Ok(())
    }
    /// Opens the backend on one node (once), before any of that node's units. Bad options
    /// are an error naming the option and the fix.
    fn open(&self, node: &NodeInfo<'_>) -> Result<Box<dyn NodeBackend>, BackendError>;
}

/// One node's opened backend: it opens the node's units that use it (memories first).
/// Defaults refuse, for backends that offer only some roles.
pub trait NodeBackend: Send {
    fn memory(&mut self, mem: &MemoryDevice) -> Result<Box<dyn MemoryStore>, BackendError> {
        Err(BackendError::new(&mem.name, format!("this backend offers no memory of kind `{}`", mem.kind)))
    }
    fn compute(&mut self, dev: &ComputeDevice, events: EventSender) -> Result<Box<dyn ComputeUnit>, BackendError> {
        let _ = events;
        Err(BackendError::new(&dev.name, format!("this backend offers no compute device `{}`", dev.backend)))
    }
    /// A channel of this backend; it runs on the node of its source memory.
    fn channel(&mut self, ch: &Channel, ends: Ends<'_>, events: EventSender) -> Result<Box<dyn ChannelUnit>, BackendError> {
        let _ = (ends, events);
        Err(BackendError::new(&ch.name, format!("this backend offers no channel of kind `{}`", ch.kind)))
    }
}

/// A backend's handle on an opened memory, for channels (its own type behind `Any`).
pub type StoreHandle = Arc<dyn Any + Send + Sync>;

/// One end of a channel: the memory, and its store's handle where its backend gives one.
#[derive(Clone)]
pub struct Endpoint<'a> {
    pub memory: &'a MemoryDevice,
    pub store: Option<StoreHandle>,
}

impl std::fmt::Debug for Endpoint<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Endpoint").field("memory", &self.memory.name).field("store", &self.store.is_some()).finish()
    }
}

/// Both ends of a channel being opened.
#[derive(Clone, Debug)]
pub struct Ends<'a> {
    pub from: Endpoint<'a>,
    pub to: Endpoint<'a>,
}

/// One opened compute device. Runs one E-job at a time, in submission order.
pub trait ComputeUnit: Send {
    /// Starts `work`; reports [`Event::Exec`] when it is done. Must not block.
    fn submit(&mut self, work: Work);
}

/// Payloads held by one memory device.
pub trait MemoryStore: Send {
    /// Keeps `payload`. Refuses, naming the memory, what it cannot hold: more than its
    /// capacity, or a payload of a form it does not keep.
    fn put(&mut self, d: DataId, payload: Payload, size: Bytes) -> Result<(), BackendError>;
    fn get(&self, d: DataId) -> Option<Payload>;
    fn remove(&mut self, d: DataId) -> Option<Payload>;
    /// Bytes held now.
    fn bytes(&self) -> Bytes;
    /// What this memory's channels need to reach it (device buffers, a queue); `None` for a
    /// store whose payloads a channel hands over as they are.
    fn handle(&self) -> Option<StoreHandle> {
        None
    }
}

/// One opened channel. Carries one transfer at a time, in submission order.
pub trait ChannelUnit: Send {
    /// Starts moving `work.payload`; reports [`Event::Transfer`] with the payload as it
    /// arrived (in the form the destination memory keeps). Must not block.
    fn submit(&mut self, work: TransferWork);
}
