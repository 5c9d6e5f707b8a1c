//! Building a block store from a recipe (`kairos scene build --recipe`): a scene whose
//! `[[array]]`s place copies of real meshes, cut into blocks without ever flattening the
//! copies. Memory grows with a block, not with the scene: the copies stay as (mesh,
//! transform) pieces, the kd-tree's splits come from a sample of triangle centroids, and
//! each block gathers its triangles from the pieces whose bounds meet its region, builds its
//! BVH and is written before the next is begun.
//!
//! The shapes' large triangles (a hall's floor and walls) are cut into smaller ones first
//! (emitters excepted), so that no block's bounds span the scene.
//!
//! Invariants: regions are half-open boxes `[lo, hi)` that tile space, so every triangle
//! (by its centroid) lands in exactly one block; triangle ids count through the pieces in
//! order (the shapes' emitters, the rest of the shapes, then each array copy by copy), so a
//! recipe always builds the same store.

use crate::block::SceneBlock;
use crate::input_error::InputError;
use crate::mesh::Mesh;
use crate::scene::toml_scene::Recipe;
use crate::store::{self, BlockEntry, Emitter, Manifest};
use glam::{Mat4, Vec3};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Centroids sampled for the kd-tree's splits, about.
const SAMPLES: u64 = 2_000_000;
/// The shapes' triangles are cut until no edge is longer than the scene's diagonal over this.
const TESSELLATE: f32 = 64.0;

/// One mesh in world space: a shape set or one copy of an array.
struct Piece {
    mesh: Arc<Mesh>,
    to_world: Mat4,
    /// Per triangle, or one for all.
    material: Materials,
    /// The id of its first triangle.
    first_id: u32,
    lo: Vec3,
    hi: Vec3,
}

enum Materials {
    Each(Arc<Vec<u16>>),
    All(u16),
}

impl Piece {
    fn corners(&self, t: usize) -> [Vec3; 3] {
        self.mesh.triangles[t].map(|i| self.to_world.transform_point3(self.mesh.positions[i as usize]))
    }
    fn material(&self, t: usize) -> u16 {
        match &self.material {
            Materials::Each(v) => v[t],
            Materials::All(m) => *m,
        }
    }
}

/// A block's region of centroid space.
#[derive(Clone, Copy, Debug)]
struct Region {
    lo: Vec3,
    hi: Vec3,
}

impl Region {
    fn holds(&self, c: Vec3) -> bool {
        c.cmpge(self.lo).all() && c.cmplt(self.hi).all()
    }
    fn meets(&self, lo: Vec3, hi: Vec3) -> bool {
        hi.cmpge(self.lo).all() && lo.cmple(self.hi).all()
    }
}

/// What a build did, for the command's summary.
#[derive(Debug)]
pub struct Built {
    pub manifest: Manifest,
    pub dropped: u64,
}

