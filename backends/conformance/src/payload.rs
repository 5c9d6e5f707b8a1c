//! Payloads the suite sends: distinct bytes, as loaded data or as an extent of a file.

use kairos_runtime::OnDisk;
use kairos_runtime::data::Payload;
use kairos_runtime::dcg::MemoryDevice;
use kairos_runtime::ondisk::LoadFn;
use std::io::{Read, Write};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// A checksum of bytes that a reordering, a truncation or a changed byte changes.
pub fn checksum(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)) ^ bytes.len() as u64
}

pub(crate) fn unique() -> u64 {
    static N: AtomicU64 = AtomicU64::new(0);
    N.fetch_add(1, Ordering::Relaxed)
}

/// `len` bytes that differ from those of any other `seed`.
pub(crate) fn bytes(len: usize, seed: u64) -> Vec<u8> {
    (0..len as u64).map(|i| ((i ^ seed).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 56) as u8).collect()
}

/// The block as `mem` holds it: the bytes themselves, or for a file-backed memory an extent
/// of a file in `scratch` whose loader gives them back as a `Vec<u8>`.
pub(crate) fn held_by(mem: &MemoryDevice, data: &[u8], scratch: &Path) -> Result<Payload, String> {
    if !mem.props.file_backed {
        return Ok(Arc::new(data.to_vec()));
    }
    let path = scratch.join(format!("extent-{}.bin", unique()));
    let mut f = std::fs::File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    f.write_all(b"head").and_then(|_| f.write_all(data)).and_then(|_| f.sync_all()).map_err(|e| format!("{}: {e}", path.display()))?;
    let load: LoadFn = Arc::new(|r: &mut dyn Read| {
        let mut v = Vec::new();
        r.read_to_end(&mut v).map_err(|e| e.to_string())?;
        Ok(Arc::new(v) as Payload)
    });
    Ok(Arc::new(OnDisk { path, offset: 4, len: data.len() as u64, load }))
}

/// The bytes of a payload host code can read.
pub(crate) fn as_bytes(p: &Payload) -> Result<&[u8], String> {
    p.downcast_ref::<Vec<u8>>().map(|v| v.as_slice()).ok_or_else(|| "it arrived as something other than the bytes sent".to_string())
}
