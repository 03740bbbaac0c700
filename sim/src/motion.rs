//! Motion on the floor plane: where a person or a platform is, and which way it faces, as a pure function
//! of time.

use glam::Vec2;

use crate::geometry::wrap_angle;

/// Length of path over which a heading turns at a waypoint, metres (capped at half of each leg). At
/// walking speed a 90° corner then takes about half a second.
pub const TURN_DISTANCE_M: f32 = 0.6;

/// A path over the floor (world x, y in metres) followed at constant speed.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanarPath {
    /// At least two points, metres.
    waypoints: Vec<Vec2>,
    /// Walking speed, m/s (> 0).
    speed_mps: f32,
    /// After the last waypoint, go on to the first and around again; otherwise stop at the last one.
    closed: bool,
    /// Cumulative length at each waypoint (and, when closed, at the return to the first).
    cumulative_m: Vec<f32>,
}

/// Where a moving thing is at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanarState {
    /// Position on the floor, metres, world frame.
    pub position: Vec2,
    /// Heading of the direction of travel, radians, counter-clockwise from world +x.
    pub yaw_rad: f32,
    /// Speed at this instant, m/s (0 once a path that is not closed has ended).
    pub speed_mps: f32,
    /// Distance travelled since t = 0, metres.
    pub distance_m: f32,
}

impl PlanarPath {
    /// A path through `waypoints` at `speed_mps`. Returns `None` when there are fewer than two waypoints,
    /// two consecutive waypoints coincide, or the speed is not positive — callers validate input first and
    /// report those in their own terms.
    pub fn new(waypoints: Vec<Vec2>, speed_mps: f32, closed: bool) -> Option<PlanarPath> {
        if waypoints.len() < 2 || !(speed_mps > 0.0 && speed_mps.is_finite()) {
            return None;
        }
        let mut cumulative_m = vec![0.0];
        let n = waypoints.len();
        let legs = if closed { n } else { n - 1 };
        for i in 0..legs {
            let len = (waypoints[(i + 1) % n] - waypoints[i]).length();
            if len <= 1e-6 {
                return None;
            }
            cumulative_m.push(cumulative_m[i] + len);
        }
        Some(PlanarPath {
            waypoints,
            speed_mps,
            closed,
            cumulative_m,
        })
    }

    /// Total length, metres (one lap when closed).
    pub fn length_m(&self) -> f32 {
        self.cumulative_m.last().copied().unwrap_or(0.0)
    }

    /// Speed along the path, m/s.
    pub fn speed_mps(&self) -> f32 {
        self.speed_mps
    }

    /// Heading of leg `leg` (from waypoint `leg` to the next).
    fn leg_heading(&self, leg: usize) -> f32 {
        let n = self.waypoints.len();
        let d = self.waypoints[(leg + 1) % n] - self.waypoints[leg];
        d.y.atan2(d.x)
    }

    /// Heading at `along` metres into a lap, on leg `leg`: the leg's direction, except within half a turn
    /// length of a corner, where it turns smoothly (smoothstep in distance) from one leg's heading to the
    /// next's. People and robots do not spin on the spot at a waypoint, and an IMU would see the spin.
    fn heading(&self, along: f32, leg: usize) -> f32 {
        let legs = self.cumulative_m.len() - 1;
        let leg_len = |i: usize| self.cumulative_m[i + 1] - self.cumulative_m[i];
        // The corner at the start of `leg` and the one at its end, if they are corners.
        let corner = |incoming: usize, outgoing: usize, at: f32| -> Option<f32> {
            let w = TURN_DISTANCE_M
                .min(0.5 * leg_len(incoming))
                .min(0.5 * leg_len(outgoing));
            let u = (along - at) / w + 0.5;
            (0.0..1.0).contains(&u).then(|| {
                let (from, to) = (self.leg_heading(incoming), self.leg_heading(outgoing));
                let x = u * u * (3.0 - 2.0 * u);
                wrap_angle(from + x * wrap_angle(to - from))
            })
        };
        let start = self.cumulative_m[leg];
        let end = self.cumulative_m[leg + 1];
        let previous = if leg > 0 {
            Some(leg - 1)
        } else if self.closed {
            Some(legs - 1)
        } else {
            None
        };
        let next = if leg + 1 < legs {
            Some(leg + 1)
        } else if self.closed {
            Some(0)
        } else {
            None
        };
        previous
            .and_then(|p| corner(p, leg, start))
            .or_else(|| next.and_then(|q| corner(leg, q, end)))
            .unwrap_or_else(|| self.leg_heading(leg))
    }

