//! Closest-hit and any-hit traversal of a block's CWBVH (obvhs's nodes, unchanged) on
//! x86-64 with AVX2 and FMA, one ray at a time:
//! - a node's eight children are tested in one pass: their quantised planes are widened from
//!   bytes in registers and the ray is carried into the node's grid, so the nodes stay 80
//!   bytes and the block's memory does not grow;
//! - closest hit visits hit children nearest first, their entry distances on the stack, so
//!   an entry beyond the closest hit so far is dropped when it comes up;
//! - any hit takes children in the order they come and stops at the first hit.
//!
//! Triangles are tested with the arithmetic of obvhs's `Triangle::intersect`, so a hit's `t`
//! is the portable traversal's to the bit. Used only where [`available`] says the CPU has
//! the instructions and the BVH is shallow enough for the fixed stack ([`fits`]).
#![allow(unsafe_code)] // SIMD intrinsics, and unchecked indices that `fits` proves in bounds.

use obvhs::cwbvh::CwBvh;
use obvhs::cwbvh::node::CwBvhNode;
use obvhs::triangle::Triangle;
use std::arch::x86_64::*;
use std::mem::MaybeUninit;

/// A ray's traversal stack: entries below its top were written, the rest never read (so
/// it is not cleared a ray, which cost a 2 KiB memset per closest hit).
type Stack<T> = [MaybeUninit<T>; STACK];

/// Stack entries: a traversal pushes at most 7 net entries a level.
const STACK: usize = 256;
const LEAF: u32 = 1 << 31;

/// Whether this CPU runs the traversal (checked once).
pub fn available() -> bool {
    static YES: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *YES.get_or_init(|| is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"))
}

/// Whether the traversal may run on `bvh` with unchecked indices: every node passes the
/// block reader's check (`check_node`: children after their parent and inside the nodes,
/// leaves inside the primitives), the tree is at most `STACK / 8` deep, and the block has
/// fewer than 2^29 triangles (a leaf's first triangle is kept in 29 bits of its reference).
pub fn fits(bvh: &CwBvh) -> bool {
    let (nodes, prims) = (bvh.nodes.len(), bvh.primitive_indices.len());
    if nodes == 0 || prims >= 1 << 29 {
        return false;
    }
    let mut depth = vec![0u16; nodes];
    depth[0] = 1;
    for (i, n) in bvh.nodes.iter().enumerate() {
        if super::check_node(n, i, nodes, prims).is_err() {
            return false;
        }
        let base = n.child_base_idx as usize;
        for c in base..base + n.imask.count_ones() as usize {
            depth[c] = depth[i] + 1;
            if depth[c] as usize > STACK / 8 {
                return false;
            }
        }
    }
    true
}

/// A ray as every node test reads it.
#[derive(Clone, Copy)]
struct Pre {
    o: [f32; 3],
    /// 1 / direction, with components too small to divide by replaced by ±1e-18 (a direction
    /// component that small is no direction at all at the scene's 1e18 bound).
    rd: [f32; 3],
    /// Per axis, where in a node its children's near and far planes along the ray lie (byte
    /// offsets of `child_min_*` or `child_max_*`): chosen once a ray, so node tests do not
    /// branch on the ray's direction (interleaved rays would make such branches random).
    near: [usize; 3],
    far: [usize; 3],
}

/// Where a node's quantised planes start: `child_min_x`, `child_max_x`, … `child_max_z`,
/// eight bytes each, in that order.
const PLANES: usize = std::mem::offset_of!(CwBvhNode, child_min_x);
const _: () = assert!(
    std::mem::offset_of!(CwBvhNode, child_max_x) == PLANES + 8
        && std::mem::offset_of!(CwBvhNode, child_min_y) == PLANES + 16
        && std::mem::offset_of!(CwBvhNode, child_max_z) == PLANES + 40
        && PLANES + 48 <= std::mem::size_of::<CwBvhNode>()
);

impl Pre {
    fn new(o: glam::Vec3, d: glam::Vec3) -> Pre {
        let inv = |x: f32| 1.0 / if x.abs() < 1e-18 { 1e-18f32.copysign(x) } else { x };
        let rd = [inv(d.x), inv(d.y), inv(d.z)];
        let neg = rd.map(|r| (r < 0.0) as usize);
        let near = [0, 1, 2].map(|a| PLANES + 8 * (2 * a + neg[a]));
        let far = [0, 1, 2].map(|a| PLANES + 8 * (2 * a + 1 - neg[a]));
        Pre { o: o.to_array(), rd, near, far }
    }
}

#[derive(Clone, Copy)]
struct Entry {
    r: u32,
    t: f32,
}

/// A child plane per slot, widened from the eight bytes at `at` in the node.
#[target_feature(enable = "avx2,fma")]
#[inline]
fn planes(n: &CwBvhNode, at: usize) -> __m256 {
    debug_assert!(at + 8 <= std::mem::size_of::<CwBvhNode>());
    // SAFETY: `at` is one of `Pre`'s plane offsets, eight bytes inside the node (asserted
    // with `PLANES` at compile time).
    let q = unsafe { _mm_loadl_epi64((n as *const CwBvhNode as *const u8).add(at) as *const __m128i) };
    _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(q))
}

