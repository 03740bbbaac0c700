//! The world a sensor looks at: static geometry built once, people posed at the instant a ray needs them,
//! and the closest-hit query that ties them together.

use std::fmt;
use std::num::NonZeroU32;
use std::ops::Range;
use std::sync::Arc;

use glam::{Affine3A, Vec2, Vec3, Vec3A};

use crate::bvh::{BuildQuality, MeshBvh, PosedBvh, RefitBvh};
use crate::crowd::Trajectory;
use crate::fan::FanCaster;
use crate::geometry::{yaw_translation, Aabb, Ray, TriangleMesh};
use crate::motion::PlanarPath;
use crate::time::SimTime;
use bodyscan_human::{
    gait_stride_m, standing_pose, walking_pose, BodyModel, BodyPart, FaceLandmarks, Joint, Looks,
    Pose, PosedSkeleton, PostureKind, PostureSchedule,
};

/// Everything that does not move: floor, walls, props. One BVH, built once.
pub struct StaticScene {
    mesh: TriangleMesh,
    /// Diffuse reflectance in [0, 1] of each triangle.
    triangle_reflectance: Vec<f32>,
    bvh: MeshBvh,
}

/// Collects static geometry before the BVH is built.
#[derive(Default)]
pub struct StaticSceneBuilder {
    mesh: TriangleMesh,
    triangle_reflectance: Vec<f32>,
}

impl StaticSceneBuilder {
    /// Adds `mesh` placed by `world_from_mesh`, with diffuse `reflectance` in [0, 1].
    pub fn add(&mut self, mesh: &TriangleMesh, world_from_mesh: &Affine3A, reflectance: f32) {
        self.mesh.append(mesh, world_from_mesh);
        self.triangle_reflectance
            .extend(std::iter::repeat_n(reflectance, mesh.triangle_count()));
    }

    /// Builds the BVH.
    pub fn build(self) -> StaticScene {
        let bvh = MeshBvh::build(
            &self.mesh.positions,
            &self.mesh.triangles,
            BuildQuality::High,
        );
        StaticScene {
            mesh: self.mesh,
            triangle_reflectance: self.triangle_reflectance,
            bvh,
        }
    }
}

impl StaticScene {
    /// All static triangles, world frame.
    pub fn mesh(&self) -> &TriangleMesh {
        &self.mesh
    }
}

/// How a person moves.
#[derive(Clone, Debug, PartialEq)]
pub enum Motion {
    /// Standing still at a floor point, facing `yaw_rad` (counter-clockwise from world +x).
    Standing { position: Vec2, yaw_rad: f32 },
    /// Walking along a path, facing the direction of travel; stands at the end of an open path.
    Walking(PlanarPath),
    /// Moving as a crowd simulation recorded it ([`crate::crowd`]): walking while the recorded speed is
    /// at least [`crate::crowd::STANDING_SPEED_MPS`], standing otherwise. Shared: trajectories are
    /// large and people are cloned.
    Simulated(Arc<Trajectory>),
    /// At a floor point, starting out facing `yaw_rad`, going through a timed sequence of postures
    /// (sitting, squatting, exercises…) and turns.
    Performing {
        /// A walk to the place first (an open path; the postures start where it ends), or `None` to be
        /// there from the start.
        entry: Option<PlanarPath>,
        /// Floor point, world frame, metres (ignored with an `entry`: its end is the place).
        position: Vec2,
        /// Facing, radians counter-clockwise from world +x.
        yaw_rad: f32,
        /// What to do when (times in seconds from the scenario start).
        schedule: PostureSchedule,
    },
}

impl Motion {
    /// Where on the floor the person is at `t_s` seconds, world frame, metres (the body origin; without
    /// the body: for what follows a person, such as a platform's drive).
    pub fn floor_position(&self, t_s: f64) -> Vec2 {
        match self {
            Motion::Standing { position, .. }
            | Motion::Performing {
                entry: None,
                position,
                ..
            } => *position,
            Motion::Walking(path)
            | Motion::Performing {
                entry: Some(path), ..
            } => path.state_at(t_s).position,
            Motion::Simulated(trajectory) => trajectory.state_at(t_s).position,
        }
    }
}

/// What a person does at an instant (labels use these names).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Posture {
    /// Upright, not moving.
    Standing,
    /// Walking gait.
    Walking,
    /// A posture of a schedule, with the time since its movement began, seconds (f64, as the schedule's
    /// own times).
    Held(PostureKind, f64),
}

