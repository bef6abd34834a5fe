//! One generic, seeded RANSAC for every robust fit in the planner (homography, PnP, …).
//!
//! In: an [`Estimator`] (how many data, the minimal sample size, a minimal fit that may yield
//! several models, a per-datum residual) and a [`RansacConfig`]. Out: the best model, its inlier
//! mask and counts. The caller refits on the inliers (each estimator's own module does).
//!
//! * Scoring is MSAC (sum of `min(r², t²)`), ties broken by nothing: the first best model wins;
//!   the inlier count drives the adaptive number of iterations
//!   `N = log(1 − confidence) / log(1 − wˢ)` (w: best inlier ratio, s: sample size).
//! * Sampling uses the planner's seeded generator ([`crate::rng::SplitMix64`]) seeded from the config, so results are
//!   identical across platforms and crate versions.
//! * All buffers live in a [`RansacWorkspace`] sized before the loop; the loop does not allocate
//!   (the estimator's `fit` pushes into a `Vec` reserved to [`Estimator::MAX_MODELS`]).
//!
//! Units: residuals and the threshold are in whatever the estimator says (pixels here).

/// A model family RANSAC can fit.
pub trait Estimator {
    /// The fitted model.
    type Model: Clone;
    /// Points in a minimal sample.
    const SAMPLE_SIZE: usize;
    /// Most models one minimal fit may produce.
    const MAX_MODELS: usize;

    /// How many data there are (indices are `0..len`).
    fn len(&self) -> usize;

    /// Whether there are no data.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// A cheap check that rejects a sample before fitting (e.g. three collinear points).
    fn is_degenerate_sample(&self, _sample: &[usize]) -> bool {
        false
    }

    /// Fits the minimal `sample`, pushing zero or more models into `models` (already cleared;
    /// capacity [`Estimator::MAX_MODELS`]; must not allocate).
    fn fit(&self, sample: &[usize], models: &mut Vec<Self::Model>);

    /// The residual of datum `index` under `model` (same unit as the threshold).
    fn residual(&self, model: &Self::Model, index: usize) -> f64;

    /// The squared residual (what the loop uses; override to skip a square root).
    #[inline]
    fn residual_sq(&self, model: &Self::Model, index: usize) -> f64 {
        let r = self.residual(model, index);
        r * r
    }
}

/// RANSAC settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacConfig {
    /// Inlier threshold on the residual.
    pub threshold: f64,
    /// Probability of having drawn at least one all-inlier sample when stopping.
    pub confidence: f64,
    /// Iteration cap.
    pub max_iterations: usize,
    /// Iterations always run before adaptive stopping may end the loop.
    pub min_iterations: usize,
    /// Seed of the sampler.
    pub seed: u64,
}

impl Default for RansacConfig {
    fn default() -> Self {
        Self { threshold: 3.0, confidence: 0.995, max_iterations: 2000, min_iterations: 0, seed: 0x5eed }
    }
}

/// Errors of [`Ransac::run`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RansacError {
    /// Fewer data than a minimal sample.
    #[error("RANSAC needs at least {required} data, got {actual}")]
    InsufficientData {
        /// The minimal sample size.
        required: usize,
        /// The number of data.
        actual: usize,
    },
    /// No sample produced a model with at least a minimal sample's worth of inliers.
    #[error("no consensus after {iterations} iterations (best had {best_inliers} inliers)")]
    NoConsensus {
        /// Iterations run.
        iterations: usize,
        /// Largest inlier count seen.
        best_inliers: usize,
    },
}

/// What RANSAC found.
#[derive(Debug, Clone, PartialEq)]
pub struct RansacOutcome<M> {
    /// The best model.
    pub model: M,
    /// Inlier flag per datum.
    pub inliers: Vec<bool>,
    /// Number of inliers.
    pub inlier_count: usize,
    /// Iterations run.
    pub iterations: usize,
}

/// Buffers reused across iterations (and across runs, if the caller keeps it).
#[derive(Debug, Clone)]
pub struct RansacWorkspace<M> {
    sample: Vec<usize>,
    models: Vec<M>,
    mask: Vec<bool>,
    best_mask: Vec<bool>,
}

