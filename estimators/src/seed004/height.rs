//! Seed 004's height estimate (§3.2): a person's height from one LiDAR sweep, as the top of their points
//! above the floor found in the background around them.
//!
//! The paper segments the person by change detection against a reference cloud taken without them, and
//! reads the floor from that reference: `A_h = |g_y − max_y(P_t)|`, the floor point `g` below the person's
//! centroid. Here the segmentation is given (the caller's person points), and the floor is the background
//! points' height around the person: the median height of the background returns within
//! [`FLOOR_RADIUS_M`] of the person's centroid (horizontally) that lie no higher than
//! [`FLOOR_BAND_M`] above the lowest of them, which are the floor's.
//!
//! Frame: any with +z up and the floor horizontal (a level sensor's REP-103 frame is one), metres.

use glam::Vec3;

/// How far around the person (horizontally) the floor is looked for, metres.
pub const FLOOR_RADIUS_M: f32 = 1.5;

/// Background returns at most this much above the lowest one near the person count as floor, metres.
pub const FLOOR_BAND_M: f32 = 0.05;

/// One height estimate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeightEstimate {
    /// Top of the person's points above the floor, metres.
    pub height_m: f32,
    /// The floor's height in the points' frame, metres.
    pub floor_z_m: f32,
    /// The person's highest point, metres.
    pub top_z_m: f32,
}

/// The height of the person whose returns are `person`, with `background` the sweep's other returns
/// (same frame, +z up). `None` when there are no person points or no background near them to find
/// the floor in.
pub fn estimate_height(person: &[Vec3], background: &[Vec3]) -> Option<HeightEstimate> {
    if person.is_empty() {
        return None;
    }
    let centroid = person.iter().fold(Vec3::ZERO, |a, &p| a + p) / person.len() as f32;
    let top_z_m = person.iter().map(|p| p.z).fold(f32::NEG_INFINITY, f32::max);
    let near: Vec<f32> = background
        .iter()
        .filter(|p| (p.truncate() - centroid.truncate()).length() <= FLOOR_RADIUS_M)
        .map(|p| p.z)
        .collect();
    let lowest = near.iter().copied().fold(f32::INFINITY, f32::min);
    let mut floor: Vec<f32> = near
        .into_iter()
        .filter(|&z| z <= lowest + FLOOR_BAND_M)
        .collect();
    if floor.is_empty() {
        return None;
    }
    floor.sort_by(f32::total_cmp);
    let floor_z_m = floor[floor.len() / 2];
    Some(HeightEstimate {
        height_m: top_z_m - floor_z_m,
        floor_z_m,
        top_z_m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn height_is_the_top_above_the_floor_near_the_person() {
        // A floor 1.0 m below the sensor with ±1 cm ripple, a far wall's foot lower still (outside the
        // radius), and a person whose top return is 0.70 m above the sensor.
        let mut background: Vec<Vec3> = (0..200)
            .map(|k| {
                let a = k as f32 * 0.1;
                let r = 0.3 + 0.005 * k as f32;
                Vec3::new(
                    3.0 + r * a.cos(),
                    r * a.sin(),
                    -1.0 + 0.01 * (a * 3.0).sin(),
                )
            })
            .collect();
        background.push(Vec3::new(9.0, 0.0, -1.3));
        // Returns on a table beside the person: above the floor band, not floor.
        background.extend((0..20).map(|k| Vec3::new(3.5, 0.5 + 0.01 * k as f32, -0.25)));
        let person: Vec<Vec3> = (0..50)
            .map(|k| Vec3::new(3.0, 0.1, -0.98 + 1.68 * k as f32 / 49.0))
            .collect();
        let h = estimate_height(&person, &background).expect("a floor near the person");
        assert!((h.top_z_m - 0.70).abs() < 1e-5);
        assert!((h.floor_z_m + 1.0).abs() < 0.011, "{h:?}");
        assert!((h.height_m - 1.70).abs() < 0.011, "{h:?}");
        assert_eq!(estimate_height(&[], &background), None);
        assert_eq!(
            estimate_height(&person, &[Vec3::new(20.0, 0.0, -1.0)]),
            None
        );
    }
}
