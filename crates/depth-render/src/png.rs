//! Depth images on disk: 16-bit grey PNG.
//!
//! The TUM RGB-D / BOP convention: metres = value × `depth_scale`, and the
//! value 0 means "no reading". In memory the renderer's "no surface" is
//! [`NO_SURFACE`] (`f32::INFINITY`).
//!
//! Writing maps each depth `d` to `round(d / depth_scale)`:
//! - [`NO_SURFACE`] (any `+∞`) → 0;
//! - a value that would not fit in 16 bits (`> 65535`) → 0, i.e. "no
//!   reading", as a sensor reports a surface beyond its range. Clamping would
//!   invent a surface at the wrong depth, so it is not done;
//! - a depth that rounds to 0 (closer than `depth_scale / 2`) is likewise 0;
//! - NaN, negative depths and `−∞` are rejected with an error naming the
//!   pixel.
//!
//! Files are written atomically ([`crate::atomic`]), so a failed write never
//! leaves a finished-looking file.
//! Reading accepts only 16-bit single-channel PNGs; 8-bit, colour and
//! corrupt files are rejected with an error naming the file.

use std::io;
use std::path::Path;

use image::{DynamicImage, ImageBuffer, ImageFormat, Luma};

use crate::NO_SURFACE;
use crate::error::RenderError;

/// Checks that a depth scale is usable (finite, > 0); `field` names it.
fn check_scale(depth_scale: f64, field: &str) -> Result<(), RenderError> {
    if depth_scale.is_finite() && depth_scale > 0.0 {
        Ok(())
    } else {
        Err(RenderError::invalid(
            field,
            format!("must be finite and > 0, got {depth_scale}"),
        ))
    }
}

/// Converts metric depths to 16-bit PNG values (see the module docs for the
/// rules) into `out`, which must have the same length as `depth`.
///
/// Errors name the first offending pixel index as `depth[i]`.
pub fn depth_to_u16(depth: &[f32], depth_scale: f64, out: &mut [u16]) -> Result<(), RenderError> {
    check_scale(depth_scale, "depth_scale")?;
    if out.len() != depth.len() {
        return Err(RenderError::invalid(
            "out",
            format!(
                "length {} does not match depth length {}",
                out.len(),
                depth.len()
            ),
        ));
    }
    let inv = 1.0 / depth_scale;
    for (i, (&d, o)) in depth.iter().zip(out.iter_mut()).enumerate() {
        *o = if d == f32::INFINITY {
            0
        } else if d.is_nan() || d < 0.0 {
            return Err(RenderError::invalid(
                format!("depth[{i}]"),
                format!("depth must be >= 0 or NO_SURFACE (+inf), got {d}"),
            ));
        } else {
            let v = (d as f64 * inv).round();
            if v > u16::MAX as f64 { 0 } else { v as u16 }
        };
    }
    Ok(())
}

/// Converts 16-bit PNG values back to metres: 0 → [`NO_SURFACE`], else
/// `value × depth_scale`.
pub fn u16_to_depth(values: &[u16], depth_scale: f64) -> Result<Vec<f32>, RenderError> {
    check_scale(depth_scale, "depth_scale")?;
    Ok(values
        .iter()
        .map(|&v| {
            if v == 0 {
                NO_SURFACE
            } else {
                (v as f64 * depth_scale) as f32
            }
        })
        .collect())
}

/// Writes a `width × height` depth image (row-major, metres) as a 16-bit grey
/// PNG with metres = value × `depth_scale` (see the module docs for how
/// "no surface", overflow and bad values are handled).
///
/// The file is written atomically ([`crate::atomic`]).
/// Errors name the file (I/O) or the field (`depth`, `depth_scale`, sizes).
pub fn write_depth_png(
    path: &Path,
    width: u32,
    height: u32,
    depth: &[f32],
    depth_scale: f64,
) -> Result<(), RenderError> {
    if width == 0 || height == 0 {
        return Err(RenderError::invalid(
            "width/height",
            format!("image size must be > 0, got {width}×{height}"),
        ));
    }
    let n = width as usize * height as usize;
    if depth.len() != n {
        return Err(RenderError::invalid(
            "depth",
            format!(
                "has {} values, expected {width}×{height} = {n}",
                depth.len()
            ),
        ));
    }
    let mut values = vec![0u16; n];
    depth_to_u16(depth, depth_scale, &mut values)?;
    write_u16_png(path, width, height, values)
}

/// Writes raw 16-bit grey values (row-major) as a PNG, atomically.
pub fn write_u16_png(
    path: &Path,
    width: u32,
    height: u32,
    values: Vec<u16>,
) -> Result<(), RenderError> {
    let img: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::from_raw(width, height, values)
        .ok_or_else(|| {
            RenderError::invalid("values", format!("length does not match {width}×{height}"))
        })?;
    crate::atomic::write_atomic_with(path, |w| {
        DynamicImage::ImageLuma16(img)
            .write_to(w, ImageFormat::Png)
            .map_err(io::Error::other)
    })
    .map_err(|source| RenderError::Io {
        path: path.to_path_buf(),
        action: "cannot write PNG",
        source,
    })
}

