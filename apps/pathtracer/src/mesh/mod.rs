//! Triangle meshes and the loaders that read them. Every loader validates what it reads:
//! a bad file gets a [`MeshError`] naming the file, the place and a fix, never a panic.

pub mod ply;

use glam::Vec3;
use std::path::{Path, PathBuf};

/// An indexed triangle mesh. Invariant: every index is below `positions.len()`, every
/// position is finite, and no triangle is degenerate (zero area).
#[derive(Debug, Clone, Default)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
}

/// A mesh file that cannot be read.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{path}: {place}: {message}\n  help: {help}", path = .path.display())]
#[non_exhaustive]
pub struct MeshError {
    pub path: PathBuf,
    /// "line 12", "vertex 40", "byte 1024", ...
    pub place: String,
    pub message: String,
    pub help: String,
}

impl MeshError {
    pub(crate) fn new(path: &Path, place: impl Into<String>, message: impl Into<String>, help: impl Into<String>) -> MeshError {
        MeshError { path: path.to_owned(), place: place.into(), message: message.into(), help: help.into() }
    }
}

/// What loading had to leave out, reported rather than hidden.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LoadNotes {
    /// Zero-area triangles dropped (they can never be hit).
    pub degenerate_dropped: usize,
    /// Polygons with more than three corners, fan-triangulated around their first corner.
    pub polygons_split: usize,
}

impl Mesh {
    /// Builds a mesh from positions and polygons (fan-triangulated around corner 0, as
    /// Mitsuba does), checking the invariant. `path` and `place` name errors.
    pub(crate) fn from_polygons(path: &Path, positions: Vec<Vec3>, polygons: &[Vec<u32>]) -> Result<(Mesh, LoadNotes), MeshError> {
        if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
            return Err(MeshError::new(
                path,
                format!("vertex {i}"),
                format!("position {:?} is not finite", positions[i]),
                "remove or repair the vertex (NaN or infinite coordinates)",
            ));
        }
        let mut notes = LoadNotes::default();
        let mut triangles = Vec::with_capacity(polygons.len());
        for (f, poly) in polygons.iter().enumerate() {
            if poly.len() < 3 {
                return Err(MeshError::new(
                    path,
                    format!("face {f}"),
                    format!("a face with {} corners", poly.len()),
                    "faces need at least three vertices",
                ));
            }
            if let Some(&bad) = poly.iter().find(|&&i| i as usize >= positions.len()) {
                return Err(MeshError::new(
                    path,
                    format!("face {f}"),
                    format!("vertex index {bad} out of range (the mesh has {} vertices)", positions.len()),
                    "fix the face's indices",
                ));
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
                }
            }
        }
        if triangles.is_empty() {
            return Err(MeshError::new(
                path,
                "whole file",
                "the mesh has no triangle with an area",
                "check that the file holds faces, not only vertices",
            ));
        }
        Ok((Mesh { positions, triangles }, notes))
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
pub fn load(path: &Path) -> Result<(Mesh, LoadNotes), MeshError> {
    let name = path.file_name().map(|n| n.to_string_lossy().to_lowercase()).unwrap_or_default();
    if name.ends_with(".ply") || name.ends_with(".ply.gz") {
        let bytes = std::fs::read(path).map_err(|e| MeshError::new(path, "file", format!("cannot read: {e}"), "check the path"))?;
        ply::parse(path, &bytes)
    } else {
        Err(MeshError::new(path, "file name", "unknown mesh format", "use a .ply or .ply.gz file"))
    }
}