/// Builds the store of `recipe` (read from `source`) into `dir` with about `n` blocks, on
/// `threads` threads. `progress(blocks done, blocks, triangles done)` follows each block.
pub fn build(
    recipe: &Recipe,
    source: &Path,
    n: usize,
    dir: &Path,
    threads: usize,
    progress: &(dyn Fn(usize, usize, u64) + Sync),
) -> Result<Built, InputError> {
    if n == 0 {
        return Err(InputError::new(dir, "--blocks", "zero blocks", "ask for at least one block"));
    }
    let pieces = pieces(recipe, source)?;
    let total: u64 = pieces.iter().map(|p| p.mesh.triangles.len() as u64).sum();
    let regions = regions(&pieces, total, n);
    let emitters = emitters(recipe, &pieces);
    let mut dropped = 0;
    let manifest = store::build_into(dir, |staging| {
        let next = AtomicUsize::new(0);
        let done = AtomicUsize::new(0);
        let tris_done = std::sync::atomic::AtomicU64::new(0);
        let results = parking_lot::Mutex::new(vec![None; regions.len()]);
        let failed = parking_lot::Mutex::new(None);
        std::thread::scope(|s| {
            for _ in 0..threads.max(1) {
                s.spawn(|| {
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= regions.len() || failed.lock().is_some() {
                            return;
                        }
                        match gather(&pieces, regions[i], i, staging) {
                            Ok((entry, dropped)) => {
                                let t = entry.as_ref().map_or(0, |e| e.triangles);
                                results.lock()[i] = Some((entry, dropped));
                                let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                                let td = tris_done.fetch_add(t, Ordering::Relaxed) + t;
                                progress(d, regions.len(), td);
                            }
                            Err(e) => *failed.lock() = Some(e),
                        }
                    }
                });
            }
        });
        if let Some(e) = failed.into_inner() {
            return Err(e);
        }
        // Regions no triangle's centroid fell in leave no block; the rest are renumbered in order.
        let mut blocks: Vec<BlockEntry> = Vec::new();
        for (entry, d) in results.into_inner().into_iter().map(|r| r.expect("every region gathered")) {
            dropped += d;
            if let Some(mut e) = entry {
                let want = format!("block-{:05}.kblk", blocks.len());
                if e.file != want {
                    std::fs::rename(staging.join(&e.file), staging.join(&want))
                        .map_err(|err| InputError::new(&staging.join(&e.file), "file", format!("cannot rename: {err}"), "check the disk"))?;
                    e.file = want;
                }
                blocks.push(e);
            }
        }
        let scene = &recipe.scene;
        let manifest = Manifest {
            format: store::FORMAT.into(),
            version: store::VERSION,
            source: source.display().to_string(),
            triangles: blocks.iter().map(|b| b.triangles).sum(),
            materials: scene.materials.clone(),
            emitters,
            environment: recipe.scene.lights.environment,
            camera: scene.camera.describe(),
            defaults: scene.defaults.clone(),
            blocks,
        };
        store::write_manifest(staging, &manifest)?;
        Ok(manifest)
    })?;
    Ok(Built { manifest, dropped })
}

/// Cuts the shapes' triangles longer than `limit` along an edge into four (midpoints),
/// until none is: a floor or wall of two triangles would give the block holding it bounds
/// the size of the scene, and every ray would visit that block.
fn tessellate(mesh: &Mesh, material_of: &[u16], limit: f32) -> (Mesh, Vec<u16>) {
    let mut out = Mesh { positions: Vec::new(), triangles: Vec::new() };
    let mut mats = Vec::new();
    let mut stack: Vec<([Vec3; 3], u16)> = (0..mesh.triangles.len()).map(|t| (mesh.corners(t), material_of[t])).collect();
    stack.reverse();
    while let Some((c, m)) = stack.pop() {
        let longest = (c[1] - c[0]).length().max((c[2] - c[1]).length()).max((c[0] - c[2]).length());
        if longest <= limit {
            let base = out.positions.len() as u32;
            out.positions.extend_from_slice(&c);
            out.triangles.push([base, base + 1, base + 2]);
            mats.push(m);
            continue;
        }
        let (ab, bc, ca) = ((c[0] + c[1]) * 0.5, (c[1] + c[2]) * 0.5, (c[2] + c[0]) * 0.5);
        // Each quarter keeps the winding (and so the facing) of the whole.
        for q in [[c[0], ab, ca], [ab, c[1], bc], [ca, bc, c[2]], [ab, bc, ca]] {
            stack.push((q, m));
        }
    }
    (out, mats)
}

