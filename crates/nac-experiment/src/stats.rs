//! Statistics across seeds: median, mean, interquartile mean, and percentile-bootstrap 95%
//! confidence intervals from a seeded generator (the aggregate of a sweep).
//!
//! Values may be `+∞` (a trial that never reached a threshold, or whose gain left the stable
//! set): they sort last, so the median and the interquartile mean stay finite while fewer
//! than half (a quarter) of the values are infinite, and the mean is `+∞` as soon as one is.

use rand::RngExt;
use rand_pcg::Pcg64;

/// Which statistic of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Statistic {
    /// The median (the mean of the middle two for an even count).
    Median,
    /// The arithmetic mean.
    Mean,
    /// The interquartile mean: the mean of the values left after dropping the
    /// `floor(n/4)` smallest and the `floor(n/4)` largest (the 25% trimmed mean).
    Iqm,
}

impl Statistic {
    /// All three, in report order.
    pub const ALL: [Statistic; 3] = [Statistic::Median, Statistic::Mean, Statistic::Iqm];

    /// The column name.
    pub fn name(self) -> &'static str {
        match self {
            Statistic::Median => "median",
            Statistic::Mean => "mean",
            Statistic::Iqm => "iqm",
        }
    }

    /// The statistic of `sorted` (ascending by `f64::total_cmp`, not empty).
    pub fn of_sorted(self, sorted: &[f64]) -> f64 {
        let n = sorted.len();
        match self {
            Statistic::Median => {
                if n % 2 == 1 {
                    sorted[n / 2]
                } else {
                    0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
                }
            }
            Statistic::Mean => sorted.iter().sum::<f64>() / n as f64,
            Statistic::Iqm => {
                let cut = n / 4;
                let mid = &sorted[cut..n - cut];
                mid.iter().sum::<f64>() / mid.len() as f64
            }
        }
    }

    /// The statistic of `values` in any order; `NaN` when empty.
    pub fn of(self, values: &[f64]) -> f64 {
        if values.is_empty() {
            return f64::NAN;
        }
        let mut s = values.to_vec();
        s.sort_by(f64::total_cmp);
        self.of_sorted(&s)
    }
}

/// A statistic with its 95% confidence interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The statistic of the sample.
    pub value: f64,
    /// Lower end of the 95% interval.
    pub lo: f64,
    /// Upper end of the 95% interval.
    pub hi: f64,
}

/// The statistic of `values` with its percentile-bootstrap 95% interval: `resamples` samples
/// of `values.len()` draws with replacement from `rng`; the interval is the 2.5% and 97.5%
/// order statistics of the resampled statistics. All `NaN` when `values` is empty; `lo = hi =
/// value` for a single value.
pub fn bootstrap(values: &[f64], stat: Statistic, resamples: usize, rng: &mut Pcg64) -> Estimate {
    resample_from(values, values.len(), stat, resamples, rng)
}

