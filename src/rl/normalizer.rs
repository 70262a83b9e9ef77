//! Running observation normalisation, as CleanRL's `NormalizeObservation` wrapper (gymnasium's
//! `RunningMeanStd`): statistics are merged batch by batch with Chan et al.'s parallel update, observations are
//! mapped to `clip((x − μ)/√(σ² + ε), ±clip)`.
//!
//! The statistics are accumulated in f64 (hundreds of millions of samples would lose precision in f32) and
//! exported, as f32, into the policy file so the robot normalises exactly as training did.

use serde::{Deserialize, Serialize};

/// Default ε under the square root.
pub const NORM_EPS: f32 = 1e-8;

/// Running mean and variance of each observation component.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunningNorm {
    /// Per-component mean.
    pub mean: Vec<f64>,
    /// Per-component (population) variance.
    pub var: Vec<f64>,
    /// Number of samples merged (starts at 1e-4 like gymnasium, so the first batch dominates).
    pub count: f64,
    /// Clip of the normalised value.
    pub clip: f32,
    /// f32 copies used by the hot path, refreshed after each update.
    #[serde(skip)]
    cache_mean: Vec<f32>,
    #[serde(skip)]
    cache_inv_std: Vec<f32>,
}

impl RunningNorm {
    /// Fresh statistics for `dim` components (mean 0, variance 1).
    pub fn new(dim: usize, clip: f32) -> Self {
        let mut s = Self {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: 1e-4,
            clip,
            cache_mean: Vec::new(),
            cache_inv_std: Vec::new(),
        };
        s.refresh();
        s
    }

    /// Component count.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Merge a batch of rows (`rows.len()` must be a multiple of `dim`).
    pub fn update(&mut self, rows: &[f32]) {
        let d = self.dim();
        let n = rows.len() / d;
        if n == 0 {
            return;
        }
        let nf = n as f64;
        let mut bmean = vec![0.0f64; d];
        for r in rows.chunks_exact(d) {
            bmean.iter_mut().zip(r).for_each(|(m, &x)| *m += x as f64);
        }
        bmean.iter_mut().for_each(|m| *m /= nf);
        let mut bvar = vec![0.0f64; d];
        for r in rows.chunks_exact(d) {
            bvar.iter_mut().zip(r).zip(&bmean).for_each(|((v, &x), &m)| {
                let dx = x as f64 - m;
                *v += dx * dx;
            });
        }
        bvar.iter_mut().for_each(|v| *v /= nf);
        let tot = self.count + nf;
        for j in 0..d {
            let delta = bmean[j] - self.mean[j];
            let m_a = self.var[j] * self.count;
            let m_b = bvar[j] * nf;
            let m2 = m_a + m_b + delta * delta * self.count * nf / tot;
            self.mean[j] += delta * nf / tot;
            self.var[j] = m2 / tot;
        }
        self.count = tot;
        self.refresh();
    }

    /// Recompute the f32 caches (call after deserialising).
    pub fn refresh(&mut self) {
        self.cache_mean = self.mean.iter().map(|&m| m as f32).collect();
        self.cache_inv_std = self.var.iter().map(|&v| 1.0 / (v as f32 + NORM_EPS).sqrt()).collect();
    }

    /// Normalise rows from `src` into `dst` (same length, a multiple of `dim`).
    pub fn normalize(&self, src: &[f32], dst: &mut [f32]) {
        let d = self.dim();
        debug_assert_eq!(src.len(), dst.len());
        let c = self.clip;
        for (s, o) in src.chunks_exact(d).zip(dst.chunks_exact_mut(d)) {
            for (((o, &x), &m), &is) in o.iter_mut().zip(s).zip(&self.cache_mean).zip(&self.cache_inv_std) {
                *o = ((x - m) * is).clamp(-c, c);
            }
        }
    }

    /// f32 mean for the model file.
    pub fn mean_f32(&self) -> Vec<f32> {
        self.mean.iter().map(|&m| m as f32).collect()
    }

    /// f32 variance for the model file.
    pub fn var_f32(&self) -> Vec<f32> {
        self.var.iter().map(|&v| v as f32).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batched_updates_equal_whole_data_statistics() {
        // 2 components, 7 samples, merged as batches of 3 + 4: must equal the population stats of all 7.
        let data: Vec<f32> = (0..14).map(|i| ((i * 7919) % 23) as f32 * 0.5 - 3.0).collect();
        let mut n = RunningNorm::new(2, 10.0);
        n.update(&data[..6]);
        n.update(&data[6..]);
        for j in 0..2 {
            let xs: Vec<f64> = data.chunks(2).map(|r| r[j] as f64).collect();
            let m = xs.iter().sum::<f64>() / 7.0;
            let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / 7.0;
            // The 1e-4 prior count perturbs the result by ~1e-5 relative.
            assert!((n.mean[j] - m).abs() < 1e-3, "mean {} vs {m}", n.mean[j]);
            assert!((n.var[j] - v).abs() < 1e-3 * v.max(1.0), "var {} vs {v}", n.var[j]);
        }
        assert!((n.count - 7.0).abs() < 1e-3);
    }

    #[test]
    fn normalize_standardises_and_clips() {
        let mut n = RunningNorm::new(1, 2.0);
        n.update(&[1.0, 3.0, 1.0, 3.0]); // mean 2, var 1
        let mut out = [0.0f32; 3];
        n.normalize(&[2.0, 3.0, 100.0], &mut out);
        assert!(out[0].abs() < 1e-3 && (out[1] - 1.0).abs() < 1e-3 && out[2] == 2.0, "{out:?}");
    }
}
