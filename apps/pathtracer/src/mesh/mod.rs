//! Triangle meshes and the loaders that read them. Every loader validates what it reads:
//! a bad file gets an [`InputError`] naming the file, the place and a fix, never a panic.

pub mod gltf;
pub mod obj;
pub mod ply;

pub use crate::input_error::InputError;
use glam::Vec3;
use std::path::Path;

/// The largest coordinate a vertex may have: edge vectors and their cross products (areas,
/// normals) of a scene within it stay finite in f32, which BVH builds and ray tests need.
pub const MAX_COORDINATE: f32 = 1e18;

/// Whether a vertex can be rendered: finite, and within [`MAX_COORDINATE`] of the origin.
pub fn usable(p: Vec3) -> bool {
    p.is_finite() && p.abs().max_element() <= MAX_COORDINATE
}

/// An indexed triangle mesh. Invariant: every index is below `positions.len()`, every
/// position is [`usable`], and no triangle is degenerate (zero area).
#[derive(Debug, Clone, Default)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
}

/// What loading had to leave out, reported rather than hidden.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LoadNotes {
    /// Zero-area triangles dropped (they can never be hit).
    pub degenerate_dropped: usize,
    /// Polygons with more than three corners, fan-triangulated around their first corner.
    pub polygons_split: usize,
    /// Lines and points (OBJ `l`, `p`), which have no area to render.
    pub elements_skipped: usize,
}

impl Mesh {
    /// Builds a mesh from positions and polygons (fan-triangulated around corner 0, as
    /// Mitsuba does), checking the invariant. `path` and `place` name errors.
    pub(crate) fn from_polygons(path: &Path, positions: Vec<Vec3>, polygons: &[Vec<u32>]) -> Result<(Mesh, LoadNotes), InputError> {
        Mesh::from_tagged_polygons(path, positions, polygons, &[]).map(|(m, _, n)| (m, n))
    }

    /// As [`Mesh::from_polygons`], carrying a tag per polygon (a material, say) to each of its
    /// triangles; `tags` is empty or one per polygon.
    pub(crate) fn from_tagged_polygons(
        path: &Path,
        positions: Vec<Vec3>,
        polygons: &[Vec<u32>],
        tags: &[u16],
    ) -> Result<(Mesh, Vec<u16>, LoadNotes), InputError> {
        debug_assert!(tags.is_empty() || tags.len() == polygons.len());
        let mut tag_of = Vec::new();
        if let Some(i) = positions.iter().position(|&p| !usable(p)) {
            let what = if positions[i].is_finite() { format!("is farther than {MAX_COORDINATE:e} from the origin") } else { "is not finite".into() };
            return Err(InputError::new(
                path,
                format!("vertex {i}"),
                format!("position {:?} {what}", positions[i]),
                "remove or repair the vertex (NaN, infinite or huge coordinates), or scale the model down",
            ));
        }
        let mut notes = LoadNotes::default();
        let mut triangles = Vec::with_capacity(polygons.len());
        for (f, poly) in polygons.iter().enumerate() {
            if let Some(&bad) = poly.iter().find(|&&i| i as usize >= positions.len()) {
                return Err(InputError::new(
                    path,
                    format!("face {f}"),
                    format!("vertex index {bad} out of range (the mesh has {} vertices)", positions.len()),
                    "fix the face's indices",
                ));
            }
            // A face of fewer than three corners is a triangle without area, as exporters
            // write them (points, edges): dropped and counted like any degenerate one.
            if poly.len() < 3 {
                notes.degenerate_dropped += 1;
                continue;
            }
            if poly.len() > 3 {
                notes.polygons_split += 1;
            }
            for k in 1..poly.len() - 1 {
                let t = [poly[0], poly[k], poly[k + 1]];
                let [a, b, c] = t.map(|i| positions[i as usize]);
                if (b - a).cross(c - a).length_squared() == 0.0 {
                    notes.degenerate_dropped += 1;
                } else {
                    triangles.push(t);
                    tag_of.push(tags.get(f).copied().unwrap_or(0));
                }
            }
        }
        if triangles.is_empty() {
            return Err(InputError::new(
                path,
                "whole file",
                "the mesh has no triangle with an area",
                "check that the file holds faces, not only vertices",
            ));
        }
        Ok((Mesh { positions, triangles }, tag_of, notes))
    }

    /// Axis-aligned bounds.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for t in &self.triangles {
            for &i in t {
                lo = lo.min(self.positions[i as usize]);
                hi = hi.max(self.positions[i as usize]);
            }
        }
        (lo, hi)
    }

    /// The triangle's three corners.
    pub fn corners(&self, t: usize) -> [Vec3; 3] {
        self.triangles[t].map(|i| self.positions[i as usize])
    }
}

/// Reads a mesh by its extension (`.ply`, `.ply.gz`).
pub fn load(path: &Path) -> Result<(Mesh, LoadNotes), InputError> {
    let name = path.file_name().map(|n| n.to_string_lossy().to_lowercase()).unwrap_or_default();
    if name.ends_with(".ply") || name.ends_with(".ply.gz") {
        let bytes = std::fs::read(path).map_err(|e| InputError::new(path, "file", format!("cannot read: {e}"), "check the path"))?;
        ply::parse(path, &bytes)
    } else {
        Err(InputError::new(path, "file name", "unknown mesh format", "use a .ply or .ply.gz file"))
    }
}
