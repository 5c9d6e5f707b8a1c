//! The subset of Mitsuba 3's XML scene format that kairos renders the same way, so one file
//! renders in both (`scenes/cornell-box.xml`):
//!
//! - shapes `obj`, `ply` (`filename`; MTL files are ignored, as Mitsuba does), `rectangle`,
//!   `cube`, each with `to_world` and `flip_normals`; a bsdf child or `<ref id>`, and an
//!   `area` emitter child with `radiance`;
//! - bsdfs `diffuse` (`reflectance`, one-sided as in Mitsuba) and `twosided` around one;
//!   a shape without a bsdf gets Mitsuba's default, a one-sided diffuse of 0.5;
//! - the `perspective` sensor with `fov`, `fov_axis` (x or y) and `to_world`, its
//!   `independent` sampler's `sample_count` and `hdrfilm`'s `width`/`height` with a `box`
//!   rfilter (kairos filters with a box: another filter is rendered as box, with a warning);
//! - the `path` integrator's `max_depth` and `rr_depth`;
//! - a `constant` emitter (a uniform sky) with its `radiance` (default 1);
//! - transforms `translate`, `rotate`, `scale`, `matrix`, `lookat`, composed in order;
//! - `<default name value>` and `$name` substitution, overridable by the caller.
//!
//! Anything else is an error naming its line and column, never silently rendered otherwise.

use super::{Material, RenderDefaults, Scene, SceneBuilder};
use crate::camera::{Camera, FovAxis};
use crate::input_error::InputError;
use glam::{Mat4, Vec3};
use roxmltree::Node;
use std::collections::HashMap;
use std::path::Path;

/// Mitsuba's `diffuse` reflectance when none is given, and the bsdf of shapes without one.
const MITSUBA_DEFAULT_REFLECTANCE: f32 = 0.5;

pub fn load(path: &Path, defines: &[(String, String)]) -> Result<Scene, InputError> {
    let text = std::fs::read_to_string(path).map_err(|e| InputError::new(path, "file", format!("cannot read: {e}"), "check the path"))?;
    parse(path, &text, defines)
}

struct Cx<'a> {
    path: &'a Path,
    doc: &'a roxmltree::Document<'a>,
    vars: HashMap<String, String>,
    warnings: Vec<String>,
}

