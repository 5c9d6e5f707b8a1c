//! Median-split kd-tree partitioning (Sec. 6): a mesh into `n` blocks of about equal
//! triangle counts. Each triangle goes to exactly one block (by its centroid); block bounds
//! are the bounds of their triangles and may overlap.

use crate::mesh::Mesh;
use glam::Vec3;

/// One block: the indices of its triangles in the mesh, and their bounds.
#[derive(Debug, Clone)]
pub struct Part {
    pub triangles: Vec<u32>,
    pub lo: Vec3,
    pub hi: Vec3,
}

/// Splits the mesh into `n ≥ 1` blocks (fewer if it has fewer triangles). The split is
/// along the longest axis of the centroids' bounds at the centroid median, recursively,
/// giving each side a share of the blocks proportional to its triangles.
pub fn partition(mesh: &Mesh, n: usize) -> Vec<Part> {
    assert!(n >= 1, "at least one block");
    let centroids: Vec<Vec3> = (0..mesh.triangles.len()).map(|t| mesh.corners(t).iter().copied().sum::<Vec3>() / 3.0).collect();
    let mut ids: Vec<u32> = (0..mesh.triangles.len() as u32).collect();
    let mut out = Vec::new();
    split(mesh, &centroids, &mut ids, n.min(mesh.triangles.len()).max(1), &mut out);
    out
}

fn split(mesh: &Mesh, c: &[Vec3], ids: &mut [u32], n: usize, out: &mut Vec<Part>) {
    if n <= 1 || ids.len() <= 1 {
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for &t in ids.iter() {
            for p in mesh.corners(t as usize) {
                lo = lo.min(p);
                hi = hi.max(p);
            }
        }
        out.push(Part { triangles: ids.to_vec(), lo, hi });
        return;
    }
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for &t in ids.iter() {
        lo = lo.min(c[t as usize]);
        hi = hi.max(c[t as usize]);
    }
    let ext = hi - lo;
    let axis = if ext.x >= ext.y && ext.x >= ext.z {
        0
    } else if ext.y >= ext.z {
        1
    } else {
        2
    };
    let left_blocks = n / 2;
    let mid = ids.len() * left_blocks / n;
    ids.select_nth_unstable_by(mid, |a, b| c[*a as usize][axis].total_cmp(&c[*b as usize][axis]));
    let (l, r) = ids.split_at_mut(mid);
    split(mesh, c, l, left_blocks, out);
    split(mesh, c, r, n - left_blocks, out);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bunny() -> Mesh {
        crate::mesh::ply::parse("bunny.ply".as_ref(), include_bytes!("../assets/bunny.ply")).unwrap().0
    }

    #[test]
    fn every_triangle_in_exactly_one_block_of_about_equal_size() {
        let m = bunny();
        for n in [1, 2, 7, 8, 64] {
            let parts = partition(&m, n);
            assert_eq!(parts.len(), n);
            let mut seen = vec![0u8; m.triangles.len()];
            for p in &parts {
                for &t in &p.triangles {
                    seen[t as usize] += 1;
                    for c in m.corners(t as usize) {
                        assert!(c.cmpge(p.lo).all() && c.cmple(p.hi).all());
                    }
                }
            }
            assert!(seen.iter().all(|&s| s == 1), "n = {n}");
            let (min, max) = parts.iter().fold((usize::MAX, 0), |(a, b), p| (a.min(p.triangles.len()), b.max(p.triangles.len())));
            assert!(max - min <= 1, "n = {n}: sizes from {min} to {max}");
        }
    }

    #[test]
    fn more_blocks_than_triangles_gives_one_per_triangle() {
        let m = bunny();
        let small = Mesh { positions: m.positions.clone(), triangles: m.triangles[..5].to_vec() };
        assert_eq!(partition(&small, 64).len(), 5);
    }
}
