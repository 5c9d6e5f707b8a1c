//! The GPU's memory: blocks as buffers, accounted against the memory's capacity.

use crate::gpu::{Gpu, GpuBuffer};
use kairos_backend_sdk::HostStore;
use kairos_runtime::backend::{BackendError, MemoryStore, StoreHandle};
use kairos_runtime::data::{DataId, Payload};
use kairos_runtime::dcg::MemoryDevice;
use kairos_runtime::units::Bytes;
use std::sync::Arc;

pub(crate) struct GpuStore {
    gpu: Arc<Gpu>,
    blocks: HostStore,
}

impl GpuStore {
    pub(crate) fn new(mem: &MemoryDevice, gpu: Arc<Gpu>) -> GpuStore {
        GpuStore { gpu, blocks: HostStore::new(mem) }
    }
}

impl MemoryStore for GpuStore {
    fn put(&mut self, d: DataId, payload: Payload, size: Bytes) -> Result<(), BackendError> {
        if payload.downcast_ref::<GpuBuffer>().is_none() {
            return Err(BackendError::new(
                self.blocks.name(),
                format!("it holds GPU buffers; block {d:?} is in host memory (a block reaches it over a wgpu channel)"),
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
    fn handle(&self) -> Option<StoreHandle> {
        Some(self.gpu.clone())
    }
}
