//! A scene block laid out for GPU kernels: a binary BVH (binned SAH) over the block's
//! triangles and the triangles in leaf order, as one array of 32-bit words that WGSL and
//! OpenCL C read alike. Derived from a [`Block`] when the block is loaded, and kept with it.
//!
//! Words: `[0]` node count, `[1]` triangle count, `[2]` where nodes start, `[3]` where
//! triangles start; then 8 words per node (`lo.xyz`, `a`, `hi.xyz`, `b`: an inner node's
//! children are `a` and `b`; a leaf has `b = LEAF | count` and its triangles from `a`), then
//! 12 words per triangle (`v0.xyz`, the block-local index the CPU kernel reports, `e1.xyz`,
//! 0, `e2.xyz`, 0), with `e1 = v1 - v0` and `e2 = v2 - v0`.

use crate::kernel::Block;
use glam::Vec3;

pub const LEAF: u32 = 0x8000_0000;
pub const NODE_WORDS: usize = 8;
pub const TRI_WORDS: usize = 12;
pub const HEADER_WORDS: usize = 4;
/// A ray as kernels read it: `o.xyz`, `tmin`, `d.xyz`, `tmax`.
pub const RAY_WORDS: usize = 8;
/// What the closest-hit kernel writes per ray: `t` (f32 bits) and the local triangle, or
/// [`MISS`].
pub const HIT_WORDS: usize = 2;
pub const MISS: u32 = u32::MAX;
/// Deepest a traversal stack gets: the builder never makes a deeper tree.
pub const MAX_DEPTH: usize = 60;

const BINS: usize = 16;
const LEAF_MAX: usize = 4;

#[derive(Clone, Copy)]
struct Aabb {
    lo: Vec3,
    hi: Vec3,
}

impl Aabb {
    const EMPTY: Aabb = Aabb { lo: Vec3::splat(f32::INFINITY), hi: Vec3::splat(f32::NEG_INFINITY) };
    fn grow(&mut self, p: Vec3) {
        self.lo = self.lo.min(p);
        self.hi = self.hi.max(p);
    }
    fn join(&mut self, o: &Aabb) {
        self.lo = self.lo.min(o.lo);
        self.hi = self.hi.max(o.hi);
    }
    fn area(&self) -> f32 {
        let e = (self.hi - self.lo).max(Vec3::ZERO);
        2.0 * (e.x * e.y + e.y * e.z + e.z * e.x)
    }
}

struct Node {
    bounds: Aabb,
    a: u32,
    b: u32,
}

/// The block's words (see the module's comment).
pub fn words(block: &Block) -> Vec<u32> {
    let n = block.len();
    let tris: Vec<[Vec3; 3]> = (0..n).map(|t| block.corners(t)).collect();
    let boxes: Vec<Aabb> = tris
        .iter()
        .map(|c| {
            let mut b = Aabb::EMPTY;
            c.iter().for_each(|&p| b.grow(p));
            b
        })
        .collect();
    let centres: Vec<Vec3> = boxes.iter().map(|b| (b.lo + b.hi) * 0.5).collect();
    let mut order: Vec<u32> = (0..n as u32).collect();
    let mut nodes = vec![Node { bounds: Aabb::EMPTY, a: 0, b: LEAF }];
    if n > 0 {
        build(&mut nodes, 0, &mut order, 0, &boxes, &centres, 0);
    }
    let tri_at = HEADER_WORDS + nodes.len() * NODE_WORDS;
    let mut w = Vec::with_capacity(tri_at + n * TRI_WORDS);
    w.extend_from_slice(&[nodes.len() as u32, n as u32, HEADER_WORDS as u32, tri_at as u32]);
    for nd in &nodes {
        let (lo, hi) = if n == 0 { (Vec3::ONE, Vec3::ZERO) } else { (nd.bounds.lo, nd.bounds.hi) };
        w.extend_from_slice(&[lo.x.to_bits(), lo.y.to_bits(), lo.z.to_bits(), nd.a, hi.x.to_bits(), hi.y.to_bits(), hi.z.to_bits(), nd.b]);
    }
    for &t in &order {
        let [v0, v1, v2] = tris[t as usize];
        let (e1, e2) = (v1 - v0, v2 - v0);
        for (v, last) in [(v0, t), (e1, 0), (e2, 0)] {
            w.extend_from_slice(&[v.x.to_bits(), v.y.to_bits(), v.z.to_bits(), last]);
        }
    }
    w
}

