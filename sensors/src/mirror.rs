//! Flat mirrors and the solid parts of a scanning device, and how one beam travels through them.
//!
//! Everything here is in the *head frame* of the device that carries the mirrors (the frame that turns with
//! the pan axis): metres, REP-103 (x forward, y left, z up). A beam leaves the scanner's centre, may meet
//! a mirror (and fold, specular reflection), and leaves the device along its last segment; the caller casts
//! that segment into the world. The distance a scanner measures is the whole path, folds included.

use glam::{Vec2, Vec3};

use bodyscan_sim::geometry::{Aabb, Ray};

/// A rectangular flat mirror. Its front (reflecting) side faces along `normal`; the back is an opaque plate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mirror {
    /// Centre of the reflecting surface, metres, head frame.
    pub centre: Vec3,
    /// Unit normal of the reflecting side.
    pub normal: Vec3,
    /// Unit vector along the mirror's length (perpendicular to `normal`).
    pub length_axis: Vec3,
    /// Half the length and half the width, metres.
    pub half_size: Vec2,
    /// Fraction of the beam's power the mirror returns, [0, 1] (applied once on the way out and once back).
    pub reflectance: f32,
}

impl Mirror {
    /// A mirror standing across the x–z plane (the scan plane of a vertical scanner): centre `(x, z)`,
    /// reflecting normal at `normal_elevation_rad` above +x in that plane, `length` along the plane and
    /// `width` along y, metres.
    pub fn in_xz_plane(
        centre_xz: Vec2,
        normal_elevation_rad: f32,
        length: f32,
        width: f32,
        reflectance: f32,
    ) -> Mirror {
        let (s, c) = normal_elevation_rad.sin_cos();
        Mirror {
            centre: Vec3::new(centre_xz.x, 0.0, centre_xz.y),
            normal: Vec3::new(c, 0.0, s),
            length_axis: Vec3::new(-s, 0.0, c),
            half_size: Vec2::new(length, width) * 0.5,
            reflectance,
        }
    }

    /// Where `ray` meets the mirror plate within `(0, ray.t_max]`: the distance and whether it met the
    /// reflecting side.
    pub fn intersect(&self, ray: &Ray) -> Option<(f32, bool)> {
        let denominator = ray.direction.dot(self.normal);
        if denominator.abs() < 1e-9 {
            return None;
        }
        let t = (self.centre - ray.origin).dot(self.normal) / denominator;
        if !(t > MIN_SEGMENT_M && t <= ray.t_max) {
            return None;
        }
        let offset = ray.at(t) - self.centre;
        let width_axis = self.normal.cross(self.length_axis);
        let inside = offset.dot(self.length_axis).abs() <= self.half_size.x
            && offset.dot(width_axis).abs() <= self.half_size.y;
        inside.then_some((t, denominator < 0.0))
    }

    /// `direction` reflected specularly.
    pub fn reflect(&self, direction: Vec3) -> Vec3 {
        direction - 2.0 * direction.dot(self.normal) * self.normal
    }

    /// `point` mirrored through the mirror's plane: the origin of the "virtual scanner" the mirror makes.
    pub fn image_of(&self, point: Vec3) -> Vec3 {
        point - 2.0 * (point - self.centre).dot(self.normal) * self.normal
    }
}

/// A solid box of the device (the scanner's housing, a base plate, a frame), head frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DevicePart {
    /// The box, metres, head frame.
    pub bounds: Aabb,
    /// Whether beams leaving the scanner directly can meet it. The scanner's own housing cannot (its beams
    /// start inside, behind the window) but folded beams coming back can.
    pub blocks_direct: bool,
}

/// Segments shorter than this (metres) are not tested again against the surface they left.
const MIN_SEGMENT_M: f32 = 1e-5;

/// At most this many folds are followed (two mirrors facing each other would otherwise loop).
pub const MAX_FOLDS: usize = 2;

/// How one beam leaves the device.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BeamExit {
    /// It leaves along `ray` (head frame; `t_max` is what is left of the range) after `travelled_m` inside
    /// the device, last folded by mirror `mirror` (1-based; 0 = direct), keeping `gain` of its power.
    Out {
        /// The last segment, head frame.
        ray: Ray,
        /// Path length before `ray.origin`, metres.
        travelled_m: f32,
        /// 1-based index of the last mirror that folded it, 0 for none.
        mirror: u8,
        /// Round-trip power factor of the mirrors on the path.
        gain: f32,
    },
    /// It ends on the device itself (a part, or a mirror's back) after `range_m` metres of path.
    Device {
        /// Path length to the device surface, metres.
        range_m: f32,
        /// Index of the mirror whose fold it last followed, 0 for none.
        mirror: u8,
        /// Where it ends, head frame.
        point: Vec3,
        /// Its direction there.
        direction: Vec3,
    },
}

