//! The `empty` backend: compute devices that finish every E-job at once without running
//! its kernel, channels that hand blocks over at once, and memories that keep payloads by
//! reference. For tests of scheduling and the executor where the work does not matter.

use kairos_runtime::Registry;
use kairos_runtime::backend::EventSender as Sender;
use kairos_runtime::backend::{
    BackendError, ChannelBackend, ChannelUnit, ComputeBackend, ComputeUnit, Event, MemoryBackend, MemoryStore, TransferWork, Work,
};
use kairos_runtime::dcg::{Channel, ComputeDevice, MemoryDevice};
use kairos_runtime::exec::store::HeapStore;
use std::sync::Arc;
use std::time::Instant;

#[derive(Debug)]
pub struct Empty;

/// Registers `empty` as a compute, memory and channel backend.
pub fn register(r: &mut Registry) {
    r.add_compute("empty", Arc::new(Empty));
    r.add_memory("empty", Arc::new(Empty));
    r.add_channel("empty", Arc::new(Empty));
}

struct Instant0(Sender);

impl ComputeUnit for Instant0 {
    fn submit(&mut self, w: Work) {
        let now = Instant::now();
        let _ = self.0.send(Event::Exec { exec: w.exec, ctx: w.ctx, result: Ok(()), started: now, ended: now });
    }
}

impl ChannelUnit for Instant0 {
    fn submit(&mut self, w: TransferWork) {
        let now = Instant::now();
        let _ = self.0.send(Event::Transfer { transfer: w.transfer, payload: Ok(w.payload), io_bytes: 0, started: now, ended: now });
    }
}

impl ComputeBackend for Empty {
    fn describe(&self) -> &str {
        "does nothing: finishes every job at once without running it"
    }
    fn open(&self, _dev: &ComputeDevice, events: Sender) -> Result<Box<dyn ComputeUnit>, BackendError> {
        Ok(Box::new(Instant0(events)))
    }
}

impl ChannelBackend for Empty {
    fn describe(&self) -> &str {
        "does nothing: hands every block over at once"
    }
    fn open(&self, _ch: &Channel, events: Sender) -> Result<Box<dyn ChannelUnit>, BackendError> {
        Ok(Box::new(Instant0(events)))
    }
}

impl MemoryBackend for Empty {
    fn describe(&self) -> &str {
        "keeps blocks by reference"
    }
    fn open(&self, _mem: &MemoryDevice) -> Result<Box<dyn MemoryStore>, BackendError> {
        Ok(Box::new(HeapStore::default()))
    }
}
