//! 2D ground truth of one frame: COCO-17 keypoints with visibility decided by a ray test, person boxes
//! from the visible mask, and seed 003's foot boxes labelled on the ground or in the air.
//!
//! Pixel coordinates here follow OpenCV (pixel `u` spans `[u − 0.5, u + 0.5)`), like
//! [`crate::camera::Intrinsics`]; exporters that use the image's corner as origin add 0.5.

use glam::{DVec2, Vec3};

use bodyscan_human::{foot_contact, Joint};
use bodyscan_sim::geometry::Ray;
use bodyscan_sim::time::{SimDuration, SimTime};
use bodyscan_sim::world::{CastScene, PersonId};

use crate::camera::render::{CameraFrame, CameraRenderer};
use crate::crossing::crossing_time;

/// COCO keypoint visibility: the `v` of COCO's `[x, y, v]` triples.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Visibility {
    /// Not in the image (behind the camera, outside the frame or the lens's field): COCO v = 0.
    Outside = 0,
    /// In the frame but hidden behind something (another person, furniture, the body itself): v = 1.
    Occluded = 1,
    /// Seen: v = 2.
    Visible = 2,
}

/// A keypoint's first surface along the line of sight may be the person's own skin this far in front of
/// the joint centre and still count as seen (joint centres lie inside limbs: knees ~5 cm, hips ~10 cm).
pub const SELF_OCCLUSION_TOLERANCE_M: f32 = 0.15;

/// One keypoint in the image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Keypoint2d {
    /// Pixel coordinates (OpenCV convention), where the calibrated camera projects it; NaN if it does not
    /// project (behind the camera or outside the lens's field).
    pub pixel: DVec2,
    /// Seen, hidden or outside.
    pub visibility: Visibility,
    /// Depth along the optical axis, metres (negative behind the camera).
    pub depth_m: f32,
}

/// An axis-aligned box of whole pixels, inclusive pixel indices.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PixelBox {
    /// Leftmost column.
    pub u_min: u32,
    /// Top row.
    pub v_min: u32,
    /// Rightmost column.
    pub u_max: u32,
    /// Bottom row.
    pub v_max: u32,
}

impl PixelBox {
    fn of(u: u32, v: u32) -> PixelBox {
        PixelBox {
            u_min: u,
            v_min: v,
            u_max: u,
            v_max: v,
        }
    }
    fn extend(&mut self, u: u32, v: u32) {
        self.u_min = self.u_min.min(u);
        self.v_min = self.v_min.min(v);
        self.u_max = self.u_max.max(u);
        self.v_max = self.v_max.max(v);
    }

    /// COCO `[x, y, width, height]` with the image's top-left corner at (0, 0).
    pub fn coco_xywh(&self) -> [f32; 4] {
        [
            self.u_min as f32,
            self.v_min as f32,
            (self.u_max - self.u_min + 1) as f32,
            (self.v_max - self.v_min + 1) as f32,
        ]
    }

    /// Centre, pixel coordinates (OpenCV convention).
    pub fn center(&self) -> DVec2 {
        DVec2::new(
            0.5 * (self.u_min + self.u_max) as f64,
            0.5 * (self.v_min + self.v_max) as f64,
        )
    }
}

/// Seed 003's foot label.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FootAnnotation {
    /// Box around the foot's visible pixels (part `left_foot` / `right_foot`); `None` if none is seen.
    pub bbox: Option<PixelBox>,
    /// Visible pixels of the foot.
    pub pixels: u32,
    /// Class 0 of seed 003: the foot rests on the ground (ankle or toe within 2 cm of standing height).
    pub on_ground: bool,
    /// How far the foot is lifted: the lower of ankle and toe above their standing height, metres.
    pub lift_m: f32,
    /// Horizontal distance from the camera's optical centre to the foot (midpoint of ankle and toe),
    /// metres: the distance seed 003 estimates as h·tan β.
    pub ground_distance_m: f32,
    /// Midpoint of ankle and toe, world frame, metres.
    pub position_world: Vec3,
}

/// One person's 2D ground truth in one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct PersonAnnotation {
    /// Index into `World::people`.
    pub person: usize,
    /// Instance id (the value of the person's pixels).
    pub id: PersonId,
    /// The instant the labels are for (a rolling shutter's row time at the person), ns.
    pub t_nanos: SimTime,
    /// COCO-17 keypoints in COCO order.
    pub keypoints: [Keypoint2d; 17],
    /// The same keypoints, world frame, metres.
    pub keypoints_world: [Vec3; 17],
    /// Box around the person's visible pixels; `None` when no pixel shows them.
    pub bbox: Option<PixelBox>,
    /// Pixels showing the person.
    pub visible_pixels: u32,
    /// Left and right foot.
    pub feet: [FootAnnotation; 2],
    /// Horizontal distance from the optical centre to the person's floor point, metres.
    pub ground_distance_m: f32,
}

impl PersonAnnotation {
    /// Whether any of the person is in the picture (a visible pixel or a keypoint inside the frame).
    pub fn in_view(&self) -> bool {
        self.visible_pixels > 0
            || self
                .keypoints
                .iter()
                .any(|k| k.visibility != Visibility::Outside)
    }
}