/// Entry and exit distances of the ray through the slabs of axis `a` of every child.
#[target_feature(enable = "avx2,fma")]
#[inline]
fn slabs(n: &CwBvhNode, p: &Pre, a: usize) -> (__m256, __m256) {
    let scale = f32::from_bits((n.e[a] as u32) << 23) * p.rd[a];
    let shift = (n.p[a] - p.o[a]) * p.rd[a];
    let (s, o) = (_mm256_set1_ps(scale), _mm256_set1_ps(shift));
    (_mm256_fmadd_ps(planes(n, p.near[a]), s, o), _mm256_fmadd_ps(planes(n, p.far[a]), s, o))
}

/// The children of `n` the ray enters within (`tmin`, `tmax`): a mask of slots and each
/// slot's entry distance.
#[target_feature(enable = "avx2,fma")]
#[inline]
fn children(n: &CwBvhNode, p: &Pre, tmin: f32, tmax: f32) -> (u32, __m256) {
    let (nx, fx) = slabs(n, p, 0);
    let (ny, fy) = slabs(n, p, 1);
    let (nz, fz) = slabs(n, p, 2);
    let near = _mm256_max_ps(_mm256_max_ps(nx, ny), _mm256_max_ps(nz, _mm256_set1_ps(tmin)));
    let far = _mm256_min_ps(_mm256_min_ps(fx, fy), _mm256_min_ps(fz, _mm256_set1_ps(tmax)));
    let hit = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(near, far)) as u32;
    // SAFETY: an 8-byte load from an 8-byte array.
    let meta = unsafe { _mm_loadl_epi64(n.child_meta.as_ptr() as *const __m128i) };
    let empty = _mm_movemask_epi8(_mm_cmpeq_epi8(meta, _mm_setzero_si128())) as u32;
    (hit & !empty & 0xff, near)
}

/// The stack reference of slot `s` of `n`: a node index, or a leaf's first triangle and count.
#[inline(always)]
fn child_ref(n: &CwBvhNode, s: usize) -> u32 {
    if n.is_leaf(s) {
        let (start, count) = n.child_primitives(s);
        LEAF | start << 2 | count
    } else {
        n.child_node_index(s)
    }
}

/// Asks for what a stack reference reads (a node's two cache lines, or a leaf's first
/// triangles) while the ray works on other entries: incoherent rays miss the caches at
/// nearly every node of a large block, and children fetched together wait once.
#[inline(always)]
fn prefetch(bvh: &CwBvh, tris: &[Triangle], r: u32) {
    // The last byte it reads: a node's 80 bytes lie in the two lines from its start, a leaf's
    // up to three triangles (144 bytes) may reach a third.
    let (at, last): (*const i8, usize) = if r & LEAF == 0 {
        (bvh.nodes.as_ptr().wrapping_add(r as usize) as *const i8, 64)
    } else {
        let bytes = std::mem::size_of::<Triangle>() * (r & 3) as usize;
        (tris.as_ptr().wrapping_add(((r & !LEAF) >> 2) as usize) as *const i8, bytes.max(65) - 1)
    };
    // SAFETY: a prefetch is a hint; it reads nothing and faults on no address.
    unsafe {
        _mm_prefetch::<_MM_HINT_T0>(at);
        _mm_prefetch::<_MM_HINT_T0>(at.wrapping_add(64));
        if last > 127 {
            _mm_prefetch::<_MM_HINT_T0>(at.wrapping_add(last));
        }
    }
}