/// [`bootstrap`] whose draws come from the first `pool` values only (`pool = values.len()`
/// is the bootstrap; a smaller pool is the broken resampler of the tests' twin).
fn resample_from(
    values: &[f64],
    pool: usize,
    stat: Statistic,
    resamples: usize,
    rng: &mut Pcg64,
) -> Estimate {
    let n = values.len();
    let value = stat.of(values);
    if n == 0 || resamples == 0 {
        return Estimate { value, lo: f64::NAN, hi: f64::NAN };
    }
    let mut draws = vec![0.0; n];
    let mut stats = Vec::with_capacity(resamples);
    for _ in 0..resamples {
        for d in draws.iter_mut() {
            *d = values[rng.random_range(0..pool)];
        }
        draws.sort_by(f64::total_cmp);
        stats.push(stat.of_sorted(&draws));
    }
    stats.sort_by(f64::total_cmp);
    let lo = stats[(0.025 * resamples as f64).floor() as usize];
    let hi = stats[((0.975 * resamples as f64).ceil() as usize).clamp(1, resamples) - 1];
    Estimate { value, lo, hi }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_distr::{Distribution, StandardNormal};

    #[test]
    fn the_statistics_of_small_samples() {
        let v = [5.0, 1.0, 3.0, 2.0, 4.0, 100.0, 0.0, 6.0];
        assert_eq!(Statistic::Median.of(&v), 3.5);
        assert_eq!(Statistic::Mean.of(&v), 121.0 / 8.0);
        // drops 0, 1 and 6, 100: mean of 2, 3, 4, 5
        assert_eq!(Statistic::Iqm.of(&v), 3.5);
        assert_eq!(Statistic::Iqm.of(&[1.0, 2.0, 3.0]), 2.0);
        let inf = f64::INFINITY;
        assert_eq!(Statistic::Median.of(&[1.0, inf, 2.0]), 2.0);
        assert_eq!(Statistic::Mean.of(&[1.0, inf, 2.0]), inf);
        assert_eq!(Statistic::Iqm.of(&[1.0, 2.0, 3.0, inf]), 2.5);
        assert!(Statistic::Median.of(&[]).is_nan());
        let one = bootstrap(&[2.0], Statistic::Mean, 100, &mut Pcg64::new(1, 1));
        assert_eq!((one.value, one.lo, one.hi), (2.0, 2.0, 2.0));
    }

    /// The interval of the mean of 20 standard normal draws covers the true mean 0 in about
    /// 95% of 400 samples (the percentile bootstrap under-covers a little at n = 20: about
    /// 93%), and its width is near `2·1.96/√20`. 400 repetitions give a binomial standard
    /// error of 1.3 points on the coverage: the band [0.88, 0.985] is ±4 of them around 93%.
    ///
    /// The twin, a broken resampler that draws its 20 values from the first half of the
    /// sample only, is caught by the coverage, not by the width: its intervals are as wide
    /// (20 draws from 10 values of the same spread) but centred on the half sample's mean,
    /// which strays from 0 by `1/√10` rather than `1/√20`, so they cover 0 in only about
    /// `P(|Z| < 1.96/√2) ≈ 83%` of the samples (below the band by 4 standard errors).
    #[test]
    fn bootstrap_intervals_cover_the_mean_at_the_stated_rate() {
        let coverage = |broken: bool| {
            let mut data_rng = Pcg64::new(2003, 7);
            let mut boot_rng = Pcg64::new(2003, 8);
            let (mut covered, mut width) = (0usize, 0.0);
            let reps = 400;
            for _ in 0..reps {
                let x: Vec<f64> = (0..20).map(|_| StandardNormal.sample(&mut data_rng)).collect();
                // the bootstrap itself, or the twin drawing from the first half only
                let e = if broken {
                    resample_from(&x, 10, Statistic::Mean, 1000, &mut boot_rng)
                } else {
                    bootstrap(&x, Statistic::Mean, 1000, &mut boot_rng)
                };
                covered += usize::from(e.lo <= 0.0 && 0.0 <= e.hi);
                width += (e.hi - e.lo) / reps as f64;
            }
            (covered as f64 / reps as f64, width)
        };
        let (c, w) = coverage(false);
        assert!((0.88..=0.985).contains(&c), "coverage {c}");
        let expected = 2.0 * 1.96 / 20f64.sqrt();
        // the mean width over 400 samples is good to a few percent; 10% is generous
        assert!((w / expected - 1.0).abs() < 0.1, "width {w}, expected about {expected}");
        let (cb, wb) = coverage(true);
        // the twin fails the coverage band ...
        assert!(!(0.88..=0.985).contains(&cb), "the broken resampler covers {cb}: not caught");
        // ... while its width alone would pass (what the text above says)
        assert!((wb / expected - 1.0).abs() < 0.15, "broken width {wb}, expected about {expected}");
        // the interval of the median and the IQM bracket the sample's statistic
        let mut rng = Pcg64::new(5, 5);
        let x: Vec<f64> = (0..15).map(|_| StandardNormal.sample(&mut rng)).collect();
        for s in Statistic::ALL {
            let e = bootstrap(&x, s, 2000, &mut rng);
            assert!(e.lo <= e.value && e.value <= e.hi, "{s:?}: {e:?}");
        }
    }
}
