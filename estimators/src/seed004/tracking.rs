//! Seed 004's pelvis tracking (§3.3, Algorithm 1, §4.4): the pelvis carried by the lower body's segment
//! orientations from the IMUs alone, and the same corrected by the LiDAR's pelvis fixes.
//!
//! - **Orientations** ([`GyroOrientation`]): each IMU's orientation is the strapdown integral of its
//!   measured angular velocity, from the orientation it reads at calibration. The paper reads the Xsens
//!   MTw's own filtered orientation (0.75° RMS roll and pitch, 1.5° yaw); integrating the rate is that
//!   filter without its gravity and magnetometer corrections, so its error is the gyroscope's.
//! - **IMU only** ([`LegOdometry`], Algorithm 1): each bone is a unit vector along the segment's axis
//!   (−z of the segment's rest frame) turned by its IMU and scaled by its length ([`LegSegments`]); the
//!   pelvis hangs from the stance ankle through shank, thigh and the hip joints' offset, and the stance
//!   ankle stays where it was put down until the other leg takes over. The paper picks the leg by comparing
//!   `R_h` and `L_h`, which it does not define; the lower ankle would pick the swinging foot just before it
//!   lands (the stance heel has risen by then), so the stance here is the leg whose ankle moves back
//!   fastest relative to the pelvis: a planted foot goes back at the walking speed, a swinging one
//!   forward.
//! - **LiDAR fix** ([`pelvis_fix`]): the person's returns at pelvis height (the paper's pass-through filter),
//!   their centroid pushed away from the sensor by the mean depth of a visible half-cylinder.
//! - **Multi-sensor** ([`PelvisFilter`]): a Kalman filter on the pelvis's horizontal position with the
//!   odometry's step as its control input and the LiDAR fixes as measurements. The state is position
//!   only, not position and velocity: the legs already measure the motion between fixes, which a
//!   velocity state would only model.
//!
//! Frame: the world's, +z up, floor at z = 0 (the LiDAR's extrinsic calibration gives it), metres.

use glam::{Quat, Vec2, Vec3};

/// Segment lengths as fractions of stature (Drillis & Contini, in Winter, *Biomechanics and Motor Control
/// of Human Movement*, Fig. 4.1): hip joint 0.530, knee 0.285 and ankle 0.039 of stature above the
/// floor; hip width (the skin's, across the trochanters) 0.191.
const THIGH_PER_STATURE: f32 = 0.530 - 0.285;
const SHANK_PER_STATURE: f32 = 0.285 - 0.039;
const HIP_WIDTH_PER_STATURE: f32 = 0.191;
/// Each hip joint centre's offset from the midline, fraction of stature: 0.36 of the pelvis width
/// between the anterior superior iliac spines (Bell, Pedersen & Brand 1990), itself ≈ 0.14 of stature.
const HIP_JOINT_OFFSET_PER_STATURE: f32 = 0.36 * 0.14;
/// Hip joint centres below the pelvis joint (the skeleton's root, at the lumbosacral level), fraction
/// of stature.
const HIP_BELOW_PELVIS_PER_STATURE: f32 = 0.025;

/// The other ankle must move back this much further than the stance ankle in one update to take over,
/// metres (at 60 Hz, 6 cm/s): at double support both move alike, and the stance must not chatter.
const STANCE_SWITCH_M: f32 = 0.001;

/// The lower body's lengths, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LegSegments {
    /// Hip joint centre to knee.
    pub thigh_m: f32,
    /// Knee to ankle.
    pub shank_m: f32,
    /// Pelvis joint to either hip joint centre, sideways.
    pub hip_offset_m: f32,
    /// Pelvis joint above the hip joint centres.
    pub pelvis_above_hips_m: f32,
}

impl LegSegments {
    /// The segments of a person of `stature_m`, by the anthropometric ratios (the paper builds its
    /// skeleton from the LiDAR's height the same way).
    pub fn from_stature(stature_m: f32) -> LegSegments {
        LegSegments {
            thigh_m: THIGH_PER_STATURE * stature_m,
            shank_m: SHANK_PER_STATURE * stature_m,
            hip_offset_m: HIP_JOINT_OFFSET_PER_STATURE * stature_m,
            pelvis_above_hips_m: HIP_BELOW_PELVIS_PER_STATURE * stature_m,
        }
    }
}

/// An orientation kept by integrating measured angular velocity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GyroOrientation {
    /// `world_from_imu`.
    world_from_imu: Quat,
    /// Time of the last sample, seconds.
    t_s: f64,
}

