//! Postures beyond walking — seed 002's five (standing, sitting on a chair, reaching, squatting, sitting on
//! the floor), lying (a fall), and seed 000's rehabilitation exercises — as joint rotations on the
//! canonical skeleton, settled on the floor for the body at hand.
//!
//! Angles use the gait module's conventions: flexion swings a hanging segment forward (+x, a rotation about
//! −y), abduction swings an arm out to its own side.

use std::f32::consts::{FRAC_PI_2, TAU};

use glam::{Affine3A, Quat, Vec3};

use super::body::BodyModel;
use super::gait::standing_pose;
use super::landmarks::joint_angles_deg;
use super::pose::Pose;
use super::skeleton::Joint;

/// A held posture, or an exercise swept over time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PostureKind {
    /// Upright, arms relaxed.
    Standing,
    /// On a chair: hips and knees at 90°, feet on the floor, thighs level at knee height.
    SittingChair,
    /// On the floor: hips at 90°, legs straight ahead, hands resting on the thighs.
    SittingFloor,
    /// Standing, both arms reaching forward and up (shoulders flexed 120°).
    Reaching,
    /// A deep squat: hips 110°, knees 120°, heels down, arms forward for balance.
    Squatting,
    /// On the back on the floor, head towards the body's −x.
    Lying,
    /// Seed 000's exercise: an arm (or both) swept from 0 to `range_deg` and back every `period_s`; a
    /// resting arm hangs relaxed.
    Exercise {
        /// Which movement.
        movement: Exercise,
        /// Which arm(s).
        arms: Arms,
        /// Full range, degrees.
        range_deg: f32,
        /// One repetition (out and back), seconds.
        period_s: f32,
        /// With both arms: the left arm does (1 + asymmetry) of the command, the right (1 − asymmetry).
        asymmetry: f32,
    },
}

/// Which arms an exercise moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Arms {
    /// The left arm.
    Left,
    /// The right arm (seed 000's subject used his right).
    Right,
    /// Both, mirrored.
    Both,
}

impl Arms {
    /// Whether the arm on side `sign` (+1 left, −1 right) moves.
    fn moves(self, sign: f32) -> bool {
        match self {
            Arms::Left => sign > 0.0,
            Arms::Right => sign < 0.0,
            Arms::Both => true,
        }
    }
}

/// Seed 000's rehabilitation movements.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Exercise {
    /// Arms raised sideways.
    ShoulderAbduction,
    /// Arms raised forwards.
    ShoulderFlexion,
    /// Forearms raised, upper arms hanging.
    ElbowFlexion,
}

impl Exercise {
    /// Label name.
    pub fn name(self) -> &'static str {
        match self {
            Exercise::ShoulderAbduction => "shoulder_abduction",
            Exercise::ShoulderFlexion => "shoulder_flexion",
            Exercise::ElbowFlexion => "elbow_flexion",
        }
    }
}

impl PostureKind {
    /// Label name (`posture` in `/labels/people`).
    pub fn name(self) -> &'static str {
        match self {
            PostureKind::Standing => "standing",
            PostureKind::SittingChair => "sitting_chair",
            PostureKind::SittingFloor => "sitting_floor",
            PostureKind::Reaching => "reaching",
            PostureKind::Squatting => "squatting",
            PostureKind::Lying => "lying",
            PostureKind::Exercise { .. } => "exercise",
        }
    }

    /// The commanded exercise angle `t_s` seconds into the posture, degrees: 0 → range → 0 along half a
    /// cosine.
    pub fn exercise_angle_deg(self, t_s: f64) -> Option<f32> {
        match self {
            PostureKind::Exercise {
                range_deg,
                period_s,
                ..
            } => {
                // The phase is taken in f64 before narrowing: an exercise held for hours has an f32 time
                // of several milliseconds' resolution, coarser than the pose-error bound.
                let phase = (t_s / f64::from(period_s.max(1e-3))).fract() as f32;
                Some(range_deg * 0.5 * (1.0 - (TAU * phase).cos()))
            }
            _ => None,
        }
    }
}

/// `angle_rad` wrapped into (−π, π], radians. The same arithmetic as `bodyscan_sim::geometry::wrap_angle`
/// (this crate sits below the simulator and cannot call it), so a turn reads the same in both.
fn wrap_angle(angle_rad: f32) -> f32 {
    use std::f32::consts::PI;
    let a = (angle_rad + PI).rem_euclid(TAU) - PI;
    if a <= -PI {
        a + TAU
    } else {
        a
    }
}