/// Makes `nodes[at]` the root of `order[first..first + len]`'s subtree.
fn build(nodes: &mut Vec<Node>, at: usize, order: &mut [u32], first: usize, boxes: &[Aabb], centres: &[Vec3], depth: usize) {
    let mut bounds = Aabb::EMPTY;
    let mut cb = Aabb::EMPTY;
    for &t in order.iter() {
        bounds.join(&boxes[t as usize]);
        cb.grow(centres[t as usize]);
    }
    nodes[at].bounds = bounds;
    let leaf = |nodes: &mut Vec<Node>| {
        nodes[at].a = first as u32;
        nodes[at].b = LEAF | order.len() as u32;
    };
    let extent = cb.hi - cb.lo;
    let axis = if extent.x >= extent.y && extent.x >= extent.z {
        0
    } else if extent.y >= extent.z {
        1
    } else {
        2
    };
    if order.len() <= LEAF_MAX || depth >= MAX_DEPTH - 1 || extent[axis] <= 0.0 {
        if order.len() > LEAF_MAX && depth < MAX_DEPTH - 1 {
            // Every centre in one place: split in the middle of the list.
            return split_at(nodes, at, order, first, order.len() / 2, boxes, centres, depth);
        }
        return leaf(nodes);
    }
    let bin_of = |t: u32| (((centres[t as usize][axis] - cb.lo[axis]) / extent[axis] * BINS as f32) as usize).min(BINS - 1);
    let mut bins = [(Aabb::EMPTY, 0usize); BINS];
    for &t in order.iter() {
        let b = &mut bins[bin_of(t)];
        b.0.join(&boxes[t as usize]);
        b.1 += 1;
    }
    // SAH cost of splitting after bin i: areas and counts from both sides.
    let mut right = [(0.0f32, 0usize); BINS];
    let (mut acc, mut cnt) = (Aabb::EMPTY, 0);
    for i in (1..BINS).rev() {
        acc.join(&bins[i].0);
        cnt += bins[i].1;
        right[i] = (acc.area(), cnt);
    }
    let (mut acc, mut cnt) = (Aabb::EMPTY, 0);
    let mut best = (f32::INFINITY, 0);
    for i in 0..BINS - 1 {
        acc.join(&bins[i].0);
        cnt += bins[i].1;
        let (ra, rc) = right[i + 1];
        if cnt == 0 || rc == 0 {
            continue;
        }
        let cost = acc.area() * cnt as f32 + ra * rc as f32;
        if cost < best.0 {
            best = (cost, i);
        }
    }
    let leaf_cost = bounds.area() * order.len() as f32;
    if best.0.is_infinite() || (order.len() <= 2 * LEAF_MAX && best.0 >= leaf_cost) {
        if best.0.is_infinite() {
            return split_at(nodes, at, order, first, order.len() / 2, boxes, centres, depth);
        }
        return leaf(nodes);
    }
    let mut mid = 0;
    for i in 0..order.len() {
        if bin_of(order[i]) <= best.1 {
            order.swap(i, mid);
            mid += 1;
        }
    }
    split_at(nodes, at, order, first, mid, boxes, centres, depth);
}

#[allow(clippy::too_many_arguments)]
fn split_at(nodes: &mut Vec<Node>, at: usize, order: &mut [u32], first: usize, mid: usize, boxes: &[Aabb], centres: &[Vec3], depth: usize) {
    let (l, r) = (nodes.len(), nodes.len() + 1);
    nodes.push(Node { bounds: Aabb::EMPTY, a: 0, b: LEAF });
    nodes.push(Node { bounds: Aabb::EMPTY, a: 0, b: LEAF });
    nodes[at].a = l as u32;
    nodes[at].b = r as u32;
    let (lo, hi) = order.split_at_mut(mid);
    build(nodes, l, lo, first, boxes, centres, depth + 1);
    build(nodes, r, hi, first + mid, boxes, centres, depth + 1);
}

/// Rays as kernels read them.
pub fn ray_words(rays: &[(Vec3, Vec3, f32, f32)]) -> Vec<u32> {
    rays.iter()
        .flat_map(|&(o, d, tmin, tmax)| {
            [o.x.to_bits(), o.y.to_bits(), o.z.to_bits(), tmin.to_bits(), d.x.to_bits(), d.y.to_bits(), d.z.to_bits(), tmax.to_bits()]
        })
        .collect()
}

/// The closest-hit kernel's output, per ray: `(t, local)` or none.
pub fn hits(words: &[u32]) -> Vec<Option<(f32, u32)>> {
    words.chunks_exact(HIT_WORDS).map(|w| (w[1] != MISS).then(|| (f32::from_bits(w[0]), w[1]))).collect()
}

