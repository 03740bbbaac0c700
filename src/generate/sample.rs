//! Making one training sample: pose the drawn person (and anyone in front of them), cast the LiDAR rays
//! that can reach them, label what was measured.

use std::time::Instant;

use glam::{Affine3A, Vec3};

use bodyscan_estimators::{DepthImage, DepthImageSpec};
use bodyscan_export::SampleLabel;
use bodyscan_human::{walking_pose, Pose, PostureKind};
use bodyscan_sensors::{cast_person_sample, PersonSample, SampleView, SweepPoint, TargetCast};
use bodyscan_sim::geometry::{yaw_translation, TriangleMesh};
use bodyscan_sim::rng::{stream, StreamKey};
use bodyscan_sim::time::SimTime;
use bodyscan_sim::world::{
    Person, PersonId, PersonState, PosedPerson, Posture, StaticScene, StaticSceneBuilder,
};

use super::draw::{draw_placement, draw_sample, Occluder, Placement, SampleDraw};
use super::pool::{BodyPool, Identity};
use super::spec::{DatasetPlan, SamplePosture};

/// Most placements drawn for one sample before its person's points are taken as they come.
pub const MAX_PLACEMENTS: u32 = 8;

/// Side of the square floor under every sample, m: wider than any distance a spec allows plus the margin.
const FLOOR_SIZE_M: f32 = 440.0;

/// A wall's width across the line of sight, height and thickness, m.
const WALL_SIZE_M: Vec3 = Vec3::new(0.1, 12.0, 3.0);

/// One finished sample.
pub struct Sample {
    /// Its ground truth.
    pub label: SampleLabel,
    /// Its returns, sensor frame.
    pub points: Vec<SweepPoint>,
    /// Seed 001's depth image of the person, when the spec asks for it.
    pub depth_image: Option<DepthImage>,
}

/// Buffers a worker thread reuses from sample to sample (posed bodies are a megabyte each), and the time
/// it spent in each phase.
#[derive(Default)]
pub struct Scratch {
    target: Option<PosedPerson>,
    others: Vec<PosedPerson>,
    /// Seconds spent so far.
    pub timings: PhaseTimings,
}

/// Wall time of a worker's samples by phase, seconds.
#[derive(Clone, Copy, Debug, Default)]
pub struct PhaseTimings {
    /// Drawing and skinning the person and the people in front.
    pub pose_s: f64,
    /// Casting the rays.
    pub cast_s: f64,
    /// Labels and the depth image.
    pub label_s: f64,
    /// People posed (each sample's person and those in front of them).
    pub people: u64,
    /// Of those, the people whose BVH was refitted: too near the sensor for a fan, or cast as trees.
    pub refitted: u64,
}

/// Everything a sample needs, shared by all samples of a run.
pub struct Generator<'a> {
    plan: &'a DatasetPlan,
    seed: u64,
    identities: &'a [Identity],
    pool: &'a BodyPool,
    floor: StaticScene,
    depth: Option<DepthImageSpec>,
    target_cast: TargetCast,
}

