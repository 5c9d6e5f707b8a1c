//! Wavefront OBJ with its MTL libraries: `v`, `f` (any of `v`, `v/vt`, `v/vt/vn`, `v//vn`,
//! negative indices counting back), `usemtl`, `mtllib`; from MTL, `newmtl`, `Kd` and `Ke`.
//! Texture coordinates, normals, groups, objects, smoothing and parameter-space vertices
//! are read past (shading is flat, as Mitsuba's `face_normals`); lines and points are
//! counted and left out.
//!
//! Real exports are read as other OBJ tools read them: CRLF or LF, tabs, a trailing `\`
//! continuing a line, bytes that are not UTF-8 (as U+FFFD), faces of fewer than three corners
//! dropped as degenerate, and a missing MTL library or material a warning (that names the
//! line) with the default material for its faces. A face that refers to a vertex the file
//! does not define is still an error.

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
    /// library defines it; its faces get the default material).
    pub materials: Vec<(Option<String>, Option<MtlMaterial>)>,
    pub notes: LoadNotes,
    /// What was read differently from what the file asks (`FILE:LINE: ...`).
    pub warnings: Vec<String>,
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

/// The file as text; bytes that are not UTF-8 (Latin-1 names and comments) become U+FFFD,
/// the same in an OBJ and its MTL, so material names still match.
fn read_text(path: &Path) -> Result<String, InputError> {
    let bytes = std::fs::read(path).map_err(|e| InputError::new(path, "file", format!("cannot read: {e}"), "check the path"))?;
    Ok(match String::from_utf8(bytes) {
        Ok(s) => s,
        Err(e) => String::from_utf8_lossy(e.as_bytes()).into_owned(),
    })
}

/// Logical lines with the number of their first physical line: comments cut, a trailing
/// backslash joining the next line.
fn logical_lines(text: &str) -> impl Iterator<Item = (usize, String)> + '_ {
    let mut physical = text.lines().enumerate().peekable();
    std::iter::from_fn(move || {
        let (n, first) = physical.next()?;
        let mut line = first.to_string();
        while line.trim_end().ends_with('\\') {
            let keep = line.trim_end().len() - 1;
            line.truncate(keep);
            line.push(' ');
            match physical.next() {
                Some((_, more)) => line.push_str(more),
                None => break,
            }
        }
        if let Some(c) = line.find('#') {
            line.truncate(c);
        }
        Some((n + 1, line))
    })
}

type LibReader<'a> = dyn Fn(&str) -> Result<(PathBuf, String), InputError> + 'a;

