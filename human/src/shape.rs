//! The procedural body: a skin lofted segment by segment from a phenotype, no assets needed.

use glam::Vec3;

use super::body::BodyModel;
use super::loft::{Loft, Station};
use super::phenotype::{BodyError, Phenotype};
use super::proportions::{
    Proportions, CHEST, CROTCH, FOOT_CAP, FOOT_STATIONS, HEEL_TO_ANKLE, HEEL_TO_BALL, HIP,
    KNUCKLES, WAIST,
};
use super::skeleton::{BodyPart, Joint};

/// Builds [`BodyModel`]s from a phenotype alone: every segment (pelvis, torso, neck, head, upper arm,
/// forearm, hand, thigh, shank, foot) is a closed tube of superellipse cross-sections sized from
/// anthropometric ratios and ANSUR II means, skinned with smooth blends across each joint.
///
/// The mesh topology (vertex and triangle counts, triangle order) is the same for every phenotype.
///
/// ```
/// use bodyscan_human::{measure, Phenotype, ProceduralBody, Sex};
///
/// let body = ProceduralBody::build(&Phenotype::average(Sex::Female)).unwrap();
/// let m = measure(&body);
/// assert!((m.stature_m - 1.629).abs() < 0.01);
/// ```
pub struct ProceduralBody;

impl ProceduralBody {
    /// Builds the body of `phenotype`, after checking it with [`Phenotype::validate`].
    pub fn build(phenotype: &Phenotype) -> Result<BodyModel, BodyError> {
        phenotype.validate()?;
        let proportions = Proportions::new(phenotype);
        let mut body = BodyModel {
            phenotype: *phenotype,
            rest_joints: proportions.rest_joints,
            positions: Vec::new(),
            normals: Vec::new(),
            triangles: Vec::new(),
            skin_joints: Vec::new(),
            skin_weights: Vec::new(),
            vertex_parts: Vec::new(),
            triangle_parts: Vec::new(),
        };
        for piece in pieces(&proportions) {
            let mesh = piece.loft.build();
            let base = body.positions.len() as u32;
            for &p in &mesh.positions {
                let (joints, weights) = piece.chain.weights(p);
                body.skin_joints.push(joints);
                body.skin_weights.push(weights);
            }
            body.vertex_parts
                .extend(std::iter::repeat_n(piece.part, mesh.positions.len()));
            body.triangle_parts
                .extend(std::iter::repeat_n(piece.part, mesh.triangles.len()));
            body.positions.extend(mesh.positions);
            body.triangles
                .extend(mesh.triangles.iter().map(|t| t.map(|i| i + base)));
        }
        body.normals = vertex_normals(&body.positions, &body.triangles);
        Ok(body)
    }
}

/// One closed piece of skin: its label, its shape and how its vertices follow the skeleton.
struct Piece {
    part: BodyPart,
    loft: Loft,
    chain: Chain,
}

/// The joints moving one piece, in order along an axis, with the transitions between them.
///
/// A vertex at axial position `s` belongs to `joints[0]` before the first transition and to
/// `joints[k]` after transition `k`; each transition `(centre, half_width)` blends the two sides with a
/// smoothstep over `centre ± half_width`. Pieces meeting at a joint use the same transition (same axis
/// position, same width), so their overlapping skins bend together instead of tearing apart.
struct Chain {
    origin: Vec3,
    axis: Vec3,
    joints: Vec<Joint>,
    transitions: Vec<(f32, f32)>,
}

impl Chain {
    fn single(joint: Joint) -> Chain {
        Chain {
            origin: Vec3::ZERO,
            axis: Vec3::Z,
            joints: vec![joint],
            transitions: Vec::new(),
        }
    }

