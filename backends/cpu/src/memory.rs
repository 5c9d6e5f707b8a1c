//! Host RAM: payloads held in this process.

use kairos_runtime::backend::{BackendError, MemoryBackend, MemoryStore};
use kairos_runtime::dcg::MemoryDevice;
use kairos_runtime::exec::store::HeapStore;

#[derive(Debug)]
pub struct HostMemory;

impl MemoryBackend for HostMemory {
    fn describe(&self) -> &str {
        "this process's RAM"
    }
    fn open(&self, _mem: &MemoryDevice) -> Result<Box<dyn MemoryStore>, BackendError> {
        Ok(Box::new(HeapStore::default()))
    }
}
