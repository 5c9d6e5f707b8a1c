//! Wavefront OBJ with its MTL libraries: `v`, `f` (any of `v`, `v/vt`, `v/vt/vn`, `v//vn`,
//! negative indices counting back), `usemtl`, `mtllib`; from MTL, `newmtl`, `Kd` and `Ke`.
//! Texture coordinates, normals, groups and smoothing are read past (shading is flat, as
//! Mitsuba's `face_normals`); lines and points are counted and left out.

use super::{InputError, LoadNotes, Mesh};
use glam::Vec3;
use std::path::{Path, PathBuf};

/// An OBJ file's triangles and the MTL materials its faces name.
#[derive(Debug, Clone)]
pub struct Obj {
    pub mesh: Mesh,
    /// Per triangle, an index into `materials` (0 when the file names none: `None`).
    pub material_of: Vec<u16>,
    /// Material names in first-use order, with what the MTL files say of them (`None`: no
    /// library defines it).
    pub materials: Vec<(Option<String>, Option<MtlMaterial>)>,
    pub notes: LoadNotes,
}

/// What an MTL `newmtl` block gives: diffuse reflectance and emitted radiance.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MtlMaterial {
    pub kd: Vec3,
    pub ke: Vec3,
}

/// Reads `path` and the MTL libraries it names (relative to it).
pub fn load(path: &Path) -> Result<Obj, InputError> {
    let text = read_text(path)?;
    parse(path, &text, &|lib| {
        let p = path.parent().unwrap_or(Path::new(".")).join(lib);
        read_text(&p).map(|t| (p, t))
    })
}

fn read_text(path: &Path) -> Result<String, InputError> {
    let bytes = std::fs::read(path).map_err(|e| InputError::new(path, "file", format!("cannot read: {e}"), "check the path"))?;
    String::from_utf8(bytes).map_err(|e| {
        InputError::new(path, format!("byte {}", e.utf8_error().valid_up_to()), "not UTF-8 text", "OBJ and MTL files are text; re-export the file")
    })
}

type LibReader<'a> = dyn Fn(&str) -> Result<(PathBuf, String), InputError> + 'a;

/// Parses OBJ text; `read_lib` reads an MTL library named by `mtllib`.
pub fn parse(path: &Path, text: &str, read_lib: &LibReader) -> Result<Obj, InputError> {
    let mut positions = Vec::new();
    let mut polygons: Vec<Vec<u32>> = Vec::new();
    let mut tags = Vec::new();
    let mut names: Vec<Option<String>> = vec![None];
    let mut current = 0u16;
    let mut library = std::collections::HashMap::new();
    let mut notes = LoadNotes::default();
    for (n, raw) in text.lines().enumerate() {
        let line_no = n + 1;
        let line = raw.split('#').next().unwrap_or("").trim();
        let mut words = line.split_whitespace();
        let Some(keyword) = words.next() else { continue };
        let at = || format!("line {line_no}");
        match keyword {
            "v" => positions.push(parse_vec3(path, line_no, words, "v x y z")?),
            "f" => {
                let mut poly = Vec::new();
                for w in words {
                    let first = w.split('/').next().unwrap_or("");
                    let i: i64 = first.parse().map_err(|_| {
                        InputError::new(path, at(), format!("`{w}` is not a vertex reference"), "write face corners as v, v/vt, v/vt/vn or v//vn")
                    })?;
                    let resolved = if i > 0 { i - 1 } else { positions.len() as i64 + i };
                    if i == 0 || resolved < 0 || resolved >= positions.len() as i64 {
                        return Err(InputError::new(
                            path,
                            at(),
                            format!("vertex {i} does not exist ({} vertices so far)", positions.len()),
                            "OBJ indices start at 1 and may only refer to vertices already defined",
                        ));
                    }
                    poly.push(resolved as u32);
                }
                if poly.len() < 3 {
                    return Err(InputError::new(path, at(), format!("a face with {} corners", poly.len()), "faces need at least three vertices"));
                }
                polygons.push(poly);
                tags.push(current);
            }
            "usemtl" => {
                let name = words.collect::<Vec<_>>().join(" ");
                current = match names.iter().position(|m| m.as_deref() == Some(name.as_str())) {
                    Some(i) => i as u16,
                    None => {
                        names.push(Some(name));
                        u16::try_from(names.len() - 1).map_err(|_| InputError::new(path, at(), "more than 65535 materials", "merge materials"))?
                    }
                };
            }
            "mtllib" => {
                for lib in words {
                    let (lib_path, lib_text) = read_lib(lib)?;
                    parse_mtl(&lib_path, &lib_text, &mut library)?;
                }
            }
            "l" | "p" => notes.elements_skipped += 1,
            _ => {}
        }
    }
    if polygons.is_empty() {
        return Err(InputError::new(path, "whole file", "no faces (`f` lines)", "an OBJ scene needs triangles or polygons"));
    }
    let (mesh, material_of, more) = Mesh::from_tagged_polygons(path, positions, &polygons, &tags)?;
    notes.degenerate_dropped = more.degenerate_dropped;
    notes.polygons_split = more.polygons_split;
    let materials = names
        .into_iter()
        .map(|n| {
            let m = n.as_ref().and_then(|n| library.get(n).copied());
            (n, m)
        })
        .collect();
    Ok(Obj { mesh, material_of, materials, notes })
}

