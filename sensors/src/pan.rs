//! A pan mount: a head turned about its vertical axis by a rate- and acceleration-limited drive, and the
//! controllers that steer it — a fixed angle, or seed 002's Algorithm 1, which swings the head across a
//! tracked person.
//!
//! Angles are radians about the mount's +z (counter-clockwise seen from above, 0 = the mount's +x); times
//! are nanoseconds from the scenario start. The drive is integrated in fixed steps of [`PAN_STEP_NANOS`]
//! and the angle between steps is interpolated linearly, so the pan at any instant is a pure function of
//! the targets the controller was given: deterministic, whatever asks for it and when.

use bodyscan_sim::geometry::wrap_angle;
use bodyscan_sim::time::{SimDuration, SimTime};

/// Integration step of the drive, ns (1 ms).
pub const PAN_STEP_NANOS: SimDuration = SimDuration::from_nanos(1_000_000);

/// What the drive can do.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PanLimits {
    /// Fastest turn, rad/s.
    pub max_rate_rad_s: f32,
    /// Largest angular acceleration, rad/s².
    pub max_accel_rad_s2: f32,
}

/// Where the person to follow is, seen from the mount.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PanTarget {
    /// Bearing in the mount frame, radians (θh in seed 002).
    pub bearing_rad: f32,
    /// Horizontal distance, metres (d in seed 002).
    pub distance_m: f32,
}

/// How the head is steered.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PanControl {
    /// Held at one angle, radians.
    Fixed(f32),
    /// Seed 002's Algorithm 1: swing range θd = atan(w / 2d) for a body `w` wide (1 m with the arms out)
    /// at distance d, edges at θh ± θd/2. Inside the range the head turns at `slow` towards the farther
    /// edge, outside it at `fast` towards the nearer one. With no target it holds still.
    ///
    /// The farther edge is chosen when the head enters the range or reaches an edge, and kept until the
    /// head gets there: re-chosen at every step, as a literal reading of the algorithm would, it flips in
    /// the middle of the range and the head stalls there instead of swinging.
    Swing {
        /// Speed inside the swing range, rad/s (15°/s in the paper).
        slow_rad_s: f32,
        /// Speed back into the range, rad/s (60°/s).
        fast_rad_s: f32,
        /// Width the swing must cover at the person, metres (1.0).
        body_width_m: f32,
    },
}

impl PanControl {
    /// The swing range `(low, high)` edges for `target`, radians (unwrapped near `bearing_rad`).
    pub fn swing_edges(body_width_m: f32, target: &PanTarget) -> (f32, f32) {
        let theta_d = (body_width_m / (2.0 * target.distance_m.max(1e-3))).atan();
        (
            target.bearing_rad - theta_d / 2.0,
            target.bearing_rad + theta_d / 2.0,
        )
    }
}

/// The head's angle through time, built step by step as the controller runs.
#[derive(Clone, Debug)]
pub struct PanTrajectory {
    limits: PanLimits,
    control: PanControl,
    /// Angle at the end of each step: `angles[i]` is the pan at `i · PAN_STEP_NANOS`.
    angles: Vec<f32>,
    velocity_rad_s: f32,
    /// The swing range in force (the latest target's), unwrapped.
    edges: Option<(f32, f32)>,
    /// The edge the head swings towards while inside the range: `true` = the high one.
    swing_to_high: Option<bool>,
}

impl PanTrajectory {
    /// A head at `start_rad` and at rest at time 0.
    pub fn new(limits: PanLimits, control: PanControl, start_rad: f32) -> PanTrajectory {
        let start = match control {
            PanControl::Fixed(angle) => angle,
            PanControl::Swing { .. } => start_rad,
        };
        PanTrajectory {
            limits,
            control,
            angles: vec![start],
            velocity_rad_s: 0.0,
            edges: None,
            swing_to_high: None,
        }
    }

    /// How far the trajectory is known, ns.
    pub fn known_until(&self) -> SimTime {
        SimTime::START + PAN_STEP_NANOS * (self.angles.len() as u64 - 1)
    }

