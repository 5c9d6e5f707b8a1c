//! A memory device whose blocks are extents of files.

use kairos_runtime::OnDisk;
use kairos_runtime::backend::{BackendError, MemoryBackend, MemoryStore};
use kairos_runtime::data::{DataId, Payload};
use kairos_runtime::dcg::MemoryDevice;
use kairos_runtime::exec::store::HeapStore;
use kairos_runtime::units::Bytes;

#[derive(Debug)]
pub struct DiskMemory;

impl MemoryBackend for DiskMemory {
    fn describe(&self) -> &str {
        "blocks in files, read on demand (page cache dropped after each read)"
    }
    fn open(&self, mem: &MemoryDevice) -> Result<Box<dyn MemoryStore>, BackendError> {
        Ok(Box::new(DiskStore { name: mem.name.clone(), extents: HeapStore::default() }))
    }
}

/// The extents, kept as any payload is: only what `put` accepts differs.
struct DiskStore {
    name: String,
    extents: HeapStore,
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
        self.extents.put(d, payload, size)
    }
    fn get(&self, d: DataId) -> Option<Payload> {
        self.extents.get(d)
    }
    fn remove(&mut self, d: DataId) -> Option<Payload> {
        self.extents.remove(d)
    }
    fn bytes(&self) -> Bytes {
        self.extents.bytes()
    }
}
