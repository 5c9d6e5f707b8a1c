//! Scenes: one triangle mesh, a Lambertian material per triangle (albedo, and emitted
//! radiance for area lights), a pinhole camera and the render settings the file asks for.
//! [`load`] reads a scene file by its extension: TOML (`.toml`, the format of
//! `toml_scene`), Mitsuba 3 XML (`.xml`, the subset of `mitsuba`), or a bare mesh (`.obj`
//! with its MTL, `.ply`, `.ply.gz`, `.gltf`, `.glb`), framed by a default camera and, when
//! it emits nothing, lit by a constant environment of radiance [`DEFAULT_ENVIRONMENT`].

mod builder;
pub mod default;
pub mod mitsuba;
pub mod shapes;
pub mod toml_scene;

pub use builder::SceneBuilder;
pub use default::default_scene;

use crate::camera::Camera;
use crate::input_error::InputError;
use crate::mesh::Mesh;
use glam::Vec3;
use std::path::Path;

/// Lambert with `albedo`, on both faces or (Mitsuba's bare `diffuse`) on the front face
/// only; emits `emission` from its front face (winding order) only.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Material {
    pub albedo: Vec3,
    pub emission: Vec3,
    pub two_sided: bool,
}

impl Material {
    pub fn diffuse(albedo: Vec3) -> Material {
        Material { albedo, emission: Vec3::ZERO, two_sided: true }
    }
    /// A pure emitter: black, so it reflects nothing.
    pub fn emitter(emission: Vec3) -> Material {
        Material { albedo: Vec3::ZERO, emission, two_sided: true }
    }
}

/// Render settings a scene file asks for; the command line overrides each.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RenderDefaults {
    pub resolution: Option<(u32, u32)>,
    pub spp: Option<u32>,
    pub max_depth: Option<i32>,
    pub rr_depth: Option<u32>,
}

#[derive(Clone, Debug)]
pub struct Scene {
    pub mesh: Mesh,
    /// Material index per triangle.
    pub material_of: Vec<u16>,
    pub materials: Vec<Material>,
    pub camera: Camera,
    pub lights: Lights,
    pub defaults: RenderDefaults,
    /// What the reader rendered differently from what the file asks, for the user to see.
    pub warnings: Vec<String>,
}

/// What emits light: triangles (area lights, chosen in proportion to area for next-event
/// estimation) and a constant environment (Mitsuba's `constant` emitter) that every ray
/// leaving the scene sees.
#[derive(Clone, Debug, Default)]
pub struct Lights {
    pub triangles: Vec<[Vec3; 3]>,
    pub radiance: Vec<Vec3>,
    /// Each triangle's unit normal (from its winding), for next-event estimation.
    normals: Vec<Vec3>,
    cdf: Vec<f32>,
    pub area: f32,
    /// The environment's radiance; zero: no environment.
    pub environment: Vec3,
}

/// The environment a scene gets when it brings no light at all (a bare mesh).
pub const DEFAULT_ENVIRONMENT: f32 = 1.0;

impl Lights {
    fn of(mesh: &Mesh, material_of: &[u16], materials: &[Material]) -> Lights {
        Lights::from_emitters(material_of.iter().enumerate().filter_map(|(t, &m)| {
            let e = materials[m as usize].emission;
            (e.max_element() > 0.0).then(|| (mesh.corners(t), e))
        }))
    }

    /// The lights of emitting triangles given as (corners, radiance).
    pub fn from_emitters(emitters: impl IntoIterator<Item = ([Vec3; 3], Vec3)>) -> Lights {
        let mut l = Lights::default();
        for (c, e) in emitters {
            l.area += 0.5 * (c[1] - c[0]).cross(c[2] - c[0]).length();
            l.cdf.push(l.area);
            l.triangles.push(c);
            l.normals.push((c[1] - c[0]).cross(c[2] - c[0]).normalize());
            l.radiance.push(e);
        }
        l
    }

    /// Whether anything emits.
    pub fn any(&self) -> bool {
        !self.triangles.is_empty() || self.has_environment()
    }

    pub fn has_environment(&self) -> bool {
        self.environment.max_element() > 0.0
    }

    /// The probability that next-event estimation samples the environment rather than a
    /// triangle: each kind of emitter that exists gets an equal share.
    pub fn environment_share(&self) -> f32 {
        match (self.has_environment(), self.triangles.is_empty()) {
            (false, _) => 0.0,
            (true, true) => 1.0,
            (true, false) => 0.5,
        }
    }

    /// A light triangle (by area) and a uniform point on it, from two uniforms in [0, 1).
    /// Returns the point, the light's unit front normal and its radiance.
    pub fn sample(&self, u0: f32, u1: f32, u2: f32) -> Option<(Vec3, Vec3, Vec3)> {
        if self.triangles.is_empty() {
            return None;
        }
        let target = u0 * self.area;
        let i = self.cdf.partition_point(|&c| c <= target).min(self.triangles.len() - 1);
        let [a, b, c] = self.triangles[i];
        let s = u1.sqrt();
        let p = a * (1.0 - s) + b * (s * (1.0 - u2)) + c * (s * u2);
        Some((p, self.normals[i], self.radiance[i]))
    }
}

impl Scene {
    pub fn new(mesh: Mesh, material_of: Vec<u16>, materials: Vec<Material>, camera: Camera) -> Scene {
        assert_eq!(mesh.triangles.len(), material_of.len(), "one material per triangle");
        let lights = Lights::of(&mesh, &material_of, &materials);
        Scene { mesh, material_of, materials, camera, lights, defaults: RenderDefaults::default(), warnings: Vec::new() }
    }

    /// The unit geometric normal of triangle `t` (from its winding).
    pub fn normal(&self, t: usize) -> Vec3 {
        let [a, b, c] = self.mesh.corners(t);
        (b - a).cross(c - a).normalize()
    }
}

/// Reads a scene file by its extension (see the module's documentation); `defines` override
/// a Mitsuba file's `<default>` values.
pub fn load(path: &Path, defines: &[(String, String)]) -> Result<Scene, InputError> {
    let name = path.file_name().map(|n| n.to_string_lossy().to_lowercase()).unwrap_or_default();
    let ext = |e: &str| name.ends_with(e);
    if ext(".toml") {
        toml_scene::load(path)
    } else if ext(".xml") {
        mitsuba::load(path, defines)
    } else if ext(".obj") || ext(".ply") || ext(".ply.gz") || ext(".gltf") || ext(".glb") {
        let mut b = SceneBuilder::default();
        b.add_file(path, glam::Mat4::IDENTITY, None, path, "file")?;
        let camera = b.framing_camera(path)?;
        let mut scene = b.finish(path, camera, RenderDefaults::default())?;
        // A bare mesh that brings no light of its own is shown under a white sky.
        if !scene.lights.any() {
            scene.lights.environment = Vec3::splat(DEFAULT_ENVIRONMENT);
        }
        Ok(scene)
    } else {
        Err(InputError::new(path, "file name", "unknown scene format", "use .toml, .xml (Mitsuba 3), .obj, .ply, .ply.gz, .gltf or .glb"))
    }
}
