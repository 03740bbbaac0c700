//! The joints of the body skeleton and the body parts its skin is labelled with.

/// A joint of the body skeleton.
///
/// Every joint's rest frame is axis-aligned with the body frame (metres, origin on the floor midway
/// between the feet, +x forward, +y the person's left, +z up); only its rest position differs
/// (`BodyModel::rest_joints`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Joint {
    /// Root, at the lumbosacral level just above the hip joint centres.
    Pelvis,
    /// Lumbar spine, at waist height.
    Spine,
    /// Thoracic spine, at chest (nipple) height.
    Chest,
    /// Base of the neck (C7).
    Neck,
    /// Skull base (atlanto-occipital joint).
    Head,
    /// Left glenohumeral joint.
    LeftShoulder,
    /// Left elbow.
    LeftElbow,
    /// Left wrist.
    LeftWrist,
    /// Left knuckles (metacarpophalangeal joints); bends the fingers.
    LeftHand,
    /// Right glenohumeral joint.
    RightShoulder,
    /// Right elbow.
    RightElbow,
    /// Right wrist.
    RightWrist,
    /// Right knuckles; bends the fingers.
    RightHand,
    /// Left hip joint centre.
    LeftHip,
    /// Left knee.
    LeftKnee,
    /// Left ankle.
    LeftAnkle,
    /// Ball of the left foot; bends the toes.
    LeftToe,
    /// Right hip joint centre.
    RightHip,
    /// Right knee.
    RightKnee,
    /// Right ankle.
    RightAnkle,
    /// Ball of the right foot; bends the toes.
    RightToe,
}

impl Joint {
    /// Number of joints.
    pub const COUNT: usize = 21;

    /// Every joint in index order; a parent always comes before its children, so one pass over `ALL`
    /// is a valid forward-kinematics order.
    pub const ALL: [Joint; Joint::COUNT] = [
        Joint::Pelvis,
        Joint::Spine,
        Joint::Chest,
        Joint::Neck,
        Joint::Head,
        Joint::LeftShoulder,
        Joint::LeftElbow,
        Joint::LeftWrist,
        Joint::LeftHand,
        Joint::RightShoulder,
        Joint::RightElbow,
        Joint::RightWrist,
        Joint::RightHand,
        Joint::LeftHip,
        Joint::LeftKnee,
        Joint::LeftAnkle,
        Joint::LeftToe,
        Joint::RightHip,
        Joint::RightKnee,
        Joint::RightAnkle,
        Joint::RightToe,
    ];

    /// Index into per-joint arrays (`Joint::ALL[j.index()] == j`).
    #[inline]
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The joint this one hangs from; `None` for the root (`Pelvis`).
    pub const fn parent(self) -> Option<Joint> {
        use Joint::*;
        match self {
            Pelvis => None,
            Spine => Some(Pelvis),
            Chest => Some(Spine),
            Neck => Some(Chest),
            Head => Some(Neck),
            LeftShoulder | RightShoulder => Some(Chest),
            LeftElbow => Some(LeftShoulder),
            LeftWrist => Some(LeftElbow),
            LeftHand => Some(LeftWrist),
            RightElbow => Some(RightShoulder),
            RightWrist => Some(RightElbow),
            RightHand => Some(RightWrist),
            LeftHip | RightHip => Some(Pelvis),
            LeftKnee => Some(LeftHip),
            LeftAnkle => Some(LeftKnee),
            LeftToe => Some(LeftAnkle),
            RightKnee => Some(RightHip),
            RightAnkle => Some(RightKnee),
            RightToe => Some(RightAnkle),
        }
    }

    /// Label name, snake_case (e.g. `"left_elbow"`).
    pub const fn name(self) -> &'static str {
        use Joint::*;
        match self {
            Pelvis => "pelvis",
            Spine => "spine",
            Chest => "chest",
            Neck => "neck",
            Head => "head",
            LeftShoulder => "left_shoulder",
            LeftElbow => "left_elbow",
            LeftWrist => "left_wrist",
            LeftHand => "left_hand",
            RightShoulder => "right_shoulder",
            RightElbow => "right_elbow",
            RightWrist => "right_wrist",
            RightHand => "right_hand",
            LeftHip => "left_hip",
            LeftKnee => "left_knee",
            LeftAnkle => "left_ankle",
            LeftToe => "left_toe",
            RightHip => "right_hip",
            RightKnee => "right_knee",
            RightAnkle => "right_ankle",
            RightToe => "right_toe",
        }
    }

    /// The same joint on the other side of the body; midline joints map to themselves.
    pub const fn mirrored(self) -> Joint {
        use Joint::*;
        match self {
            Pelvis | Spine | Chest | Neck | Head => self,
            LeftShoulder => RightShoulder,
            LeftElbow => RightElbow,
            LeftWrist => RightWrist,
            LeftHand => RightHand,
            RightShoulder => LeftShoulder,
            RightElbow => LeftElbow,
            RightWrist => LeftWrist,
            RightHand => LeftHand,
            LeftHip => RightHip,
            LeftKnee => RightKnee,
            LeftAnkle => RightAnkle,
            LeftToe => RightToe,
            RightHip => LeftHip,
            RightKnee => LeftKnee,
            RightAnkle => LeftAnkle,
            RightToe => LeftToe,
        }
    }
}

