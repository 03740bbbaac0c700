//! The foot detector's shot-to-shot scatter: seed 003 reads its boxes from YOLOv5, whose box edges move
//! by a fraction of a pixel to a few pixels between frames of a scene that does not change (sensor noise,
//! the network's own sensitivity). A simulated static scene renders the same mask every frame, so the
//! labelled box (the visible foot pixels, exact) would give 50 identical shots; this model moves each of
//! its four edges by independent Gaussian noise instead.
//!
//! Default σ: 1 px per edge. The box's centre row then moves by σ/√2 ≈ 0.7 px, which at seed 003's 1.4 m
//! point (β ≈ 67°, h = 0.6 m, f = 792 px: ≈ 4.9 mm a row) spreads 50 shots over ≈ 16 mm, the paper's
//! 2Δ there (Table 2), and gives its U ≈ 0.010 m. 0 is a perfect detector.
//!
//! Deterministic: each box's draws come from their own ChaCha8 stream, keyed by the seed, the frame, the
//! person and the foot, so they depend on nothing else (not on the order boxes are looked at, nor on
//! threads).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::distance::FootBox;

/// Default σ of each box edge, pixels.
pub const DEFAULT_EDGE_SIGMA_PX: f64 = 1.0;

/// Which foot of which frame a box is: the key of its noise stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FootKey {
    /// The camera's frame index.
    pub frame: u64,
    /// Person id.
    pub person: u32,
    /// 0 left, 1 right.
    pub side: u8,
}

/// Gaussian jitter of a box's edges.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DetectorNoise {
    /// 1σ of each edge, pixels (0: the box as labelled).
    pub edge_sigma_px: f64,
    /// Seed of the streams.
    pub seed: u64,
}

impl DetectorNoise {
    /// The box a detector reports for the labelled `truth`: left, top, right and bottom edges each moved
    /// by N(0, σ²), drawn in that order; a box never shrinks below one pixel.
    pub fn detect(&self, truth: &FootBox, key: FootKey) -> FootBox {
        // σ = 0 (or a σ that is no σ) is the perfect detector.
        let normal = match Normal::new(0.0, self.edge_sigma_px) {
            Ok(n) if self.edge_sigma_px > 0.0 => n,
            _ => return *truth,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ 0x5eed_0003_f007);
        // Frames below 2³², people below 2²³: each foot its own stream.
        rng.set_stream(
            (key.frame << 32) | (u64::from(key.person & 0x7f_ffff) << 1) | u64::from(key.side & 1),
        );
        let mut e = [0.0f64; 4];
        for v in &mut e {
            *v = normal.sample(&mut rng);
        }
        let left = truth.x_px + e[0];
        let top = truth.y_px + e[1];
        let right = (truth.x_px + truth.width_px + e[2]).max(left + 1.0);
        let bottom = (truth.y_px + truth.height_px + e[3]).max(top + 1.0);
        FootBox {
            x_px: left,
            y_px: top,
            width_px: right - left,
            height_px: bottom - top,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jitter_is_seeded_per_foot_and_has_its_sigma() {
        let truth = FootBox {
            x_px: 300.0,
            y_px: 200.0,
            width_px: 60.0,
            height_px: 80.0,
        };
        let noise = DetectorNoise {
            edge_sigma_px: 1.0,
            seed: 3,
        };
        let key = |frame| FootKey {
            frame,
            person: 2,
            side: 1,
        };
        assert_eq!(noise.detect(&truth, key(7)), noise.detect(&truth, key(7)));
        assert_ne!(noise.detect(&truth, key(7)), noise.detect(&truth, key(8)));
        let perfect = DetectorNoise {
            edge_sigma_px: 0.0,
            seed: 3,
        };
        assert_eq!(perfect.detect(&truth, key(7)), truth);
        // The centre row moves by σ/√2.
        let rows: Vec<f64> = (0..4000)
            .map(|f| noise.detect(&truth, key(f)).contact_pixel().y)
            .collect();
        let mean = rows.iter().sum::<f64>() / rows.len() as f64;
        let sd = (rows.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / rows.len() as f64).sqrt();
        assert!((mean - truth.contact_pixel().y).abs() < 0.05, "{mean}");
        assert!((sd - 0.5f64.sqrt()).abs() < 0.03, "{sd}");
    }
}
