//! Sensor profiles: what a piece of hardware is (beam tables, timing, range limits, noise), read from the
//! TOML files in `assets/sensors/`. Profiles are data; run settings (rate, noise on/off) live elsewhere.

use bodyscan_sim::time::SimDuration;
use serde::Deserialize;

/// Direction the head spins, seen from above (+z of the sensor frame).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Spin {
    /// Azimuth decreases with time (Velodyne, Ouster, RoboSense).
    Clockwise,
    /// Azimuth increases with time.
    CounterClockwise,
}

/// A rotating multi-beam LiDAR as the hardware is. Angles in degrees here because the tables are published
/// in degrees; [`RotatingLidarProfile::lasers`] gives them in radians.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RotatingLidarProfile {
    /// Key used in scenarios, e.g. `velodyne_hdl32e`.
    pub name: String,
    /// Maker and model.
    pub model: String,
    /// Spin direction.
    pub spin: Spin,
    /// Allowed rotation rates, Hz.
    pub rates_hz: Vec<f64>,
    /// Time between consecutive columns (firing cycles), µs. The columns per revolution follow from the
    /// rate. Exactly one of this and `columns_per_revolution` is given.
    #[serde(default)]
    pub firing_cycle_us: Option<f64>,
    /// Allowed fixed column counts per revolution (sensors that lock columns to the encoder, like Ouster).
    #[serde(default)]
    pub columns_per_revolution: Option<Vec<u32>>,
    /// Closest range that returns, metres.
    pub min_range_m: f32,
    /// Farthest range that returns, metres.
    pub max_range_m: f32,
    /// Range quantisation step, metres.
    pub range_resolution_m: f32,
    /// 1σ of Gaussian range noise, metres.
    pub range_noise_sigma_m: f32,
    /// Probability that a return is randomly lost.
    pub dropout_probability: f32,
    /// Distance of each beam's origin from the spin axis, metres.
    #[serde(default)]
    pub beam_origin_radius_m: f32,
    /// Height of the beams' frame above the sensor frame's origin, metres.
    #[serde(default)]
    pub lidar_frame_z_m: f32,
    /// Elevation of each laser in firing order, degrees (positive up).
    pub elevation_deg: Vec<f32>,
    /// Azimuth offset of each laser from the head's angle, degrees (positive counter-clockwise). Default 0.
    #[serde(default)]
    pub azimuth_offset_deg: Vec<f32>,
    /// Height offset of each laser's origin, metres. Default 0.
    #[serde(default)]
    pub vertical_offset_m: Vec<f32>,
    /// Firing time of each laser after its column's start, µs. Default 0 (all fire together).
    #[serde(default)]
    pub firing_offset_us: Vec<f64>,
    /// Azimuths the sensor reports, `[from, to]` degrees in the sensor frame (counter-clockwise from +x,
    /// within −180…180); default all round. A planar scanner's field of view (UTM-30LX: −135…135).
    #[serde(default)]
    pub field_of_view_deg: Option<[f32; 2]>,
}

/// One laser of a profile, SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Laser {
    /// Index in firing order.
    pub id: usize,
    /// Row in the organised cloud: 0 = lowest elevation.
    pub ring: u16,
    /// Elevation, radians.
    pub elevation_rad: f32,
    /// `(sin, cos)` of the elevation, kept because every ray needs them.
    pub elevation_sin_cos: (f32, f32),
    /// Azimuth offset from the head angle, radians, counter-clockwise positive.
    pub azimuth_offset_rad: f32,
    /// Height of the laser's origin in the beam frame, metres.
    pub vertical_offset_m: f32,
    /// Firing time after the column start, nanoseconds.
    pub firing_offset_nanos: SimDuration,
}

/// A profile that is not usable, with the reason.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    /// The TOML did not parse into a profile.
    #[error("sensor profile {origin}: {message}")]
    Parse {
        /// Where the profile came from (a file path or `built-in <name>`).
        origin: String,
        /// The TOML reader's message, with line and column.
        message: String,
    },
    /// A value is out of range or tables disagree.
    #[error("sensor profile {origin}: {message}")]
    Invalid {
        /// Where the profile came from.
        origin: String,
        /// What is wrong and what would fix it.
        message: String,
    },
    /// No built-in profile has that name.
    #[error("unknown sensor profile `{name}`; built-in profiles: {known}")]
    Unknown {
        /// The name asked for.
        name: String,
        /// Comma-separated built-in names.
        known: String,
    },
}

const BUILT_IN: [(&str, &str); 5] = [
    (
        "velodyne_hdl32e",
        include_str!("../../assets/sensors/velodyne_hdl32e.toml"),
    ),
    (
        "velodyne_vlp16",
        include_str!("../../assets/sensors/velodyne_vlp16.toml"),
    ),
    (
        "ouster_os0_32",
        include_str!("../../assets/sensors/ouster_os0_32.toml"),
    ),
    (
        "robosense_rs16",
        include_str!("../../assets/sensors/robosense_rs16.toml"),
    ),
    (
        "hokuyo_utm30lx",
        include_str!("../../assets/sensors/hokuyo_utm30lx.toml"),
    ),
];