/// A labelled region of a person: ids 1..=16 are the skin's parts, 17..=21 what is worn or carried
/// (`crate::Looks`); 0 is reserved for the background and is not a part.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u16)]
pub enum BodyPart {
    /// Head, chin to vertex.
    Head = 1,
    /// Neck.
    Neck,
    /// Torso from the waist to the shoulders.
    Torso,
    /// Pelvis and buttocks, crotch to waist.
    Pelvis,
    /// Left arm, shoulder to elbow.
    LeftUpperArm,
    /// Left forearm, elbow to wrist.
    LeftLowerArm,
    /// Left hand.
    LeftHand,
    /// Right arm, shoulder to elbow.
    RightUpperArm,
    /// Right forearm, elbow to wrist.
    RightLowerArm,
    /// Right hand.
    RightHand,
    /// Left thigh, hip to knee.
    LeftUpperLeg,
    /// Left shank, knee to ankle.
    LeftLowerLeg,
    /// Left foot.
    LeftFoot,
    /// Right thigh, hip to knee.
    RightUpperLeg,
    /// Right shank, knee to ankle.
    RightLowerLeg,
    /// Right foot.
    RightFoot,
    /// Hair volume over the head.
    Hair,
    /// A skirt or dress.
    Skirt,
    /// A coat, sleeves included.
    Coat,
    /// A backpack.
    Backpack,
    /// A shoulder bag.
    Bag,
}

impl BodyPart {
    /// Number of the skin's parts.
    pub const COUNT: usize = 16;

    /// What is worn or carried, ids 17..=21.
    pub const WORN: [BodyPart; 5] = [
        BodyPart::Hair,
        BodyPart::Skirt,
        BodyPart::Coat,
        BodyPart::Backpack,
        BodyPart::Bag,
    ];

    /// Largest part id.
    pub const MAX_ID: u16 = BodyPart::Bag as u16;

    /// Every part of the skin in id order (`ALL[i].id() == i + 1`).
    pub const ALL: [BodyPart; BodyPart::COUNT] = [
        BodyPart::Head,
        BodyPart::Neck,
        BodyPart::Torso,
        BodyPart::Pelvis,
        BodyPart::LeftUpperArm,
        BodyPart::LeftLowerArm,
        BodyPart::LeftHand,
        BodyPart::RightUpperArm,
        BodyPart::RightLowerArm,
        BodyPart::RightHand,
        BodyPart::LeftUpperLeg,
        BodyPart::LeftLowerLeg,
        BodyPart::LeftFoot,
        BodyPart::RightUpperLeg,
        BodyPart::RightLowerLeg,
        BodyPart::RightFoot,
    ];

    /// Label id, 1..=21.
    #[inline]
    pub const fn id(self) -> u16 {
        self as u16
    }

    /// The part with label id `id`; `None` for 0 (background) and anything above [`BodyPart::MAX_ID`].
    pub fn from_id(id: u16) -> Option<BodyPart> {
        let index = usize::from(id).wrapping_sub(1);
        BodyPart::ALL
            .get(index)
            .or_else(|| BodyPart::WORN.get(index.wrapping_sub(BodyPart::COUNT)))
            .copied()
    }

    /// Label name, snake_case (e.g. `"left_lower_arm"`).
    pub const fn name(self) -> &'static str {
        use BodyPart::*;
        match self {
            Head => "head",
            Neck => "neck",
            Torso => "torso",
            Pelvis => "pelvis",
            LeftUpperArm => "left_upper_arm",
            LeftLowerArm => "left_lower_arm",
            LeftHand => "left_hand",
            RightUpperArm => "right_upper_arm",
            RightLowerArm => "right_lower_arm",
            RightHand => "right_hand",
            LeftUpperLeg => "left_upper_leg",
            LeftLowerLeg => "left_lower_leg",
            LeftFoot => "left_foot",
            RightUpperLeg => "right_upper_leg",
            RightLowerLeg => "right_lower_leg",
            RightFoot => "right_foot",
            Hair => "hair",
            Skirt => "skirt",
            Coat => "coat",
            Backpack => "backpack",
            Bag => "bag",
        }
    }
}
