//! One clock for every sensor: captures of all sensors in time order.
//!
//! The [`Scheduler`] always makes the capture that starts first; at equal start times the sensor listed
//! first goes first, so the order — and with it every output byte — depends only on the scenario. A capture
//! that yields several products (a pan scan and the swing it ends) hands them out one by one.

use std::collections::VecDeque;

use bodyscan_sim::world::World;

use crate::sensor::{Capture, Sensor};

/// The sensors of a run and the captures they have made so far.
pub struct Scheduler<'w> {
    world: &'w World,
    sensors: Vec<Sensor<'w>>,
    pending: VecDeque<Capture<'w>>,
}

impl<'w> Scheduler<'w> {
    /// Schedules `sensors` (their order breaks ties between equal start times) in `world`.
    pub fn new(world: &'w World, sensors: Vec<Sensor<'w>>) -> Scheduler<'w> {
        Scheduler {
            world,
            sensors,
            pending: VecDeque::new(),
        }
    }

    /// Captures a progress bar counts for the whole run ([`Sensor::progress_units`]).
    pub fn progress_units(&self) -> u64 {
        self.sensors.iter().map(Sensor::progress_units).sum()
    }

    /// The next product in time order; `None` when every sensor is done.
    pub fn next_capture(&mut self) -> Option<Capture<'w>> {
        if let Some(capture) = self.pending.pop_front() {
            return Some(capture);
        }
        let (_, first) = self
            .sensors
            .iter()
            .enumerate()
            .filter_map(|(i, s)| Some((s.next_capture()?, i)))
            .min()?;
        self.pending.extend(self.sensors[first].capture(self.world));
        self.pending.pop_front()
    }

    /// Whether some product is still to come.
    pub fn unfinished(&self) -> bool {
        !self.pending.is_empty() || self.sensors.iter().any(|s| s.next_capture().is_some())
    }

    /// What is still held when the run stops (early or at its end): pending products, then each sensor's
    /// unfinished work ([`Sensor::finish`]), in sensor order.
    pub fn finish(&mut self) -> Vec<Capture<'w>> {
        let mut out: Vec<Capture<'w>> = self.pending.drain(..).collect();
        for sensor in &mut self.sensors {
            out.extend(sensor.finish());
        }
        out
    }
}