fn deg(d: f32) -> f32 {
    d.to_radians()
}

fn flexion(angle_rad: f32) -> Quat {
    Quat::from_rotation_y(-angle_rad)
}

fn abduction(sign: f32, angle_rad: f32) -> Quat {
    Quat::from_rotation_x(sign * angle_rad)
}

const ARMS: [(f32, Joint, Joint); 2] = [
    (1.0, Joint::LeftShoulder, Joint::LeftElbow),
    (-1.0, Joint::RightShoulder, Joint::RightElbow),
];
const LEGS: [(Joint, Joint, Joint); 2] = [
    (Joint::LeftHip, Joint::LeftKnee, Joint::LeftAnkle),
    (Joint::RightHip, Joint::RightKnee, Joint::RightAnkle),
];

/// Sets hip flexion, knee flexion and ankle (foot pitch relative to the shank) on both legs.
fn legs(pose: &mut Pose, hip: f32, knee: f32, ankle: f32) {
    for (h, k, a) in LEGS {
        pose.set(h, flexion(hip));
        pose.set(k, flexion(-knee));
        pose.set(a, flexion(ankle));
    }
}

/// The pose of `kind`, `t_s` seconds into it, for `body`, resting on the floor (its lowest skin point at
/// z = 0 of the body frame).
pub fn posture_pose(body: &BodyModel, kind: PostureKind, t_s: f64) -> Pose {
    let mut pose = standing_pose();
    match kind {
        PostureKind::Standing => {}
        PostureKind::SittingChair => {
            legs(&mut pose, deg(90.0), deg(90.0), 0.0);
            for (sign, shoulder, elbow) in ARMS {
                pose.set(shoulder, flexion(deg(20.0)) * abduction(sign, deg(8.0)));
                pose.set(elbow, flexion(deg(70.0)));
            }
        }
        PostureKind::SittingFloor => {
            legs(&mut pose, deg(90.0), 0.0, deg(-10.0));
            for (sign, shoulder, elbow) in ARMS {
                pose.set(shoulder, flexion(deg(25.0)) * abduction(sign, deg(10.0)));
                pose.set(elbow, flexion(deg(60.0)));
            }
        }
        PostureKind::Reaching => {
            for (sign, shoulder, elbow) in ARMS {
                pose.set(shoulder, flexion(deg(120.0)) * abduction(sign, deg(5.0)));
                pose.set(elbow, flexion(deg(5.0)));
            }
        }
        PostureKind::Squatting => {
            // Shank forward of vertical by hip − knee flexion (110 − 120 = −10°... tipped 10° forward); the
            // ankle brings the foot back flat.
            legs(&mut pose, deg(110.0), deg(120.0), deg(10.0));
            pose.set(Joint::Spine, flexion(deg(-25.0)));
            for (sign, shoulder, elbow) in ARMS {
                pose.set(shoulder, flexion(deg(80.0)) * abduction(sign, deg(10.0)));
                pose.set(elbow, flexion(deg(20.0)));
            }
        }
        PostureKind::Lying => {
            // The whole body turns about the pelvis: up becomes −x, front becomes up.
            pose.set(Joint::Pelvis, Quat::from_rotation_y(-FRAC_PI_2));
        }
        PostureKind::Exercise {
            movement,
            arms,
            asymmetry,
            ..
        } => {
            let command = kind.exercise_angle_deg(t_s).unwrap_or(0.0);
            for (sign, shoulder, elbow) in ARMS.into_iter().filter(|(sign, ..)| arms.moves(*sign)) {
                let target = if arms == Arms::Both {
                    command * (1.0 + sign * asymmetry)
                } else {
                    command
                };
                match movement {
                    Exercise::ElbowFlexion => {
                        // Seed 000's elbow angle is 180° − flexion exactly: the flexion is the command.
                        pose.set(shoulder, Quat::IDENTITY);
                        pose.set(elbow, flexion(deg(target)));
                    }
                    Exercise::ShoulderAbduction | Exercise::ShoulderFlexion => {
                        // Seed 000 measures the shoulder as the angle hip–shoulder–elbow, which is not the
                        // joint rotation (the hip is not under the shoulder): find the rotation that gives
                        // the commanded angle.
                        let turn = |a: f32| match movement {
                            Exercise::ShoulderAbduction => abduction(sign, a),
                            _ => flexion(a),
                        };
                        pose.set(elbow, Quat::IDENTITY);
                        let angle_at = |pose: &mut Pose, a: f32| {
                            pose.set(shoulder, turn(a));
                            let index = if sign > 0.0 { 0 } else { 1 };
                            joint_angles_deg(&body.pose_skeleton(pose).joints)[index]
                        };
                        let (mut lo, mut hi) = (0.0f32, std::f32::consts::PI);
                        // θ grows with the rotation; below the hanging arm's angle the arm just hangs.
                        for _ in 0..32 {
                            let mid = 0.5 * (lo + hi);
                            if angle_at(&mut pose, mid) < target {
                                lo = mid;
                            } else {
                                hi = mid;
                            }
                        }
                        pose.set(shoulder, turn(0.5 * (lo + hi)));
                    }
                }
            }
        }
    }
    settle(body, &mut pose);
    pose
}

