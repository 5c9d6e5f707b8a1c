//! Writing images: OpenEXR and PFM (linear radiance, 32-bit float RGB; PFM rows bottom to
//! top as the format says) and PNG (clamped and encoded to sRGB, for looking at); reading
//! EXR and PFM back for comparisons.

use crate::render::Image;
use std::io::Write;
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    #[error("{path}: {message}", path = .path.display())]
    Write { path: std::path::PathBuf, message: String },
    #[error("{0}: unknown image format; use .exr, .pfm or .png")]
    Format(std::path::PathBuf),
}

/// Writes by extension, to a temporary file renamed into place so a failed write never
/// leaves a half-written image where a good one was.
pub fn write(path: &Path, img: &Image) -> Result<(), ImageError> {
    let ext = path.extension().map(|e| e.to_string_lossy().to_lowercase()).unwrap_or_default();
    let bytes = match ext.as_str() {
        "pfm" => pfm(img),
        "exr" => exr(img).map_err(|m| ImageError::Write { path: path.to_owned(), message: m })?,
        "png" => png(img).map_err(|m| ImageError::Write { path: path.to_owned(), message: m })?,
        _ => return Err(ImageError::Format(path.to_owned())),
    };
    let tmp = path.with_extension(format!("{ext}.partial"));
    let err = |e: std::io::Error| ImageError::Write { path: path.to_owned(), message: e.to_string() };
    let mut f = std::fs::File::create(&tmp).map_err(err)?;
    f.write_all(&bytes).map_err(err)?;
    f.sync_all().map_err(err)?;
    std::fs::rename(&tmp, path).map_err(err)
}

/// PFM: `PF`, size, `-1` (little endian), then rows from the bottom up.
pub fn pfm(img: &Image) -> Vec<u8> {
    let mut out = format!("PF\n{} {}\n-1\n", img.width, img.height).into_bytes();
    for y in (0..img.height).rev() {
        for x in 0..img.width {
            for c in img.rgb[(y * img.width + x) as usize] {
                out.extend(c.to_le_bytes());
            }
        }
    }
    out
}

/// OpenEXR: one layer of R, G, B as 32-bit floats.
pub fn exr(img: &Image) -> Result<Vec<u8>, String> {
    use exr::prelude::*;
    let w = img.width as usize;
    let channels = SpecificChannels::rgb(|Vec2(x, y): Vec2<usize>| {
        let p = img.rgb[y * w + x];
        (p[0], p[1], p[2])
    });
    let mut bytes = Vec::new();
    exr::image::Image::from_channels((w, img.height as usize), channels)
        .write()
        .non_parallel()
        .to_buffered(std::io::Cursor::new(&mut bytes))
        .map_err(|e| e.to_string())?;
    Ok(bytes)
}

/// Reads a linear image by extension: `.exr` (its first RGB(A) layer) or `.pfm`.
pub fn read(path: &Path) -> Result<Image, String> {
    let ext = path.extension().map(|e| e.to_string_lossy().to_lowercase()).unwrap_or_default();
    match ext.as_str() {
        "pfm" => read_pfm(path),
        "exr" => {
            use exr::prelude::*;
            let img = read_first_rgba_layer_from_file(
                path,
                |res: Vec2<usize>, _: &RgbaChannels| (res.0, vec![[0.0f32; 3]; res.0 * res.1]),
                |(w, px): &mut (usize, Vec<[f32; 3]>), Vec2(x, y), (r, g, b, _a): (f32, f32, f32, f32)| px[y * *w + x] = [r, g, b],
            )
            .map_err(|e| format!("{}: {e}", path.display()))?;
            let size = img.layer_data.size;
            let (_, rgb) = img.layer_data.channel_data.pixels;
            Ok(crate::render::Image { width: size.0 as u32, height: size.1 as u32, rgb })
        }
        _ => Err(format!("{}: unknown image format; use .exr or .pfm (linear radiance)", path.display())),
    }
}

fn srgb(v: f32) -> u8 {
    let v = if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 };
    let s = if v <= 0.003_130_8 { 12.92 * v } else { 1.055 * v.powf(1.0 / 2.4) - 0.055 };
    (s * 255.0 + 0.5) as u8
}

pub fn png(img: &Image) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    {
        let mut enc = ::png::Encoder::new(&mut out, img.width, img.height);
        enc.set_color(::png::ColorType::Rgb);
        enc.set_depth(::png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(|e| e.to_string())?;
        let data: Vec<u8> = img.rgb.iter().flat_map(|p| p.map(srgb)).collect();
        w.write_image_data(&data).map_err(|e| e.to_string())?;
    }
    Ok(out)
}

/// Reads a PFM file (colour `PF` or grey `Pf`, either byte order) into row-0-at-top order.
pub fn read_pfm(path: &Path) -> Result<Image, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    parse_pfm(&bytes).map_err(|m| format!("{}: {m}", path.display()))
}