impl Posture {
    /// Label name.
    pub fn name(self) -> &'static str {
        match self {
            Posture::Standing => "standing",
            Posture::Walking => "walking",
            Posture::Held(kind, _) => kind.name(),
        }
    }
}

/// A person's id: ≥ 1, the `instance` value of their points and pixels (0 is the background) and the
/// `id` / `person_id` of their labels. Not an index: [`World::index_of`] finds the person with an id.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct PersonId(NonZeroU32);

impl PersonId {
    /// The id `id`, or `None` for 0 (the background).
    #[inline]
    pub const fn new(id: u32) -> Option<PersonId> {
        match NonZeroU32::new(id) {
            Some(id) => Some(PersonId(id)),
            None => None,
        }
    }

    /// The person whose points carry `instance`, or `None` for the background (0).
    #[inline]
    pub const fn of_instance(instance: u32) -> Option<PersonId> {
        PersonId::new(instance)
    }

    /// The id of the person numbered `k` (from 0) in a scenario's order: `k + 1` (saturating at `u32::MAX`).
    #[inline]
    pub const fn nth(k: usize) -> PersonId {
        let k = if k >= u32::MAX as usize {
            u32::MAX - 1
        } else {
            k as u32
        };
        PersonId(NonZeroU32::MIN.saturating_add(k))
    }

    /// The id as written in points, pixels and labels (≥ 1).
    #[inline]
    pub const fn get(self) -> u32 {
        self.0.get()
    }
}

impl fmt::Display for PersonId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
}

/// A person in the scenario: a body, how it moves, how it reflects.
pub struct Person {
    /// Instance id in every label and point.
    pub id: PersonId,
    /// The body, shared between the posed copies made of it.
    pub body: Arc<BodyModel>,
    /// How the person moves.
    pub motion: Motion,
    /// Diffuse reflectance of exposed skin (head, neck, hands), [0, 1].
    pub skin_reflectance: f32,
    /// Diffuse reflectance of clothing (everything else), [0, 1].
    pub clothing_reflectance: f32,
    /// The body's BVH tree, built once on the rest shape and refitted to every pose.
    bvh: Arc<RefitBvh>,
    /// Reflectance of each body triangle (from its part), shared by every pose.
    triangle_reflectance: Arc<[f32]>,
    /// Where the face keypoints sit on this body's head.
    pub face: FaceLandmarks,
    /// What the person wears and carries (its reflectances; the geometry is in `body`).
    pub looks: Looks,
}

/// A person's state at one instant.
#[derive(Clone, Debug, PartialEq)]
pub struct PersonState {
    /// Body-frame origin (floor point between the feet) in the world, metres.
    pub position: Vec3,
    /// Heading of the body's +x axis, radians counter-clockwise from world +x.
    pub yaw_rad: f32,
    /// Walking speed, m/s.
    pub speed_mps: f32,
    /// What the person is doing.
    pub posture: Posture,
    /// Joint rotations.
    pub pose: Pose,
}

impl PersonState {
    /// `world_from_body` at this instant.
    pub fn world_from_body(&self) -> Affine3A {
        yaw_translation(self.yaw_rad, self.position)
    }
}

impl Person {
    /// A person with id `id` wearing `body`, moving by `motion`; reflectances in [0, 1]. Builds the
    /// body's BVH tree (about 10 ms for the 12 k-triangle procedural body, 20 ms for a 27 k-triangle
    /// MakeHuman one).
    pub fn new(
        id: PersonId,
        body: Arc<BodyModel>,
        motion: Motion,
        skin_reflectance: f32,
        clothing_reflectance: f32,
    ) -> Person {
        let bvh = Arc::new(RefitBvh::build(&body.positions, &body.triangles));
        Person::with_tree(
            id,
            body,
            motion,
            skin_reflectance,
            clothing_reflectance,
            bvh,
        )
    }

    /// [`Person::new`] with a BVH tree built already, on another body of the same mesh topology (the same
    /// triangle list): a refit makes it fit this body as it fits every pose, and a pool of many bodies
    /// from one source builds the tree once instead of once a body. `bvh` must have been built over
    /// `body.triangles`' list (checked by triangle count).
    pub fn with_tree(
        id: PersonId,
        body: Arc<BodyModel>,
        motion: Motion,
        skin_reflectance: f32,
        clothing_reflectance: f32,
        bvh: Arc<RefitBvh>,
    ) -> Person {
        assert!(
            bvh.triangle_count() == body.triangle_count(),
            "a shared BVH tree must be built over the body's own triangles"
        );
        let face = FaceLandmarks::of(&body);
        let mut person = Person {
            id,
            body,
            motion,
            skin_reflectance,
            clothing_reflectance,
            bvh,
            triangle_reflectance: Arc::from(Vec::new()),
            face,
            looks: Looks::default(),
        };
        person.update_reflectance();
        person
    }