/// Moves the pose down (or up) so that its lowest skin point touches the floor.
fn settle(body: &BodyModel, pose: &mut Pose) {
    pose.root_offset = Vec3::ZERO;
    let skeleton = body.pose_skeleton(pose);
    let mut skin = Vec::with_capacity(body.positions.len());
    body.skin_into(&skeleton, &Affine3A::IDENTITY, &mut skin);
    let lowest = skin.iter().map(|v| v.z).fold(f32::INFINITY, f32::min);
    if lowest.is_finite() {
        pose.root_offset = Vec3::new(0.0, 0.0, -lowest);
    }
}

/// Blends two poses: each joint rotation along the shorter arc, the root offset linearly; `w` in [0, 1].
pub fn blend(a: &Pose, b: &Pose, w: f32) -> Pose {
    let w = w.clamp(0.0, 1.0);
    let mut out = *a;
    for (o, (ra, rb)) in out
        .local_rotations
        .iter_mut()
        .zip(a.local_rotations.iter().zip(&b.local_rotations))
    {
        *o = ra.slerp(*rb, w);
    }
    out.root_offset = a.root_offset.lerp(b.root_offset, w);
    out
}

/// How one person performs: seeded per person so that no two do an exercise identically.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PostureStyle {
    /// Scale of an exercise's range (1 = as commanded).
    pub amplitude: f32,
    /// Lag before a posture's movement starts, seconds.
    pub delay_s: f32,
    /// How much more the left arm does than the right in a two-armed exercise (a fraction).
    pub asymmetry: f32,
}

impl Default for PostureStyle {
    fn default() -> Self {
        PostureStyle {
            amplitude: 1.0,
            delay_s: 0.0,
            asymmetry: 0.0,
        }
    }
}

impl PostureStyle {
    /// A style drawn from `rng`: range 90–105 % of the commanded one, movements starting 0–0.3 s late, the
    /// two arms up to 4 % apart.
    pub fn sample(rng: &mut impl rand::Rng) -> PostureStyle {
        PostureStyle {
            amplitude: rng.random_range(0.9..1.05),
            delay_s: rng.random_range(0.0..0.3),
            asymmetry: rng.random_range(-0.02..0.02),
        }
    }
}

/// One step of a [`PostureSchedule`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScheduleStep {
    /// When it starts, seconds from the scenario start (f64: a day's worth of seconds in f32 has 7.8 ms
    /// steps, above the 5 ms pose-error bound).
    pub start_s: f64,
    /// The posture.
    pub kind: PostureKind,
    /// The facing to turn to (radians counter-clockwise from world +x); `None` keeps the current one.
    pub yaw_rad: Option<f32>,
}

/// Where a schedule is at an instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScheduledPose {
    /// The posture being held or entered, with the person's style applied (an exercise's range is the one
    /// performed).
    pub kind: PostureKind,
    /// Time into its movement (after the style's delay), seconds.
    pub into_s: f64,
    /// The pose.
    pub pose: Pose,
    /// The facing, radians counter-clockwise from world +x.
    pub yaw_rad: f32,
}