fn parse_pfm(bytes: &[u8]) -> Result<Image, String> {
    // The header is three whitespace-separated tokens after the magic, then one byte.
    let mut fields = Vec::new();
    let mut i = 0;
    while fields.len() < 4 {
        while i < bytes.len() && bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        let start = i;
        while i < bytes.len() && !bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        if start == i {
            return Err("truncated PFM header".into());
        }
        fields.push(std::str::from_utf8(&bytes[start..i]).map_err(|_| "the PFM header is not text")?.to_string());
    }
    let body = &bytes[i + 1..];
    let channels = match fields[0].as_str() {
        "PF" => 3,
        "Pf" => 1,
        m => return Err(format!("not a PFM file (magic `{m}`)")),
    };
    let num = |s: &str, what: &str| s.parse::<u32>().map_err(|_| format!("bad {what} `{s}` in the PFM header"));
    let (w, h) = (num(&fields[1], "width")?, num(&fields[2], "height")?);
    let scale: f32 = fields[3].parse().map_err(|_| format!("bad scale `{}` in the PFM header", fields[3]))?;
    let le = scale < 0.0;
    let n = (w * h) as usize * channels;
    if body.len() < n * 4 {
        return Err(format!("{} bytes of pixels, {} expected for {w}x{h}", body.len(), n * 4));
    }
    let mut rgb = vec![[0.0f32; 3]; (w * h) as usize];
    for (k, c) in body[..n * 4].chunks_exact(4).enumerate() {
        let b = [c[0], c[1], c[2], c[3]];
        let v = if le { f32::from_le_bytes(b) } else { f32::from_be_bytes(b) };
        let (p, ch) = (k / channels, k % channels);
        let (x, y) = (p as u32 % w, h - 1 - p as u32 / w);
        let px = &mut rgb[(y * w + x) as usize];
        if channels == 1 {
            *px = [v; 3];
        } else {
            px[ch] = v;
        }
    }
    Ok(Image { width: w, height: h, rgb })
}

/// How far `b` is from the reference `a`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Comparison {
    /// Mean over pixels and channels of (b − a)² / (a² + 0.01).
    pub rel_mse: f64,
    pub mae: f64,
    pub mean_a: [f64; 3],
    pub mean_b: [f64; 3],
}

pub fn compare(a: &Image, b: &Image) -> Result<Comparison, String> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(format!("sizes differ: {}x{} and {}x{}", a.width, a.height, b.width, b.height));
    }
    let n = a.rgb.len() as f64;
    let (mut rel, mut mae, mut ma, mut mb) = (0.0, 0.0, [0.0; 3], [0.0; 3]);
    for (p, q) in a.rgb.iter().zip(&b.rgb) {
        for k in 0..3 {
            let (x, y) = (p[k] as f64, q[k] as f64);
            rel += (y - x).powi(2) / (x * x + 0.01);
            mae += (y - x).abs();
            ma[k] += x / n;
            mb[k] += y / n;
        }
    }
    Ok(Comparison { rel_mse: rel / (3.0 * n), mae: mae / (3.0 * n), mean_a: ma, mean_b: mb })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pfm_round_trips_and_compares() {
        let img = Image { width: 3, height: 2, rgb: (0..6).map(|i| [i as f32, 0.5, -1.0]).collect() };
        let back = parse_pfm(&pfm(&img)).unwrap();
        assert_eq!(back.rgb, img.rgb);
        let c = compare(&img, &back).unwrap();
        assert_eq!((c.rel_mse, c.mae), (0.0, 0.0));
        let brighter = Image { rgb: img.rgb.iter().map(|p| p.map(|v| v * 1.01)).collect(), ..img.clone() };
        let c = compare(&img, &brighter).unwrap();
        assert!(c.rel_mse > 0.0 && c.mean_b[0] > c.mean_a[0]);
        assert!(
            parse_pfm(
                b"P6
1 1
255
"
            )
            .unwrap_err()
            .contains("not a PFM")
        );
        assert!(
            parse_pfm(
                b"PF
2 2
-1
\0\0"
            )
            .unwrap_err()
            .contains("expected")
        );
    }

    #[test]
    fn exr_round_trips_exactly_and_bad_names_are_refused() {
        let img = Image { width: 3, height: 2, rgb: (0..6).map(|i| [i as f32 * 0.25, 1e-7, 17.5]).collect() };
        let dir = std::env::temp_dir().join(format!("kairos-exr-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("x.exr");
        write(&p, &img).unwrap();
        let back = read(&p).unwrap();
        assert_eq!((back.width, back.height), (3, 2));
        assert_eq!(back.rgb, img.rgb);
        assert!(matches!(write(&dir.join("x.jpg"), &img), Err(ImageError::Format(_))));
        std::fs::write(dir.join("bad.exr"), b"not an exr").unwrap();
        assert!(read(&dir.join("bad.exr")).unwrap_err().contains("bad.exr"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn pfm_rows_run_bottom_up() {
        let img = Image { width: 1, height: 2, rgb: vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]] };
        let b = pfm(&img);
        let header = b"PF\n1 2\n-1\n";
        assert_eq!(&b[..header.len()], header);
        let first = f32::from_le_bytes(b[header.len()..header.len() + 4].try_into().unwrap());
        assert_eq!(first, 4.0, "the bottom row comes first");
    }

    #[test]
    fn srgb_encoding_is_the_standard_one() {
        assert_eq!(srgb(0.0), 0);
        assert_eq!(srgb(1.0), 255);
        assert_eq!(srgb(0.5), 188);
        assert_eq!(srgb(f32::NAN), 0);
    }
}
