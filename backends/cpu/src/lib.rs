//! The CPU backend (`cpu`): host RAM as memory devices (kind `host`), one worker thread per
//! compute device (backend `cpu`, running host kernels), and channels between two host
//! memories (kind `memcpy`).
//!
//! Host memories share this process's address space, so a `memcpy` transfer hands the
//! block over without copying its bytes; what it costs is measured like any transfer.

use kairos_backend_sdk::{HostStore, Worker, check_options, run_host};
use kairos_runtime::backend::{
    Backend, BackendError, ChannelUnit, ComputeUnit, Ends, Event, EventSender, MemoryProps, MemoryStore, NodeBackend, NodeInfo, Offers, TransferWork,
    Work,
};
use kairos_runtime::dcg::{Channel, ComputeDevice, MemoryDevice};
use kairos_runtime::kernel::KernelFormat;
use kairos_runtime::{Registry, RegistryError};
use std::sync::Arc;
use std::time::Instant;

const NAME: &str = "cpu";

/// Registers the backend.
pub fn register(r: &mut Registry) -> Result<(), RegistryError> {
    r.add(env!("CARGO_PKG_NAME"), Arc::new(Cpu))
}

#[derive(Debug)]
pub struct Cpu;

impl Backend for Cpu {
    fn name(&self) -> &str {
        NAME
    }
    fn describe(&self) -> &str {
        "this process's RAM, worker threads running host kernels, and hand-overs between host memories"
    }
    fn offers(&self) -> Offers {
        Offers {
            memories: vec![("host".into(), MemoryProps::HOST)],
            computes: vec![("cpu".into(), vec![KernelFormat::HOST])],
            channels: vec!["memcpy".into()],
        }
    }
    fn check_options(&self, options: &toml::Table) -> Result<(), String> {
        check_options(NAME, options, &[]).map_err(|e| e.message)
    }
    fn open(&self, node: &NodeInfo<'_>) -> Result<Box<dyn NodeBackend>, BackendError> {
        check_options(NAME, node.options, &[])?;
        Ok(Box::new(CpuNode))
    }
}

struct CpuNode;

impl NodeBackend for CpuNode {
    fn memory(&mut self, mem: &MemoryDevice) -> Result<Box<dyn MemoryStore>, BackendError> {
        Ok(Box::new(HostStore::new(mem)))
    }
    fn compute(&mut self, dev: &ComputeDevice, events: EventSender) -> Result<Box<dyn ComputeUnit>, BackendError> {
        let w = Worker::spawn(NAME, &dev.name, events, |w: Work| {
            let exec = w.exec;
            let started = Instant::now();
            let (ctx, result) = run_host(w);
            Event::Exec { exec, ctx, result, started, ended: Instant::now() }
        })?;
        Ok(Box::new(Unit(w)))
    }
    fn channel(&mut self, ch: &Channel, ends: Ends<'_>, events: EventSender) -> Result<Box<dyn ChannelUnit>, BackendError> {
        for end in [&ends.from, &ends.to] {
            if !end.memory.props.host_visible {
                return Err(BackendError::new(
                    format!("{NAME}: {}", ch.name),
                    format!(
                        "a memcpy channel joins host memories; {} (kind `{}`) is not one: give the channel its backend's kind",
                        end.memory.name, end.memory.kind
                    ),
                ));
            }
        }
        let w = Worker::spawn(NAME, &ch.name, events, |w: TransferWork| {
            let now = Instant::now();
            Event::Transfer { transfer: w.transfer, payload: Ok(w.payload), io_bytes: 0, started: now, ended: now }
        })?;
        Ok(Box::new(Unit(w)))
    }
}

struct Unit<T: Send + 'static>(Worker<T>);

impl ComputeUnit for Unit<Work> {
    fn submit(&mut self, work: Work) {
        self.0.submit(work);
    }
}

impl ChannelUnit for Unit<TransferWork> {
    fn submit(&mut self, work: TransferWork) {
        self.0.submit(work);
    }
}