/// obvhs's `Triangle::intersect`, operation for operation: `t`, or infinity for a miss.
#[inline(always)]
fn triangle(tr: &Triangle, o: glam::Vec3A, d: glam::Vec3A) -> f32 {
    let e1 = tr.v0 - tr.v1;
    let e2 = tr.v2 - tr.v0;
    let n = e1.cross(e2);
    let c = tr.v0 - o;
    let r = d.cross(c);
    let inv_det = 1.0 / n.dot(d);
    let u = r.dot(e2) * inv_det;
    let v = r.dot(e1) * inv_det;
    let w = 1.0 - u - v;
    if inv_det != 0.0 && (u.to_bits() | v.to_bits() | w.to_bits()) & 0x8000_0000 == 0 { n.dot(c) * inv_det } else { f32::INFINITY }
}

/// The triangles (slots) a leaf reference names.
#[inline(always)]
fn leaf_slots(r: u32) -> std::ops::Range<usize> {
    let start = ((r & !LEAF) >> 2) as usize;
    start..start + (r & 3) as usize
}

/// Lowers `best` to the nearest of a leaf's triangles beyond `tmin`, and `found` to its slot.
#[inline(always)]
fn nearest_in(tris: &[Triangle], r: u32, o: glam::Vec3A, d: glam::Vec3A, tmin: f32, best: &mut f32, found: &mut u32) {
    for i in leaf_slots(r) {
        // SAFETY: leaf ranges lie inside the triangles (`fits`).
        let t = triangle(unsafe { tris.get_unchecked(i) }, o, d);
        if t > tmin && t < *best {
            (*best, *found) = (t, i as u32);
        }
    }
}

/// Whether one of a leaf's triangles lies with `tmin < t < tmax`.
#[inline(always)]
fn any_in(tris: &[Triangle], r: u32, o: glam::Vec3A, d: glam::Vec3A, tmin: f32, tmax: f32) -> bool {
    leaf_slots(r).any(|i| {
        // SAFETY: as in `nearest_in`.
        let t = triangle(unsafe { tris.get_unchecked(i) }, o, d);
        t > tmin && t < tmax
    })
}

/// Rays a stream traces at once, a step of each in turn: while one waits for memory the
/// others work, and what each reads next was asked for a round before. On the full dragon
/// (one thread, incoherent, builds in turn, medians of 12-16 rounds) 16 read 1.07x closest
/// hit and 1.08x any hit against 8; 32 gave nothing more.
const LANES: usize = 16;

/// A ray to trace: origin, direction, and the open interval of `t` it looks in.
pub type Query = (glam::Vec3, glam::Vec3, f32, f32);

/// One ray's closest-hit traversal between steps.
#[derive(Clone, Copy)]
struct Closest {
    p: Pre,
    o: glam::Vec3A,
    d: glam::Vec3A,
    tmin: f32,
    best: f32,
    found: u32,
    cur: Entry,
    top: usize,
}

impl Closest {
    fn new((o, d, tmin, tmax): Query) -> Closest {
        let p = Pre::new(o, d);
        Closest { p, o: o.into(), d: d.into(), tmin, best: tmax, found: u32::MAX, cur: Entry { r: 0, t: tmin }, top: 0 }
    }

    fn hit(&self) -> Option<(f32, u32)> {
        (self.found != u32::MAX).then_some((self.best, self.found))
    }

