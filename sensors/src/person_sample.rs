//! One LiDAR measurement of one person: a training sample of `bodyscan generate`.
//!
//! Seed 001 (§3.3.1) defines a sample as "one LiDAR measurement of one simulated person". Here that is the
//! part of one revolution of a rotating LiDAR whose rays can reach the person: the columns around the
//! person's bearing and, in them, the lasers whose elevation can meet the person's box (and, when
//! background is kept, the floor and walls within a margin around it). Only those rays are cast; the rest
//! of the revolution could not return a point on or near the person.
//!
//! **The frame.** Rays are cast in a world that moves with the person (the person is posed once and
//! stands still in it): the sensor's motion *relative to the person* moves the rays instead, so a walking
//! person seen from a moving platform is distorted as a real sweep distorts them, at the cost of one
//! offset per ray. The person's limbs are frozen at the instant the head faces them; the head takes a few
//! milliseconds to cross a person (4.5 ms at 10 Hz for a person 2 m away), in which a walking limb moves
//! about a centimetre.
//!
//! **Time.** Column `k` is the `k`-th column after the start of the sample's revolution; `k` may be
//! negative or past the revolution's end for a person right behind the sensor, whose columns then follow
//! each other without a seam. Each point's `time_s` is its laser's firing instant in seconds from the
//! instant the head faces the centre of the person's box (negative before).
//!
//! **Occlusion.** Each ray is cast against the person alone and then against everything else (the static
//! world, other people) up to the person's hit: rays that meet the person alone are the person's
//! *unoccluded* rays, those where the person is also the closest hit their *visible* rays.

use glam::{Affine3A, Vec3};

use bodyscan_sim::fan::FanCaster;
use bodyscan_sim::geometry::{wrap_angle, Aabb, Ray};
use bodyscan_sim::rng::SimRng;
use bodyscan_sim::world::{CastScene, Hit, PosedPerson, StaticScene, StaticSceneBuilder};

use crate::range::RangeMeasurement;
use crate::rotating::RotatingLidar;
use crate::sweep::SweepPoint;

/// Where the sensor is and how it moves relative to the person, and what to keep besides the person.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampleView {
    /// The sensor frame (REP-103) when its head faces the person, in the frame moving with the person.
    pub world_from_sensor: Affine3A,
    /// Velocity of the sensor relative to the person, in that frame, m/s.
    pub relative_velocity_mps: Vec3,
    /// Returns on anything but the person are kept when they land within this horizontal distance of the
    /// person's posed box (and no higher than the margin above it), metres; `None` keeps the person only.
    pub background_margin_m: Option<f32>,
    /// Whether the static world may stand between the sensor and the person. A floor alone cannot: the
    /// sensor and every point of a person standing on it are above it, and so is the segment between
    /// them. Then, with no other people, a ray that meets the person needs no second cast, nor does any
    /// ray when no background is kept.
    pub statics_in_front: bool,
    /// How the person's own hits are found; the points are the same either way.
    pub target_cast: TargetCast,
}

/// How [`cast_person_sample`] finds the rays' hits on the person: the same hits either way (but at ties,
/// two triangles within a few units in the last place, see [`bodyscan_sim::fan`]), at different costs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TargetCast {
    /// The person's skin projected onto the rays ([`PosedPerson::cast_fan`]), with no BVH refitted; the
    /// refitted BVH when the sensor is too near the person for a fan.
    #[default]
    Fan,
    /// The person's refitted BVH, always.
    Tree,
}

/// What one sample measured.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PersonSample {
    /// Returns in column then firing order, sensor frame at each column's start, metres: on the person
    /// (`instance` = the person's id) and, where kept, on other people (their ids) and the background (0).
    pub points: Vec<SweepPoint>,
    /// Points on the person.
    pub person_points: u32,
    /// Points on anything else.
    pub other_points: u32,
    /// Rays cast.
    pub rays: u32,
    /// Rays that meet the person when the person is cast alone (before noise and dropout).
    pub unoccluded_rays: u32,
    /// Of those, the rays on which the person is the closest hit.
    pub visible_rays: u32,
}