    /// Skin joints and weights of a vertex at rest position `p`: at most four, decreasing, summing to 1.
    fn weights(&self, p: Vec3) -> ([u8; 4], [f32; 4]) {
        debug_assert!(self.joints.len() == self.transitions.len() + 1);
        let s = (p - self.origin).dot(self.axis);
        // ramp(k): how far past transition k the vertex is (1 for the first joint).
        let ramp = |k: usize| match k {
            0 => 1.0,
            k if k > self.transitions.len() => 0.0,
            k => {
                let (centre, half_width) = self.transitions[k - 1];
                let t = (0.5 * ((s - centre) / half_width + 1.0)).clamp(0.0, 1.0);
                t * t * (3.0 - 2.0 * t)
            }
        };
        let mut influences: Vec<(f32, Joint)> = self
            .joints
            .iter()
            .enumerate()
            .map(|(k, &j)| ((ramp(k) - ramp(k + 1)).max(0.0), j))
            .filter(|&(w, _)| w > 1e-4)
            .collect();
        // Stable sort: ties keep chain order, so the result is deterministic.
        influences.sort_by(|a, b| b.0.total_cmp(&a.0));
        influences.truncate(4);
        let total: f32 = influences.iter().map(|&(w, _)| w).sum();
        let mut joints = [self.joints[0].index() as u8; 4];
        let mut weights = [0.0; 4];
        for (k, &(w, j)) in influences.iter().enumerate() {
            joints[k] = j.index() as u8;
            weights[k] = w / total;
        }
        (joints, weights)
    }
}

/// Per-side joints and parts.
struct Side {
    shoulder: Joint,
    elbow: Joint,
    wrist: Joint,
    hand: Joint,
    hip: Joint,
    knee: Joint,
    ankle: Joint,
    toe: Joint,
    upper_arm: BodyPart,
    lower_arm: BodyPart,
    hand_part: BodyPart,
    upper_leg: BodyPart,
    lower_leg: BodyPart,
    foot: BodyPart,
}

const LEFT: Side = Side {
    shoulder: Joint::LeftShoulder,
    elbow: Joint::LeftElbow,
    wrist: Joint::LeftWrist,
    hand: Joint::LeftHand,
    hip: Joint::LeftHip,
    knee: Joint::LeftKnee,
    ankle: Joint::LeftAnkle,
    toe: Joint::LeftToe,
    upper_arm: BodyPart::LeftUpperArm,
    lower_arm: BodyPart::LeftLowerArm,
    hand_part: BodyPart::LeftHand,
    upper_leg: BodyPart::LeftUpperLeg,
    lower_leg: BodyPart::LeftLowerLeg,
    foot: BodyPart::LeftFoot,
};

const RIGHT: Side = Side {
    shoulder: Joint::RightShoulder,
    elbow: Joint::RightElbow,
    wrist: Joint::RightWrist,
    hand: Joint::RightHand,
    hip: Joint::RightHip,
    knee: Joint::RightKnee,
    ankle: Joint::RightAnkle,
    toe: Joint::RightToe,
    upper_arm: BodyPart::RightUpperArm,
    lower_arm: BodyPart::RightLowerArm,
    hand_part: BodyPart::RightHand,
    upper_leg: BodyPart::RightUpperLeg,
    lower_leg: BodyPart::RightLowerLeg,
    foot: BodyPart::RightFoot,
};

fn lerp(a: f32, b: f32, t: f32) -> f32 {
    a + (b - a) * t
}

/// Every piece, in body-part id order.
fn pieces(p: &Proportions) -> Vec<Piece> {
    let mut pieces = vec![head(p), neck(p), torso(p), pelvis(p)];
    for side in [&LEFT, &RIGHT] {
        pieces.extend(arm(p, side));
    }
    for side in [&LEFT, &RIGHT] {
        pieces.extend(leg(p, side));
    }
    pieces
}

fn joint(p: &Proportions, j: Joint) -> Vec3 {
    p.rest_joints[j.index()]
}