    /// Visits the current entry (a node's hit children go on the stack nearest on top; a
    /// leaf's triangles shorten the ray), then takes the next entry that can still hold a
    /// nearer hit and asks for its memory. True when nothing is left. With `NEAR_LEAVES` a
    /// node's leaf children are tested as the node is, before its inner children are
    /// ordered: faster where the block is in the caches (one ray at a time), slower where
    /// the leaves' triangles must be waited for instead of fetched a step ahead.
    #[target_feature(enable = "avx2,fma")]
    fn step<const NEAR_LEAVES: bool>(&mut self, stack: &mut Stack<Entry>, bvh: &CwBvh, tris: &[Triangle]) -> bool {
        let cur = self.cur;
        if cur.t <= self.best {
            if cur.r & LEAF == 0 {
                // SAFETY: node references come from `fits`-checked nodes.
                let n = unsafe { bvh.nodes.get_unchecked(cur.r as usize) };
                let (mut mask, near) = children(n, &self.p, self.tmin, self.best);
                let mut t = [0f32; 8];
                // SAFETY: eight floats into eight.
                unsafe { _mm256_storeu_ps(t.as_mut_ptr(), near) };
                let mut leaves = if NEAR_LEAVES { mask & !(n.imask as u32) } else { 0 };
                if leaves != 0 {
                    while leaves != 0 {
                        let s = leaves.trailing_zeros() as usize;
                        leaves &= leaves - 1;
                        nearest_in(tris, child_ref(n, s), self.o, self.d, self.tmin, &mut self.best, &mut self.found);
                    }
                    // Inner children only, and only those a nearer hit may still lie in.
                    mask &= n.imask as u32 & _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(near, _mm256_set1_ps(self.best))) as u32;
                }
                if mask & (mask.wrapping_sub(1)) == 0 && mask != 0 {
                    // One child: it is next, with no trip through the stack.
                    let s = mask.trailing_zeros() as usize;
                    self.cur = Entry { r: child_ref(n, s), t: t[s] };
                    prefetch(bvh, tris, self.cur.r);
                    return false;
                }
                // Sorted by distance, farthest lowest so the nearest ends on top: as keys of
                // the distance's bits over the reference (a non-negative float's bits order as
                // it does), by compare-exchanges that select rather than branch.
                let mut keys = [0u64; 8];
                let mut k = 0;
                while mask != 0 {
                    let s = mask.trailing_zeros() as usize;
                    mask &= mask - 1;
                    keys[k] = (t[s].to_bits() as u64) << 32 | child_ref(n, s) as u64;
                    k += 1;
                }
                for i in 0..k {
                    for j in i + 1..k {
                        let (a, b) = (keys[i], keys[j]);
                        keys[i] = a.max(b);
                        keys[j] = a.min(b);
                    }
                }
                for &key in &keys[..k] {
                    stack[self.top] = MaybeUninit::new(Entry { r: key as u32, t: f32::from_bits((key >> 32) as u32) });
                    self.top += 1;
                }
            } else {
                nearest_in(tris, cur.r, self.o, self.d, self.tmin, &mut self.best, &mut self.found);
            }
        }
        while self.top > 0 {
            self.top -= 1;
            // SAFETY: entries below the top were written.
            let e = unsafe { stack[self.top].assume_init() };
            if e.t <= self.best {
                self.cur = e;
                prefetch(bvh, tris, e.r);
                return false;
            }
        }
        true
    }
}

/// One ray's any-hit traversal between steps.
#[derive(Clone, Copy)]
struct Any {
    p: Pre,
    o: glam::Vec3A,
    d: glam::Vec3A,
    tmin: f32,
    tmax: f32,
    cur: u32,
    top: usize,
    blocked: bool,
}

impl Any {
    fn new((o, d, tmin, tmax): Query) -> Any {
        Any { p: Pre::new(o, d), o: o.into(), d: d.into(), tmin, tmax, cur: 0, top: 0, blocked: false }
    }

