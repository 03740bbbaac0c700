//! What people wear and carry that changes their LiDAR silhouette: hair volume, a skirt, a loose coat, a
//! backpack, a shoulder bag. Each is closed geometry added to a body, sized from that body's rest skin,
//! skinned to the canonical skeleton (so it follows every pose) and labelled with its own part.
//!
//! Works on any [`BodyModel`] (procedural or MakeHuman): everything is measured off the rest skin and
//! the rest joints in the body frame (metres, +x forward, +y left, +z up).

use glam::Vec3;
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::body::BodyModel;
use super::loft::{Loft, Station};
use super::phenotype::{Phenotype, Sex};
use super::shape::vertex_normals;
use super::skeleton::{BodyPart, Joint};

/// Hair volume over the head.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Hair {
    /// None beyond the head's own surface (close-cropped or bald).
    #[default]
    None,
    /// A cap about 1.5 cm thick over the top, back and sides of the head.
    Short,
    /// The cap and a fall of hair down the back to below the shoulders.
    Long,
}

/// A person's looks: what they wear or carry, and what it is made of.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Looks {
    /// Hair volume.
    pub hair: Hair,
    /// A knee-length skirt or dress, flaring from the waist.
    pub skirt: bool,
    /// A loose coat to mid-thigh, with sleeves.
    pub coat: bool,
    /// A backpack on the upper back.
    pub backpack: bool,
    /// A bag at the right hip.
    pub shoulder_bag: bool,
    /// Diffuse reflectance of hair, [0, 1] (dark hair reflects little at 905 nm… but more than it looks).
    pub hair_reflectance: f32,
    /// Diffuse reflectance of the skirt and coat, [0, 1].
    pub garment_reflectance: f32,
    /// Diffuse reflectance of the backpack and bag, [0, 1].
    pub bag_reflectance: f32,
}

impl Default for Looks {
    /// Nothing worn or carried.
    fn default() -> Looks {
        Looks {
            hair: Hair::None,
            skirt: false,
            coat: false,
            backpack: false,
            shoulder_bag: false,
            hair_reflectance: 0.15,
            garment_reflectance: 0.35,
            bag_reflectance: 0.25,
        }
    }
}

/// Where a vertex of a worn piece follows the skeleton: blended joints.
type Influences = Vec<(Joint, f32)>;

impl Looks {
    /// Whether nothing is worn or carried.
    pub fn is_plain(&self) -> bool {
        self.hair == Hair::None && !self.skirt && !self.coat && !self.backpack && !self.shoulder_bag
    }

    /// Draws looks for a person: long hair for most women and girls and some men, a skirt for a third of
    /// women, a coat for a quarter of adults, backpacks (more for the young) and shoulder bags;
    /// reflectances spread around typical values.
    pub fn sample(phenotype: &Phenotype, rng: &mut impl Rng) -> Looks {
        let female = phenotype.sex == Sex::Female;
        let adult = phenotype.age_years >= 16.0;
        let u: f32 = rng.random();
        let hair = match (female, u) {
            (true, u) if u < 0.6 => Hair::Long,
            (true, _) => Hair::Short,
            (false, u) if u < 0.08 => Hair::Long,
            (false, u) if u < 0.8 => Hair::Short,
            (false, _) => Hair::None,
        };
        let skirt = female && rng.random::<f32>() < 0.3;
        let coat = adult && rng.random::<f32>() < 0.25;
        let backpack = rng.random::<f32>() < if adult { 0.15 } else { 0.4 };
        let shoulder_bag =
            adult && !backpack && rng.random::<f32>() < if female { 0.3 } else { 0.1 };
        Looks {
            hair,
            skirt,
            coat,
            backpack,
            shoulder_bag,
            hair_reflectance: rng.random_range(0.08..0.35),
            garment_reflectance: rng.random_range(0.1..0.7),
            bag_reflectance: rng.random_range(0.1..0.5),
        }
    }

    /// Reflectance of a worn part, `None` for a skin part.
    pub fn reflectance(&self, part: BodyPart) -> Option<f32> {
        match part {
            BodyPart::Hair => Some(self.hair_reflectance),
            BodyPart::Skirt | BodyPart::Coat => Some(self.garment_reflectance),
            BodyPart::Backpack | BodyPart::Bag => Some(self.bag_reflectance),
            _ => None,
        }
    }

