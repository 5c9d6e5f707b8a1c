//! Block stores: a scene cut into blocks on disk, written by `kairos scene build` and read by
//! `kairos render DIR` (through the disk backend, block by block as jobs need them).
//!
//! A store is a directory holding `manifest.json` and one `block-NNNNN.kblk` per block.
//! The manifest carries the format name and version, the source, the scene-wide small data
//! (materials, emitting triangles, camera, render defaults) and per block its file, triangle
//! count, byte size, bounds and CRC-32. A block file is little-endian: the magic
//! `KAIROSBK`, the format version (u32), then the kernel's encoding (counts, bounds,
//! triangles in BVH order as 9 f32, mesh ids, CWBVH nodes of 80 bytes, primitive indices,
//! BVH bounds) and one u16 material per triangle.
//!
//! Invariants: each triangle of the source is in exactly one block; block bounds may overlap;
//! a store being rebuilt is written beside the old one and swapped in only when complete, so
//! a failed build never damages a store that was there.

use crate::block::SceneBlock;
use crate::camera::CameraDesc;
use crate::input_error::InputError;
use crate::partition::partition;
use crate::render::SceneView;
use crate::scene::{Lights, Material, RenderDefaults, Scene};
use glam::Vec3;
use serde::{Deserialize, Serialize};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub const FORMAT: &str = "kairos-block-store";
pub const VERSION: u32 = 1;
const MAGIC: &[u8; 8] = b"KAIROSBK";
const MANIFEST: &str = "manifest.json";

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub format: String,
    pub version: u32,
    /// The scene file the store was built from.
    pub source: String,
    pub triangles: u64,
    pub materials: Vec<Material>,
    pub emitters: Vec<Emitter>,
    /// The constant environment's radiance (absent: none).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub environment: Vec3,
    pub camera: CameraDesc,
    pub defaults: RenderDefaults,
    pub blocks: Vec<BlockEntry>,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Emitter {
    pub corners: [Vec3; 3],
    pub radiance: Vec3,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BlockEntry {
    pub file: String,
    pub triangles: u64,
    /// Size of the block file.
    pub file_bytes: u64,
    /// What the block costs to hold in memory (the runtime's view of its size).
    pub bytes: u64,
    pub lo: Vec3,
    pub hi: Vec3,
    pub crc32: u32,
}

impl Manifest {
    pub fn view(&self) -> Result<SceneView, String> {
        let camera = self.camera.build().map_err(|e| format!("camera: {e}"))?;
        let mut lights = Lights::from_emitters(self.emitters.iter().map(|e| (e.corners, e.radiance)));
        lights.environment = self.environment;
        Ok(SceneView { materials: self.materials.clone(), lights, camera })
    }

    /// A human summary (`kairos scene info`).
    pub fn summary(&self) -> String {
        let total = self.blocks.iter().fold(0u64, |a, b| a.saturating_add(b.file_bytes));
        let mut s = format!(
            "{FORMAT} v{}: {} triangles in {} blocks, {:.1} MiB on disk, {} materials, {} emitting triangles\nsource: {}\n",
            self.version,
            self.triangles,
            self.blocks.len(),
            total as f64 / (1 << 20) as f64,
            self.materials.len(),
            self.emitters.len(),
            self.source
        );
        s += "block  triangles   MiB (mem)  bounds\n";
        for (i, b) in self.blocks.iter().enumerate() {
            s += &format!(
                "{i:>5} {:>10} {:>10.2}  [{:.3} {:.3} {:.3}] - [{:.3} {:.3} {:.3}]\n",
                b.triangles,
                b.bytes as f64 / (1 << 20) as f64,
                b.lo.x,
                b.lo.y,
                b.lo.z,
                b.hi.x,
                b.hi.y,
                b.hi.z
            );
        }
        s
    }
}

fn is_zero(v: &Vec3) -> bool {
    *v == Vec3::ZERO
}

fn io(path: &Path, what: &str, e: std::io::Error) -> InputError {
    InputError::new(path, "file", format!("cannot {what}: {e}"), "check the path and its permissions")
}

/// Cuts `scene` into `n` blocks and writes the store to `dir`. `progress(done, total)` is
/// called after each block. A `dir` that exists must be empty or a block store (which is
/// replaced only once the new one is complete).
pub fn build(scene: &Scene, source: &Path, n: usize, dir: &Path, progress: &dyn Fn(usize, usize)) -> Result<Manifest, InputError> {
    if n == 0 {
        return Err(InputError::new(dir, "--blocks", "zero blocks", "ask for at least one block"));
    }
    build_into(dir, |staging| write_all(scene, source, n, staging, progress))
}

/// Runs `write` on a staging directory beside `dir` and swaps the result in once it is
/// complete. A `dir` that exists must be empty or a block store.
pub fn build_into(dir: &Path, write: impl FnOnce(&Path) -> Result<Manifest, InputError>) -> Result<Manifest, InputError> {
    if dir.exists() {
        let empty = std::fs::read_dir(dir).map_err(|e| io(dir, "list", e))?.next().is_none();
        if !empty && !dir.join(MANIFEST).exists() {
            return Err(InputError::new(dir, "directory", "exists and is not a block store", "choose a new or empty directory; nothing was written"));
        }
    }
    let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "store".into());
    let staging = dir.with_file_name(format!(".{name}.building-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&staging);
    std::fs::create_dir_all(&staging).map_err(|e| io(&staging, "create", e))?;
    let manifest = match write(&staging) {
        Ok(m) => m,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&staging);
            return Err(e);
        }
    };
    if dir.exists() {
        let old = dir.with_file_name(format!(".{name}.old-{}", std::process::id()));
        std::fs::rename(dir, &old).map_err(|e| io(dir, "move aside", e))?;
        std::fs::rename(&staging, dir).map_err(|e| io(dir, "move into place", e))?;
        let _ = std::fs::remove_dir_all(&old);
    } else {
        if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|e| io(parent, "create", e))?;
        }
        std::fs::rename(&staging, dir).map_err(|e| io(dir, "move into place", e))?;
    }
    Ok(manifest)
}