    /// The body's BVH tree (built on the rest shape), to share with bodies of the same topology
    /// ([`Person::with_tree`]).
    pub fn tree(&self) -> &Arc<RefitBvh> {
        &self.bvh
    }

    /// The same person wearing `looks` (a body already dressed with [`Looks::dress`]): sets the worn
    /// parts' reflectances.
    pub fn with_looks(mut self, looks: Looks) -> Person {
        self.looks = looks;
        self.update_reflectance();
        self
    }

    fn update_reflectance(&mut self) {
        self.triangle_reflectance = self
            .body
            .triangle_parts
            .iter()
            .map(|&p| self.reflectance(p))
            .collect();
    }

    /// State at `t`.
    pub fn state_at(&self, t: SimTime) -> PersonState {
        match &self.motion {
            Motion::Standing { position, yaw_rad } => PersonState {
                position: position.extend(0.0),
                yaw_rad: *yaw_rad,
                speed_mps: 0.0,
                posture: Posture::Standing,
                pose: standing_pose(),
            },
            Motion::Walking(path) => self.walking_state(path.state_at(t.as_secs_f64())),
            Motion::Simulated(trajectory) => {
                self.walking_state(trajectory.state_at(t.as_secs_f64()))
            }
            Motion::Performing {
                entry,
                position,
                yaw_rad,
                schedule,
            } => {
                let (position, yaw_rad) = match entry {
                    Some(path) => {
                        let walked = path.state_at(t.as_secs_f64());
                        if walked.speed_mps > 0.0 {
                            return self.walking_state(walked);
                        }
                        (walked.position, walked.yaw_rad)
                    }
                    None => (*position, *yaw_rad),
                };
                let s = schedule.at(&self.body, t.as_secs_f64(), yaw_rad);
                PersonState {
                    position: position.extend(0.0),
                    yaw_rad: s.yaw_rad,
                    speed_mps: 0.0,
                    posture: Posture::Held(s.kind, s.into_s),
                    pose: s.pose,
                }
            }
        }
    }

    /// The state of walking along a path, at the path's state `s` (standing where its speed is 0).
    fn walking_state(&self, s: crate::motion::PlanarState) -> PersonState {
        let stature = self.body.phenotype.stature_m;
        let (posture, pose) = if s.speed_mps > 0.0 {
            let stride = gait_stride_m(s.speed_mps, stature);
            let phase = (s.distance_m / stride).fract();
            (Posture::Walking, walking_pose(phase, s.speed_mps, stature))
        } else {
            (Posture::Standing, standing_pose())
        };
        PersonState {
            position: s.position.extend(0.0),
            yaw_rad: s.yaw_rad,
            speed_mps: s.speed_mps,
            posture,
            pose,
        }
    }

    /// Radius of a sphere centred half a stature above the body origin that holds the body in every pose
    /// bodyscan produces (walking strides, reaching up, lying down), metres. Used to decide cheaply which
    /// people a group of rays can reach; too small would lose hits, so it is generous.
    pub fn reach_radius_m(&self) -> f32 {
        // Arms straight up reach 1.3 statures, 0.8 from the centre; lying spreads ±0.55.
        0.9 * self.body.phenotype.stature_m + 0.05
    }

    /// Centre of the reach sphere at a state, world frame.
    pub fn reach_center(&self, state: &PersonState) -> Vec3 {
        state.position + Vec3::Z * (0.5 * self.body.phenotype.stature_m)
    }

    /// The frame riding on the segment that `joint` turns (origin at the joint centre; axes those of the
    /// body frame at rest: x forward, y left, z up), world frame, at `t`.
    pub fn segment_frame(&self, joint: Joint, t: SimTime) -> Affine3A {
        let state = self.state_at(t);
        let skeleton = self.skeleton(&state);
        state.world_from_body()
            * skeleton.skinning[joint.index()]
            * Affine3A::from_translation(self.body.rest_joints[joint.index()])
    }