    /// State at `t_s` seconds from the start.
    pub fn state_at(&self, t_s: f64) -> PlanarState {
        let distance_m = (t_s.max(0.0) * self.speed_mps as f64) as f32;
        let total = self.length_m();
        let (along, moving) = if self.closed {
            (distance_m.rem_euclid(total), true)
        } else if distance_m >= total {
            (total, false)
        } else {
            (distance_m, true)
        };
        let n = self.waypoints.len();
        // The leg that contains `along` (the last leg at the very end).
        let leg = self
            .cumulative_m
            .windows(2)
            .position(|w| along < w[1])
            .unwrap_or(self.cumulative_m.len() - 2);
        let a = self.waypoints[leg];
        let b = self.waypoints[(leg + 1) % n];
        let f = (along - self.cumulative_m[leg])
            / (self.cumulative_m[leg + 1] - self.cumulative_m[leg]);
        let d = b - a;
        PlanarState {
            position: a + d * f.clamp(0.0, 1.0),
            yaw_rad: self.heading(along, leg),
            speed_mps: if moving { self.speed_mps } else { 0.0 },
            distance_m: if moving { distance_m } else { total },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn open_path_walks_then_stops() {
        let p = PlanarPath::new(
            vec![Vec2::ZERO, Vec2::new(2.0, 0.0), Vec2::new(2.0, 2.0)],
            1.0,
            false,
        )
        .expect("valid path");
        let s = p.state_at(1.0);
        assert!((s.position - Vec2::new(1.0, 0.0)).length() < 1e-6);
        assert!(s.yaw_rad.abs() < 1e-6);
        let s = p.state_at(3.0);
        assert!((s.position - Vec2::new(2.0, 1.0)).length() < 1e-6);
        assert!((s.yaw_rad - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
        let s = p.state_at(10.0);
        assert!((s.position - Vec2::new(2.0, 2.0)).length() < 1e-6);
        assert_eq!(s.speed_mps, 0.0);
    }

    #[test]
    fn closed_path_loops() {
        let square = vec![
            Vec2::ZERO,
            Vec2::new(1.0, 0.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(0.0, 1.0),
        ];
        let p = PlanarPath::new(square, 2.0, true).expect("valid path");
        assert!((p.length_m() - 4.0).abs() < 1e-6);
        let s = p.state_at(1.75); // 3.5 m = halfway along the closing leg
        assert!((s.position - Vec2::new(0.0, 0.5)).length() < 1e-5);
        assert!((s.yaw_rad + std::f32::consts::FRAC_PI_2).abs() < 1e-5);
        assert!((p.state_at(2.0).position - Vec2::ZERO).length() < 1e-5);
    }

    #[test]
    fn headings_turn_smoothly_at_corners() {
        // A square loop at 1 m/s: legs head 0, 90°, 180°, −90°; corners turn over TURN_DISTANCE_M.
        let square = vec![
            Vec2::ZERO,
            Vec2::new(4.0, 0.0),
            Vec2::new(4.0, 4.0),
            Vec2::new(0.0, 4.0),
        ];
        let path = PlanarPath::new(square, 1.0, true).unwrap();
        assert!(path.state_at(2.0).yaw_rad.abs() < 1e-6);
        assert!((path.state_at(6.0).yaw_rad - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
        // Halfway through a corner, halfway round; never a jump, all the way round the loop.
        assert!((path.state_at(4.0).yaw_rad - std::f32::consts::FRAC_PI_4).abs() < 1e-4);
        let mut previous = path.state_at(0.0).yaw_rad;
        let mut largest_step = 0.0f32;
        for i in 1..=1600 {
            let yaw = path.state_at(i as f64 * 0.01).yaw_rad;
            largest_step = largest_step.max(wrap_angle(yaw - previous).abs());
            previous = yaw;
        }
        // 90° over 0.6 m at 1 cm steps with a smoothstep peak of 1.5×: < 2.5° a step.
        assert!(
            largest_step.to_degrees() < 2.5,
            "{}°",
            largest_step.to_degrees()
        );
    }

    #[test]
    fn rejects_degenerate_paths() {
        assert!(PlanarPath::new(vec![Vec2::ZERO], 1.0, false).is_none());
        assert!(PlanarPath::new(vec![Vec2::ZERO, Vec2::ZERO], 1.0, false).is_none());
        assert!(PlanarPath::new(vec![Vec2::ZERO, Vec2::X], 0.0, false).is_none());
    }
}
