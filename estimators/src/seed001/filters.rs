//! Seed 001's §4.3: the sequential Bayes filters that combine a tracked person's per-scan CNN outputs (the
//! "instantaneous estimates") into the "sequential estimate": a scalar Kalman filter for the body angle and
//! a binary Bayes filter for sex. One filter per tracked person, one update per scan of that person.

use std::f32::consts::{PI, TAU};

/// Seed 001's body-angle Kalman filter (eq. 1–6): scalar, angles wrapped to (−π, π].
///
/// The process model is "the angle stays the same" (eq. 1–2), so the state is the angle and its variance.
/// Angles are radians in whatever frame the measurements use; the filter only needs them to share one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AngleKalman {
    /// Process noise Q added to the variance per step, rad².
    q: f32,
    /// Measurement noise R of the CNN's angle, rad².
    r: f32,
    /// The estimate x (rad, in (−π, π]) and its variance P (rad²); `None` before the first measurement.
    state: Option<(f32, f32)>,
}

impl AngleKalman {
    /// A filter with process noise `q` ≥ 0 and measurement noise `r` > 0, rad², and no estimate yet.
    pub fn new(q: f32, r: f32) -> Self {
        debug_assert!(
            q >= 0.0 && q.is_finite() && r > 0.0 && r.is_finite(),
            "AngleKalman::new: q = {q}, r = {r}"
        );
        AngleKalman { q, r, state: None }
    }

    /// The paper's grid-searched constants (§5.1): Q = 0.04, R = 1.
    pub fn seed001() -> Self {
        AngleKalman::new(0.04, 1.0)
    }

    /// Takes one measured angle z, radians, and returns the new estimate x_k in (−π, π].
    ///
    /// The first measurement starts the filter at x = z (wrapped) with P = R: with nothing known before
    /// it, the estimate is the measurement and as uncertain as one (the limit of eq. 3–6 from an infinite
    /// prior variance). A non-finite z is a missed measurement: only the predict step runs (P grows by Q),
    /// and the result is the unchanged estimate, NaN if there is none yet.
    pub fn update(&mut self, z_rad: f32) -> f32 {
        let Some((x, p)) = self.state else {
            if !z_rad.is_finite() {
                return f32::NAN;
            }
            let x = wrap_angle(z_rad);
            self.state = Some((x, self.r));
            return x;
        };
        // Predict, eq. 1–2.
        let p_predicted = p + self.q;
        if !z_rad.is_finite() {
            self.state = Some((x, p_predicted));
            return x;
        }
        // Update, eq. 3–6. The paper prints eq. 5 as x_k = (K_k · y_k) wrapped, which drops the prediction;
        // the Kalman update it describes is x_k = (x'_k + K_k · y_k) wrapped.
        let gain = p_predicted / (p_predicted + self.r);
        let residual = wrap_angle(z_rad - x);
        let x = wrap_angle(x + gain * residual);
        self.state = Some((x, (1.0 - gain) * p_predicted));
        x
    }

    /// The current estimate, radians in (−π, π]; `None` before the first measurement.
    pub fn estimate(&self) -> Option<f32> {
        self.state.map(|(x, _)| x)
    }
}

/// `angle` in (−π, π], radians (the paper's (·)∈(−π, π]).
fn wrap_angle(angle: f32) -> f32 {
    // Angles already inside keep every bit: the shift below would round them.
    if angle > -PI && angle <= PI {
        return angle;
    }
    let wrapped = (angle + PI).rem_euclid(TAU) - PI;
    // rem_euclid gives [−π, π); the paper's interval keeps +π instead.
    if wrapped <= -PI {
        wrapped + TAU
    } else {
        wrapped
    }
}

/// How close to 0 or 1 a measured probability may come, and the posterior with it.
const CERTAINTY_LIMIT: f32 = 1e-6;

/// Seed 001's binary Bayes filter for sex (eq. 7–8): p(male).
///
/// Each step first pulls the probability part of the way back to 0.5 (eq. 7: old evidence fades), then
/// applies Bayes' theorem with the CNN's p(male) as the likelihood (eq. 8).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SexBayesFilter {
    /// Fraction of the way back to 0.5 per step, in [0, 1].
    alpha: f32,
    /// The current probability that the person is male.
    p_male: f32,
}

impl SexBayesFilter {
    /// A filter that resets by `alpha` ∈ [0, 1] per step, starting from p(male) = 0.5 (fully unknown).
    pub fn new(alpha: f32) -> Self {
        debug_assert!(
            (0.0..=1.0).contains(&alpha),
            "SexBayesFilter::new: alpha = {alpha}"
        );
        SexBayesFilter { alpha, p_male: 0.5 }
    }

