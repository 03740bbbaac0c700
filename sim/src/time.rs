//! Simulation time: whole nanoseconds on the one clock every sensor and label uses.
//!
//! [`SimTime`] is an instant (nanoseconds since the scenario start), [`SimDuration`] a length of time
//! (nanoseconds). Only the operations that make sense exist: an instant plus a duration is an instant, the
//! difference of two instants is a duration, durations add, scale by integers and divide into each other;
//! instants never add or scale. Both are `u64` underneath, so every instant of a run (up to about 584 years)
//! is exact.

use std::fmt;
use std::ops::{Add, AddAssign, Div, Mul, Sub};

/// Nanoseconds per second.
pub const NANOS_PER_SECOND: u64 = 1_000_000_000;

/// Seconds (non-negative, finite) to nanoseconds, rounded to the nearest nanosecond; negative or NaN
/// seconds give 0, too large ones saturate at `u64::MAX`.
fn nanos_from_secs_f64(seconds: f64) -> u64 {
    debug_assert!(seconds.is_finite() && seconds >= 0.0);
    (seconds * NANOS_PER_SECOND as f64).round() as u64
}

/// Seconds, exactly, with nine decimals.
fn fmt_seconds(nanos: u64, f: &mut fmt::Formatter<'_>) -> fmt::Result {
    write!(
        f,
        "{}.{:09} s",
        nanos / NANOS_PER_SECOND,
        nanos % NANOS_PER_SECOND
    )
}

/// An instant: whole nanoseconds since the scenario start (the start itself is [`SimTime::START`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct SimTime(u64);

/// A length of time: whole nanoseconds, never negative.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct SimDuration(u64);

impl SimTime {
    /// The scenario start, t = 0.
    pub const START: SimTime = SimTime(0);

    /// The instant `nanos` nanoseconds after the scenario start.
    #[inline]
    pub const fn from_nanos(nanos: u64) -> SimTime {
        SimTime(nanos)
    }

    /// The instant `seconds` (non-negative, finite) after the scenario start, rounded to the nearest
    /// nanosecond.
    #[inline]
    pub fn from_secs_f64(seconds: f64) -> SimTime {
        SimTime::START + SimDuration::from_secs_f64(seconds)
    }

    /// Nanoseconds since the scenario start.
    #[inline]
    pub const fn as_nanos(self) -> u64 {
        self.0
    }

    /// Seconds since the scenario start (rounded to the nearest `f64`).
    #[inline]
    pub fn as_secs_f64(self) -> f64 {
        self.since_start().as_secs_f64()
    }

    /// Time since the scenario start.
    #[inline]
    pub const fn since_start(self) -> SimDuration {
        SimDuration(self.0)
    }

    /// Time between `self` and `other`, whichever is earlier.
    #[inline]
    pub const fn abs_diff(self, other: SimTime) -> SimDuration {
        SimDuration(self.0.abs_diff(other.0))
    }

    /// Time from `earlier` to `self`, or `None` when `earlier` is later than `self`.
    #[inline]
    pub const fn checked_since(self, earlier: SimTime) -> Option<SimDuration> {
        match self.0.checked_sub(earlier.0) {
            Some(d) => Some(SimDuration(d)),
            None => None,
        }
    }

    /// The instant `d` before `self`, or `None` when that is before the scenario start.
    #[inline]
    pub const fn checked_sub(self, d: SimDuration) -> Option<SimTime> {
        match self.0.checked_sub(d.0) {
            Some(t) => Some(SimTime(t)),
            None => None,
        }
    }
}

impl SimDuration {
    /// No time.
    pub const ZERO: SimDuration = SimDuration(0);

    /// `nanos` nanoseconds.
    #[inline]
    pub const fn from_nanos(nanos: u64) -> SimDuration {
        SimDuration(nanos)
    }

    /// `millis` milliseconds.
    #[inline]
    pub const fn from_millis(millis: u64) -> SimDuration {
        SimDuration(millis * 1_000_000)
    }

    /// `seconds` (non-negative, finite), rounded to the nearest nanosecond.
    #[inline]
    pub fn from_secs_f64(seconds: f64) -> SimDuration {
        SimDuration(nanos_from_secs_f64(seconds))
    }

    /// Nanoseconds.
    #[inline]
    pub const fn as_nanos(self) -> u64 {
        self.0
    }

