//! [`Recorder`]: one MCAP file of a run, written through the foxglove SDK.
//!
//! Topics, schemas and frames:
//!
//! | topic                      | schema                     | frame                   |
//! |----------------------------|----------------------------|-------------------------|
//! | `/tf`                      | `foxglove.FrameTransforms` | parent → child, metres  |
//! | `/sensors/<sensor>/points` | `foxglove.PointCloud`      | the sensor's frame      |
//! | `/labels/people`           | `bodyscan.PeopleLabels` (JSON schema) | see [`crate::labels`] |
//! | `/scene`                   | `foxglove.SceneUpdate`     | `world`                 |
//! | `/sensors/<camera>/image`, `depth`, `instance`, `part`, `normals` | `foxglove.RawImage` | `<camera>_optical` |
//! | `/sensors/<camera>/calibration` | `foxglove.CameraCalibration` | `<camera>_optical` |
//! | `/sensors/<camera>/annotations` | `foxglove.ImageAnnotations` | image pixels, top-left corner origin |
//! | `/sensors/<camera>/labels` | `bodyscan.CameraLabels` (JSON schema) | see [`crate::camera`] |
//!
//! This is the Foxglove profile, the default. With [`RecorderOptions::profile`] = [`Profile::Ros2`] the same
//! calls write ROS 2 messages instead ([`crate::ros2`] has that profile's table).
//!
//! Times: every `t_nanos` is nanoseconds since the scenario start. It is used as the message's
//! log time *and* publish time *and* the timestamp inside the message, so a viewer shows the
//! scenario start as 1970-01-01T00:00:00Z. Wall-clock time is never read, so the same calls
//! give a byte-identical file.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard};

use foxglove::messages::{
    line_primitive, points_annotation, scene_entity_deletion, CameraCalibration, Color,
    CubePrimitive, FrameTransform, FrameTransforms, ImageAnnotations, KeyValuePair, LaserScan,
    LinePrimitive, Point2, Point3, PointCloud, PointsAnnotation, Pose, Quaternion, RawImage,
    SceneEntity, SceneEntityDeletion, SceneUpdate, TextAnnotation, Timestamp, Vector3,
};
use foxglove::{
    Channel, Context, McapCompression, McapWriteOptions, McapWriterHandle, PartialMetadata,
    RawChannel, Schema,
};

use crate::camera::{
    camera_labels_json_schema, CameraLabels, CAMERA_LABELS_SCHEMA_NAME, COCO17_SKELETON,
};
use crate::cloud::{pack_points, packed_fields, POINT_STRIDE_BYTES};
use crate::labels::{
    people_labels_json_schema, PeopleLabels, PEOPLE_LABELS_SCHEMA_NAME,
    PEOPLE_LABELS_SCHEMA_VERSION,
};
use crate::output::{resolve_output, OutputKind, OutputTarget};
use crate::ros2::{Profile, Ros2State};
use crate::ExportError;

/// Topic of the transform tree.
pub const TF_TOPIC: &str = "/tf";
/// Topic of the ground-truth people labels.
pub const PEOPLE_TOPIC: &str = "/labels/people";
/// Topic of the 3D scene (skeletons and boxes).
pub const SCENE_TOPIC: &str = "/scene";
/// Frame of the scene entities and of `position_world` labels.
pub const WORLD_FRAME: &str = "world";

/// Topic of a sensor's point clouds: `/sensors/<sensor>/points`.
pub fn points_topic(sensor: &str) -> String {
    format!("/sensors/{sensor}/points")
}

/// A rigid transform `parent_from_child` at a time: a point `p` in `child` is
/// `rotation * p + translation` in `parent`. Translation in metres, rotation a unit quaternion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameTransformRecord<'a> {
    /// Parent frame name, e.g. `"world"`.
    pub parent: &'a str,
    /// Child frame name, e.g. a sensor's name.
    pub child: &'a str,
    /// Position of the child's origin in the parent frame, metres.
    pub translation: glam::Vec3,
    /// Orientation of the child frame in the parent frame (unit quaternion).
    pub rotation: glam::Quat,
}

/// One planar scan line: ranges at equal angle steps, and what the ros2 profile's `LaserScan` also says.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LaserScanRecord<'a> {
    /// Angle of the first and of the last range, radians counter-clockwise about the frame's z from +x.
    pub angle_span_rad: (f32, f32),
    /// Ranges, metres; NaN where nothing returned (the ros2 profile writes +∞ there, as REP-117 asks).
    pub ranges_m: &'a [f32],
    /// Return intensities (sensor-model units), one per range.
    pub intensities: &'a [f32],
    /// Time from one range to the next, seconds.
    pub time_increment_s: f32,
    /// Time from this scan to the next, seconds.
    pub scan_time_s: f32,
    /// The scanner's minimum and maximum range, metres.
    pub range_limits_m: (f32, f32),
}

/// One person's ground-truth geometry for the 3D scene view, all in the `world` frame (+Z up),
/// metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PersonGeometry<'a> {
    /// Person id, ≥ 1 (the `instance` value of the person's points).
    pub id: u32,
    /// Joint names and positions in the world frame, metres.
    pub joints: &'a [(&'a str, glam::Vec3)],
    /// Bones as index pairs into `joints`; drawn as line segments.
    pub bones: &'a [(usize, usize)],
    /// Centre of the person's bounding box in the world frame, metres.
    pub box_center: glam::Vec3,
    /// Full edge lengths of the box along its own x, y, z axes, metres.
    pub box_size: glam::Vec3,
    /// Rotation of the box about world +Z, radians (the body's heading).
    pub yaw_rad: f32,
}

/// How chunks are compressed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChunkCompression {
    /// zstd at `level` (1–22; 0 = zstd's default, 3).
    Zstd {
        /// zstd compression level.
        level: u32,
    },
    /// No compression (fast to write, large files).
    Uncompressed,
}

/// Settings of one recording.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecorderOptions {
    /// Target *uncompressed* chunk size, bytes; `None` = the mcap crate's default (1 MiB).
    /// Smaller chunks cost index space but let readers seek more finely.
    pub chunk_size_bytes: Option<u64>,
    /// Chunk compression; default zstd at zstd's default level.
    pub compression: ChunkCompression,
    /// zstd worker threads. 0 (the default) compresses in the calling thread. The mcap crate's
    /// own default is the machine's physical core count, which would make the compressed bytes
    /// depend on the machine (zstd's output with 0 workers differs from its output with ≥ 1),
    /// so bodyscan pins it. Only with zstd.
    pub compression_threads: u32,
    /// Which message schemas: Foxglove's (the default) or ROS 2's ([`crate::ros2`]).
    pub profile: Profile,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        Self {
            chunk_size_bytes: None,
            compression: ChunkCompression::Zstd { level: 0 },
            compression_threads: 0,
            profile: Profile::Foxglove,
        }
    }
}

