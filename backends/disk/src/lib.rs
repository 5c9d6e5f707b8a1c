//! The disk backend (`disk`): memory devices backed by files (kind `disk`) and the channel
//! that reads them into host RAM (kind `disk`).
//!
//! A disk memory holds [`OnDisk`] extents, never bytes: its blocks are on the disk. The
//! channel reads an extent with positioned reads into the payload the app's loader builds,
//! then tells the kernel to drop the extent's pages from the page cache
//! (`posix_fadvise(DONTNEED)`), as the memory also does when it is given an extent. So a
//! block that leaves RAM is gone from this machine's memory, and reading it again reads the
//! disk: the runtime's residency is the only cache.
//!
//! Writing to disk (spilling movable blocks) is not offered: a `disk` channel must go from
//! a file-backed memory to a host-visible one.

mod channel;
mod memory;

use kairos_backend_sdk::check_options;
use kairos_runtime::backend::{Backend, BackendError, ChannelUnit, Ends, EventSender, MemoryProps, MemoryStore, NodeBackend, NodeInfo, Offers};
use kairos_runtime::dcg::{Channel, MemoryDevice};
use kairos_runtime::{Registry, RegistryError};
use std::sync::Arc;

const NAME: &str = "disk";

/// Registers `disk` as a memory kind and a channel kind.
pub fn register(r: &mut Registry) -> Result<(), RegistryError> {
    r.add(env!("CARGO_PKG_NAME"), Arc::new(Disk))
}

#[derive(Debug)]
pub struct Disk;

impl Backend for Disk {
    fn name(&self) -> &str {
        NAME
    }
    fn describe(&self) -> &str {
        "blocks in files, read into host RAM on demand (pread; page cache dropped after each read)"
    }
    fn offers(&self) -> Offers {
        Offers { memories: vec![(NAME.into(), MemoryProps::FILES)], computes: vec![], channels: vec![NAME.into()] }
    }
    fn check_options(&self, options: &toml::Table) -> Result<(), String> {
        check_options(NAME, options, &[]).map_err(|e| e.message)
    }
    fn open(&self, node: &NodeInfo<'_>) -> Result<Box<dyn NodeBackend>, BackendError> {
        check_options(NAME, node.options, &[])?;
        Ok(Box::new(DiskNode))
    }
}

struct DiskNode;

impl NodeBackend for DiskNode {
    fn memory(&mut self, mem: &MemoryDevice) -> Result<Box<dyn MemoryStore>, BackendError> {
        Ok(Box::new(memory::DiskStore::new(mem)))
    }
    fn channel(&mut self, ch: &Channel, ends: Ends<'_>, events: EventSender) -> Result<Box<dyn ChannelUnit>, BackendError> {
        let unit = format!("{NAME}: {}", ch.name);
        if !ends.from.memory.props.file_backed {
            return Err(BackendError::new(
                unit,
                format!("a disk channel reads files; {} (kind `{}`) is not file-backed", ends.from.memory.name, ends.from.memory.kind),
            ));
        }
        if !ends.to.memory.props.host_visible {
            return Err(BackendError::new(
                unit,
                format!(
                    "a disk channel reads into host RAM; {} (kind `{}`) is not host-visible: go through a host memory",
                    ends.to.memory.name, ends.to.memory.kind
                ),
            ));
        }
        channel::open(ch, events)
    }
}

/// Drops the page cache's copy of `len` bytes at `offset` of `file` (clean pages only: a
/// file just written must be synced first).
pub fn forget_pages(file: &std::fs::File, offset: u64, len: u64) -> std::io::Result<()> {
    rustix::fs::fadvise(file, offset, std::num::NonZeroU64::new(len), rustix::fs::Advice::DontNeed).map_err(std::io::Error::from)
}

/// Bytes this process has caused to be fetched from storage (`read_bytes` of
/// `/proc/self/io`), or `None` where the kernel does not account them. Reads served from
/// the page cache do not count.
pub fn storage_read_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/io").ok()?;
    s.lines().find_map(|l| l.strip_prefix("read_bytes:")).and_then(|v| v.trim().parse().ok())
}

/// Returns the heap's free pages to the system before a block is read into it: blocks and
/// ray queues freed in any order leave free pages inside the heap that it would keep
/// resident, and the memory budget counts what the process holds.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[allow(unsafe_code)]
pub fn give_back_freed_heap() {
    // SAFETY: malloc_trim only releases memory the allocator holds free; it is thread-safe.
    unsafe {
        libc::malloc_trim(0);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
pub fn give_back_freed_heap() {}