impl PersonSample {
    /// Share of the person's unoccluded rays that see them, [0, 1]; 0 when no ray meets them.
    pub fn visible_fraction(&self) -> f32 {
        if self.unoccluded_rays == 0 {
            0.0
        } else {
            self.visible_rays as f32 / self.unoccluded_rays as f32
        }
    }
}

/// The person's box as the rays must reach it: the posed box, grown by the background margin sideways
/// and down to the floor when background is kept, and by how far the sensor moves while the head crosses.
struct Reach {
    /// Box in the sensor frame at the crossing instant (of the world box's corners).
    sensor_box: Aabb,
    /// The region whose non-person returns are kept, world frame.
    keep: Option<Aabb>,
}

fn reach(target: &PosedPerson, view: &SampleView) -> Reach {
    let body = target.bounds();
    // During a crossing of at most ~20 ms the relative motion shifts the rays by |v| · 20 ms.
    let drift = view.relative_velocity_mps.length() * 0.02 + 0.02;
    let keep = view.background_margin_m.map(|m| Aabb {
        min: Vec3::new(body.min.x - m, body.min.y - m, f32::NEG_INFINITY),
        max: Vec3::new(body.max.x + m, body.max.y + m, body.max.z + m),
    });
    let (lo, hi) = match view.background_margin_m {
        // The floor under the margin is background to keep: reach down to it (z = 0, or below the body).
        Some(m) => (
            Vec3::new(body.min.x - m, body.min.y - m, body.min.z.min(0.0) - 0.05),
            Vec3::new(body.max.x + m, body.max.y + m, body.max.z + m),
        ),
        None => (body.min, body.max),
    };
    let sensor_from_world = view.world_from_sensor.inverse();
    let mut sensor_box = Aabb {
        min: Vec3::INFINITY,
        max: Vec3::NEG_INFINITY,
    };
    for i in 0..8 {
        let corner = Vec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        );
        sensor_box = sensor_box.extended(sensor_from_world.transform_point3(corner));
    }
    sensor_box.min -= Vec3::splat(drift);
    sensor_box.max += Vec3::splat(drift);
    Reach { sensor_box, keep }
}

/// Buffers of [`cast_on`].
#[derive(Default)]
struct CastScratch {
    limits: Vec<Ray>,
    found: Vec<Option<Hit>>,
}

/// [`CastScene::cast_people_each`] of `rays` on `person` alone: `hits[i]` holds ray `i`'s closest hit so
/// far on entry, and on return the person's hit where it is closer. As a fan when `how` says so and the
/// person is far enough from the rays' origins for one, else on the person's refitted BVH.
fn cast_on(
    person: &mut PosedPerson,
    rays: &[Ray],
    hits: &mut [Option<Hit>],
    how: TargetCast,
    scratch: &mut CastScratch,
) {
    let CastScratch { limits, found } = scratch;
    limits.clear();
    limits.extend(rays.iter().zip(hits.iter()).map(|(ray, best)| Ray {
        t_max: best.map_or(ray.t_max, |b| b.t),
        ..*ray
    }));
    found.clear();
    found.resize(rays.len(), None);
    let fanned =
        how == TargetCast::Fan && FAN.with_borrow_mut(|fan| person.cast_fan(fan, limits, found));
    if !fanned {
        person.refit();
        CastScene::new(empty_scene(), [&*person]).cast_people_each(limits, found);
    }
    for (hit, found) in hits.iter_mut().zip(found.iter()) {
        if found.is_some() {
            *hit = *found;
        }
    }
}

/// A static world with nothing in it, for casting people alone.
fn empty_scene() -> &'static StaticScene {
    static EMPTY: std::sync::OnceLock<StaticScene> = std::sync::OnceLock::new();
    EMPTY.get_or_init(|| StaticSceneBuilder::default().build())
}

thread_local! {
    /// Each thread's buffers for casting targets as fans.
    static FAN: std::cell::RefCell<FanCaster> = std::cell::RefCell::default();
}