impl Cx<'_> {
    fn place(&self, n: Node) -> String {
        let p = self.doc.text_pos_at(n.range().start);
        format!("{}:{}", p.row, p.col)
    }
    fn err(&self, n: Node, message: impl Into<String>, help: impl Into<String>) -> InputError {
        InputError::new(self.path, self.place(n), message, help)
    }
    fn warn(&mut self, n: Node, message: String) {
        let w = format!("{}:{}: {message}", self.path.display(), self.place(n));
        self.warnings.push(w);
    }
    /// An attribute with `$name` references replaced.
    fn attr(&self, n: Node, name: &str) -> Result<Option<String>, InputError> {
        let Some(v) = n.attribute(name) else { return Ok(None) };
        let mut out = String::new();
        let mut rest = v;
        while let Some(i) = rest.find('$') {
            out.push_str(&rest[..i]);
            let after = &rest[i + 1..];
            let len = after.find(|c: char| !(c.is_ascii_alphanumeric() || c == '_')).unwrap_or(after.len());
            let key = &after[..len];
            let val = self.vars.get(key).ok_or_else(|| {
                self.err(
                    n,
                    format!("`${key}` is not defined"),
                    format!("add <default name=\"{key}\" value=\"...\"/> or define it on the command line"),
                )
            })?;
            out.push_str(val);
            rest = &after[len..];
        }
        out.push_str(rest);
        Ok(Some(out))
    }
    fn need(&self, n: Node, name: &str) -> Result<String, InputError> {
        self.attr(n, name)?.ok_or_else(|| self.err(n, format!("<{}> lacks `{name}`", n.tag_name().name()), format!("add {name}=\"...\"")))
    }
    fn numbers(&self, n: Node, s: &str) -> Result<Vec<f32>, InputError> {
        s.split(|c: char| c == ',' || c.is_whitespace())
            .filter(|w| !w.is_empty())
            .map(|w| {
                w.parse::<f32>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| self.err(n, format!("`{w}` is not a finite number"), "write numbers such as 0.5 or 1e-3"))
            })
            .collect()
    }
    fn float(&self, n: Node) -> Result<f32, InputError> {
        let v = self.need(n, "value")?;
        match self.numbers(n, &v)?.as_slice() {
            [x] => Ok(*x),
            _ => Err(self.err(n, format!("`{v}` is not one number"), "write value=\"NUMBER\"")),
        }
    }
    fn integer(&self, n: Node) -> Result<i64, InputError> {
        let v = self.need(n, "value")?;
        v.trim().parse().map_err(|_| self.err(n, format!("`{v}` is not an integer"), "write value=\"INTEGER\""))
    }
    fn boolean(&self, n: Node) -> Result<bool, InputError> {
        match self.need(n, "value")?.trim() {
            "true" => Ok(true),
            "false" => Ok(false),
            v => Err(self.err(n, format!("`{v}` is not a boolean"), "write value=\"true\" or value=\"false\"")),
        }
    }
    /// `<rgb value="r, g, b">` or one number for all three; `<float>` also does.
    fn colour(&self, n: Node) -> Result<Vec3, InputError> {
        match n.tag_name().name() {
            "rgb" | "float" => {
                let v = self.need(n, "value")?;
                match self.numbers(n, &v)?.as_slice() {
                    [x] => Ok(Vec3::splat(*x)),
                    [r, g, b] => Ok(Vec3::new(*r, *g, *b)),
                    _ => Err(self.err(n, format!("`{v}` is not a colour"), "write value=\"r, g, b\"")),
                }
            }
            other => {
                Err(self.err(n, format!("<{other}> colours are not supported"), "use <rgb name=\"...\" value=\"r, g, b\"/> (kairos renders RGB)"))
            }
        }
    }
    /// x, y, z from attributes or from `value="x, y, z"`.
    fn xyz(&self, n: Node, default: f32) -> Result<Vec3, InputError> {
        if let Some(v) = self.attr(n, "value")? {
            return match self.numbers(n, &v)?.as_slice() {
                [x] => Ok(Vec3::splat(*x)),
                [x, y, z] => Ok(Vec3::new(*x, *y, *z)),
                _ => Err(self.err(n, format!("`{v}` is not three numbers"), "write value=\"x, y, z\"")),
            };
        }
        let mut out = [default; 3];
        for (c, name) in out.iter_mut().zip(["x", "y", "z"]) {
            if let Some(v) = self.attr(n, name)? {
                *c = match self.numbers(n, &v)?.as_slice() {
                    [x] => *x,
                    _ => return Err(self.err(n, format!("{name}=\"{v}\" is not a number"), "write one number")),
                };
            }
        }
        Ok(Vec3::from(out))
    }
    fn point(&self, n: Node, name: &str) -> Result<Vec3, InputError> {
        let v = self.need(n, name)?;
        match self.numbers(n, &v)?.as_slice() {
            [x, y, z] => Ok(Vec3::new(*x, *y, *z)),
            _ => Err(self.err(n, format!("{name}=\"{v}\" is not a point"), "write three numbers: \"x, y, z\"")),
        }
    }

    fn transform(&self, t: Node) -> Result<Mat4, InputError> {
        let mut m = Mat4::IDENTITY;
        for op in elements(t) {
            let step = match op.tag_name().name() {
                "translate" => Mat4::from_translation(self.xyz(op, 0.0)?),
                "scale" => Mat4::from_scale(self.xyz(op, 1.0)?),
                "rotate" => {
                    let axis = self.xyz(op, 0.0)?;
                    let angle = self.attr(op, "angle")?.map(|a| self.numbers(op, &a)).transpose()?;
                    let [angle] = angle.as_deref().unwrap_or(&[]) else {
                        return Err(self.err(op, "<rotate> needs one `angle` in degrees", "write <rotate x=\"1\" angle=\"90\"/>"));
                    };
                    if axis.length_squared() == 0.0 {
                        return Err(self.err(op, "<rotate> has a zero axis", "give x, y and/or z"));
                    }
                    Mat4::from_axis_angle(axis.normalize(), angle.to_radians())
                }
                "matrix" => {
                    let v = self.need(op, "value")?;
                    let a = self.numbers(op, &v)?;
                    let a: [f32; 16] = a.try_into().map_err(|_| self.err(op, "<matrix> needs 16 numbers", "write the 4x4 matrix row by row"))?;
                    Mat4::from_cols_array(&a).transpose()
                }
                "lookat" => {
                    let (o, target) = (self.point(op, "origin")?, self.point(op, "target")?);
                    let up = match self.attr(op, "up")? {
                        Some(_) => self.point(op, "up")?,
                        None => Vec3::Y,
                    };
                    let d = (target - o).normalize_or_zero();
                    let left = up.normalize_or_zero().cross(d).normalize_or_zero();
                    if d == Vec3::ZERO || left == Vec3::ZERO {
                        return Err(self.err(op, "<lookat> has a zero view direction or `up` along it", "move target or change up"));
                    }
                    let new_up = d.cross(left);
                    Mat4::from_cols(left.extend(0.0), new_up.extend(0.0), d.extend(0.0), o.extend(1.0))
                }
                other => {
                    return Err(self.err(op, format!("<{other}> is not a transform kairos reads"), "use translate, rotate, scale, matrix or lookat"));
                }
            };
            m = step * m;
        }
        Ok(m)
    }

    /// A bsdf element as (albedo, two-sided).
    fn bsdf(&self, n: Node) -> Result<(Vec3, bool), InputError> {
        let ty = self.need(n, "type")?;
        match ty.as_str() {
            "diffuse" => {
                let mut rho = Vec3::splat(MITSUBA_DEFAULT_REFLECTANCE);
                for p in elements(n) {
                    match (p.tag_name().name(), p.attribute("name")) {
                        (_, Some("reflectance")) => rho = self.colour(p)?,
                        (tag, name) => {
                            return Err(self.err(
                                p,
                                format!("<{tag} name=\"{}\"> is not a property of diffuse that kairos reads", name.unwrap_or("")),
                                "diffuse takes <rgb name=\"reflectance\" value=\"r, g, b\"/>",
                            ));
                        }
                    }
                }
                Ok((rho, false))
            }
            "twosided" => {
                let inner: Vec<Node> = elements(n).collect();
                match inner.as_slice() {
                    [b] if b.tag_name().name() == "bsdf" => Ok((self.bsdf(*b)?.0, true)),
                    _ => Err(self.err(n, "twosided needs exactly one inner bsdf", "wrap one <bsdf type=\"diffuse\"> in it")),
                }
            }
            other => Err(self.err(
                n,
                format!("bsdf type `{other}` is not supported"),
                "kairos renders Lambertian surfaces: use diffuse, or twosided around diffuse",
            )),
        }
    }
}

