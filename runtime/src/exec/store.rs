//! The in-process payload store: what every memory device is on the virtual clock (which
//! simulates devices, whatever their backend), and what host-RAM backends build on (through
//! the backend SDK's `HostStore`).

use crate::backend::{BackendError, MemoryStore};
use crate::data::{DataId, Payload};
use crate::units::Bytes;
use std::collections::HashMap;

#[derive(Default)]
pub struct HeapStore {
    blocks: HashMap<DataId, (Payload, Bytes)>,
    bytes: Bytes,
}

impl std::fmt::Debug for HeapStore {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HeapStore").field("blocks", &self.blocks.len()).field("bytes", &self.bytes).finish()
    }
}

impl HeapStore {
    /// The size block `d` was put with.
    pub fn size_of(&self, d: DataId) -> Option<Bytes> {
        self.blocks.get(&d).map(|b| b.1)
    }
}

impl MemoryStore for HeapStore {
    fn put(&mut self, d: DataId, payload: Payload, size: Bytes) -> Result<(), BackendError> {
        if let Some((_, old)) = self.blocks.insert(d, (payload, size)) {
            self.bytes -= old;
        }
        self.bytes += size;
        Ok(())
    }
    fn get(&self, d: DataId) -> Option<Payload> {
        self.blocks.get(&d).map(|b| b.0.clone())
    }
    fn remove(&mut self, d: DataId) -> Option<Payload> {
        let (p, s) = self.blocks.remove(&d)?;
        self.bytes -= s;
        Some(p)
    }
    fn bytes(&self) -> Bytes {
        self.bytes
    }
}