    /// The posed skeleton at a state, body frame.
    pub fn skeleton(&self, state: &PersonState) -> PosedSkeleton {
        self.body.pose_skeleton(&state.pose)
    }

    /// Reflectance of a body part of this person.
    pub fn reflectance(&self, part: BodyPart) -> f32 {
        if let Some(r) = self.looks.reflectance(part) {
            return r;
        }
        match part {
            BodyPart::Head | BodyPart::Neck | BodyPart::LeftHand | BodyPart::RightHand => {
                self.skin_reflectance
            }
            _ => self.clothing_reflectance,
        }
    }
}

/// A person's skin posed at one instant, world frame, with its own BVH.
pub struct PosedPerson {
    /// Index into the world's people.
    pub person: usize,
    /// Instance id.
    pub id: PersonId,
    /// The instant the pose is for.
    pub t: SimTime,
    /// The state it was posed from.
    pub state: PersonState,
    /// Joint centres, world frame, metres.
    pub joints: [Vec3; Joint::COUNT],
    /// The skin's tree, holding its vertices (world frame, metres; see [`PosedPerson::positions`]).
    bvh: PosedBvh,
    /// Reflectance per triangle.
    triangle_reflectance: Arc<[f32]>,
    body: Arc<BodyModel>,
}

impl PosedPerson {
    /// Poses `person` (index `index` in the world) at `t` and builds its BVH.
    pub fn new(index: usize, person: &Person, t: SimTime) -> PosedPerson {
        PosedPerson::from_state(index, person, t, person.state_at(t))
    }

    /// Poses `person` in `state` (its state at `t`) and builds its BVH.
    pub fn from_state(
        index: usize,
        person: &Person,
        t: SimTime,
        state: PersonState,
    ) -> PosedPerson {
        PosedPerson::from_state_reusing(index, person, t, state, None)
    }

    /// [`PosedPerson::from_state`] into the buffers of `spare`, an earlier pose no longer needed.
    pub fn from_state_reusing(
        index: usize,
        person: &Person,
        t: SimTime,
        state: PersonState,
        spare: Option<PosedPerson>,
    ) -> PosedPerson {
        let posed = PosedPerson::skinned_reusing(index, person, t, state, spare);
        posed.refit();
        posed
    }

    /// [`PosedPerson::from_state_reusing`] without refitting the BVH: the posed skin, for
    /// [`PosedPerson::cast_fan`]. [`PosedPerson::refit`] readies it for every other cast.
    pub fn skinned_reusing(
        index: usize,
        person: &Person,
        t: SimTime,
        state: PersonState,
        spare: Option<PosedPerson>,
    ) -> PosedPerson {
        let body = &person.body;
        let skeleton = body.pose_skeleton(&state.pose);
        let world_from_body = state.world_from_body();
        // The skin is written straight into the tree's own vertex buffer: one copy of the posed body.
        let bvh = person.bvh.shape_with(spare.map(|s| s.bvh), |vertices| {
            body.skin_into_aligned(&skeleton, &world_from_body, vertices)
        });
        let joints = skeleton.joints.map(|j| world_from_body.transform_point3(j));
        PosedPerson {
            person: index,
            id: person.id,
            t,
            state,
            joints,
            bvh,
            triangle_reflectance: Arc::clone(&person.triangle_reflectance),
            body: Arc::clone(body),
        }
    }

    /// Refits the BVH to the posed skin now, if [`PosedPerson::skinned_reusing`] left it unfitted and no
    /// cast has refitted it since (every cast but [`PosedPerson::cast_fan`] refits it first).
    pub fn refit(&self) {
        self.bvh.refit();
    }

    /// Whether the BVH is fitted to the posed skin yet (every cast but [`PosedPerson::cast_fan`] fits it first).
    pub fn is_fitted(&self) -> bool {
        self.bvh.is_fitted()
    }

