//! CPU ray kernels over one block: closest hit and any hit, on a compressed-wide BVH
//! (obvhs CWBVH) of the block's own triangles; or, in a build with the `embree` feature and
//! with [`Tracer::Embree`] selected, through Embree 3 over the same triangles.

use crate::mesh::Mesh;
use crate::partition::Part;
use glam::{Vec3, Vec3A};
use obvhs::cwbvh::CwBvh;
use obvhs::ray::{Ray, RayHit};
use obvhs::triangle::Triangle;
use std::io::Read;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(feature = "embree")]
mod embree;

/// The kernel that traces blocks built from now on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Tracer {
    /// obvhs's CWBVH, pure Rust (the default).
    Obvhs,
    /// Embree 3, in a build with the `embree` cargo feature (`libembree-dev`).
    Embree,
}

impl Tracer {
    /// Its name on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Tracer::Obvhs => "obvhs",
            Tracer::Embree => "embree",
        }
    }
}

/// Block bytes above which rays are traced interleaved (`closest_many`): below it the block
/// stays in the caches and one ray at a time is faster. Measured with `kairos bench trace`
/// on the dragon's resolutions, one thread: one at a time was 1.2x faster at 11 K
/// triangles (0.7 MB) and 1.1x at 48 K (3.1 MB); interleaved 1.2x faster at 202 K (13 MB)
/// and 1.7x at 871 K (56 MB).
const INTERLEAVE_ABOVE: u64 = 8 << 20;

static EMBREE: AtomicBool = AtomicBool::new(false);

/// Selects the kernel for blocks built or read after this call. Embree in a build without
/// it, or where it cannot start, is an error that says how to get it.
pub fn select(t: Tracer) -> Result<(), String> {
    match t {
        Tracer::Obvhs => EMBREE.store(false, Ordering::Relaxed),
        #[cfg(feature = "embree")]
        Tracer::Embree => {
            embree::Scene::available()?;
            EMBREE.store(true, Ordering::Relaxed);
        }
        #[cfg(not(feature = "embree"))]
        Tracer::Embree => {
            return Err("this build has no Embree kernel: install libembree-dev and build with `cargo build --release --features embree`".into());
        }
    }
    Ok(())
}

pub fn selected() -> Tracer {
    if EMBREE.load(Ordering::Relaxed) { Tracer::Embree } else { Tracer::Obvhs }
}

/// The Embree scene of these triangles (BVH order) when Embree is selected. A build that
/// fails (Embree out of memory) leaves the block to the pure-Rust kernel, with a warning.
#[cfg(feature = "embree")]
fn fast_kernel(tris: &[Triangle]) -> Option<std::sync::Arc<embree::Scene>> {
    if selected() != Tracer::Embree {
        return None;
    }
    match embree::Scene::build(tris.iter().map(|t| [t.v0.into(), t.v1.into(), t.v2.into()])) {
        Ok(s) => Some(std::sync::Arc::new(s)),
        Err(e) => {
            tracing::warn!("{e}; this block is traced by the pure-Rust kernel");
            None
        }
    }
}

/// A scene block ready to trace: its triangles in BVH order and the mesh ids they came from.
#[derive(Clone)]
pub struct Block {
    tris: Vec<Triangle>,
    ids: Vec<u32>,
    bvh: CwBvh,
    /// Traced by the AVX2 traversal (`avx2`): this CPU has it and the BVH fits its stack.
    wide: bool,
    /// A block of a few dozen triangles, on a CPU with AVX2: all of them, tested whole.
    #[cfg(target_arch = "x86_64")]
    flat: Option<avx2::Flat>,
    pub lo: Vec3,
    pub hi: Vec3,
    /// The same triangles in Embree, when it was selected as the block was made.
    #[cfg(feature = "embree")]
    fast: Option<std::sync::Arc<embree::Scene>>,
}

impl std::fmt::Debug for Block {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Block").field("triangles", &self.tris.len()).field("lo", &self.lo).field("hi", &self.hi).finish()
    }
}

