//! Assembling a scene from shapes and files: each transformed into world space, triangles
//! that the transform makes degenerate dropped (and counted), materials collected.

use super::{Material, RenderDefaults, Scene};
use crate::camera::{Camera, FovAxis};
use crate::input_error::InputError;
use crate::mesh::{LoadNotes, Mesh};
use glam::{Mat4, Vec3};
use std::path::Path;

/// The grey every face gets when neither its file nor its shape names a material.
pub const DEFAULT_ALBEDO: f32 = 0.5;

#[derive(Debug, Default)]
pub struct SceneBuilder {
    mesh: Mesh,
    material_of: Vec<u16>,
    materials: Vec<Material>,
    default_material: Option<u16>,
    /// The first camera a glTF file brought, in world space.
    file_camera: Option<crate::mesh::gltf::GltfCamera>,
    pub notes: LoadNotes,
    /// Reverse the winding (the facing) of what is added next (Mitsuba's `flip_normals`).
    pub flip_winding: bool,
    /// What the files' readers rendered differently from what the files ask.
    pub warnings: Vec<String>,
}

impl SceneBuilder {
    /// Adds a material; its index for [`SceneBuilder::add_mesh`].
    pub fn material(&mut self, m: Material, path: &Path, place: &str) -> Result<u16, InputError> {
        if !(m.albedo.is_finite() && m.emission.is_finite()) || m.albedo.min_element() < 0.0 || m.emission.min_element() < 0.0 {
            return Err(InputError::new(
                path,
                place,
                format!("material with albedo {} and emission {} is not usable", m.albedo, m.emission),
                "albedo and emission must be finite and non-negative",
            ));
        }
        self.materials.push(m);
        u16::try_from(self.materials.len() - 1)
            .map_err(|_| InputError::new(path, place, "more than 65535 materials", "share materials between shapes"))
    }

    fn default_material(&mut self, path: &Path) -> u16 {
        match self.default_material {
            Some(m) => m,
            None => {
                let m = self.material(Material::diffuse(Vec3::splat(DEFAULT_ALBEDO)), path, "default material").expect("the default is valid");
                self.default_material = Some(m);
                m
            }
        }
    }

    /// Adds `mesh` moved by `to_world`, triangle `t` with material `material_of(t)`.
    pub fn add_mesh(&mut self, mesh: &Mesh, to_world: Mat4, material_of: impl Fn(usize) -> u16, path: &Path, place: &str) -> Result<(), InputError> {
        if !to_world.is_finite() {
            return Err(InputError::new(path, place, "the transform is not finite", "fix the shape's transform"));
        }
        let base = self.mesh.positions.len();
        if base + mesh.positions.len() > u32::MAX as usize {
            return Err(InputError::new(path, place, "the scene has more than 2³² vertices", "split it into several scenes"));
        }
        self.mesh.positions.extend(mesh.positions.iter().map(|&p| to_world.transform_point3(p)));
        if let Some(i) = self.mesh.positions[base..].iter().position(|&p| !crate::mesh::usable(p)) {
            return Err(InputError::new(
                path,
                place,
                format!("vertex {i} is not finite, or farther than {:e} from the origin, once transformed", crate::mesh::MAX_COORDINATE),
                "scale or move the shape less",
            ));
        }
        for (t, tri) in mesh.triangles.iter().enumerate() {
            let mut g = tri.map(|i| i + base as u32);
            if self.flip_winding {
                g.swap(1, 2);
            }
            let [a, b, c] = g.map(|i| self.mesh.positions[i as usize]);
            if (b - a).cross(c - a).length_squared() == 0.0 {
                self.notes.degenerate_dropped += 1;
                continue;
            }
            self.mesh.triangles.push(g);
            self.material_of.push(material_of(t));
        }
        Ok(())
    }

