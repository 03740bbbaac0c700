//! A training set's people: its identities (who each is, which split they belong to) and their bodies,
//! each built once and shared by every sample that shows them.
//!
//! Identities are drawn from the spec and seed alone (identity `j` from its own stream), so every shard of
//! a sharded run holds the same pool. Splits shuffle the identities once and cut the shuffled list by the
//! spec's shares: a body is in exactly one split.

use std::sync::Arc;

use anyhow::Context as _;
use rand::seq::SliceRandom;
use rand::Rng;
use rayon::prelude::*;

use bodyscan_human::{posture_pose, BodyModel, Looks, Phenotype, Pose, PostureKind, Sex};
use bodyscan_sim::bvh::RefitBvh;
use bodyscan_sim::rng::{stream, StreamKey};
use bodyscan_sim::world::{Motion, Person, PersonId};

use super::spec::{DatasetPlan, SamplePosture, Span};
use crate::bodies::BodyFactory;

/// A split of a training set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Split {
    /// Training.
    Train,
    /// Validation (early stopping, model choice).
    Val,
    /// Held-out test.
    Test,
}

impl Split {
    /// Every split.
    pub const ALL: [Split; 3] = [Split::Train, Split::Val, Split::Test];

    /// Its name in labels and the manifest.
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
        }
    }
}

/// One person of the training set.
#[derive(Clone, Debug, PartialEq)]
pub struct Identity {
    /// Index in the dataset, from 0.
    pub index: u32,
    /// Sex, age, stature, mass.
    pub phenotype: Phenotype,
    /// What they wear and carry.
    pub looks: Looks,
    /// Diffuse reflectance of skin.
    pub skin_reflectance: f32,
    /// Diffuse reflectance of clothing.
    pub clothing_reflectance: f32,
    /// Their split.
    pub split: Split,
}

/// Draws `lo..=hi` of a span.
pub fn draw_span(span: Span, rng: &mut impl Rng) -> f32 {
    let (lo, hi) = span.bounds();
    if hi > lo {
        rng.random_range(lo..=hi)
    } else {
        lo
    }
}

/// The identities of `plan`, in index order, with their splits.
pub fn identities(plan: &DatasetPlan, seed: u64) -> Vec<Identity> {
    let b = &plan.spec.bodies;
    let n = b.identities as usize;
    let splits = split_assignment(plan, seed, n);
    (0..n)
        .map(|j| {
            let mut rng = stream(seed, StreamKey::DatasetIdentity { identity: j as u64 });
            let sex = if rng.random::<f32>() < b.female_fraction {
                Sex::Female
            } else {
                Sex::Male
            };
            let phenotype = plan.population.sample(sex, &mut rng);
            let skin_reflectance = draw_span(b.skin_reflectance, &mut rng);
            let clothing_reflectance = draw_span(b.clothing_reflectance, &mut rng);
            let looks = if b.looks {
                Looks::sample(&phenotype, &mut rng)
            } else {
                Looks::default()
            };
            Identity {
                index: j as u32,
                phenotype,
                looks,
                skin_reflectance,
                clothing_reflectance,
                split: splits[j],
            }
        })
        .collect()
}

/// The split of each of `n` identities: a seeded shuffle cut by the shares, every split with a share above
/// zero getting at least one identity.
fn split_assignment(plan: &DatasetPlan, seed: u64, n: usize) -> Vec<Split> {
    let s = &plan.spec.splits;
    let at_least = |share: f32| usize::from(share > 0.0);
    let n_val = ((s.val * n as f32).round() as usize).max(at_least(s.val));
    let n_test = ((s.test * n as f32).round() as usize).max(at_least(s.test));
    let n_train = n.saturating_sub(n_val + n_test).max(1);
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut stream(seed, StreamKey::DatasetSplits));
    let mut splits = vec![Split::Test; n];
    for (rank, &j) in order.iter().enumerate() {
        splits[j] = if rank < n_train {
            Split::Train
        } else if rank < n_train + n_val {
            Split::Val
        } else {
            Split::Test
        };
    }
    splits
}

