//! The top level: which block a ray enters next. Blocks are visited in order of (entry
//! distance, index) among those the ray crosses before `tmax`; a small binary tree over the
//! block bounds answers that in about log(blocks) box tests instead of one per block.
//!
//! Pruning is exact, not approximate: a node's box contains its blocks' boxes, and slab
//! entry and exit distances are monotonic in the box corners even in floating point, so a
//! node entered after the best candidate, or left before the last block visited, holds no
//! better one. The answer is the brute-force scan's, bit for bit (tested).
//!
//! Boxes are closed, and the answer must not depend on how the optimiser lowers `min` and
//! `max`: a direction component of zero gives `0 * inf = NaN` for a ray in the plane of a
//! face, which [`slabs`] reads as "inside that slab" rather than leaving it to the NaN rules
//! of whichever `min` runs; and an entry of `-0.0` equals one of `0.0` (IEEE `max` may return
//! either), so entries are compared as numbers, never by their bits. Both were profile-only
//! failures: a release build once revisited a block whose face the ray started on.

use glam::Vec3;

#[derive(Clone, Copy, Debug)]
struct Node {
    lo: Vec3,
    hi: Vec3,
    /// Children at `first`, `first + 1`; or, for a leaf (`leaf`), the block index.
    first: u32,
    leaf: bool,
}

#[derive(Clone, Debug)]
pub struct TopLevel {
    blocks: Vec<(Vec3, Vec3)>,
    nodes: Vec<Node>,
}

/// Entry and exit distances of the segment [0, tmax] of the ray through the closed box
/// (entry > exit: it misses). Never NaN for a finite origin and a non-NaN `tmax`: a slab
/// whose plane holds the ray (`0 * inf`) constrains nothing.
#[inline(always)]
pub(crate) fn slabs(lo: Vec3, hi: Vec3, origin: Vec3, inv: Vec3, tmax: f32) -> (f32, f32) {
    let t0 = (lo - origin) * inv;
    let t1 = (hi - origin) * inv;
    let in_plane = t0.is_nan_mask() | t1.is_nan_mask();
    let near = Vec3::select(in_plane, Vec3::NEG_INFINITY, t0.min(t1));
    let far = Vec3::select(in_plane, Vec3::INFINITY, t0.max(t1));
    (near.max_element().max(0.0), far.min_element().min(tmax))
}

/// (entry, block) strictly after `after` in the visiting order; entries compare as numbers.
fn later(c: (f32, u16), after: Option<(f32, u16)>) -> bool {
    after.is_none_or(|a| c.0 > a.0 || (c.0 == a.0 && c.1 > a.1))
}

fn better(c: (f32, u16), best: Option<(f32, u16)>) -> bool {
    best.is_none_or(|b| c.0 < b.0 || (c.0 == b.0 && c.1 < b.1))
}

impl TopLevel {
    pub fn new(blocks: &[(Vec3, Vec3)]) -> TopLevel {
        let mut t = TopLevel { blocks: blocks.to_vec(), nodes: Vec::new() };
        if blocks.is_empty() {
            return t;
        }
        let mut ids: Vec<u32> = (0..blocks.len() as u32).collect();
        t.nodes.push(Node { lo: Vec3::ZERO, hi: Vec3::ZERO, first: 0, leaf: true });
        t.build(0, &mut ids);
        t
    }

