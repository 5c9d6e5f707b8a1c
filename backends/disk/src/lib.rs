//! The disk backend: a memory device backed by files (`disk`) and the channel that reads
//! them into host RAM (`disk`).
//!
//! A disk memory holds [`OnDisk`] extents, never bytes: its blocks are on the disk. The
//! channel reads an extent with positioned reads into the payload the app's loader builds,
//! then tells the kernel to drop the extent's pages from the page cache
//! (`posix_fadvise(DONTNEED)`), as the memory also does when it is given an extent. So a
//! block that leaves RAM is gone from this machine's memory, and reading it again reads the
//! disk: the runtime's residency is the only cache.
//!
//! Writing to disk (spilling movable blocks) is not offered: a `disk` channel must go from
//! a disk memory to a host memory.

mod channel;
mod memory;

pub use channel::DiskChannel;
pub use memory::DiskMemory;

use kairos_runtime::Registry;
use std::sync::Arc;

/// Registers `disk` as a memory and as a channel backend.
pub fn register(r: &mut Registry) {
    r.add_memory("disk", Arc::new(DiskMemory));
    r.add_channel("disk", Arc::new(DiskChannel));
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
