//! Few-run aggregate metrics as rliable defines them (Agarwal et al. 2021,
//! "Deep Reinforcement Learning at the Edge of the Statistical Precipice",
//! NeurIPS; the `rliable` library's `metrics.py` and `library.py`): the
//! interquartile mean, the probability of improvement, and their stratified
//! bootstrap intervals.
//!
//! Scores are given per *task* (here: a split of the environment), each a
//! list of *runs* (here: final-protocol runs, one per cell). rliable's
//! definitions, restated:
//! - **IQM**: the 25% trimmed mean of every score of every run and task
//!   (`scipy.stats.trim_mean(scores, 0.25, axis=None)`): sort all `n` values,
//!   drop `floor(n / 4)` from each end, average the rest.
//! - **Probability of improvement** of X over Y: per task, the Mann–Whitney
//!   U statistic over `n_x · n_y`, i.e. `P(x > y) + P(x = y) / 2` over every
//!   pair of a run of X and a run of Y (0.5 when the two are identical);
//!   averaged over tasks.
//! - **Stratified bootstrap**: each resample draws, for every task on its
//!   own, as many runs as the task has, with replacement (the strata are the
//!   tasks); the probability of improvement resamples X and Y independently,
//!   each stratified. The interval is the percentile interval of the
//!   statistic over the resamples.
//!
//! Quantiles follow [`crate::stats`]: the value at rank `round(p · (n − 1))`.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::stats::{Bootstrap, Interval};

/// Scores per task, each task's runs.
pub type Tasks = [Vec<f64>];

/// The interquartile mean of every value of `tasks` (0 with none).
pub fn iqm(tasks: &Tasks) -> f64 {
    let mut all: Vec<f64> = tasks.iter().flatten().copied().collect();
    if all.is_empty() {
        return 0.0;
    }
    all.sort_by(f64::total_cmp);
    let cut = all.len() / 4;
    let kept = &all[cut..all.len() - cut];
    kept.iter().sum::<f64>() / kept.len() as f64
}

/// `P(x > y) + P(x = y) / 2` over all pairs of one task's runs (0.5 when
/// either side has no run: no evidence either way).
pub fn improvement(x: &[f64], y: &[f64]) -> f64 {
    if x.is_empty() || y.is_empty() {
        return 0.5;
    }
    let mut u = 0.0;
    for a in x {
        for b in y {
            if a > b {
                u += 1.0;
            } else if a == b {
                u += 0.5;
            }
        }
    }
    u / (x.len() * y.len()) as f64
}

/// The probability of improvement of `x` over `y`, averaged over tasks (the
/// two hold the same tasks, in the same order).
pub fn probability_of_improvement(x: &Tasks, y: &Tasks) -> f64 {
    let n = x.len().min(y.len());
    if n == 0 {
        return 0.5;
    }
    (0..n).map(|t| improvement(&x[t], &y[t])).sum::<f64>() / n as f64
}

/// One stratified resample of `tasks` into `out`: each task's runs drawn
/// with replacement, as many as it has.
fn resample(rng: &mut ChaCha8Rng, tasks: &Tasks, out: &mut [Vec<f64>]) {
    for (task, o) in tasks.iter().zip(out.iter_mut()) {
        o.clear();
        let n = task.len();
        o.extend((0..n).map(|_| task[rng.random_range(0..n)]));
    }
}

/// The percentile interval of sorted statistics at `level`.
fn percentile(mut stats: Vec<f64>, level: f64) -> Interval {
    stats.sort_by(f64::total_cmp);
    let at = |p: f64| {
        let i = (p * (stats.len() - 1) as f64).round() as usize;
        stats[i.min(stats.len() - 1)]
    };
    let tail = (1.0 - level) / 2.0;
    Interval {
        lo: at(tail),
        hi: at(1.0 - tail),
    }
}