impl GyroOrientation {
    /// Starts at `world_from_imu` at time `t_s` (seconds), the calibration.
    pub fn new(world_from_imu: Quat, t_s: f64) -> GyroOrientation {
        GyroOrientation {
            world_from_imu: world_from_imu.normalize(),
            t_s,
        }
    }

    /// Advances to `t_s` with the rate `omega` (IMU frame, rad/s) held since the last sample, and returns
    /// the orientation then.
    pub fn advance(&mut self, t_s: f64, omega: Vec3) -> Quat {
        let dt = (t_s - self.t_s) as f32;
        self.t_s = t_s;
        let turn = omega * dt;
        if turn.length_squared() > 0.0 {
            // The rate is in the IMU's own frame: the turn composes on the right.
            self.world_from_imu = (self.world_from_imu * Quat::from_scaled_axis(turn)).normalize();
        }
        self.world_from_imu
    }

    /// The current `world_from_imu`.
    pub fn orientation(&self) -> Quat {
        self.world_from_imu
    }
}

/// The orientations (`world_from_segment`) of the segments Algorithm 1 uses for the pelvis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LowerBody {
    /// The pelvis.
    pub pelvis: Quat,
    /// Left and right thighs.
    pub thighs: [Quat; 2],
    /// Left and right shanks.
    pub shanks: [Quat; 2],
}

/// Index of the left leg in [`LowerBody`]'s pairs.
pub const LEFT: usize = 0;
/// Index of the right leg.
pub const RIGHT: usize = 1;

impl LowerBody {
    /// Pelvis joint to the ankle of leg `side` ([`LEFT`] or [`RIGHT`]), world frame, metres: sideways to
    /// the hip joint (+y of the pelvis is left) and down to it, then the thigh and the shank, each along
    /// its segment's −z.
    pub fn pelvis_to_ankle(&self, legs: &LegSegments, side: usize) -> Vec3 {
        let sideways = if side == LEFT { 1.0 } else { -1.0 };
        self.pelvis * Vec3::new(0.0, sideways * legs.hip_offset_m, -legs.pelvis_above_hips_m)
            + self.thighs[side] * Vec3::new(0.0, 0.0, -legs.thigh_m)
            + self.shanks[side] * Vec3::new(0.0, 0.0, -legs.shank_m)
    }
}

/// The IMU-only pelvis: carried from the stance ankle by the legs' orientations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LegOdometry {
    legs: LegSegments,
    pelvis: Vec3,
    stance: usize,
    stance_ankle: Vec3,
    /// Pelvis to each ankle at the last update.
    last: [Vec3; 2],
}

impl LegOdometry {
    /// Starts with the pelvis at `pelvis` (world, metres) in the posture `body`; the lower ankle stands
    /// until the legs' motion says otherwise.
    pub fn new(legs: LegSegments, pelvis: Vec3, body: &LowerBody) -> LegOdometry {
        let last = [LEFT, RIGHT].map(|s| body.pelvis_to_ankle(&legs, s));
        let stance = if last[RIGHT].z < last[LEFT].z {
            RIGHT
        } else {
            LEFT
        };
        LegOdometry {
            legs,
            pelvis,
            stance,
            stance_ankle: pelvis + last[stance],
            last,
        }
    }

    /// The pelvis in the posture `body`, hung from the stance ankle. The other leg takes the stance, where
    /// its ankle was at the last update, when its ankle moves back along the pelvis's heading further than
    /// the stance ankle does.
    pub fn update(&mut self, body: &LowerBody) -> Vec3 {
        let now = [LEFT, RIGHT].map(|s| body.pelvis_to_ankle(&self.legs, s));
        let heading = (body.pelvis * Vec3::X).truncate().normalize_or_zero();
        let back = |s: usize| -(now[s] - self.last[s]).truncate().dot(heading);
        let other = 1 - self.stance;
        if back(other) > back(self.stance) + STANCE_SWITCH_M {
            // It has been planted since the last update: where it was then.
            self.stance = other;
            self.stance_ankle = self.pelvis + self.last[other];
        }
        self.last = now;
        self.pelvis = self.stance_ankle - now[self.stance];
        self.pelvis
    }

    /// The current pelvis, world frame, metres.
    pub fn pelvis(&self) -> Vec3 {
        self.pelvis
    }
}

/// The pass-through band the pelvis fix takes the person's returns from: this range of heights above the
/// floor, as fractions of stature — thighs to chest, round the hip joints at 0.530; wide, because a
/// 32-ring LiDAR puts few rings on a person 10 m away, and the torso and thighs move with the pelvis.
pub const PELVIS_BAND_PER_STATURE: (f32, f32) = (0.30, 0.75);

