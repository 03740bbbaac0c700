//! When a scanning sensor crosses a person: the instant its scan (a LiDAR head's azimuth, a rolling
//! shutter's row) passes over them, so that labels and the points or pixels on the person agree even for
//! someone moving fast.
//!
//! The instant depends on where the person is then, and where they are depends on the instant, so it is
//! found by fixed-point steps. Both the LiDAR labels ([`crate::observe`]) and the camera's
//! ([`crate::camera::annotate`]) use this one iteration; what differs is only how a sensor-frame point
//! maps to the instant that scans it (azimuth → firing time; image row → row exposure time), which each
//! passes in.

use glam::{Affine3A, Vec3};

use bodyscan_sim::time::SimTime;
use bodyscan_sim::world::Person;

/// Fixed-point steps: two settle the instant to well under a column or row for walking speeds.
const CROSSING_STEPS: usize = 2;

/// The instant (ns) the sensor scans `person`'s reach centre, from the first guess `t_guess` (ns).
/// `world_from_sensor(t)` is the sensor's pose at `t`; `scanned_at(p)` is when the scan passes the point
/// `p` given in that sensor frame.
pub(crate) fn crossing_time(
    person: &Person,
    t_guess: SimTime,
    world_from_sensor: impl Fn(SimTime) -> Affine3A,
    mut scanned_at: impl FnMut(Vec3) -> SimTime,
) -> SimTime {
    let mut t = t_guess;
    for _ in 0..CROSSING_STEPS {
        let centre = person.reach_center(&person.state_at(t));
        let p = world_from_sensor(t).inverse().transform_point3(centre);
        t = scanned_at(p);
    }
    t
}