/// The closest hit of a ray in `words` by the same traversal the GPU kernels run, on the
/// CPU: the reference the kernels are tested against, and a check of the layout itself.
pub fn closest(words: &[u32], o: Vec3, d: Vec3, tmin: f32, tmax: f32) -> Option<(f32, u32)> {
    traverse(words, o, d, tmin, tmax, false)
}

fn vec(w: &[u32], at: usize) -> Vec3 {
    Vec3::new(f32::from_bits(w[at]), f32::from_bits(w[at + 1]), f32::from_bits(w[at + 2]))
}

fn traverse(w: &[u32], o: Vec3, d: Vec3, tmin: f32, tmax: f32, any: bool) -> Option<(f32, u32)> {
    let (nodes_at, tris_at) = (w[2] as usize, w[3] as usize);
    if w[1] == 0 {
        return None;
    }
    let inv = Vec3::ONE / d;
    let mut best: Option<(f32, u32)> = None;
    let mut limit = tmax;
    let mut stack = [0u32; MAX_DEPTH + 4];
    let mut sp = 1;
    while sp > 0 {
        sp -= 1;
        let n = nodes_at + stack[sp] as usize * NODE_WORDS;
        if !hits_box(vec(w, n), vec(w, n + 4), o, inv, tmin, limit) {
            continue;
        }
        let (a, b) = (w[n + 3], w[n + 7]);
        if b & LEAF == 0 {
            stack[sp] = a;
            stack[sp + 1] = b;
            sp += 2;
            continue;
        }
        for k in a..a + (b & !LEAF) {
            let t0 = tris_at + k as usize * TRI_WORDS;
            if let Some(t) = triangle(vec(w, t0), vec(w, t0 + 4), vec(w, t0 + 8), o, d, tmin, limit) {
                best = Some((t, w[t0 + 3]));
                limit = t;
                if any {
                    return best;
                }
            }
        }
    }
    best
}

fn hits_box(lo: Vec3, hi: Vec3, o: Vec3, inv: Vec3, tmin: f32, tmax: f32) -> bool {
    let (t0, t1) = ((lo - o) * inv, (hi - o) * inv);
    let near = t0.min(t1).max_element().max(tmin);
    let far = t0.max(t1).min_element().min(tmax);
    near <= far
}

/// Möller–Trumbore: `t` in `(tmin, tmax)` where the ray crosses the triangle.
#[allow(clippy::too_many_arguments)]
fn triangle(v0: Vec3, e1: Vec3, e2: Vec3, o: Vec3, d: Vec3, tmin: f32, tmax: f32) -> Option<f32> {
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det == 0.0 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - v0;
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = d.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(q) * inv;
    (t > tmin && t < tmax).then_some(t)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::bench_trace;
    use crate::mesh::Mesh;

    /// A sphere of `n`² quads as triangles.
    pub(crate) fn sphere(n: usize) -> Mesh {
        let mut positions = Vec::new();
        for i in 0..=n {
            for j in 0..=n {
                let (th, ph) = (std::f32::consts::PI * i as f32 / n as f32, std::f32::consts::TAU * j as f32 / n as f32);
                positions.push(Vec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin()));
            }
        }
        let mut polygons = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let (a, b, c, d) = (i * (n + 1) + j, i * (n + 1) + j + 1, (i + 1) * (n + 1) + j, (i + 1) * (n + 1) + j + 1);
                polygons.push(vec![a as u32, c as u32, b as u32]);
                polygons.push(vec![b as u32, c as u32, d as u32]);
            }
        }
        Mesh::from_polygons("sphere".as_ref(), positions, &polygons).expect("a valid sphere").0
    }

    #[test]
    fn the_layout_finds_the_cpu_kernels_hits() {
        let mesh = sphere(40);
        let part = crate::partition::partition(&mesh, 1).remove(0);
        let block = Block::build(&mesh, &part);
        let w = words(&block);
        let rays = bench_trace::rays(&mesh, 4000, false);
        let (mut same, mut hit) = (0, 0);
        for &(o, d) in &rays {
            let cpu = block.closest(o, d, 1e-4, f32::INFINITY).map(|h| (h.t, h.local));
            let gpu = closest(&w, o, d, 1e-4, f32::INFINITY);
            hit += cpu.is_some() as usize;
            same += match (cpu, gpu) {
                (None, None) => 1,
                (Some(a), Some(b)) => (a.1 == b.1 && (a.0 - b.0).abs() <= 1e-4 * a.0.max(1.0)) as usize,
                _ => 0,
            };
        }
        assert!(hit > 1000, "the rays hit the sphere: {hit}");
        assert!(same as f64 >= 0.999 * rays.len() as f64, "{same} of {} agree", rays.len());
    }
}
