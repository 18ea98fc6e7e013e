//! The paired analysis: the two arms of an experiment share their seeds (a baseline run and an
//! agentic run with the same seed see the same plant noise and start from the same networks),
//! so they are compared pair by pair. For each metric: the per-seed differences (agentic −
//! baseline), their mean with a 95 % confidence interval (Student's t, n − 1 degrees of
//! freedom), a paired t-test and an exact sign-flip permutation test (every one of the 2ⁿ sign
//! patterns of the differences; two-sided), both corrected for the number of tests in the report
//! with Holm's step-down method. Pairs whose runs are the same step for step (every episode
//! row equal: the supervisor never changed α) carry no information about the supervisor and are
//! named and counted out.

use std::collections::{BTreeMap, BTreeSet};

use statrs::distribution::{ContinuousCDF, StudentsT};

use crate::collect::{MergedEpisode, RunRow};
use crate::spec::Arm;

/// Seeds whose baseline and agentic runs recorded the same episodes, row for row.
pub fn identical_seeds(episodes: &[MergedEpisode]) -> BTreeSet<u64> {
    let mut by_seed: BTreeMap<u64, (Vec<&run_record::EpisodeRow>, Vec<&run_record::EpisodeRow>)> =
        BTreeMap::new();
    for e in episodes {
        let entry = by_seed.entry(e.seed).or_default();
        match e.arm {
            Arm::Baseline => entry.0.push(&e.row),
            Arm::Agentic => entry.1.push(&e.row),
        }
    }
    by_seed
        .into_iter()
        .filter(|(_, (b, a))| !b.is_empty() && b == a)
        .map(|(seed, _)| seed)
        .collect()
}

/// The (baseline, agentic) runs of each seed that has both, in seed order, without the seeds
/// in `skip`.
pub fn pairs<'a>(runs: &'a [RunRow], skip: &BTreeSet<u64>) -> Vec<(&'a RunRow, &'a RunRow)> {
    let find = |arm: Arm, seed: u64| runs.iter().find(|r| r.arm == arm && r.seed == seed);
    let seeds: BTreeSet<u64> = runs.iter().map(|r| r.seed).collect();
    seeds
        .into_iter()
        .filter(|s| !skip.contains(s))
        .filter_map(|s| Some((find(Arm::Baseline, s)?, find(Arm::Agentic, s)?)))
        .collect()
}

/// The mean of paired differences, its 95 % confidence interval and the paired t-test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairedT {
    /// Mean difference.
    pub mean: f64,
    /// Lower end of the 95 % confidence interval.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
    /// Two-sided p-value that the mean difference is 0.
    pub p: f64,
    /// Sample standard deviation of the differences.
    pub sd: f64,
}

/// The paired t-test of differences `d` (None with fewer than two or no variance).
pub fn paired_t(d: &[f64]) -> Option<PairedT> {
    if d.len() < 2 {
        return None;
    }
    let n = d.len() as f64;
    let mean = d.iter().sum::<f64>() / n;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    if var == 0.0 || !var.is_finite() {
        return None;
    }
    let se = (var / n).sqrt();
    let dist = StudentsT::new(0.0, 1.0, n - 1.0).ok()?;
    let q = dist.inverse_cdf(0.975);
    let t = mean / se;
    Some(PairedT {
        mean,
        lo: mean - q * se,
        hi: mean + q * se,
        p: 2.0 * (1.0 - dist.cdf(t.abs())),
        sd: var.sqrt(),
    })
}

/// The minimum detectable effect of a paired t-test at 80 % power and two-sided 5 %: the
/// smallest true mean difference that `n` pairs whose differences have standard deviation `sd`
/// would detect four times in five, by the usual approximation
/// (t₀.₉₇₅,ₙ₋₁ + t₀.₈₀,ₙ₋₁)·sd/√n. None with fewer than two pairs or a non-finite `sd`.
pub fn min_detectable_effect(sd: f64, n: usize) -> Option<f64> {
    if n < 2 || !sd.is_finite() {
        return None;
    }
    let dist = StudentsT::new(0.0, 1.0, n as f64 - 1.0).ok()?;
    Some((dist.inverse_cdf(0.975) + dist.inverse_cdf(0.80)) * sd / (n as f64).sqrt())
}

/// The text of the minimum-detectable-effect formula, for reports' headers.
pub const MDE_FORMULA: &str = "(t₀.₉₇₅,ₙ₋₁ + t₀.₈₀,ₙ₋₁)·SD/√n";

