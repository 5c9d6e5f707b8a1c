//! The CPU backend: host RAM as a memory device (`host`), one worker thread per compute
//! device (`cpu`), and a channel between two host memories (`memcpy`).
//!
//! Host memories share this process's address space, so a `memcpy` transfer hands the
//! block over without copying its bytes; what it costs is measured like any transfer.

mod channel;
mod device;
mod memory;

pub use channel::MemcpyChannel;
pub use device::CpuCompute;
pub use memory::HostMemory;

use kairos_runtime::Registry;
use std::sync::Arc;

/// Registers `cpu` (compute), `host` (memory) and `memcpy` (channel).
pub fn register(r: &mut Registry) {
    r.add_compute("cpu", Arc::new(CpuCompute));
    r.add_memory("host", Arc::new(HostMemory));
    r.add_channel("memcpy", Arc::new(MemcpyChannel));
}