impl<M> RansacWorkspace<M> {
    /// Sized for `n` data, samples of `sample_size` and `max_models` models per fit.
    pub fn new(n: usize, sample_size: usize, max_models: usize) -> Self {
        Self {
            sample: vec![0; sample_size],
            models: Vec::with_capacity(max_models),
            mask: vec![false; n],
            best_mask: vec![false; n],
        }
    }
}

/// The seeded RANSAC loop.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Ransac {
    /// Settings.
    pub config: RansacConfig,
}

/// Iterations needed for `confidence` with inlier ratio `w` and sample size `s`.
pub fn adaptive_iterations(confidence: f64, w: f64, s: usize, cap: usize) -> usize {
    if w >= 1.0 {
        return 1;
    }
    let ws = w.powi(s as i32);
    if ws <= f64::MIN_POSITIVE {
        return cap;
    }
    let denom = (1.0 - ws).ln();
    if denom >= 0.0 {
        return cap;
    }
    let n = ((1.0 - confidence).max(f64::MIN_POSITIVE).ln() / denom).ceil();
    if n.is_finite() && n >= 0.0 { (n as usize).clamp(1, cap) } else { cap }
}

impl Ransac {
    /// A RANSAC with `config`.
    pub fn new(config: RansacConfig) -> Self {
        Self { config }
    }

    /// Runs the loop with a fresh workspace.
    pub fn run<E: Estimator>(&self, estimator: &E) -> Result<RansacOutcome<E::Model>, RansacError> {
        let mut ws = RansacWorkspace::new(estimator.len(), E::SAMPLE_SIZE, E::MAX_MODELS);
        self.run_with(estimator, &mut ws)
    }

    /// Runs the loop in `ws` (resized if it does not fit the estimator).
    pub fn run_with<E: Estimator>(
        &self,
        estimator: &E,
        ws: &mut RansacWorkspace<E::Model>,
    ) -> Result<RansacOutcome<E::Model>, RansacError> {
        let n = estimator.len();
        let s = E::SAMPLE_SIZE;
        if n < s || s == 0 {
            return Err(RansacError::InsufficientData { required: s, actual: n });
        }
        if ws.mask.len() != n || ws.sample.len() != s {
            *ws = RansacWorkspace::new(n, s, E::MAX_MODELS);
        }
        ws.models.clear();
        ws.models.reserve(E::MAX_MODELS);
        let t = self.config.threshold;
        let t2 = t * t;
        let mut rng = SplitMix64::new(self.config.seed);
        let mut best: Option<E::Model> = None;
        let mut best_cost = f64::INFINITY;
        let mut best_count = 0usize;
        let mut needed = self.config.max_iterations.max(1);
        let mut it = 0usize;
        // Guard against estimators whose samples are all degenerate.
        let mut draws = 0usize;
        let max_draws = self.config.max_iterations.saturating_mul(10).max(100);
        while it < needed.max(self.config.min_iterations).min(self.config.max_iterations.max(1)) {
            draws += 1;
            if draws > max_draws {
                break;
            }
            sample_distinct(&mut rng, n, &mut ws.sample);
            if estimator.is_degenerate_sample(&ws.sample) {
                continue;
            }
            it += 1;
            ws.models.clear();
            estimator.fit(&ws.sample, &mut ws.models);
            for model in ws.models.iter() {
                let mut cost = 0.0;
                let mut count = 0usize;
                for i in 0..n {
                    let r2 = estimator.residual_sq(model, i);
                    // NaN residuals count as outliers.
                    if r2 < t2 {
                        cost += r2;
                        count += 1;
                        ws.mask[i] = true;
                    } else {
                        cost += t2;
                        ws.mask[i] = false;
                    }
                    if cost >= best_cost {
                        break;
                    }
                }
                if cost < best_cost && count >= s {
                    best_cost = cost;
                    best_count = count;
                    best = Some(model.clone());
                    std::mem::swap(&mut ws.mask, &mut ws.best_mask);
                    let w = count as f64 / n as f64;
                    needed = adaptive_iterations(self.config.confidence, w, s, self.config.max_iterations.max(1));
                }
            }
        }
        match best {
            Some(model) => Ok(RansacOutcome { model, inliers: ws.best_mask.clone(), inlier_count: best_count, iterations: it }),
            None => Err(RansacError::NoConsensus { iterations: it, best_inliers: best_count }),
        }
    }
}

pub use crate::rng::SplitMix64;

