//! Seed 000's joint angles from a vertical LiDAR and a camera (§3.2): the person's LiDAR points laid on
//! the camera's image of them, each 2D keypoint given the 3D centroid of the points nearest it, and the
//! angle at a joint from three such centroids.
//!
//! The paper does not project the cloud with the camera's calibration: it drops the points' depth and
//! scales and shifts the 2D cloud so that its extent is the person's box in the image (§3.2.3,
//! [`fit_to_box`]). Each keypoint then takes the 10 fitted points nearest it within 40 px (all of them
//! if fewer; §3.2.5, [`joint_centroid`]) and their original 3D positions' mean; the angle at B is
//! θ = arccos(BA·BC / |BA||BC|) ([`angle_deg`]). The camera-only baseline (the paper's "YOLO v7" column)
//! is the same angle from the 2D keypoints.
//!
//! Frames: the cloud's points in any metric frame with +z up; `across` is the horizontal direction that
//! runs left to right in the image, so a point's 2D position is (its coordinate along `across`, its z).
//! Pixels: x right, y down.

use glam::{Vec2, Vec3};

/// Points a keypoint takes (the paper's 10).
pub const NEAREST_POINTS: usize = 10;

/// How far from a keypoint its points may lie, pixels (the paper's 40).
pub const SEARCH_RADIUS_PX: f32 = 40.0;

/// The cloud laid on the person's box: each point's pixel position, in the points' order. The cloud's
/// extent along `across` and in z is scaled to the box's width and height (`[x, y, w, h]`, pixels) and
/// shifted onto it, the highest point at the box's top. Empty for fewer than two points or a cloud with no
/// extent.
pub fn fit_to_box(points: &[Vec3], across: Vec3, bbox_xywh: [f32; 4]) -> Vec<Vec2> {
    let across = Vec3::new(across.x, across.y, 0.0).normalize_or_zero();
    let flat: Vec<Vec2> = points
        .iter()
        .map(|p| Vec2::new(p.dot(across), p.z))
        .collect();
    let (lo, hi) = flat.iter().fold(
        (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY)),
        |(lo, hi), &p| (lo.min(p), hi.max(p)),
    );
    let extent = hi - lo;
    if flat.len() < 2 || extent.x <= 0.0 || extent.y <= 0.0 {
        return Vec::new();
    }
    let [x, y, w, h] = bbox_xywh;
    flat.iter()
        .map(|p| {
            Vec2::new(
                x + (p.x - lo.x) / extent.x * w,
                y + (hi.y - p.y) / extent.y * h,
            )
        })
        .collect()
}

/// The 3D centroid of the [`NEAREST_POINTS`] points whose fitted pixels (`fitted`, in `points`' order) lie
/// nearest `keypoint_px` within [`SEARCH_RADIUS_PX`]; `None` when none does.
pub fn joint_centroid(keypoint_px: Vec2, fitted: &[Vec2], points: &[Vec3]) -> Option<Vec3> {
    let mut near: Vec<(f32, usize)> = fitted
        .iter()
        .enumerate()
        .map(|(i, p)| (p.distance(keypoint_px), i))
        .filter(|(d, _)| *d <= SEARCH_RADIUS_PX)
        .collect();
    if near.is_empty() {
        return None;
    }
    near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    near.truncate(NEAREST_POINTS);
    Some(near.iter().map(|&(_, i)| points[i]).sum::<Vec3>() / near.len() as f32)
}

/// The angle at `b` between `a` and `c`, degrees; `None` if either arm has no length.
pub fn angle_deg(a: Vec3, b: Vec3, c: Vec3) -> Option<f32> {
    let (ba, bc) = (a - b, c - b);
    let norms = ba.length() * bc.length();
    (norms > 0.0).then(|| (ba.dot(bc) / norms).clamp(-1.0, 1.0).acos().to_degrees())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cloud_is_scaled_onto_the_box() {
        // A 0.6 × 1.8 m cloud across +y; the box 120 × 360 px at (100, 50).
        let points = [
            Vec3::new(3.0, -0.3, 0.0),
            Vec3::new(3.1, 0.3, 1.8),
            Vec3::new(2.9, 0.0, 0.9),
        ];
        let px = fit_to_box(&points, Vec3::Y, [100.0, 50.0, 120.0, 360.0]);
        assert_eq!(px[0], Vec2::new(100.0, 410.0));
        assert_eq!(px[1], Vec2::new(220.0, 50.0));
        assert_eq!(px[2], Vec2::new(160.0, 230.0));
        assert!(fit_to_box(&points[..1], Vec3::Y, [0.0, 0.0, 1.0, 1.0]).is_empty());
    }

    #[test]
    fn a_keypoint_takes_its_nearest_ten_within_the_radius() {
        // Twelve points 1 px apart in a row from the keypoint, and one 41 px away.
        let mut fitted: Vec<Vec2> = (0..12).map(|i| Vec2::new(i as f32, 0.0)).collect();
        fitted.push(Vec2::new(41.0, 0.0));
        let points: Vec<Vec3> = (0..13).map(|i| Vec3::new(i as f32, 0.0, 0.0)).collect();
        let c = joint_centroid(Vec2::ZERO, &fitted, &points).unwrap();
        assert!((c.x - 4.5).abs() < 1e-6, "{c}");
        // Fewer than ten within the radius: all of them (here the one at 41 px).
        let c = joint_centroid(Vec2::new(60.0, 0.0), &fitted, &points).unwrap();
        assert_eq!(c, Vec3::new(12.0, 0.0, 0.0));
        assert_eq!(
            joint_centroid(Vec2::new(200.0, 0.0), &fitted, &points),
            None
        );
    }

    #[test]
    fn angles_are_the_arccos_of_the_arms() {
        let b = Vec3::new(1.0, 1.0, 1.0);
        let right = angle_deg(b + Vec3::X, b, b + Vec3::Z).unwrap();
        assert!((right - 90.0).abs() < 1e-4);
        let a = angle_deg(b - Vec3::Z, b, b + Vec3::new(0.0, 1.0, -1.0)).unwrap();
        assert!((a - 45.0).abs() < 1e-4);
        assert_eq!(angle_deg(b, b, Vec3::ZERO), None);
    }
}