/// What [`Recorder::finish`] wrote.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecordingSummary {
    /// The finished file.
    pub path: PathBuf,
    /// Size of the finished file, bytes.
    pub bytes: u64,
    /// Messages written per topic (topics with no message are absent).
    pub messages_per_topic: BTreeMap<String, u64>,
    /// Messages written in all.
    pub total_messages: u64,
}

/// The first I/O error the file writer saw, kept because the foxglove SDK swallows errors of
/// `Channel::log*` (it only emits a `tracing` warning) and we must not report success for a
/// recording whose chunks never reached the disk.
type IoErrorSlot = Arc<Mutex<Option<(io::ErrorKind, String)>>>;

fn lock(slot: &IoErrorSlot) -> MutexGuard<'_, Option<(io::ErrorKind, String)>> {
    // A poisoned lock only means a panic elsewhere; the recorded error is still valid.
    slot.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// A buffered file that remembers its first error (see [`IoErrorSlot`]).
struct TrackedFile {
    inner: BufWriter<File>,
    error: IoErrorSlot,
    /// For a stream (a FIFO, a character device): the bytes written so far, the only position the
    /// MCAP writer asks for when it does not seek.
    stream_position: Option<u64>,
}

impl TrackedFile {
    fn note<T>(&self, result: io::Result<T>) -> io::Result<T> {
        if let Err(e) = &result {
            let mut slot = lock(&self.error);
            if slot.is_none() {
                *slot = Some((e.kind(), e.to_string()));
            }
        }
        result
    }
}

impl Write for TrackedFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let r = self.inner.write(buf);
        if let (Some(position), Ok(n)) = (self.stream_position.as_mut(), &r) {
            *position += *n as u64;
        }
        self.note(r)
    }
    fn flush(&mut self) -> io::Result<()> {
        let r = self.inner.flush();
        self.note(r)
    }
}

impl Seek for TrackedFile {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        let r = match (self.stream_position, pos) {
            (None, _) => self.inner.seek(pos),
            (Some(position), SeekFrom::Current(0)) => Ok(position),
            (Some(_), _) => Err(io::Error::new(
                io::ErrorKind::Unsupported,
                "cannot seek in a stream output",
            )),
        };
        self.note(r)
    }
}

/// Writes one MCAP file: transforms, point clouds, labels and the scene.
///
/// Each recorder owns a fresh `foxglove::Context`, so recorders in one process (parallel tests,
/// shards) never see each other's channels. MCAP channel ids are assigned in the order in which
/// topics get their first message, so the same call sequence gives the same file.
///
/// ```
/// use bodyscan_export::{Recorder, RecorderOptions};
/// use bodyscan_sensors::SweepPoint;
/// # fn main() -> Result<(), bodyscan_export::ExportError> {
/// let dir = std::env::temp_dir().join(format!("bodyscan-doc-{}", std::process::id()));
/// std::fs::create_dir_all(&dir).map_err(|e| bodyscan_export::ExportError::Io {
///     path: dir.clone(), action: "create directory", source: e })?;
/// let path = dir.join("run.mcap");
/// let mut rec = Recorder::create(&path, &RecorderOptions::default())?;
/// let hit = SweepPoint { position: glam::Vec3::new(2.0, 0.0, 0.1), range_m: 2.0, intensity: 0.5,
///                        ring: 0, time_s: 0.0, instance: 1, part: 3 };
/// rec.log_point_cloud("front", "front", 100_000_000, &[hit])?;
/// let summary = rec.finish()?;
/// assert_eq!(summary.messages_per_topic["/sensors/front/points"], 1);
/// assert!(path.exists());
/// # std::fs::remove_dir_all(&dir).ok();
/// # Ok(()) }
/// ```
pub struct Recorder {
    path: PathBuf,
    /// The file written: `<target>.partial` renamed to the target at finish, or a stream written through.
    partial_path: PartialFile,
    kind: OutputKind,
    writer: McapWriterHandle<TrackedFile>,
    io_error: IoErrorSlot,
    /// The profile's own channels and state.
    profile: ProfileChannels,
    /// Point-cloud channels (every layout) by topic, made on first use.
    clouds: BTreeMap<String, Channel<PointCloud>>,
    /// Laser-scan channels by topic, made on a sensor's first scan.
    scans: BTreeMap<String, Channel<LaserScan>>,
    /// JSON channels by topic, made on first use.
    topic_json: BTreeMap<String, Arc<RawChannel>>,
    /// Camera channels by topic, made on their first message.
    camera_images: BTreeMap<String, Channel<RawImage>>,
    calibrations: BTreeMap<String, Channel<CameraCalibration>>,
    image_annotations: BTreeMap<String, Channel<ImageAnnotations>>,
    counts: BTreeMap<String, u64>,
    pub(crate) context: Arc<Context>,
}

/// What a recording keeps for its profile.
enum ProfileChannels {
    /// The Foxglove profile's fixed channels (every other channel is made on first use).
    Foxglove {
        tf: Channel<FrameTransforms>,
        scene: Channel<SceneUpdate>,
        people: Arc<RawChannel>,
    },
    /// The ros2 profile's channels, all made on first use (so no topic has two), and its static
    /// transforms.
    Ros2(Ros2State),
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("path", &self.path)
            .field("counts", &self.counts)
            .finish_non_exhaustive()
    }
}

/// The `.partial` file being written: removed when dropped unless [`PartialFile::keep`] was called, so a
/// recording that fails or is abandoned never leaves a half-written file behind.
struct PartialFile {
    path: PathBuf,
    keep: bool,
}

impl PartialFile {
    /// The file was renamed to its final name: nothing to clean up.
    fn keep(&mut self) {
        self.keep = true;
    }
}

impl std::ops::Deref for PartialFile {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.path
    }
}

