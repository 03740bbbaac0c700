//! A rotating multi-beam LiDAR as a pure function of time: which way each laser points and from where,
//! at any instant.
//!
//! Sensor frame: REP-103, x forward, y left, z up, metres. The head angle ψ is measured counter-clockwise
//! from +x about +z. Every sweep starts and ends with the head pointing backwards (ψ = π, the sensor's −x),
//! so whatever stands in front of the sensor is seen in the middle of a sweep, never split across two.
//! Sweep `k` covers `[k / rate, (k + 1) / rate)`; column `c` of it starts at `k / rate + c / (rate · columns)`
//! and laser `i` of the column fires `firing_offset_i` later, with the head at its angle at that instant.

use glam::Vec3;

use crate::profile::{Laser, ProfileError, RotatingLidarProfile, Spin};
use bodyscan_sim::time::{SimDuration, SimTime, NANOS_PER_SECOND};

/// How this run uses the sensor.
#[derive(Clone, Debug, PartialEq)]
pub struct LidarSettings {
    /// Rotation rate, Hz; one of the profile's rates.
    pub rate_hz: f64,
    /// Columns per revolution; `None` = what the rate gives (or the profile's default mode).
    pub columns: Option<u32>,
    /// Range noise and dropout on (`false` gives exact, quantised ranges).
    pub noise: bool,
}

/// A rotating LiDAR: profile + settings, with the derived timing.
#[derive(Clone, Debug)]
pub struct RotatingLidar {
    profile: RotatingLidarProfile,
    lasers: Vec<Laser>,
    rate_hz: f64,
    columns: u32,
    noise: bool,
    max_abs_azimuth_offset_rad: f32,
}

impl RotatingLidar {
    /// Checks the settings against the profile.
    pub fn new(
        profile: RotatingLidarProfile,
        settings: &LidarSettings,
    ) -> Result<RotatingLidar, ProfileError> {
        let invalid = |message: String| ProfileError::Invalid {
            origin: profile.name.clone(),
            message,
        };
        if !profile
            .rates_hz
            .iter()
            .any(|&r| (r - settings.rate_hz).abs() < 1e-9)
        {
            return Err(invalid(format!(
                "rate {} Hz is not one of this sensor's rates {:?}",
                settings.rate_hz, profile.rates_hz
            )));
        }
        // Profiles read from TOML are checked for these; one built in code may not be, and a sensor
        // without a laser or a column would have nothing to index.
        if profile.elevation_deg.is_empty() {
            return Err(invalid(
                "elevation_deg lists no laser; give at least one elevation".into(),
            ));
        }
        if profile.firing_cycle_us.is_none()
            && profile
                .columns_per_revolution
                .as_ref()
                .is_some_and(|c| c.is_empty() || c.contains(&0))
        {
            return Err(invalid(
                "columns_per_revolution must list column counts > 0".into(),
            ));
        }
        let columns = match (settings.columns, &profile.columns_per_revolution) {
            (None, _) => profile.default_columns(settings.rate_hz),
            (Some(c), Some(allowed)) if allowed.contains(&c) => c,
            (Some(c), Some(allowed)) => {
                return Err(invalid(format!(
                    "{c} columns per revolution is not one of this sensor's modes {allowed:?}"
                )))
            }
            (Some(c), None) if (1..=100_000).contains(&c) => c,
            (Some(c), None) => {
                return Err(invalid(format!(
                    "{c} columns per revolution is out of range 1..=100000"
                )))
            }
        };
        let lasers = profile.lasers();
        let column_nanos = NANOS_PER_SECOND as f64 / (settings.rate_hz * columns as f64);
        let last_fire = lasers
            .iter()
            .map(|l| l.firing_offset_nanos.as_nanos())
            .max()
            .unwrap_or(0);
        if last_fire as f64 >= column_nanos {
            return Err(invalid(format!(
                "{columns} columns at {} Hz leave {column_nanos:.0} ns per column, less than the lasers' firing sequence ({last_fire} ns)",
                settings.rate_hz
            )));
        }
        let max_abs_azimuth_offset_rad = lasers
            .iter()
            .map(|l| l.azimuth_offset_rad.abs())
            .fold(0.0, f32::max);
        let lidar = RotatingLidar {
            profile,
            lasers,
            rate_hz: settings.rate_hz,
            columns,
            noise: settings.noise,
            max_abs_azimuth_offset_rad,
        };
        if let (true, Some([from, to])) = (
            lidar.columns_in_view().is_empty(),
            lidar.profile.field_of_view_deg,
        ) {
            let step = 360.0 / columns as f64;
            return Err(ProfileError::Invalid {
                origin: lidar.profile.name.clone(),
                message: format!(
                    "field_of_view_deg [{from}, {to}] holds no column: at {columns} columns per revolution the \
                     columns are {step:.4}° apart; widen field_of_view_deg to span at least one column \
                     (more than {step:.4}°) or use more columns per revolution"
                ),
            });
        }
        Ok(lidar)
    }