    /// [`CastScene::cast_people_each`] of `rays` on this person alone (`hits` all `None` on entry), by
    /// projecting the skin's triangles onto the rays ([`FanCaster`]): no BVH walked, none refitted. The
    /// hits are the same but at ties, two triangles within a few units in the last place (see
    /// [`crate::fan`]).
    /// Returns `false`, having found nothing, when the skin comes within a few centimetres of the rays'
    /// origins (a sensor at or inside the person) or a sensor moving fast passes close by (see
    /// [`crate::fan`]); cast with a refitted BVH then.
    pub fn cast_fan(&self, fan: &mut FanCaster, rays: &[Ray], hits: &mut [Option<Hit>]) -> bool {
        assert_eq!(rays.len(), hits.len(), "one hit per ray");
        let bounds = self.bounds();
        // The rays a scene's box test would let through to the person.
        let entering = rays
            .iter()
            .enumerate()
            .filter(|(_, ray)| bounds.ray_entry(ray, ray.direction.recip()).is_some())
            .map(|(i, _)| i);
        self.bvh.cast_fan(fan, rays, entering, |i, h| {
            hits[i] = Some(self.hit(&rays[i], &h))
        })
    }

    /// A hit of `ray` on this person's skin as the scene reports it.
    fn hit(&self, ray: &Ray, h: &crate::bvh::MeshHit) -> Hit {
        let tri = h.triangle as usize;
        finish_hit(
            ray,
            h.t,
            h.normal,
            self.id.get(),
            self.body.triangle_parts[tri].id(),
            self.triangle_reflectance[tri],
        )
    }

    /// Bounding box of the posed skin, world frame.
    pub fn bounds(&self) -> Aabb {
        self.bvh.bounds()
    }

    /// Skinned vertex positions, world frame, metres, in the body's vertex order.
    pub fn positions(&self) -> &[Vec3A] {
        self.bvh.vertices()
    }

    /// The posed skin's triangles (indices into `positions`).
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.body.triangles
    }
}

/// What a ray hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance from the ray origin, metres.
    pub t: f32,
    /// 0 = background (static world), else the person's id.
    pub instance: u32,
    /// Body part id (`BodyPart::id`), 0 for the background.
    pub part: u16,
    /// Diffuse reflectance of the surface, [0, 1].
    pub reflectance: f32,
    /// Unit surface normal facing the ray's origin, world frame.
    pub normal: Vec3,
    /// Cosine of the angle between the ray and the surface normal, (0, 1].
    pub cos_incidence: f32,
}

/// One query scene: the static world plus the people posed for a group of rays.
///
/// The people are a short list (those a group of rays can reach), tested by bounding box before their
/// BVH: a flat top level is the fastest one for the handful of people a sensor sees at once.
pub struct CastScene<'a> {
    statics: &'a StaticScene,
    people: Vec<(&'a PosedPerson, Aabb)>,
}

impl<'a> CastScene<'a> {
    /// A scene of the static world and `people`, in the order given (ties in distance go to the earlier one).
    pub fn new(
        statics: &'a StaticScene,
        people: impl IntoIterator<Item = &'a PosedPerson>,
    ) -> Self {
        CastScene {
            statics,
            people: people.into_iter().map(|p| (p, p.bounds())).collect(),
        }
    }

    /// Whether any person is in this scene.
    pub fn has_people(&self) -> bool {
        !self.people.is_empty()
    }

    /// The closest hit along `ray` within `(0, ray.t_max]`.
    #[inline]
    pub fn cast(&self, ray: &Ray) -> Option<Hit> {
        self.cast_people(ray, self.cast_background(ray))
    }

    /// The closest hit along `ray` on the static world alone.
    #[inline]
    pub fn cast_background(&self, ray: &Ray) -> Option<Hit> {
        self.statics.bvh.cast(ray).map(|h| {
            finish_hit(
                ray,
                h.t,
                h.normal,
                0,
                0,
                self.statics.triangle_reflectance[h.triangle as usize],
            )
        })
    }

    /// The closest hit along `ray` given `background`, the ray's hit on the static world (from
    /// [`CastScene::cast_background`], possibly kept from an earlier sweep of a static sensor: the result is
    /// the same as [`CastScene::cast`]).
    #[inline]
    pub fn cast_people(&self, ray: &Ray, background: Option<Hit>) -> Option<Hit> {
        let mut best = background;
        if self.people.is_empty() {
            return best;
        }
        let mut limit = *ray;
        if let Some(b) = &best {
            limit.t_max = b.t;
        }
        let inv_direction = ray.direction.recip();
        for (person, bounds) in &self.people {
            if bounds.ray_entry(&limit, inv_direction).is_none() {
                continue;
            }
            // The BVH only reports hits closer than `limit.t_max`, so any hit is the new closest.
            if let Some(h) = person.bvh.cast(&limit) {
                limit.t_max = h.t;
                best = Some(person.hit(ray, &h));
            }
        }
        best
    }
}

