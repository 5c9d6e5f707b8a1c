//! A memory device whose blocks are extents of files.

use kairos_backend_sdk::HostStore;
use kairos_runtime::OnDisk;
use kairos_runtime::backend::{BackendError, MemoryStore};
use kairos_runtime::data::{DataId, Payload};
use kairos_runtime::dcg::MemoryDevice;
use kairos_runtime::units::Bytes;

/// The extents, kept as any payload is: only what `put` accepts differs.
pub(crate) struct DiskStore {
    extents: HostStore,
}

impl DiskStore {
    pub(crate) fn new(mem: &MemoryDevice) -> DiskStore {
        DiskStore { extents: HostStore::new(mem) }
    }
}

impl MemoryStore for DiskStore {
    fn put(&mut self, d: DataId, payload: Payload, size: Bytes) -> Result<(), BackendError> {
        let Some(extent) = payload.downcast_ref::<OnDisk>() else {
            return Err(BackendError::new(
                self.extents.name(),
                format!("it holds blocks in files only; block {d:?} is in memory (no channel may write into a disk memory)"),
            ));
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
