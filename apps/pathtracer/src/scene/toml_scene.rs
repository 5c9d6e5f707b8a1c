//! The kairos scene format (TOML). `scenes/cornell-box.toml` is a complete example:
//!
//! ```toml
//! [camera]                      # a pinhole camera, Mitsuba's `perspective` conventions
//! origin = [0, 1, 3.9]
//! target = [0, 1, 0]
//! up = [0, 1, 0]                # default
//! fov = 40                      # degrees, the full angle along fov_axis
//! fov_axis = "x"                # default
//!
//! [render]                      # optional; the command line overrides each
//! resolution = [256, 256]
//! spp = 64
//! max_depth = 5                 # path segments, -1 unlimited
//! rr_depth = 5
//!
//! [materials.light]
//! albedo = [0, 0, 0]            # Lambertian reflectance
//! emission = [17, 12, 4]        # radiance from the front face; default 0
//! two_sided = true              # default
//!
//! [[shape]]
//! type = "rectangle"            # "rectangle", "cube" (Mitsuba's) or "mesh"
//! material = "light"
//! transform = { scale = 0.25, rotate = { axis = [1, 0, 0], angle = 90 }, translate = [0, 1.98, 0] }
//!
//! [[shape]]
//! type = "mesh"
//! file = "bunny.ply"            # .obj (+ .mtl), .ply, .ply.gz, .gltf, .glb; relative to this file
//! material = "white"            # optional for files that bring their own materials
//!
//! [environment]                 # optional: a constant sky (Mitsuba's `constant` emitter)
//! radiance = [1, 1, 1]          # or one number; seen by every ray that leaves the scene
//! ```
//!
//! A transform is `matrix` (16 numbers, row-major) or any of `scale` (a number or three),
//! `rotate` and `translate`, applied in that order.
//!
//! An `[[array]]` places copies of one shape on a grid, each turned about y a little more
//! than the last; `kairos scene build --recipe` builds such a scene block by block without
//! ever holding its copies flattened (`specs/scenes/dragon-museum.toml`):
//!
//! ```toml
//! [[array]]
//! type = "mesh"                 # as for [[shape]]; a mesh must be .ply or .ply.gz
//! file = "dragon.ply.gz"
//! material = "jade"
//! transform = { scale = 7 }     # each copy's own transform, before it is placed
//! count = [12, 10]              # copies along x and along z
//! spacing = [2.0, 2.0]          # between neighbours
//! origin = [-11, 0, -9]         # where the first copy stands
//! turn = 37                     # degrees about y, added copy by copy (default 0)
//!
//! [build]
//! blocks = 128                  # the default of `kairos scene build --blocks`
//! ```