/// Element children (text and comments skipped).
fn elements<'a, 'i>(n: Node<'a, 'i>) -> impl Iterator<Item = Node<'a, 'i>> {
    n.children().filter(|c| c.is_element())
}

pub fn parse(path: &Path, text: &str, defines: &[(String, String)]) -> Result<Scene, InputError> {
    let doc = roxmltree::Document::parse(text).map_err(|e| {
        let p = e.pos();
        InputError::new(path, format!("{}:{}", p.row, p.col), format!("not well-formed XML: {e}"), "fix the XML syntax")
    })?;
    let root = doc.root_element();
    let mut cx = Cx { path, doc: &doc, vars: HashMap::new(), warnings: Vec::new() };
    if root.tag_name().name() != "scene" {
        return Err(cx.err(
            root,
            format!("the root element is <{}>", root.tag_name().name()),
            "a Mitsuba scene starts with <scene version=\"3.0.0\">",
        ));
    }
    for d in elements(root).filter(|d| d.tag_name().name() == "default") {
        let (k, v) = (cx.need(d, "name")?, cx.need(d, "value")?);
        cx.vars.insert(k, v);
    }
    for (k, v) in defines {
        cx.vars.insert(k.clone(), v.clone());
    }
    let mut named_bsdfs: HashMap<String, (Vec3, bool)> = HashMap::new();
    let mut b = SceneBuilder::default();
    let mut defaults = RenderDefaults::default();
    let mut camera = None;
    let mut environment = None;
    let dir = path.parent().unwrap_or(Path::new("."));
    for n in elements(root) {
        match n.tag_name().name() {
            "default" => {}
            "bsdf" => {
                let id = cx.need(n, "id")?;
                let bsdf = cx.bsdf(n)?;
                named_bsdfs.insert(id, bsdf);
            }
            "integrator" => {
                let ty = cx.need(n, "type")?;
                if ty != "path" {
                    return Err(cx.err(n, format!("integrator `{ty}` is not supported"), "kairos is a path tracer: use <integrator type=\"path\">"));
                }
                for p in elements(n) {
                    match p.attribute("name") {
                        Some("max_depth") => {
                            defaults.max_depth =
                                Some(i32::try_from(cx.integer(p)?).map_err(|_| cx.err(p, "max_depth out of range", "use -1 or a depth"))?)
                        }
                        Some("rr_depth") => {
                            defaults.rr_depth =
                                Some(u32::try_from(cx.integer(p)?).map_err(|_| cx.err(p, "rr_depth must be positive", "use 5, Mitsuba's default"))?)
                        }
                        Some("hide_emitters") if !cx.boolean(p)? => {}
                        other => {
                            return Err(cx.err(
                                p,
                                format!("integrator property `{}` is not supported", other.unwrap_or("")),
                                "path takes max_depth and rr_depth",
                            ));
                        }
                    }
                }
            }
            "emitter" => {
                let ty = cx.need(n, "type")?;
                if ty != "constant" {
                    return Err(cx.err(
                        n,
                        format!("emitter `{ty}` is not supported at the top level"),
                        "use <emitter type=\"constant\">, or an area emitter inside a shape",
                    ));
                }
                if environment.is_some() {
                    return Err(cx.err(n, "a second constant emitter", "give the scene one constant emitter (add the radiances)"));
                }
                let mut radiance = Vec3::ONE;
                for p in elements(n) {
                    match p.attribute("name") {
                        Some("radiance") => radiance = cx.colour(p)?,
                        other => {
                            return Err(cx.err(
                                p,
                                format!("constant emitter property `{}` is not supported", other.unwrap_or("")),
                                "constant takes <rgb name=\"radiance\" value=\"r, g, b\"/>",
                            ));
                        }
                    }
                }
                if radiance.min_element() < 0.0 {
                    return Err(cx.err(n, format!("radiance {radiance} is negative"), "give non-negative radiance"));
                }
                environment = Some(radiance);
            }
            "sensor" => camera = Some(sensor(&mut cx, n, &mut defaults)?),
            "shape" => shape(&mut cx, n, &mut b, &named_bsdfs, dir)?,
            other => {
                return Err(cx.err(
                    n,
                    format!("<{other}> is not in the subset kairos reads"),
                    "see the list at the top of src/scene/mitsuba.rs; area emitters go inside shapes",
                ));
            }
        }
    }
    let Some((origin, target, up, fov, axis)) = camera else {
        return Err(InputError::new(path, "scene", "no <sensor>", "add <sensor type=\"perspective\"> with a lookat to_world"));
    };
    let (w, h) = defaults.resolution.unwrap_or((768, 576));
    let camera = Camera::look_at(origin, target, up, fov, axis, w, h)
        .map_err(|e| InputError::new(path, "sensor", format!("camera: {e}"), "fix the sensor"))?;
    let mut scene = b.finish(path, camera, defaults)?;
    scene.lights.environment = environment.unwrap_or(Vec3::ZERO);
    scene.warnings.splice(0..0, cx.warnings);
    Ok(scene)
}