/// The closest hit: distance along the ray and the triangle. (Its id in the mesh is
/// `ids()[local]`, not read per hit: that load missed the cache on every hit of a big block.)
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    /// The triangle's index within the block (BVH order), for per-block shading data.
    pub local: u32,
}

impl Block {
    fn new(tris: Vec<Triangle>, ids: Vec<u32>, bvh: CwBvh, lo: Vec3, hi: Vec3) -> Block {
        #[cfg(feature = "embree")]
        let fast = fast_kernel(&tris);
        #[cfg(target_arch = "x86_64")]
        let wide = avx2::available() && tris.len() == bvh.primitive_indices.len() && avx2::fits(&bvh);
        #[cfg(not(target_arch = "x86_64"))]
        let wide = false;
        #[cfg(target_arch = "x86_64")]
        let flat = (avx2::available() && tris.len() <= avx2::FLAT_MAX).then(|| avx2::Flat::new(&tris));
        Block {
            tris,
            ids,
            wide,
            #[cfg(target_arch = "x86_64")]
            flat,
            bvh,
            lo,
            hi,
            #[cfg(feature = "embree")]
            fast,
        }
    }

    /// The kernel that traces it.
    pub fn tracer(&self) -> Tracer {
        #[cfg(feature = "embree")]
        if self.fast.is_some() {
            return Tracer::Embree;
        }
        Tracer::Obvhs
    }

    pub fn build(mesh: &Mesh, part: &Part) -> Block {
        let corners: Vec<[Vec3; 3]> = part.triangles.iter().map(|&t| mesh.corners(t as usize)).collect();
        let (mut b, _) = Block::from_triangles(&corners, &part.triangles);
        (b.lo, b.hi) = (part.lo, part.hi);
        b
    }