    /// The paper's grid-searched constant (§5.1): α = 0.01, prior 0.5.
    pub fn seed001() -> Self {
        SexBayesFilter::new(0.01)
    }

    /// Takes one CNN output z = p(male) and returns the new p(male).
    ///
    /// z is clamped to [10⁻⁶, 1 − 10⁻⁶]. At z = 0 or 1 eq. 8 throws the prior away (the posterior is
    /// exactly 0 or 1 whatever came before), with α = 0 it then stays there for ever (eq. 7 no longer pulls
    /// it back and any later z short of the opposite certainty leaves it put), and the opposite certainty
    /// against it is 0/0. Clamped, one scan multiplies the odds by at most 10⁶. The posterior is held in
    /// the same band, since f32 would otherwise round a few confident scans' p to exactly 1, locking the
    /// filter all the same. A non-finite z (no CNN output) runs the predict step only.
    pub fn update(&mut self, z_male: f32) -> f32 {
        // Predict, eq. 7.
        let prior = (1.0 - self.alpha) * self.p_male + self.alpha * 0.5;
        if !z_male.is_finite() {
            self.p_male = prior;
            return prior;
        }
        // Update, eq. 8. Both factors are in (0, 1), so the sum is positive.
        let z = z_male.clamp(CERTAINTY_LIMIT, 1.0 - CERTAINTY_LIMIT);
        let male = prior * z;
        let female = (1.0 - prior) * (1.0 - z);
        self.p_male = (male / (male + female)).clamp(CERTAINTY_LIMIT, 1.0 - CERTAINTY_LIMIT);
        self.p_male
    }