fn pieces(recipe: &Recipe, source: &Path) -> Result<Vec<Piece>, InputError> {
    let s = &recipe.scene;
    let (lo, hi) = s.mesh.bounds();
    // Emitters keep their triangles (the manifest lists them as the scene gave them).
    let emits = |m: u16| s.materials[m as usize].emission.max_element() > 0.0;
    let limit = (hi - lo).length() / TESSELLATE;
    let mut plain = Mesh { positions: s.mesh.positions.clone(), triangles: Vec::new() };
    let mut plain_mats = Vec::new();
    let mut lit = Mesh { positions: s.mesh.positions.clone(), triangles: Vec::new() };
    let mut lit_mats = Vec::new();
    for (t, &m) in s.mesh.triangles.iter().zip(&s.material_of) {
        if emits(m) {
            lit.triangles.push(*t);
            lit_mats.push(m);
        } else {
            plain.triangles.push(*t);
            plain_mats.push(m);
        }
    }
    let (plain, plain_mats) = tessellate(&plain, &plain_mats, limit);
    let mut out = Vec::new();
    let mut next = 0u64;
    for (mesh, mats) in [(lit, lit_mats), (plain, plain_mats)] {
        if mesh.triangles.is_empty() {
            continue;
        }
        let (lo, hi) = mesh.bounds();
        let n = mesh.triangles.len() as u64;
        out.push(Piece { mesh: Arc::new(mesh), to_world: Mat4::IDENTITY, material: Materials::Each(Arc::new(mats)), first_id: next as u32, lo, hi });
        next += n;
    }
    for a in &recipe.arrays {
        let (mlo, mhi) = a.mesh.bounds();
        for m in &a.to_world {
            let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
            for k in 0..8 {
                let c =
                    Vec3::new(if k & 1 == 0 { mlo.x } else { mhi.x }, if k & 2 == 0 { mlo.y } else { mhi.y }, if k & 4 == 0 { mlo.z } else { mhi.z });
                let w = m.transform_point3(c);
                lo = lo.min(w);
                hi = hi.max(w);
            }
            // The copy's bounds hold its vertices: within them, every vertex is usable.
            if !(crate::mesh::usable(lo) && crate::mesh::usable(hi)) {
                return Err(InputError::new(
                    source,
                    "array",
                    format!("a copy reaches [{lo}] - [{hi}], beyond {:e} from the origin or not finite", crate::mesh::MAX_COORDINATE),
                    "give the array finite, smaller spacing, origin and transform",
                ));
            }
            if next + a.mesh.triangles.len() as u64 > u32::MAX as u64 {
                return Err(InputError::new(source, "array", "the recipe makes more than 2³² triangles", "place fewer copies"));
            }
            out.push(Piece { mesh: a.mesh.clone(), to_world: *m, material: Materials::All(a.material), first_id: next as u32, lo, hi });
            next += a.mesh.triangles.len() as u64;
        }
    }
    Ok(out)
}

/// The kd-tree's leaves: median splits of a weighted sample of centroids along the longest
/// axis, each side given blocks in proportion to the triangles it stands for.
fn regions(pieces: &[Piece], total: u64, n: usize) -> Vec<Region> {
    let stride = (total / SAMPLES).max(1);
    let mut samples: Vec<(Vec3, f64)> = Vec::new();
    for p in pieces {
        let t = p.mesh.triangles.len() as u64;
        let k = t.div_ceil(stride).max(1);
        let w = t as f64 / k as f64;
        for s in 0..k {
            let [a, b, c] = p.corners((s * t / k) as usize);
            samples.push(((a + b + c) / 3.0, w));
        }
    }
    let mut out = Vec::new();
    let all = Region { lo: Vec3::splat(f32::NEG_INFINITY), hi: Vec3::splat(f32::INFINITY) };
    split(&mut samples, all, n.max(1), &mut out);
    out
}

fn split(s: &mut [(Vec3, f64)], r: Region, n: usize, out: &mut Vec<Region>) {
    if n <= 1 || s.len() < 2 {
        out.push(r);
        return;
    }
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for (c, _) in s.iter() {
        lo = lo.min(*c);
        hi = hi.max(*c);
    }
    let ext = hi - lo;
    let axis = if ext.x >= ext.y && ext.x >= ext.z {
        0
    } else if ext.y >= ext.z {
        1
    } else {
        2
    };
    s.sort_unstable_by(|a, b| a.0[axis].total_cmp(&b.0[axis]));
    let left_blocks = n / 2;
    let want = s.iter().map(|x| x.1).sum::<f64>() * left_blocks as f64 / n as f64;
    let mut acc = 0.0;
    let mut mid = s.len() / 2;
    for (i, x) in s.iter().enumerate() {
        acc += x.1;
        if acc >= want {
            mid = (i + 1).clamp(1, s.len() - 1);
            break;
        }
    }
    // The plane sits at the first right sample; equal coordinates all go right.
    let v = s[mid].0[axis];
    let mid = s.partition_point(|x| x.0[axis] < v);
    if mid == 0 {
        out.push(r);
        return;
    }
    let (l, rr) = s.split_at_mut(mid);
    let (mut left, mut right) = (r, r);
    left.hi[axis] = v;
    right.lo[axis] = v;
    split(l, left, left_blocks, out);
    split(rr, right, n - left_blocks, out);
}

