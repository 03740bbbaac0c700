//! Reading a `bodyscan run` recording's camera frames back for scoring estimators: per camera and frame
//! the labels (`/sensors/<camera>/labels`), the calibration, where the optical frame was (`/tf`), and
//! the depth and instance images when the camera wrote them.
//!
//! Frames are handed to a visitor one at a time, in the file's order, because a depth camera's images
//! are megabytes a frame and an estimator needs only the one it looks at.
//!
//! Units and frames: depth in metres along the optical axis (a depth camera's 16-bit millimetres are
//! converted; 0, its "no measurement", becomes NaN); `world_from_optical` maps the optical frame (x right,
//! y down, z forward) to `world` (+Z up), metres. Only the default (Foxglove) profile is read.

use std::collections::BTreeMap;
use std::path::Path;

use glam::DAffine3;

use crate::camera::CameraLabels;
use crate::mcap_read::{decode, for_each_message, parse_json};
use crate::recorder::TF_TOPIC;
use crate::recording::FrameTree;
use crate::ExportError;

/// A camera's calibration as recorded (`foxglove.CameraCalibration`, plumb-bob model).
#[derive(Clone, Debug, PartialEq)]
pub struct RecordedCalibration {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Row-major 3 × 3 camera matrix, pixels (OpenCV's convention).
    pub k: Vec<f64>,
    /// Distortion `[k1, k2, p1, p2, k3]`.
    pub d: Vec<f64>,
}

/// How a recorded depth image came about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DepthSource {
    /// A depth camera's measurement (16-bit millimetres, `16UC1`), with its noise and holes.
    Measured,
    /// A colour camera's exact ground-truth depth (float metres, `32FC1`).
    Exact,
}

/// A depth image, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordedDepth {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Depth along the optical axis per pixel, metres; NaN where there is none.
    pub depth_m: Vec<f32>,
    /// Measured or exact.
    pub source: DepthSource,
}

/// An instance image, row-major: each pixel's person id (0: nobody).
#[derive(Clone, Debug, PartialEq)]
pub struct RecordedInstance {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Person id per pixel.
    pub ids: Vec<u16>,
}

/// One frame of one camera.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraFrame {
    /// The frame's labels (they name the camera and frame).
    pub labels: CameraLabels,
    /// The camera's calibration at this frame (the latest written); `None` if none was.
    pub calibration: Option<RecordedCalibration>,
    /// Where the optical frame `<camera>_optical` was at this frame, from `/tf`; `None` if the chain to
    /// `world` is not in the file.
    pub world_from_optical: Option<DAffine3>,
    /// Whether the frame has a colour image (`/sensors/<camera>/image`): a camera a detector can run on.
    pub has_color: bool,
    /// The frame's depth image, if written.
    pub depth: Option<RecordedDepth>,
    /// The frame's instance image, if written.
    pub instance: Option<RecordedInstance>,
}

/// What has arrived of a camera's frame before its labels (written last).
#[derive(Default)]
struct Pending {
    calibration: Option<RecordedCalibration>,
    has_color: bool,
    depth: Option<RecordedDepth>,
    instance: Option<RecordedInstance>,
}

/// Calls `visit` with every camera frame of the recording at `path` that has labels, in the file's
/// order. A frame's images are those written since the camera's previous labels (bodyscan writes a
/// frame's transforms, calibration and images, then its labels).
pub fn for_each_camera_frame<E: From<ExportError>>(
    path: &Path,
    mut visit: impl FnMut(CameraFrame) -> Result<(), E>,
) -> Result<(), E> {
    let invalid = |m: String| ExportError::invalid(path, m);
    let mut tf = FrameTree::default();
    let mut pending: BTreeMap<String, Pending> = BTreeMap::new();
    for_each_message(path, |message| {
        let topic = message.channel.topic.as_str();
        if topic == TF_TOPIC {
            tf.take(&decode(path, message)?);
            return Ok(());
        }
        let Some((camera, stream)) = topic
            .strip_prefix("/sensors/")
            .and_then(|t| t.rsplit_once('/'))
        else {
            return Ok(());
        };
        // Only topics of a camera (a labels schema, an image or a calibration) matter; LiDAR points and
        // IMU samples share the prefix and are skipped by their stream names below.
        match stream {
            "labels" => {
                let labels: CameraLabels = parse_json(path, message)?;
                let p = pending.entry(camera.to_string()).or_default();
                let optical = format!("{camera}_optical");
                visit(CameraFrame {
                    labels,
                    calibration: p.calibration.clone(),
                    world_from_optical: tf.world_from(&optical),
                    has_color: std::mem::take(&mut p.has_color),
                    depth: p.depth.take(),
                    instance: p.instance.take(),
                })?;
            }
            "calibration" => {
                let c: foxglove::messages::CameraCalibration = decode(path, message)?;
                pending.entry(camera.to_string()).or_default().calibration =
                    Some(RecordedCalibration {
                        width: c.width,
                        height: c.height,
                        k: c.k,
                        d: c.d,
                    });
            }
            "image" => pending.entry(camera.to_string()).or_default().has_color = true,
            "depth" | "instance" => {
                let image: foxglove::messages::RawImage = decode(path, message)?;
                let p = pending.entry(camera.to_string()).or_default();
                if stream == "depth" {
                    p.depth =
                        Some(depth_image(&image).map_err(|m| invalid(format!("{topic}: {m}")))?);
                } else {
                    let ids = samples::<2>(&image, "16UC1")
                        .map_err(|m| invalid(format!("{topic}: {m}")))?
                        .map(u16::from_le_bytes)
                        .collect();
                    p.instance = Some(RecordedInstance {
                        width: image.width,
                        height: image.height,
                        ids,
                    });
                }
            }
            _ => {}
        }
        Ok(())
    })
}

/// A depth image in metres from its `16UC1` millimetres or `32FC1` metres.
fn depth_image(image: &foxglove::messages::RawImage) -> Result<RecordedDepth, String> {
    let (depth_m, source) = match image.encoding.as_str() {
        "16UC1" => (
            samples::<2>(image, "16UC1")?
                .map(|b| match u16::from_le_bytes(b) {
                    0 => f32::NAN,
                    mm => f32::from(mm) * 1e-3,
                })
                .collect(),
            DepthSource::Measured,
        ),
        _ => (
            samples::<4>(image, "32FC1")?
                .map(f32::from_le_bytes)
                .collect(),
            DepthSource::Exact,
        ),
    };
    Ok(RecordedDepth {
        width: image.width,
        height: image.height,
        depth_m,
        source,
    })
}

/// The pixels of `image` as `N`-byte little-endian samples, checked against its encoding and size.
fn samples<'a, const N: usize>(
    image: &'a foxglove::messages::RawImage,
    encoding: &str,
) -> Result<impl Iterator<Item = [u8; N]> + 'a, String> {
    let (w, h) = (image.width as usize, image.height as usize);
    if image.encoding != encoding {
        return Err(format!(
            "encoding {} where {encoding} was expected",
            image.encoding
        ));
    }
    if image.step as usize != N * w || image.data.len() != N * w * h {
        return Err(format!(
            "{} bytes (step {}) for a {w} × {h} {encoding} image",
            image.data.len(),
            image.step
        ));
    }
    Ok(image
        .data
        .chunks_exact(N)
        .map(|c| std::array::from_fn(|i| c[i])))
}