    fn build(&mut self, at: usize, ids: &mut [u32]) {
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for &i in ids.iter() {
            lo = lo.min(self.blocks[i as usize].0);
            hi = hi.max(self.blocks[i as usize].1);
        }
        if ids.len() == 1 {
            self.nodes[at] = Node { lo, hi, first: ids[0], leaf: true };
            return;
        }
        let centre = |i: u32| (self.blocks[i as usize].0 + self.blocks[i as usize].1) * 0.5;
        let axis = (hi - lo).to_array().iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map_or(0, |a| a.0);
        ids.sort_by(|&a, &b| centre(a)[axis].total_cmp(&centre(b)[axis]).then(a.cmp(&b)));
        let first = self.nodes.len();
        self.nodes[at] = Node { lo, hi, first: first as u32, leaf: false };
        self.nodes.push(Node { lo: Vec3::ZERO, hi: Vec3::ZERO, first: 0, leaf: true });
        self.nodes.push(Node { lo: Vec3::ZERO, hi: Vec3::ZERO, first: 0, leaf: true });
        let (l, r) = ids.split_at_mut(ids.len() / 2);
        self.build(first, l);
        self.build(first + 1, r);
    }

    pub fn bounds(&self) -> &[(Vec3, Vec3)] {
        &self.blocks
    }

    /// The block the ray enters next after `after` (`None`: the first), with its entry.
    pub fn next(&self, origin: Vec3, dir: Vec3, tmax: f32, after: Option<(f32, u16)>) -> Option<(f32, u16)> {
        if self.nodes.is_empty() {
            return None;
        }
        let inv = dir.recip();
        let mut best: Option<(f32, u16)> = None;
        // Nodes with their entry and exit, nearest popped first so the best is found early.
        let mut stack = [(0u32, 0.0f32, 0.0f32); 64];
        let root = self.nodes[0];
        let (near, far) = slabs(root.lo, root.hi, origin, inv, tmax);
        stack[0] = (0, near, far);
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let (at, near, far) = stack[sp];
            if near > far || best.is_some_and(|b| near > b.0) || after.is_some_and(|a| far < a.0) {
                continue;
            }
            let n = self.nodes[at as usize];
            if n.leaf {
                let c = (near, n.first as u16);
                if later(c, after) && better(c, best) {
                    best = Some(c);
                }
                continue;
            }
            let (l, r) = (self.nodes[n.first as usize], self.nodes[n.first as usize + 1]);
            let (ln, lf) = slabs(l.lo, l.hi, origin, inv, tmax);
            let (rn, rf) = slabs(r.lo, r.hi, origin, inv, tmax);
            let (a, b) = ((n.first, ln, lf), (n.first + 1, rn, rf));
            let (first, second) = if ln <= rn { (a, b) } else { (b, a) };
            stack[sp] = second;
            stack[sp + 1] = first;
            sp += 2;
        }
        best
    }
}

