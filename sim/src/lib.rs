//! bodyscan-sim: the world bodyscan's sensors look at — geometry, BVH ray casting, posed people, time
//! and seeded randomness.
//!
//! Frames: the world is metres with +Z up (REP-103). Time is whole nanoseconds: instants
//! since the scenario start ([`time::SimTime`]) and lengths of time ([`time::SimDuration`]).

pub mod bvh;
pub mod crowd;
pub mod drive;
pub mod fan;
pub mod geometry;
pub mod motion;
mod packet;
pub mod props;
pub mod rng;
pub mod stage;
pub mod time;
pub mod world;

pub use geometry::{Aabb, Ray, TriangleMesh};
pub use world::{
    CastScene, Hit, Motion, Person, PosedPerson, Posture, StaticScene, StaticSceneBuilder, World,
};