/// Fills `out` with distinct indices in `0..n` (`out.len() ≤ n`).
fn sample_distinct(rng: &mut SplitMix64, n: usize, out: &mut [usize]) {
    let k = out.len();
    let mut filled = 0;
    while filled < k {
        let c = rng.below(n);
        if !out[..filled].contains(&c) {
            out[filled] = c;
            filled += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A 2-D line `a x + b y + c = 0` through two points.
    struct Line<'a>(&'a [(f64, f64)]);

    impl Estimator for Line<'_> {
        type Model = (f64, f64, f64);
        const SAMPLE_SIZE: usize = 2;
        const MAX_MODELS: usize = 1;
        fn len(&self) -> usize {
            self.0.len()
        }
        fn is_degenerate_sample(&self, s: &[usize]) -> bool {
            let (p, q) = (self.0[s[0]], self.0[s[1]]);
            (p.0 - q.0).hypot(p.1 - q.1) < 1e-12
        }
        fn fit(&self, s: &[usize], models: &mut Vec<Self::Model>) {
            let (p, q) = (self.0[s[0]], self.0[s[1]]);
            let (a, b) = (q.1 - p.1, p.0 - q.0);
            let norm = a.hypot(b);
            models.push((a / norm, b / norm, -(a * p.0 + b * p.1) / norm));
        }
        fn residual(&self, m: &Self::Model, i: usize) -> f64 {
            let p = self.0[i];
            (m.0 * p.0 + m.1 * p.1 + m.2).abs()
        }
    }

    fn data(seed: u64) -> (Vec<(f64, f64)>, Vec<bool>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut pts = Vec::new();
        let mut truth = Vec::new();
        for _ in 0..200 {
            if rng.random_bool(0.6) {
                let x = rng.random_range(-10.0..10.0);
                pts.push((x, 0.5 * x + 1.0 + rng.random_range(-0.05..0.05)));
                truth.push(true);
            } else {
                pts.push((rng.random_range(-10.0..10.0), rng.random_range(-10.0..10.0)));
                truth.push(false);
            }
        }
        (pts, truth)
    }

    #[test]
    fn finds_the_line_and_is_deterministic() {
        let (pts, truth) = data(7);
        let r = Ransac::new(RansacConfig { threshold: 0.1, ..RansacConfig::default() });
        let a = r.run(&Line(&pts)).unwrap();
        let b = r.run(&Line(&pts)).unwrap();
        assert_eq!(a, b);
        let (ma, mb, mc) = a.model;
        assert!((-ma / mb - 0.5).abs() < 0.02 && (-mc / mb - 1.0).abs() < 0.1, "{:?}", a.model);
        // Every true inlier is found; outliers that happen to lie near the line may be too.
        let missed = truth.iter().zip(&a.inliers).filter(|(t, f)| **t && !**f).count();
        assert_eq!(missed, 0);
        assert!(a.iterations < 100, "adaptive stopping should end early, ran {}", a.iterations);
    }

    #[test]
    fn too_few_data_and_no_consensus_are_errors() {
        let r = Ransac::default();
        assert_eq!(r.run(&Line(&[(0.0, 0.0)])), Err(RansacError::InsufficientData { required: 2, actual: 1 }));
        // All points identical: every sample is degenerate.
        let same = vec![(1.0, 1.0); 10];
        assert!(matches!(r.run(&Line(&same)), Err(RansacError::NoConsensus { iterations: 0, .. })));
    }

    #[test]
    fn adaptive_iteration_formula() {
        // w = 0.5, s = 4, p = 0.99: log(0.01)/log(1 − 1/16) = 71.4 → 72.
        assert_eq!(adaptive_iterations(0.99, 0.5, 4, 10_000), 72);
        assert_eq!(adaptive_iterations(0.99, 1.0, 4, 10_000), 1);
        assert_eq!(adaptive_iterations(0.99, 0.0, 4, 500), 500);
    }

    #[test]
    fn sampler_draws_distinct_uniform_indices() {
        let mut rng = SplitMix64::new(1);
        let mut counts = [0usize; 10];
        let mut out = [0usize; 4];
        for _ in 0..10_000 {
            sample_distinct(&mut rng, 10, &mut out);
            for (i, a) in out.iter().enumerate() {
                assert!(!out[i + 1..].contains(a));
                counts[*a] += 1;
            }
        }
        assert!(counts.iter().all(|&c| (3600..4400).contains(&c)), "{counts:?}");
    }
}