/// Parses OBJ text; `read_lib` reads an MTL library named by `mtllib`.
pub fn parse(path: &Path, text: &str, read_lib: &LibReader) -> Result<Obj, InputError> {
    let mut positions = Vec::new();
    let mut polygons: Vec<Vec<u32>> = Vec::new();
    let mut tags = Vec::new();
    let mut names: Vec<Option<String>> = vec![None];
    // The line of each name's first `usemtl`, for the warning if no library defines it.
    let mut first_use = vec![0usize];
    let mut current = 0u16;
    let mut library = std::collections::HashMap::new();
    let mut notes = LoadNotes::default();
    let mut warnings = Vec::new();
    for (line_no, line) in logical_lines(text) {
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
                polygons.push(poly);
                tags.push(current);
            }
            "usemtl" => {
                let name = words.collect::<Vec<_>>().join(" ");
                current = match names.iter().position(|m| m.as_deref() == Some(name.as_str())) {
                    Some(i) => i as u16,
                    None => {
                        names.push(Some(name));
                        first_use.push(line_no);
                        u16::try_from(names.len() - 1).map_err(|_| InputError::new(path, at(), "more than 65535 materials", "merge materials"))?
                    }
                };
            }
            "mtllib" => {
                for lib in library_names(&line) {
                    match read_lib(&lib) {
                        Ok((lib_path, lib_text)) => parse_mtl(&lib_path, &lib_text, &mut library)?,
                        Err(e) => warnings.push(format!(
                            "{}:{line_no}: material library `{lib}` cannot be read ({}); its materials get the default grey",
                            path.display(),
                            e.message
                        )),
                    }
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
    let materials: Vec<_> = names
        .into_iter()
        .map(|n| {
            let m = n.as_ref().and_then(|n| library.get(n).copied());
            (n, m)
        })
        .collect();
    for ((name, m), line) in materials.iter().zip(&first_use) {
        if let (Some(name), None) = (name, m) {
            warnings.push(format!(
                "{}:{line}: `usemtl {name}`: no material library the file names defines it; its faces get the default grey",
                path.display()
            ));
        }
    }
    Ok(Obj { mesh, material_of, materials, notes, warnings })
}

/// The libraries an `mtllib` line names: whitespace-separated, as the format says, unless
/// the whole rest of the line (a name with spaces, as some exporters write) is one.
fn library_names(line: &str) -> Vec<String> {
    let rest = line.trim_start().strip_prefix("mtllib").unwrap_or("").trim();
    let words: Vec<String> = rest.split_whitespace().map(str::to_string).collect();
    if words.len() > 1
        && rest.to_ascii_lowercase().ends_with(".mtl")
        && !words[..words.len() - 1].iter().any(|w| w.to_ascii_lowercase().ends_with(".mtl"))
    {
        return vec![rest.to_string()];
    }
    words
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
    for (line_no, line) in logical_lines(text) {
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
                        format!("line {line_no}"),
                        format!("`{keyword}` before any `newmtl`"),
                        "start each material with `newmtl NAME`",
                    ));
                };
                let v = parse_vec3(path, line_no, words, &format!("{keyword} r g b"))?;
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
            ("v 0 0 0\nf 1 x 2\n", "line 2", "vertex reference"),
            ("v 0 0 0\n", "whole file", "no faces"),
            ("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n", "whole file", "no triangle with an area"),
        ] {
            let e = parse(Path::new("bad.obj"), text, &no_libs).unwrap_err();
            assert_eq!(e.place, line, "{text:?}: {e}");
            assert!(e.message.contains(what), "{text:?}: {e}");
        }
        let libs = |name: &str| Ok((PathBuf::from(name), "Kd 1 1 1\n".to_string()));
        let e = parse(Path::new("a.obj"), "mtllib m.mtl\n", &libs).unwrap_err();
        assert!(e.to_string().starts_with("m.mtl: line 1"), "{e}");
    }

    const TRI: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\n";

    #[test]
    fn a_missing_library_or_material_is_a_warning_that_names_the_line() {
        let o = parse(Path::new("model.obj"), &format!("{TRI}mtllib nowhere.mtl\nusemtl red\nf 1 2 3\n"), &no_libs).unwrap();
        assert_eq!(o.mesh.triangles.len(), 1);
        assert_eq!(o.materials[1], (Some("red".into()), None));
        assert_eq!(o.warnings.len(), 2, "{:?}", o.warnings);
        assert!(o.warnings[0].starts_with("model.obj:4: material library `nowhere.mtl`"), "{}", o.warnings[0]);
        assert!(o.warnings[1].starts_with("model.obj:5: `usemtl red`"), "{}", o.warnings[1]);
        let libs = |name: &str| Ok((PathBuf::from(name), "newmtl blue\nKd 0 0 1\n".to_string()));
        let o = parse(Path::new("m.obj"), &format!("{TRI}mtllib m.mtl\nusemtl blue\nf 1 2 3\nusemtl green\nf 3 2 1\n"), &libs).unwrap();
        assert_eq!(o.warnings.len(), 1, "{:?}", o.warnings);
        assert!(o.warnings[0].starts_with("m.obj:7: `usemtl green`"), "{}", o.warnings[0]);
    }

    #[test]
    fn what_real_exports_write_is_read() {
        // CRLF, tabs, a continued line, o/g/s/vp/vt/vn lines, duplicate vertices, a two-corner
        // face and a one-corner face (dropped as degenerate), a line element, Latin-1 in a comment.
        let text = "# exported\r\no thing\r\ng part\r\ns 1\r\nv\t0 0 0\r\nv 1 0 0\r\nv 1 1 0\r\nv 1 1 0\r\nvt 0 0\r\nvn 0 0 1\r\nvp 0.5\r\n\
                    f 1/1/1 \\\r\n 2/1/1 3/1/1\r\nf 1 2\r\nf 4\r\nl 1 2\r\nf 1 3 4\r\n";
        let o = parse(Path::new("real.obj"), text, &no_libs).unwrap();
        assert_eq!(o.mesh.triangles, vec![[0, 1, 2]]);
        assert_eq!(o.notes.degenerate_dropped, 3, "two short faces and the face over a duplicated vertex");
        assert_eq!(o.notes.elements_skipped, 1);
        let e = parse(Path::new("real.obj"), "v 0 0 0\r\nv 1 0 0\r\nf 1 2 \\\r\n 9\r\n", &no_libs).unwrap_err();
        assert_eq!(e.place, "line 3", "{e}");
        assert!(library_names("mtllib a.mtl b.mtl") == ["a.mtl", "b.mtl"] && library_names("mtllib my scene.mtl") == ["my scene.mtl"]);
    }
}