impl CameraRenderer<'_> {
    /// The 2D ground truth of `frame`, the frame this renderer rendered last, for every person of the
    /// world in the world's order.
    pub fn annotate(&self, frame: &CameraFrame) -> Vec<PersonAnnotation> {
        let camera = self.camera;
        let intrinsics = camera.intrinsics();
        let (w, h) = (frame.width as usize, frame.height as usize);
        // Boxes and counts from the masks, one pass.
        // Per person (index into `World::people`).
        let people = self.world.people.len();
        let mut boxes: Vec<Option<PixelBox>> = vec![None; people];
        let mut counts = vec![0u32; people];
        let mut foot_boxes: Vec<[Option<PixelBox>; 2]> = vec![[None, None]; people];
        let mut foot_counts = vec![[0u32; 2]; people];
        const LEFT_FOOT: u16 = bodyscan_human::BodyPart::LeftFoot.id();
        const RIGHT_FOOT: u16 = bodyscan_human::BodyPart::RightFoot.id();
        for v in 0..h {
            for u in 0..w {
                let Some(id) = self
                    .world
                    .index_of_instance(u32::from(frame.instance[v * w + u]))
                else {
                    continue;
                };
                let (uu, vv) = (u as u32, v as u32);
                counts[id] += 1;
                match &mut boxes[id] {
                    Some(b) => b.extend(uu, vv),
                    b => *b = Some(PixelBox::of(uu, vv)),
                }
                let side = match frame.part[v * w + u] {
                    LEFT_FOOT => 0,
                    RIGHT_FOOT => 1,
                    _ => continue,
                };
                foot_counts[id][side] += 1;
                match &mut foot_boxes[id][side] {
                    Some(b) => b.extend(uu, vv),
                    b => *b = Some(PixelBox::of(uu, vv)),
                }
            }
        }

        self.world
            .people
            .iter()
            .enumerate()
            .map(|(i, person)| {
                // The person's instant: the row time where they appear. A global shutter exposes every
                // row at the frame's start, so there is nothing to find.
                let mut t = frame.t_nanos;
                let mut row = 0usize;
                if camera.readout_nanos() > SimDuration::ZERO {
                    t = crossing_time(
                        person,
                        frame.t_nanos,
                        |t| self.world_from_optical(t),
                        |p| {
                            let v = intrinsics
                                .project(p)
                                .map_or(0.5 * h as f64, |px| px.y)
                                .clamp(0.0, (h - 1) as f64);
                            row = v.round() as usize;
                            camera.row_time(frame.index, v)
                        },
                    );
                }
                let state = person.state_at(t);
                let skeleton = person.skeleton(&state);
                let world_from_body = state.world_from_body();
                let keypoints_world = person
                    .face
                    .coco17(&skeleton)
                    .map(|k| world_from_body.transform_point3(k));
                let world_from_optical = self.world_from_optical(t);
                let optical_from_world = world_from_optical.inverse();
                let origin: Vec3 = world_from_optical.translation.into();
                let band_people = self
                    .band_of_row(row)
                    .map(|b| b.people.as_slice())
                    .unwrap_or(&[]);
                let scene = CastScene::new(&self.world.statics, band_people.iter().map(|p| &**p));
                let keypoints = keypoints_world.map(|k| {
                    let p = optical_from_world.transform_point3(k);
                    let pixel = intrinsics.project(p);
                    let visibility = match pixel {
                        Some(px) if intrinsics.contains(px) => {
                            if line_of_sight(&scene, origin, k, person.id) {
                                Visibility::Visible
                            } else {
                                Visibility::Occluded
                            }
                        }
                        _ => Visibility::Outside,
                    };
                    Keypoint2d {
                        pixel: pixel.unwrap_or(DVec2::NAN),
                        visibility,
                        depth_m: p.z,
                    }
                });
                let contact = foot_contact(&skeleton.joints, &person.body.rest_joints);
                let feet = [
                    (Joint::LeftAnkle, Joint::LeftToe),
                    (Joint::RightAnkle, Joint::RightToe),
                ];
                let feet = std::array::from_fn(|side| {
                    let (ankle, toe) = feet[side];
                    let lift = |j: Joint| {
                        skeleton.joints[j.index()].z - person.body.rest_joints[j.index()].z
                    };
                    let position_world = world_from_body.transform_point3(
                        0.5 * (skeleton.joints[ankle.index()] + skeleton.joints[toe.index()]),
                    );
                    FootAnnotation {
                        bbox: foot_boxes[i][side],
                        pixels: foot_counts[i][side],
                        on_ground: contact[side],
                        lift_m: lift(ankle).min(lift(toe)),
                        ground_distance_m: (position_world - origin).truncate().length(),
                        position_world,
                    }
                });
                PersonAnnotation {
                    person: i,
                    id: person.id,
                    t_nanos: t,
                    keypoints,
                    keypoints_world,
                    bbox: boxes[i],
                    visible_pixels: counts[i],
                    feet,
                    ground_distance_m: (state.position - origin).truncate().length(),
                }
            })
            .collect()
    }
}

/// Whether the keypoint at `target` (world frame) of person `id` is seen from `eye`: the first surface on
/// the way is the person's own skin within [`SELF_OCCLUSION_TOLERANCE_M`] of it, or nothing.
fn line_of_sight(scene: &CastScene, eye: Vec3, target: Vec3, id: PersonId) -> bool {
    let to = target - eye;
    let distance = to.length();
    if distance < 1e-6 {
        return true;
    }
    let ray = Ray::new(eye, to / distance, distance);
    match scene.cast(&ray) {
        None => true,
        Some(hit) => hit.instance == id.get() && hit.t >= distance - SELF_OCCLUSION_TOLERANCE_M,
    }
}