impl Drop for PartialFile {
    fn drop(&mut self) {
        if !self.keep {
            // Best effort: the file may not exist (creation failed) or may already be gone.
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// `<path>.partial`, next to `path` so the final rename stays on one file system.
fn partial_path_of(path: &Path) -> Result<PathBuf, ExportError> {
    let name = path
        .file_name()
        .ok_or_else(|| ExportError::invalid(path, "output path has no file name"))?;
    let mut partial = name.to_os_string();
    partial.push(".partial");
    Ok(path.with_file_name(partial))
}

/// The error for a `.partial` file already at `partial`, naming the recover command.
fn stale_partial(partial: &Path) -> ExportError {
    let stem = partial
        .with_extension("")
        .with_extension("")
        .file_name()
        .map_or_else(|| "run".into(), |s| s.to_string_lossy().into_owned());
    let recovered = partial.with_file_name(format!("{stem}.recovered.mcap"));
    ExportError::Output {
        path: partial.to_path_buf(),
        reason: format!(
            "it is left from an earlier run that did not finish (killed or crashed), or another run is writing \
             it now. Recover what it holds with `bodyscan recover {} -o {}`, or delete it; then run again",
            partial.display(),
            recovered.display()
        ),
    }
}

/// The final path of `<target>.partial`.
fn partial_path_target(partial: &Path) -> PathBuf {
    partial.with_extension("")
}

/// A time in nanoseconds as a foxglove timestamp (u32 seconds: good until the year 2106).
fn timestamp(path: &Path, t_nanos: u64) -> Result<Timestamp, ExportError> {
    const NANOS_PER_S: u64 = 1_000_000_000;
    let sec = u32::try_from(t_nanos / NANOS_PER_S).map_err(|_| {
        ExportError::invalid(
            path,
            format!("time {t_nanos} ns does not fit foxglove's u32 seconds"),
        )
    })?;
    // The remainder is < 10^9, so it always fits u32.
    Ok(Timestamp::new(sec, (t_nanos % NANOS_PER_S) as u32))
}

/// Topic components become part of a topic path; keep them to a safe alphabet.
fn check_name(path: &Path, what: &str, name: &str) -> Result<(), ExportError> {
    let ok = !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if ok {
        Ok(())
    } else {
        Err(ExportError::invalid(
            path,
            format!("{what} {name:?} must be non-empty and use only A-Z a-z 0-9 _ -"),
        ))
    }
}

fn check_finite(
    path: &Path,
    what: impl FnOnce() -> String,
    values: &[f32],
) -> Result<(), ExportError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(ExportError::invalid(
            path,
            format!("{} is not finite", what()),
        ))
    }
}

fn vector3(v: glam::Vec3) -> Vector3 {
    Vector3 {
        x: v.x.into(),
        y: v.y.into(),
        z: v.z.into(),
    }
}

fn quaternion(q: glam::Quat) -> Quaternion {
    Quaternion {
        x: q.x.into(),
        y: q.y.into(),
        z: q.z.into(),
        w: q.w.into(),
    }
}

fn identity_pose() -> Pose {
    Pose {
        position: Some(vector3(glam::Vec3::ZERO)),
        orientation: Some(quaternion(glam::Quat::IDENTITY)),
    }
}

/// A fixed colour per person id, so a person keeps their colour through a recording.
pub(crate) fn person_color(id: u32, alpha: f64) -> Color {
    // Tableau 10, which stays distinguishable for the colour-blind in its first few entries.
    const PALETTE: [(f64, f64, f64); 10] = [
        (0.122, 0.467, 0.706),
        (1.000, 0.498, 0.055),
        (0.173, 0.627, 0.173),
        (0.839, 0.153, 0.157),
        (0.580, 0.404, 0.741),
        (0.549, 0.337, 0.294),
        (0.890, 0.467, 0.761),
        (0.498, 0.498, 0.498),
        (0.737, 0.741, 0.133),
        (0.090, 0.745, 0.812),
    ];
    let (r, g, b) = PALETTE[id as usize % PALETTE.len()];
    Color { r, g, b, a: alpha }
}

/// Skeleton line thickness in the scene view, metres.
pub(crate) const BONE_THICKNESS_M: f64 = 0.02;
/// Opacity of the person boxes (0 = invisible, 1 = opaque).
pub(crate) const BOX_ALPHA: f64 = 0.25;

/// The channel of `topic` in `channels`, made with `metadata` on its first message.
fn channel_for<'c, T: foxglove::Encode>(
    context: &Arc<Context>,
    channels: &'c mut BTreeMap<String, Channel<T>>,
    topic: &str,
    metadata: &[(&str, &str)],
) -> &'c Channel<T> {
    channels.entry(topic.to_string()).or_insert_with(|| {
        metadata
            .iter()
            .fold(context.channel_builder(topic), |b, (k, v)| {
                b.add_metadata(k, v)
            })
            .build::<T>()
    })
}

impl Recorder {
    /// Writes to `<path>.partial` and renames to `path` in `finish()`, so a file at `path` is
    /// always complete; a recorder dropped without finishing (an error on the way) removes its
    /// `.partial`. A `.partial` already there (an earlier run killed, or one writing now) is an error
    /// naming `bodyscan recover`; an existing `path` is replaced only at finish.
    ///
    /// A symbolic link at `path` is followed: its target is written (atomically) and the link stays. A
    /// character device or FIFO is written straight through (no `.partial`, no rename, no seeking); a
    /// folder, a missing folder or another special file is refused ([`resolve_output`]).
    pub fn create(path: &Path, options: &RecorderOptions) -> Result<Recorder, ExportError> {
        let OutputTarget { target, kind } = resolve_output(path)?;
        let (file, partial_path) = match kind {
            OutputKind::File => {
                let partial_path = partial_path_of(&target)?;
                // Never over a `.partial` already there: it is an earlier run's unfinished file (killed,
                // crashed) that `bodyscan recover` can still read, or a run writing the same file now.
                let file = File::create_new(&partial_path).map_err(|e| {
                    if e.kind() == io::ErrorKind::AlreadyExists {
                        stale_partial(&partial_path)
                    } else {
                        ExportError::io(&partial_path, "create", e)
                    }
                })?;
                (
                    file,
                    PartialFile {
                        path: partial_path,
                        keep: false,
                    },
                )
            }
            OutputKind::Stream => {
                // Opening a FIFO for writing waits for its reader, as any writer to it does.
                let file = std::fs::OpenOptions::new()
                    .write(true)
                    .open(&target)
                    .map_err(|e| ExportError::io(&target, "open", e))?;
                (
                    file,
                    PartialFile {
                        path: target,
                        keep: true,
                    },
                )
            }
        };
        let io_error = IoErrorSlot::default();
        let tracked = TrackedFile {
            inner: BufWriter::new(file),
            error: io_error.clone(),
            stream_position: (kind == OutputKind::Stream).then_some(0),
        };

        let mut mcap_options = McapWriteOptions::new()
            .chunk_size(Some(
                options
                    .chunk_size_bytes
                    .unwrap_or(McapWriteOptions::DEFAULT_CHUNK_SIZE),
            ))
            .compression_threads(options.compression_threads)
            // A stream cannot seek back to patch chunk headers: chunks are buffered in memory instead.
            .disable_seeking(kind == OutputKind::Stream);
        mcap_options = match options.compression {
            ChunkCompression::Zstd { level } => mcap_options
                .compression(Some(McapCompression::Zstd))
                .compression_level(level),
            ChunkCompression::Uncompressed => mcap_options.compression(None),
        };
        if options.profile == Profile::Ros2 {
            // rosbag2 writes this header profile, and ROS 2 readers (rosbags) refuse a file without it.
            mcap_options = mcap_options.profile("ros2");
        }

        // A context of our own: the global default context is shared by everything in the
        // process, so parallel recorders would write each other's messages.
        let context = Context::new();
        let writer = context
            .mcap_writer_with_options(mcap_options)
            .create(tracked)
            .map_err(|source| Self::write_error(path, &io_error, source))?;

        let profile = match options.profile {
            Profile::Foxglove => {
                let schema_text =
                    serde_json::to_vec(&people_labels_json_schema()).map_err(|source| {
                        ExportError::Json {
                            path: path.to_path_buf(),
                            source,
                        }
                    })?;
                ProfileChannels::Foxglove {
                    tf: context.channel_builder(TF_TOPIC).build::<FrameTransforms>(),
                    scene: context.channel_builder(SCENE_TOPIC).build::<SceneUpdate>(),
                    people: context
                        .channel_builder(PEOPLE_TOPIC)
                        .message_encoding("json")
                        .schema(Schema::new(
                            PEOPLE_LABELS_SCHEMA_NAME,
                            "jsonschema",
                            schema_text,
                        ))
                        .add_metadata("schema_version", &PEOPLE_LABELS_SCHEMA_VERSION.to_string())
                        .build_raw()
                        .map_err(|source| Self::write_error(path, &io_error, source))?,
                }
            }
            Profile::Ros2 => ProfileChannels::Ros2(Ros2State::default()),
        };

        Ok(Recorder {
            path: path.to_path_buf(),
            partial_path,
            kind,
            writer,
            io_error,
            profile,
            clouds: BTreeMap::new(),
            scans: BTreeMap::new(),
            topic_json: BTreeMap::new(),
            camera_images: BTreeMap::new(),
            calibrations: BTreeMap::new(),
            image_annotations: BTreeMap::new(),
            counts: BTreeMap::new(),
            context,
        })
    }