    /// The hardware description.
    pub fn profile(&self) -> &RotatingLidarProfile {
        &self.profile
    }

    /// Lasers in firing order.
    pub fn lasers(&self) -> &[Laser] {
        &self.lasers
    }

    /// Rings (rows of the organised cloud).
    pub fn rings(&self) -> usize {
        self.lasers.len()
    }

    /// Columns per revolution.
    pub fn columns(&self) -> usize {
        self.columns as usize
    }

    /// The columns the sensor reports, in firing order: all of them, or those whose head angle at their
    /// start lies in the profile's field of view (within a thousandth of a step, so a table's end steps
    /// count).
    pub fn columns_in_view(&self) -> Vec<usize> {
        match self.profile.field_of_view_deg {
            None => (0..self.columns()).collect(),
            Some([from, to]) => {
                let slack = 1e-3 * std::f32::consts::TAU / self.columns as f32;
                let (lo, hi) = (from.to_radians() - slack, to.to_radians() + slack);
                (0..self.columns())
                    .filter(|&c| {
                        (lo..=hi).contains(&self.head_angle_in_sweep(self.column_offset(c)))
                    })
                    .collect()
            }
        }
    }

    /// Rotation rate, Hz.
    pub fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    /// Whether noise and dropout are applied.
    pub fn noise(&self) -> bool {
        self.noise
    }

    /// Largest |azimuth offset| of any laser, radians.
    pub fn max_abs_azimuth_offset_rad(&self) -> f32 {
        self.max_abs_azimuth_offset_rad
    }

    /// Start of sweep `sweep`.
    pub fn sweep_start(&self, sweep: u64) -> SimTime {
        SimTime::from_nanos((sweep as f64 * NANOS_PER_SECOND as f64 / self.rate_hz).round() as u64)
    }

    /// Number of whole sweeps that start and end within `[0, duration]`.
    pub fn sweeps_in(&self, duration: SimDuration) -> u64 {
        let end = SimTime::START + duration;
        let mut n =
            (duration.as_nanos() as f64 * self.rate_hz / NANOS_PER_SECOND as f64).floor() as u64;
        while n > 0 && self.sweep_start(n) > end {
            n -= 1;
        }
        n
    }

    /// Start time of column `column` of sweep `sweep`.
    pub fn column_start(&self, sweep: u64, column: usize) -> SimTime {
        self.sweep_start(sweep) + self.column_offset(column)
    }

    /// Start of column `column` after its sweep's start, nanoseconds. The same in every sweep, so a static
    /// sensor casts bit-identical rays sweep after sweep.
    pub fn column_offset(&self, column: usize) -> SimDuration {
        SimDuration::from_nanos(
            (column as f64 * NANOS_PER_SECOND as f64 / (self.rate_hz * self.columns as f64)).round()
                as u64,
        )
    }

    /// The sweep that `t_nanos` falls in.
    pub fn sweep_at(&self, t_nanos: SimTime) -> u64 {
        let mut k =
            (t_nanos.as_nanos() as f64 * self.rate_hz / NANOS_PER_SECOND as f64).floor() as u64;
        while k > 0 && self.sweep_start(k) > t_nanos {
            k -= 1;
        }
        while self.sweep_start(k + 1) <= t_nanos {
            k += 1;
        }
        k
    }

    /// Head angle ψ at `t_nanos`, radians counter-clockwise from the sensor's +x, in (−π, π].
    pub fn head_angle_rad(&self, t_nanos: SimTime) -> f32 {
        self.head_angle_in_sweep(t_nanos - self.sweep_start(self.sweep_at(t_nanos)))
    }

    /// +1 for a head that turns counter-clockwise (seen from above), −1 for clockwise.
    fn spin_sign(&self) -> f64 {
        match self.profile.spin {
            Spin::Clockwise => -1.0,
            Spin::CounterClockwise => 1.0,
        }
    }

    /// The (fractional) column of a revolution, in `[0, columns)`, at whose start the head points at
    /// `azimuth_rad` (sensor frame, counter-clockwise from +x).
    pub fn column_facing(&self, azimuth_rad: f32) -> f64 {
        let column_rad = std::f64::consts::TAU / self.columns as f64;
        (self.spin_sign() * (azimuth_rad as f64 - std::f64::consts::PI) / column_rad)
            .rem_euclid(self.columns as f64)
    }