/// Writes block `b` as `block-NNNNN.kblk` in `dir`, on disk (synced) when this returns.
pub fn write_block(dir: &Path, b: &SceneBlock) -> Result<BlockEntry, InputError> {
    let mut bytes = Vec::with_capacity(b.bytes() as usize + 16);
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&VERSION.to_le_bytes());
    bytes.extend_from_slice(&b.encode());
    let file = format!("block-{:05}.kblk", b.index);
    let path = dir.join(&file);
    let write = || -> std::io::Result<()> {
        let mut f = std::fs::File::create(&path)?;
        std::io::Write::write_all(&mut f, &bytes)?;
        f.sync_data()
    };
    write().map_err(|e| io(&path, "write", e))?;
    Ok(BlockEntry {
        file,
        triangles: b.kernel.len() as u64,
        file_bytes: bytes.len() as u64,
        bytes: b.bytes(),
        lo: b.kernel.lo,
        hi: b.kernel.hi,
        crc32: crc32fast::hash(&bytes),
    })
}

/// Writes the manifest, last: a directory without one is no store.
pub fn write_manifest(dir: &Path, manifest: &Manifest) -> Result<(), InputError> {
    let path = dir.join(MANIFEST);
    let json = serde_json::to_string_pretty(manifest).expect("a manifest serialises");
    std::fs::write(&path, json).map_err(|e| io(&path, "write", e))
}

fn write_all(scene: &Scene, source: &Path, n: usize, dir: &Path, progress: &dyn Fn(usize, usize)) -> Result<Manifest, InputError> {
    let parts = partition(&scene.mesh, n);
    let mut blocks = Vec::with_capacity(parts.len());
    for (i, p) in parts.iter().enumerate() {
        blocks.push(write_block(dir, &SceneBlock::build(scene, i, p))?);
        progress(i + 1, parts.len());
    }
    let manifest = Manifest {
        format: FORMAT.into(),
        version: VERSION,
        source: source.display().to_string(),
        triangles: scene.mesh.triangles.len() as u64,
        materials: scene.materials.clone(),
        emitters: scene.lights.triangles.iter().zip(&scene.lights.radiance).map(|(&corners, &radiance)| Emitter { corners, radiance }).collect(),
        environment: scene.lights.environment,
        camera: scene.camera.describe(),
        defaults: scene.defaults.clone(),
        blocks,
    };
    write_manifest(dir, &manifest)?;
    Ok(manifest)
}

