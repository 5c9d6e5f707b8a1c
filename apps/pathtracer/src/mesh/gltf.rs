//! glTF 2.0 (`.gltf` with external or `data:` buffers, `.glb` with its binary chunk): the
//! default scene's node tree with its transforms, triangle primitives, each material's base
//! colour factor as albedo and emissive factor (times `KHR_materials_emissive_strength`) as
//! emitted radiance, and the first perspective camera. Textures are not read; primitives that
//! are not triangle lists are counted and left out.

use super::{InputError, LoadNotes, Mesh};
use glam::{Mat4, Vec3};
use std::path::Path;

#[derive(Debug, Clone)]
pub struct Gltf {
    /// Each triangle primitive, its node's world transform, and its material (an index into
    /// `materials`; `None`: glTF's default material).
    pub parts: Vec<(Mesh, Mat4, Option<usize>)>,
    pub materials: Vec<GltfMaterial>,
    pub camera: Option<GltfCamera>,
    pub notes: LoadNotes,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GltfMaterial {
    pub albedo: Vec3,
    pub emission: Vec3,
    pub two_sided: bool,
}

/// A perspective camera placed by its node: looking down the node's -z, y up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GltfCamera {
    pub origin: Vec3,
    pub target: Vec3,
    pub up: Vec3,
    /// Full vertical field of view.
    pub yfov_deg: f32,
}

pub fn load(path: &Path) -> Result<Gltf, InputError> {
    let bytes = std::fs::read(path).map_err(|e| InputError::new(path, "file", format!("cannot read: {e}"), "check the path"))?;
    parse(path, &bytes)
}

fn bad(path: &Path, place: impl Into<String>, message: impl Into<String>, help: impl Into<String>) -> InputError {
    InputError::new(path, place, message, help)
}

pub fn parse(path: &Path, bytes: &[u8]) -> Result<Gltf, InputError> {
    let doc = gltf::Gltf::from_slice_without_validation(bytes)
        .map_err(|e| bad(path, "file", format!("not valid glTF: {e}"), "re-export the file as glTF 2.0"))?;
    validate(path, doc.as_json())?;
    let mut buffers = Vec::new();
    for b in doc.buffers() {
        let place = format!("buffer {}", b.index());
        let data = match b.source() {
            gltf::buffer::Source::Bin => {
                doc.blob.clone().ok_or_else(|| bad(path, &place, "refers to a binary chunk the file lacks", "re-export as .glb"))?
            }
            gltf::buffer::Source::Uri(uri) => read_uri(path, &place, uri)?,
        };
        if data.len() < b.length() {
            return Err(bad(
                path,
                &place,
                format!("holds {} bytes, the file says {}", data.len(), b.length()),
                "the file is truncated; re-export it",
            ));
        }
        buffers.push(data);
    }
    let mut out = Gltf { parts: Vec::new(), materials: Vec::new(), camera: None, notes: LoadNotes::default() };
    for m in doc.materials() {
        let c = m.pbr_metallic_roughness().base_color_factor();
        let e = Vec3::from(m.emissive_factor()) * m.emissive_strength().unwrap_or(1.0);
        out.materials.push(GltfMaterial { albedo: Vec3::new(c[0], c[1], c[2]), emission: e, two_sided: m.double_sided() });
    }
    let scene = doc.default_scene().or_else(|| doc.scenes().next()).ok_or_else(|| bad(path, "scenes", "the file has no scene", "add a scene"))?;
    let mut stack: Vec<(gltf::Node, Mat4)> = scene.nodes().map(|n| (n, Mat4::IDENTITY)).collect();
    let mut visited = 0usize;
    while let Some((node, parent)) = stack.pop() {
        visited += 1;
        if visited > doc.nodes().len() * 64 + 1024 {
            return Err(bad(path, "nodes", "the node tree has a cycle", "make every node the child of at most one parent"));
        }
        let world = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
        if !world.is_finite() {
            return Err(bad(path, format!("node {}", node.index()), "its transform is not finite", "fix the node's matrix or TRS"));
        }
        if let (Some(cam), None) = (node.camera(), out.camera)
            && let gltf::camera::Projection::Perspective(p) = cam.projection()
        {
            out.camera = Some(GltfCamera {
                origin: world.transform_point3(Vec3::ZERO),
                target: world.transform_point3(Vec3::NEG_Z),
                up: world.transform_vector3(Vec3::Y),
                yfov_deg: p.yfov().to_degrees(),
            });
        }
        if let Some(mesh) = node.mesh() {
            for prim in mesh.primitives() {
                let place = format!("mesh {} primitive {}", mesh.index(), prim.index());
                if prim.mode() != gltf::mesh::Mode::Triangles {
                    out.notes.elements_skipped += 1;
                    continue;
                }
                let (positions, polygons) = read_primitive(path, &place, &prim, &buffers)?;
                let (m, notes) = Mesh::from_polygons(path, positions, &polygons).map_err(|mut e| {
                    e.place = format!("{place}, {}", e.place);
                    e
                })?;
                out.notes.degenerate_dropped += notes.degenerate_dropped;
                out.parts.push((m, world, prim.material().index()));
            }
        }
        stack.extend(node.children().map(|c| (c, world)));
    }
    if out.parts.is_empty() {
        return Err(bad(path, "scene", "no triangle primitives", "the file must hold at least one mesh with triangles"));
    }
    Ok(out)
}