impl BuiltInProfile for RotatingLidarProfile {
    const BUILT_IN: &'static [(&'static str, &'static str)] = &BUILT_IN;

    /// Parses and validates a profile; `origin` names it in errors.
    fn from_toml(text: &str, origin: &str) -> Result<RotatingLidarProfile, ProfileError> {
        let mut p: RotatingLidarProfile = parse_toml(text, origin)?;
        let invalid = |message: String| ProfileError::Invalid {
            origin: origin.to_string(),
            message,
        };
        let n = p.elevation_deg.len();
        if n == 0 || n > u16::MAX as usize {
            return Err(invalid("elevation_deg must list at least one laser".into()));
        }
        for (field, len) in [
            ("azimuth_offset_deg", p.azimuth_offset_deg.len()),
            ("vertical_offset_m", p.vertical_offset_m.len()),
            ("firing_offset_us", p.firing_offset_us.len()),
        ] {
            if len != 0 && len != n {
                return Err(invalid(format!(
                    "{field} has {len} entries but elevation_deg has {n}; give one per laser or leave it out"
                )));
            }
        }
        p.azimuth_offset_deg.resize(n, 0.0);
        p.vertical_offset_m.resize(n, 0.0);
        p.firing_offset_us.resize(n, 0.0);
        match (&p.firing_cycle_us, &p.columns_per_revolution) {
            (Some(c), None) if *c > 0.0 => {}
            (None, Some(cols)) if !cols.is_empty() && cols.iter().all(|&c| c > 0) => {}
            _ => return Err(invalid(
                "give exactly one of firing_cycle_us (> 0) and columns_per_revolution (non-empty)"
                    .into(),
            )),
        }
        if p.rates_hz.is_empty() || p.rates_hz.iter().any(|&r| !(r > 0.0 && r <= 100.0)) {
            return Err(invalid("rates_hz must list rates in (0, 100] Hz".into()));
        }
        if !(p.min_range_m >= 0.0 && p.max_range_m > p.min_range_m) {
            return Err(invalid("need 0 <= min_range_m < max_range_m".into()));
        }
        if !(p.range_resolution_m >= 0.0
            && p.range_noise_sigma_m >= 0.0
            && (0.0..1.0).contains(&p.dropout_probability))
        {
            return Err(invalid(
                "range_resolution_m and range_noise_sigma_m must be >= 0 and dropout_probability in [0, 1)"
                    .into(),
            ));
        }
        if let Some([from, to]) = p.field_of_view_deg {
            if !(-180.0..=180.0).contains(&from) || !(-180.0..=180.0).contains(&to) || from >= to {
                return Err(invalid(format!(
                    "field_of_view_deg [{from}, {to}] must satisfy −180 ≤ from < to ≤ 180"
                )));
            }
        }
        if let Some(cycle) = p.firing_cycle_us {
            let last = p.firing_offset_us.iter().cloned().fold(0.0, f64::max);
            if p.firing_offset_us.iter().any(|&o| o < 0.0) || last >= cycle {
                return Err(invalid(format!(
                    "firing offsets must lie in [0, firing_cycle_us = {cycle}) µs"
                )));
            }
        }
        Ok(p)
    }
}

/// A kind of profile (a LiDAR, a pan device, a camera, an IMU), read from TOML, with built-in profiles
/// compiled in from `assets/sensors/`.
pub trait BuiltInProfile: Sized {
    /// `(name, TOML text)` of each built-in profile.
    const BUILT_IN: &'static [(&'static str, &'static str)];

    /// Parses and validates a profile; `origin` names it in errors (a file path or `built-in <name>`).
    fn from_toml(text: &str, origin: &str) -> Result<Self, ProfileError>;

    /// Names of the built-in profiles.
    fn built_in_names() -> impl Iterator<Item = &'static str> {
        Self::BUILT_IN.iter().map(|(n, _)| *n)
    }

    /// A built-in profile by name.
    fn built_in(name: &str) -> Result<Self, ProfileError> {
        Self::from_toml(
            built_in_text(Self::BUILT_IN, name)?,
            &format!("built-in {name}"),
        )
    }
}

/// Reads profile TOML into `T` (unknown keys are errors where `T` says so); `origin` names it in errors.
pub(crate) fn parse_toml<T: serde::de::DeserializeOwned>(
    text: &str,
    origin: &str,
) -> Result<T, ProfileError> {
    toml::from_str(text).map_err(|e| ProfileError::Parse {
        origin: origin.to_string(),
        message: e.to_string(),
    })
}