impl<'a> Generator<'a> {
    /// A generator of `plan`'s samples under `seed`, drawing people from `pool`.
    pub fn new(
        plan: &'a DatasetPlan,
        seed: u64,
        identities: &'a [Identity],
        pool: &'a BodyPool,
    ) -> Generator<'a> {
        Generator {
            plan,
            seed,
            identities,
            pool,
            floor: statics(plan, None),
            depth: plan.spec.outputs.depth_image.then(DepthImageSpec::default),
            target_cast: TargetCast::default(),
        }
    }

    /// This generator casting each sample's person by `cast` (the same samples, at another cost: for
    /// the benchmark).
    pub fn with_target_cast(self, cast: TargetCast) -> Generator<'a> {
        Generator {
            target_cast: cast,
            ..self
        }
    }

    /// Sample `index`: the same for the same spec, seed and index, whatever thread makes it.
    pub fn sample(&self, index: u64, scratch: &mut Scratch) -> Sample {
        let mut rng = stream(self.seed, StreamKey::DatasetSample { sample: index });
        let draw = draw_sample(self.plan, self.identities, &mut rng);
        let person = &self.pool.people[draw.identity as usize];
        let pose = match draw.posture {
            SamplePosture::Walking => walking_pose(
                draw.gait_phase.unwrap_or(0.0),
                draw.speed_mps,
                person.body.phenotype.stature_m,
            ),
            SamplePosture::Held(kind) => self.pool.held_pose(draw.identity, kind),
        };
        let mut attempt = 0;
        loop {
            attempt += 1;
            let placement = draw_placement(
                self.plan,
                self.identities,
                self.pool,
                draw.identity,
                &mut rng,
            );
            let measured = self.measure(index, &draw, &pose, &placement, scratch);
            if measured.person_points >= self.plan.spec.placement.min_points
                || attempt == MAX_PLACEMENTS
            {
                return self.finish(index, &draw, &placement, measured, scratch);
            }
        }
    }

    /// Poses everyone of `placement` and casts the sample's rays.
    fn measure(
        &self,
        index: u64,
        draw: &SampleDraw,
        pose: &Pose,
        placement: &Placement,
        scratch: &mut Scratch,
    ) -> PersonSample {
        let person = &self.pool.people[draw.identity as usize];
        let yaw = placement.yaw_rad();
        let state = PersonState {
            position: placement.position(),
            yaw_rad: yaw,
            speed_mps: draw.speed_mps,
            posture: match draw.posture {
                SamplePosture::Walking => Posture::Walking,
                SamplePosture::Held(kind) => Posture::Held(kind, 0.0),
            },
            pose: *pose,
        };
        let clock = Instant::now();
        // Skinned only, as are the people in front: the sample casts them as fans, which need no refitted
        // tree.
        let mut target =
            PosedPerson::skinned_reusing(0, person, SimTime::START, state, scratch.target.take());
        target.id = PersonId::nth(0);

        let mut spare = std::mem::take(&mut scratch.others);
        let mut others = Vec::new();
        for occluder in &placement.occluders {
            if let Occluder::Person {
                identity,
                position,
                yaw_rad,
                walking,
            } = occluder
            {
                let other: &Person = &self.pool.people[*identity as usize];
                let stature = other.body.phenotype.stature_m;
                let (posture, pose, speed) = match walking {
                    Some((phase, speed)) => (
                        Posture::Walking,
                        walking_pose(*phase, *speed, stature),
                        *speed,
                    ),
                    None => (
                        Posture::Standing,
                        self.pool.held_pose(*identity, PostureKind::Standing),
                        0.0,
                    ),
                };
                let state = PersonState {
                    position: position.extend(0.0),
                    yaw_rad: *yaw_rad,
                    speed_mps: speed,
                    posture,
                    pose,
                };
                let mut posed = PosedPerson::skinned_reusing(
                    others.len() + 1,
                    other,
                    SimTime::START,
                    state,
                    spare.pop(),
                );
                posed.id = PersonId::nth(others.len() + 1);
                others.push(posed);
            }
        }

        let own_statics;
        let floor_only = placement.wall.is_none()
            && !placement
                .occluders
                .iter()
                .any(|o| matches!(o, Occluder::Box { .. }));
        let statics = if floor_only {
            &self.floor
        } else {
            own_statics = statics(self.plan, Some(placement));
            &own_statics
        };
        let lidar = &self.plan.lidars[placement.lidar];
        // The person walks along their heading; the rays move by the sensor's motion relative to them.
        let walking_velocity = Vec3::new(yaw.cos(), yaw.sin(), 0.0) * draw.speed_mps;
        let view = SampleView {
            world_from_sensor: Affine3A::from_translation(Vec3::Z * placement.mount_height_m),
            relative_velocity_mps: placement.platform_velocity.extend(0.0) - walking_velocity,
            background_margin_m: (self.plan.spec.background.margin_m > 0.0)
                .then_some(self.plan.spec.background.margin_m),
            // A wall stands behind the person, but a box may stand in front.
            statics_in_front: !floor_only,
            target_cast: self.target_cast,
        };
        let mut noise = lidar
            .range
            .noisy()
            .then(|| stream(self.seed, StreamKey::DatasetNoise { sample: index }));
        let posed = Instant::now();
        scratch.timings.pose_s += (posed - clock).as_secs_f64();
        let measured = cast_person_sample(
            &lidar.lidar,
            &lidar.range,
            &mut target,
            &mut others,
            statics,
            &view,
            noise.as_mut(),
        );
        scratch.timings.cast_s += posed.elapsed().as_secs_f64();
        scratch.timings.people += 1 + others.len() as u64;
        scratch.timings.refitted += std::iter::once(&target)
            .chain(&others)
            .filter(|p| p.is_fitted())
            .count() as u64;
        spare.extend(others);
        scratch.others = spare;
        scratch.target = Some(target);
        measured
    }

    /// The label, depth image and points of a measured sample.
    fn finish(
        &self,
        index: u64,
        draw: &SampleDraw,
        placement: &Placement,
        measured: PersonSample,
        scratch: &mut Scratch,
    ) -> Sample {
        let clock = Instant::now();
        let id = &self.identities[draw.identity as usize];
        let person = &self.pool.people[draw.identity as usize];
        let h = placement.mount_height_m;
        let to_sensor = |p: Vec3| {
            let s = p - Vec3::Z * h;
            [s.x, s.y, s.z]
        };
        let target = scratch
            .target
            .as_ref()
            .expect("measure leaves the posed target in the scratch");
        let state = &target.state;
        let skeleton = person.skeleton(state);
        let world_from_body = state.world_from_body();
        let keypoints = person
            .face
            .coco17(&skeleton)
            .map(|k| to_sensor(world_from_body.transform_point3(k)));
        let position = to_sensor(state.position);
        let lidar = &self.plan.lidars[placement.lidar];
        let label = SampleLabel {
            sample: index,
            split: id.split.name().to_string(),
            identity: id.index,
            sex: id.phenotype.sex.name().to_string(),
            age_years: id.phenotype.age_years,
            stature_m: id.phenotype.stature_m,
            mass_kg: id.phenotype.mass_kg,
            body_source: self.plan.spec.bodies.source.name().to_string(),
            population: self.plan.population.name().to_string(),
            body_angle_rad: placement.body_angle_rad,
            yaw_rad: placement.yaw_rad(),
            position_m: position,
            distance_m: Vec3::from(position).length(),
            ground_distance_m: placement.ground_distance_m,
            bearing_rad: placement.bearing_rad,
            posture: draw.posture.name().to_string(),
            gait_phase: draw.gait_phase,
            speed_mps: draw.speed_mps,
            joints: target.joints.iter().map(|&j| to_sensor(j)).collect(),
            keypoints_coco17: keypoints.to_vec(),
            num_points: measured.person_points,
            num_background_points: measured.other_points,
            visible_fraction: measured.visible_fraction(),
            occluders: placement.occluders.len() as u32,
            wall: placement.wall.is_some(),
            sensor_profile: lidar.name.clone(),
            mount_height_m: h,
            platform_speed_mps: placement.platform_velocity.length(),
            noise: lidar.range.noisy(),
            rays: measured.rays,
        };
        let depth_image = self.depth.map(|spec| {
            let person_points: Vec<Vec3> = measured
                .points
                .iter()
                .filter(|p| p.instance == 1)
                .map(|p| p.position)
                .collect();
            spec.render(&person_points)
        });
        scratch.timings.label_s += clock.elapsed().as_secs_f64();
        Sample {
            label,
            points: measured.points,
            depth_image,
        }
    }
}