/// The glTF schema's checks (every index in range, required fields present), each failure
/// named by its JSON path. `gltf-json` 1.4's own validation indexes the POSITION accessor
/// before checking it exists, so that index is checked first; nothing of `gltf`'s
/// document API is used before this has passed.
fn validate(path: &Path, root: &gltf::json::Root) -> Result<(), InputError> {
    use gltf::json::validation::Validate;
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            for (semantic, ix) in &prim.attributes {
                if ix.value() >= root.accessors.len() {
                    let name = match semantic {
                        gltf::json::validation::Checked::Valid(s) => s.to_string(),
                        gltf::json::validation::Checked::Invalid => "?".into(),
                    };
                    return Err(bad(
                        path,
                        format!("meshes[{m}].primitives[{p}].attributes[\"{name}\"]"),
                        format!("accessor {} does not exist (the file has {})", ix.value(), root.accessors.len()),
                        "the file is corrupt or truncated; re-export it",
                    ));
                }
            }
        }
    }
    let mut errors = Vec::new();
    root.validate(root, gltf::json::Path::new, &mut |at, e| errors.push((at(), e)));
    match errors.first() {
        None => Ok(()),
        Some((at, e)) => {
            let more = if errors.len() > 1 { format!(" (and {} more problems)", errors.len() - 1) } else { String::new() };
            let what = match e {
                gltf::json::validation::Error::IndexOutOfBounds => "refers to an element that does not exist",
                gltf::json::validation::Error::Invalid => "has an invalid value",
                gltf::json::validation::Error::Missing => "is required but missing",
                gltf::json::validation::Error::Oversize => "is larger than this machine can address",
                gltf::json::validation::Error::Unsupported => "names an extension kairos does not support",
            };
            Err(bad(
                path,
                at.to_string(),
                format!("{what}{more}"),
                "re-export the file as valid glTF 2.0 (the Khronos glTF validator names each problem)",
            ))
        }
    }
}

fn read_uri(path: &Path, place: &str, uri: &str) -> Result<Vec<u8>, InputError> {
    use base64::Engine as _;
    if let Some(rest) = uri.strip_prefix("data:") {
        let (_, data) = rest.split_once(";base64,").ok_or_else(|| bad(path, place, "a data URI that is not base64", "embed buffers as base64"))?;
        return base64::engine::general_purpose::STANDARD
            .decode(data)
            .map_err(|e| bad(path, place, format!("bad base64: {e}"), "re-export the file"));
    }
    let file = path.parent().unwrap_or(Path::new(".")).join(uri);
    std::fs::read(&file).map_err(|e| bad(path, place, format!("cannot read {}: {e}", file.display()), "keep the .bin beside the .gltf"))
}

