//! Motion on the floor plane: where a person or a platform is, and which way it faces, as a pure function
//! of time.

use glam::Vec2;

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
            yaw_rad: d.y.atan2(d.x),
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
    fn rejects_degenerate_paths() {
        assert!(PlanarPath::new(vec![Vec2::ZERO], 1.0, false).is_none());
        assert!(PlanarPath::new(vec![Vec2::ZERO, Vec2::ZERO], 1.0, false).is_none());
        assert!(PlanarPath::new(vec![Vec2::ZERO, Vec2::X], 0.0, false).is_none());
    }
}