/// The stratified-bootstrap interval of `stat` over `tasks` (`None` without
/// any run or resample).
pub fn interval(boot: &Bootstrap, tasks: &Tasks, stat: impl Fn(&Tasks) -> f64) -> Option<Interval> {
    if boot.resamples == 0 || tasks.iter().all(Vec::is_empty) {
        return None;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(boot.seed);
    let mut draw = vec![Vec::new(); tasks.len()];
    let stats = (0..boot.resamples)
        .map(|_| {
            resample(&mut rng, tasks, &mut draw);
            stat(&draw)
        })
        .collect();
    Some(percentile(stats, boot.level))
}

/// The stratified-bootstrap interval of a statistic of two samples, each
/// resampled on its own (rliable's `StratifiedIndependentBootstrap`).
pub fn interval2(
    boot: &Bootstrap,
    x: &Tasks,
    y: &Tasks,
    stat: impl Fn(&Tasks, &Tasks) -> f64,
) -> Option<Interval> {
    if boot.resamples == 0 || x.iter().all(Vec::is_empty) || y.iter().all(Vec::is_empty) {
        return None;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(boot.seed);
    let (mut dx, mut dy) = (vec![Vec::new(); x.len()], vec![Vec::new(); y.len()]);
    let stats = (0..boot.resamples)
        .map(|_| {
            resample(&mut rng, x, &mut dx);
            resample(&mut rng, y, &mut dy);
            stat(&dx, &dy)
        })
        .collect();
    Some(percentile(stats, boot.level))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one(xs: &[f64]) -> Vec<Vec<f64>> {
        vec![xs.to_vec()]
    }

    /// scipy's `trim_mean(x, 0.25)` by hand.
    #[test]
    fn iqm_of_known_vectors() {
        // Eight values: drop 2 from each end of 0..=7 -> mean of 2, 3, 4, 5.
        let v: Vec<f64> = (0..8).rev().map(f64::from).collect();
        assert_eq!(iqm(&one(&v)), 3.5);
        // Ten values: floor(10 / 4) = 2 cut each side; an outlier is gone.
        let v = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 1000.0];
        assert_eq!(iqm(&one(&v)), (3.0 + 4.0 + 5.0 + 6.0 + 7.0 + 8.0) / 6.0);
        // Three values: nothing cut (floor(3 / 4) = 0): the mean.
        assert_eq!(iqm(&one(&[0.0, 0.5, 1.0])), 0.5);
        // Tasks pool: [0, 10] and [1, 2, 3, 4, 5, 6] -> 8 values, cut 2 each side.
        let t = vec![vec![0.0, 10.0], vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]];
        assert_eq!(iqm(&t), 3.5);
        assert_eq!(iqm(&[]), 0.0);
    }

    #[test]
    fn probability_of_improvement_of_dominated_equal_and_mixed_samples() {
        let lo = one(&[0.1, 0.2, 0.3]);
        let hi = one(&[0.5, 0.6]);
        assert_eq!(probability_of_improvement(&hi, &lo), 1.0);
        assert_eq!(probability_of_improvement(&lo, &hi), 0.0);
        assert_eq!(probability_of_improvement(&lo, &lo), 0.5);
        // Ties count half: x = [1, 0] over y = [0]: (1 + 0.5) / 2.
        assert_eq!(
            probability_of_improvement(&one(&[1.0, 0.0]), &one(&[0.0])),
            0.75
        );
        // Averaged over tasks: 1 on the first, 0.5 on the second.
        let x = vec![vec![1.0], vec![0.5]];
        let y = vec![vec![0.0], vec![0.5]];
        assert_eq!(probability_of_improvement(&x, &y), 0.75);
    }

    /// The bootstrap contains its point estimate, repeats from its seed, and
    /// resamples each task on its own.
    #[test]
    fn stratified_intervals() {
        let boot = Bootstrap {
            resamples: 2000,
            ..Bootstrap::default()
        };
        let x: Vec<Vec<f64>> = vec![
            (0..15).map(|k| (f64::from(k) * 0.37).sin()).collect(),
            (0..15).map(|k| (f64::from(k) * 0.11).cos()).collect(),
        ];
        let i = interval(&boot, &x, iqm).unwrap();
        let point = iqm(&x);
        assert!(i.lo <= point && point <= i.hi, "{i:?} around {point}");
        assert_eq!(
            Some(i),
            interval(&boot, &x, iqm),
            "same seed, same interval"
        );
        let other = interval(&Bootstrap { seed: 9, ..boot }, &x, iqm).unwrap();
        assert_ne!(i, other);
        // Strata: a task whose runs all agree stays put in every resample, so
        // a statistic of that task alone has a point interval.
        let t = vec![vec![0.25; 4], vec![0.0, 1.0]];
        let only_first = interval(&boot, &t, |d: &Tasks| d[0].iter().sum::<f64>()).unwrap();
        assert_eq!((only_first.lo, only_first.hi), (1.0, 1.0));
        let y = vec![vec![-1.0; 3], vec![-1.0; 3]];
        let p = interval2(&boot, &x, &y, probability_of_improvement).unwrap();
        assert_eq!((p.lo, p.hi), (1.0, 1.0), "x dominates y in every resample");
        let p = interval2(&boot, &x, &x, probability_of_improvement).unwrap();
        assert!(p.lo < 0.5 && 0.5 < p.hi, "{p:?}");
        assert!(interval(&boot, &[vec![]], iqm).is_none());
    }
}
