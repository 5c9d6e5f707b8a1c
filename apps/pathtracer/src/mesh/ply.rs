//! PLY (ASCII, binary little- and big-endian; gzip-compressed or not): the `vertex` element's
//! `x y z` and the `face` element's vertex index list (`vertex_indices` or `vertex_index`, or
//! its only list). Other elements, properties and lists (texture coordinates) are read past.

use super::{InputError, LoadNotes, Mesh};
use glam::Vec3;
use std::io::Read;
use std::path::Path;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
}

#[derive(Clone, Debug)]
enum Property {
    Scalar(String, Scalar),
    List(String, Scalar, Scalar),
}

#[derive(Clone, Debug)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
}

impl Element {
    /// The list that holds a face's vertex indices: the one named so, else the only list.
    fn index_list(&self) -> Option<&str> {
        let lists: Vec<&str> = self.props.iter().filter_map(|p| if let Property::List(n, _, _) = p { Some(n.as_str()) } else { None }).collect();
        lists.iter().copied().find(|n| *n == "vertex_indices" || *n == "vertex_index").or(if lists.len() == 1 { Some(lists[0]) } else { None })
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Format {
    Ascii,
    Le,
    Be,
}

/// Parses PLY bytes (gzip is detected by its magic number).
pub fn parse(path: &Path, bytes: &[u8]) -> Result<(Mesh, LoadNotes), InputError> {
    if bytes.starts_with(&[0x1f, 0x8b]) {
        let mut out = Vec::new();
        flate2::read::GzDecoder::new(bytes)
            .read_to_end(&mut out)
            .map_err(|e| InputError::new(path, "gzip stream", format!("cannot decompress: {e}"), "the file is truncated or not gzip"))?;
        return parse(path, &out);
    }
    let end = find(bytes, b"end_header")
        .ok_or_else(|| InputError::new(path, "header", "no `end_header` line", "a PLY file starts with a header that ends with `end_header`"))?;
    let header = std::str::from_utf8(&bytes[..end]).map_err(|_| InputError::new(path, "header", "the header is not text", "is this a PLY file?"))?;
    let mut body = end + "end_header".len();
    // The body starts after the header line's newline (\n or \r\n).
    if bytes.get(body) == Some(&b'\r') {
        body += 1;
    }
    if bytes.get(body) == Some(&b'\n') {
        body += 1;
    }
    let (format, elements) = parse_header(path, header)?;
    let (positions, faces) = match format {
        Format::Ascii => read_ascii(path, &bytes[body..], &elements, header.lines().count() + 2)?,
        Format::Le | Format::Be => read_binary(path, &bytes[body..], &elements, format == Format::Le, body)?,
    };
    Mesh::from_polygons(path, positions, &faces)
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

fn parse_header(path: &Path, header: &str) -> Result<(Format, Vec<Element>), InputError> {
    let mut lines = header.lines().enumerate();
    match lines.next() {
        Some((_, l)) if l.trim() == "ply" => {}
        _ => return Err(InputError::new(path, "line 1", "missing `ply` magic", "a PLY file's first line is `ply`")),
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    for (i, line) in lines {
        let at = || format!("line {}", i + 1);
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            [] | ["comment", ..] | ["obj_info", ..] => {}
            ["format", f, _version] => {
                format = Some(match *f {
                    "ascii" => Format::Ascii,
                    "binary_little_endian" => Format::Le,
                    "binary_big_endian" => Format::Be,
                    other => {
                        return Err(InputError::new(
                            path,
                            at(),
                            format!("unknown format `{other}`"),
                            "use ascii, binary_little_endian or binary_big_endian",
                        ));
                    }
                })
            }
            ["element", name, count] => {
                let count = count
                    .parse()
                    .map_err(|_| InputError::new(path, at(), format!("element count `{count}` is not a number"), "write `element NAME COUNT`"))?;
                elements.push(Element { name: name.to_string(), count, props: Vec::new() });
            }
            ["property", "list", c, i_ty, name] => {
                let (Some(c), Some(it)) = (Scalar::parse(c), Scalar::parse(i_ty)) else {
                    return Err(InputError::new(
                        path,
                        at(),
                        format!("unknown list types in `{line}`"),
                        "use e.g. `property list uchar int vertex_indices`",
                    ));
                };
                let e =
                    elements.last_mut().ok_or_else(|| InputError::new(path, at(), "a property before any element", "declare the element first"))?;
                e.props.push(Property::List(name.to_string(), c, it));
            }
            ["property", ty, name] => {
                let t = Scalar::parse(ty).ok_or_else(|| {
                    InputError::new(path, at(), format!("unknown property type `{ty}`"), "use char, uchar, short, ushort, int, uint, float or double")
                })?;
                let e =
                    elements.last_mut().ok_or_else(|| InputError::new(path, at(), "a property before any element", "declare the element first"))?;
                e.props.push(Property::Scalar(name.to_string(), t));
            }
            _ => {
                return Err(InputError::new(
                    path,
                    at(),
                    format!("cannot read header line `{line}`"),
                    "see the PLY format: format / element / property / comment lines",
                ));
            }
        }
    }
    let format = format.ok_or_else(|| InputError::new(path, "header", "no `format` line", "add `format binary_little_endian 1.0` (or ascii)"))?;
    let vertex = elements
        .iter()
        .find(|e| e.name == "vertex")
        .ok_or_else(|| InputError::new(path, "header", "no `vertex` element", "the mesh needs vertices"))?;
    for axis in ["x", "y", "z"] {
        if !vertex.props.iter().any(|p| matches!(p, Property::Scalar(n, _) if n == axis)) {
            return Err(InputError::new(path, "header", format!("the vertex element has no `{axis}`"), "vertices need x, y and z"));
        }
    }
    if !elements.iter().any(|e| e.name == "face") {
        return Err(InputError::new(path, "header", "no `face` element", "the mesh needs faces (point clouds cannot be rendered)"));
    }
    Ok((format, elements))
}

type Read2 = (Vec<Vec3>, Vec<Vec<u32>>);

/// Collects one element's values, whatever the encoding: `x y z` of a vertex, the index
/// list of a face; other properties are read past.
#[derive(Default)]
struct Record {
    xyz: [f32; 3],
    poly: Vec<u32>,
}

impl Record {
    fn scalar(&mut self, name: &str, v: f64) {
        if let Some(a) = ["x", "y", "z"].iter().position(|c| *c == name) {
            self.xyz[a] = v as f32;
        }
    }
    fn finish(self, element: &str, out: &mut Read2) {
        match element {
            "vertex" => out.0.push(Vec3::from(self.xyz)),
            "face" => out.1.push(self.poly),
            _ => {}
        }
    }
}

fn read_ascii(path: &Path, body: &[u8], elements: &[Element], first_line: usize) -> Result<Read2, InputError> {
    let text = std::str::from_utf8(body).map_err(|_| InputError::new(path, "body", "not text", "the header says ascii"))?;
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let mut out: Read2 = (Vec::new(), Vec::new());
    for e in elements {
        let index_list = e.index_list();
        for k in 0..e.count {
            let Some((i, line)) = lines.next() else {
                return Err(InputError::new(
                    path,
                    format!("{} {k}", e.name),
                    format!("the file ends after {k} of {} {}s", e.count, e.name),
                    "the file is truncated, or the header's count is wrong",
                ));
            };
            let at = || format!("line {}", first_line + i);
            let mut nums = line.split_whitespace();
            let mut next = |what: &str| -> Result<f64, InputError> {
                let w = nums
                    .next()
                    .ok_or_else(|| InputError::new(path, at(), format!("missing {what}"), "each line holds every property of its element"))?;
                w.parse::<f64>().map_err(|_| InputError::new(path, at(), format!("`{w}` is not a number"), "fix the value"))
            };
            let mut rec = Record::default();
            for p in &e.props {
                match p {
                    Property::Scalar(n, _) => rec.scalar(n, next(n)?),
                    Property::List(n, _, _) => {
                        let c = next("list length")?;
                        if !(0.0..=1e6).contains(&c) || c.fract() != 0.0 {
                            return Err(InputError::new(
                                path,
                                at(),
                                format!("a list of {c} entries"),
                                "the file is corrupt, or the header's types do not match the data",
                            ));
                        }
                        let indices = e.name == "face" && index_list == Some(n.as_str());
                        for _ in 0..c as usize {
                            let v = next(n)?;
                            if !indices {
                                continue;
                            }
                            if !(0.0..=u32::MAX as f64).contains(&v) || v.fract() != 0.0 {
                                return Err(InputError::new(path, at(), format!("vertex index {v} is not a non-negative integer"), "fix the face"));
                            }
                            rec.poly.push(v as u32);
                        }
                    }
                }
            }
            rec.finish(&e.name, &mut out);
        }
    }
    Ok(out)
}

fn read_binary(path: &Path, body: &[u8], elements: &[Element], le: bool, offset: usize) -> Result<Read2, InputError> {
    let mut pos = 0usize;
    let mut out: Read2 = (Vec::new(), Vec::new());
    let take = |pos: &mut usize, t: Scalar, what: &str| -> Result<f64, InputError> {
        let n = t.size();
        let b = body.get(*pos..*pos + n).ok_or_else(|| {
            InputError::new(
                path,
                format!("byte {}", offset + *pos),
                format!("the file ends inside {what}"),
                "the file is truncated, or the header's counts are wrong",
            )
        })?;
        *pos += n;
        let mut a = [0u8; 8];
        a[..n].copy_from_slice(b);
        if !le {
            a[..n].reverse();
        }
        Ok(match t {
            Scalar::I8 => a[0] as i8 as f64,
            Scalar::U8 => a[0] as f64,
            Scalar::I16 => i16::from_le_bytes([a[0], a[1]]) as f64,
            Scalar::U16 => u16::from_le_bytes([a[0], a[1]]) as f64,
            Scalar::I32 => i32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::U32 => u32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::F32 => f32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::F64 => f64::from_le_bytes(a),
        })
    };
    for e in elements {
        let index_list = e.index_list();
        for k in 0..e.count {
            let what = format!("{} {k}", e.name);
            let mut rec = Record::default();
            for p in &e.props {
                match p {
                    Property::Scalar(n, t) => rec.scalar(n, take(&mut pos, *t, &what)?),
                    Property::List(n, ct, it) => {
                        let c = take(&mut pos, *ct, &what)?;
                        if !(0.0..=1e6).contains(&c) {
                            return Err(InputError::new(
                                path,
                                what,
                                format!("a list of {c} entries"),
                                "the file is corrupt, or the header's types do not match the data",
                            ));
                        }
                        let indices = e.name == "face" && index_list == Some(n.as_str());
                        for _ in 0..c as usize {
                            let v = take(&mut pos, *it, &what)?;
                            if !indices {
                                continue;
                            }
                            if !(0.0..=u32::MAX as f64).contains(&v) || v.fract() != 0.0 {
                                return Err(InputError::new(path, what, format!("vertex index {v} is not a non-negative integer"), "fix the face"));
                            }
                            rec.poly.push(v as u32);
                        }
                    }
                }
            }
            rec.finish(&e.name, &mut out);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: &str = "t.ply";

    fn ascii(body: &str, nv: usize, nf: usize) -> String {
        format!(
            "ply\nformat ascii 1.0\nelement vertex {nv}\nproperty float x\nproperty float y\nproperty float z\nelement face {nf}\nproperty list uchar int vertex_indices\nend_header\n{body}"
        )
    }

    #[test]
    fn reads_ascii_and_splits_quads() {
        let (m, notes) = parse(P.as_ref(), ascii("0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n", 4, 1).as_bytes()).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(notes.polygons_split, 1);
    }

    #[test]
    fn reads_the_shipped_bunny_and_its_gzip() {
        let bytes = include_bytes!("../../assets/bunny.ply");
        let (m, _) = parse(P.as_ref(), bytes).unwrap();
        assert_eq!((m.positions.len(), m.triangles.len()), (1839, 3674));
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        std::io::Write::write_all(&mut gz, bytes).unwrap();
        let (g, _) = parse(P.as_ref(), &gz.finish().unwrap()).unwrap();
        assert_eq!(g.triangles, m.triangles);
    }

    #[test]
    fn big_endian_matches_little_endian() {
        let mut le = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n".to_vec();
        let mut be = String::from_utf8(le.clone()).unwrap().replace("little", "big").into_bytes();
        for v in [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0] {
            le.extend(v.to_le_bytes());
            be.extend(v.to_be_bytes());
        }
        le.push(3);
        be.push(3);
        for i in [0i32, 1, 2] {
            le.extend(i.to_le_bytes());
            be.extend(i.to_be_bytes());
        }
        let (a, _) = parse(P.as_ref(), &le).unwrap();
        let (b, _) = parse(P.as_ref(), &be).unwrap();
        assert_eq!(a.positions, b.positions);
        assert_eq!(a.triangles, b.triangles);
    }

    fn err(bytes: &[u8]) -> String {
        parse(P.as_ref(), bytes).unwrap_err().to_string()
    }

    #[test]
    fn bad_input_is_named() {
        let e = err(ascii("0 0 0\n1 0 0\nnan 1 0\n3 0 1 2\n", 3, 1).as_bytes());
        assert!(e.contains("vertex 2") && e.contains("not finite"), "{e}");
        let e = err(ascii("0 0 0\n1 0 0\n1 1 0\n3 0 1 7\n", 3, 1).as_bytes());
        assert!(e.contains("face 0") && e.contains("out of range"), "{e}");
        let e = err(ascii("0 0 0\n1 0 0\n", 3, 1).as_bytes());
        assert!(e.contains("vertex 2") && e.contains("ends after 2 of 3"), "{e}");
        let e = err(ascii("0 0 0\n1 0 0\n2 0 0\n3 0 1 2\n", 3, 1).as_bytes());
        assert!(e.contains("no triangle with an area"), "{e}");
        let e = err(ascii("0 0 0\n1 x 0\n1 1 0\n3 0 1 2\n", 3, 1).as_bytes());
        assert!(e.contains("line 11") && e.contains("`x` is not a number"), "{e}");
        let bunny = include_bytes!("../../assets/bunny.ply");
        let e = err(&bunny[..bunny.len() / 2]);
        assert!(e.contains("byte ") && e.contains("truncated"), "{e}");
        assert!(err(b"solid stl\n").contains("end_header"));
        assert!(err(&[0x1f, 0x8b, 0, 1, 2]).contains("decompress"));
        let e = err(ascii("", 0, 0).replace("property float z\n", "").as_bytes());
        assert!(e.contains("no `z`"), "{e}");
    }

    /// Exports put texture coordinates in a second face list and write edges and faces of
    /// fewer than three corners: the index list is found by name, the rest read past.
    #[test]
    fn what_real_exports_write_is_read() {
        let text = "ply\r\nformat ascii 1.0\r\ncomment exported\r\nelement vertex 4\r\nproperty float x\r\nproperty float y\r\nproperty float z\r\n\
                    property uchar red\r\nelement face 3\r\nproperty list uchar float texcoord\r\nproperty list uchar int vertex_index\r\nproperty int flags\r\n\
                    element edge 1\r\nproperty int vertex1\r\nproperty int vertex2\r\nend_header\r\n\
                    0 0 0 255\r\n1 0 0 255\r\n1 1 0 255\r\n0 1 0 255\r\n6 0.5 0.5 1 0 0.25 0.75 4 0 1 2 3 7\r\n0 2 0 1 0\r\n0 0 0\r\n0 1\r\n";
        let (m, notes) = parse(P.as_ref(), text.as_bytes()).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(notes.degenerate_dropped, 2, "a two-corner and an empty face");
    }

    #[test]
    fn degenerate_triangles_are_dropped_and_counted() {
        let (m, notes) = parse(P.as_ref(), ascii("0 0 0\n1 0 0\n1 1 0\n2 0 0\n3 0 1 2\n3 0 1 3\n", 4, 2).as_bytes()).unwrap();
        assert_eq!(m.triangles.len(), 1);
        assert_eq!(notes.degenerate_dropped, 1);
    }
}