fn parse_vec3<'a>(path: &Path, line_no: usize, mut words: impl Iterator<Item = &'a str>, form: &str) -> Result<Vec3, InputError> {
    let mut v = [0.0f32; 3];
    for c in &mut v {
        let w = words.next().ok_or_else(|| InputError::new(path, format!("line {line_no}"), "too few numbers", format!("write `{form}`")))?;
        *c = w.parse().map_err(|_| InputError::new(path, format!("line {line_no}"), format!("`{w}` is not a number"), format!("write `{form}`")))?;
        if !c.is_finite() {
            return Err(InputError::new(path, format!("line {line_no}"), format!("`{w}` is not finite"), "replace NaN or infinite values"));
        }
    }
    Ok(Vec3::from(v))
}

fn parse_mtl(path: &Path, text: &str, into: &mut std::collections::HashMap<String, MtlMaterial>) -> Result<(), InputError> {
    let mut current: Option<String> = None;
    for (n, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        let mut words = line.split_whitespace();
        let Some(keyword) = words.next() else { continue };
        match keyword {
            "newmtl" => {
                let name = words.collect::<Vec<_>>().join(" ");
                into.entry(name.clone()).or_default();
                current = Some(name);
            }
            "Kd" | "Ke" => {
                let Some(name) = &current else {
                    return Err(InputError::new(
                        path,
                        format!("line {}", n + 1),
                        format!("`{keyword}` before any `newmtl`"),
                        "start each material with `newmtl NAME`",
                    ));
                };
                let v = parse_vec3(path, n + 1, words, &format!("{keyword} r g b"))?;
                let m = into.get_mut(name).expect("entry made at newmtl");
                if keyword == "Kd" {
                    m.kd = v;
                } else {
                    m.ke = v;
                }
            }
            _ => {}
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn no_libs(_: &str) -> Result<(PathBuf, String), InputError> {
        Err(InputError::new(Path::new("lib.mtl"), "file", "absent", "none"))
    }

    #[test]
    fn reads_faces_materials_and_negative_indices() {
        let mtl = "newmtl red\nKd 0.8 0.1 0.1\nnewmtl lamp\nKd 0 0 0\nKe 5 5 5\n";
        let obj = "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl red\nf 1/1/1 2/2/2 3/3/3 4/4/4\nusemtl lamp\nf -4//1 -2//1 -1//1\n";
        let libs = |name: &str| Ok((PathBuf::from(name), mtl.to_string()));
        let o = parse(Path::new("t.obj"), obj, &libs).unwrap();
        assert_eq!(o.mesh.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 2, 3]]);
        assert_eq!(o.material_of, vec![1, 1, 2]);
        assert_eq!(o.materials[1].1.unwrap().kd, Vec3::new(0.8, 0.1, 0.1));
        assert_eq!(o.materials[2].1.unwrap().ke, Vec3::splat(5.0));
        assert_eq!(o.notes.polygons_split, 1);
    }

    #[test]
    fn bad_files_name_the_line() {
        for (text, line, what) in [
            ("v 0 0 0\nv 1 zero 0\n", "line 2", "not a number"),
            ("v 0 0\n", "line 1", "too few"),
            ("v 0 0 nan\n", "line 1", "not finite"),
            ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 4\n", "line 4", "does not exist"),
            ("v 0 0 0\nv 1 0 0\nf 1 2\n", "line 3", "corners"),
            ("v 0 0 0\nf 1 x 2\n", "line 2", "vertex reference"),
            ("v 0 0 0\n", "whole file", "no faces"),
            ("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n", "whole file", "no triangle with an area"),
        ] {
            let e = parse(Path::new("bad.obj"), text, &no_libs).unwrap_err();
            assert_eq!(e.place, line, "{text:?}: {e}");
            assert!(e.message.contains(what), "{text:?}: {e}");
        }
        let e = parse(Path::new("a.obj"), "mtllib gone.mtl\n", &no_libs).unwrap_err();
        assert!(e.to_string().contains("lib.mtl"), "{e}");
        let libs = |name: &str| Ok((PathBuf::from(name), "Kd 1 1 1\n".to_string()));
        let e = parse(Path::new("a.obj"), "mtllib m.mtl\n", &libs).unwrap_err();
        assert!(e.to_string().starts_with("m.mtl: line 1"), "{e}");
    }
}