/// The same answer by testing every block: the reference `TopLevel::next` must equal.
#[cfg(test)]
fn next_block_scan(blocks: &[(Vec3, Vec3)], origin: Vec3, dir: Vec3, tmax: f32, after: Option<(f32, u16)>) -> Option<(f32, u16)> {
    let inv = dir.recip();
    let mut best: Option<(f32, u16)> = None;
    for (i, &(lo, hi)) in blocks.iter().enumerate() {
        let (near, far) = slabs(lo, hi, origin, inv, tmax);
        let c = (near, i as u16);
        if near <= far && later(c, after) && better(c, best) {
            best = Some(c);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use kairos_runtime::rng;

    /// Blocks in the order a ray visits them, from the tree and from the scan.
    fn walk(blocks: &[(Vec3, Vec3)], o: Vec3, d: Vec3, tmax: f32) -> (Vec<u16>, Vec<u16>) {
        let top = TopLevel::new(blocks);
        let mut out = (Vec::new(), Vec::new());
        let (mut a, mut b) = (None, None);
        while let Some(x) = top.next(o, d, tmax, a) {
            out.0.push(x.1);
            a = Some(x);
            assert!(out.0.len() <= blocks.len(), "the tree revisits: {:?}", out.0);
        }
        while let Some(x) = next_block_scan(blocks, o, d, tmax, b) {
            out.1.push(x.1);
            b = Some(x);
            assert!(out.1.len() <= blocks.len(), "the scan revisits: {:?}", out.1);
        }
        out
    }

    #[test]
    fn an_entry_of_minus_zero_is_the_entry_zero() {
        assert!(!later((0.0, 3), Some((-0.0, 3))));
        assert!(!better((-0.0, 3), Some((0.0, 3))));
        assert!(later((0.0, 4), Some((-0.0, 3))));
    }

    /// The release build's failure: a ray starting on block 0's faces (entry `-0.0` from one
    /// `max`, `0.0` from another) was sent back into block 0 by the scan.
    #[test]
    fn a_ray_that_starts_on_a_face_visits_that_block_once() {
        let blocks = [
            (Vec3::new(0.0, 1.0, 2.0), Vec3::new(1.0, 2.0, 3.0)),
            (Vec3::new(1.2011895, 0.95794994, 2.6233788), Vec3::new(2.262685, 1.1386917, 3.3179646)),
        ];
        let (o, d) = (Vec3::new(1.0, 2.0, 2.7238293), Vec3::new(0.56829935, -0.8224174, 0.025794262));
        assert_eq!(walk(&blocks, o, d, f32::INFINITY), (vec![0, 1], vec![0, 1]));
    }

    /// A direction component of zero and an origin in the plane of a face: `0 * inf` is NaN,
    /// and the ray must still enter the closed boxes on both sides of that plane.
    #[test]
    fn a_ray_in_the_plane_of_a_face_is_inside_the_closed_box() {
        let blocks = [(Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 1.0, 1.0)), (Vec3::new(1.0, 0.0, 0.0), Vec3::new(2.0, 1.0, 1.0))];
        for o in [Vec3::new(1.0, 0.5, -1.0), Vec3::new(0.0, 0.5, -1.0), Vec3::new(2.0, 0.5, -1.0)] {
            let (tree, scan) = walk(&blocks, o, Vec3::Z, f32::INFINITY);
            assert_eq!(tree, scan, "from {o}");
            let want: Vec<u16> = blocks.iter().enumerate().filter(|(_, b)| b.0.x <= o.x && o.x <= b.1.x).map(|(i, _)| i as u16).collect();
            assert_eq!(tree, want, "from {o}");
        }
        let top = TopLevel::new(&blocks);
        assert_eq!(top.next(Vec3::new(1.0, 0.5, -1.0), -Vec3::Z, f32::INFINITY, None), None);
    }

    #[test]
    fn the_tree_walks_blocks_in_the_order_the_scan_does() {
        let mut s = 99;
        let mut u = || rng::unit_f64(rng::splitmix64(&mut s)) as f32;
        for n in [1usize, 2, 7, 64, 129] {
            // Overlapping random boxes, some sharing faces, some touching the origin's planes.
            let blocks: Vec<(Vec3, Vec3)> = (0..n)
                .map(|i| {
                    let c = Vec3::new(u(), u(), u()) * 4.0;
                    let h = Vec3::new(u(), u(), u()) * 0.8 + 0.05;
                    if i % 5 == 0 { (c.floor(), c.floor() + 1.0) } else { (c - h, c + h) }
                })
                .collect();
            let top = TopLevel::new(&blocks);
            for k in 0..300 {
                let o = if k % 7 == 0 { Vec3::new(1.0, 2.0, u() * 4.0) } else { Vec3::new(u(), u(), u()) * 5.0 - 0.5 };
                let mut d = Vec3::new(u() - 0.5, u() - 0.5, u() - 0.5);
                if k % 11 == 0 {
                    d.x = 0.0;
                }
                let d = d.normalize();
                let tmax = if k % 3 == 0 { f32::INFINITY } else { u() * 6.0 };
                let mut after = None;
                loop {
                    let (a, b) = (top.next(o, d, tmax, after), next_block_scan(&blocks, o, d, tmax, after));
                    assert_eq!(a, b, "{n} blocks, ray {k}");
                    match a {
                        Some(x) => after = Some(x),
                        None => break,
                    }
                }
            }
        }
    }
}
