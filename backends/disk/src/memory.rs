//! A memory device whose blocks are extents of files.

use kairos_runtime::OnDisk;
use kairos_runtime::backend::{BackendError, MemoryBackend, MemoryStore};
use kairos_runtime::data::{DataId, Payload};
use kairos_runtime::dcg::MemoryDevice;
use kairos_runtime::units::Bytes;
use std::collections::HashMap;

#[derive(Debug)]
pub struct DiskMemory;

impl MemoryBackend for DiskMemory {
    fn describe(&self) -> &str {
        "blocks in files, read on demand (page cache dropped after each read)"
    }
    fn open(&self, mem: &MemoryDevice) -> Result<Box<dyn MemoryStore>, BackendError> {
        Ok(Box::new(DiskStore { name: mem.name.clone(), blocks: HashMap::new(), bytes: Bytes::ZERO }))
    }
}

struct DiskStore {
    name: String,
    blocks: HashMap<DataId, (Payload, Bytes)>,
    bytes: Bytes,
}

impl MemoryStore for DiskStore {
    fn put(&mut self, d: DataId, payload: Payload, size: Bytes) -> Result<(), BackendError> {
        let Some(extent) = payload.downcast_ref::<OnDisk>() else {
            return Err(BackendError {
                backend: "disk".into(),
                message: format!("{} holds blocks in files only; block {d:?} is in memory (no channel may write into a disk memory)", self.name),
            });
        };
        // Whatever of the extent the page cache holds (from the write that made it) goes, so
        // the first read is a real one too.
        if let Ok(f) = std::fs::File::open(&extent.path) {
            let _ = crate::forget_pages(&f, extent.offset, extent.len);
        }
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