    /// Visits the current entry; true when the ray is blocked or nothing is left.
    /// `NEAR_LEAVES` as for [`Closest::step`].
    #[target_feature(enable = "avx2,fma")]
    fn step<const NEAR_LEAVES: bool>(&mut self, stack: &mut Stack<u32>, bvh: &CwBvh, tris: &[Triangle]) -> bool {
        let cur = self.cur;
        if cur & LEAF == 0 {
            // SAFETY: as in `Closest::step`.
            let n = unsafe { bvh.nodes.get_unchecked(cur as usize) };
            let (mut mask, _) = children(n, &self.p, self.tmin, self.tmax);
            if NEAR_LEAVES {
                let mut leaves = mask & !(n.imask as u32);
                while leaves != 0 {
                    let s = leaves.trailing_zeros() as usize;
                    leaves &= leaves - 1;
                    if any_in(tris, child_ref(n, s), self.o, self.d, self.tmin, self.tmax) {
                        self.blocked = true;
                        return true;
                    }
                }
                mask &= n.imask as u32;
            }
            if mask & (mask.wrapping_sub(1)) == 0 && mask != 0 {
                self.cur = child_ref(n, mask.trailing_zeros() as usize);
                prefetch(bvh, tris, self.cur);
                return false;
            }
            // Leaves on top: the first hit ends the ray, and a leaf may hold it now where a
            // node only leads to more nodes.
            for mut part in [mask & n.imask as u32, mask & !(n.imask as u32)] {
                while part != 0 {
                    let s = part.trailing_zeros() as usize;
                    part &= part - 1;
                    stack[self.top] = MaybeUninit::new(child_ref(n, s));
                    self.top += 1;
                }
            }
        } else {
            if any_in(tris, cur, self.o, self.d, self.tmin, self.tmax) {
                self.blocked = true;
                return true;
            }
        }
        if self.top == 0 {
            return true;
        }
        self.top -= 1;
        // SAFETY: entries below the top were written.
        self.cur = unsafe { stack[self.top].assume_init() };
        prefetch(bvh, tris, self.cur);
        false
    }
}

/// The nearest triangle with `tmin < t < tmax`: its slot and `t`.
///
/// # Safety
/// The CPU must have AVX2 and FMA ([`available`]) and `bvh` must pass [`fits`], its leaves
/// indexing `tris`.
#[target_feature(enable = "avx2,fma")]
pub unsafe fn closest(bvh: &CwBvh, tris: &[Triangle], q: Query) -> Option<(f32, u32)> {
    let mut stack = [MaybeUninit::uninit(); STACK];
    let mut ray = Closest::new(q);
    while !ray.step::<true>(&mut stack, bvh, tris) {}
    ray.hit()
}

/// Whether a triangle lies with `tmin < t < tmax`.
///
/// # Safety
/// As for [`closest`].
#[target_feature(enable = "avx2,fma")]
pub unsafe fn occluded(bvh: &CwBvh, tris: &[Triangle], q: Query) -> bool {
    let mut stack = [MaybeUninit::uninit(); STACK];
    let mut ray = Any::new(q);
    while !ray.step::<true>(&mut stack, bvh, tris) {}
    ray.blocked
}

/// Rays `0..n` (`query(i)`) through `begin` and `step`, [`LANES`] at a time, a step of each
/// in turn; `end(i, ray)` for each as it ends, in no particular order.
#[target_feature(enable = "avx2,fma")]
#[inline]
fn interleaved<R: Copy, S: Copy>(
    n: usize,
    query: impl Fn(usize) -> Query,
    begin: impl Fn(Query) -> R,
    mut step: impl FnMut(&mut R, &mut Stack<S>) -> bool,
    mut end: impl FnMut(usize, &R),
) {
    let mut stacks = [[MaybeUninit::uninit(); STACK]; LANES];
    let mut lanes: [Option<(usize, R)>; LANES] = [None; LANES];
    let mut next = 0;
    loop {
        let mut live = false;
        for (lane, stack) in lanes.iter_mut().zip(stacks.iter_mut()) {
            if lane.is_none() && next < n {
                *lane = Some((next, begin(query(next))));
                next += 1;
            }
            let Some((i, ray)) = lane else { continue };
            live = true;
            if step(ray, stack) {
                end(*i, ray);
                *lane = None;
            }
        }
        if !live {
            return;
        }
    }
}

