//! Blocks kept in a file rather than in memory: what a disk memory holds. A disk channel
//! (or the virtual clock, which still does the real work) reads the extent and hands the
//! loaded payload to the memory it arrives in.
//!
//! The app owns the format: its loader pulls the extent's bytes from a reader, in whatever
//! pieces let it build the payload in place (no second copy of the block), and must consume
//! the extent exactly.

use crate::data::Payload;
use std::fs::File;
use std::io::Read;
use std::os::unix::fs::FileExt;
use std::path::PathBuf;
use std::sync::Arc;

/// Builds a payload from the bytes of an extent.
pub type LoadFn = Arc<dyn Fn(&mut dyn Read) -> Result<Payload, String> + Send + Sync>;

/// A block's bytes in a file: `len` bytes at `offset` of `path`.
#[derive(Clone)]
pub struct OnDisk {
    pub path: PathBuf,
    pub offset: u64,
    pub len: u64,
    pub load: LoadFn,
}

impl std::fmt::Debug for OnDisk {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnDisk").field("path", &self.path).field("offset", &self.offset).field("len", &self.len).finish()
    }
}

impl OnDisk {
    /// Reads the extent from `file` (which must be `self.path`, opened) with positioned
    /// reads, so one open file serves reads from many threads, and loads it.
    pub fn read_from(&self, file: &File) -> Result<Payload, String> {
        let mut r = ExtentReader { file, pos: self.offset, end: self.offset + self.len };
        let p = (self.load)(&mut r).map_err(|e| format!("{}: {e}", self.path.display()))?;
        if r.pos != r.end {
            return Err(format!(
                "{}: the loader left {} of the extent's {} bytes unread (a bug in its format)",
                self.path.display(),
                r.end - r.pos,
                self.len
            ));
        }
        Ok(p)
    }

    /// Opens the file and reads the extent.
    pub fn read(&self) -> Result<Payload, String> {
        let f = File::open(&self.path).map_err(|e| format!("{}: cannot open: {e}", self.path.display()))?;
        self.read_from(&f)
    }
}

/// `payload` as jobs read it: an [`OnDisk`] extent loaded, anything else as it is. Returns
/// the payload and the bytes read from the file.
pub fn materialize(payload: Payload) -> Result<(Payload, u64), String> {
    match payload.downcast_ref::<OnDisk>() {
        Some(d) => Ok((d.read()?, d.len)),
        None => Ok((payload, 0)),
    }
}

struct ExtentReader<'a> {
    file: &'a File,
    pos: u64,
    end: u64,
}

impl Read for ExtentReader<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = (buf.len() as u64).min(self.end - self.pos) as usize;
        if n == 0 {
            return Ok(0);
        }
        let got = self.file.read_at(&mut buf[..n], self.pos)?;
        self.pos += got as u64;
        Ok(got)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_extent_loads_exactly_and_a_short_loader_is_caught() {
        let path = std::env::temp_dir().join(format!("kairos-ondisk-{}", std::process::id()));
        std::fs::write(&path, b"headBODYtail").unwrap();
        let whole: LoadFn = Arc::new(|r: &mut dyn Read| {
            let mut s = String::new();
            r.read_to_string(&mut s).map_err(|e| e.to_string())?;
            Ok(Arc::new(s) as Payload)
        });
        let d = OnDisk { path: path.clone(), offset: 4, len: 4, load: whole };
        let (p, n) = materialize(Arc::new(d.clone())).unwrap();
        assert_eq!((p.downcast_ref::<String>().unwrap().as_str(), n), ("BODY", 4));
        let short: LoadFn = Arc::new(|r: &mut dyn Read| {
            let mut b = [0u8; 2];
            r.read_exact(&mut b).map_err(|e| e.to_string())?;
            Ok(Arc::new(b) as Payload)
        });
        let e = OnDisk { load: short, ..d }.read().unwrap_err();
        assert!(e.contains("left 2") && e.contains("kairos-ondisk"), "{e}");
        let (p, n) = materialize(Arc::new(7u32)).unwrap();
        assert_eq!((*p.downcast_ref::<u32>().unwrap(), n), (7, 0));
        std::fs::remove_file(&path).unwrap();
    }
}