/// A vertical piece on the body line.
fn upright(
    p: &Proportions,
    stations: Vec<Station>,
    caps_m: (f32, f32),
    ring_vertices: usize,
) -> Loft {
    Loft {
        origin: Vec3::new(p.line_x_m, 0.0, 0.0),
        axis: Vec3::Z,
        u: Vec3::Y,
        stations,
        start_cap_m: caps_m.0,
        end_cap_m: caps_m.1,
        cap_rings: 3,
        ring_vertices,
        exponent: 2.3,
    }
}

/// A chain along the body line, parametrised by height.
fn upright_chain(p: &Proportions, joints: Vec<Joint>, transitions: Vec<(f32, f32)>) -> Chain {
    Chain {
        origin: Vec3::new(p.line_x_m, 0.0, 0.0),
        axis: Vec3::Z,
        joints,
        transitions,
    }
}

/// Head: an ellipsoid from chin to vertex, its top exactly at the stature.
fn head(p: &Proportions) -> Piece {
    let half_height = 0.5 * p.head_height_m;
    // The skull base sits behind the centre of the head.
    let centre = Vec3::new(
        p.line_x_m + 0.1 * p.head_length_m,
        0.0,
        p.stature_m - half_height,
    );
    Piece {
        part: BodyPart::Head,
        loft: Loft {
            origin: centre,
            axis: Vec3::Z,
            u: Vec3::Y,
            stations: vec![Station::new(
                0.0,
                0.5 * p.head_breadth_m,
                0.5 * p.head_length_m,
                0,
            )],
            start_cap_m: half_height,
            end_cap_m: half_height,
            cap_rings: 9,
            ring_vertices: 24,
            exponent: 2.0,
        },
        chain: Chain::single(Joint::Head),
    }
}

fn neck(p: &Proportions) -> Piece {
    let r = p.neck_radius_m;
    let k = p.body_scale_m;
    let neck_z = joint(p, Joint::Neck).z;
    let head_z = joint(p, Joint::Head).z;
    // From inside the shoulders to inside the head.
    let stations = vec![
        Station::new(p.z(0.800), 1.15 * r, 1.1 * r, 0),
        Station::new(neck_z, r, r, 3),
        Station::new(p.chin_z(), 0.95 * r, 0.95 * r, 3),
        Station::new(head_z, 0.9 * r, 0.9 * r, 2),
    ];
    let mut loft = upright(p, stations, (0.005 * k, 0.4 * r), 16);
    loft.exponent = 2.0;
    Piece {
        part: BodyPart::Neck,
        loft,
        chain: upright_chain(
            p,
            vec![Joint::Chest, Joint::Neck, Joint::Head],
            vec![(neck_z, 0.012 * k), (head_z, 0.012 * k)],
        ),
    }
}

/// Torso from just below the waist (overlapping the pelvis) to the base of the neck.
fn torso(p: &Proportions) -> Piece {
    let k = p.body_scale_m;
    let (hb, hd) = (0.5 * p.hip_breadth_m, 0.5 * p.hip_depth_m);
    let (wb, wd) = (0.5 * p.waist_breadth_m, 0.5 * p.waist_depth_m);
    let (cb, cd) = (0.5 * p.chest_breadth_m, 0.5 * p.chest_depth_m);
    let shoulders = 0.5 * p.biacromial_m;
    let r_neck = p.neck_radius_m;
    // The chest sits a little forward of the spine line.
    let forward = |f: f32| Vec3::X * (f * cd);
    let stations = vec![
        Station::new(p.z(0.575), lerp(wb, hb, 0.3), lerp(wd, hd, 0.3), 0),
        Station::new(p.z(WAIST), wb, wd, 4),
        Station::new(p.z(0.680), lerp(wb, cb, 0.6), lerp(wd, cd, 0.6), 4).shifted(forward(0.04)),
        // Exactly at the chest joint's height: `measure` reads chest breadth and depth off this ring.
        Station::new(p.z(CHEST), cb, cd, 4).shifted(forward(0.08)),
        Station::new(p.z(0.770), 1.04 * cb, 0.93 * cd, 4).shifted(forward(0.04)),
        // Shoulder line: reaches under the deltoids so the arm pieces join the torso.
        Station::new(p.z(0.800), (1.02 * cb).max(0.86 * shoulders), 0.8 * cd, 3),
        Station::new(p.z(0.825), 0.72 * shoulders, 0.62 * cd, 2),
        Station::new(p.z(0.842), 1.5 * r_neck, 1.3 * r_neck, 2),
    ];
    let spine_z = joint(p, Joint::Spine).z;
    let chest_z = joint(p, Joint::Chest).z;
    let neck_z = joint(p, Joint::Neck).z;
    Piece {
        part: BodyPart::Torso,
        loft: upright(p, stations, (0.01 * k, 0.008 * k), 24),
        chain: upright_chain(
            p,
            vec![Joint::Pelvis, Joint::Spine, Joint::Chest, Joint::Neck],
            vec![
                (spine_z, 0.03 * k),
                (chest_z, 0.04 * k),
                (neck_z, 0.015 * k),
            ],
        ),
    }
}

