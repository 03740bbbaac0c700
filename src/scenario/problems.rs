//! One thing wrong with a scenario, and the list of them that resolving a scenario collects.

use super::KeyPath;

/// One thing wrong with a scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    /// Where: the key path, e.g. `people[1].stature_m` (empty for the whole file).
    pub path: KeyPath,
    /// What is wrong.
    pub message: String,
    /// How to fix it (empty where the message already says).
    pub fix: String,
}

impl Problem {
    /// A problem at `path`: what is wrong and how to fix it.
    pub fn new(path: KeyPath, message: impl Into<String>, fix: impl Into<String>) -> Problem {
        Problem {
            path,
            message: message.into(),
            fix: fix.into(),
        }
    }
}

impl std::fmt::Display for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.fix.is_empty() {
            write!(f, "{}", self.message)
        } else {
            write!(f, "{}: {}", self.message, self.fix)
        }
    }
}

/// The problems found so far; every check adds to it and none stops the others.
#[derive(Debug, Default)]
pub struct Problems(pub Vec<Problem>);

impl Problems {
    /// Adds a problem at `path`.
    pub fn push(&mut self, path: KeyPath, message: impl Into<String>, fix: impl Into<String>) {
        self.0.push(Problem::new(path, message, fix));
    }

    /// How many so far (compare before and after a group of checks to see whether it passed).
    pub fn count(&self) -> usize {
        self.0.len()
    }

    /// `value` must lie in `[lo, hi]`; printed as the file has it (an f32 is not widened to 3.0999999…).
    pub fn range<T: Into<f64> + std::fmt::Display + Copy>(
        &mut self,
        path: KeyPath,
        value: T,
        lo: f64,
        hi: f64,
        unit: &str,
    ) -> bool {
        let v: f64 = value.into();
        let ok = v.is_finite() && (lo..=hi).contains(&v);
        if !ok {
            self.push(
                path,
                format!("{value} is out of range"),
                format!("use {lo} to {hi}{unit}"),
            );
        }
        ok
    }

    /// A heading, degrees: finite and within ±720° (two turns either way, as a posture's turn).
    pub fn yaw(&mut self, path: KeyPath, yaw_deg: f32) -> bool {
        self.range(path, yaw_deg, -720.0, 720.0, "°")
    }

    /// Coordinates must be finite and within ±100 km.
    pub fn finite(&mut self, path: KeyPath, values: &[f32]) -> bool {
        let ok = values.iter().all(|v| v.is_finite() && v.abs() <= 1e5);
        if !ok {
            self.push(
                path,
                format!("{values:?} is not finite or lies beyond ±100 km"),
                "use finite values within ±100 km",
            );
        }
        ok
    }
}
