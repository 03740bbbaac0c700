//! Standing and walking poses, and the stride length that ties walking speed to the gait cycle.
//!
//! Angles follow the body frame: flexion swings a hanging segment forward (+x), i.e. a rotation about
//! −y; abduction swings an arm out to its own side.

use std::f32::consts::TAU;

use glam::{Quat, Vec3};

use super::pose::Pose;
use super::proportions::LegRest;
use super::skeleton::Joint;

/// Arm abduction in both poses, so the arms do not merge with the torso in a scan.
const ARM_ABDUCTION_RAD: f32 = 8.0 * (TAU / 360.0);
/// Relaxed elbow flexion when standing.
const STANDING_ELBOW_FLEXION_RAD: f32 = 5.0 * (TAU / 360.0);
/// Step length per stature at the reference walking speed: the common clinical rule of thumb (step
/// length ≈ 0.415 × height for men, 0.413 for women) for ordinary free walking.
const STEP_PER_STATURE: f32 = 0.415;
/// Typical free walking speed of adults, m/s, at which `STEP_PER_STATURE` holds.
const REFERENCE_SPEED_MPS: f32 = 1.4;
/// Speeds outside this range are treated as its ends when sizing the stride, m/s.
const STRIDE_SPEED_RANGE_MPS: (f32, f32) = (0.2, 2.5);
/// Shoulder swing amplitude as a fraction of hip swing amplitude (≈ ±15° of arm swing against ±23° at
/// the hip in ordinary walking).
const ARM_SWING_PER_HIP_SWING: f32 = 0.65;

fn deg(degrees: f32) -> f32 {
    degrees * (TAU / 360.0)
}

/// Flexion by `angle_rad`: a hanging segment swings forward (+x); a foot (pointing +x) tips its toes
/// up. A rotation about −y.
fn flexion(angle_rad: f32) -> Quat {
    Quat::from_rotation_y(-angle_rad)
}

/// Abduction by `angle_rad` of a limb on the side `sign` (+1 left, −1 right): it swings out sideways.
fn abduction(sign: f32, angle_rad: f32) -> Quat {
    Quat::from_rotation_x(sign * angle_rad)
}

/// The joints of one side, with the side's sign (+1 left) and its phase lag in the gait cycle.
struct Limbs {
    sign: f32,
    phase_lag: f32,
    shoulder: Joint,
    elbow: Joint,
    hip: Joint,
    knee: Joint,
    ankle: Joint,
}

const SIDES: [Limbs; 2] = [
    Limbs {
        sign: 1.0,
        phase_lag: 0.0,
        shoulder: Joint::LeftShoulder,
        elbow: Joint::LeftElbow,
        hip: Joint::LeftHip,
        knee: Joint::LeftKnee,
        ankle: Joint::LeftAnkle,
    },
    Limbs {
        sign: -1.0,
        phase_lag: 0.5,
        shoulder: Joint::RightShoulder,
        elbow: Joint::RightElbow,
        hip: Joint::RightHip,
        knee: Joint::RightKnee,
        ankle: Joint::RightAnkle,
    },
];

/// Upright, arms hanging about 8° away from the torso, elbows slightly bent.
pub fn standing_pose() -> Pose {
    let mut pose = Pose::rest();
    for side in &SIDES {
        pose.set(side.shoulder, abduction(side.sign, ARM_ABDUCTION_RAD));
        pose.set(side.elbow, flexion(STANDING_ELBOW_FLEXION_RAD));
    }
    pose
}

/// Stride length (one full gait cycle, two steps) at `speed_mps` for a person of `stature_m`, metres.
///
/// Step length is taken as 0.415 × stature at 1.4 m/s (the usual rule of thumb for free walking).
/// Speed is cadence × step length, and over ordinary walking speeds both rise with speed by roughly the
/// same factor, so step length is scaled by √(speed / 1.4). Speeds are clamped to 0.2–2.5 m/s first,
/// so a standing start or a brisk walk still gives a plausible stride (0.31–1.11 statures).
pub fn gait_stride_m(speed_mps: f32, stature_m: f32) -> f32 {
    let (lo, hi) = STRIDE_SPEED_RANGE_MPS;
    let speed = if speed_mps.is_nan() {
        REFERENCE_SPEED_MPS
    } else {
        speed_mps.clamp(lo, hi)
    };
    2.0 * STEP_PER_STATURE * stature_m * (speed / REFERENCE_SPEED_MPS).sqrt()
}