/// Gathers, builds and writes the block of region `r`; `None` for an empty region. Also
/// counts triangles dropped as degenerate once placed.
fn gather(pieces: &[Piece], r: Region, index: usize, dir: &Path) -> Result<(Option<BlockEntry>, u64), InputError> {
    let (mut corners, mut ids, mut materials) = (Vec::new(), Vec::new(), Vec::new());
    let mut dropped = 0;
    for p in pieces.iter().filter(|p| r.meets(p.lo, p.hi)) {
        for t in 0..p.mesh.triangles.len() {
            let c = p.corners(t);
            if !r.holds((c[0] + c[1] + c[2]) / 3.0) {
                continue;
            }
            if (c[1] - c[0]).cross(c[2] - c[0]).length_squared() == 0.0 {
                dropped += 1;
                continue;
            }
            corners.push(c);
            ids.push(p.first_id + t as u32);
            materials.push(p.material(t));
        }
    }
    if corners.is_empty() {
        return Ok((None, dropped));
    }
    let b = SceneBlock::from_triangles(index, &corners, &ids, &materials);
    drop((corners, ids, materials));
    Ok((Some(store::write_block(dir, &b)?), dropped))
}

/// Emitting triangles, in id order: the shapes' lights, then those of emitting arrays.
fn emitters(recipe: &Recipe, pieces: &[Piece]) -> Vec<Emitter> {
    let s = &recipe.scene;
    let mut out: Vec<Emitter> =
        s.lights.triangles.iter().zip(&s.lights.radiance).map(|(&corners, &radiance)| Emitter { corners, radiance }).collect();
    for p in &pieces[1..] {
        let e = s.materials[p.material(0) as usize].emission;
        if e.max_element() > 0.0 {
            for t in 0..p.mesh.triangles.len() {
                let c = p.corners(t);
                if (c[1] - c[0]).cross(c[2] - c[0]).length_squared() > 0.0 {
                    out.push(Emitter { corners: c, radiance: e });
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn recipe(count: [u32; 2]) -> (std::path::PathBuf, Recipe) {
        let dir = std::env::temp_dir().join(format!("kairos-recipe-{}-{}x{}", std::process::id(), count[0], count[1]));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("bunny.ply"), include_bytes!("../assets/bunny.ply")).unwrap();
        let text = format!(
            "[camera]\norigin = [0, 1, 6]\ntarget = [0, 0.5, 0]\nfov = 50\n\
             [materials.white]\nalbedo = [0.7, 0.7, 0.7]\n[materials.lamp]\nalbedo = [0, 0, 0]\nemission = [5, 5, 5]\n\
             [[shape]]\ntype = \"rectangle\"\nmaterial = \"white\"\ntransform = {{ scale = 4, rotate = {{ axis = [1, 0, 0], angle = -90 }} }}\n\
             [[array]]\ntype = \"mesh\"\nfile = \"bunny.ply\"\nmaterial = \"white\"\ntransform = {{ scale = 5 }}\n\
             count = [{}, {}]\nspacing = [1.0, 1.2]\norigin = [-1.5, 0, -1.5]\nturn = 40\n\
             [[array]]\ntype = \"rectangle\"\nmaterial = \"lamp\"\ntransform = {{ scale = 0.2, rotate = {{ axis = [1, 0, 0], angle = 90 }} }}\n\
             count = [2, 1]\nspacing = [2, 1]\norigin = [-1, 3, 0]\n",
            count[0], count[1]
        );
        let path = dir.join("r.toml");
        std::fs::write(&path, &text).unwrap();
        (dir, crate::scene::toml_scene::load_recipe(&path).unwrap())
    }

    #[test]
    fn a_recipe_store_holds_the_flattened_scene_once_with_its_large_triangles_cut() {
        let (dir, r) = recipe([3, 2]);
        let flat = crate::scene::toml_scene::load(&dir.join("r.toml")).unwrap();
        let out = dir.join("store");
        let built = build(&r, &dir.join("r.toml"), 7, &out, 2, &|_, _, _| {}).unwrap();
        let m = built.manifest;
        assert_eq!(built.dropped, 0);
        assert!((5..=7).contains(&m.blocks.len()), "{} blocks", m.blocks.len());
        assert_eq!(m.emitters.len(), flat.lights.triangles.len(), "emitters are not cut");
        let copies: usize = r.arrays.iter().map(|a| a.mesh.triangles.len() * a.to_world.len()).sum();
        let shapes = m.triangles as usize - copies;
        let flat_shapes = r.scene.mesh.triangles.len();
        assert!(shapes > flat_shapes, "the floor was cut: {shapes} triangles from {flat_shapes}");
        let (lo, hi) = flat.mesh.bounds();
        let limit = (hi - lo).length() / TESSELLATE;
        let area = |c: [Vec3; 3]| 0.5 * (c[1] - c[0]).cross(c[2] - c[0]).length() as f64;
        let (mut seen, mut cut) = (vec![0u8; flat.mesh.triangles.len()], vec![0u8; shapes]);
        let mut shape_area = vec![0f64; flat.materials.len()];
        for i in 0..m.blocks.len() {
            let b = store::load_block(&out, &m, i).unwrap();
            for (s, &id) in b.kernel.ids().iter().enumerate() {
                let got = b.kernel.corners(s);
                let id = id as usize;
                if id < shapes {
                    cut[id] += 1;
                    shape_area[b.material[s] as usize] += area(got);
                    let emits = flat.materials[b.material[s] as usize].emission.max_element() > 0.0;
                    let longest = (got[1] - got[0]).length().max((got[2] - got[1]).length()).max((got[0] - got[2]).length());
                    assert!(emits || longest <= limit * 1.0001, "a shape triangle {longest} long, over {limit}");
                    continue;
                }
                // Copies: exactly the flattened scene's triangles, ids shifted by the cut.
                let f = id - shapes + flat_shapes;
                seen[f] += 1;
                let want = flat.mesh.corners(f);
                for k in 0..3 {
                    assert!((want[k] - got[k]).length() < 1e-5, "triangle {f}: {want:?} vs {got:?}");
                }
                assert_eq!(b.material[s], flat.material_of[f]);
            }
        }
        assert!(seen[flat_shapes..].iter().all(|&c| c == 1), "each copied triangle in exactly one block");
        assert!(cut.iter().all(|&c| c == 1), "each cut triangle in exactly one block");
        let mut want_area = vec![0f64; flat.materials.len()];
        for t in 0..flat_shapes {
            want_area[flat.material_of[t] as usize] += area(flat.mesh.corners(t));
        }
        for (k, (a, w)) in shape_area.iter().zip(&want_area).enumerate() {
            assert!((a - w).abs() <= 1e-4 * w.max(1.0), "material {k}: shapes of area {a} in the store, {w} in the scene");
        }
        let sizes: Vec<u64> = m.blocks.iter().map(|b| b.triangles).collect();
        let (min, max) = (*sizes.iter().min().unwrap(), *sizes.iter().max().unwrap());
        assert!(max < 3 * min, "blocks of about equal size: {sizes:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn too_many_copies_to_flatten_point_to_the_recipe_build() {
        let (dir, _) = recipe([1, 1]);
        let text = std::fs::read_to_string(dir.join("r.toml")).unwrap().replace("count = [1, 1]", "count = [200, 100]");
        let e = crate::scene::toml_scene::parse(&dir.join("big.toml"), &text).unwrap_err();
        assert!(e.to_string().contains("--recipe"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