/// Reads a 16-bit grey PNG written with [`write_depth_png`] (or any TUM/BOP
/// style depth PNG): returns `(width, height, depth)` with depth in metres,
/// row-major, and 0 mapped to [`NO_SURFACE`].
///
/// Rejects missing, corrupt, 8-bit and multi-channel files with an error
/// naming the file.
pub fn read_depth_png(path: &Path, depth_scale: f64) -> Result<(u32, u32, Vec<f32>), RenderError> {
    check_scale(depth_scale, "depth_scale")?;
    let (w, h, values) = read_u16_png(path)?;
    Ok((w, h, u16_to_depth(&values, depth_scale)?))
}

/// Reads a 16-bit single-channel PNG as raw values (row-major).
pub fn read_u16_png(path: &Path) -> Result<(u32, u32, Vec<u16>), RenderError> {
    let mut reader = image::io::Reader::open(path).map_err(|source| RenderError::Io {
        path: path.to_path_buf(),
        action: "cannot open",
        source,
    })?;
    reader.set_format(ImageFormat::Png);
    let img = reader.decode().map_err(|e| RenderError::Image {
        path: path.to_path_buf(),
        action: "not a readable PNG",
        source: Box::new(e),
    })?;
    match img {
        DynamicImage::ImageLuma16(buf) => {
            let (w, h) = buf.dimensions();
            Ok((w, h, buf.into_raw()))
        }
        other => Err(RenderError::File {
            path: path.display().to_string(),
            reason: format!(
                "expected a 16-bit single-channel (grey) depth PNG, found {:?}",
                other.color()
            ),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_special_values() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        let p = dir.join("d.png");
        let depth = [1.0f32, NO_SURFACE, 0.0004, 70.0, 2.5, 0.0];
        write_depth_png(&p, 3, 2, &depth, 0.001).unwrap();
        let (w, h, back) = read_depth_png(&p, 0.001).unwrap();
        assert_eq!((w, h), (3, 2));
        assert!((back[0] - 1.0).abs() < 1e-6);
        assert_eq!(back[1], NO_SURFACE); // no surface → 0 → no surface
        assert_eq!(back[2], NO_SURFACE); // rounds to 0
        assert_eq!(back[3], NO_SURFACE); // 70000 overflows u16 → 0, not clamped
        assert!((back[4] - 2.5).abs() < 1e-6);
        assert_eq!(back[5], NO_SURFACE);
        // no temporary file left behind
        let names: Vec<_> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
    }

    #[test]
    fn rejects_bad_values_and_files() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        let p = dir.join("d.png");
        let e = write_depth_png(&p, 2, 1, &[1.0, f32::NAN], 0.001)
            .unwrap_err()
            .to_string();
        assert!(e.contains("depth[1]"), "{e}");
        let e = write_depth_png(&p, 2, 1, &[1.0], 0.001)
            .unwrap_err()
            .to_string();
        assert!(e.contains("depth"), "{e}");
        let e = write_depth_png(&p, 1, 1, &[1.0], 0.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("depth_scale"), "{e}");
        assert!(!p.exists());
        // 8-bit PNG is rejected, naming the file
        let p8 = dir.join("eight.png");
        image::GrayImage::new(2, 2).save(&p8).unwrap();
        let e = read_depth_png(&p8, 0.001).unwrap_err().to_string();
        assert!(e.contains("eight.png") && e.contains("16-bit"), "{e}");
        // corrupt file
        let pc = dir.join("corrupt.png");
        std::fs::write(&pc, b"\x89PNG\r\n\x1a\nnot really").unwrap();
        let e = read_depth_png(&pc, 0.001).unwrap_err().to_string();
        assert!(e.contains("corrupt.png"), "{e}");
        // unwritable path; the I/O error is kept as the source
        let e = write_depth_png(&dir.join("no/such/dir/x.png"), 1, 1, &[1.0], 0.001).unwrap_err();
        assert!(e.to_string().contains("x.png"), "{e}");
        assert!(
            std::error::Error::source(&e).is_some_and(|s| s.is::<io::Error>()),
            "{e:?}"
        );
        // a missing file: the message names it, the source is the I/O error
        let e = read_depth_png(&dir.join("missing.png"), 0.001).unwrap_err();
        assert!(
            e.to_string().starts_with(&format!(
                "{}: cannot open: ",
                dir.join("missing.png").display()
            )),
            "{e}"
        );
        match &e {
            RenderError::Io { source, .. } => assert_eq!(source.kind(), io::ErrorKind::NotFound),
            other => panic!("expected an I/O error, got {other:?}"),
        }
    }
}