/// [`closest`] for rays `0..n` (`query(i)`), [`LANES`] at a time; `answer(i, hit)` for each
/// as it ends, in no particular order.
///
/// # Safety
/// As for [`closest`].
#[target_feature(enable = "avx2,fma")]
pub unsafe fn closest_stream(
    bvh: &CwBvh,
    tris: &[Triangle],
    n: usize,
    query: impl Fn(usize) -> Query,
    mut answer: impl FnMut(usize, Option<(f32, u32)>),
) {
    interleaved(n, query, Closest::new, |r: &mut Closest, s| r.step::<false>(s, bvh, tris), |i, r| answer(i, r.hit()));
}

/// [`occluded`] for rays `0..n`, as [`closest_stream`] traces them.
///
/// # Safety
/// As for [`closest`].
#[target_feature(enable = "avx2,fma")]
pub unsafe fn occluded_stream(bvh: &CwBvh, tris: &[Triangle], n: usize, query: impl Fn(usize) -> Query, mut answer: impl FnMut(usize, bool)) {
    interleaved(n, query, Any::new, |r: &mut Any, s| r.step::<false>(s, bvh, tris), |i, r| answer(i, r.blocked));
}

/// Blocks of at most this many triangles are tested whole ([`Flat`]) rather than traversed.
/// `kairos bench trace` on clusters of random triangles, one thread, against the traversal:
/// 1.2x closest hit at 16 triangles, 1.4x at 32, 1.18x at 64 (any hit 1.5-3x); on the
/// Cornell box (32) 20% less CPU time for the whole render.
pub const FLAT_MAX: usize = 64;

/// Eight triangles, a lane each, as Möller–Trumbore reads them: a corner, the two edges from
/// it and their cross product, one row per coordinate.
#[derive(Clone, Copy)]
#[repr(C, align(32))]
struct Eight {
    v0: [[f32; 8]; 3],
    e1: [[f32; 8]; 3],
    e2: [[f32; 8]; 3],
    n: [[f32; 8]; 3],
}

/// A small block's triangles, eight to a group, every one tested for every ray: on a few
/// dozen triangles that is fewer instructions than a traversal and takes no branch that a
/// predictor could miss. Lanes past the last triangle hold a degenerate one, which no ray
/// hits. The arithmetic is obvhs's up to fused multiply-adds, so `t` may differ from the
/// traversal's in the last bits.
#[derive(Clone)]
pub struct Flat(Vec<Eight>);

impl Flat {
    pub fn new(tris: &[Triangle]) -> Flat {
        let zero = Eight { v0: [[0.0; 8]; 3], e1: [[0.0; 8]; 3], e2: [[0.0; 8]; 3], n: [[0.0; 8]; 3] };
        let mut groups = vec![zero; tris.len().div_ceil(8)];
        for (i, t) in tris.iter().enumerate() {
            let (g, l) = (&mut groups[i / 8], i % 8);
            let (e1, e2) = (t.v0 - t.v1, t.v2 - t.v0);
            let n = e1.cross(e2);
            for a in 0..3 {
                g.v0[a][l] = t.v0[a];
                g.e1[a][l] = e1[a];
                g.e2[a][l] = e2[a];
                g.n[a][l] = n[a];
            }
        }
        Flat(groups)
    }

    pub fn heap_bytes(&self) -> u64 {
        (self.0.len() * std::mem::size_of::<Eight>()) as u64
    }

    /// The nearest triangle with `tmin < t < tmax`: its slot and `t`.
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA ([`available`]).
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn closest(&self, (o, d, tmin, tmax): Query) -> Option<(f32, u32)> {
        let (mut best, mut found) = (tmax, u32::MAX);
        for (g, e) in self.0.iter().enumerate() {
            let t = eight(e, o, d);
            let mut m = within(t, tmin, best);
            if m != 0 {
                let mut ts = [0f32; 8];
                // SAFETY: eight floats into eight.
                unsafe { _mm256_storeu_ps(ts.as_mut_ptr(), t) };
                while m != 0 {
                    let l = m.trailing_zeros() as usize;
                    m &= m - 1;
                    if ts[l] < best {
                        (best, found) = (ts[l], (g * 8 + l) as u32);
                    }
                }
            }
        }
        (found != u32::MAX).then_some((best, found))
    }