type SensorDesc = (Vec3, Vec3, Vec3, f32, FovAxis);

fn sensor(cx: &mut Cx, n: Node, defaults: &mut RenderDefaults) -> Result<SensorDesc, InputError> {
    let ty = cx.need(n, "type")?;
    if ty != "perspective" {
        return Err(cx.err(n, format!("sensor `{ty}` is not supported"), "use <sensor type=\"perspective\">"));
    }
    let (mut fov, mut axis, mut to_world) = (None, FovAxis::X, Mat4::IDENTITY);
    let (mut width, mut height) = (768u32, 576u32);
    for p in elements(n) {
        match (p.tag_name().name(), p.attribute("name")) {
            ("float", Some("fov")) => fov = Some(cx.float(p)?),
            ("string", Some("fov_axis")) => {
                axis = match cx.need(p, "value")?.as_str() {
                    "x" => FovAxis::X,
                    "y" => FovAxis::Y,
                    v => return Err(cx.err(p, format!("fov_axis `{v}` is not supported"), "use x or y")),
                }
            }
            ("transform", Some("to_world")) => to_world = cx.transform(p)?,
            ("float", Some("near_clip" | "far_clip")) => {}
            ("sampler", _) => {
                for q in elements(p) {
                    match q.attribute("name") {
                        Some("sample_count") => {
                            defaults.spp =
                                Some(u32::try_from(cx.integer(q)?).map_err(|_| cx.err(q, "sample_count out of range", "use a positive count"))?)
                        }
                        Some("seed") => {}
                        other => cx.warn(q, format!("sampler property `{}` ignored", other.unwrap_or(""))),
                    }
                }
            }
            ("film", _) => {
                let mut boxed = false;
                for q in elements(p) {
                    match (q.tag_name().name(), q.attribute("name")) {
                        ("integer", Some("width")) => {
                            width = u32::try_from(cx.integer(q)?).map_err(|_| cx.err(q, "bad width", "use a positive width"))?
                        }
                        ("integer", Some("height")) => {
                            height = u32::try_from(cx.integer(q)?).map_err(|_| cx.err(q, "bad height", "use a positive height"))?
                        }
                        ("rfilter", _) => boxed = cx.need(q, "type")? == "box",
                        ("string", Some("pixel_format" | "component_format" | "file_format")) => {}
                        (tag, name) => cx.warn(q, format!("film property <{tag} name=\"{}\"> ignored", name.unwrap_or(""))),
                    }
                }
                if !boxed {
                    cx.warn(p, "kairos filters pixels with a box; add <rfilter type=\"box\"/> for Mitsuba to render the same image".into());
                }
            }
            (tag, name) => {
                return Err(cx.err(
                    p,
                    format!("sensor property <{tag} name=\"{}\"> is not supported", name.unwrap_or("")),
                    "perspective takes fov, fov_axis, to_world, a sampler and a film",
                ));
            }
        }
    }
    defaults.resolution = Some((width, height));
    let fov = fov.ok_or_else(|| cx.err(n, "the sensor has no fov", "add <float name=\"fov\" value=\"40\"/>"))?;
    let origin = to_world.transform_point3(Vec3::ZERO);
    Ok((origin, to_world.transform_point3(Vec3::Z), to_world.transform_vector3(Vec3::Y), fov, axis))
}