/// Where a reference effect lies against a confidence interval.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Against {
    /// The interval lies wholly on one side of it: an effect of that size is ruled out at 95 %.
    Excluded,
    /// Inside the interval or on one of its ends: not ruled out.
    Inside,
}

impl Against {
    /// Where `effect` lies against the interval [`lo`, `hi`] (an end counts as inside).
    pub fn of(lo: f64, hi: f64, effect: f64) -> Self {
        if effect < lo || effect > hi {
            Self::Excluded
        } else {
            Self::Inside
        }
    }

    /// The report's word.
    pub fn word(self) -> &'static str {
        match self {
            Self::Excluded => "excluded",
            Self::Inside => "inside",
        }
    }
}

/// Pearson's correlation of two equally long samples (None with fewer than three values or
/// no variance in either): how much pairing by seed can narrow an interval, since the variance
/// of a difference is var(a) + var(b) − 2·r·sd(a)·sd(b).
pub fn correlation(a: &[f64], b: &[f64]) -> Option<f64> {
    if a.len() != b.len() || a.len() < 3 {
        return None;
    }
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma).powi(2);
        sbb += (y - mb).powi(2);
    }
    let r = sab / (saa * sbb).sqrt();
    r.is_finite().then_some(r)
}

/// The words a report uses for one paired row, from its interval, its Holm-adjusted p and
/// where the paper's effect lies against it (`paper`: one entry per figure of the paper
/// compared; empty when the paper gives none): "no difference detected" when the interval holds
/// 0, else the side it lies on and whether that holds after Holm's correction; "no effect of the
/// paper's size" only when every paper figure is excluded.
pub fn reading(lo: f64, hi: f64, holm_p: Option<f64>, paper: &[Against]) -> String {
    let zero = if lo <= 0.0 && 0.0 <= hi {
        "no difference detected".to_owned()
    } else {
        let side = if lo > 0.0 {
            "higher (CI above 0"
        } else {
            "lower (CI below 0"
        };
        match holm_p {
            Some(p) if p < 0.05 => format!("{side}, holds after Holm)"),
            _ => format!("{side}, not after Holm)"),
        }
    };
    if paper.is_empty() {
        zero
    } else if paper.iter().all(|a| *a == Against::Excluded) {
        format!("{zero}; no effect of the paper's size")
    } else {
        format!("{zero}; the paper's effect not ruled out")
    }
}

/// Pairs above which the exact sign-flip test is not enumerated (2²⁰ patterns).
pub const SIGN_FLIP_MAX_PAIRS: usize = 20;

/// The exact two-sided sign-flip permutation test of differences `d`: the share of the 2ⁿ
/// sign patterns whose mean is at least as far from 0 as the observed one. Its smallest
/// possible value is 2/2ⁿ (0.25 with 3 pairs, 0.0625 with 5). None without differences, when
/// all are 0, when one is not a number (no sum is then "at least as far"), or beyond
/// [`SIGN_FLIP_MAX_PAIRS`].
pub fn sign_flip_p(d: &[f64]) -> Option<f64> {
    let n = d.len();
    if n == 0
        || n > SIGN_FLIP_MAX_PAIRS
        || d.iter().all(|x| *x == 0.0)
        || d.iter().any(|x| !x.is_finite())
    {
        return None;
    }
    let observed = d.iter().sum::<f64>().abs();
    // Sums equal up to rounding count as equal (the observed pattern is one of them).
    let tol = 1e-9 * d.iter().map(|x| x.abs()).sum::<f64>();
    let patterns = 1u32 << n;
    let extreme = (0..patterns)
        .filter(|mask| {
            let s: f64 = d
                .iter()
                .enumerate()
                .map(|(i, x)| if mask & (1 << i) != 0 { -x } else { *x })
                .sum();
            s.abs() >= observed - tol
        })
        .count();
    Some(extreme as f64 / f64::from(patterns))
}