/// A bell of unit height centred on `centre` of the gait cycle, `width` wide (both in cycle fractions),
/// wrapping round the cycle.
fn bump(phase: f32, centre: f32, width: f32) -> f32 {
    let d = (phase - centre + 0.5).rem_euclid(1.0) - 0.5;
    (-(d / width) * (d / width)).exp()
}

/// Sagittal angles of one leg at `phase` of its own cycle (0 = its heel strike), radians.
struct LegAngles {
    /// Hip flexion (thigh forward).
    hip: f32,
    /// Knee flexion (shank back relative to the thigh).
    knee: f32,
    /// Foot pitch relative to the floor (toes up positive).
    foot: f32,
}

/// Leg angles through the cycle: stance 0–0.6, swing 0.6–1. Shapes after the normal-gait curves in
/// Perry & Burnfield, *Gait Analysis* (2nd ed.), simplified: the hip swings sinusoidally, flexed most
/// at heel strike; the knee flexes a little at loading (≈ 0.13) and most in mid swing (≈ 0.72); the
/// foot lands toes up and pushes off toes down.
fn leg_angles(phase: f32, hip_amplitude_rad: f32, vigour: f32) -> LegAngles {
    LegAngles {
        hip: hip_amplitude_rad * (TAU * phase).cos(),
        knee: deg(3.0)
            + vigour * (deg(15.0) * bump(phase, 0.13, 0.07) + deg(60.0) * bump(phase, 0.72, 0.11)),
        foot: vigour * (deg(12.0) * bump(phase, 0.0, 0.08) - deg(18.0) * bump(phase, 0.58, 0.08)),
    }
}

/// The walking pose at `phase` ∈ [0, 1) of a full gait cycle (0 = left heel strike, 0.5 = right heel
/// strike) for walking at `speed_mps` by a person of `stature_m`.
///
/// The hip swings ±A, where A makes the straight-legged step span `2·leg·sin A` equal half of
/// [`gait_stride_m`] (≈ 23° at 1.4 m/s); the knee flexes in swing, the arms swing against the legs
/// with a little elbow flexion, and the pelvis drops (`root_offset.z`) by exactly what keeps the lower
/// foot on the floor, which gives the vertical bob of gait. Legs are those of an adult of `stature_m`;
/// a child's shorter legs leave the feet a few millimetres off. A speed of zero or less gives
/// [`standing_pose`].
pub fn walking_pose(phase: f32, speed_mps: f32, stature_m: f32) -> Pose {
    if speed_mps.is_nan() || speed_mps <= 0.0 {
        return standing_pose();
    }
    let phase = if phase.is_finite() {
        phase.rem_euclid(1.0)
    } else {
        0.0
    };
    let step_m = 0.5 * gait_stride_m(speed_mps, stature_m);
    let leg = LegRest::adult(stature_m);
    let hip_amplitude = (step_m / (2.0 * leg.length_m())).clamp(0.0, 0.7).asin();
    // 1 at the reference speed, smaller when slower.
    let vigour = step_m / (STEP_PER_STATURE * stature_m);
    let arm_amplitude = ARM_SWING_PER_HIP_SWING * hip_amplitude;

    let mut pose = Pose::rest();
    let mut lowest_z = f32::INFINITY;
    for side in &SIDES {
        let own_phase = (phase + side.phase_lag).rem_euclid(1.0);
        let a = leg_angles(own_phase, hip_amplitude, vigour);
        pose.set(side.hip, flexion(a.hip));
        pose.set(side.knee, flexion(-a.knee));
        // The ankle turns the foot to its pitch whatever the thigh and shank are doing.
        pose.set(side.ankle, flexion(a.foot - a.hip + a.knee));
        lowest_z =
            lowest_z.min(leg.lowest_z(flexion(a.hip), flexion(a.hip - a.knee), flexion(a.foot)));

        // The arm swings back while the leg on its side swings forward.
        let shoulder_flexion = -arm_amplitude * (TAU * own_phase).cos();
        pose.set(
            side.shoulder,
            flexion(shoulder_flexion) * abduction(side.sign, ARM_ABDUCTION_RAD),
        );
        pose.set(
            side.elbow,
            flexion(deg(10.0) + 0.5 * shoulder_flexion.max(0.0)),
        );
    }
    pose.root_offset = Vec3::new(0.0, 0.0, -lowest_z);
    pose
}
