//! Payloads kept in this process for one memory device.

use kairos_runtime::backend::{BackendError, MemoryStore};
use kairos_runtime::data::{DataId, Payload};
use kairos_runtime::dcg::MemoryDevice;
use kairos_runtime::exec::store::HeapStore;
use kairos_runtime::units::Bytes;

/// A [`HeapStore`] that refuses to hold more than its memory's capacity. Invariant:
/// `bytes() <= capacity`; a refused `put` leaves the store as it was.
#[derive(Debug)]
pub struct HostStore {
    name: String,
    capacity: Bytes,
    blocks: HeapStore,
}

impl HostStore {
    pub fn new(mem: &MemoryDevice) -> HostStore {
        HostStore { name: mem.name.clone(), capacity: mem.capacity, blocks: HeapStore::default() }
    }
    pub fn name(&self) -> &str {
        &self.name
    }
}

impl MemoryStore for HostStore {
    fn put(&mut self, d: DataId, payload: Payload, size: Bytes) -> Result<(), BackendError> {
        let after = self.blocks.bytes() - self.blocks.size_of(d).unwrap_or(Bytes::ZERO) + size;
        if after > self.capacity {
            return Err(BackendError::new(
                &self.name,
                format!("{size} for block {d:?} would make {after}, more than its capacity of {}", self.capacity),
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
}