/// Whether `path` is a block store (a directory with a manifest).
pub fn is_store(path: &Path) -> bool {
    path.is_dir() && path.join(MANIFEST).is_file()
}

/// Reads and checks a store's manifest.
pub fn open(dir: &Path) -> Result<Manifest, InputError> {
    let path = dir.join(MANIFEST);
    let text = std::fs::read_to_string(&path).map_err(|e| io(&path, "read", e))?;
    let m: Manifest = serde_json::from_str(&text)
        .map_err(|e| InputError::new(&path, format!("{}:{}", e.line(), e.column()), e.to_string(), "rebuild the store with `kairos scene build`"))?;
    if m.format != FORMAT || m.version != VERSION {
        return Err(InputError::new(
            &path,
            "format",
            format!("`{}` version {}; this build reads `{FORMAT}` version {VERSION}", m.format, m.version),
            "rebuild the store with this kairos's `kairos scene build`",
        ));
    }
    // Sizes are summed and scaled downstream: none may be near u64's end.
    if let Some((i, b)) = m.blocks.iter().enumerate().find(|(_, b)| b.bytes > 1 << 60 || b.file_bytes > 1 << 60) {
        return Err(InputError::new(
            &path,
            format!("blocks[{i}]"),
            format!("a block of {} bytes ({} on disk)", b.bytes, b.file_bytes),
            "rebuild the store",
        ));
    }
    let counted = m.blocks.iter().try_fold(0u64, |a, b| a.checked_add(b.triangles));
    if m.blocks.is_empty() || counted != Some(m.triangles) {
        return Err(InputError::new(&path, "blocks", "the blocks do not hold the scene's triangles", "rebuild the store"));
    }
    Ok(m)
}

/// Reads block `i`, checking its size, checksum and contents against the manifest.
pub fn load_block(dir: &Path, m: &Manifest, i: usize) -> Result<SceneBlock, InputError> {
    let path: PathBuf = dir.join(&m.blocks[i].file);
    let mut f = std::fs::File::open(&path).map_err(|err| io(&path, "read", err))?;
    read_block(&mut f, m, i).map_err(|what| damaged(&path, what))
}

fn damaged(path: &Path, what: String) -> InputError {
    InputError::new(path, "block", what, "the store is damaged; rebuild it with `kairos scene build`")
}

/// Block `i` as the disk backend holds it: its file, read on demand by the disk channel
/// with the checks of [`load_block`].
pub fn on_disk(dir: &Path, m: &Manifest, i: usize) -> kairos_runtime::OnDisk {
    let path = dir.join(&m.blocks[i].file);
    let (m2, p2) = (Arc::new(m.clone()), path.clone());
    let load: kairos_runtime::ondisk::LoadFn = Arc::new(move |r: &mut dyn Read| {
        let b = read_block(r, &m2, i).map_err(|what| damaged(&p2, what).to_string())?;
        Ok(Arc::new(b) as kairos_runtime::Payload)
    });
    kairos_runtime::OnDisk { path, offset: 0, len: m.blocks[i].file_bytes, load }
}

/// Reads block `i` of `m` from `r` (a block file from its start), checking length and
/// CRC-32 as it goes, so the block is built in place with no copy of its file in memory.
pub fn read_block(r: &mut dyn Read, m: &Manifest, i: usize) -> Result<SceneBlock, String> {
    let e = &m.blocks[i];
    let mut r = Checked { inner: r, crc: crc32fast::Hasher::new(), n: 0 };
    let mut head = [0u8; 12];
    r.read_exact(&mut head).map_err(|err| format!("the header: {err} ({} bytes; the manifest says {})", r.n, e.file_bytes))?;
    if &head[..8] != MAGIC || u32::from_le_bytes(head[8..12].try_into().expect("4 bytes")) != VERSION {
        return Err("not a kairos block file of this version".into());
    }
    let b = SceneBlock::read(i, &mut r, m.materials.len(), e.file_bytes);
    // Whatever the block's reader made of them, the bytes must be the manifest's.
    let mut rest = Vec::new();
    let _ = (&mut r).take(1 << 20).read_to_end(&mut rest);
    let crc = r.crc.clone().finalize();
    if r.n != e.file_bytes || crc != e.crc32 {
        return Err(format!("{} bytes with CRC-32 {crc:08x}; the manifest says {} bytes, {:08x}", r.n, e.file_bytes, e.crc32));
    }
    let b = b?;
    if b.kernel.len() as u64 != e.triangles {
        return Err(format!("{} triangles; the manifest says {}", b.kernel.len(), e.triangles));
    }
    Ok(b)
}

