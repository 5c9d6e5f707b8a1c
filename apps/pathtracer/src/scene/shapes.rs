//! Mitsuba 3's built-in shapes as triangles, in their object space: `rectangle` is
//! [-1, 1]² in the z = 0 plane facing +z; `cube` is [-1, 1]³ facing outwards.

use crate::mesh::Mesh;
use glam::Vec3;

pub fn rectangle() -> Mesh {
    let v = Vec3::new;
    Mesh { positions: vec![v(-1.0, -1.0, 0.0), v(1.0, -1.0, 0.0), v(1.0, 1.0, 0.0), v(-1.0, 1.0, 0.0)], triangles: vec![[0, 1, 2], [2, 3, 0]] }
}

pub fn cube() -> Mesh {
    let mut m = Mesh::default();
    for axis in 0..3 {
        for side in [-1.0f32, 1.0] {
            let corner = |u: f32, v: f32| {
                let mut p = [0.0f32; 3];
                p[axis] = side;
                p[(axis + 1) % 3] = u;
                p[(axis + 2) % 3] = v;
                Vec3::from(p)
            };
            let base = m.positions.len() as u32;
            m.positions.extend([corner(-1.0, -1.0), corner(1.0, -1.0), corner(1.0, 1.0), corner(-1.0, 1.0)]);
            // (u, v, axis) is right-handed: counter-clockwise in (u, v) faces +axis.
            if side > 0.0 {
                m.triangles.extend([[base, base + 1, base + 2], [base, base + 2, base + 3]]);
            } else {
                m.triangles.extend([[base, base + 2, base + 1], [base, base + 3, base + 2]]);
            }
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faces_point_the_documented_way() {
        let r = rectangle();
        for t in 0..2 {
            let [a, b, c] = r.corners(t);
            assert!(((b - a).cross(c - a).normalize() - Vec3::Z).length() < 1e-6);
        }
        let c = cube();
        assert_eq!(c.triangles.len(), 12);
        for t in 0..12 {
            let [a, b, d] = c.corners(t);
            let centroid = (a + b + d) / 3.0;
            assert!((b - a).cross(d - a).dot(centroid) > 0.0, "triangle {t} faces inwards");
        }
    }
}