    /// The final path of the recording (it exists only after [`Recorder::finish`]).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether the recording goes to a regular file or straight into a stream (a FIFO, a device).
    pub fn output_kind(&self) -> OutputKind {
        self.kind
    }

    /// The message schemas this recording uses.
    pub fn profile(&self) -> Profile {
        match self.profile {
            ProfileChannels::Foxglove { .. } => Profile::Foxglove,
            ProfileChannels::Ros2(_) => Profile::Ros2,
        }
    }

    /// Whether this recording is in the ros2 profile.
    fn is_ros2(&self) -> bool {
        matches!(self.profile, ProfileChannels::Ros2(_))
    }

    /// The Foxglove profile's fixed channels: `/tf`, `/scene` and `/labels/people`.
    fn foxglove_channels(
        &self,
    ) -> (
        &Channel<FrameTransforms>,
        &Channel<SceneUpdate>,
        &Arc<RawChannel>,
    ) {
        match &self.profile {
            ProfileChannels::Foxglove { tf, scene, people } => (tf, scene, people),
            ProfileChannels::Ros2(_) => {
                unreachable!("every writer sends the ros2 profile to crate::ros2 first")
            }
        }
    }

    /// The ros2 profile's state.
    pub(crate) fn ros2_state(&mut self) -> &mut Ros2State {
        match &mut self.profile {
            ProfileChannels::Ros2(state) => state,
            ProfileChannels::Foxglove { .. } => {
                unreachable!("crate::ros2 is only called in the ros2 profile")
            }
        }
    }

    /// An SDK error of this recording (or the file's own error, if it failed first).
    pub(crate) fn sdk_error(&self, source: foxglove::FoxgloveError) -> ExportError {
        Self::write_error(&self.path, &self.io_error, source)
    }

    /// Messages written so far, per topic.
    pub fn messages_per_topic(&self) -> &BTreeMap<String, u64> {
        &self.counts
    }

    /// An SDK error, unless the file itself failed first (then that is the real cause).
    fn write_error(
        path: &Path,
        slot: &IoErrorSlot,
        source: foxglove::FoxgloveError,
    ) -> ExportError {
        match lock(slot).as_ref() {
            Some((kind, msg)) => ExportError::io(path, "write", io::Error::new(*kind, msg.clone())),
            None => ExportError::McapWrite {
                path: path.to_path_buf(),
                source,
            },
        }
    }

    /// After a log call: did the file write fail? The error is sticky, because the mcap writer
    /// cannot recover from a failed write.
    pub(crate) fn check_io(&mut self, topic: &str) -> Result<(), ExportError> {
        if let Some((kind, msg)) = lock(&self.io_error).as_ref() {
            return Err(ExportError::io(
                &*self.partial_path,
                "write",
                io::Error::new(*kind, msg.clone()),
            ));
        }
        *self.counts.entry(topic.to_string()).or_insert(0) += 1;
        Ok(())
    }

    /// Publishes on `/tf` as `foxglove.FrameTransforms` (all transforms in one message),
    /// timestamp = log time = `t_nanos` (nanoseconds since the scenario start).
    pub fn log_transforms(
        &mut self,
        t_nanos: u64,
        transforms: &[FrameTransformRecord],
    ) -> Result<(), ExportError> {
        let stamp = timestamp(&self.path, t_nanos)?;
        self.check_transforms(transforms)?;
        if self.is_ros2() {
            return self.ros2_transforms(t_nanos, transforms);
        }
        let mut message = FrameTransforms {
            transforms: Vec::with_capacity(transforms.len()),
        };
        for t in transforms {
            message.transforms.push(FrameTransform {
                timestamp: Some(stamp),
                parent_frame_id: t.parent.to_string(),
                child_frame_id: t.child.to_string(),
                translation: Some(vector3(t.translation)),
                rotation: Some(quaternion(t.rotation)),
            });
        }
        self.foxglove_channels().0.log_with_time(&message, t_nanos);
        self.check_io(TF_TOPIC)
    }

    /// Publishes transforms that never change (a sensor's mount): in the ros2 profile on `/tf_static`, each
    /// once ([`crate::ros2`]); in the Foxglove profile on `/tf` like any other, where viewers keep the
    /// last transform of each frame.
    pub fn log_static_transforms(
        &mut self,
        t_nanos: u64,
        transforms: &[FrameTransformRecord],
    ) -> Result<(), ExportError> {
        if !self.is_ros2() {
            return self.log_transforms(t_nanos, transforms);
        }
        timestamp(&self.path, t_nanos)?;
        self.check_transforms(transforms)?;
        self.ros2_static_transforms(t_nanos, transforms)
    }