    /// Head angle ψ at the start of column `column` counted from a revolution's start, radians in (−π, π];
    /// `column` may be negative or past the revolution's end (the head keeps turning).
    #[inline]
    pub fn head_angle_at_column(&self, column: i64) -> f32 {
        let column_rad = std::f64::consts::TAU / self.columns as f64;
        bodyscan_sim::geometry::wrap_angle(
            (std::f64::consts::PI + self.spin_sign() * column_rad * column as f64) as f32,
        )
    }

    /// How far the head turns in `after`, radians, signed (counter-clockwise positive).
    pub fn head_turn_rad(&self, after: SimDuration) -> f64 {
        self.spin_sign() * std::f64::consts::TAU * after.as_secs_f64() * self.rate_hz
    }

    /// Head angle ψ `offset_nanos` after a sweep's start (every sweep starts facing −x).
    #[inline]
    pub fn head_angle_in_sweep(&self, offset_nanos: SimDuration) -> f32 {
        let revs = offset_nanos.as_nanos() as f64 * self.rate_hz / NANOS_PER_SECOND as f64;
        let a = std::f64::consts::PI + self.spin_sign() * revs * std::f64::consts::TAU;
        bodyscan_sim::geometry::wrap_angle(a as f32)
    }

    /// Latest firing offset of any laser after its column's start, nanoseconds.
    pub fn max_firing_offset_nanos(&self) -> SimDuration {
        self.lasers
            .iter()
            .map(|l| l.firing_offset_nanos)
            .max()
            .unwrap_or(SimDuration::ZERO)
    }

    /// The instant within sweep `sweep` at which the head points at `azimuth_rad` (sensor frame,
    /// counter-clockwise from +x): when the sweep passes over something in that direction.
    pub fn time_facing(&self, sweep: u64, azimuth_rad: f32) -> SimTime {
        use std::f64::consts::{PI, TAU};
        // Head angle at fraction f of the sweep: π − 2πf (clockwise) or π + 2πf, so f follows directly.
        let a = azimuth_rad as f64;
        let f = match self.profile.spin {
            Spin::Clockwise => (PI - a) / TAU,
            Spin::CounterClockwise => (a - PI) / TAU,
        }
        .rem_euclid(1.0);
        let start = self.sweep_start(sweep);
        let length = self.sweep_start(sweep + 1) - start;
        start
            + SimDuration::from_nanos(
                ((f * length.as_nanos() as f64).round() as u64)
                    .min(length.as_nanos().saturating_sub(1)),
            )
    }