fn shape(cx: &mut Cx, n: Node, b: &mut SceneBuilder, named: &HashMap<String, (Vec3, bool)>, dir: &Path) -> Result<(), InputError> {
    let ty = cx.need(n, "type")?;
    let (mut to_world, mut flip, mut file, mut bsdf, mut emission) = (Mat4::IDENTITY, false, None, None, Vec3::ZERO);
    for p in elements(n) {
        match (p.tag_name().name(), p.attribute("name")) {
            ("transform", Some("to_world")) => to_world = cx.transform(p)?,
            ("boolean", Some("flip_normals")) => flip = cx.boolean(p)?,
            ("boolean", Some("face_normals")) => {
                if !cx.boolean(p)? {
                    cx.warn(p, "kairos shades with face normals; set face_normals=true for Mitsuba to render the same image".into());
                }
            }
            ("string", Some("filename")) => file = Some(dir.join(cx.need(p, "value")?)),
            ("bsdf", _) => bsdf = Some(cx.bsdf(p)?),
            ("ref", _) => {
                let id = cx.need(p, "id")?;
                bsdf = Some(
                    *named
                        .get(&id)
                        .ok_or_else(|| cx.err(p, format!("no bsdf has id `{id}`"), "define <bsdf id=\"...\"> before the shapes that use it"))?,
                );
            }
            ("emitter", _) => {
                let et = cx.need(p, "type")?;
                if et != "area" {
                    return Err(cx.err(p, format!("emitter `{et}` is not supported"), "kairos lights scenes with area emitters on shapes"));
                }
                emission = Vec3::splat(1.0);
                for q in elements(p) {
                    match q.attribute("name") {
                        Some("radiance") => emission = cx.colour(q)?,
                        other => return Err(cx.err(q, format!("area property `{}` is not supported", other.unwrap_or("")), "area takes radiance")),
                    }
                }
            }
            (tag, name) => {
                return Err(cx.err(
                    p,
                    format!("shape property <{tag} name=\"{}\"> is not supported", name.unwrap_or("")),
                    "see the subset at the top of src/scene/mitsuba.rs",
                ));
            }
        }
    }
    // Mitsuba gives a shape without a bsdf (an emitter's too) a one-sided diffuse of 0.5.
    let (albedo, two_sided) = bsdf.unwrap_or((Vec3::splat(MITSUBA_DEFAULT_REFLECTANCE), false));
    let place = cx.place(n);
    let m = b.material(Material { albedo, emission, two_sided }, cx.path, &place)?;
    b.flip_winding = flip;
    let added = match (ty.as_str(), file) {
        ("rectangle", None) => b.add_mesh(&super::shapes::rectangle(), to_world, |_| m, cx.path, &place),
        ("cube", None) => b.add_mesh(&super::shapes::cube(), to_world, |_| m, cx.path, &place),
        ("obj" | "ply", Some(f)) => b.add_file(&f, to_world, Some(m), cx.path, &place),
        ("obj" | "ply", None) => Err(cx.err(n, format!("{ty} shape without a filename"), "add <string name=\"filename\" value=\"...\"/>")),
        (other, _) => Err(cx.err(n, format!("shape type `{other}` is not supported"), "use obj, ply, rectangle or cube")),
    };
    b.flip_winding = false;
    added
}