/// Fewest returns in the band for a fix.
pub const PELVIS_FIX_MIN_POINTS: usize = 3;

/// The pelvis's horizontal position from one sweep: the centroid of the person's returns (`person`, world
/// frame, floor at z = 0) in [`PELVIS_BAND_PER_STATURE`], moved away from the sensor at `sensor` by π/4
/// of half the hip width — the mean depth behind a half-cylinder's visible face, which is all a LiDAR
/// sees of the hips. `None` with fewer than [`PELVIS_FIX_MIN_POINTS`] returns in the band.
pub fn pelvis_fix(person: &[Vec3], stature_m: f32, sensor: Vec3) -> Option<Vec2> {
    let (low, high) = (
        PELVIS_BAND_PER_STATURE.0 * stature_m,
        PELVIS_BAND_PER_STATURE.1 * stature_m,
    );
    let band: Vec<Vec2> = person
        .iter()
        .filter(|p| p.z >= low && p.z <= high)
        .map(|p| p.truncate())
        .collect();
    if band.len() < PELVIS_FIX_MIN_POINTS {
        return None;
    }
    let centroid = band.iter().fold(Vec2::ZERO, |a, &p| a + p) / band.len() as f32;
    let away = (centroid - sensor.truncate()).normalize_or_zero();
    let radius = 0.5 * HIP_WIDTH_PER_STATURE * stature_m;
    Some(centroid + away * (std::f32::consts::FRAC_PI_4 * radius))
}

/// The multi-sensor pelvis: a Kalman filter on its horizontal position (an isotropic covariance σ²·I, so
/// one variance), predicted by the odometry's steps and updated by the LiDAR's fixes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PelvisFilter {
    position: Vec2,
    variance: f32,
    settings: PelvisFilterSettings,
}

/// The filter's noise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PelvisFilterSettings {
    /// Odometry error per metre stepped, as a standard deviation (metres per metre).
    pub odometry_sigma_per_m: f32,
    /// A LiDAR fix's standard deviation, metres.
    pub fix_sigma_m: f32,
}

impl Default for PelvisFilterSettings {
    /// A fix good to 5 cm (the LiDAR's ±1.5–5 cm and the hips' unseen back), odometry to 30 % of each
    /// step. The legs' error is mostly systematic — a few per cent of the distance, the same way for many
    /// steps (segment ratios of an estimated height, the feet rolling) — which white noise per step
    /// covers only when inflated: with 5 % the filter lags the fixes by seconds, and on seed 004's loop
    /// 0.3 halves the drift 0.05 gives (`bodyscan eval … --odometry-sigma`).
    fn default() -> PelvisFilterSettings {
        PelvisFilterSettings {
            odometry_sigma_per_m: 0.3,
            fix_sigma_m: 0.05,
        }
    }
}

impl PelvisFilter {
    /// Starts at `position` (world x, y, metres) known to `sigma_m`.
    pub fn new(position: Vec2, sigma_m: f32, settings: PelvisFilterSettings) -> PelvisFilter {
        PelvisFilter {
            position,
            variance: sigma_m * sigma_m,
            settings,
        }
    }

    /// Moves by the odometry's step `step` (metres).
    pub fn predict(&mut self, step: Vec2) {
        self.position += step;
        let sigma = self.settings.odometry_sigma_per_m * step.length();
        self.variance += sigma * sigma;
    }

    /// Takes the LiDAR fix `fix` (world x, y, metres).
    pub fn update(&mut self, fix: Vec2) {
        let r = self.settings.fix_sigma_m * self.settings.fix_sigma_m;
        let gain = self.variance / (self.variance + r);
        self.position += gain * (fix - self.position);
        self.variance *= 1.0 - gain;
    }

    /// The estimate, world x, y, metres.
    pub fn position(&self) -> Vec2 {
        self.position
    }