/// The static world of `placement`: the floor, the wall behind the person, the boxes in front; the
/// floor alone without one.
fn statics(plan: &DatasetPlan, placement: Option<&Placement>) -> StaticScene {
    let mut b = StaticSceneBuilder::default();
    b.add(
        &TriangleMesh::floor_rectangle(FLOOR_SIZE_M, FLOOR_SIZE_M),
        &Affine3A::IDENTITY,
        plan.spec.background.floor_reflectance,
    );
    let Some(placement) = placement else {
        return b.build();
    };
    if let Some(wall) = placement.wall {
        let along = placement.ground_distance_m + wall.gap_m + 0.5 * WALL_SIZE_M.x;
        let (s, c) = placement.bearing_rad.sin_cos();
        let centre = Vec3::new(c * along, s * along, 0.5 * WALL_SIZE_M.z);
        b.add(
            &TriangleMesh::cuboid(0.5 * WALL_SIZE_M),
            &yaw_translation(placement.bearing_rad, centre),
            wall.reflectance,
        );
    }
    for occluder in &placement.occluders {
        if let Occluder::Box {
            position,
            yaw_rad,
            size,
            reflectance,
        } = occluder
        {
            b.add(
                &TriangleMesh::cuboid(0.5 * *size),
                &yaw_translation(*yaw_rad, position.extend(0.5 * size.z)),
                *reflectance,
            );
        }
    }
    b.build()
}