/// The text of the built-in profile `name` in `table` (name, TOML), or an error listing the names there.
pub(crate) fn built_in_text(
    table: &[(&'static str, &'static str)],
    name: &str,
) -> Result<&'static str, ProfileError> {
    table
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, text)| *text)
        .ok_or_else(|| ProfileError::Unknown {
            name: name.to_string(),
            known: table.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", "),
        })
}

impl RotatingLidarProfile {
    /// The lasers in firing order with SI units and ring numbers (0 = lowest elevation).
    pub fn lasers(&self) -> Vec<Laser> {
        let n = self.elevation_deg.len();
        let mut by_elevation: Vec<usize> = (0..n).collect();
        by_elevation.sort_by(|&a, &b| self.elevation_deg[a].total_cmp(&self.elevation_deg[b]));
        let mut ring = vec![0u16; n];
        for (r, &i) in by_elevation.iter().enumerate() {
            ring[i] = r as u16;
        }
        (0..n)
            .map(|i| Laser {
                id: i,
                ring: ring[i],
                elevation_rad: self.elevation_deg[i].to_radians(),
                elevation_sin_cos: self.elevation_deg[i].to_radians().sin_cos(),
                azimuth_offset_rad: self.azimuth_offset_deg[i].to_radians(),
                vertical_offset_m: self.vertical_offset_m[i],
                firing_offset_nanos: SimDuration::from_nanos(
                    (self.firing_offset_us[i] * 1000.0).round() as u64,
                ),
            })
            .collect()
    }

    /// Columns per revolution at `rate_hz` for a free-running head, or the default fixed mode.
    pub fn default_columns(&self, rate_hz: f64) -> u32 {
        match (&self.firing_cycle_us, &self.columns_per_revolution) {
            (Some(cycle_us), _) => (1e6 / (cycle_us * rate_hz)).round().max(1.0) as u32,
            (None, Some(cols)) => {
                // 1024 is the common Ouster mode; otherwise the middle one listed.
                if cols.contains(&1024) {
                    1024
                } else {
                    cols[cols.len() / 2]
                }
            }
            (None, None) => 1,
        }
    }

    /// Approximate returns per second at `rate_hz` with the default column count.
    pub fn points_per_second(&self, rate_hz: f64) -> f64 {
        self.default_columns(rate_hz) as f64 * rate_hz * self.elevation_deg.len() as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_built_in_profile_parses() {
        for name in RotatingLidarProfile::built_in_names() {
            let p = RotatingLidarProfile::built_in(name).expect(name);
            assert_eq!(p.name, name);
            let lasers = p.lasers();
            let mut rings: Vec<u16> = lasers.iter().map(|l| l.ring).collect();
            rings.sort();
            assert_eq!(rings, (0..lasers.len() as u16).collect::<Vec<_>>());
        }
    }

    #[test]
    fn column_counts_follow_the_firing_rate() {
        // 46.08 µs per column at 10 Hz: 2170 columns, 0.166° apart (sensors.md derives 0.166°).
        let hdl = RotatingLidarProfile::built_in("velodyne_hdl32e").unwrap();
        assert_eq!(hdl.default_columns(10.0), 2170);
        assert!((360.0 / 2170.0 - 0.166f64).abs() < 0.001);
        assert_eq!(hdl.default_columns(5.0), 4340);
        assert_eq!(hdl.default_columns(20.0), 1085);
        let vlp = RotatingLidarProfile::built_in("velodyne_vlp16").unwrap();
        assert!((360.0 / vlp.default_columns(10.0) as f64 - 0.199).abs() < 0.001);
        let rs = RotatingLidarProfile::built_in("robosense_rs16").unwrap();
        assert!((360.0 / rs.default_columns(10.0) as f64 - 0.2).abs() < 0.001);
        let os = RotatingLidarProfile::built_in("ouster_os0_32").unwrap();
        assert_eq!(os.default_columns(10.0), 1024);
        // ~694,000 points/s for the HDL-32E (sensors.md).
        assert!((hdl.points_per_second(10.0) - 694_000.0).abs() < 2_000.0);
    }

    #[test]
    fn bad_profiles_are_rejected_with_reasons() {
        let base = include_str!("../../assets/sensors/velodyne_vlp16.toml");
        let e = RotatingLidarProfile::from_toml(&base.replace("spin = ", "spinn = "), "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.toml") && e.contains("spinn"), "{e}");
        let e = RotatingLidarProfile::from_toml(
            &base.replace("firing_cycle_us = 55.296", "firing_cycle_us = 30.0"),
            "x.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("firing offsets"), "{e}");
        let e = RotatingLidarProfile::built_in("hdl64")
            .unwrap_err()
            .to_string();
        assert!(e.contains("velodyne_hdl32e"), "{e}");
    }
}