/// A timed sequence of postures. Each holds from its start until the next starts; the change (of pose
/// and of facing) takes `transition_s` (smoothstep-weighted blend), starting at the next posture's start.
#[derive(Clone, Debug, PartialEq)]
pub struct PostureSchedule {
    steps: Vec<ScheduleStep>,
    transition_s: f32,
    style: PostureStyle,
}

impl PostureSchedule {
    /// Default length of a change of posture, seconds.
    pub const DEFAULT_TRANSITION_S: f32 = 0.8;

    /// A schedule from `(start_s, posture)` steps; `None` if empty or starts are not increasing.
    pub fn new(steps: Vec<(f64, PostureKind)>, transition_s: f32) -> Option<PostureSchedule> {
        PostureSchedule::with_steps(
            steps
                .into_iter()
                .map(|(start_s, kind)| ScheduleStep {
                    start_s,
                    kind,
                    yaw_rad: None,
                })
                .collect(),
            transition_s,
            PostureStyle::default(),
        )
    }

    /// A schedule of full steps, performed in `style`; `None` if empty or starts are not increasing.
    pub fn with_steps(
        steps: Vec<ScheduleStep>,
        transition_s: f32,
        style: PostureStyle,
    ) -> Option<PostureSchedule> {
        let increasing = steps.windows(2).all(|w| w[0].start_s < w[1].start_s);
        (!steps.is_empty() && increasing && transition_s >= 0.0).then_some(PostureSchedule {
            steps,
            transition_s,
            style,
        })
    }

    fn step_at(&self, t_s: f64) -> usize {
        self.steps
            .iter()
            .rposition(|s| s.start_s <= t_s)
            .unwrap_or(0)
    }

    /// Step `i` as this person performs it, `into_s` after it began.
    fn performed(&self, i: usize, into_s: f64) -> (PostureKind, f64) {
        let kind = match self.steps[i].kind {
            PostureKind::Exercise {
                movement,
                arms,
                range_deg,
                period_s,
                ..
            } => PostureKind::Exercise {
                movement,
                arms,
                range_deg: range_deg * self.style.amplitude,
                period_s,
                asymmetry: self.style.asymmetry,
            },
            other => other,
        };
        (kind, (into_s - f64::from(self.style.delay_s)).max(0.0))
    }

    /// The facing after step `i`'s turn, starting from `initial_yaw_rad`.
    fn facing_after(&self, i: usize, initial_yaw_rad: f32) -> f32 {
        self.steps[..=i]
            .iter()
            .rev()
            .find_map(|s| s.yaw_rad)
            .unwrap_or(initial_yaw_rad)
    }

    /// Everything about the schedule at `t_s` seconds from the scenario start for `body`, starting from
    /// the facing `initial_yaw_rad` (radians counter-clockwise from world +x).
    pub fn at(&self, body: &BodyModel, t_s: f64, initial_yaw_rad: f32) -> ScheduledPose {
        let i = self.step_at(t_s);
        let since = (t_s - self.steps[i].start_s).max(0.0);
        let (kind, into_s) = self.performed(i, since);
        let target = posture_pose(body, kind, into_s);
        let yaw = self.facing_after(i, initial_yaw_rad);
        let transition_s = f64::from(self.transition_s);
        if i == 0 || since >= transition_s {
            return ScheduledPose {
                kind,
                into_s,
                pose: target,
                yaw_rad: yaw,
            };
        }
        let (prev_kind, prev_into) =
            self.performed(i - 1, self.steps[i].start_s - self.steps[i - 1].start_s);
        let from = posture_pose(body, prev_kind, prev_into);
        // Within the transition `since` is under a few seconds, so the blend weight is exact in f32.
        let x = (since / transition_s) as f32;
        let w = x * x * (3.0 - 2.0 * x);
        let prev_yaw = self.facing_after(i - 1, initial_yaw_rad);
        let turn = wrap_angle(yaw - prev_yaw);
        ScheduledPose {
            kind,
            into_s,
            pose: blend(&from, &target, w),
            yaw_rad: wrap_angle(prev_yaw + w * turn),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{joint_angles_deg, Phenotype, ProceduralBody, Sex};

    fn body() -> BodyModel {
        ProceduralBody::build(&Phenotype::average(Sex::Male)).unwrap()
    }

    fn skin_bounds(body: &BodyModel, pose: &Pose) -> (Vec3, Vec3) {
        let mut skin = Vec::new();
        body.skin_into(&body.pose_skeleton(pose), &Affine3A::IDENTITY, &mut skin);
        skin.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), &v| (lo.min(v), hi.max(v)),
        )
    }