/// Pelvis and buttocks, crotch to waist. Its widest ring is exactly the hip breadth.
fn pelvis(p: &Proportions) -> Piece {
    let k = p.body_scale_m;
    let (hb, hd) = (0.5 * p.hip_breadth_m, 0.5 * p.hip_depth_m);
    let (wb, wd) = (0.5 * p.waist_breadth_m, 0.5 * p.waist_depth_m);
    // The buttocks sit behind the hip joints.
    let back = Vec3::X * (-0.08 * hd);
    let stations = vec![
        Station::new(p.z(CROTCH), 0.62 * hb, 0.75 * hd, 0).shifted(back),
        Station::new(p.z(0.500), 0.93 * hb, 0.97 * hd, 4).shifted(back),
        Station::new(p.z(0.520), hb, hd, 3).shifted(back),
        // Capped at the hip breadth so that a very heavy waist cannot exceed the hips.
        Station::new(p.z(0.560), lerp(hb, wb, 0.45).min(hb), lerp(hd, wd, 0.5), 4),
        Station::new(p.z(0.605), (1.02 * wb).min(hb), wd, 4),
    ];
    let spine_z = joint(p, Joint::Spine).z;
    Piece {
        part: BodyPart::Pelvis,
        loft: upright(p, stations, (0.012 * k, 0.01 * k), 24),
        chain: upright_chain(
            p,
            vec![Joint::Pelvis, Joint::Spine],
            vec![(spine_z, 0.03 * k)],
        ),
    }
}

/// A limb piece hanging straight down from `top`.
fn hanging(
    top: Vec3,
    u: Vec3,
    stations: Vec<Station>,
    caps_m: (f32, f32),
    ring_vertices: usize,
) -> Loft {
    Loft {
        origin: top,
        axis: -Vec3::Z,
        u,
        stations,
        start_cap_m: caps_m.0,
        end_cap_m: caps_m.1,
        cap_rings: 3,
        ring_vertices,
        exponent: 2.0,
    }
}

fn hanging_chain(top: Vec3, joints: Vec<Joint>, transitions: Vec<(f32, f32)>) -> Chain {
    Chain {
        origin: top,
        axis: -Vec3::Z,
        joints,
        transitions,
    }
}