/// Casts one sample: the rays of `lidar` that can reach `target` (posed, with id ≥ 1), against the target
/// and against `others` (the people who may stand in the way) and `statics` (floor, walls, boxes). With
/// `noise`, every hit draws its dropout and range error from it in ray order (see [`RangeMeasurement`]).
///
/// No one's BVH need be refitted ([`PosedPerson::skinned_reusing`]): each person's skin is cast as a fan
/// ([`PosedPerson::cast_fan`]), and refitted here only when the sensor stands too near them for one (or
/// `view.target_cast` asks for the tree).
pub fn cast_person_sample(
    lidar: &RotatingLidar,
    range: &RangeMeasurement,
    target: &mut PosedPerson,
    others: &mut [PosedPerson],
    statics: &StaticScene,
    view: &SampleView,
    mut noise: Option<&mut SimRng>,
) -> PersonSample {
    let reach = reach(target, view);
    let b = reach.sensor_box;
    let columns = lidar.columns() as f64;
    let column_s = 1.0 / (lidar.rate_hz() * columns);
    let column_rad = std::f64::consts::TAU / columns;

    // Columns: those whose head angle comes within the box's azimuth spread (plus the lasers' azimuth
    // offsets and the head's turn during a firing sequence) of the box's centre.
    let centre = 0.5 * (b.min + b.max);
    let centre_azimuth = centre.y.atan2(centre.x);
    let inside = b.min.x <= 0.0 && b.max.x >= 0.0 && b.min.y <= 0.0 && b.max.y >= 0.0;
    let half_width = if inside {
        std::f32::consts::PI
    } else {
        [
            (b.min.x, b.min.y),
            (b.min.x, b.max.y),
            (b.max.x, b.min.y),
            (b.max.x, b.max.y),
        ]
        .iter()
        .map(|&(x, y)| wrap_angle(y.atan2(x) - centre_azimuth).abs())
        .fold(0.0f32, f32::max)
    };
    let firing_turn = lidar.head_turn_rad(lidar.max_firing_offset_nanos()).abs();
    let slack = lidar.max_abs_azimuth_offset_rad() as f64 + firing_turn + column_rad;
    let centre_column = lidar.column_facing(centre_azimuth);
    let reach_columns = ((half_width as f64 + slack) / column_rad).ceil();
    let (first, last) = if inside {
        (0, lidar.columns() as i64 - 1)
    } else {
        (
            (centre_column - reach_columns).floor() as i64,
            (centre_column + reach_columns).ceil() as i64,
        )
    };

    // Lasers: those whose elevation lies between the lowest and highest the box shows from the laser's own
    // origin height (horizontal distances from the nearest point of the box's footprint to its farthest
    // corner), with a quarter of a degree to spare.
    let nearest = glam::Vec2::new(
        0.0f32.clamp(b.min.x, b.max.x),
        0.0f32.clamp(b.min.y, b.max.y),
    )
    .length();
    let farthest = [
        b.min.x.abs().max(b.max.x.abs()),
        b.min.y.abs().max(b.max.y.abs()),
    ];
    let farthest = (farthest[0] * farthest[0] + farthest[1] * farthest[1]).sqrt();
    let spare = 0.25f32.to_radians();
    let z0 = lidar.profile().lidar_frame_z_m;
    // Each laser's beam with the head at angle 0 of its column: the head's turn during the laser's firing
    // delay and its azimuth offset folded in, so a column turns every beam by one rotation (one sin/cos a
    // column instead of one a ray).
    let r = lidar.profile().beam_origin_radius_m;
    let beams: Vec<(u16, f64, Vec3, Vec3)> = lidar
        .lasers()
        .iter()
        .filter(|laser| {
            let z = z0 + laser.vertical_offset_m;
            let (dz_lo, dz_hi) = (b.min.z - z, b.max.z - z);
            let highest = dz_hi.atan2(if dz_hi >= 0.0 { nearest } else { farthest });
            let lowest = dz_lo.atan2(if dz_lo <= 0.0 { nearest } else { farthest });
            (lowest - spare..=highest + spare).contains(&laser.elevation_rad)
        })
        .map(|laser| {
            let fire_s = laser.firing_offset_nanos.as_secs_f64();
            let turn = lidar.head_turn_rad(laser.firing_offset_nanos) as f32;
            let (sin_t, cos_t) = turn.sin_cos();
            let (sin_a, cos_a) = (turn + laser.azimuth_offset_rad).sin_cos();
            let (sin_e, cos_e) = laser.elevation_sin_cos;
            let origin = Vec3::new(r * cos_t, r * sin_t, z0 + laser.vertical_offset_m);
            (
                laser.ring,
                fire_s,
                origin,
                Vec3::new(cos_e * cos_a, cos_e * sin_a, sin_e),
            )
        })
        .collect();

    // Each column's rays, beams by ring (elevation): neighbours in a packet when a tree is walked.
    let mut by_ring: Vec<usize> = (0..beams.len()).collect();
    by_ring.sort_by_key(|&b| beams[b].0);
    let mut slot_of_beam = vec![0; beams.len()];
    for (slot, &b) in by_ring.iter().enumerate() {
        slot_of_beam[b] = slot;
    }
    let max_range = range.max_range_m();
    let origin_at_cross: Vec3 = view.world_from_sensor.translation.into();
    let column_count = (last - first + 1).max(0) as usize;
    let mut columns = Vec::with_capacity(column_count);
    let mut rays = Vec::with_capacity(column_count * beams.len());
    for k in first..=last {
        // Seconds from the crossing instant to the column's start.
        let column_t = (k as f64 - centre_column) * column_s;
        let world_from_sensor = Affine3A {
            translation: (origin_at_cross + view.relative_velocity_mps * column_t as f32).into(),
            ..view.world_from_sensor
        };
        // The head's angle at the column's start, as a rotation of the beams.
        let world_from_head =
            world_from_sensor * Affine3A::from_rotation_z(lidar.head_angle_at_column(k));
        rays.extend(by_ring.iter().map(|&b| {
            let (_, _, origin, direction) = beams[b];
            Ray::new(
                world_from_head.transform_point3(origin),
                world_from_head.transform_vector3(direction),
                max_range,
            )
        }));
        columns.push((column_t, world_from_sensor.inverse()));
    }

    // The target alone: its skin projected onto the rays, all columns at once (a fan from about the
    // sensor's origin), or, when the sensor is too near for a fan, its refitted tree.
    let mut on_targets = vec![None; rays.len()];
    let mut scratch = CastScratch::default();
    cast_on(
        target,
        &rays,
        &mut on_targets,
        view.target_cast,
        &mut scratch,
    );

    // What stands in front of the target (or, for a ray that misses it, whatever it hits that the sample
    // keeps): the rest of the scene, up to the target, the static world first and then each person in turn.
    let nothing_in_front = !view.statics_in_front && others.is_empty();
    let (mut limited, mut limited_ray) = (Vec::new(), Vec::new());
    for (i, (ray, on_target)) in rays.iter().zip(&on_targets).enumerate() {
        if nothing_in_front && (on_target.is_some() || reach.keep.is_none()) {
            continue;
        }
        limited.push(Ray {
            t_max: on_target.map_or(max_range, |h| h.t),
            ..*ray
        });
        limited_ray.push(i);
    }
    let mut in_fronts = vec![None; rays.len()];
    if !limited.is_empty() {
        let mut front = vec![None; limited.len()];
        CastScene::new(statics, []).cast_background_each(&limited, &mut front);
        for other in others.iter_mut() {
            cast_on(other, &limited, &mut front, view.target_cast, &mut scratch);
        }
        for (&i, hit) in limited_ray.iter().zip(front) {
            in_fronts[i] = hit;
        }
    }

    let mut out = PersonSample::default();
    for (c, &(column_t, sensor_from_world)) in columns.iter().enumerate() {
        let column = c * beams.len()..(c + 1) * beams.len();
        let (column_rays, on_targets) = (&rays[column.clone()], &on_targets[column.clone()]);
        let in_fronts = &in_fronts[column];
        for (&(ring, fire_s, _, _), &slot) in beams.iter().zip(&slot_of_beam) {
            let (ray, on_target, in_front) = (column_rays[slot], on_targets[slot], in_fronts[slot]);
            out.rays += 1;
            if on_target.is_some() {
                out.unoccluded_rays += 1;
            }
            let hit: Hit = match (in_front, on_target) {
                (Some(h), _) => h,
                (None, Some(h)) => {
                    out.visible_rays += 1;
                    h
                }
                (None, None) => continue,
            };
            let draw = noise.as_deref_mut().map(|rng| range.draw(rng));
            let is_target = hit.instance == target.id.get();
            let world_point = ray.at(hit.t);
            let kept = is_target
                || reach.keep.is_some_and(|keep| {
                    (keep.min.cmple(world_point) & world_point.cmple(keep.max)).all()
                });
            if !kept {
                continue;
            }
            let Some(range_m) = range.report(hit.t, draw) else {
                continue;
            };
            out.points.push(SweepPoint {
                position: sensor_from_world.transform_point3(ray.at(range_m)),
                range_m,
                intensity: RangeMeasurement::intensity(
                    hit.reflectance,
                    hit.cos_incidence,
                    1.0,
                    hit.t,
                ),
                time_s: (column_t + fire_s) as f32,
                instance: hit.instance,
                part: hit.part,
                ring,
            });
            if is_target {
                out.person_points += 1;
            } else {
                out.other_points += 1;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use glam::Vec2;

    use bodyscan_human::{Phenotype, ProceduralBody, Sex};
    use bodyscan_sim::geometry::TriangleMesh;
    use bodyscan_sim::rng::{stream, StreamKey};
    use bodyscan_sim::time::SimTime;
    use bodyscan_sim::world::{Motion, Person, PersonId, StaticSceneBuilder};

    use super::*;
    use crate::profile::{BuiltInProfile, RotatingLidarProfile};
    use crate::rotating::LidarSettings;

    fn hdl32e() -> RotatingLidar {
        let profile = RotatingLidarProfile::built_in("velodyne_hdl32e").unwrap();
        let settings = LidarSettings {
            rate_hz: 10.0,
            columns: None,
            noise: false,
        };
        RotatingLidar::new(profile, &settings).unwrap()
    }

    fn person_at(id: u32, position: Vec2, yaw_rad: f32) -> Person {
        let body = Arc::new(ProceduralBody::build(&Phenotype::average(Sex::Male)).unwrap());
        Person::new(
            PersonId::new(id).unwrap(),
            body,
            Motion::Standing { position, yaw_rad },
            0.5,
            0.4,
        )
    }

    fn floor() -> StaticScene {
        let mut b = StaticSceneBuilder::default();
        b.add(
            &TriangleMesh::floor_rectangle(60.0, 60.0),
            &Affine3A::IDENTITY,
            0.3,
        );
        b.build()
    }

    fn view(margin: Option<f32>) -> SampleView {
        SampleView {
            world_from_sensor: Affine3A::from_translation(Vec3::new(0.0, 0.0, 1.35)),
            relative_velocity_mps: Vec3::ZERO,
            background_margin_m: margin,
            statics_in_front: false,
            target_cast: TargetCast::Fan,
        }
    }

    /// Every return of a full sweep that lands on the person, cast ray by ray with no culling.
    fn brute_force_person_hits(lidar: &RotatingLidar, target: &PosedPerson) -> u32 {
        let empty = StaticSceneBuilder::default().build();
        let scene = CastScene::new(&empty, [target]);
        let mut n = 0;
        for c in 0..lidar.columns() {
            for laser in lidar.lasers() {
                // Each laser fires with the head turned further than at its column's start.
                let head = lidar.head_angle_at_column(c as i64) as f64
                    + lidar.head_turn_rad(laser.firing_offset_nanos);
                let (o, d) = lidar.beam(laser, wrap_angle(head as f32));
                let ray = Ray::new(o + Vec3::new(0.0, 0.0, 1.35), d, 100.0);
                n += u32::from(scene.cast_people(&ray, None).is_some());
            }
        }
        n
    }

    #[test]
    fn culling_keeps_every_ray_that_meets_the_person() {
        let lidar = hdl32e();
        let range = RangeMeasurement::new(lidar.profile(), false);
        let statics = floor();
        // In front, to the side, and right behind the sensor (where the revolution starts and ends).
        for (i, (x, y)) in [(3.0, 0.0), (0.5, 4.0), (-2.0, 0.05), (-6.0, -0.02)]
            .into_iter()
            .enumerate()
        {
            let person = person_at(1, Vec2::new(x, y), i as f32);
            let mut posed = PosedPerson::new(0, &person, SimTime::START);
            let sample = cast_person_sample(
                &lidar,
                &range,
                &mut posed,
                &mut [],
                &statics,
                &view(None),
                None,
            );
            // The floor cannot stand in front of a person on it: casting it anyway changes nothing.
            let floor_cast = cast_person_sample(
                &lidar,
                &range,
                &mut posed,
                &mut [],
                &statics,
                &SampleView {
                    statics_in_front: true,
                    ..view(None)
                },
                None,
            );
            assert_eq!(floor_cast, sample);
            let all = brute_force_person_hits(&lidar, &posed);
            assert!(all > 20, "the person at ({x}, {y}) gets {all} rays");
            assert_eq!(sample.unoccluded_rays, all, "person at ({x}, {y})");
            assert_eq!(sample.person_points, all);
            assert_eq!(sample.visible_fraction(), 1.0);
            // Far fewer rays than the revolution's 32 × 1808.
            assert!(
                sample.rays < 32 * lidar.columns() as u32 / 8,
                "{}",
                sample.rays
            );
            assert!(sample.points.iter().all(|p| p.instance == 1));
        }
    }

    #[test]
    fn points_lie_on_the_person_at_their_true_range_in_the_sensor_frame() {
        let lidar = hdl32e();
        let range = RangeMeasurement::new(lidar.profile(), false);
        let person = person_at(1, Vec2::new(4.0, 1.0), 0.3);
        let mut posed = PosedPerson::new(0, &person, SimTime::START);
        let sample = cast_person_sample(
            &lidar,
            &range,
            &mut posed,
            &mut [],
            &floor(),
            &view(None),
            None,
        );
        let bounds = posed.bounds();
        for p in &sample.points {
            // Sensor frame: the sensor is 1.35 m up, so world z = sensor z + 1.35.
            let world = p.position + Vec3::new(0.0, 0.0, 1.35);
            assert!(
                (bounds.min - Vec3::splat(0.01)).cmple(world).all()
                    && world.cmple(bounds.max + Vec3::splat(0.01)).all(),
                "{world} outside the person's box"
            );
            assert!((p.position.length() - p.range_m).abs() < 0.05);
            // Within the few milliseconds the head takes to cross a person 4 m away.
            assert!(p.time_s.abs() < 0.004, "{}", p.time_s);
        }
    }

    #[test]
    fn a_person_in_front_occludes_and_background_is_kept_within_the_margin() {
        let lidar = hdl32e();
        let range = RangeMeasurement::new(lidar.profile(), false);
        let statics = floor();
        let target = person_at(1, Vec2::new(6.0, 0.0), 0.0);
        let blocker = person_at(2, Vec2::new(3.0, 0.1), 0.0);
        let mut posed_target = PosedPerson::new(0, &target, SimTime::START);
        let alone = cast_person_sample(
            &lidar,
            &range,
            &mut posed_target,
            &mut [],
            &statics,
            &view(Some(0.5)),
            None,
        );
        let hidden = cast_person_sample(
            &lidar,
            &range,
            &mut posed_target,
            &mut [PosedPerson::new(1, &blocker, SimTime::START)],
            &statics,
            &view(Some(0.5)),
            None,
        );
        assert_eq!(alone.unoccluded_rays, hidden.unoccluded_rays);
        assert!(hidden.visible_rays < alone.visible_rays / 2);
        assert!(hidden.visible_fraction() < 0.5 && alone.visible_fraction() == 1.0);
        // The floor around the target's feet is kept, nothing beyond the margin.
        let keep = posed_target.bounds();
        let floor_points: Vec<_> = alone.points.iter().filter(|p| p.instance == 0).collect();
        assert!(!floor_points.is_empty());
        for p in floor_points {
            let w = p.position + Vec3::new(0.0, 0.0, 1.35);
            assert!(w.z.abs() < 0.01, "a background point off the floor: {w}");
            assert!(w.x >= keep.min.x - 0.51 && w.x <= keep.max.x + 0.51);
        }
        // The blocker stands 3 m from the target: none of its points is near enough to keep.
        assert!(hidden.points.iter().all(|p| p.instance != 2));
    }

    #[test]
    fn a_fan_and_the_refitted_tree_give_the_same_sample() {
        let lidar = hdl32e();
        let range = RangeMeasurement::new(lidar.profile(), false);
        let statics = floor();
        let blocker = person_at(2, Vec2::new(1.5, 0.2), 0.4);
        let mut fans = 0;
        // Near (where a fast sensor's spread of origins may leave it to the tree) and far, still and
        // moving fast relative to the person, alone and behind someone, with and without background.
        for (i, (x, y)) in [(0.6, 0.1), (1.2, -0.8), (3.0, 0.5), (9.0, -2.0)]
            .into_iter()
            .enumerate()
        {
            for speed in [0.0, 2.5] {
                let person = person_at(1, Vec2::new(x, y), i as f32);
                let velocity = Vec3::new(0.6, -0.8, 0.0) * speed;
                let with_blocker = x > 2.0;
                let cast = |target_cast, margin| {
                    let mut others = Vec::new();
                    if with_blocker {
                        let at = SimTime::START;
                        others.push(PosedPerson::skinned_reusing(
                            1,
                            &blocker,
                            at,
                            blocker.state_at(at),
                            None,
                        ));
                    }
                    let mut posed = PosedPerson::skinned_reusing(
                        0,
                        &person,
                        SimTime::START,
                        person.state_at(SimTime::START),
                        None,
                    );
                    let sample = cast_person_sample(
                        &lidar,
                        &range,
                        &mut posed,
                        &mut others,
                        &statics,
                        &SampleView {
                            relative_velocity_mps: velocity,
                            target_cast,
                            ..view(margin)
                        },
                        None,
                    );
                    (sample, posed.is_fitted())
                };
                for margin in [None, Some(0.5)] {
                    let (fan, refitted) = cast(TargetCast::Fan, margin);
                    let (tree, _) = cast(TargetCast::Tree, margin);
                    assert!(fan.unoccluded_rays > 20, "person at ({x}, {y})");
                    assert_eq!(fan, tree, "person at ({x}, {y}), {speed} m/s");
                    fans += u32::from(!refitted);
                    // Beyond arm's reach it is always a fan.
                    assert!(x < 2.0 || !refitted, "person at ({x}, {y}), {speed} m/s");
                }
            }
        }
        // Near ones too, while the sensor's spread of origins is small for the distance.
        assert!(fans > 8, "{fans} of 16 samples cast as fans");
    }

    #[test]
    fn noise_draws_follow_the_ray_order_of_one_stream() {
        let profile = RotatingLidarProfile::built_in("velodyne_hdl32e").unwrap();
        let lidar = hdl32e();
        let range = RangeMeasurement::new(&profile, true);
        let person = person_at(1, Vec2::new(2.0, -1.0), 1.0);
        let run = |sample: u64| {
            let mut posed = PosedPerson::new(0, &person, SimTime::START);
            let mut rng = stream(3, StreamKey::DatasetNoise { sample });
            cast_person_sample(
                &lidar,
                &range,
                &mut posed,
                &mut [],
                &floor(),
                &view(None),
                Some(&mut rng),
            )
        };
        assert_eq!(run(5), run(5));
        assert_ne!(run(5).points, run(6).points);
    }
}