    #[test]
    fn every_posture_rests_on_the_floor_at_its_height() {
        let b = body();
        let h = b.phenotype.stature_m;
        for (kind, top_lo, top_hi) in [
            (PostureKind::Standing, 0.99 * h, 1.02 * h),
            // Reaching up: the hands rise above the head.
            (PostureKind::Reaching, 1.05 * h, 1.4 * h),
            (PostureKind::SittingChair, 0.65 * h, 0.8 * h),
            (PostureKind::Squatting, 0.45 * h, 0.75 * h),
            (PostureKind::SittingFloor, 0.45 * h, 0.6 * h),
            (PostureKind::Lying, 0.1 * h, 0.25 * h),
        ] {
            let (lo, hi) = skin_bounds(&b, &posture_pose(&b, kind, 0.0));
            assert!(lo.z.abs() < 1e-4, "{kind:?}: lowest {}", lo.z);
            assert!(
                (top_lo..=top_hi).contains(&hi.z),
                "{kind:?}: top {} of stature {h}",
                hi.z
            );
        }
        // Lying stretches the body out along x.
        let (lo, hi) = skin_bounds(&b, &posture_pose(&b, PostureKind::Lying, 0.0));
        assert!(hi.x - lo.x > 0.9 * h);
    }

    #[test]
    fn exercises_sweep_the_joint_angle_they_command() {
        let b = body();
        let elbow = PostureKind::Exercise {
            movement: Exercise::ElbowFlexion,
            arms: Arms::Both,
            range_deg: 140.0,
            period_s: 4.0,
            asymmetry: 0.0,
        };
        for t in [0.0f64, 0.5, 1.0, 2.0, 3.0] {
            let commanded = elbow.exercise_angle_deg(t).unwrap();
            let angles = joint_angles_deg(&b.pose_skeleton(&posture_pose(&b, elbow, t)).joints);
            // Seed 000's elbow angle is 180° with the arm straight.
            for a in [angles[2], angles[3]] {
                assert!(
                    (a - (180.0 - commanded)).abs() < 0.5,
                    "t {t}: {a} vs {}",
                    180.0 - commanded
                );
            }
        }
        assert!((elbow.exercise_angle_deg(2.0).unwrap() - 140.0).abs() < 1e-3);
        // An asymmetric person: the left arm does 4 % more, the right 4 % less.
        let lopsided = PostureKind::Exercise {
            movement: Exercise::ElbowFlexion,
            arms: Arms::Both,
            range_deg: 100.0,
            period_s: 4.0,
            asymmetry: 0.04,
        };
        let a = joint_angles_deg(&b.pose_skeleton(&posture_pose(&b, lopsided, 2.0)).joints);
        assert!(
            (a[2] - (180.0 - 104.0)).abs() < 0.5 && (a[3] - (180.0 - 96.0)).abs() < 0.5,
            "{a:?}"
        );
        // Abduction and flexion raise the elbows as the angle grows.
        for movement in [Exercise::ShoulderAbduction, Exercise::ShoulderFlexion] {
            let k = PostureKind::Exercise {
                movement,
                arms: Arms::Left,
                range_deg: 170.0,
                period_s: 4.0,
                asymmetry: 0.0,
            };
            let z = |t: f64| {
                b.pose_skeleton(&posture_pose(&b, k, t)).joints[Joint::LeftElbow.index()].z
            };
            assert!(z(0.0) < z(1.0) && z(1.0) < z(2.0), "{movement:?}");
            let shoulder =
                |t: f64| joint_angles_deg(&b.pose_skeleton(&posture_pose(&b, k, t)).joints)[0];
            assert!(
                shoulder(2.0) > 150.0 && shoulder(0.0) < 20.0,
                "{movement:?}"
            );
        }
    }