/// Upper arm, forearm and hand of one side, hanging straight down.
fn arm(p: &Proportions, side: &Side) -> [Piece; 3] {
    let shoulder = joint(p, side.shoulder);
    let elbow = joint(p, side.elbow);
    let wrist = joint(p, side.wrist);
    let upper_len = shoulder.z - elbow.z;
    let fore_len = elbow.z - wrist.z;
    let (r_d, r_ua, r_el, r_fa, r_w) = (
        p.deltoid_radius_m,
        p.upper_arm_radius_m,
        p.elbow_radius_m,
        p.forearm_radius_m,
        p.wrist_radius_m,
    );
    let upper = Piece {
        part: side.upper_arm,
        loft: hanging(
            shoulder,
            Vec3::Y,
            vec![
                Station::new(0.0, r_d, r_d, 0),
                Station::new(0.25 * upper_len, 0.96 * r_d, 0.93 * r_d, 3),
                Station::new(0.6 * upper_len, r_ua, 0.95 * r_ua, 4),
                Station::new(upper_len, 1.05 * r_el, r_el, 5),
            ],
            (0.9 * r_d, 0.8 * r_el),
            16,
        ),
        // The top of the deltoid blends into the chest so that raising the arm stretches the shoulder.
        chain: hanging_chain(
            shoulder,
            vec![Joint::Chest, side.shoulder, side.elbow],
            vec![(-0.6 * r_d, 0.5 * r_d), (upper_len, 0.7 * r_el)],
        ),
    };
    // Palms face the thighs at rest, so the forearm and wrist are wider front to back (x).
    let forearm = Piece {
        part: side.lower_arm,
        loft: hanging(
            elbow,
            Vec3::Y,
            vec![
                Station::new(0.0, r_el, r_el, 0),
                Station::new(0.22 * fore_len, 0.92 * r_fa, 1.06 * r_fa, 3),
                Station::new(0.9 * fore_len, 0.8 * r_w, 1.2 * r_w, 6),
                Station::new(fore_len, 0.8 * r_w, 1.2 * r_w, 1),
            ],
            (0.8 * r_el, 0.6 * r_w),
            16,
        ),
        chain: hanging_chain(
            elbow,
            vec![side.shoulder, side.elbow, side.wrist],
            vec![(0.0, 0.7 * r_el), (fore_len, 0.6 * r_w)],
        ),
    };
    let hand_len = p.hand_length_m;
    let half_breadth = 0.5 * p.hand_breadth_m;
    let thickness = p.hand_thickness_m;
    // u = x (the hand's breadth faces forward at rest); v = −z × x = −y.
    let mut hand_loft = hanging(
        wrist,
        Vec3::X,
        vec![
            Station::new(0.0, 1.2 * r_w, 0.8 * r_w, 0),
            Station::new(0.25 * hand_len, 0.95 * half_breadth, 0.6 * thickness, 3),
            Station::new(KNUCKLES * hand_len, half_breadth, 0.5 * thickness, 2),
            Station::new(0.75 * hand_len, 0.85 * half_breadth, 0.4 * thickness, 3),
            Station::new(0.9 * hand_len, 0.7 * half_breadth, 0.33 * thickness, 2),
        ],
        (0.5 * r_w, 0.1 * hand_len),
        12,
    );
    hand_loft.exponent = 2.5;
    let hand = Piece {
        part: side.hand_part,
        loft: hand_loft,
        chain: hanging_chain(
            wrist,
            vec![side.elbow, side.wrist, side.hand],
            vec![(0.0, 0.6 * r_w), (KNUCKLES * hand_len, 0.08 * hand_len)],
        ),
    };
    [upper, forearm, hand]
}

