//! Backend traits and the registry that specs and the command line choose from by name.
//!
//! A backend plugin registers up to three things: a compute backend (runs E-jobs on the
//! devices it opens), a memory backend (stores payloads) and a channel backend (moves
//! payloads between two memories). Each opened unit reports completions on the executor's
//! event channel; none of them blocks the executor.

use crate::data::{DataId, Payload};
use crate::dcg::{Channel, ComputeDevice, MemoryDevice};
use crate::job::{HostKernel, JobCtx};
use crate::sched::{SchedOptions, Scheduler, SchedulerFactory};
use crate::units::Bytes;
use crossbeam::channel::Sender;
use std::collections::BTreeMap;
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

/// An error opening or driving a backend (device lost, out of memory, I/O).
#[derive(Debug, thiserror::Error)]
#[error("{backend}: {message}")]
pub struct BackendError {
    pub backend: String,
    pub message: String,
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

/// E-job work handed to a compute unit.
pub struct Work {
    pub exec: u32,
    pub ctx: JobCtx,
    pub kernel: HostKernel,
}

impl std::fmt::Debug for Work {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Work").field("exec", &self.exec).field("ctx", &self.ctx).finish()
    }
}

/// T-job work handed to a channel unit.
#[derive(Debug)]
pub struct TransferWork {
    pub transfer: u32,
    pub data: DataId,
    pub size: Bytes,
    pub payload: Payload,
}

pub trait ComputeBackend: Send + Sync {
    fn describe(&self) -> &str;
    fn open(&self, dev: &ComputeDevice, events: Sender<Event>) -> Result<Box<dyn ComputeUnit>, BackendError>;
}

/// One opened compute device. Runs one E-job at a time, in submission order.
pub trait ComputeUnit: Send {
    /// Starts `work`; reports [`Event::Exec`] when it is done. Must not block.
    fn submit(&mut self, work: Work);
}

pub trait MemoryBackend: Send + Sync {
    fn describe(&self) -> &str;
    fn open(&self, mem: &MemoryDevice) -> Result<Box<dyn MemoryStore>, BackendError>;
}

/// Payloads held by one memory device.
pub trait MemoryStore: Send {
    fn put(&mut self, d: DataId, payload: Payload, size: Bytes) -> Result<(), BackendError>;
    fn get(&self, d: DataId) -> Option<Payload>;
    fn remove(&mut self, d: DataId) -> Option<Payload>;
    /// Bytes held now.
    fn bytes(&self) -> Bytes;
}

pub trait ChannelBackend: Send + Sync {
    fn describe(&self) -> &str;
    fn open(&self, ch: &Channel, events: Sender<Event>) -> Result<Box<dyn ChannelUnit>, BackendError>;
}

/// One opened channel. Carries one transfer at a time, in submission order.
pub trait ChannelUnit: Send {
    /// Starts moving `work.payload`; reports [`Event::Transfer`] with the payload as it
    /// arrived. Must not block.
    fn submit(&mut self, work: TransferWork);
}

struct Entry<T> {
    description: String,
    backend: T,
}

/// Backends and schedulers by name.
#[derive(Default)]
pub struct Registry {
    compute: BTreeMap<String, Entry<Arc<dyn ComputeBackend>>>,
    memory: BTreeMap<String, Entry<Arc<dyn MemoryBackend>>>,
    channel: BTreeMap<String, Entry<Arc<dyn ChannelBackend>>>,
    known: BTreeMap<(Role, String), String>,
    schedulers: BTreeMap<String, (String, SchedulerFactory)>,
}

impl std::fmt::Debug for Registry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Registry")
            .field("compute", &self.compute.keys().collect::<Vec<_>>())
            .field("memory", &self.memory.keys().collect::<Vec<_>>())
            .field("channel", &self.channel.keys().collect::<Vec<_>>())
            .field("schedulers", &self.schedulers.keys().collect::<Vec<_>>())
            .finish()
    }
}

impl Registry {
    /// A registry with this crate's schedulers and no backends.
    pub fn new() -> Registry {
        let mut r = Registry::default();
        crate::sched::register(&mut r);
        r
    }