/// Positions and triangles of one primitive, every accessor checked to lie inside its buffer.
fn read_primitive(path: &Path, place: &str, prim: &gltf::Primitive, buffers: &[Vec<u8>]) -> Result<(Vec<Vec3>, Vec<Vec<u32>>), InputError> {
    use gltf::accessor::{DataType, Dimensions};
    let pos = prim.get(&gltf::Semantic::Positions).ok_or_else(|| bad(path, place, "no POSITION attribute", "every primitive needs positions"))?;
    check_accessor(path, place, &pos, buffers)?;
    if (pos.data_type(), pos.dimensions()) != (DataType::F32, Dimensions::Vec3) {
        return Err(bad(
            path,
            format!("{place}, accessor {}", pos.index()),
            format!("POSITION is {:?} {:?}", pos.dimensions(), pos.data_type()),
            "glTF 2.0 stores positions as float VEC3",
        ));
    }
    if let Some(ix) = prim.indices() {
        check_accessor(path, place, &ix, buffers)?;
        if !matches!(ix.data_type(), DataType::U8 | DataType::U16 | DataType::U32) || ix.dimensions() != Dimensions::Scalar {
            return Err(bad(
                path,
                format!("{place}, accessor {}", ix.index()),
                format!("indices are {:?} {:?}", ix.dimensions(), ix.data_type()),
                "glTF 2.0 stores indices as unsigned byte, short or int SCALAR",
            ));
        }
    }
    let reader = prim.reader(|b| buffers.get(b.index()).map(|d| d.as_slice()));
    let positions: Vec<Vec3> = reader
        .read_positions()
        .ok_or_else(|| bad(path, place, "positions cannot be read", "store POSITION as float VEC3"))?
        .map(Vec3::from)
        .collect();
    let indices: Vec<u32> = match reader.read_indices() {
        Some(ix) => ix.into_u32().collect(),
        None => (0..positions.len() as u32).collect(),
    };
    if !indices.len().is_multiple_of(3) {
        return Err(bad(
            path,
            place,
            format!("{} indices is not a multiple of 3", indices.len()),
            "a triangle list needs three indices per triangle",
        ));
    }
    Ok((positions, indices.chunks(3).map(|c| c.to_vec()).collect()))
}