/// Follows a beam from `origin` along `direction` (head frame) through `mirrors` and `parts`, up to
/// `max_range_m` of path.
pub fn trace_beam(
    origin: Vec3,
    direction: Vec3,
    max_range_m: f32,
    mirrors: &[Mirror],
    parts: &[DevicePart],
) -> BeamExit {
    let mut ray = Ray::new(origin, direction, max_range_m);
    let (mut travelled, mut mirror, mut gain) = (0.0f32, 0u8, 1.0f32);
    for fold in 0..=MAX_FOLDS {
        // The nearest device surface on this segment: a mirror (either side) or a part.
        let mut nearest: Option<(f32, Option<usize>)> = None;
        for (i, m) in mirrors.iter().enumerate() {
            if let Some((t, front)) = m.intersect(&ray) {
                if nearest.is_none_or(|(best, _)| t < best) {
                    nearest = Some((t, front.then_some(i)));
                }
            }
        }
        let inv = ray.direction.recip();
        for part in parts.iter().filter(|p| p.blocks_direct || fold > 0) {
            if let Some(t) = part
                .bounds
                .ray_entry(&ray, inv)
                .filter(|&t| t > MIN_SEGMENT_M)
            {
                if nearest.is_none_or(|(best, _)| t < best) {
                    nearest = Some((t, None));
                }
            }
        }
        match nearest {
            None => {
                return BeamExit::Out {
                    ray,
                    travelled_m: travelled,
                    mirror,
                    gain,
                }
            }
            Some((t, Some(i))) if fold < MAX_FOLDS => {
                let m = &mirrors[i];
                travelled += t;
                gain *= m.reflectance * m.reflectance;
                mirror = (i + 1) as u8;
                ray = Ray::new(
                    ray.at(t),
                    m.reflect(ray.direction).normalize(),
                    max_range_m - travelled,
                );
            }
            Some((t, _)) => {
                return BeamExit::Device {
                    range_m: travelled + t,
                    mirror,
                    point: ray.at(t),
                    direction: ray.direction,
                }
            }
        }
    }
    unreachable!("the loop returns by its last fold")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tilted_mirror() -> Mirror {
        // 45° mirror 0.1 m above the origin, facing forward-down: sends an upward beam forward.
        Mirror::in_xz_plane(
            Vec2::new(0.0, 0.1),
            (-45.0f32).to_radians(),
            0.05,
            0.05,
            1.0,
        )
    }

    #[test]
    fn an_upward_beam_folds_forward_with_the_path_counted() {
        let exit = trace_beam(Vec3::ZERO, Vec3::Z, 30.0, &[tilted_mirror()], &[]);
        let BeamExit::Out {
            ray,
            travelled_m,
            mirror,
            ..
        } = exit
        else {
            panic!("{exit:?}");
        };
        assert_eq!(mirror, 1);
        assert!((travelled_m - 0.1).abs() < 1e-6);
        assert!((ray.origin - Vec3::new(0.0, 0.0, 0.1)).length() < 1e-6);
        assert!(
            (ray.direction - Vec3::X).length() < 1e-6,
            "{}",
            ray.direction
        );
        assert!((ray.t_max - 29.9).abs() < 1e-5);
    }

    #[test]
    fn the_virtual_scanner_is_the_mirror_image_of_the_real_one() {
        let m = tilted_mirror();
        let image = m.image_of(Vec3::ZERO);
        // Any folded beam lies on a line through the image.
        let d = Vec3::new(0.1, 0.0, 1.0).normalize();
        let BeamExit::Out { ray, .. } = trace_beam(Vec3::ZERO, d, 30.0, &[m], &[]) else {
            panic!("beam should fold");
        };
        let from_image = (ray.origin - image).normalize();
        assert!((from_image - ray.direction).length() < 1e-5);
        assert!(
            (image - Vec3::new(-0.1, 0.0, 0.1)).length() < 1e-6,
            "{image}"
        );
    }

    #[test]
    fn the_back_of_a_mirror_and_device_parts_stop_beams() {
        let m = tilted_mirror();
        // From above, the beam meets the mirror's back.
        let exit = trace_beam(Vec3::new(0.0, 0.0, 0.3), -Vec3::Z, 30.0, &[m], &[]);
        assert!(
            matches!(exit, BeamExit::Device { range_m, mirror: 0, .. } if (range_m - 0.2).abs() < 1e-6)
        );
        // The housing stops folded beams only.
        let housing = DevicePart {
            bounds: Aabb {
                min: Vec3::new(0.2, -0.05, 0.05),
                max: Vec3::new(0.3, 0.05, 0.15),
            },
            blocks_direct: false,
        };
        let exit = trace_beam(Vec3::ZERO, Vec3::Z, 30.0, &[m], &[housing]);
        assert!(
            matches!(exit, BeamExit::Device { range_m, mirror: 1, .. } if (range_m - 0.3).abs() < 1e-6),
            "{exit:?}"
        );
        let forward = trace_beam(Vec3::new(0.0, 0.0, 0.1), Vec3::X, 30.0, &[], &[housing]);
        assert!(matches!(forward, BeamExit::Out { mirror: 0, .. }));
    }
}