    /// Frame names non-empty, numbers finite.
    fn check_transforms(&self, transforms: &[FrameTransformRecord]) -> Result<(), ExportError> {
        for (i, t) in transforms.iter().enumerate() {
            if t.parent.is_empty() || t.child.is_empty() {
                return Err(ExportError::invalid(
                    &self.path,
                    format!("transform {i} has an empty frame name"),
                ));
            }
            let what = || format!("transform {} ← {}", t.parent, t.child);
            check_finite(&self.path, what, &t.translation.to_array())?;
            check_finite(&self.path, what, &t.rotation.to_array())?;
        }
        Ok(())
    }

    /// Publishes one sweep on `/sensors/<sensor>/points` as `foxglove.PointCloud` in `frame_id`,
    /// with fields x, y, z, intensity, time (FLOAT32), instance (UINT32), ring, part (UINT16),
    /// packed as [`crate::POINT_FIELDS`] describes (28-byte stride). Timestamp = log time =
    /// `t_nanos` (the sweep's start, nanoseconds since the scenario start); each point's `time`
    /// is seconds after it. Points keep their order, misses included (NaN positions).
    pub fn log_point_cloud(
        &mut self,
        sensor: &str,
        frame_id: &str,
        t_nanos: u64,
        points: &[bodyscan_sensors::SweepPoint],
    ) -> Result<(), ExportError> {
        self.log_organised_cloud(sensor, frame_id, t_nanos, 1, points)
    }

    /// [`Recorder::log_point_cloud`] for an organised cloud of `rows` rows (a LiDAR's rings, points
    /// ring-major): the ros2 profile's `PointCloud2` has `height = rows`, `width = points / rows`; the
    /// Foxglove profile's `PointCloud` has no shape and is the same as with one row.
    pub fn log_organised_cloud(
        &mut self,
        sensor: &str,
        frame_id: &str,
        t_nanos: u64,
        rows: usize,
        points: &[bodyscan_sensors::SweepPoint],
    ) -> Result<(), ExportError> {
        check_name(&self.path, "sensor name", sensor)?;
        self.log_packed_cloud(
            &points_topic(sensor),
            frame_id,
            t_nanos,
            rows,
            (POINT_STRIDE_BYTES, packed_fields()),
            pack_points(points),
            &[("sensor", sensor)],
        )
    }

    /// Publishes one planar scan on `/sensors/<sensor>/scan` as `foxglove.LaserScan` in `frame_id`: ranges
    /// (metres; NaN where nothing returned) at equal steps from `start_angle_rad` to `end_angle_rad`
    /// (counter-clockwise about the frame's z from +x), and their intensities.
    pub fn log_laser_scan(
        &mut self,
        sensor: &str,
        frame_id: &str,
        t_nanos: u64,
        scan: &LaserScanRecord,
    ) -> Result<(), ExportError> {
        check_name(&self.path, "sensor name", sensor)?;
        let stamp = timestamp(&self.path, t_nanos)?;
        let topic = format!("/sensors/{sensor}/scan");
        if self.is_ros2() {
            return self.ros2_laser_scan(&topic, frame_id, t_nanos, scan);
        }
        let LaserScanRecord {
            angle_span_rad: (start_angle_rad, end_angle_rad),
            ranges_m,
            intensities,
            ..
        } = *scan;
        let channel = channel_for(&self.context, &mut self.scans, &topic, &[]);
        let message = LaserScan {
            timestamp: Some(stamp),
            frame_id: frame_id.to_string(),
            pose: Some(identity_pose()),
            start_angle: start_angle_rad.into(),
            end_angle: end_angle_rad.into(),
            ranges: ranges_m.iter().map(|&r| r.into()).collect(),
            intensities: intensities.iter().map(|&i| i.into()).collect(),
        };
        channel.log_with_time(&message, t_nanos);
        self.check_io(&topic)
    }