    /// Adds a mesh file (.obj with its MTL, .ply, .ply.gz, .gltf, .glb). `material`, when
    /// given, overrides what the file says; faces the file gives no material get grey.
    /// `scene` and `place` name errors in the file that refers to this one.
    pub fn add_file(&mut self, file: &Path, to_world: Mat4, material: Option<u16>, scene: &Path, place: &str) -> Result<(), InputError> {
        let name = file.file_name().map(|n| n.to_string_lossy().to_lowercase()).unwrap_or_default();
        let ext = |e: &str| name.ends_with(e);
        if !file.exists() {
            return Err(InputError::new(
                scene,
                place,
                format!("mesh file {} does not exist", file.display()),
                "paths are relative to the scene file",
            ));
        }
        if ext(".obj") {
            let obj = crate::mesh::obj::load(file)?;
            self.note(&obj.notes);
            if material.is_none() {
                self.warnings.extend(obj.warnings.iter().cloned());
            }
            let mut ids = Vec::new();
            for (name, mtl) in &obj.materials {
                ids.push(match (material, name, mtl) {
                    (Some(m), _, _) => m,
                    (None, None, _) | (None, _, None) => self.default_material(file),
                    (None, Some(n), Some(m)) => {
                        self.material(Material { albedo: m.kd, emission: m.ke, two_sided: true }, file, &format!("newmtl {n}"))?
                    }
                });
            }
            self.add_mesh(&obj.mesh, to_world, |t| ids[obj.material_of[t] as usize], file, "file")
        } else if ext(".ply") || ext(".ply.gz") {
            let (mesh, notes) = crate::mesh::load(file)?;
            self.note(&notes);
            let m = match material {
                Some(m) => m,
                None => self.default_material(file),
            };
            self.add_mesh(&mesh, to_world, |_| m, file, "file")
        } else if ext(".gltf") || ext(".glb") {
            let g = crate::mesh::gltf::load(file)?;
            self.note(&g.notes);
            if let (None, Some(c)) = (self.file_camera, g.camera) {
                self.file_camera = Some(crate::mesh::gltf::GltfCamera {
                    origin: to_world.transform_point3(c.origin),
                    target: to_world.transform_point3(c.target),
                    up: to_world.transform_vector3(c.up),
                    yfov_deg: c.yfov_deg,
                });
            }
            let mut ids = Vec::new();
            for (i, m) in g.materials.iter().enumerate() {
                ids.push(match material {
                    Some(m) => m,
                    None => {
                        self.material(Material { albedo: m.albedo, emission: m.emission, two_sided: m.two_sided }, file, &format!("material {i}"))?
                    }
                });
            }
            for (mesh, world, mat) in &g.parts {
                let m = match (material, mat) {
                    (Some(m), _) => m,
                    (None, Some(i)) => ids[*i],
                    (None, None) => self.default_material(file),
                };
                self.add_mesh(mesh, to_world * *world, |_| m, file, "file")?;
            }
            Ok(())
        } else {
            Err(InputError::new(scene, place, format!("{}: unknown mesh format", file.display()), "use .obj, .ply, .ply.gz, .gltf or .glb"))
        }
    }

    fn note(&mut self, n: &LoadNotes) {
        self.notes.degenerate_dropped += n.degenerate_dropped;
        self.notes.polygons_split += n.polygons_split;
        self.notes.elements_skipped += n.elements_skipped;
    }

    /// A camera for files that bring none: the first glTF camera added if there is one, else one looking down -z at the middle of the bounds, 40° wide, far enough back to
    /// hold the whole bounding sphere.
    pub fn framing_camera(&self, path: &Path) -> Result<Camera, InputError> {
        if let Some(c) = self.file_camera {
            return Camera::look_at(c.origin, c.target, c.up, c.yfov_deg, FovAxis::Y, 256, 256)
                .map_err(|e| InputError::new(path, "camera", e.to_string(), "fix the camera node's transform"));
        }
        if self.mesh.triangles.is_empty() {
            return Err(InputError::new(path, "whole file", "the scene is empty", "add shapes with triangles"));
        }
        let (lo, hi) = self.mesh.bounds();
        let centre = (lo + hi) * 0.5;
        let radius = ((hi - lo).length() * 0.5).max(1e-6);
        let distance = radius / (20f32.to_radians().sin());
        Camera::look_at(centre + Vec3::Z * distance, centre, Vec3::Y, 40.0, FovAxis::X, 256, 256)
            .map_err(|e| InputError::new(path, "camera", e.to_string(), "give the scene a camera"))
    }

    /// The scene. An empty one is refused: there is nothing to render.
    pub fn finish(self, path: &Path, camera: Camera, defaults: RenderDefaults) -> Result<Scene, InputError> {
        if self.mesh.triangles.is_empty() {
            return Err(InputError::new(path, "whole file", "the scene has no triangles", "add shapes; a scene needs geometry to render"));
        }
        let mut s = Scene::new(self.mesh, self.material_of, self.materials, camera);
        s.defaults = defaults;
        s.warnings = self.warnings;
        let n = &self.notes;
        if n.degenerate_dropped > 0 {
            s.warnings.push(format!("{}: {} zero-area triangles dropped", path.display(), n.degenerate_dropped));
        }
        if n.elements_skipped > 0 {
            s.warnings.push(format!("{}: {} lines, points or non-triangle primitives left out", path.display(), n.elements_skipped));
        }
        Ok(s)
    }
}
