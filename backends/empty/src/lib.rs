//! The `empty` backend: compute devices that finish every E-job at once without running
//! its kernel, channels that hand blocks over at once, and memories that keep payloads by
//! reference. For tests of scheduling and the executor where the work does not matter.

use kairos_backend_sdk::{HostStore, check_options};
use kairos_runtime::backend::{
    Backend, BackendError, ChannelUnit, ComputeUnit, Ends, Event, EventSender, MemoryProps, MemoryStore, NodeBackend, NodeInfo, Offers, TransferWork,
    Work,
};
use kairos_runtime::dcg::{Channel, ComputeDevice, MemoryDevice};
use kairos_runtime::kernel::KernelFormat;
use kairos_runtime::{Registry, RegistryError};
use std::sync::Arc;
use std::time::Instant;

const NAME: &str = "empty";

/// Registers `empty` as a memory kind, a compute backend and a channel kind.
pub fn register(r: &mut Registry) -> Result<(), RegistryError> {
    r.add(env!("CARGO_PKG_NAME"), Arc::new(Empty))
}

#[derive(Debug)]
pub struct Empty;

impl Backend for Empty {
    fn name(&self) -> &str {
        NAME
    }
    fn describe(&self) -> &str {
        "does nothing: finishes every job and transfer at once, keeps blocks by reference"
    }
    fn offers(&self) -> Offers {
        Offers {
            memories: vec![(NAME.into(), MemoryProps::HOST)],
            computes: vec![(NAME.into(), vec![KernelFormat::HOST])],
            channels: vec![NAME.into()],
        }
    }
    fn check_options(&self, options: &toml::Table) -> Result<(), String> {
        check_options(NAME, options, &[]).map_err(|e| e.message)
    }
    fn open(&self, node: &NodeInfo<'_>) -> Result<Box<dyn NodeBackend>, BackendError> {
        check_options(NAME, node.options, &[])?;
        Ok(Box::new(EmptyNode))
    }
}

struct EmptyNode;

impl NodeBackend for EmptyNode {
    fn memory(&mut self, mem: &MemoryDevice) -> Result<Box<dyn MemoryStore>, BackendError> {
        Ok(Box::new(HostStore::new(mem)))
    }
    fn compute(&mut self, _dev: &ComputeDevice, events: EventSender) -> Result<Box<dyn ComputeUnit>, BackendError> {
        Ok(Box::new(AtOnce(events)))
    }
    fn channel(&mut self, _ch: &Channel, _ends: Ends<'_>, events: EventSender) -> Result<Box<dyn ChannelUnit>, BackendError> {
        Ok(Box::new(AtOnce(events)))
    }
}

struct AtOnce(EventSender);

impl ComputeUnit for AtOnce {
    fn submit(&mut self, w: Work) {
        let now = Instant::now();
        let _ = self.0.send(Event::Exec { exec: w.exec, ctx: w.ctx, result: Ok(()), started: now, ended: now });
    }
}

impl ChannelUnit for AtOnce {
    fn submit(&mut self, w: TransferWork) {
        let now = Instant::now();
        let _ = self.0.send(Event::Transfer { transfer: w.transfer, payload: Ok(w.payload), io_bytes: 0, started: now, ended: now });
    }
}