    /// Publishes a `foxglove.PointCloud` of any packed layout on `topic` in `frame_id` (identity pose),
    /// timestamp = log time = `t_nanos`; the channel gets `metadata` when it is made.
    ///
    /// `rows` is the cloud's height in the ros2 profile (`data` holds `rows` equal rows of points).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn log_packed_cloud(
        &mut self,
        topic: &str,
        frame_id: &str,
        t_nanos: u64,
        rows: usize,
        (point_stride, fields): (u32, Vec<foxglove::messages::PackedElementField>),
        data: Vec<u8>,
        metadata: &[(&str, &str)],
    ) -> Result<(), ExportError> {
        if frame_id.is_empty() {
            return Err(ExportError::invalid(&self.path, "empty frame id"));
        }
        let stamp = timestamp(&self.path, t_nanos)?;
        if self.is_ros2() {
            return self.ros2_cloud(
                topic,
                frame_id,
                t_nanos,
                rows,
                (point_stride, &fields),
                &data,
                metadata,
            );
        }
        let channel = channel_for(&self.context, &mut self.clouds, topic, metadata);
        let message = PointCloud {
            timestamp: Some(stamp),
            frame_id: frame_id.to_string(),
            pose: Some(identity_pose()),
            point_stride,
            fields,
            data: data.into(),
        };
        channel.log_with_time(&message, t_nanos);
        self.check_io(topic)
    }

    /// Publishes `value` as JSON on `topic` with the JSON schema `schema` named `schema_name` (made on
    /// the topic's first message), log time = `t_nanos`.
    pub(crate) fn log_json<T: serde::Serialize>(
        &mut self,
        topic: &str,
        (schema_name, schema): (&str, &serde_json::Value),
        t_nanos: u64,
        value: &T,
    ) -> Result<(), ExportError> {
        let json_error = |path: &Path| {
            let path = path.to_path_buf();
            move |source| ExportError::Json { path, source }
        };
        if self.is_ros2() {
            let json = serde_json::to_vec(value).map_err(json_error(&self.path))?;
            return self.ros2_json(topic, (schema_name, schema), t_nanos, &json);
        }
        if !self.topic_json.contains_key(topic) {
            let schema = serde_json::to_vec(schema).map_err(json_error(&self.path))?;
            let channel = self
                .context
                .channel_builder(topic)
                .message_encoding("json")
                .schema(Schema::new(schema_name, "jsonschema", schema))
                .build_raw()
                .map_err(|source| Self::write_error(&self.path, &self.io_error, source))?;
            self.topic_json.insert(topic.to_string(), channel);
        }
        let json = serde_json::to_vec(value).map_err(json_error(&self.path))?;
        self.topic_json[topic].log_with_meta(&json, PartialMetadata::with_log_time(t_nanos));
        self.check_io(topic)
    }

    /// Publishes one IMU sample on `/sensors/<frame_id>/imu`: JSON, schema [`crate::imu_json_schema`],
    /// log time = the sample time.
    pub fn log_imu(&mut self, sample: &crate::ImuMessage) -> Result<(), ExportError> {
        self.log_imu_with_covariance(sample, &crate::ImuCovariance::default())
    }

    /// [`Recorder::log_imu`] with the noise the ros2 profile's `sensor_msgs/Imu` states (the Foxglove
    /// profile's JSON has none); in the ros2 profile the JSON goes to `/sensors/<frame_id>/imu_labels`.
    pub fn log_imu_with_covariance(
        &mut self,
        sample: &crate::ImuMessage,
        covariance: &crate::ImuCovariance,
    ) -> Result<(), ExportError> {
        check_name(&self.path, "IMU name", &sample.frame_id)?;
        if !sample.is_finite() {
            return Err(ExportError::invalid(
                &self.path,
                format!(
                    "IMU {} sample at {} ns is not finite",
                    sample.frame_id, sample.t_ns
                ),
            ));
        }
        let topic = format!("/sensors/{}/imu", sample.frame_id);
        if self.is_ros2() {
            return self.ros2_imu(&topic, sample, covariance);
        }
        self.log_json(
            &topic,
            (crate::IMU_SCHEMA_NAME, &crate::imu_json_schema()),
            sample.t_ns,
            sample,
        )
    }

    /// Publishes one [`PeopleLabels`] on `/labels/people`: JSON, schema
    /// [`people_labels_json_schema`] (schema encoding `jsonschema`), log time = `t_nanos`.
    /// Fails without writing if a value is NaN or infinite (JSON cannot carry those).
    pub fn log_people(&mut self, t_nanos: u64, labels: &PeopleLabels) -> Result<(), ExportError> {
        check_name(&self.path, "sensor name", &labels.sensor)?;
        if let Some(field) = labels.first_non_finite() {
            return Err(ExportError::invalid(
                &self.path,
                format!(
                    "label {field} of sensor {} sweep {} is not finite",
                    labels.sensor, labels.sweep
                ),
            ));
        }
        let json = serde_json::to_vec(labels).map_err(|source| ExportError::Json {
            path: self.path.clone(),
            source,
        })?;
        if self.is_ros2() {
            return self.ros2_json(
                PEOPLE_TOPIC,
                (PEOPLE_LABELS_SCHEMA_NAME, &people_labels_json_schema()),
                t_nanos,
                &json,
            );
        }
        self.foxglove_channels()
            .2
            .log_with_meta(&json, PartialMetadata::with_log_time(t_nanos));
        self.check_io(PEOPLE_TOPIC)
    }

    /// Publishes `/scene` as `foxglove.SceneUpdate` in frame `world`: per person an entity
    /// `person/<id>` with a `LINE_LIST` line primitive for the bones and a semi-transparent cube
    /// for the box.
    ///
    /// Each update *replaces the whole scene*: it starts with a delete-all at `t_nanos`, and its
    /// entities have no lifetime (they stay until the next update). So people who leave vanish
    /// at the next update, and the view is right at any sweep rate (a fixed lifetime would
    /// flicker below its rate and smear above it).
    pub fn log_scene(
        &mut self,
        t_nanos: u64,
        people: &[PersonGeometry],
    ) -> Result<(), ExportError> {
        let stamp = timestamp(&self.path, t_nanos)?;
        let mut ids: Vec<u32> = people.iter().map(|p| p.id).collect();
        ids.sort_unstable();
        if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
            return Err(ExportError::invalid(
                &self.path,
                format!("person id {} appears twice in one scene update", w[0]),
            ));
        }
        let mut entities = Vec::with_capacity(people.len());
        for person in people {
            let id = person.id;
            let mut indices = Vec::with_capacity(person.bones.len() * 2);
            for &(a, b) in person.bones {
                if a >= person.joints.len() || b >= person.joints.len() {
                    return Err(ExportError::invalid(
                        &self.path,
                        format!(
                            "person {id}: bone ({a}, {b}) indexes past its {} joints",
                            person.joints.len()
                        ),
                    ));
                }
                // Indices < joints.len(); a skeleton has far fewer than 2^32 joints.
                indices.push(a as u32);
                indices.push(b as u32);
            }
            let mut points = Vec::with_capacity(person.joints.len());
            for (name, p) in person.joints {
                check_finite(
                    &self.path,
                    || format!("person {id} joint {name}"),
                    &p.to_array(),
                )?;
                points.push(Point3 {
                    x: p.x.into(),
                    y: p.y.into(),
                    z: p.z.into(),
                });
            }
            check_finite(
                &self.path,
                || format!("person {id} box"),
                &[
                    person.box_center.x,
                    person.box_center.y,
                    person.box_center.z,
                    person.box_size.x,
                    person.box_size.y,
                    person.box_size.z,
                    person.yaw_rad,
                ],
            )?;
            entities.push(SceneEntity {
                timestamp: Some(stamp),
                frame_id: WORLD_FRAME.to_string(),
                id: format!("person/{id}"),
                lifetime: None,
                frame_locked: false,
                metadata: vec![KeyValuePair {
                    key: "person_id".to_string(),
                    value: id.to_string(),
                }],
                lines: vec![LinePrimitive {
                    r#type: line_primitive::Type::LineList as i32,
                    pose: Some(identity_pose()),
                    thickness: BONE_THICKNESS_M,
                    scale_invariant: false,
                    points,
                    color: Some(person_color(id, 1.0)),
                    colors: Vec::new(),
                    indices,
                }],
                cubes: vec![CubePrimitive {
                    pose: Some(Pose {
                        position: Some(vector3(person.box_center)),
                        orientation: Some(quaternion(glam::Quat::from_rotation_z(person.yaw_rad))),
                    }),
                    size: Some(vector3(person.box_size)),
                    color: Some(person_color(id, BOX_ALPHA)),
                }],
                ..Default::default()
            });
        }
        if self.is_ros2() {
            return self.ros2_scene(t_nanos, people);
        }
        let message = SceneUpdate {
            deletions: vec![SceneEntityDeletion {
                timestamp: Some(stamp),
                r#type: scene_entity_deletion::Type::All as i32,
                id: String::new(),
            }],
            entities,
        };
        self.foxglove_channels().1.log_with_time(&message, t_nanos);
        self.check_io(SCENE_TOPIC)
    }

    /// Writes an MCAP metadata record `name` (e.g. `"scenario"` with the scenario text and
    /// seed). Note: the foxglove SDK writes nothing for an empty `entries`, and each record
    /// closes the current chunk, so write metadata at the start or the end, not per sweep.
    pub fn write_metadata(
        &mut self,
        name: &str,
        entries: BTreeMap<String, String>,
    ) -> Result<(), ExportError> {
        if name.is_empty() {
            return Err(ExportError::invalid(&self.path, "empty metadata name"));
        }
        self.writer
            .write_metadata(name, entries)
            .map_err(|source| Self::write_error(&self.partial_path, &self.io_error, source))
    }

    /// Finishes the MCAP (summary section, indexes, footer), flushes it to disk and renames
    /// `<path>.partial` to `path`. Works at any point, also with no message at all.
    pub fn finish(self) -> Result<RecordingSummary, ExportError> {
        let Recorder {
            path,
            mut partial_path,
            kind,
            writer,
            io_error,
            counts,
            ..
        } = self;
        let tracked = writer
            .close()
            .map_err(|source| Self::write_error(&partial_path, &io_error, source))?;
        // The summary is written by `close`; a failure there shows up here.
        if let Some((kind, msg)) = lock(&io_error).as_ref() {
            return Err(ExportError::io(
                &*partial_path,
                "write",
                io::Error::new(*kind, msg.clone()),
            ));
        }
        let stream_bytes = tracked.stream_position;
        let file = tracked
            .inner
            .into_inner()
            .map_err(|e| ExportError::io(&*partial_path, "flush", e.into_error()))?;
        let total_messages = counts.values().sum();
        if let (OutputKind::Stream, Some(bytes)) = (kind, stream_bytes) {
            // Written through: nothing to sync (a FIFO or /dev/null cannot) or rename.
            return Ok(RecordingSummary {
                path,
                bytes,
                messages_per_topic: counts,
                total_messages,
            });
        }
        // Durable before the rename: a file at `path` must be complete even after a power cut.
        file.sync_all()
            .map_err(|e| ExportError::io(&*partial_path, "sync", e))?;
        let bytes = file
            .metadata()
            .map_err(|e| ExportError::io(&*partial_path, "stat", e))?
            .len();
        drop(file);
        // The target: `path` itself, or the file a symbolic link at `path` leads to (the link stays).
        let target = partial_path_target(&partial_path);
        std::fs::rename(&*partial_path, &target)
            .map_err(|e| ExportError::io(&target, "rename", e))?;
        partial_path.keep();
        Ok(RecordingSummary {
            path,
            bytes,
            messages_per_topic: counts,
            total_messages,
        })
    }
}