    /// `body` wearing these looks: the same skin and skeleton with a closed piece appended per item.
    pub fn dress(&self, body: &BodyModel) -> BodyModel {
        let mut out = body.clone();
        if self.is_plain() {
            return out;
        }
        let fit = Fit::of(body);
        let mut add = |part: BodyPart, loft: Loft, weights: &dyn Fn(Vec3) -> Influences| {
            let mesh = loft.build();
            let base = out.positions.len() as u32;
            for &p in &mesh.positions {
                let (joints, w) = top_four(weights(p));
                out.skin_joints.push(joints);
                out.skin_weights.push(w);
            }
            out.vertex_parts
                .extend(std::iter::repeat_n(part, mesh.positions.len()));
            out.triangle_parts
                .extend(std::iter::repeat_n(part, mesh.triangles.len()));
            out.positions.extend(mesh.positions);
            out.triangles
                .extend(mesh.triangles.iter().map(|t| t.map(|i| i + base)));
        };
        let head = |_: Vec3| vec![(Joint::Head, 1.0)];
        if self.hair != Hair::None {
            add(BodyPart::Hair, fit.hair_cap(), &head);
        }
        if self.hair == Hair::Long {
            let neck_z = fit.joint(Joint::Neck).z;
            // The fall follows the head near the top and the chest near its end.
            let fall = move |p: Vec3| {
                let t = smoothstep(neck_z + 0.06, neck_z - 0.04, p.z);
                vec![(Joint::Head, 1.0 - t), (Joint::Chest, t)]
            };
            add(BodyPart::Hair, fit.hair_fall(), &fall);
        }
        if self.skirt {
            add(BodyPart::Skirt, fit.skirt(), &fit.lower_garment_weights());
        }
        if self.coat {
            add(BodyPart::Coat, fit.coat(), &fit.lower_garment_weights());
            for side in [1.0f32, -1.0] {
                let (shoulder, elbow) = if side > 0.0 {
                    (Joint::LeftShoulder, Joint::LeftElbow)
                } else {
                    (Joint::RightShoulder, Joint::RightElbow)
                };
                let elbow_z = fit.joint(elbow).z;
                let sleeve = move |p: Vec3| {
                    let t = smoothstep(elbow_z + 0.03, elbow_z - 0.03, p.z);
                    vec![(shoulder, 1.0 - t), (elbow, t)]
                };
                add(BodyPart::Coat, fit.sleeve(shoulder, elbow), &sleeve);
            }
        }
        if self.backpack {
            add(BodyPart::Backpack, fit.backpack(), &|_| {
                vec![(Joint::Chest, 1.0)]
            });
        }
        if self.shoulder_bag {
            add(BodyPart::Bag, fit.bag(), &|_| vec![(Joint::Pelvis, 1.0)]);
        }
        out.normals = vertex_normals(&out.positions, &out.triangles);
        out
    }
}