    pub fn add_compute(&mut self, name: &str, b: Arc<dyn ComputeBackend>) {
        self.compute.insert(name.into(), Entry { description: b.describe().into(), backend: b });
    }
    pub fn add_memory(&mut self, name: &str, b: Arc<dyn MemoryBackend>) {
        self.memory.insert(name.into(), Entry { description: b.describe().into(), backend: b });
    }
    pub fn add_channel(&mut self, name: &str, b: Arc<dyn ChannelBackend>) {
        self.channel.insert(name.into(), Entry { description: b.describe().into(), backend: b });
    }
    /// Names a backend this build does not contain, so specs that use it still check and
    /// simulate; `note` says where it comes from.
    pub fn add_known(&mut self, role: Role, name: &str, note: &str) {
        self.known.insert((role, name.into()), note.into());
    }
    pub fn add_scheduler(&mut self, name: &str, description: &str, f: SchedulerFactory) {
        self.schedulers.insert(name.into(), (description.into(), f));
    }

    pub fn availability(&self, role: Role, name: &str) -> Availability {
        let live = match role {
            Role::Compute => self.compute.contains_key(name),
            Role::Memory => self.memory.contains_key(name),
            Role::Channel => self.channel.contains_key(name),
        };
        if live {
            Availability::Live
        } else if let Some(n) = self.known.get(&(role, name.to_string())) {
            Availability::Known(n.clone())
        } else {
            Availability::Unknown
        }
    }

    /// `""` for a live backend, else a note for summaries.
    pub fn availability_note(&self, role: Role, name: &str) -> String {
        match self.availability(role, name) {
            Availability::Live => String::new(),
            Availability::Known(n) => format!("  [not in this build: {n}; virtual clock only]"),
            Availability::Unknown => "  [unknown]".into(),
        }
    }

    pub fn names(&self, role: Role) -> Vec<String> {
        let mut v: Vec<String> = match role {
            Role::Compute => self.compute.keys().cloned().collect(),
            Role::Memory => self.memory.keys().cloned().collect(),
            Role::Channel => self.channel.keys().cloned().collect(),
        };
        v.extend(self.known.keys().filter(|k| k.0 == role).map(|k| k.1.clone()));
        v.sort();
        v
    }

    pub fn compute(&self, name: &str) -> Option<Arc<dyn ComputeBackend>> {
        self.compute.get(name).map(|e| e.backend.clone())
    }
    pub fn memory(&self, name: &str) -> Option<Arc<dyn MemoryBackend>> {
        self.memory.get(name).map(|e| e.backend.clone())
    }
    pub fn channel(&self, name: &str) -> Option<Arc<dyn ChannelBackend>> {
        self.channel.get(name).map(|e| e.backend.clone())
    }

    pub fn scheduler(&self, name: &str, opts: &SchedOptions) -> Option<Box<dyn Scheduler>> {
        self.schedulers.get(name).map(|(_, f)| f(opts))
    }
    /// One line per scheduler: `--scheduler help`.
    pub fn scheduler_help(&self) -> String {
        self.schedulers.iter().map(|(n, (d, _))| format!("  {n:<22} {d}\n")).collect()
    }

    /// One line per backend: `--backend help`.
    pub fn backend_help(&self) -> String {
        let mut s = String::new();
        for (role, names) in [
            (Role::Compute, self.compute.iter().map(|(n, e)| (n, e.description.clone())).collect::<Vec<_>>()),
            (Role::Memory, self.memory.iter().map(|(n, e)| (n, e.description.clone())).collect()),
            (Role::Channel, self.channel.iter().map(|(n, e)| (n, e.description.clone())).collect()),
        ] {
            for (n, d) in names {
                s.push_str(&format!("  {:<8} {n:<12} {d}\n", role.word()));
            }
        }
        for ((role, n), note) in &self.known {
            s.push_str(&format!("  {:<8} {n:<12} not in this build: {note}\n", role.word()));
        }
        s
    }
}