    /// The current probability that the person is male (0.5 before any measurement).
    pub fn p_male(&self) -> f32 {
        self.p_male
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The filter's variance P.
    fn variance(filter: &AngleKalman) -> f32 {
        filter.state.map_or(f32::NAN, |(_, p)| p)
    }

    #[test]
    fn angles_wrap_to_minus_pi_exclusive_pi_inclusive() {
        assert_eq!(wrap_angle(PI), PI);
        assert_eq!(wrap_angle(-PI), PI);
        assert_eq!(wrap_angle(0.0), 0.0);
        for (angle, want) in [
            (3.0 * PI, PI),
            (-1.5 * PI, 0.5 * PI),
            (7.0, 7.0 - TAU),
            (-7.0, TAU - 7.0),
            (1.0 + 4.0 * TAU, 1.0),
        ] {
            let got = wrap_angle(angle);
            assert!((got - want).abs() < 1e-5, "{angle}: {got}, want {want}");
            assert!(got > -PI && got <= PI, "{angle}: {got}");
        }
    }

    #[test]
    fn the_first_two_gains_match_the_hand_computed_ones() {
        let mut filter = AngleKalman::seed001();
        assert_eq!(filter.estimate(), None);
        // First measurement: x = z, P = R = 1.
        assert_eq!(filter.update(0.0), 0.0);
        assert_eq!(variance(&filter), 1.0);
        // Step 2: P' = 1 + 0.04 = 1.04, K = 1.04 / 2.04 = 0.509804, x = 0 + K · 1, P = (1 − K) · 1.04 =
        // 0.509804 (P = K · R here).
        let x = filter.update(1.0);
        assert!((x - 0.509_804).abs() < 1e-6, "{x}");
        assert!((variance(&filter) - 0.509_804).abs() < 1e-6);
        // Step 3: P' = 0.549804, K = 0.549804 / 1.549804 = 0.354757, x = 0.509804 + K · 0.490196 =
        // 0.683704.
        let x = filter.update(1.0);
        assert!((x - 0.683_704).abs() < 1e-6, "{x}");
        assert!((variance(&filter) - 0.354_757).abs() < 1e-6);
        assert_eq!(filter.estimate(), Some(x));
    }

    #[test]
    fn a_constant_measurement_is_converged_to_with_the_steady_state_variance() {
        let mut filter = AngleKalman::seed001();
        filter.update(-2.0);
        for _ in 0..200 {
            filter.update(1.2);
        }
        let x = filter.estimate().unwrap_or(f32::NAN);
        assert!((x - 1.2).abs() < 1e-4, "{x}");
        // Steady state: S = P + Q solves S² − Q·S − Q·R = 0, and P = S·R / (S + R) = 0.180998.
        let (q, r) = (0.04f32, 1.0f32);
        let s = (q + (q * q + 4.0 * q * r).sqrt()) / 2.0;
        let steady = s * r / (s + r);
        assert!((variance(&filter) - steady).abs() < 1e-6);
        assert!((steady - 0.180_998).abs() < 1e-6);
    }

    #[test]
    fn measurements_either_side_of_pi_average_to_pi_not_zero() {
        let mut filter = AngleKalman::seed001();
        assert_eq!(filter.update(3.1), 3.1);
        // y = −3.1 − 3.1 + 2π = 0.083185 (the short way round), x = 3.1 + 0.509804 · y = 3.142408, past π:
        // −3.140777.
        let x = filter.update(-3.1);
        assert!((x - -3.140_777).abs() < 1e-5, "{x}");
        for k in 0..100 {
            let x = filter.update(if k % 2 == 0 { 3.1 } else { -3.1 });
            assert!(x > -PI && x <= PI);
            // Within 0.02 rad of ±π, going round the circle.
            assert!(wrap_angle(x - PI).abs() < 0.02, "step {k}: {x}");
        }
    }

    #[test]
    fn a_missed_angle_measurement_only_widens_the_variance() {
        let mut filter = AngleKalman::seed001();
        assert!(filter.update(f32::NAN).is_nan());
        assert_eq!(filter.estimate(), None);
        filter.update(0.5);
        assert_eq!(filter.update(f32::INFINITY), 0.5);
        assert!((variance(&filter) - 1.04).abs() < 1e-6);
        // A measurement outside (−π, π] is wrapped first.
        let mut filter = AngleKalman::seed001();
        assert!((filter.update(0.5 + TAU) - 0.5).abs() < 1e-5);
    }

    #[test]
    fn a_steady_male_output_drives_p_male_up_monotonically() {
        let mut filter = SexBayesFilter::seed001();
        assert_eq!(filter.p_male(), 0.5);
        // Step 1: prior 0.5, p = 0.5 · 0.8 / (0.5 · 0.8 + 0.5 · 0.2) = 0.8. Step 2: prior 0.99 · 0.8 +
        // 0.005 = 0.797, p = 0.6376 / (0.6376 + 0.0406) = 0.940136.
        assert!((filter.update(0.8) - 0.8).abs() < 1e-6);
        assert!((filter.update(0.8) - 0.940_136).abs() < 1e-6);
        let mut last = filter.p_male();
        for k in 0..200 {
            let p = filter.update(0.8);
            // Strictly while far from the limit, then f32 steps may be equal.
            assert!(
                if k < 10 { p > last } else { p >= last },
                "{k}: {p} after {last}"
            );
            last = p;
        }
        // The fixed point of p = 4p' / (3p' + 1), p' = 0.99 p + 0.005: 0.998328, short of 1 by the reset.
        assert!((last - 0.998_328).abs() < 1e-5, "{last}");
    }

    #[test]
    fn an_undecided_output_lets_the_reset_pull_p_male_back_to_one_half() {
        let mut filter = SexBayesFilter::seed001();
        for _ in 0..20 {
            filter.update(0.8);
        }
        // z = 0.5 is a likelihood ratio of 1: only eq. 7 acts, and p − 0.5 shrinks by 1 − α = 0.99.
        let mut last = filter.p_male();
        for _ in 0..500 {
            let p = filter.update(0.5);
            assert!(
                ((p - 0.5) - 0.99 * (last - 0.5)).abs() < 1e-6,
                "{p} after {last}"
            );
            assert!(p < last && p > 0.5);
            last = p;
        }
        // 0.998 − 0.5 → 0.498 · 0.99⁵⁰⁰ = 0.0033.
        assert!(
            (last - 0.5 - 0.498 * 0.99f32.powi(500)).abs() < 1e-4,
            "{last}"
        );
        // A missing output is the same predict step.
        let p = filter.update(f32::NAN);
        assert!(((p - 0.5) - 0.99 * (last - 0.5)).abs() < 1e-6);
    }

    #[test]
    fn a_certain_output_cannot_lock_the_filter() {
        // Without the reset (α = 0) and unclamped, z = 1 would set p = 1 for good and z = 0 then give 0/0.
        let mut filter = SexBayesFilter::new(0.0);
        for _ in 0..5 {
            filter.update(1.0);
        }
        assert_eq!(filter.p_male(), 1.0 - CERTAINTY_LIMIT);
        // The odds are held at 10⁶ : 1, and one certain female output is 1 : 10⁶ (to f32's rounding of
        // 1 − 10⁻⁶, 1.3 % off).
        let p = filter.update(0.0);
        assert!((p - 0.5).abs() < 0.01, "{p}");
        assert!(filter.update(0.0) < 1e-3);
        // Outputs outside [0, 1] are taken as certain.
        let mut filter = SexBayesFilter::seed001();
        assert!(filter.update(1.7) > 0.99);
        assert!(filter.update(-0.2) < 0.01);
    }
}