    #[test]
    fn schedules_hold_then_blend_smoothly() {
        let b = body();
        let s = PostureSchedule::new(
            vec![
                (0.0, PostureKind::Standing),
                (2.0, PostureKind::SittingChair),
            ],
            0.8,
        )
        .unwrap();
        assert_eq!(s.at(&b, 1.0, 0.0).kind, PostureKind::Standing);
        assert_eq!(
            s.at(&b, 1.0, 0.0).pose,
            posture_pose(&b, PostureKind::Standing, 1.0)
        );
        assert_eq!(
            s.at(&b, 3.0, 0.0).pose,
            posture_pose(&b, PostureKind::SittingChair, 1.0)
        );
        // Mid-change the pelvis is between its standing and sitting heights.
        let z = |t: f64| s.at(&b, t, 0.0).pose.root_offset.z;
        assert!(z(2.4) < z(1.0) && z(2.4) > z(3.0));
        assert!(PostureSchedule::new(
            vec![(1.0, PostureKind::Lying), (0.5, PostureKind::Standing)],
            0.5
        )
        .is_none());
    }

    #[test]
    fn schedules_turn_and_keep_a_persons_style() {
        let b = body();
        let style = PostureStyle {
            amplitude: 0.9,
            delay_s: 0.2,
            asymmetry: 0.0,
        };
        let s = PostureSchedule::with_steps(
            vec![
                ScheduleStep {
                    start_s: 0.0,
                    kind: PostureKind::Standing,
                    yaw_rad: None,
                },
                ScheduleStep {
                    start_s: 1.0,
                    kind: PostureKind::Exercise {
                        movement: Exercise::ShoulderFlexion,
                        arms: Arms::Right,
                        range_deg: 160.0,
                        period_s: 4.0,
                        asymmetry: 0.0,
                    },
                    yaw_rad: Some(1.5),
                },
            ],
            0.5,
            style,
        )
        .unwrap();
        assert_eq!(s.at(&b, 0.5, 0.2).yaw_rad, 0.2);
        let mid = s.at(&b, 1.25, 0.2).yaw_rad;
        assert!(mid > 0.2 && mid < 1.5, "{mid}");
        assert!((s.at(&b, 2.0, 0.2).yaw_rad - 1.5).abs() < 1e-6);
        // The performed range is 90 % of the commanded one, reached half a period after the delay.
        let peak = s.at(&b, 1.0 + 0.2 + 2.0, 0.2);
        assert!((peak.kind.exercise_angle_deg(peak.into_s).unwrap() - 144.0).abs() < 1e-3);
        let right_shoulder = joint_angles_deg(&b.pose_skeleton(&peak.pose).joints)[1];
        assert!((right_shoulder - 144.0).abs() < 0.5, "{right_shoulder}");
    }

    #[test]
    fn a_schedule_a_day_in_resolves_milliseconds() {
        // Near 86 000 s an f32 time moves in 7.8 ms steps, above the 5 ms pose-error bound; starts and
        // instants are f64, so 1 ms apart is 1 ms apart.
        let b = body();
        let exercise = PostureKind::Exercise {
            movement: Exercise::ShoulderAbduction,
            arms: Arms::Both,
            range_deg: 170.0,
            period_s: 4.0,
            asymmetry: 0.0,
        };
        // A start between two f32 values: 10.9995 s before 86 000 s, three quarters into a period there
        // (where the arms move fastest).
        let start_s = 85_989.000_5;
        let s = PostureSchedule::new(vec![(0.0, PostureKind::Standing), (start_s, exercise)], 0.8)
            .unwrap();
        assert_eq!(s.at(&b, 85_989.000, 0.0).kind, PostureKind::Standing);
        assert_eq!(s.at(&b, 85_989.001, 0.0).kind, exercise);
        let mut previous: Option<(f32, Pose)> = None;
        for k in 0..10 {
            let t_s = 86_000.0 + f64::from(k) * 0.001;
            let p = s.at(&b, t_s, 0.0);
            assert!((p.into_s - (t_s - start_s)).abs() < 1e-9, "{}", p.into_s);
            let angle = p.kind.exercise_angle_deg(p.into_s).unwrap();
            if let Some((last_angle, last_pose)) = &previous {
                // 170° · π/4 s⁻¹ ≈ 0.134° a millisecond, lowering.
                let step = last_angle - angle;
                assert!((step - 0.1335).abs() < 0.01, "{t_s} s: {step}° in 1 ms");
                assert_ne!(&p.pose, last_pose, "{t_s} s: the same pose as 1 ms before");
            }
            previous = Some((angle, p.pose));
        }
    }
}