impl CastScene<'_> {
    /// [`CastScene::cast_background`] of every ray of `rays` into `hits` (same length), bit for bit, in
    /// packets of rays: rays next to each other should be close in direction (a LiDAR column in elevation
    /// order).
    pub fn cast_background_each(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        assert_eq!(rays.len(), hits.len(), "one hit per ray");
        hits.fill(None);
        self.statics.bvh.cast_each(rays, |i, h| {
            hits[i] = Some(finish_hit(
                &rays[i],
                h.t,
                h.normal,
                0,
                0,
                self.statics.triangle_reflectance[h.triangle as usize],
            ));
        });
    }

    /// [`CastScene::cast_people`] of every ray of `rays`, bit for bit, in packets as
    /// [`CastScene::cast_background_each`]: `hits[i]` holds ray `i`'s background hit on entry and its
    /// closest hit on return.
    pub fn cast_people_each(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        self.cast_people_each_within(rays, hits, |_| 0..rays.len());
    }

    /// [`CastScene::cast_people_each`] for callers that know which rays can reach a box: only
    /// `rays[reach(bounds)]` are tested against the person whose world-frame box is `bounds`. The range
    /// must hold every ray that can meet the box (it may hold more); the hits are then the same, bit for
    /// bit.
    pub fn cast_people_each_within(
        &self,
        rays: &[Ray],
        hits: &mut [Option<Hit>],
        reach: impl Fn(&Aabb) -> std::ops::Range<usize>,
    ) {
        assert_eq!(rays.len(), hits.len(), "one hit per ray");
        if self.people.is_empty() {
            return;
        }
        // Each ray meets the people in the scene's order, as in `cast_people`: a person's packets take
        // each ray limited to its closest hit so far.
        // A thread that waits inside a cast may be lent other work that casts too: it then takes fresh
        // buffers rather than the ones in use.
        PEOPLE_SCRATCH.with(|cell| match cell.try_borrow_mut() {
            Ok(mut scratch) => self.cast_people_into(rays, hits, reach, &mut scratch),
            Err(_) => self.cast_people_into(rays, hits, reach, &mut PeopleScratch::default()),
        });
    }

    /// [`CastScene::cast_people_each_within`] with its buffers.
    fn cast_people_into(
        &self,
        rays: &[Ray],
        hits: &mut [Option<Hit>],
        reach: impl Fn(&Aabb) -> Range<usize>,
        scratch: &mut PeopleScratch,
    ) {
        let PeopleScratch {
            limited,
            index,
            inv_directions,
            within,
        } = scratch;
        within.clear();
        within.extend(self.people.iter().map(|(_, bounds)| reach(bounds)));
        // Every person's box test needs each ray's reciprocal direction. Where more than one person may
        // meet the rays it is taken once per ray, for the rays some person may meet, not per ray and
        // person.
        let hull = |a: Range<usize>, b: &Range<usize>| a.start.min(b.start)..a.end.max(b.end);
        let mut meeting = within.iter().filter(|r| !r.is_empty());
        let span = match (meeting.next(), meeting.next()) {
            (Some(a), Some(b)) => Some(meeting.fold(hull(a.clone(), b), hull)),
            _ => None,
        };
        inv_directions.clear();
        if let Some(span) = &span {
            inv_directions.extend(rays[span.clone()].iter().map(|r| r.direction.recip()));
        }
        for ((person, bounds), within) in self.people.iter().zip(within.iter()) {
            limited.clear();
            index.clear();
            let first = within.start;
            for (i, (ray, best)) in rays[within.clone()]
                .iter()
                .zip(hits[within.clone()].iter())
                .enumerate()
            {
                let i = first + i;
                let inv_direction = match &span {
                    Some(span) => inv_directions[i - span.start],
                    None => ray.direction.recip(),
                };
                let limit = Ray {
                    t_max: best.as_ref().map_or(ray.t_max, |b| b.t),
                    ..*ray
                };
                if bounds.ray_entry(&limit, inv_direction).is_some() {
                    limited.push(limit);
                    index.push(i);
                }
            }
            if limited.is_empty() {
                continue;
            }
            person.bvh.cast_each(limited, |k, h| {
                let i = index[k];
                hits[i] = Some(person.hit(&rays[i], &h));
            });
        }
    }
}