    /// Runs the drive up to `t_nanos`, asking `target` for the person at each step that starts on a
    /// multiple of `target_period_nanos` (the tracker's update rate); between updates the last range holds.
    pub fn advance_to(
        &mut self,
        t_nanos: SimTime,
        target_period_nanos: SimDuration,
        mut target: impl FnMut(SimTime) -> Option<PanTarget>,
    ) {
        let period = target_period_nanos.max(PAN_STEP_NANOS);
        let dt = PAN_STEP_NANOS.as_secs_f64() as f32;
        while self.known_until() < t_nanos {
            let now = self.known_until();
            let angle = *self.angles.last().unwrap_or(&0.0);
            let PanControl::Swing {
                slow_rad_s,
                fast_rad_s,
                body_width_m,
            } = self.control
            else {
                self.angles.push(angle);
                continue;
            };
            if now.as_nanos().is_multiple_of(period.as_nanos()) {
                if let Some(t) = target(now) {
                    // Unwrap the bearing next to the head's angle so the range never jumps by 2π.
                    let bearing = angle + wrap_angle(t.bearing_rad - angle);
                    self.edges = Some(PanControl::swing_edges(
                        body_width_m,
                        &PanTarget {
                            bearing_rad: bearing,
                            distance_m: t.distance_m,
                        },
                    ));
                }
            }
            let desired = match self.edges {
                None => 0.0,
                Some((low, high)) => {
                    let (to_low, to_high) = (low - angle, high - angle);
                    let speed = if (low..=high).contains(&angle) {
                        // Inside: towards the farther edge, slowly; at an edge, back to the other one.
                        let to_high_edge = match self.swing_to_high {
                            Some(true) if to_high <= 0.0 => false,
                            Some(false) if to_low >= 0.0 => true,
                            Some(goal) => goal,
                            None => to_high.abs() > to_low.abs(),
                        };
                        self.swing_to_high = Some(to_high_edge);
                        let goal = if to_high_edge { to_high } else { to_low };
                        goal.signum() * slow_rad_s
                    } else {
                        // Outside: back to the nearer edge, fast.
                        self.swing_to_high = None;
                        let goal = if to_low.abs() < to_high.abs() {
                            to_low
                        } else {
                            to_high
                        };
                        goal.signum() * fast_rad_s
                    };
                    speed.clamp(-self.limits.max_rate_rad_s, self.limits.max_rate_rad_s)
                }
            };
            let dv = (desired - self.velocity_rad_s).clamp(
                -self.limits.max_accel_rad_s2 * dt,
                self.limits.max_accel_rad_s2 * dt,
            );
            self.velocity_rad_s += dv;
            self.angles.push(angle + self.velocity_rad_s * dt);
        }
    }

    /// The pan angle at `t_nanos`, radians (unwrapped: a head that swung round twice reads 4π), or the
    /// last known angle past [`PanTrajectory::known_until`].
    pub fn angle_at(&self, t_nanos: SimTime) -> f32 {
        let since_start = t_nanos.since_start();
        let i = (since_start / PAN_STEP_NANOS) as usize;
        if i + 1 >= self.angles.len() {
            return *self.angles.last().unwrap_or(&0.0);
        }
        let step = PAN_STEP_NANOS.as_nanos();
        let f = (since_start.as_nanos() % step) as f32 / step as f32;
        self.angles[i] + (self.angles[i + 1] - self.angles[i]) * f
    }