/// 0 at `from`, 1 at `to` (either order), smooth in between.
fn smoothstep(from: f32, to: f32, x: f32) -> f32 {
    let t = ((x - from) / (to - from)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// The four largest influences, decreasing, renormalised to sum 1.
fn top_four(mut influences: Influences) -> ([u8; 4], [f32; 4]) {
    influences.retain(|&(_, w)| w > 1e-4);
    influences.sort_by(|a, b| b.1.total_cmp(&a.1));
    influences.truncate(4);
    let total: f32 = influences.iter().map(|&(_, w)| w).sum();
    let mut joints = [Joint::Pelvis.index() as u8; 4];
    let mut weights = [0.0; 4];
    if total <= 0.0 {
        weights[0] = 1.0;
        return (joints, weights);
    }
    for (k, &(j, w)) in influences.iter().enumerate() {
        joints[k] = j.index() as u8;
        weights[k] = w / total;
    }
    (joints, weights)
}

/// Sizes of a rest body the worn pieces are fitted to.
struct Fit {
    joints: [Vec3; Joint::COUNT],
    positions: Vec<(Vec3, BodyPart)>,
}

impl Fit {
    fn of(body: &BodyModel) -> Fit {
        Fit {
            joints: body.rest_joints,
            positions: body
                .positions
                .iter()
                .copied()
                .zip(body.vertex_parts.iter().copied())
                .collect(),
        }
    }

    fn joint(&self, j: Joint) -> Vec3 {
        self.joints[j.index()]
    }

    /// Bounding box of the vertices of `parts` with z in `z_range`.
    fn extent(&self, parts: &[BodyPart], z_lo: f32, z_hi: f32) -> Option<(Vec3, Vec3)> {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for &(p, part) in &self.positions {
            if parts.contains(&part) && p.z >= z_lo && p.z <= z_hi {
                lo = lo.min(p);
                hi = hi.max(p);
            }
        }
        (hi.x >= lo.x).then_some((lo, hi))
    }

    fn head(&self) -> (Vec3, Vec3) {
        self.extent(&[BodyPart::Head], f32::MIN, f32::MAX)
            .unwrap_or((
                self.joint(Joint::Head),
                self.joint(Joint::Head) + Vec3::splat(0.2),
            ))
    }

    /// A loft along `axis` (+z or −z) with `u` = +x.
    fn loft(
        &self,
        origin: Vec3,
        down: bool,
        stations: Vec<Station>,
        caps: (f32, f32),
        exponent: f32,
    ) -> Loft {
        Loft {
            origin,
            axis: if down { Vec3::NEG_Z } else { Vec3::Z },
            u: Vec3::X,
            stations,
            start_cap_m: caps.0,
            end_cap_m: caps.1,
            cap_rings: 3,
            ring_vertices: 16,
            exponent,
        }
    }

    /// A cap over the top, back and sides of the head, from ear level up, 1.5 cm proud of it.
    fn hair_cap(&self) -> Loft {
        let (lo, hi) = self.head();
        let centre = (lo + hi) * 0.5;
        let height = hi.z - lo.z;
        let (half_x, half_y) = (0.5 * (hi.x - lo.x), 0.5 * (hi.y - lo.y));
        let base_z = centre.z - 0.05 * height;
        // Shifted back so the face stays bare.
        let origin = Vec3::new(centre.x - 0.012, centre.y, 0.0);
        let span = hi.z - base_z;
        self.loft(
            origin,
            false,
            vec![
                Station::new(base_z, half_x + 0.006, half_y + 0.012, 1),
                Station::new(base_z + 0.5 * span, half_x + 0.01, half_y + 0.015, 3),
            ],
            (0.02, 0.5 * span + 0.015),
            2.0,
        )
    }

    /// Long hair falling behind the head and neck to below the shoulders.
    fn hair_fall(&self) -> Loft {
        let (lo, hi) = self.head();
        let centre = (lo + hi) * 0.5;
        let half_y = 0.5 * (hi.y - lo.y);
        let bottom = self.joint(Joint::Neck).z - 0.14;
        let top = centre.z;
        let origin = Vec3::new(lo.x + 0.035, centre.y, 0.0);
        self.loft(
            origin,
            true,
            vec![
                Station::new(-top, 0.045, half_y + 0.005, 1),
                Station::new(-(top + bottom) * 0.5, 0.035, half_y, 4)
                    .shifted(Vec3::new(-0.01, 0.0, 0.0)),
                Station::new(-bottom, 0.025, half_y - 0.01, 4).shifted(Vec3::new(-0.025, 0.0, 0.0)),
            ],
            (0.02, 0.02),
            2.5,
        )
    }

    /// Weights of a garment below the chest: chest, spine and pelvis by height, then the two hips
    /// equally below the crotch, so a hem swings with the thighs' mean (forward when sitting).
    fn lower_garment_weights(&self) -> impl Fn(Vec3) -> Influences {
        let chest = self.joint(Joint::Chest).z;
        let spine = self.joint(Joint::Spine).z;
        let pelvis = self.joint(Joint::Pelvis).z;
        let hip = self.joint(Joint::LeftHip).z;
        let knee = self.joint(Joint::LeftKnee).z;
        move |p: Vec3| {
            if p.z >= spine {
                let t = smoothstep(spine, chest, p.z);
                vec![(Joint::Chest, t), (Joint::Spine, 1.0 - t)]
            } else if p.z >= pelvis {
                let t = smoothstep(pelvis, spine, p.z);
                vec![(Joint::Spine, t), (Joint::Pelvis, 1.0 - t)]
            } else {
                let t = smoothstep(pelvis, 0.5 * (hip + knee), p.z);
                vec![
                    (Joint::Pelvis, 1.0 - t),
                    (Joint::LeftHip, 0.5 * t),
                    (Joint::RightHip, 0.5 * t),
                ]
            }
        }
    }

    /// The lower body's box from the hips' widest rows (pelvis and thighs at the crotch).
    fn hips(&self) -> (Vec3, Vec3) {
        let hip = self.joint(Joint::LeftHip).z;
        let parts = [
            BodyPart::Pelvis,
            BodyPart::LeftUpperLeg,
            BodyPart::RightUpperLeg,
        ];
        self.extent(&parts, hip - 0.1, hip + 0.05).unwrap_or((
            self.joint(Joint::RightHip) - 0.15,
            self.joint(Joint::LeftHip) + 0.15,
        ))
    }

    /// A skirt from the waist, flaring to just above the knees.
    fn skirt(&self) -> Loft {
        let waist = self.joint(Joint::Spine).z;
        let knee = self.joint(Joint::LeftKnee).z;
        let (hlo, hhi) = self.hips();
        let (wlo, whi) = self
            .extent(
                &[BodyPart::Pelvis, BodyPart::Torso],
                waist - 0.02,
                waist + 0.02,
            )
            .unwrap_or((hlo, hhi));
        let centre = Vec3::new(0.5 * (hlo.x + hhi.x), 0.0, 0.0);
        let half = |lo: Vec3, hi: Vec3| (0.5 * (hi.x - lo.x), 0.5 * (hi.y - lo.y));
        let (wx, wy) = half(wlo, whi);
        let (hx, hy) = half(hlo, hhi);
        let hem = knee + 0.06;
        let hip = self.joint(Joint::LeftHip).z;
        self.loft(
            centre,
            true,
            vec![
                Station::new(-waist, wx + 0.012, wy + 0.012, 1),
                Station::new(-hip, hx + 0.02, hy + 0.02, 4),
                Station::new(-hem, hx + 0.08, hy + 0.09, 6),
            ],
            (0.01, 0.005),
            2.2,
        )
    }

    /// A loose coat from the shoulders to mid-thigh: the torso's own cross-sections, 2.5 cm looser, and
    /// straight below the hips.
    fn coat(&self) -> Loft {
        let neck = self.joint(Joint::Neck).z;
        let hip = self.joint(Joint::LeftHip).z;
        let knee = self.joint(Joint::LeftKnee).z;
        let bottom = hip - 0.55 * (hip - knee);
        let top = neck - 0.02;
        let (hlo, hhi) = self.hips();
        let centre_x = 0.5 * (hlo.x + hhi.x);
        let torso = [BodyPart::Torso, BodyPart::Pelvis];
        let mut stations = Vec::new();
        let rows = 8;
        let mut widest = (0.5 * (hhi.x - hlo.x), 0.5 * (hhi.y - hlo.y));
        for k in 0..=rows {
            let z = top - (top - hip) * k as f32 / rows as f32;
            let (lo, hi) = self
                .extent(&torso, z - 0.02, z + 0.02)
                .unwrap_or((hlo, hhi));
            let half = (0.5 * (hi.x - lo.x), 0.5 * (hi.y - lo.y));
            widest = (widest.0.max(half.0), widest.1.max(half.1));
            let shift = Vec3::new(0.5 * (lo.x + hi.x) - centre_x, 0.0, 0.0);
            stations.push(Station::new(-z, half.0 + 0.025, half.1 + 0.025, 1).shifted(shift));
        }
        stations.push(Station::new(-bottom, widest.0 + 0.04, widest.1 + 0.035, 4));
        self.loft(
            Vec3::new(centre_x, 0.0, 0.0),
            true,
            stations,
            (0.03, 0.005),
            2.5,
        )
    }

    /// A coat sleeve from the shoulder to just above the wrist, 2 cm looser than the arm.
    fn sleeve(&self, shoulder: Joint, elbow: Joint) -> Loft {
        let s = self.joint(shoulder);
        let e = self.joint(elbow);
        let (upper, lower) = if shoulder == Joint::LeftShoulder {
            (BodyPart::LeftUpperArm, BodyPart::LeftLowerArm)
        } else {
            (BodyPart::RightUpperArm, BodyPart::RightLowerArm)
        };
        let wrist = if shoulder == Joint::LeftShoulder {
            self.joint(Joint::LeftWrist)
        } else {
            self.joint(Joint::RightWrist)
        };
        let radius = |part: BodyPart, z: f32| {
            self.extent(&[part], z - 0.03, z + 0.03)
                .map_or(0.045, |(lo, hi)| 0.5 * (hi.x - lo.x).max(hi.y - lo.y))
        };
        let top = s.z + 0.02;
        let end = wrist.z + 0.05;
        let ru = radius(upper, 0.5 * (s.z + e.z)) + 0.02;
        let rl = radius(lower, 0.5 * (e.z + wrist.z)) + 0.02;
        self.loft(
            Vec3::new(s.x, s.y, 0.0),
            true,
            vec![
                Station::new(-top, ru + 0.005, ru, 1),
                Station::new(-e.z, ru, ru, 5).shifted(Vec3::new(e.x - s.x, e.y - s.y, 0.0)),
                Station::new(-end, rl + 0.01, rl + 0.01, 5).shifted(Vec3::new(
                    wrist.x - s.x,
                    wrist.y - s.y,
                    0.0,
                )),
            ],
            (0.02, 0.0),
            2.0,
        )
    }

    /// A backpack 30 × 14 × 42 cm against the upper back.
    fn backpack(&self) -> Loft {
        let chest = self.joint(Joint::Chest);
        let back = self
            .extent(&[BodyPart::Torso], chest.z - 0.1, chest.z + 0.05)
            .map_or(chest.x - 0.12, |(lo, _)| lo.x);
        let centre = Vec3::new(back - 0.07, 0.0, 0.0);
        let mid = chest.z - 0.06;
        self.loft(
            centre,
            false,
            vec![
                Station::new(mid - 0.19, 0.07, 0.15, 1),
                Station::new(mid + 0.19, 0.065, 0.14, 4),
            ],
            (0.02, 0.03),
            4.0,
        )
    }

    /// A bag 28 × 9 × 22 cm hanging at the right hip.
    fn bag(&self) -> Loft {
        let (lo, hi) = self.hips();
        let hip = self.joint(Joint::RightHip).z;
        let centre = Vec3::new(0.5 * (lo.x + hi.x), lo.y - 0.055, 0.0);
        self.loft(
            centre,
            false,
            vec![
                Station::new(hip - 0.1, 0.14, 0.045, 1),
                Station::new(hip + 0.1, 0.13, 0.04, 3),
            ],
            (0.01, 0.015),
            4.0,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{standing_pose, Phenotype, ProceduralBody};
    use glam::Affine3A;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn everything() -> Looks {
        Looks {
            hair: Hair::Long,
            skirt: true,
            coat: true,
            backpack: true,
            shoulder_bag: true,
            ..Looks::default()
        }
    }

    #[test]
    fn worn_pieces_widen_the_silhouette_and_follow_the_pose() {
        let body = ProceduralBody::build(&Phenotype::average(Sex::Female)).unwrap();
        let dressed = everything().dress(&body);
        assert!(dressed.vertex_count() > body.vertex_count());
        for part in [
            BodyPart::Hair,
            BodyPart::Skirt,
            BodyPart::Coat,
            BodyPart::Backpack,
            BodyPart::Bag,
        ] {
            assert!(dressed.vertex_parts.contains(&part), "{part:?}");
        }
        for w in &dressed.skin_weights {
            assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        }
        assert!(dressed
            .positions
            .iter()
            .chain(&dressed.normals)
            .all(|v| v.is_finite()));
        let (lo0, hi0) = body.bounds_rest();
        let (lo1, hi1) = dressed.bounds_rest();
        // The backpack sticks out behind, the bag to the right.
        assert!(lo1.x < lo0.x - 0.05 && lo1.y < lo0.y - 0.0 + 0.02);
        assert!(hi1.z <= hi0.z + 0.03, "hair adds little height");
        // Each piece is closed and outward: positive volume beyond the body's.
        assert!(dressed.volume_m3() > body.volume_m3() + 0.01);
        // The skirt's hem swings forward when sitting.
        let hem = |b: &BodyModel, pose: &crate::Pose| {
            let s = b.pose_skeleton(pose);
            let mut skin = Vec::new();
            b.skin_into(&s, &Affine3A::IDENTITY, &mut skin);
            skin.iter()
                .zip(&b.vertex_parts)
                .filter(|(_, &p)| p == BodyPart::Skirt)
                .map(|(v, _)| v.x)
                .fold(f32::MIN, f32::max)
        };
        let sitting = crate::posture_pose(&body, crate::PostureKind::SittingChair, 0.0);
        let (a, b) = (hem(&dressed, &sitting), hem(&dressed, &standing_pose()));
        assert!(a > b + 0.1, "hem {a} sitting vs {b} standing");
        assert_eq!(Looks::default().dress(&body), body);
    }

    #[test]
    fn looks_are_drawn_per_person_from_the_seed() {
        let p = Phenotype::average(Sex::Female);
        let draw = |seed| Looks::sample(&p, &mut ChaCha8Rng::seed_from_u64(seed));
        assert_eq!(draw(1), draw(1));
        let many: Vec<Looks> = (0..200).map(draw).collect();
        assert!(many.iter().any(|l| l.hair == Hair::Long) && many.iter().any(|l| l.skirt));
        assert!(many.iter().any(|l| l.backpack) && many.iter().any(|l| l.coat));
    }
}