/// A reader that counts and checksums what passes through it.
struct Checked<'a> {
    inner: &'a mut dyn Read,
    crc: crc32fast::Hasher,
    n: u64,
}

impl Read for Checked<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let got = self.inner.read(buf)?;
        self.crc.update(&buf[..got]);
        self.n += got as u64;
        Ok(got)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("kairos-store-{}-{name}", std::process::id()))
    }

    #[test]
    fn a_store_holds_every_triangle_once_and_reads_back() {
        let scene = crate::scene::default_scene(32, 32).unwrap();
        let d = dir("roundtrip");
        let _ = std::fs::remove_dir_all(&d);
        let m = build(&scene, Path::new("default"), 8, &d, &|_, _| {}).unwrap();
        assert_eq!(open(&d).unwrap(), m);
        let mut seen = vec![0u32; scene.mesh.triangles.len()];
        for i in 0..m.blocks.len() {
            let b = load_block(&d, &m, i).unwrap();
            let fresh = SceneBlock::build(&scene, i, &partition(&scene.mesh, 8)[i]);
            assert_eq!(b.kernel.ids(), fresh.kernel.ids());
            assert_eq!(b.material, fresh.material);
            for &t in b.kernel.ids() {
                seen[t as usize] += 1;
            }
            let (o, dir) = ((b.kernel.lo + b.kernel.hi) * 0.5 + Vec3::new(0.0, 0.0, 5.0), Vec3::NEG_Z);
            assert_eq!(b.kernel.closest(o, dir, 0.0, f32::INFINITY), fresh.kernel.closest(o, dir, 0.0, f32::INFINITY));
        }
        assert!(seen.iter().all(|&c| c == 1), "each triangle in exactly one block");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn damage_is_reported_and_a_rebuild_never_harms_what_was_there() {
        let scene = crate::scene::default_scene(8, 8).unwrap();
        let d = dir("damage");
        let _ = std::fs::remove_dir_all(&d);
        let m = build(&scene, Path::new("default"), 4, &d, &|_, _| {}).unwrap();
        let f = d.join(&m.blocks[2].file);
        let mut bytes = std::fs::read(&f).unwrap();
        bytes[100] ^= 0xff;
        std::fs::write(&f, &bytes).unwrap();
        let e = load_block(&d, &m, 2).unwrap_err();
        assert!(e.to_string().contains("CRC-32") && e.to_string().contains("block-00002.kblk"), "{e}");
        std::fs::write(&f, &bytes[..50]).unwrap();
        assert!(load_block(&d, &m, 2).unwrap_err().to_string().contains("50 bytes"));
        let text = std::fs::read_to_string(d.join(MANIFEST)).unwrap().replace("\"version\": 1", "\"version\": 99");
        std::fs::write(d.join(MANIFEST), text).unwrap();
        assert!(open(&d).unwrap_err().to_string().contains("version 99"));
        // Rebuilding over it replaces it whole.
        build(&scene, Path::new("default"), 3, &d, &|_, _| {}).unwrap();
        assert_eq!(open(&d).unwrap().blocks.len(), 3);
        assert!(!d.join("block-00003.kblk").exists());
        // A directory that is not a store is never written into.
        let other = dir("other");
        std::fs::create_dir_all(&other).unwrap();
        std::fs::write(other.join("notes.txt"), "mine").unwrap();
        let e = build(&scene, Path::new("default"), 2, &other, &|_, _| {}).unwrap_err();
        assert!(e.to_string().contains("not a block store"), "{e}");
        assert_eq!(std::fs::read_dir(&other).unwrap().count(), 1);
        let _ = std::fs::remove_dir_all(&d);
        let _ = std::fs::remove_dir_all(&other);
    }
}
