//! Writing images: PFM (linear radiance, rows bottom to top as the format says) and PNG
//! (clamped and encoded to sRGB, for looking at).

use crate::render::Image;
use std::io::Write;
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    #[error("{path}: {message}", path = .path.display())]
    Write { path: std::path::PathBuf, message: String },
    #[error("{0}: unknown image format; use .pfm or .png")]
    Format(std::path::PathBuf),
}

/// Writes by extension, to a temporary file renamed into place so a failed write never
/// leaves a half-written image where a good one was.
pub fn write(path: &Path, img: &Image) -> Result<(), ImageError> {
    let ext = path.extension().map(|e| e.to_string_lossy().to_lowercase()).unwrap_or_default();
    let bytes = match ext.as_str() {
        "pfm" => pfm(img),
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

#[cfg(test)]
mod tests {
    use super::*;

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