    /// Its standard deviation, metres (per axis).
    pub fn sigma_m(&self) -> f32 {
        self.variance.sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flexion(rad: f32) -> Quat {
        Quat::from_rotation_y(-rad)
    }

    #[test]
    fn gyro_integration_turns_at_the_rate_in_the_imu_frame() {
        // Yawed 90° at calibration, turning about its own x at 0.5 rad/s for 2 s: 1 rad about world +y.
        let start = Quat::from_rotation_z(std::f32::consts::FRAC_PI_2);
        let mut g = GyroOrientation::new(start, 0.0);
        for k in 1..=120 {
            g.advance(k as f64 / 60.0, Vec3::new(0.5, 0.0, 0.0));
        }
        let expected = Quat::from_rotation_y(1.0) * start;
        assert!(g.orientation().angle_between(expected) < 1e-4);
    }

    #[test]
    fn standing_legs_hang_the_pelvis_at_hip_height() {
        let legs = LegSegments::from_stature(1.72);
        let upright = LowerBody {
            pelvis: Quat::IDENTITY,
            thighs: [Quat::IDENTITY; 2],
            shanks: [Quat::IDENTITY; 2],
        };
        let ankle = upright.pelvis_to_ankle(&legs, LEFT);
        let expected = Vec3::new(0.0, 0.0504 * 1.72, -(0.555 - 0.039) * 1.72);
        assert!((ankle - expected).length() < 1e-5, "{ankle}");
        assert!((upright.pelvis_to_ankle(&legs, RIGHT).y + expected.y).abs() < 1e-6);
    }

    #[test]
    fn two_straight_legged_steps_move_the_pelvis_by_two_step_lengths() {
        // Straight legs turning between ±a at the hip: the stance leg goes back from +a to −a while the
        // other swings through, its knee bent so its foot clears the floor, and lands at +a. Each stance
        // carries the pelvis 2·L·sin a over its foot, and the foot that lands takes over where it is.
        let legs = LegSegments::from_stature(1.72);
        let l = legs.thigh_m + legs.shank_m;
        let a = 0.3f32;
        let step = |stance: usize, s: f32| {
            let (back, forward) = (a - 2.0 * a * s, -a + 2.0 * a * s);
            let lift = 0.5 * (std::f32::consts::PI * s).sin();
            let mut thighs = [flexion(forward); 2];
            let mut shanks = [flexion(forward - lift); 2];
            thighs[stance] = flexion(back);
            shanks[stance] = flexion(back);
            LowerBody {
                pelvis: Quat::IDENTITY,
                thighs,
                shanks,
            }
        };
        let mut odo = LegOdometry::new(legs, Vec3::new(0.0, 0.0, 0.9), &step(RIGHT, 0.0));
        let steps = 50;
        for stance in [RIGHT, LEFT] {
            for k in 0..=steps {
                odo.update(&step(stance, k as f32 / steps as f32));
            }
        }
        let expected = 4.0 * l * a.sin();
        assert!(
            (odo.pelvis().x - expected).abs() < 1e-4,
            "moved {}, expected {expected}",
            odo.pelvis().x
        );
        assert!(odo.pelvis().y.abs() < 1e-5);
    }

    #[test]
    fn the_fix_is_behind_the_visible_face() {
        // A half-cylinder of radius r facing a sensor at the origin, centred at (4, 0): its returns,
        // uniform across its width as a LiDAR's columns are, centre π·r/4 in front of its axis.
        let stature = 1.72;
        let r = 0.5 * HIP_WIDTH_PER_STATURE * stature;
        let n = 400;
        let person: Vec<Vec3> = (0..n)
            .map(|k| {
                let y = -r + 2.0 * r * (k as f32 + 0.5) / n as f32;
                Vec3::new(4.0 - (r * r - y * y).sqrt(), y, 0.9)
            })
            .collect();
        let fix = pelvis_fix(&person, stature, Vec3::new(0.0, 0.0, 1.0)).expect("band holds them");
        assert!((fix - Vec2::new(4.0, 0.0)).length() < 2e-3, "{fix}");
        // Above the band: no fix.
        let high: Vec<Vec3> = person.iter().map(|p| p + Vec3::Z).collect();
        assert_eq!(pelvis_fix(&high, stature, Vec3::ZERO), None);
    }

    #[test]
    fn the_filter_weighs_odometry_and_fixes_by_their_variances() {
        let settings = PelvisFilterSettings {
            odometry_sigma_per_m: 0.1,
            fix_sigma_m: 0.1,
        };
        let mut f = PelvisFilter::new(Vec2::ZERO, 0.0, settings);
        // A 1 m step: variance 0.01, the fix's 0.01: the estimate goes halfway.
        f.predict(Vec2::new(1.0, 0.0));
        f.update(Vec2::new(1.2, 0.0));
        assert!((f.position() - Vec2::new(1.1, 0.0)).length() < 1e-6);
        assert!((f.sigma_m() - (0.005f32).sqrt()).abs() < 1e-6);
    }
}
