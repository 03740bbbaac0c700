//! Simulation time: `u64` nanoseconds from the scenario start, the one clock every sensor and label uses.

/// Nanoseconds from the scenario start.
pub type Nanos = u64;

/// Nanoseconds per second.
pub const NANOS_PER_SECOND: u64 = 1_000_000_000;

/// Seconds (non-negative, finite) to nanoseconds, rounded to the nearest nanosecond.
pub fn nanos_from_seconds(seconds: f64) -> Nanos {
    debug_assert!(seconds.is_finite() && seconds >= 0.0);
    (seconds * NANOS_PER_SECOND as f64).round() as Nanos
}

/// Nanoseconds to seconds.
pub fn seconds_from_nanos(t_nanos: Nanos) -> f64 {
    t_nanos as f64 / NANOS_PER_SECOND as f64
}
