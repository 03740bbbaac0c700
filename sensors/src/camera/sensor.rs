//! A camera through a run: its frames in order, each rendered and annotated.

use bodyscan_sim::time::{SimDuration, SimTime};
use bodyscan_sim::world::World;

use crate::camera::{CameraFrame, CameraRenderer, PersonAnnotation, PinholeCamera};
use crate::mount::SensorTrack;

/// A camera through a run.
pub struct CameraSensor<'w> {
    name: &'w str,
    camera: &'w PinholeCamera,
    track: &'w SensorTrack,
    renderer: CameraRenderer<'w>,
    next: u64,
    pub(crate) frames: u64,
}

/// One camera frame and its 2D ground truth.
pub struct FrameCapture<'w> {
    /// Camera name (its body frame id; the optical frame is `<name>_optical`).
    pub sensor: &'w str,
    /// The camera.
    pub camera: &'w PinholeCamera,
    /// Its mount and platform motion.
    pub track: &'w SensorTrack,
    /// The rendered frame.
    pub frame: CameraFrame,
    /// Every person's annotation in this frame, in world order.
    pub people: Vec<PersonAnnotation>,
}

impl<'w> CameraSensor<'w> {
    /// `camera` named `name` on `track`, rendering the frames that start within `duration_nanos`.
    pub fn new(
        name: &'w str,
        camera: &'w PinholeCamera,
        track: &'w SensorTrack,
        world: &'w World,
        duration_nanos: SimDuration,
    ) -> CameraSensor<'w> {
        CameraSensor {
            name,
            camera,
            track,
            renderer: CameraRenderer::new(camera, track, world),
            next: 0,
            frames: camera.frames_in(duration_nanos),
        }
    }

    /// Start of the next frame, if any is left.
    pub(crate) fn next_capture(&self) -> Option<SimTime> {
        (self.next < self.frames).then(|| self.camera.frame_start(self.next))
    }

    /// Renders and annotates the next frame.
    pub(crate) fn capture(&mut self) -> FrameCapture<'w> {
        let frame = self.renderer.render(self.next);
        let people = self.renderer.annotate(&frame);
        self.next += 1;
        FrameCapture {
            sensor: self.name,
            camera: self.camera,
            track: self.track,
            frame,
            people,
        }
    }
}