/// What casting people on a group of rays keeps between groups, instead of allocating it for each: a
/// LiDAR sweep casts a few hundred groups (its blocks of columns), a camera frame one per pixel row.
#[derive(Default)]
struct PeopleScratch {
    /// The rays that enter a person's box, each limited to its closest hit so far.
    limited: Vec<Ray>,
    /// Each limited ray's index in the group.
    index: Vec<usize>,
    /// Each ray's reciprocal direction, from the first ray some person may meet to the last.
    inv_directions: Vec<Vec3>,
    /// The rays each person may meet.
    within: Vec<Range<usize>>,
}

thread_local! {
    /// Each thread's [`PeopleScratch`] (casting runs on many threads at once).
    static PEOPLE_SCRATCH: std::cell::RefCell<PeopleScratch> = std::cell::RefCell::default();
}

fn finish_hit(ray: &Ray, t: f32, normal: Vec3, instance: u32, part: u16, reflectance: f32) -> Hit {
    let facing = if normal.dot(ray.direction) > 0.0 {
        -normal
    } else {
        normal
    };
    Hit {
        t,
        instance,
        part,
        reflectance,
        normal: facing,
        cos_incidence: (-facing.dot(ray.direction)).clamp(1e-6, 1.0),
    }
}

/// The scenario's world: static geometry and people.
pub struct World {
    /// Floor, walls, props.
    pub statics: StaticScene,
    /// People, in id order (a scenario numbers them 1, 2, … in its order).
    pub people: Vec<Person>,
}

impl World {
    /// The index into [`World::people`] of the person with id `id`, if there is one. Constant time when
    /// person `i` has id `i + 1` (every resolved scenario), a search otherwise.
    #[inline]
    pub fn index_of(&self, id: PersonId) -> Option<usize> {
        let guess = id.get() as usize - 1;
        match self.people.get(guess) {
            Some(p) if p.id == id => Some(guess),
            _ => self.people.iter().position(|p| p.id == id),
        }
    }

    /// The index into [`World::people`] of the person whose points carry `instance`; `None` for the
    /// background (0) and for ids no person has.
    #[inline]
    pub fn index_of_instance(&self, instance: u32) -> Option<usize> {
        PersonId::of_instance(instance).and_then(|id| self.index_of(id))
    }

    /// Every triangle of the world with people posed at `t` (for `--dump-world` and the peer
    /// benchmark): positions and triangles, world frame.
    pub fn triangles_at(&self, t: SimTime) -> TriangleMesh {
        let mut all = self.statics.mesh.clone();
        for (i, person) in self.people.iter().enumerate() {
            let posed = PosedPerson::new(i, person, t);
            all.append(
                &TriangleMesh {
                    positions: posed.positions().iter().map(|&p| Vec3::from(p)).collect(),
                    triangles: person.body.triangles.clone(),
                },
                &Affine3A::IDENTITY,
            );
        }
        all
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bodyscan_human::{Phenotype, ProceduralBody, Sex};

    #[test]
    fn person_ids_start_at_one_and_map_to_world_indices() {
        assert_eq!(PersonId::new(0), None);
        assert_eq!(PersonId::nth(0).get(), 1);
        assert_eq!(PersonId::nth(4), PersonId::new(5).unwrap());
        assert_eq!(PersonId::nth(usize::MAX).get(), u32::MAX);
        let body = Arc::new(ProceduralBody::build(&Phenotype::average(Sex::Female)).unwrap());
        let person = |id: u32| {
            let still = Motion::Standing {
                position: Vec2::ZERO,
                yaw_rad: 0.0,
            };
            Person::new(
                PersonId::new(id).unwrap(),
                Arc::clone(&body),
                still,
                0.5,
                0.4,
            )
        };
        let mut statics = StaticSceneBuilder::default();
        statics.add(
            &TriangleMesh::floor_rectangle(4.0, 4.0),
            &Affine3A::IDENTITY,
            0.3,
        );
        // Ids in scenario order (1, 2) and, past them, one out of step (7).
        let world = World {
            statics: statics.build(),
            people: vec![person(1), person(2), person(7)],
        };
        assert_eq!(world.index_of(PersonId::nth(0)), Some(0));
        assert_eq!(world.index_of(PersonId::nth(1)), Some(1));
        assert_eq!(world.index_of(PersonId::new(7).unwrap()), Some(2));
        assert_eq!(world.index_of(PersonId::new(3).unwrap()), None);
        assert_eq!(world.index_of_instance(0), None);
        assert_eq!(world.index_of_instance(2), Some(1));
    }
}
