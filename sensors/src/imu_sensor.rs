//! An IMU through a run: its samples in order, up to the end of the scenario.

use bodyscan_human::Joint;
use bodyscan_sim::time::{SimDuration, SimTime};
use bodyscan_sim::world::{Person, PersonId, World};

use crate::imu::{ImuSample, SegmentImu};

/// An IMU through a run.
pub struct ImuSensor<'w> {
    name: &'w str,
    person_id: PersonId,
    person: &'w Person,
    imu: SegmentImu,
    duration_nanos: SimDuration,
}

/// One IMU sample.
pub struct ImuCapture<'w> {
    /// IMU name (its frame id).
    pub sensor: &'w str,
    /// Id of the person wearing it.
    pub person_id: PersonId,
    /// The segment: the joint that turns it.
    pub segment: Joint,
    /// The sample.
    pub sample: ImuSample,
}

impl<'w> ImuSensor<'w> {
    /// `imu` named `name`, on its person of `world`, sampling up to and including `duration_nanos`.
    pub fn new(
        name: &'w str,
        imu: SegmentImu,
        world: &'w World,
        duration_nanos: SimDuration,
    ) -> ImuSensor<'w> {
        let person = &world.people[imu.person()];
        ImuSensor {
            name,
            person_id: person.id,
            person,
            imu,
            duration_nanos,
        }
    }

    /// Time of the next sample, if it is within the run.
    pub(crate) fn next_capture(&self) -> Option<SimTime> {
        Some(self.imu.next_time()).filter(|&t| t <= SimTime::START + self.duration_nanos)
    }

    /// Takes the next sample.
    pub(crate) fn capture(&mut self) -> ImuCapture<'w> {
        ImuCapture {
            sensor: self.name,
            person_id: self.person_id,
            segment: self.imu.joint(),
            sample: self.imu.sample(self.person),
        }
    }
}