    /// Whether a triangle lies with `tmin < t < tmax`.
    ///
    /// # Safety
    /// As for [`Flat::closest`].
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn occluded(&self, (o, d, tmin, tmax): Query) -> bool {
        self.0.iter().any(|e| within(eight(e, o, d), tmin, tmax) != 0)
    }
}

/// The lanes of `t` with `lo < t < hi`, as a mask.
#[target_feature(enable = "avx2,fma")]
#[inline]
fn within(t: __m256, lo: f32, hi: f32) -> u32 {
    _mm256_movemask_ps(_mm256_and_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(t, _mm256_set1_ps(lo)), _mm256_cmp_ps::<_CMP_LT_OQ>(t, _mm256_set1_ps(hi)))) as u32
}

/// Möller–Trumbore, as [`triangle`] writes it, on eight triangles: each lane's `t`, or
/// infinity (or NaN, which no comparison accepts) where the ray misses.
#[target_feature(enable = "avx2,fma")]
#[inline]
fn eight(e: &Eight, o: glam::Vec3, d: glam::Vec3) -> __m256 {
    // SAFETY: rows of eight floats, 32-byte aligned with their group.
    let row = |r: &[f32; 8]| unsafe { _mm256_load_ps(r.as_ptr()) };
    let (dx, dy, dz) = (_mm256_set1_ps(d.x), _mm256_set1_ps(d.y), _mm256_set1_ps(d.z));
    let c = [
        _mm256_sub_ps(row(&e.v0[0]), _mm256_set1_ps(o.x)),
        _mm256_sub_ps(row(&e.v0[1]), _mm256_set1_ps(o.y)),
        _mm256_sub_ps(row(&e.v0[2]), _mm256_set1_ps(o.z)),
    ];
    // r = d × c
    let r = [
        _mm256_fmsub_ps(dy, c[2], _mm256_mul_ps(dz, c[1])),
        _mm256_fmsub_ps(dz, c[0], _mm256_mul_ps(dx, c[2])),
        _mm256_fmsub_ps(dx, c[1], _mm256_mul_ps(dy, c[0])),
    ];
    let dot =
        |a: &[__m256; 3], b: &[[f32; 8]; 3]| _mm256_fmadd_ps(a[0], row(&b[0]), _mm256_fmadd_ps(a[1], row(&b[1]), _mm256_mul_ps(a[2], row(&b[2]))));
    let det = _mm256_fmadd_ps(row(&e.n[0]), dx, _mm256_fmadd_ps(row(&e.n[1]), dy, _mm256_mul_ps(row(&e.n[2]), dz)));
    let inv = _mm256_div_ps(_mm256_set1_ps(1.0), det);
    let u = _mm256_mul_ps(dot(&r, &e.e2), inv);
    let v = _mm256_mul_ps(dot(&r, &e.e1), inv);
    let w = _mm256_sub_ps(_mm256_sub_ps(_mm256_set1_ps(1.0), u), v);
    let t = _mm256_mul_ps(dot(&c, &e.n), inv);
    // A hit where no barycentric has its sign bit set (-0 included) and the determinant is not
    // 0 (its reciprocal not infinite).
    let signs = _mm256_or_ps(_mm256_or_ps(u, v), w);
    let finite = _mm256_cmp_ps::<_CMP_NEQ_UQ>(_mm256_andnot_ps(_mm256_set1_ps(-0.0), inv), _mm256_set1_ps(f32::INFINITY));
    let inside = _mm256_andnot_ps(_mm256_castsi256_ps(_mm256_srai_epi32::<31>(_mm256_castps_si256(signs))), finite);
    _mm256_blendv_ps(_mm256_set1_ps(f32::INFINITY), t, inside)
}