    /// Seconds (rounded to the nearest `f64`).
    #[inline]
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 / NANOS_PER_SECOND as f64
    }

    /// Milliseconds (rounded to the nearest `f64`).
    #[inline]
    pub fn as_millis_f64(self) -> f64 {
        self.0 as f64 / 1e6
    }

    /// `self − other`, or zero when `other` is longer.
    #[inline]
    pub const fn saturating_sub(self, other: SimDuration) -> SimDuration {
        SimDuration(self.0.saturating_sub(other.0))
    }

    /// How many `other`s it takes to cover `self`: ⌈self / other⌉. Panics when `other` is zero.
    #[inline]
    pub const fn div_ceil(self, other: SimDuration) -> u64 {
        self.0.div_ceil(other.0)
    }
}

/// `t + d`: the instant `d` after `t`.
impl Add<SimDuration> for SimTime {
    type Output = SimTime;
    #[inline]
    fn add(self, d: SimDuration) -> SimTime {
        SimTime(self.0 + d.0)
    }
}

impl AddAssign<SimDuration> for SimTime {
    #[inline]
    fn add_assign(&mut self, d: SimDuration) {
        self.0 += d.0;
    }
}

/// `later − earlier`: the time between two instants, **saturating** at zero when `earlier` is in fact later
/// (like `std::time::Instant`); use [`SimTime::checked_since`] where that case must be told apart.
impl Sub for SimTime {
    type Output = SimDuration;
    #[inline]
    fn sub(self, earlier: SimTime) -> SimDuration {
        SimDuration(self.0.saturating_sub(earlier.0))
    }
}

impl Add for SimDuration {
    type Output = SimDuration;
    #[inline]
    fn add(self, other: SimDuration) -> SimDuration {
        SimDuration(self.0 + other.0)
    }
}

impl AddAssign for SimDuration {
    #[inline]
    fn add_assign(&mut self, other: SimDuration) {
        self.0 += other.0;
    }
}

/// `d · n`.
impl Mul<u64> for SimDuration {
    type Output = SimDuration;
    #[inline]
    fn mul(self, n: u64) -> SimDuration {
        SimDuration(self.0 * n)
    }
}

/// `d / n`, rounded down to whole nanoseconds.
impl Div<u64> for SimDuration {
    type Output = SimDuration;
    #[inline]
    fn div(self, n: u64) -> SimDuration {
        SimDuration(self.0 / n)
    }
}

/// `d / e`: how many whole `e`s fit in `d` (rounded down).
impl Div for SimDuration {
    type Output = u64;
    #[inline]
    fn div(self, other: SimDuration) -> u64 {
        self.0 / other.0
    }
}

/// Seconds since the scenario start, exact, with nine decimals: `1.250000000 s`.
impl fmt::Display for SimTime {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt_seconds(self.0, f)
    }
}

/// Seconds, exact, with nine decimals: `0.005000000 s`.
impl fmt::Display for SimDuration {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt_seconds(self.0, f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn instants_and_durations_combine() {
        let t = SimTime::from_nanos(1_500);
        let d = SimDuration::from_nanos(250);
        assert_eq!(t + d, SimTime::from_nanos(1_750));
        assert_eq!((t + d) - t, d);
        assert_eq!(t - (t + d), SimDuration::ZERO, "saturates");
        assert_eq!(t.checked_since(t + d), None);
        assert_eq!((t + d).checked_since(t), Some(d));
        assert_eq!(t.abs_diff(t + d), d);
        assert_eq!((t + d).abs_diff(t), d);
        assert_eq!(d * 4, SimDuration::from_nanos(1_000));
        assert_eq!(SimDuration::from_nanos(1_001) / d, 4);
        assert_eq!(SimDuration::from_nanos(1_001).div_ceil(d), 5);
        assert_eq!(t.checked_sub(d), Some(SimTime::from_nanos(1_250)));
        assert_eq!(SimTime::START.checked_sub(d), None);
    }

    #[test]
    fn seconds_round_to_the_nearest_nanosecond() {
        assert_eq!(SimTime::from_secs_f64(0.1).as_nanos(), 100_000_000);
        assert_eq!(SimTime::from_secs_f64(1e-9 * 0.6).as_nanos(), 1);
        assert_eq!(
            SimDuration::from_secs_f64(2.0000000004).as_nanos(),
            2_000_000_000
        );
        assert_eq!(SimTime::from_nanos(2_500_000_000).as_secs_f64(), 2.5);
        assert_eq!(SimDuration::from_millis(5).as_nanos(), 5_000_000);
    }

    #[test]
    fn display_is_exact_seconds() {
        assert_eq!(
            SimTime::from_nanos(1_250_000_001).to_string(),
            "1.250000001 s"
        );
        assert_eq!(SimDuration::from_millis(5).to_string(), "0.005000000 s");
    }
}