#[cfg(test)]
mod tests {
    use super::*;

    const SENSOR: &str = r#"<sensor type="perspective"><float name="fov" value="$fov"/>
        <transform name="to_world"><lookat origin="0, 0, 5" target="0, 0, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="9"/></sampler>
        <film type="hdrfilm"><integer name="width" value="40"/><integer name="height" value="20"/><rfilter type="box"/></film></sensor>"#;

    fn scene(body: &str) -> String {
        format!("<scene version=\"3.0.0\"><default name=\"fov\" value=\"45\"/>{SENSOR}{body}</scene>")
    }

    fn err(text: &str) -> InputError {
        match parse(Path::new("bad.xml"), text, &[]) {
            Ok(_) => panic!("accepted: {text}"),
            Err(e) => e,
        }
    }

    #[test]
    fn reads_the_subset() {
        let body = r#"<integrator type="path"><integer name="max_depth" value="-1"/><integer name="rr_depth" value="3"/></integrator>
            <bsdf type="twosided" id="w"><bsdf type="diffuse"><rgb name="reflectance" value="0.2, 0.3, 0.4"/></bsdf></bsdf>
            <shape type="rectangle"><ref id="w"/><transform name="to_world"><scale value="2"/><translate z="-1"/></transform></shape>
            <shape type="rectangle"><boolean name="flip_normals" value="true"/>
                <emitter type="area"><rgb name="radiance" value="5"/></emitter></shape>"#;
        let s = parse(Path::new("ok.xml"), &scene(body), &[("fov".into(), "30".into())]).unwrap();
        assert_eq!(s.defaults, RenderDefaults { resolution: Some((40, 20)), spp: Some(9), max_depth: Some(-1), rr_depth: Some(3) });
        assert_eq!(s.mesh.triangles.len(), 4);
        let wall = s.materials[s.material_of[0] as usize];
        assert_eq!(wall, Material { albedo: Vec3::new(0.2, 0.3, 0.4), emission: Vec3::ZERO, two_sided: true });
        // The emitter has no bsdf: Mitsuba's default one-sided diffuse 0.5; flipped, it faces -z.
        let lamp = s.materials[s.material_of[2] as usize];
        assert_eq!(lamp, Material { albedo: Vec3::splat(0.5), emission: Vec3::splat(5.0), two_sided: false });
        assert!((s.normal(2) - Vec3::NEG_Z).length() < 1e-6);
        assert!((s.camera.direction(20.0, 10.0) - Vec3::NEG_Z).length() < 1e-6);
        // fov 30 from the caller, not the file's 45: the left edge is tan(15°) off the axis.
        let left = s.camera.direction(0.0, 10.0);
        assert!((left.x / left.z - 15f32.to_radians().tan()).abs() < 1e-5, "{left}");
    }

