//! Camera images as files for training pipelines: colour as 8-bit RGB PNG, instance and part masks as
//! 16-bit greyscale PNG, metric depth as a one-channel 32-bit float OpenEXR (`Z`, metres along the optical
//! axis; NaN where the camera has no valid depth), normals as a three-channel float OpenEXR.

use std::io::Cursor;
use std::path::Path;

use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ExtendedColorType, ImageEncoder};

use crate::ExportError;

fn check_len(
    path: &Path,
    what: &str,
    len: usize,
    width: u32,
    height: u32,
    per_pixel: usize,
) -> Result<(), ExportError> {
    if len != width as usize * height as usize * per_pixel {
        return Err(ExportError::invalid(
            path,
            format!(
                "{what}: {len} values for a {width} × {height} image (want {per_pixel} per pixel)"
            ),
        ));
    }
    Ok(())
}

fn encode_png(
    path: &Path,
    bytes: &[u8],
    width: u32,
    height: u32,
    color: ExtendedColorType,
) -> Result<Vec<u8>, ExportError> {
    let mut out = Cursor::new(Vec::new());
    PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Adaptive)
        .write_image(bytes, width, height, color)
        .map_err(|e| ExportError::invalid(path, format!("PNG encoding failed: {e}")))?;
    Ok(out.into_inner())
}

/// PNG bytes of an 8-bit RGB image (3 bytes per pixel, row-major, top row first). `path` only names the
/// destination in errors.
pub fn png_rgb8(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<Vec<u8>, ExportError> {
    check_len(path, "RGB image", rgb.len(), width, height, 3)?;
    encode_png(path, rgb, width, height, ExtendedColorType::Rgb8)
}

/// PNG bytes of a 16-bit greyscale image (instance or part ids).
pub fn png_gray16(
    path: &Path,
    width: u32,
    height: u32,
    values: &[u16],
) -> Result<Vec<u8>, ExportError> {
    check_len(path, "16-bit image", values.len(), width, height, 1)?;
    // The encoder takes native-endian samples and writes PNG's big-endian itself.
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_ne_bytes()).collect();
    encode_png(path, &bytes, width, height, ExtendedColorType::L16)
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), ExportError> {
    std::fs::write(path, bytes).map_err(|e| ExportError::io(path, "write", e))
}

/// Writes an 8-bit RGB PNG file.
pub fn write_png_rgb8(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<(), ExportError> {
    write_file(path, &png_rgb8(path, width, height, rgb)?)
}

/// Writes a 16-bit greyscale PNG file.
pub fn write_png_gray16(
    path: &Path,
    width: u32,
    height: u32,
    values: &[u16],
) -> Result<(), ExportError> {
    write_file(path, &png_gray16(path, width, height, values)?)
}

/// Writes metric depth (metres, row-major) as an OpenEXR file with one 32-bit float channel `Z`.
pub fn write_exr_depth(
    path: &Path,
    width: u32,
    height: u32,
    depth_m: &[f32],
) -> Result<(), ExportError> {
    use exr::prelude::*;
    check_len(path, "depth image", depth_m.len(), width, height, 1)?;
    let w = width as usize;
    let channels = SpecificChannels::build()
        .with_channel("Z")
        .with_pixel_fn(|p: Vec2<usize>| (depth_m[p.y() * w + p.x()],));
    // Lossless ZIP: depth of a smooth scene compresses several-fold.
    Image::from_encoded_channels((w, height as usize), Encoding::SMALL_LOSSLESS, channels)
        .write()
        .to_file(path)
        .map_err(|e| ExportError::invalid(path, format!("EXR writing failed: {e}")))
}

/// Writes unit normals (3 floats per pixel, row-major; NaN where nothing) as an OpenEXR file with channels
/// `X`, `Y`, `Z`.
pub fn write_exr_normals(
    path: &Path,
    width: u32,
    height: u32,
    normals: &[f32],
) -> Result<(), ExportError> {
    use exr::prelude::*;
    check_len(path, "normal image", normals.len(), width, height, 3)?;
    let w = width as usize;
    let channels = SpecificChannels::build()
        .with_channel("X")
        .with_channel("Y")
        .with_channel("Z")
        .with_pixel_fn(|p: Vec2<usize>| {
            let i = 3 * (p.y() * w + p.x());
            (normals[i], normals[i + 1], normals[i + 2])
        });
    Image::from_encoded_channels((w, height as usize), Encoding::SMALL_LOSSLESS, channels)
        .write()
        .to_file(path)
        .map_err(|e| ExportError::invalid(path, format!("EXR writing failed: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sixteen_bit_png_and_exr_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let png = dir.path().join("ids.png");
        let ids: Vec<u16> = (0..12).map(|i| i * 1000).collect();
        write_png_gray16(&png, 4, 3, &ids).unwrap();
        let back = image::open(&png).unwrap().into_luma16();
        assert_eq!(back.into_raw(), ids);

        let exr_path = dir.path().join("depth.exr");
        let depth: Vec<f32> = (0..12).map(|i| 0.5 + i as f32 * 0.25).collect();
        write_exr_depth(&exr_path, 4, 3, &depth).unwrap();
        let image = exr::prelude::read_first_flat_layer_from_file(&exr_path).unwrap();
        let samples = &image.layer_data.channel_data.list[0].sample_data;
        let values: Vec<f32> = (0..12)
            .map(|i| samples.value_by_flat_index(i).to_f32())
            .collect();
        assert_eq!(values, depth);

        assert!(png_rgb8(&png, 4, 3, &[0; 5]).is_err());
    }
}