use super::{Material, RenderDefaults, Scene, SceneBuilder};
use crate::camera::{Camera, FovAxis};
use crate::input_error::{InputError, line_col};
use glam::{Mat4, Vec3};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;
use toml::Spanned;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScene {
    camera: Spanned<RawCamera>,
    #[serde(default)]
    render: RawRender,
    #[serde(default)]
    materials: BTreeMap<String, Spanned<RawMaterial>>,
    #[serde(default)]
    shape: Vec<Spanned<RawShape>>,
    #[serde(default)]
    array: Vec<Spanned<RawArray>>,
    #[serde(default)]
    build: RawBuild,
    environment: Option<Spanned<RawEnvironment>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEnvironment {
    radiance: RawVec,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawBuild {
    blocks: Option<usize>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawArray {
    #[serde(rename = "type")]
    kind: Spanned<String>,
    file: Option<Spanned<String>>,
    material: Spanned<String>,
    #[serde(default)]
    transform: RawTransform,
    count: [u32; 2],
    spacing: [f32; 2],
    origin: [f32; 3],
    #[serde(default)]
    turn: f32,
}

/// Copies of one mesh, as an `[[array]]` places them.
#[derive(Clone, Debug)]
pub struct Instances {
    pub mesh: std::sync::Arc<crate::mesh::Mesh>,
    pub material: u16,
    /// Object to world, one per copy.
    pub to_world: Vec<Mat4>,
}

/// A scene whose arrays are kept as copies of their meshes, not flattened: `scene` holds the
/// shapes, `arrays` the rest.
#[derive(Debug)]
pub struct Recipe {
    pub scene: Scene,
    pub arrays: Vec<Instances>,
    /// `[build] blocks`.
    pub blocks: Option<usize>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    origin: [f32; 3],
    target: [f32; 3],
    #[serde(default = "y_up")]
    up: [f32; 3],
    fov: f32,
    #[serde(default)]
    fov_axis: RawAxis,
}

fn y_up() -> [f32; 3] {
    [0.0, 1.0, 0.0]
}

#[derive(Deserialize, Default, Clone, Copy)]
#[serde(rename_all = "lowercase")]
enum RawAxis {
    #[default]
    X,
    Y,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawRender {
    resolution: Option<[u32; 2]>,
    spp: Option<u32>,
    max_depth: Option<i32>,
    rr_depth: Option<u32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMaterial {
    albedo: [f32; 3],
    #[serde(default)]
    emission: [f32; 3],
    #[serde(default = "yes")]
    two_sided: bool,
}

fn yes() -> bool {
    true
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawShape {
    #[serde(rename = "type")]
    kind: Spanned<String>,
    file: Option<Spanned<String>>,
    material: Option<Spanned<String>>,
    #[serde(default)]
    transform: RawTransform,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawTransform {
    matrix: Option<[f32; 16]>,
    scale: Option<RawVec>,
    rotate: Option<RawRotate>,
    translate: Option<[f32; 3]>,
}

/// One number for all three components, or three.
#[derive(Deserialize)]
#[serde(untagged)]
enum RawVec {
    Uniform(f32),
    Axes([f32; 3]),
}

impl RawVec {
    fn get(&self) -> Vec3 {
        match self {
            RawVec::Uniform(s) => Vec3::splat(*s),
            RawVec::Axes(a) => Vec3::from(*a),
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRotate {
    axis: [f32; 3],
    /// Degrees, counter-clockwise about `axis`.
    angle: f32,
}

impl RawTransform {
    fn matrix(&self) -> Result<Mat4, &'static str> {
        if let Some(m) = self.matrix {
            if self.scale.is_some() || self.rotate.is_some() || self.translate.is_some() {
                return Err("give either `matrix` or scale/rotate/translate, not both");
            }
            return Ok(Mat4::from_cols_array(&m).transpose());
        }
        let s = self.scale.as_ref().map_or(Vec3::ONE, RawVec::get);
        let r = match &self.rotate {
            None => Mat4::IDENTITY,
            Some(r) => {
                let axis = Vec3::from(r.axis);
                if !(axis.length_squared() > 0.0 && axis.is_finite()) {
                    return Err("a rotation needs a non-zero axis");
                }
                Mat4::from_axis_angle(axis.normalize(), r.angle.to_radians())
            }
        };
        let t = Vec3::from(self.translate.unwrap_or_default());
        Ok(Mat4::from_translation(t) * r * Mat4::from_scale(s))
    }
}

pub fn load(path: &Path) -> Result<Scene, InputError> {
    let text = std::fs::read_to_string(path).map_err(|e| InputError::new(path, "file", format!("cannot read: {e}"), "check the path"))?;
    parse(path, &text)
}

pub fn parse(path: &Path, text: &str) -> Result<Scene, InputError> {
    parse_with(path, text, true).map(|r| r.scene)
}

/// Reads a scene file keeping its arrays as instances (`kairos scene build --recipe`).
pub fn load_recipe(path: &Path) -> Result<Recipe, InputError> {
    let text = std::fs::read_to_string(path).map_err(|e| InputError::new(path, "file", format!("cannot read: {e}"), "check the path"))?;
    parse_with(path, &text, false)
}

/// The copies above this many triangles in all make a scene to build with `--recipe`.
const FLAT_LIMIT: u64 = 50_000_000;

fn parse_with(path: &Path, text: &str, flatten: bool) -> Result<Recipe, InputError> {
    let at = |span: std::ops::Range<usize>| line_col(text, span.start);
    let raw: RawScene = toml::from_str(text).map_err(|e| {
        let place = e.span().map_or_else(|| "file".to_string(), at);
        InputError::new(path, place, e.message().trim().to_string(), "see scenes/cornell-box.toml for a complete scene")
    })?;
    let mut b = SceneBuilder::default();
    let mut ids = BTreeMap::new();
    for (name, m) in &raw.materials {
        let v = m.get_ref();
        let mat = Material { albedo: Vec3::from(v.albedo), emission: Vec3::from(v.emission), two_sided: v.two_sided };
        ids.insert(name.as_str(), b.material(mat, path, &at(m.span()))?);
    }
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut arrays = Vec::new();
    let mut copied = 0u64;
    for array in &raw.array {
        let a = array.get_ref();
        let place = at(array.span());
        let material = *ids.get(a.material.get_ref().as_str()).ok_or_else(|| {
            let known: Vec<&str> = ids.keys().copied().collect();
            InputError::new(
                path,
                at(a.material.span()),
                format!("unknown material `{}`", a.material.get_ref()),
                format!("defined: {}", known.join(", ")),
            )
        })?;
        let mesh = match (a.kind.get_ref().as_str(), &a.file) {
            ("rectangle", None) => super::shapes::rectangle(),
            ("cube", None) => super::shapes::cube(),
            ("mesh", Some(file)) => {
                let f = dir.join(file.get_ref());
                if !f.exists() {
                    return Err(InputError::new(
                        path,
                        at(file.span()),
                        format!("mesh file {} does not exist", f.display()),
                        "paths are relative to the scene file; scripts/fetch-meshes.sh fetches the meshes the project's scenes use",
                    ));
                }
                crate::mesh::load(&f).map_err(|e| InputError::new(path, at(file.span()), e.to_string(), "arrays take .ply or .ply.gz meshes"))?.0
            }
            (other, _) => {
                return Err(InputError::new(
                    path,
                    at(a.kind.span()),
                    format!("`{other}` cannot be arrayed here"),
                    "use \"rectangle\", \"cube\" or \"mesh\" with a file",
                ));
            }
        };
        let base =
            a.transform.matrix().map_err(|m| InputError::new(path, &place, m, "see the transform forms in the scene format's documentation"))?;
        if a.count[0] == 0 || a.count[1] == 0 || !(a.spacing[0].is_finite() && a.spacing[1].is_finite() && a.turn.is_finite()) {
            return Err(InputError::new(
                path,
                &place,
                "an array needs a count of at least 1 each way and finite spacing and turn",
                "fix count, spacing or turn",
            ));
        }
        let mut to_world = Vec::new();
        for j in 0..a.count[1] {
            for i in 0..a.count[0] {
                let k = (j * a.count[0] + i) as f32;
                let at = Vec3::from(a.origin) + Vec3::new(i as f32 * a.spacing[0], 0.0, j as f32 * a.spacing[1]);
                to_world.push(Mat4::from_translation(at) * Mat4::from_rotation_y((a.turn * k).to_radians()) * base);
            }
        }
        copied += mesh.triangles.len() as u64 * to_world.len() as u64;
        if flatten && copied > FLAT_LIMIT {
            return Err(InputError::new(
                path,
                &place,
                format!("the arrays copy more than {FLAT_LIMIT} triangles, too many to hold flattened in memory"),
                format!("build it block by block: kairos scene build --recipe {} --out DIR, and render DIR", path.display()),
            ));
        }
        arrays.push(Instances { mesh: std::sync::Arc::new(mesh), material, to_world });
    }
    for shape in &raw.shape {
        let s = shape.get_ref();
        let place = at(shape.span());
        let material = match &s.material {
            None => None,
            Some(name) => Some(*ids.get(name.get_ref().as_str()).ok_or_else(|| {
                let known: Vec<&str> = ids.keys().copied().collect();
                InputError::new(
                    path,
                    at(name.span()),
                    format!("unknown material `{}`", name.get_ref()),
                    format!(
                        "define it under [materials.{}]; defined: {}",
                        name.get_ref(),
                        if known.is_empty() { "none".into() } else { known.join(", ") }
                    ),
                )
            })?),
        };
        let to_world =
            s.transform.matrix().map_err(|m| InputError::new(path, &place, m, "see the transform forms in the scene format's documentation"))?;
        let builtin = |b: &mut SceneBuilder, mesh: crate::mesh::Mesh| -> Result<(), InputError> {
            let m = material.ok_or_else(|| InputError::new(path, &place, "this shape has no material", "add `material = \"NAME\"`"))?;
            b.add_mesh(&mesh, to_world, |_| m, path, &place)
        };
        match (s.kind.get_ref().as_str(), &s.file) {
            ("rectangle", None) => builtin(&mut b, super::shapes::rectangle())?,
            ("cube", None) => builtin(&mut b, super::shapes::cube())?,
            ("mesh", Some(file)) => b.add_file(&dir.join(file.get_ref()), to_world, material, path, &at(file.span()))?,
            ("mesh", None) => return Err(InputError::new(path, place, "a mesh shape without `file`", "add `file = \"PATH\"`")),
            ("rectangle" | "cube", Some(f)) => {
                return Err(InputError::new(path, at(f.span()), "built-in shapes take no file", "use `type = \"mesh\"` for a mesh file"));
            }
            (other, _) => {
                return Err(InputError::new(
                    path,
                    at(s.kind.span()),
                    format!("unknown shape type `{other}`"),
                    "use \"rectangle\", \"cube\" or \"mesh\"",
                ));
            }
        }
    }
    let c = raw.camera.get_ref();
    let axis = match c.fov_axis {
        RawAxis::X => FovAxis::X,
        RawAxis::Y => FovAxis::Y,
    };
    let (w, h) = raw.render.resolution.map_or((256, 256), |r| (r[0], r[1]));
    let camera = Camera::look_at(Vec3::from(c.origin), Vec3::from(c.target), Vec3::from(c.up), c.fov, axis, w, h)
        .map_err(|e| InputError::new(path, at(raw.camera.span()), format!("camera: {e}"), "fix origin, target, up, fov or the resolution"))?;
    let defaults = RenderDefaults {
        resolution: raw.render.resolution.map(|r| (r[0], r[1])),
        spp: raw.render.spp,
        max_depth: raw.render.max_depth,
        rr_depth: raw.render.rr_depth,
    };
    if flatten {
        for a in arrays.drain(..) {
            for m in &a.to_world {
                b.add_mesh(&a.mesh, *m, |_| a.material, path, "array")?;
            }
        }
    }
    let mut scene = b.finish(path, camera, defaults)?;
    if let Some(env) = &raw.environment {
        let radiance = env.get_ref().radiance.get();
        if !(radiance.is_finite() && radiance.min_element() >= 0.0) {
            return Err(InputError::new(
                path,
                at(env.span()),
                format!("environment radiance {radiance} is not usable"),
                "give finite, non-negative radiance",
            ));
        }
        scene.lights.environment = radiance;
    }
    Ok(Recipe { scene, arrays, blocks: raw.build.blocks })
}

#[cfg(test)]
mod tests {
    use super::*;

    const CAMERA: &str = "[camera]\norigin = [0, 0, 5]\ntarget = [0, 0, 0]\nfov = 40\n";

    fn err(text: &str) -> InputError {
        match parse(Path::new("bad.toml"), text) {
            Ok(_) => panic!("accepted: {text}"),
            Err(e) => e,
        }
    }

    #[test]
    fn reads_shapes_materials_transforms_and_defaults() {
        let text = format!(
            "{CAMERA}[render]\nresolution = [32, 16]\nspp = 7\nmax_depth = -1\n\
             [materials.lamp]\nalbedo = [0, 0, 0]\nemission = [2, 2, 2]\n\
             [materials.grey]\nalbedo = [0.5, 0.5, 0.5]\ntwo_sided = false\n\
             [[shape]]\ntype = \"rectangle\"\nmaterial = \"lamp\"\ntransform = {{ scale = 2, translate = [0, 0, -1] }}\n\
             [[shape]]\ntype = \"cube\"\nmaterial = \"grey\"\ntransform = {{ matrix = [1,0,0,3, 0,1,0,0, 0,0,1,0, 0,0,0,1] }}\n"
        );
        let s = parse(Path::new("ok.toml"), &text).unwrap();
        assert_eq!(s.mesh.triangles.len(), 2 + 12);
        assert_eq!((s.camera.width, s.camera.height), (32, 16));
        assert_eq!(s.defaults, RenderDefaults { resolution: Some((32, 16)), spp: Some(7), max_depth: Some(-1), rr_depth: None });
        assert!((s.lights.area - 16.0).abs() < 1e-4, "a rectangle scaled by 2 has area 16: {}", s.lights.area);
        let (lo, hi) = s.mesh.bounds();
        assert_eq!((lo.x, hi.x), (-2.0, 4.0), "the matrix is row-major: the cube moved to x = 3");
        assert!(!s.materials[s.material_of[2] as usize].two_sided);
    }

    #[test]
    fn an_environment_lights_the_scene() {
        let cube = "[materials.m]\nalbedo = [1, 1, 1]\n[[shape]]\ntype = \"cube\"\nmaterial = \"m\"\n";
        let s = parse(Path::new("e.toml"), &format!("{CAMERA}{cube}[environment]\nradiance = 2\n")).unwrap();
        assert_eq!(s.lights.environment, Vec3::splat(2.0));
        let s = parse(Path::new("e.toml"), &format!("{CAMERA}{cube}[environment]\nradiance = [0.1, 0.2, 0.3]\n")).unwrap();
        assert_eq!(s.lights.environment, Vec3::new(0.1, 0.2, 0.3));
        assert_eq!(parse(Path::new("e.toml"), &format!("{CAMERA}{cube}")).unwrap().lights.environment, Vec3::ZERO);
        let e = err(&format!("{CAMERA}{cube}[environment]\nradiance = -1\n"));
        assert!(e.place.starts_with("10:") && e.message.contains("not usable"), "{e}");
    }

    #[test]
    fn bad_scenes_name_the_place() {
        let cases = [
            ("[camera]\norigin = [0, 0]\ntarget = [0,0,0]\nfov = 40\n", "2:", "expected"),
            ("[camera]\norigin = [0, 0, 5]\ntarget = [0,0,0]\nfov = 40\nzoom = 2\n", "5:", "unknown field"),
            ("[camera\n", "1:", ""),
            (&format!("{CAMERA}[[shape]]\ntype = \"cube\"\nmaterial = \"gold\"\n"), "7:12", "unknown material `gold`"),
            (&format!("{CAMERA}[[shape]]\ntype = \"sphere\"\n"), "6:8", "unknown shape type `sphere`"),
            (&format!("{CAMERA}[[shape]]\ntype = \"mesh\"\n"), "5:", "without `file`"),
            (&format!("{CAMERA}[[shape]]\ntype = \"mesh\"\nfile = \"nowhere.ply\"\n"), "7:8", "does not exist"),
            (&format!("{CAMERA}[[shape]]\ntype = \"cube\"\n"), "5:", "no material"),
            (CAMERA, "whole file", "no triangles"),
            (&format!("{CAMERA}[materials.m]\nalbedo = [nan, 0, 0]\n[[shape]]\ntype = \"cube\"\nmaterial = \"m\"\n"), "5:", "not usable"),
            (
                &format!(
                    "{CAMERA}[materials.m]\nalbedo = [1, 1, 1]\n[[shape]]\ntype = \"cube\"\nmaterial = \"m\"\ntransform = {{ matrix = [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1], scale = 2 }}\n"
                ),
                "7:",
                "either `matrix`",
            ),
            (
                &format!(
                    "{CAMERA}[materials.m]\nalbedo = [1, 1, 1]\n[[shape]]\ntype = \"cube\"\nmaterial = \"m\"\ntransform = {{ rotate = {{ axis = [0, 0, 0], angle = 3 }} }}\n"
                ),
                "7:",
                "non-zero axis",
            ),
            (
                "[camera]\norigin = [0, 0, 5]\ntarget = [0, 0, 5]\nfov = 40\n[materials.m]\nalbedo = [1, 1, 1]\n[[shape]]\ntype = \"cube\"\nmaterial = \"m\"\n",
                "1:1",
                "looks at its own position",
            ),
        ];
        for (text, place, what) in cases {
            let e = err(text);
            assert!(e.place.starts_with(place) && e.to_string().contains(what), "{text}\n=> {e}");
            assert_eq!(e.path, Path::new("bad.toml"));
        }
    }
}