    /// The swing range in force at the end of the trajectory, if a target was ever seen.
    pub fn swing_edges(&self) -> Option<(f32, f32)> {
        self.edges
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(nanos: u64) -> SimTime {
        SimTime::from_nanos(nanos)
    }

    const DEG: f32 = std::f32::consts::PI / 180.0;

    fn limits() -> PanLimits {
        PanLimits {
            max_rate_rad_s: 90.0 * DEG,
            max_accel_rad_s2: 600.0 * DEG,
        }
    }

    fn swing() -> PanControl {
        PanControl::Swing {
            slow_rad_s: 15.0 * DEG,
            fast_rad_s: 60.0 * DEG,
            body_width_m: 1.0,
        }
    }

    #[test]
    fn the_swing_range_is_atan_of_one_over_two_d() {
        let (lo, hi) = PanControl::swing_edges(
            1.0,
            &PanTarget {
                bearing_rad: 0.3,
                distance_m: 1.5,
            },
        );
        let theta_d = (1.0f32 / 3.0).atan();
        assert!((hi - lo - theta_d).abs() < 1e-6);
        assert!(((hi + lo) / 2.0 - 0.3).abs() < 1e-6);
    }

    #[test]
    fn algorithm_1_catches_up_fast_then_swings_slowly_between_the_edges() {
        // A person 1.5 m away at a bearing of 40°, the head starting at 0.
        let target = PanTarget {
            bearing_rad: 40.0 * DEG,
            distance_m: 1.5,
        };
        let (lo, hi) = PanControl::swing_edges(1.0, &target);
        let mut pan = PanTrajectory::new(limits(), swing(), 0.0);
        pan.advance_to(at(10_000_000_000), SimDuration::from_millis(25), |_| {
            Some(target)
        });
        let rate =
            |t: SimTime| (pan.angle_at(t + SimDuration::from_millis(10)) - pan.angle_at(t)) / 0.01;
        // Outside the range the head runs at 60°/s (after 0.1 s of acceleration).
        assert!(
            (rate(at(200_000_000)) / DEG - 60.0).abs() < 0.1,
            "{}",
            rate(at(200_000_000)) / DEG
        );
        // Getting to the near edge (~30.8°) takes about 0.1 s + 30.8/60 s.
        let first_inside = (0..10_000)
            .map(|ms| ms * 1_000_000)
            .find(|&t| pan.angle_at(at(t)) >= lo)
            .unwrap();
        assert!(
            (0.55e9..0.7e9).contains(&(first_inside as f64)),
            "{first_inside}"
        );
        // From then on it swings between the edges at 15°/s, overshooting each by at most v²/2a + one step.
        let overshoot = (15.0 * DEG).powi(2) / (2.0 * limits().max_accel_rad_s2) + 0.02 * DEG;
        let after: Vec<f32> = (3_000..10_000)
            .map(|ms| pan.angle_at(at(ms * 1_000_000)))
            .collect();
        let (min, max) = after
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        assert!(
            min >= lo - overshoot && min < lo + 0.1 * DEG,
            "{min} vs {lo}"
        );
        assert!(
            max <= hi + overshoot && max > hi - 0.1 * DEG,
            "{max} vs {hi}"
        );
        // Reversals happen, at the slow speed.
        let speeds: Vec<f32> = (3_000..9_900)
            .step_by(50)
            .map(|ms| rate(at(ms * 1_000_000)).abs() / DEG)
            .collect();
        assert!(speeds.iter().all(|&s| s <= 15.5), "{speeds:?}");
        let (mut reversals, mut last_sign) = (0, 0.0f32);
        for w in after.windows(2) {
            let sign = (w[1] - w[0]).signum();
            if w[1] != w[0] {
                if last_sign != 0.0 && sign != last_sign {
                    reversals += 1;
                }
                last_sign = sign;
            }
        }
        // θd = 18.4° at 15°/s: a swing takes ~1.3 s, so 7 s holds five or six.
        assert!((4..=7).contains(&reversals), "{reversals}");
    }

    #[test]
    fn a_fixed_mount_never_moves_and_no_target_holds_still() {
        let mut fixed = PanTrajectory::new(limits(), PanControl::Fixed(0.5), 0.0);
        fixed.advance_to(at(1_000_000_000), SimDuration::from_millis(25), |_| None);
        assert_eq!(fixed.angle_at(at(777_777_777)), 0.5);
        let mut idle = PanTrajectory::new(limits(), swing(), 0.2);
        idle.advance_to(at(1_000_000_000), SimDuration::from_millis(25), |_| None);
        assert_eq!(idle.angle_at(at(999_000_000)), 0.2);
    }
}