    /// Origin and unit direction of `laser` when the head is at `head_angle_rad`, sensor frame.
    #[inline]
    pub fn beam(&self, laser: &Laser, head_angle_rad: f32) -> (Vec3, Vec3) {
        let azimuth = head_angle_rad + laser.azimuth_offset_rad;
        let (sin_a, cos_a) = azimuth.sin_cos();
        let (sin_e, cos_e) = laser.elevation_sin_cos;
        let r = self.profile.beam_origin_radius_m;
        let (x, y) = if r == 0.0 {
            (0.0, 0.0)
        } else {
            let (sin_h, cos_h) = head_angle_rad.sin_cos();
            (r * cos_h, r * sin_h)
        };
        let origin = Vec3::new(x, y, self.profile.lidar_frame_z_m + laser.vertical_offset_m);
        (origin, Vec3::new(cos_e * cos_a, cos_e * sin_a, sin_e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::profile::BuiltInProfile;

    #[test]
    fn a_field_of_view_without_a_column_is_a_profile_error() {
        // The UTM-30LX's columns are 0.25° apart: [0.1°, 0.2°] holds none.
        let text = include_str!("../../assets/sensors/hokuyo_utm30lx.toml")
            .replace("[-135.0, 135.0]", "[0.1, 0.2]");
        let profile = RotatingLidarProfile::from_toml(&text, "narrow.toml").unwrap();
        let settings = LidarSettings {
            rate_hz: 40.0,
            columns: None,
            noise: false,
        };
        let message = RotatingLidar::new(profile.clone(), &settings)
            .expect_err("no column in view")
            .to_string();
        assert!(message.contains("field_of_view_deg"), "{message}");
        assert!(message.contains("holds no column"), "{message}");
        // One column step wide is enough.
        let mut wide = profile;
        wide.field_of_view_deg = Some([0.1, 0.4]);
        assert_eq!(
            RotatingLidar::new(wide, &settings)
                .unwrap()
                .columns_in_view()
                .len(),
            1
        );
    }

    #[test]
    fn a_profile_without_lasers_or_columns_is_an_error() {
        let settings = LidarSettings {
            rate_hz: 10.0,
            columns: None,
            noise: false,
        };
        let mut no_lasers = RotatingLidarProfile::built_in("ouster_os0_32").unwrap();
        no_lasers.elevation_deg.clear();
        assert!(RotatingLidar::new(no_lasers, &settings).is_err());
        let mut no_columns = RotatingLidarProfile::built_in("ouster_os0_32").unwrap();
        no_columns.columns_per_revolution = Some(Vec::new());
        assert!(RotatingLidar::new(no_columns, &settings).is_err());
    }

    fn lidar(name: &str, rate_hz: f64) -> RotatingLidar {
        RotatingLidar::new(
            RotatingLidarProfile::built_in(name).unwrap(),
            &LidarSettings {
                rate_hz,
                columns: None,
                noise: false,
            },
        )
        .unwrap()
    }

    #[test]
    fn beams_come_out_at_table_elevations() {
        for name in RotatingLidarProfile::built_in_names() {
            let rate = RotatingLidarProfile::built_in(name).unwrap().rates_hz[0];
            let l = lidar(name, rate);
            let table = &l.profile().elevation_deg;
            for laser in l.lasers() {
                for head in [-3.0f32, -1.0, 0.0, 0.5, 2.9] {
                    let (_, d) = l.beam(laser, head);
                    assert!((d.length() - 1.0).abs() < 1e-6);
                    let elevation_deg = d.z.asin().to_degrees();
                    assert!(
                        (elevation_deg - table[laser.id]).abs() < 1e-3,
                        "{name} laser {}: {elevation_deg} vs {}",
                        laser.id,
                        table[laser.id]
                    );
                }
            }
            // Rings are ordered by elevation.
            let mut by_ring = l.lasers().to_vec();
            by_ring.sort_by_key(|x| x.ring);
            assert!(by_ring
                .windows(2)
                .all(|w| w[0].elevation_rad <= w[1].elevation_rad));
        }
    }

    #[test]
    fn head_turns_once_per_sweep_clockwise_from_behind() {
        let l = lidar("velodyne_hdl32e", 10.0);
        assert_eq!(l.columns(), 2170);
        assert_eq!(l.sweep_start(3), SimTime::from_nanos(300_000_000));
        assert!(
            (l.head_angle_rad(SimTime::from_nanos(0)).abs() - std::f32::consts::PI).abs() < 1e-6
        );
        // A quarter revolution later, clockwise from −x is +y.
        let a = l.head_angle_rad(SimTime::from_nanos(25_000_000));
        assert!((a - std::f32::consts::FRAC_PI_2).abs() < 1e-5, "{a}");
        // Mid sweep it faces forward.
        assert!(l.head_angle_rad(SimTime::from_nanos(50_000_000)).abs() < 1e-5);
        // Column spacing: the head turns 360°/columns between column starts.
        let step =
            l.head_angle_rad(l.column_start(0, 100)) - l.head_angle_rad(l.column_start(0, 101));
        assert!((step.to_degrees() - 360.0 / 2170.0).abs() < 1e-3);
        assert_eq!(l.sweeps_in(SimDuration::from_nanos(2_000_000_000)), 20);
        assert_eq!(l.column_start(1, 0), l.sweep_start(1));
    }

    #[test]
    fn ouster_beams_start_off_axis() {
        let l = lidar("ouster_os0_32", 10.0);
        let (o, _) = l.beam(&l.lasers()[0], 0.0);
        assert!((o.x - 0.02767).abs() < 1e-6 && (o.z - 0.03618).abs() < 1e-6);
        assert!((l.max_abs_azimuth_offset_rad().to_degrees() - 4.48).abs() < 1e-4);
    }

    #[test]
    fn settings_are_checked_against_the_profile() {
        let p = RotatingLidarProfile::built_in("ouster_os0_32").unwrap();
        let bad = LidarSettings {
            rate_hz: 15.0,
            columns: None,
            noise: false,
        };
        assert!(RotatingLidar::new(p.clone(), &bad)
            .unwrap_err()
            .to_string()
            .contains("15"));
        let bad_cols = LidarSettings {
            rate_hz: 10.0,
            columns: Some(1000),
            noise: false,
        };
        assert!(RotatingLidar::new(p, &bad_cols).is_err());
    }
}