/// Holm's step-down adjustment of a family of p-values (None entries are not tests and stay
/// None): the i-th smallest of m is multiplied by m − i + 1, made monotone, capped at 1.
pub fn holm(ps: &[Option<f64>]) -> Vec<Option<f64>> {
    let mut order: Vec<(usize, f64)> = ps
        .iter()
        .enumerate()
        .filter_map(|(i, p)| p.map(|p| (i, p)))
        .collect();
    order.sort_by(|a, b| a.1.total_cmp(&b.1));
    let m = order.len();
    let mut out = vec![None; ps.len()];
    let mut running = 0.0f64;
    for (rank, (i, p)) in order.into_iter().enumerate() {
        running = running.max(((m - rank) as f64 * p).min(1.0));
        out[i] = Some(running);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paired_t_test_matches_a_hand_computed_case() {
        // d = 1, 2, 3, 6: mean 3, sd √(14/3) = 2.1602, se 1.0801, t = 2.77746 on 3 df.
        // Student's t with 3 df has a closed-form CDF, F(t) = ½ + (x/(1 + x²) + atan x)/π with
        // x = t/√3: p = 2·(1 − F(2.77746)) = 0.069137, and F(3.182446) = 0.975.
        let r = paired_t(&[1.0, 2.0, 3.0, 6.0]).unwrap();
        assert!((r.mean - 3.0).abs() < 1e-12);
        let half = 3.182_446 * (14.0f64 / 3.0 / 4.0).sqrt();
        assert!((r.lo - (3.0 - half)).abs() < 1e-4, "{r:?}");
        assert!((r.hi - (3.0 + half)).abs() < 1e-4, "{r:?}");
        assert!((r.p - 0.069_137).abs() < 1e-5, "{r:?}");
        assert_eq!(paired_t(&[2.0]), None);
        assert_eq!(paired_t(&[2.0, 2.0, 2.0]), None);
    }

    #[test]
    fn the_detectable_effect_matches_a_hand_computed_case() {
        // n = 5, SD 10: t(0.975, 4) = 2.776445, t(0.80, 4) = 0.940965 (tables), so
        // (2.776445 + 0.940965)·10/√5 = 3.717410·4.472136 = 16.6248.
        let m = min_detectable_effect(10.0, 5).unwrap();
        assert!((m - 16.6248).abs() < 1e-3, "{m}");
        // n = 3, SD 4: t(0.975, 2) = 4.302653, t(0.80, 2) = 1.060660: 5.363313·4/√3 = 12.3861.
        let m = min_detectable_effect(4.0, 3).unwrap();
        assert!((m - 12.3861).abs() < 1e-3, "{m}");
        assert_eq!(min_detectable_effect(10.0, 1), None);
        assert_eq!(min_detectable_effect(f64::NAN, 5), None);
        // The t-test reports the SD it used: d = 1, 2, 3, 6 has SD √(14/3).
        let t = paired_t(&[1.0, 2.0, 3.0, 6.0]).unwrap();
        assert!((t.sd - (14.0f64 / 3.0).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn an_effect_is_excluded_only_when_the_interval_lies_wholly_on_one_side() {
        assert_eq!(Against::of(-10.0, 5.0, -23.0), Against::Excluded);
        assert_eq!(Against::of(-10.0, 5.0, 7.5), Against::Excluded);
        assert_eq!(Against::of(-10.0, 5.0, -3.0), Against::Inside);
        // An interval touching the effect does not exclude it.
        assert_eq!(Against::of(-23.0, 5.0, -23.0), Against::Inside);
        assert_eq!(Against::of(-10.0, 16.0, 16.0), Against::Inside);
        assert_eq!(Against::Excluded.word(), "excluded");
        let both = [Against::Excluded, Against::Excluded];
        assert_eq!(
            reading(-4.0, 2.0, Some(0.3), &both),
            "no difference detected; no effect of the paper's size"
        );
        assert_eq!(
            reading(-4.0, 2.0, Some(0.3), &[Against::Excluded, Against::Inside]),
            "no difference detected; the paper's effect not ruled out"
        );
        assert_eq!(
            reading(1.0, 2.0, Some(0.01), &[]),
            "higher (CI above 0, holds after Holm)"
        );
        // A CI off 0 whose test does not survive the correction says so.
        assert_eq!(
            reading(-8.5, -0.3, Some(0.08), &both),
            "lower (CI below 0, not after Holm); no effect of the paper's size"
        );
        // An interval ending at 0 holds it.
        assert_eq!(reading(-3.0, 0.0, None, &[]), "no difference detected");
        assert_eq!(
            reading(-3.0, -0.5, None, &[]),
            "lower (CI below 0, not after Holm)"
        );
    }

    #[test]
    fn the_correlation_matches_a_hand_computed_case() {
        // a = 1, 2, 3; b = 2, 4, 7: deviations −1, 0, 1 and −2.33, −0.33, 2.67: sab = 5,
        // saa = 2, sbb = 12.667; r = 5/√25.333 = 0.99340.
        let r = correlation(&[1.0, 2.0, 3.0], &[2.0, 4.0, 7.0]).unwrap();
        assert!((r - 0.993_399).abs() < 1e-5, "{r}");
        assert!((correlation(&[1.0, 2.0, 3.0], &[3.0, 2.0, 1.0]).unwrap() + 1.0).abs() < 1e-12);
        assert_eq!(correlation(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0]), None);
        assert_eq!(correlation(&[1.0, 2.0], &[1.0, 2.0]), None);
    }

    #[test]
    fn the_sign_flip_test_counts_the_patterns_by_hand() {
        // 3 positive differences: only the observed pattern and its mirror are as extreme.
        assert_eq!(sign_flip_p(&[1.0, 2.0, 3.0]), Some(0.25));
        // 1, 2, −3: sums ±0, ±2, ±4, ±6 … |sum| ≥ 0 for every pattern.
        assert_eq!(sign_flip_p(&[1.0, 2.0, -3.0]), Some(1.0));
        // 1, 1, 1, 5 (sum 8): patterns with |sum| ≥ 8 are (+,+,+,+) and (−,−,−,−) only,
        // and |±1 ±1 ±1 +5| reaches 8 only with all +: 2 of 16.
        assert_eq!(sign_flip_p(&[1.0, 1.0, 1.0, 5.0]), Some(0.125));
        // 1, 1, 4 (sum 6): |sum| = 6 for (+,+,+) and (−,−,−); 1 − 1 + 4 = 4 < 6: 2 of 8.
        assert_eq!(sign_flip_p(&[1.0, 1.0, 4.0]), Some(0.25));
        assert_eq!(sign_flip_p(&[]), None);
        // A difference that is not a number is no test (it made every pattern "not extreme": p 0).
        assert_eq!(sign_flip_p(&[1.0, f64::NAN, 3.0]), None);
        assert_eq!(sign_flip_p(&[0.0, 0.0]), None);
    }

    fn episode(arm: Arm, seed: u64, steps: u64, alpha: f64) -> MergedEpisode {
        MergedEpisode {
            arm,
            rep: seed as u32,
            seed,
            row: run_record::EpisodeRow {
                episode: 0,
                start_time_s: 0.0,
                end_time_s: steps as f64,
                steps,
                end: run_record::EpisodeEnd::Terminated,
                violated: true,
                peak_c: 57.1,
                danger_pct: 10.0,
                cpu_util_pct: 60.0,
                alpha,
                reward: 1.0,
            },
        }
    }

    #[test]
    fn a_pair_is_identical_only_when_every_episode_row_is() {
        let (b, a) = (Arm::Baseline, Arm::Agentic);
        let episodes = [
            // Seed 0: the same two episodes.
            episode(b, 0, 10, 0.5),
            episode(b, 0, 20, 0.4),
            episode(a, 0, 10, 0.5),
            episode(a, 0, 20, 0.4),
            // Seed 1: the same steps, another α at the end of the second.
            episode(b, 1, 10, 0.5),
            episode(b, 1, 20, 0.4),
            episode(a, 1, 10, 0.5),
            episode(a, 1, 20, 0.3),
            // Seed 2: one episode more.
            episode(b, 2, 10, 0.5),
            episode(a, 2, 10, 0.5),
            episode(a, 2, 5, 0.5),
            // Seed 3: a baseline only.
            episode(b, 3, 10, 0.5),
        ];
        assert_eq!(identical_seeds(&episodes), BTreeSet::from([0]));
    }

    #[test]
    fn holm_adjusts_in_step_down_order_and_skips_non_tests() {
        // p = 0.01, 0.04, 0.03 (m = 3): sorted 0.01·3 = 0.03, 0.03·2 = 0.06, 0.04·1 = 0.04 →
        // monotone 0.06.
        let adj = holm(&[Some(0.01), Some(0.04), None, Some(0.03)]);
        let want = [Some(0.03), Some(0.06), None, Some(0.06)];
        for (a, w) in adj.iter().zip(want) {
            match (a, w) {
                (Some(a), Some(w)) => assert!((a - w).abs() < 1e-12, "{adj:?}"),
                (None, None) => {}
                _ => panic!("{adj:?}"),
            }
        }
        assert_eq!(holm(&[Some(0.6), Some(0.7)]), vec![Some(1.0), Some(1.0)]);
    }
}