/// The pixels of one camera image, row-major, top row first.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CameraImage<'a> {
    /// 8-bit sRGB colour, 3 bytes per pixel (`rgb8`).
    Rgb8(&'a [u8]),
    /// Metric depth along the optical axis, metres, NaN = invalid (`32FC1`).
    Depth32F(&'a [f32]),
    /// 16-bit ids: instance or body part (`16UC1`).
    Mono16(&'a [u16]),
}

/// A camera's calibration as ROS `CameraInfo` has it (`plumb_bob`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraCalibrationRecord {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Distortion `[k1, k2, p1, p2, k3]`.
    pub d: [f64; 5],
    /// Intrinsic matrix, row-major.
    pub k: [f64; 9],
    /// Projection matrix, row-major.
    pub p: [f64; 12],
}

/// Topic of one of a camera's streams: `/sensors/<camera>/<stream>` (`image`, `depth`, `instance`,
/// `part`, `calibration`, `annotations`, `labels`).
pub fn camera_topic(camera: &str, stream: &str) -> String {
    format!("/sensors/{camera}/{stream}")
}

// Cameras: images, calibration, 2D annotations and labels, each on its camera's own topics.
impl Recorder {
    /// Publishes an image on `/sensors/<camera>/<stream>` as `foxglove.RawImage` in `frame_id` (the
    /// camera's optical frame), timestamp = log time = `t_nanos`.
    pub fn log_camera_image(
        &mut self,
        camera: &str,
        stream: &str,
        frame_id: &str,
        t_nanos: u64,
        (width, height): (u32, u32),
        image: CameraImage,
    ) -> Result<(), ExportError> {
        check_name(&self.path, "camera name", camera)?;
        check_name(&self.path, "image stream", stream)?;
        self.log_image_on(
            &camera_topic(camera, stream),
            frame_id,
            t_nanos,
            (width, height),
            image,
        )
    }

    /// Publishes an image on `topic` as `foxglove.RawImage` in `frame_id`, timestamp = log time = `t_nanos`.
    pub(crate) fn log_image_on(
        &mut self,
        topic: &str,
        frame_id: &str,
        t_nanos: u64,
        (width, height): (u32, u32),
        image: CameraImage,
    ) -> Result<(), ExportError> {
        let stamp = timestamp(&self.path, t_nanos)?;
        let pixels = width as usize * height as usize;
        let (encoding, step, data, len): (&str, u32, Vec<u8>, usize) = match image {
            CameraImage::Rgb8(d) => ("rgb8", 3 * width, d.to_vec(), d.len() / 3),
            CameraImage::Depth32F(d) => (
                "32FC1",
                4 * width,
                d.iter().flat_map(|v| v.to_le_bytes()).collect(),
                d.len(),
            ),
            CameraImage::Mono16(d) => (
                "16UC1",
                2 * width,
                d.iter().flat_map(|v| v.to_le_bytes()).collect(),
                d.len(),
            ),
        };
        if len != pixels || data.len() != step as usize * height as usize {
            return Err(ExportError::invalid(
                &self.path,
                format!("{topic}: {len} pixels for a {width} × {height} image"),
            ));
        }
        if self.is_ros2() {
            return self.ros2_image(
                topic,
                frame_id,
                t_nanos,
                (width, height, step),
                encoding,
                &data,
            );
        }
        let channel = channel_for(&self.context, &mut self.camera_images, topic, &[]);
        let message = RawImage {
            timestamp: Some(stamp),
            frame_id: frame_id.to_string(),
            width,
            height,
            encoding: encoding.to_string(),
            step,
            data: data.into(),
        };
        channel.log_with_time(&message, t_nanos);
        self.check_io(topic)
    }

    /// Publishes the calibration on `/sensors/<camera>/calibration` as `foxglove.CameraCalibration`
    /// (`plumb_bob`, R = identity) in `frame_id`, the optical frame.
    pub fn log_camera_calibration(
        &mut self,
        camera: &str,
        frame_id: &str,
        t_nanos: u64,
        calibration: &CameraCalibrationRecord,
    ) -> Result<(), ExportError> {
        check_name(&self.path, "camera name", camera)?;
        let stamp = timestamp(&self.path, t_nanos)?;
        let c = calibration;
        let all: Vec<f32> =
            c.d.iter()
                .chain(&c.k)
                .chain(&c.p)
                .map(|&v| v as f32)
                .collect();
        check_finite(&self.path, || format!("camera {camera} calibration"), &all)?;
        if self.is_ros2() {
            return self.ros2_camera_info(camera, frame_id, t_nanos, calibration);
        }
        let topic = camera_topic(camera, "calibration");
        let channel = channel_for(&self.context, &mut self.calibrations, &topic, &[]);
        let message = CameraCalibration {
            timestamp: Some(stamp),
            frame_id: frame_id.to_string(),
            width: c.width,
            height: c.height,
            distortion_model: "plumb_bob".to_string(),
            d: c.d.to_vec(),
            k: c.k.to_vec(),
            r: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: c.p.to_vec(),
        };
        channel.log_with_time(&message, t_nanos);
        self.check_io(&topic)
    }

    /// Publishes a frame's 2D ground truth on `/sensors/<camera>/annotations` as
    /// `foxglove.ImageAnnotations`: per person the visible keypoints (filled) and occluded ones (outlined),
    /// the skeleton between them, the person box and the foot boxes with their class.
    pub fn log_image_annotations(
        &mut self,
        t_nanos: u64,
        labels: &CameraLabels,
    ) -> Result<(), ExportError> {
        check_name(&self.path, "camera name", &labels.camera)?;
        let stamp = timestamp(&self.path, t_nanos)?;
        let point = |x: f32, y: f32| Point2 {
            x: x.into(),
            y: y.into(),
        };
        let mut message = ImageAnnotations {
            timestamp: Some(stamp),
            ..Default::default()
        };
        let box_points = |b: [f32; 4]| {
            vec![
                point(b[0], b[1]),
                point(b[0] + b[2], b[1]),
                point(b[0] + b[2], b[1] + b[3]),
                point(b[0], b[1] + b[3]),
            ]
        };
        let outline =
            |points: Vec<Point2>, color: Color, kind: points_annotation::Type| PointsAnnotation {
                timestamp: Some(stamp),
                r#type: kind as i32,
                points,
                outline_color: Some(color),
                thickness: 2.0,
                ..Default::default()
            };
        for p in &labels.people {
            let color = person_color(p.id, 1.0);
            if let Some(b) = p.bbox_xywh {
                message.points.push(outline(
                    box_points(b),
                    color,
                    points_annotation::Type::LineLoop,
                ));
                message.texts.push(TextAnnotation {
                    timestamp: Some(stamp),
                    position: Some(point(b[0], b[1] - 4.0)),
                    text: format!("person {}", p.id),
                    font_size: 14.0,
                    text_color: Some(color),
                    background_color: Some(Color {
                        r: 0.0,
                        g: 0.0,
                        b: 0.0,
                        a: 0.5,
                    }),
                    ..Default::default()
                });
            }
            let seen = |i: usize| p.keypoints.get(i).filter(|k| k[2] > 0.0);
            let mut bones = Vec::new();
            for [a, b] in COCO17_SKELETON {
                if let (Some(ka), Some(kb)) = (seen(a as usize - 1), seen(b as usize - 1)) {
                    bones.push(point(ka[0], ka[1]));
                    bones.push(point(kb[0], kb[1]));
                }
            }
            if !bones.is_empty() {
                message
                    .points
                    .push(outline(bones, color, points_annotation::Type::LineList));
            }
            for k in p.keypoints.iter().filter(|k| k[2] > 0.0) {
                let visible = k[2] > 1.5;
                message.circles.push(foxglove::messages::CircleAnnotation {
                    timestamp: Some(stamp),
                    position: Some(point(k[0], k[1])),
                    diameter: 7.0,
                    thickness: 2.0,
                    fill_color: Some(if visible {
                        color
                    } else {
                        Color { a: 0.0, ..color }
                    }),
                    outline_color: Some(color),
                    ..Default::default()
                });
            }
            for f in &p.feet {
                let Some(b) = f.bbox_xywh else { continue };
                let c = if f.class == "on_ground" {
                    Color {
                        r: 0.1,
                        g: 0.9,
                        b: 0.2,
                        a: 1.0,
                    }
                } else {
                    Color {
                        r: 1.0,
                        g: 0.3,
                        b: 0.1,
                        a: 1.0,
                    }
                };
                message
                    .points
                    .push(outline(box_points(b), c, points_annotation::Type::LineLoop));
                message.texts.push(TextAnnotation {
                    timestamp: Some(stamp),
                    position: Some(point(b[0], b[1] + b[3] + 14.0)),
                    text: format!("{} {:.2} m", f.class, f.ground_distance_m),
                    font_size: 12.0,
                    text_color: Some(c),
                    background_color: Some(Color {
                        r: 0.0,
                        g: 0.0,
                        b: 0.0,
                        a: 0.5,
                    }),
                    ..Default::default()
                });
            }
        }
        if self.is_ros2() {
            // No 2D annotations in the ros2 profile (no message type for them that every ROS 2
            // distribution has): the camera's labels carry the same boxes and keypoints.
            return Ok(());
        }
        let topic = camera_topic(&labels.camera, "annotations");
        let channel = channel_for(&self.context, &mut self.image_annotations, &topic, &[]);
        channel.log_with_time(&message, t_nanos);
        self.check_io(&topic)
    }

    /// Publishes a frame's labels on `/sensors/<camera>/labels`: JSON, schema
    /// [`crate::camera_labels_json_schema`]. Fails without writing if a value is not finite.
    pub fn log_camera_labels(
        &mut self,
        t_nanos: u64,
        labels: &CameraLabels,
    ) -> Result<(), ExportError> {
        check_name(&self.path, "camera name", &labels.camera)?;
        if !labels.is_finite() {
            return Err(ExportError::invalid(
                &self.path,
                format!(
                    "camera {} frame {} has a non-finite label",
                    labels.camera, labels.frame
                ),
            ));
        }
        let topic = camera_topic(&labels.camera, "labels");
        self.log_json(
            &topic,
            (CAMERA_LABELS_SCHEMA_NAME, &camera_labels_json_schema()),
            t_nanos,
            labels,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_abandoned_recording_leaves_nothing_and_a_finished_one_only_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.mcap");
        let partial = dir.path().join("run.mcap.partial");
        let recorder = Recorder::create(&path, &RecorderOptions::default()).unwrap();
        assert!(partial.exists());
        drop(recorder);
        assert!(!partial.exists() && !path.exists());
        let recorder = Recorder::create(&path, &RecorderOptions::default()).unwrap();
        recorder.finish().unwrap();
        assert!(path.exists() && !partial.exists());
    }
}