    /// A block of these triangles (`ids[i]` names triangle `i`), and the order the BVH put
    /// them in: slot `s` of the block holds input triangle `order[s]`.
    pub fn from_triangles(corners: &[[Vec3; 3]], ids: &[u32]) -> (Block, Vec<usize>) {
        let tris: Vec<Triangle> = corners.iter().map(|[a, b, c]| Triangle { v0: (*a).into(), v1: (*b).into(), v2: (*c).into() }).collect();
        // With Embree tracing, the CWBVH only orders the triangles and goes into stores: the
        // fastest build does.
        let params = if selected() == Tracer::Embree { obvhs::BvhBuildParams::fastest_build() } else { obvhs::BvhBuildParams::medium_build() };
        let bvh = obvhs::cwbvh::builder::build_cwbvh_from_tris(&tris, params, &mut Duration::default());
        let order: Vec<usize> = bvh.primitive_indices.iter().map(|&i| i as usize).collect();
        let ids = order.iter().map(|&i| ids[i]).collect();
        let tris = order.iter().map(|&i| tris[i]).collect();
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for p in corners.iter().flatten() {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        (Block::new(tris, ids, bvh, lo, hi), order)
    }

    /// Mesh ids of the block's triangles, in BVH order.
    pub fn ids(&self) -> &[u32] {
        &self.ids
    }

    /// The corners of the block's triangle `t` (BVH order).
    pub fn corners(&self, t: usize) -> [Vec3; 3] {
        let tr = &self.tris[t];
        [tr.v0.into(), tr.v1.into(), tr.v2.into()]
    }

    pub fn len(&self) -> usize {
        self.tris.len()
    }

    /// Bytes its vectors hold: triangles, ids, BVH nodes and primitive indices.
    pub fn heap_bytes(&self) -> u64 {
        (self.tris.len() * std::mem::size_of::<Triangle>()
            + self.ids.len() * 4
            + self.bvh.nodes.len() * std::mem::size_of::<obvhs::cwbvh::node::CwBvhNode>()
            + self.bvh.primitive_indices.len() * 4) as u64
            + self.fast_bytes()
    }

    /// What Embree keeps for the block, if it traces it, or the AVX2 kernel's copy of a small
    /// block's triangles.
    fn fast_bytes(&self) -> u64 {
        let mut bytes = 0;
        #[cfg(target_arch = "x86_64")]
        if let Some(f) = &self.flat {
            bytes += f.heap_bytes();
        }
        #[cfg(feature = "embree")]
        if let Some(s) = &self.fast {
            bytes += s.heap_bytes();
        }
        bytes
    }

    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    /// The nearest hit with `tmin < t < tmax`.
    pub fn closest(&self, origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> Option<Hit> {
        #[cfg(feature = "embree")]
        if let Some(s) = &self.fast {
            return s.closest(origin, dir, tmin, tmax).map(|(t, local)| Hit { t, local });
        }
        #[cfg(target_arch = "x86_64")]
        if let Some(f) = &self.flat {
            #[allow(unsafe_code)]
            // SAFETY: `flat` is made only where the CPU has AVX2 and FMA.
            return unsafe { f.closest((origin, dir, tmin, tmax)) }.map(|(t, local)| Hit { t, local });
        }
        #[cfg(target_arch = "x86_64")]
        if self.wide {
            #[allow(unsafe_code)]
            // SAFETY: `wide` holds only where the CPU has AVX2 and FMA and the BVH passed `fits`.
            return unsafe { avx2::closest(&self.bvh, &self.tris, (origin, dir, tmin, tmax)) }.map(|(t, local)| Hit { t, local });
        }
        self.closest_portable(origin, dir, tmin, tmax)
    }

    /// [`Block::closest`] by obvhs's own traversal, on any CPU.
    fn closest_portable(&self, origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> Option<Hit> {
        let ray = Ray::new(Vec3A::from(origin), Vec3A::from(dir), tmin, tmax);
        let mut hit = RayHit::none();
        let tris = &self.tris;
        let found = self.bvh.ray_traverse(ray, &mut hit, |r, i| {
            let t = tris[i].intersect(r);
            if t > tmin { t } else { f32::INFINITY }
        });
        found.then_some(Hit { t: hit.t, local: hit.primitive_id })
    }

    /// Whether anything lies with `tmin < t < tmax` (shadow rays).
    pub fn occluded(&self, origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> bool {
        #[cfg(feature = "embree")]
        if let Some(s) = &self.fast {
            return s.occluded(origin, dir, tmin, tmax);
        }
        #[cfg(target_arch = "x86_64")]
        if let Some(f) = &self.flat {
            #[allow(unsafe_code)]
            // SAFETY: as in `closest`.
            return unsafe { f.occluded((origin, dir, tmin, tmax)) };
        }
        #[cfg(target_arch = "x86_64")]
        if self.wide {
            #[allow(unsafe_code)]
            // SAFETY: as in `closest`.
            return unsafe { avx2::occluded(&self.bvh, &self.tris, (origin, dir, tmin, tmax)) };
        }
        self.occluded_portable(origin, dir, tmin, tmax)
    }

    /// [`Block::occluded`] by obvhs's own traversal, on any CPU.
    fn occluded_portable(&self, origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> bool {
        let ray = Ray::new(Vec3A::from(origin), Vec3A::from(dir), tmin, tmax);
        let tris = &self.tris;
        !self.bvh.ray_traverse_miss(ray, |r, i| {
            let t = tris[i].intersect(r);
            if t > tmin { t } else { f32::INFINITY }
        })
    }

    /// Whether [`Block::closest_many`] and [`Block::occluded_many`] trace rays interleaved.
    /// (Whole-path jobs still trace a ray at a time: handing the kernel a bounce of 1,024
    /// paths at once cost 5% of CPU time on the dragon under a sky, whose camera and shadow
    /// rays are coherent enough to hit the caches.)
    fn interleaves(&self) -> bool {
        self.wide && self.tracer() == Tracer::Obvhs && self.heap_bytes() > INTERLEAVE_ABOVE
    }

    /// [`Block::closest`] of rays `0..n` (`query(i)` is ray `i`'s origin, direction, `tmin`
    /// and `tmax`), into `out[i]`. Where the AVX2 traversal runs and the block is larger than
    /// the caches hold, several rays are traced at once so that their memory waits overlap.
    pub fn closest_many(&self, n: usize, query: impl Fn(usize) -> (Vec3, Vec3, f32, f32), out: &mut [Option<Hit>]) {
        assert!(out.len() >= n, "room for {n} answers");
        #[cfg(target_arch = "x86_64")]
        if self.interleaves() {
            #[allow(unsafe_code)]
            // SAFETY: as in `closest`.
            unsafe {
                avx2::closest_stream(&self.bvh, &self.tris, n, query, |i, h| out[i] = h.map(|(t, local)| Hit { t, local }))
            };
            return;
        }
        for (i, o) in out.iter_mut().enumerate().take(n) {
            let (origin, dir, tmin, tmax) = query(i);
            *o = self.closest(origin, dir, tmin, tmax);
        }
    }

    /// [`Block::occluded`] of rays `0..n`, as [`Block::closest_many`] traces them.
    pub fn occluded_many(&self, n: usize, query: impl Fn(usize) -> (Vec3, Vec3, f32, f32), out: &mut [bool]) {
        assert!(out.len() >= n, "room for {n} answers");
        #[cfg(target_arch = "x86_64")]
        if self.interleaves() {
            #[allow(unsafe_code)]
            // SAFETY: as in `closest`.
            unsafe {
                avx2::occluded_stream(&self.bvh, &self.tris, n, query, |i, b| out[i] = b)
            };
            return;
        }
        for (i, o) in out.iter_mut().enumerate().take(n) {
            let (origin, dir, tmin, tmax) = query(i);
            *o = self.occluded(origin, dir, tmin, tmax);
        }
    }

    /// Appends the block in the block-store encoding (little-endian; `store` documents it).
    pub fn encode(&self, out: &mut Vec<u8>) {
        let put = |out: &mut Vec<u8>, v: u32| out.extend_from_slice(&v.to_le_bytes());
        put(out, self.tris.len() as u32);
        put(out, self.bvh.nodes.len() as u32);
        put(out, self.bvh.primitive_indices.len() as u32);
        for v in [self.lo, self.hi] {
            out.extend_from_slice(bytemuck::cast_slice(&v.to_array()));
        }
        for t in &self.tris {
            for v in [t.v0, t.v1, t.v2] {
                out.extend_from_slice(bytemuck::cast_slice(&v.to_array()));
            }
        }
        out.extend_from_slice(bytemuck::cast_slice(&self.ids));
        out.extend_from_slice(bytemuck::cast_slice(&self.bvh.nodes));
        out.extend_from_slice(bytemuck::cast_slice(&self.bvh.primitive_indices));
        out.extend_from_slice(bytemuck::bytes_of(&self.bvh.total_aabb));
    }

    /// Reads what [`Block::encode`] wrote from `r`, each part straight into the vector that
    /// keeps it (no second copy of the block in memory). Errors say what is short or
    /// inconsistent.
    /// Reads what [`Block::encode`] wrote, from a file of at most `max_bytes`: every count is
    /// checked against that before anything is allocated, and every index of the BVH against
    /// what it indexes, so no file can make the reader or a later traversal fail.
    pub fn read(r: &mut dyn Read, max_bytes: u64) -> Result<Block, String> {
        fn fill(r: &mut dyn Read, buf: &mut [u8], what: &str) -> Result<(), String> {
            r.read_exact(buf).map_err(|e| format!("the {what}: {e}"))
        }
        fn pods<T: bytemuck::Pod>(r: &mut dyn Read, n: usize, what: &str) -> Result<Vec<T>, String> {
            let mut v = vec![T::zeroed(); n];
            fill(r, bytemuck::cast_slice_mut(&mut v), what)?;
            Ok(v)
        }
        let head: Vec<u32> = pods(r, 3, "header")?;
        let (ntri, nnode, nprim) = (head[0] as usize, head[1] as usize, head[2] as usize);
        if nprim != ntri {
            return Err(format!("{nprim} primitive indices for {ntri} triangles"));
        }
        let node_bytes = std::mem::size_of::<obvhs::cwbvh::node::CwBvhNode>() as u64;
        let need = 12 + 24 + ntri as u64 * (36 + 4 + 4) + nnode as u64 * node_bytes + 24;
        if need > max_bytes {
            return Err(format!("{ntri} triangles and {nnode} BVH nodes need {need} bytes; the file has {max_bytes}"));
        }
        let f: Vec<f32> = pods(r, 6, "bounds")?;
        let (lo, hi) = (Vec3::from_slice(&f[0..3]), Vec3::from_slice(&f[3..6]));
        // Corners are 9 f32 on disk and 12 in memory (SIMD layout): converted in chunks.
        let mut tris = Vec::with_capacity(ntri);
        let mut chunk = vec![0f32; 9 * 16384];
        while tris.len() < ntri {
            let n = (ntri - tris.len()).min(16384);
            fill(r, bytemuck::cast_slice_mut(&mut chunk[..9 * n]), "triangles")?;
            if chunk[..9 * n].iter().any(|v| !(v.is_finite() && v.abs() <= crate::mesh::MAX_COORDINATE)) {
                return Err("a triangle has a corner that is not finite or lies too far out".into());
            }
            tris.extend(chunk[..9 * n].chunks_exact(9).map(|c| Triangle {
                v0: Vec3A::from_slice(&c[0..3]),
                v1: Vec3A::from_slice(&c[3..6]),
                v2: Vec3A::from_slice(&c[6..9]),
            }));
        }
        let ids: Vec<u32> = pods(r, ntri, "triangle ids")?;
        let nodes: Vec<obvhs::cwbvh::node::CwBvhNode> = pods(r, nnode, "BVH nodes")?;
        let primitive_indices: Vec<u32> = pods(r, nprim, "primitive indices")?;
        if primitive_indices.iter().any(|&i| i as usize >= ntri) {
            return Err("the BVH refers past its triangles".into());
        }
        if let Some((i, why)) = nodes.iter().enumerate().find_map(|(i, n)| check_node(n, i, nnode, nprim).err().map(|w| (i, w))) {
            return Err(format!("BVH node {i} {why}"));
        }
        let total_aabb: Vec<obvhs::aabb::Aabb> = pods(r, 1, "BVH bounds")?;
        let bvh = CwBvh { nodes, primitive_indices, total_aabb: total_aabb[0], exact_node_aabbs: None, uses_spatial_splits: false };
        Ok(Block::new(tris, ids, bvh, lo, hi))
    }

    /// Where the ray enters and leaves the block's bounds (`None` if it misses them).
    pub fn entry(&self, origin: Vec3, dir: Vec3, tmax: f32) -> Option<(f32, f32)> {
        let (near, far) = crate::render::top::slabs(self.lo, self.hi, origin, dir.recip(), tmax);
        (near <= far).then_some((near, far))
    }
}

/// A CWBVH node's indices, as obvhs's traversal reads them (`CwBvhNode::child_node_index`,
/// `child_primitives`): internal children after their parent and inside the node array,
/// leaves' primitives inside the primitive array. Children after their parent also rules out
/// cycles, which would never end a traversal.
fn check_node(n: &obvhs::cwbvh::node::CwBvhNode, at: usize, nodes: usize, prims: usize) -> Result<(), &'static str> {
    let internal = n.imask.count_ones() as usize;
    if internal > 0 && (n.child_base_idx as usize <= at || n.child_base_idx as usize + internal > nodes) {
        return Err("has children outside the node array or before itself");
    }
    for c in 0..8 {
        let meta = n.child_meta[c];
        if n.imask & (1 << c) != 0 {
            if meta >> 5 != 1 || (meta & 31) < 24 {
                return Err("has a malformed internal child");
            }
        } else if meta != 0 {
            let (start, count) = (n.primitive_base_idx as usize + (meta & 31) as usize, (meta >> 5).count_ones() as usize);
            if start + count > prims {
                return Err("has a leaf past the primitives");
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::partition::partition;
    use kairos_runtime::rng;

    fn bunny() -> Mesh {
        crate::mesh::ply::parse("bunny.ply".as_ref(), include_bytes!("../assets/bunny.ply")).unwrap().0
    }

    /// Möller–Trumbore over every triangle: the answer the BVH must give.
    fn brute(mesh: &Mesh, o: Vec3, d: Vec3, tmin: f32) -> Option<(f32, u32)> {
        let mut best: Option<(f32, u32)> = None;
        for t in 0..mesh.triangles.len() {
            let [a, b, c] = mesh.corners(t);
            let (e1, e2) = (b - a, c - a);
            let p = d.cross(e2);
            let det = e1.dot(p);
            if det.abs() < 1e-12 {
                continue;
            }
            let s = o - a;
            let u = s.dot(p) / det;
            let q = s.cross(e1);
            let v = d.dot(q) / det;
            let tt = e2.dot(q) / det;
            if u >= 0.0 && v >= 0.0 && u + v <= 1.0 && tt > tmin && best.is_none_or(|b| tt < b.0) {
                best = Some((tt, t as u32));
            }
        }
        best
    }

    #[test]
    fn blocks_agree_with_brute_force() {
        let mesh = bunny();
        let (lo, hi) = mesh.bounds();
        let mut s = 17;
        for n in [1, 4, 16] {
            let blocks: Vec<Block> = partition(&mesh, n).iter().map(|p| Block::build(&mesh, p)).collect();
            assert_eq!(blocks.iter().map(|b| b.len()).sum::<usize>(), mesh.triangles.len());
            let mut hits = 0;
            for _ in 0..400 {
                let u = |s: &mut u64| rng::unit_f64(rng::splitmix64(s)) as f32;
                let o = lo + (hi - lo) * Vec3::new(u(&mut s), u(&mut s), u(&mut s)) * 1.4 - (hi - lo) * 0.2;
                let d = Vec3::new(u(&mut s) - 0.5, u(&mut s) - 0.5, u(&mut s) - 0.5).normalize();
                let want = brute(&mesh, o, d, 1e-4);
                let got = blocks.iter().filter_map(|b| b.closest(o, d, 1e-4, f32::INFINITY)).min_by(|a, b| a.t.total_cmp(&b.t));
                match (want, got) {
                    (None, None) => {}
                    (Some((t, _)), Some(h)) => {
                        hits += 1;
                        assert!((h.t - t).abs() <= 1e-4 * t.max(1.0), "n = {n}: t {} vs {t}", h.t);
                        let occl = blocks.iter().any(|b| b.occluded(o, d, 1e-4, t * 1.001));
                        assert!(occl);
                        assert!(!blocks.iter().any(|b| b.occluded(o, d, 1e-4, t * 0.999)));
                    }
                    (w, g) => panic!("n = {n}: brute force {w:?}, blocks {g:?}"),
                }
            }
            assert!(hits > 50, "too few rays hit the bunny to test anything: {hits}");
        }
    }

    /// The AVX2 traversal, one ray at a time and interleaved, finds obvhs's hits: the same
    /// triangle at the same `t`, and the same occlusion, with `tmax` short of the hit, at it
    /// and beyond it.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx2_traversal_finds_obvhs_hits() {
        if !avx2::available() {
            assert!(std::env::var("CI").is_err(), "CI=true: this CPU has no AVX2 and FMA, so the traversal the renderer uses here is untested");
            eprintln!("skipped: this CPU has no AVX2 and FMA; blocks are traced by obvhs's traversal");
            return;
        }
        let mesh = bunny();
        let block = Block::build(&mesh, &partition(&mesh, 1).remove(0));
        assert!(block.wide, "the bunny's BVH fits the AVX2 traversal's stack");
        let mut rays = crate::bench_trace::rays(&mesh, 20_000, false);
        rays.extend(crate::bench_trace::rays(&mesh, 2_000, true));
        let mut s = 3;
        let queries: Vec<_> = rays
            .iter()
            .map(|&(o, d)| {
                let far = match block.closest_portable(o, d, 0.0, f32::INFINITY) {
                    Some(h) => h.t * [0.5, 1.0, 1.5, f32::INFINITY][(rng::splitmix64(&mut s) % 4) as usize],
                    None => f32::INFINITY,
                };
                (o, d, 1e-4, far)
            })
            .collect();
        let mut many = vec![None; queries.len()];
        let mut blocked = vec![false; queries.len()];
        // SAFETY: `wide` was asserted above.
        #[allow(unsafe_code)]
        unsafe {
            avx2::closest_stream(&block.bvh, &block.tris, queries.len(), |i| queries[i], |i, h| many[i] = h.map(|(t, local)| Hit { t, local }));
            avx2::occluded_stream(&block.bvh, &block.tris, queries.len(), |i| queries[i], |i, b| blocked[i] = b);
        }
        let (mut hits, mut occl) = (0, 0);
        for (i, &(o, d, lo, hi)) in queries.iter().enumerate() {
            let want = block.closest_portable(o, d, lo, hi);
            assert_eq!(block.closest(o, d, lo, hi), want, "ray {i}, one at a time");
            assert_eq!(many[i], want, "ray {i}, interleaved");
            let want = block.occluded_portable(o, d, lo, hi);
            assert_eq!(block.occluded(o, d, lo, hi), want, "ray {i}: occlusion, one at a time");
            assert_eq!(blocked[i], want, "ray {i}: occlusion, interleaved");
            hits += many[i].is_some() as usize;
            occl += want as usize;
        }
        assert!(hits > 2_000 && occl > 2_000 && occl < queries.len() - 2_000, "too few hits to test: {hits} hits, {occl} blocked");
    }

    /// A block small enough to be tested whole finds the traversal's hits: the same triangle
    /// at `t` within float error (fused multiply-adds), and the same occlusion, short of the
    /// hit and past it.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn small_blocks_tested_whole_find_the_traversals_hits() {
        if !avx2::available() {
            assert!(std::env::var("CI").is_err(), "CI=true: this CPU has no AVX2 and FMA, so small blocks' kernel is untested");
            eprintln!("skipped: this CPU has no AVX2 and FMA; small blocks are traversed");
            return;
        }
        let mesh = bunny();
        let parts = partition(&mesh, 96);
        let (mut rays, mut hits, mut agree) = (0, 0, 0);
        for part in parts.iter().filter(|p| p.triangles.len() <= avx2::FLAT_MAX).take(8) {
            let block = Block::build(&mesh, part);
            assert!(block.flat.is_some(), "a block of {} triangles is tested whole", block.len());
            let sub = Mesh { triangles: part.triangles.iter().map(|&t| mesh.triangles[t as usize]).collect(), ..mesh.clone() };
            for (o, d) in crate::bench_trace::rays(&sub, 2_000, false) {
                rays += 1;
                let (want, got) = (block.closest_portable(o, d, 1e-4, f32::INFINITY), block.closest(o, d, 1e-4, f32::INFINITY));
                let same = match (want, got) {
                    (None, None) => true,
                    (Some(w), Some(g)) => w.local == g.local && (w.t - g.t).abs() <= 1e-5 * w.t.max(1.0),
                    _ => false,
                };
                let far = block.occluded(o, d, 1e-4, f32::INFINITY) == block.occluded_portable(o, d, 1e-4, f32::INFINITY);
                let short = want.is_none_or(|w| !block.occluded(o, d, 1e-4, w.t * 0.999));
                hits += want.is_some() as usize;
                agree += (same && far && short) as usize;
            }
        }
        assert!(rays >= 8_000 && hits > 1_000, "too few rays or hits to test: {rays} rays, {hits} hits");
        assert!(agree as f64 >= 0.999 * rays as f64, "{agree} of {rays} rays agree");
    }

    #[test]
    fn entry_distances_bound_the_hits() {
        let mesh = bunny();
        let blocks: Vec<Block> = partition(&mesh, 8).iter().map(|p| Block::build(&mesh, p)).collect();
        let (lo, hi) = mesh.bounds();
        let o = (lo + hi) * 0.5 + Vec3::new(0.0, 0.0, 10.0);
        for i in 0..100 {
            let target = lo + (hi - lo) * (i as f32 / 100.0);
            let d = (target - o).normalize();
            for b in &blocks {
                if let Some(h) = b.closest(o, d, 0.0, f32::INFINITY) {
                    let (near, far) = b.entry(o, d, f32::INFINITY).expect("a hit inside the bounds");
                    assert!(h.t >= near - 1e-4 && h.t <= far + 1e-4);
                }
            }
        }
    }

    /// Embree over a block's triangles against the pure-Rust kernel on the same block:
    /// (rays, rays whose closest hit names the same triangle at the same t, rays whose
    /// occlusion agrees at the hit's distance and at infinity).
    #[cfg(feature = "embree")]
    fn embree_agreement(mesh: &Mesh, rays: &[(Vec3, Vec3)]) -> (usize, usize, usize) {
        let block = Block::build(mesh, &partition(mesh, 1).remove(0));
        let fast = embree::Scene::build((0..block.len()).map(|t| block.corners(t))).unwrap();
        let (mut same_hit, mut same_occl) = (0, 0);
        for &(o, d) in rays {
            let ours = block.closest(o, d, 0.0, f32::INFINITY);
            let theirs = fast.closest(o, d, 0.0, f32::INFINITY);
            let agree = match (ours, theirs) {
                (None, None) => true,
                (Some(h), Some((t, local))) => h.local == local && (h.t - t).abs() <= 1e-4 * t.max(1.0),
                _ => false,
            };
            same_hit += agree as usize;
            let far = block.occluded(o, d, 0.0, f32::INFINITY) == fast.occluded(o, d, 0.0, f32::INFINITY);
            // Short of the hit both must see nothing (the shadow ray's use).
            let short = ours.is_none_or(|h| !block.occluded(o, d, 0.0, h.t * 0.999) && !fast.occluded(o, d, 0.0, h.t * 0.999));
            same_occl += (far && short) as usize;
        }
        (rays.len(), same_hit, same_occl)
    }

    #[cfg(feature = "embree")]
    #[test]
    fn embree_finds_the_pure_rust_kernels_hits_on_the_bunny() {
        let mesh = bunny();
        let rays = crate::bench_trace::rays(&mesh, 20_000, false);
        let (n, hit, occl) = embree_agreement(&mesh, &rays);
        assert!(hit as f64 >= 0.999 * n as f64, "closest hits agree on {hit} of {n} rays");
        assert!(occl as f64 >= 0.999 * n as f64, "occlusion agrees on {occl} of {n} rays");
    }

    /// The full dragon (871 K triangles, `scripts/fetch-meshes.sh`), a million incoherent
    /// rays, as `kairos bench trace` traces them.
    #[cfg(feature = "embree")]
    #[test]
    #[ignore = "needs data/meshes/dragon_vrip.ply.gz (scripts/fetch-meshes.sh); run with --include-ignored"]
    fn embree_finds_the_pure_rust_kernels_hits_on_the_dragon() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/meshes/dragon_vrip.ply.gz");
        let (mesh, _) = crate::mesh::load(&path).unwrap_or_else(|e| panic!("{e}: run scripts/fetch-meshes.sh"));
        let rays = crate::bench_trace::rays(&mesh, 1_000_000, false);
        let (n, hit, occl) = embree_agreement(&mesh, &rays);
        eprintln!("dragon: closest hits agree on {hit} of {n} rays, occlusion on {occl}");
        assert!(hit as f64 >= 0.999 * n as f64, "closest hits agree on {hit} of {n} rays");
        assert!(occl as f64 >= 0.999 * n as f64, "occlusion agrees on {occl} of {n} rays");
    }
}