/// Thigh, shank and foot of one side.
fn leg(p: &Proportions, side: &Side) -> [Piece; 3] {
    let k = p.body_scale_m;
    let hip = joint(p, side.hip);
    let knee = joint(p, side.knee);
    let ankle = joint(p, side.ankle);
    let thigh_len = hip.z - knee.z;
    let shank_len = knee.z - ankle.z;
    let (r_t, r_k, r_c, r_a) = (
        p.thigh_radius_m,
        p.knee_radius_m,
        p.calf_radius_m,
        p.ankle_radius_m,
    );
    // The top of the thigh is narrowed side to side so that it stays within the hip breadth.
    let r_top_y = (0.5 * p.hip_breadth_m - p.hip_half_spacing_m - 0.004).clamp(0.55 * r_t, r_t);
    let thigh = Piece {
        part: side.upper_leg,
        loft: hanging(
            hip,
            Vec3::Y,
            vec![
                Station::new(-0.035 * k, 0.95 * r_top_y, 0.9 * r_t, 0),
                Station::new(p.z(HIP) - p.z(CROTCH), r_top_y, r_t, 3),
                Station::new(
                    0.5 * thigh_len,
                    0.54 * (r_top_y + r_k),
                    0.54 * (r_t + r_k),
                    6,
                ),
                Station::new(thigh_len, 0.97 * r_k, 0.97 * r_k, 6),
            ],
            (0.02 * k, 0.7 * r_k),
            20,
        ),
        chain: hanging_chain(
            hip,
            vec![Joint::Pelvis, side.hip, side.knee],
            vec![(-0.025 * k, 0.02 * k), (thigh_len, 0.7 * r_k)],
        ),
    };
    let shank = Piece {
        part: side.lower_leg,
        loft: hanging(
            knee,
            Vec3::Y,
            vec![
                Station::new(0.0, 0.97 * r_k, 0.97 * r_k, 0),
                // The calf bulges backwards.
                Station::new(0.3 * shank_len, 0.9 * r_c, 1.05 * r_c, 5)
                    .shifted(Vec3::X * (-0.15 * r_c)),
                Station::new(0.85 * shank_len, r_a, r_a, 8),
                // The malleoli make the ankle wider than deep.
                Station::new(shank_len, 1.15 * r_a, r_a, 2),
            ],
            (0.6 * r_k, 0.8 * r_a),
            20,
        ),
        chain: hanging_chain(
            knee,
            vec![side.hip, side.knee, side.ankle],
            vec![(0.0, 0.7 * r_k), (shank_len, 0.6 * r_a)],
        ),
    };
    let foot_len = p.foot_length_m;
    let half_breadth = 0.5 * p.foot_breadth_m;
    let ankle_z = ankle.z;
    let heel = Vec3::new(ankle.x - HEEL_TO_ANKLE * foot_len, ankle.y, 0.0);
    let steps = [0, 3, 4, 4, 3, 2];
    let stations = FOOT_STATIONS
        .iter()
        .zip(steps)
        .map(|(&(s, b, h), steps)| {
            let half_height = 0.5 * h * ankle_z;
            // Centred half a section height up, so every section's bottom is on the floor.
            Station::new(s * foot_len, b * half_breadth, half_height, steps)
                .shifted(Vec3::Z * half_height)
        })
        .collect();
    let foot = Piece {
        part: side.foot,
        // Along +x, u = y, v = x × y = z.
        loft: Loft {
            origin: heel,
            axis: Vec3::X,
            u: Vec3::Y,
            stations,
            start_cap_m: FOOT_CAP * foot_len,
            end_cap_m: FOOT_CAP * foot_len,
            cap_rings: 3,
            ring_vertices: 16,
            exponent: 3.0,
        },
        chain: Chain {
            origin: heel,
            axis: Vec3::X,
            joints: vec![side.ankle, side.toe],
            transitions: vec![(HEEL_TO_BALL * foot_len, 0.05 * foot_len)],
        },
    };
    [thigh, shank, foot]
}

/// Unit vertex normals: the area-weighted mean of the adjacent face normals.
pub(crate) fn vertex_normals(positions: &[Vec3], triangles: &[[u32; 3]]) -> Vec<Vec3> {
    let mut normals = vec![Vec3::ZERO; positions.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| positions[i as usize]);
        // Unnormalised: its length is twice the triangle's area, which is the weighting wanted.
        let n = (b - a).cross(c - a);
        for &i in t {
            normals[i as usize] += n;
        }
    }
    normals
        .into_iter()
        .map(|n| n.try_normalize().unwrap_or(Vec3::Z))
        .collect()
}