/// The identities' bodies, built once: person `j` is identity `j`, ready to pose.
pub struct BodyPool {
    /// In identity order.
    pub people: Vec<Person>,
    /// Identities of each split, in index order.
    pub by_split: [Vec<u32>; 3],
    /// Per identity, the held postures a sample may show (the spec's, and standing for occluders),
    /// settled on the floor once: settling skins the whole body, which per sample would cost as much
    /// again as posing it.
    held_poses: Vec<Vec<(PostureKind, Pose)>>,
}

impl BodyPool {
    /// Builds every identity's body (in parallel; the result does not depend on the thread count) and one
    /// BVH tree per mesh topology, on the lowest-numbered identity of that topology, that every body of it
    /// refits. `progress` is called after each body.
    pub fn build(
        plan: &DatasetPlan,
        identities: &[Identity],
        factory: &BodyFactory,
        progress: impl Fn() + Sync,
    ) -> anyhow::Result<BodyPool> {
        let source = plan.spec.bodies.source;
        if source == crate::bodies::BodySource::Makehuman {
            // Read (and if need be fetch) the assets once, before the threads want them.
            factory.makehuman()?;
        }
        let bodies: Vec<BodyModel> = identities
            .par_iter()
            .map(|id| {
                let body = factory
                    .build(source, &id.phenotype)
                    .with_context(|| format!("building the body of identity {}", id.index))?;
                progress();
                Ok(id.looks.dress(&body))
            })
            .collect::<anyhow::Result<_>>()?;
        let mut kinds = vec![PostureKind::Standing];
        for (posture, _) in &plan.postures {
            if let SamplePosture::Held(kind) = *posture {
                if !kinds.contains(&kind) {
                    kinds.push(kind);
                }
            }
        }
        let held_poses: Vec<Vec<(PostureKind, Pose)>> = bodies
            .par_iter()
            .map(|body| {
                kinds
                    .iter()
                    .map(|&kind| (kind, posture_pose(body, kind, 0.0)))
                    .collect()
            })
            .collect();
        // (person index, tree): one tree per distinct triangle list.
        let mut trees: Vec<(usize, Arc<RefitBvh>)> = Vec::new();
        let mut people: Vec<Person> = Vec::with_capacity(bodies.len());
        for (j, body) in bodies.into_iter().enumerate() {
            let shared = trees
                .iter()
                .find(|(k, _)| people[*k].body.triangles == body.triangles)
                .map(|(_, tree)| Arc::clone(tree));
            let tree = shared.unwrap_or_else(|| {
                let tree = Arc::new(RefitBvh::build(&body.positions, &body.triangles));
                trees.push((j, Arc::clone(&tree)));
                tree
            });
            let id = &identities[j];
            let still = Motion::Standing {
                position: glam::Vec2::ZERO,
                yaw_rad: 0.0,
            };
            people.push(
                Person::with_tree(
                    PersonId::nth(0),
                    Arc::new(body),
                    still,
                    id.skin_reflectance,
                    id.clothing_reflectance,
                    tree,
                )
                .with_looks(id.looks),
            );
        }
        let mut by_split: [Vec<u32>; 3] = Default::default();
        for id in identities {
            by_split[id.split as usize].push(id.index);
        }
        Ok(BodyPool {
            people,
            by_split,
            held_poses,
        })
    }

    /// Identity `identity` in the held posture `kind` (standing or one of the spec's), on the floor.
    pub fn held_pose(&self, identity: u32, kind: PostureKind) -> Pose {
        self.held_poses[identity as usize]
            .iter()
            .find(|(k, _)| *k == kind)
            .map(|(_, pose)| *pose)
            .unwrap_or_else(|| posture_pose(&self.people[identity as usize].body, kind, 0.0))
    }
}