    #[test]
    fn warns_where_it_renders_otherwise() {
        let text = scene(r#"<shape type="cube"><boolean name="face_normals" value="false"/></shape>"#).replace("<rfilter type=\"box\"/>", "");
        let s = parse(Path::new("w.xml"), &text, &[]).unwrap();
        assert_eq!(s.warnings.len(), 2, "{:?}", s.warnings);
        assert!(s.warnings.iter().any(|w| w.contains("box")) && s.warnings.iter().any(|w| w.contains("face normals")));
    }

    #[test]
    fn a_constant_emitter_lights_the_scene() {
        let s = parse(Path::new("c.xml"), &scene("<shape type=\"cube\"/><emitter type=\"constant\"/>"), &[]).unwrap();
        assert_eq!(s.lights.environment, Vec3::ONE, "Mitsuba's default radiance is 1");
        let text = scene("<shape type=\"cube\"/><emitter type=\"constant\"><rgb name=\"radiance\" value=\"0.5, 1, 2\"/></emitter>");
        assert_eq!(parse(Path::new("c.xml"), &text, &[]).unwrap().lights.environment, Vec3::new(0.5, 1.0, 2.0));
        assert_eq!(parse(Path::new("c.xml"), &scene("<shape type=\"cube\"/>"), &[]).unwrap().lights.environment, Vec3::ZERO);
    }

    #[test]
    fn bad_scenes_name_line_and_column() {
        let cases = [
            ("<scene><shape type=\"cube\"></scene>".to_string(), "1:", "not well-formed"),
            ("<world/>".to_string(), "1:1", "root element"),
            (scene("<shape type=\"sphere\"/>"), "", "`sphere` is not supported"),
            (scene("<shape type=\"cube\"><bsdf type=\"conductor\"/></shape>"), "", "`conductor` is not supported"),
            (scene("<shape type=\"cube\"><ref id=\"gold\"/></shape>"), "", "no bsdf has id `gold`"),
            (scene("<shape type=\"obj\"><string name=\"filename\" value=\"gone.obj\"/></shape>"), "", "does not exist"),
            (scene("<shape type=\"ply\"/>"), "", "without a filename"),
            (scene("<shape type=\"cube\"><emitter type=\"point\"/></shape>"), "", "`point` is not supported"),
            (scene("<emitter type=\"envmap\"/>"), "", "`envmap` is not supported"),
            (scene("<emitter type=\"constant\"/><emitter type=\"constant\"/>"), "", "a second constant emitter"),
            (scene("<emitter type=\"constant\"><rgb name=\"radiance\" value=\"-1\"/></emitter>"), "", "negative"),
            (scene("<emitter type=\"constant\"><float name=\"scale\" value=\"2\"/></emitter>"), "", "`scale` is not supported"),
            (scene("<bogus/>"), "", "not in the subset"),
            (scene("<integrator type=\"volpath\"/>"), "", "`volpath` is not supported"),
            (scene("<shape type=\"cube\"><transform name=\"to_world\"><rotate angle=\"3\"/></transform></shape>"), "", "zero axis"),
            (scene("<shape type=\"cube\"><transform name=\"to_world\"><scale value=\"1, nan, 1\"/></transform></shape>"), "", "not a finite number"),
            (scene("<shape type=\"cube\"><transform name=\"to_world\"><scale value=\"0\"/></transform></shape>"), "whole file", "no triangles"),
            (scene("<shape type=\"cube\"><spectrum name=\"x\" value=\"1\"/></shape>"), "", "not supported"),
            (scene("<shape type=\"cube\"><bsdf type=\"diffuse\"><spectrum name=\"reflectance\" value=\"400:1\"/></bsdf></shape>"), "", "use <rgb"),
            (scene("").replace("$fov", "$zoom"), "1:", "`$zoom` is not defined"),
            ("<scene version=\"3.0.0\"><shape type=\"cube\"/></scene>".to_string(), "scene", "no <sensor>"),
        ];
        for (text, place, what) in cases {
            let e = err(&text);
            assert!(e.place.starts_with(place) && e.to_string().contains(what), "{text}\n=> {e}");
            if place.is_empty() {
                assert!(e.place.contains(':'), "line:column expected: {e}");
            }
        }
    }
}