fn check_accessor(path: &Path, place: &str, a: &gltf::Accessor, buffers: &[Vec<u8>]) -> Result<(), InputError> {
    if a.sparse().is_some() {
        return Err(bad(path, place, format!("accessor {} is sparse", a.index()), "re-export without sparse accessors"));
    }
    let view = a.view().ok_or_else(|| bad(path, place, format!("accessor {} has no buffer view", a.index()), "re-export the file"))?;
    // gltf's reader computes `count - 1`: an empty accessor is refused here.
    if a.count() == 0 {
        return Err(bad(path, place, format!("accessor {} is empty", a.index()), "give the primitive vertices and indices, or remove it"));
    }
    let elem = a.size();
    let stride = view.stride().unwrap_or(elem);
    if stride < elem {
        return Err(bad(
            path,
            format!("{place}, buffer view {}", view.index()),
            format!("byteStride {stride} is less than accessor {}'s {elem}-byte elements", a.index()),
            "the file is corrupt; re-export it",
        ));
    }
    let past = || bad(path, place, format!("accessor {} reaches past its buffer", a.index()), "the file is truncated or corrupt; re-export it");
    // Every figure is the file's: sums and products are checked, not trusted to fit.
    let need = match a.count() {
        0 => Some(0),
        n => (n - 1).checked_mul(stride).and_then(|x| x.checked_add(elem)),
    };
    let end_in_view = need.and_then(|n| n.checked_add(a.offset())).ok_or_else(past)?;
    let view_end = view.offset().checked_add(view.length()).ok_or_else(past)?;
    let have = buffers.get(view.buffer().index()).map_or(0, |b| b.len());
    if end_in_view > view.length() || view_end > have {
        return Err(past());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use base64::Engine as _;

    /// A quad (two triangles, u16 indices) in a child node moved by +2 in x, a material, and a
    /// camera node at z = 5; `positions_count` lets a test make the accessor lie.
    fn document(uri: Option<&str>, positions_count: usize) -> (String, Vec<u8>) {
        let mut bin = Vec::new();
        for p in [[0f32, 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.]] {
            for c in p {
                bin.extend_from_slice(&c.to_le_bytes());
            }
        }
        for i in [0u16, 1, 2, 0, 2, 3] {
            bin.extend_from_slice(&i.to_le_bytes());
        }
        let buffer = match uri {
            Some(u) => format!(r#"{{"byteLength": {}, "uri": "{u}"}}"#, bin.len()),
            None => format!(r#"{{"byteLength": {}}}"#, bin.len()),
        };
        let json = format!(
            r#"{{"asset": {{"version": "2.0"}}, "scene": 0, "scenes": [{{"nodes": [0, 2]}}],
            "nodes": [{{"translation": [2, 0, 0], "children": [1]}}, {{"mesh": 0}}, {{"camera": 0, "translation": [0, 0, 5]}}],
            "cameras": [{{"type": "perspective", "perspective": {{"yfov": 0.7, "znear": 0.01}}}}],
            "materials": [{{"pbrMetallicRoughness": {{"baseColorFactor": [0.1, 0.2, 0.3, 1]}}, "emissiveFactor": [1, 1, 1],
                "extensions": {{"KHR_materials_emissive_strength": {{"emissiveStrength": 4}}}}, "doubleSided": true}}],
            "extensionsUsed": ["KHR_materials_emissive_strength"],
            "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}, "indices": 1, "material": 0}}]}}],
            "buffers": [{buffer}],
            "bufferViews": [{{"buffer": 0, "byteOffset": 0, "byteLength": 48}}, {{"buffer": 0, "byteOffset": 48, "byteLength": 12}}],
            "accessors": [{{"bufferView": 0, "componentType": 5126, "count": {positions_count}, "type": "VEC3", "min": [0,0,0], "max": [1,1,0]}},
                          {{"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"}}]}}"#
        );
        (json, bin)
    }

    fn glb(json: &str, bin: &[u8]) -> Vec<u8> {
        let mut j = json.as_bytes().to_vec();
        while !j.len().is_multiple_of(4) {
            j.push(b' ');
        }
        let mut b = bin.to_vec();
        while !b.len().is_multiple_of(4) {
            b.push(0);
        }
        let total = 12 + 8 + j.len() + 8 + b.len();
        let mut out = Vec::new();
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&(total as u32).to_le_bytes());
        out.extend_from_slice(&(j.len() as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&j);
        out.extend_from_slice(&(b.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&b);
        out
    }

    fn check(g: &Gltf) {
        assert_eq!(g.parts.len(), 1);
        let (mesh, world, mat) = &g.parts[0];
        assert_eq!(mesh.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(world.transform_point3(Vec3::ZERO), Vec3::new(2.0, 0.0, 0.0));
        assert_eq!(*mat, Some(0));
        assert_eq!(g.materials[0], GltfMaterial { albedo: Vec3::new(0.1, 0.2, 0.3), emission: Vec3::splat(4.0), two_sided: true });
        let c = g.camera.unwrap();
        assert_eq!((c.origin, c.target), (Vec3::new(0.0, 0.0, 5.0), Vec3::new(0.0, 0.0, 4.0)));
        assert!((c.yfov_deg - 0.7f32.to_degrees()).abs() < 1e-4);
    }

    #[test]
    fn reads_gltf_with_a_data_uri_and_glb() {
        let (_, bin) = document(None, 4);
        let uri = format!("data:application/octet-stream;base64,{}", base64::engine::general_purpose::STANDARD.encode(&bin));
        let (json, _) = document(Some(&uri), 4);
        check(&parse(Path::new("quad.gltf"), json.as_bytes()).unwrap());
        let (json, bin) = document(None, 4);
        check(&parse(Path::new("quad.glb"), &glb(&json, &bin)).unwrap());
    }

    /// gltf-json 1.4's validation indexed the POSITION accessor before checking it exists.
    #[test]
    fn an_accessor_that_does_not_exist_is_named_by_its_json_path() {
        let e = parse(Path::new("x.gltf"), br#"{"asset":{"version":"2.0"},"meshes":[{"primitives":[{"attributes":{"POSITION":7}}]}]}"#).unwrap_err();
        assert_eq!(e.place, "meshes[0].primitives[0].attributes[\"POSITION\"]", "{e}");
        assert!(e.message.contains("accessor 7 does not exist"), "{e}");
        let e = parse(Path::new("x.gltf"), br#"{"asset":{"version":"2.0"},"scenes":[{"nodes":[3]}]}"#).unwrap_err();
        assert!(e.place.starts_with("scenes[0].nodes[0]") && e.message.contains("does not exist"), "{e}");
    }

    /// Found by tests/readers_fuzz.rs: each of these panicked inside `gltf`'s reader.
    #[test]
    fn accessors_the_reader_cannot_read_are_refused() {
        let (json, bin) = document(None, 4);
        for (from, to, what) in [
            (r#""byteOffset": 0, "byteLength": 48}"#, r#""byteOffset": 0, "byteLength": 48, "byteStride": 4}"#, "byteStride 4"),
            (r#""componentType": 5123, "count": 6"#, r#""componentType": 5126, "count": 3"#, "indices are"),
            (r#""componentType": 5126, "count": 4, "type": "VEC3""#, r#""componentType": 5121, "count": 4, "type": "VEC3""#, "POSITION is"),
        ] {
            assert!(json.contains(from), "{from}");
            let e = parse(Path::new("bad.glb"), &glb(&json.replace(from, to), &bin)).unwrap_err();
            assert!(e.message.contains(what), "{to}: {e}");
        }
    }

    #[test]
    fn bad_files_are_named_not_panicked_on() {
        let (json, bin) = document(None, 4);
        let whole = glb(&json, &bin);
        for cut in [10, 40, whole.len() - 30, whole.len() - 1] {
            let e = parse(Path::new("cut.glb"), &whole[..cut]).unwrap_err();
            assert!(e.path == Path::new("cut.glb") && !e.message.is_empty(), "{e}");
        }
        let (json, bin) = document(None, 40);
        let e = parse(Path::new("lie.glb"), &glb(&json, &bin)).unwrap_err();
        assert!(e.to_string().contains("reaches past its buffer") || e.to_string().contains("not valid glTF"), "{e}");
        let (json, _) = document(Some("missing.bin"), 4);
        let e = parse(Path::new("ext.gltf"), json.as_bytes()).unwrap_err();
        assert!(e.place == "buffer 0" && e.message.contains("missing.bin"), "{e}");
        let e = parse(Path::new("junk.gltf"), b"{\"asset\": 3").unwrap_err();
        assert!(e.message.contains("not valid glTF"), "{e}");
        let (json, bin) = document(None, 4);
        let nan = {
            let mut b = bin.clone();
            b[4..8].copy_from_slice(&f32::NAN.to_le_bytes());
            b
        };
        let e = parse(Path::new("nan.glb"), &glb(&json, &nan)).unwrap_err();
        assert!(e.place.starts_with("mesh 0 primitive 0, vertex 0") && e.message.contains("not finite"), "{e}");
    }
}
