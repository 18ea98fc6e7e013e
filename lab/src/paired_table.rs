//! The paired table every report shares (`astrea experiment`, `compare`, `sweep report`): per
//! row (a metric over a duration) the per-seed differences A − B, their mean with a 95 %
//! confidence interval, what the row could have detected (the minimum detectable effect for its
//! n and SD), how much the pairing helped (the arms' correlation), the paper's own effect where
//! the paper gives one, the p-values with the Holm family named, and the words the row allows.
//!
//! The words follow from the numbers: "no difference detected" when the CI holds 0, "no effect
//! of the paper's size" only when the CI excludes the paper's effect (both the paper's own
//! difference and its relative change applied to our baseline).

use std::fmt::Write as _;

use serde::Serialize;

use crate::paired::{self, Against};

/// One pair: the seed, and the values of the two sides (the difference is `a − b`; `b` is the
/// baseline side).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pair {
    /// The seed both runs share.
    pub seed: u64,
    /// Side A's value (the agentic arm in an experiment).
    pub a: f64,
    /// Side B's value (the baseline arm in an experiment).
    pub b: f64,
}

/// The paper's own means for the row's metric and experiment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperFigure {
    /// The paper's baseline mean.
    pub baseline: f64,
    /// The paper's agentic mean.
    pub agentic: f64,
}

impl PaperFigure {
    /// The paper's absolute difference, agentic − baseline.
    pub fn effect(self) -> f64 {
        self.agentic - self.baseline
    }

    /// The paper's relative change applied to `our_baseline` (None for a zero paper baseline).
    pub fn scaled(self, our_baseline: f64) -> Option<f64> {
        (self.baseline != 0.0).then(|| self.effect() / self.baseline * our_baseline)
    }
}

/// One row of a paired analysis: a metric over a duration, its pairs, the paper's figure.
#[derive(Debug, Clone, PartialEq)]
#[expect(missing_docs)]
pub struct PairedRow<'a> {
    pub metric: &'a str,
    /// Duration (`24 h`, `first 4 h`) or, in a sweep, the cell.
    pub duration: &'a str,
    /// The pairs counted (identical pairs already left out).
    pub pairs: Vec<Pair>,
    /// The paper's figure for this metric and experiment, if it gives one.
    pub paper: Option<PaperFigure>,
}

impl PairedRow<'_> {
    /// The differences a − b.
    pub fn diffs(&self) -> Vec<f64> {
        self.pairs.iter().map(|p| p.a - p.b).collect()
    }
}

/// One row of a paired analysis with its statistics (a row of `compare.csv`).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[expect(missing_docs)]
pub struct PairedStat {
    pub metric: String,
    /// Duration (`24 h`, `first 4 h`).
    pub duration: String,
    pub pairs: usize,
    /// Mean difference.
    pub mean: Option<f64>,
    /// 95 % CI, low.
    pub ci_lo: Option<f64>,
    /// 95 % CI, high.
    pub ci_hi: Option<f64>,
    /// Sample standard deviation of the differences.
    pub sd_diff: Option<f64>,
    /// Minimum detectable effect at 80 % power, two-sided 5 %, for this n and SD.
    pub mde: Option<f64>,
    /// Pearson correlation between the two sides' values over the pairs.
    pub arms_r: Option<f64>,
    /// Mean of side B (the baseline) over the pairs.
    pub b_mean: Option<f64>,
    /// The paper's own difference, agentic − baseline.
    pub paper_effect: Option<f64>,
    /// `excluded` or `inside`: the paper's own difference against the CI.
    pub paper_effect_vs_ci: Option<&'static str>,
    /// The paper's relative change applied to our baseline mean.
    pub paper_effect_scaled: Option<f64>,
    /// `excluded` or `inside`: the scaled paper effect against the CI.
    pub paper_effect_scaled_vs_ci: Option<&'static str>,
    /// Paired t-test p.
    pub t_p: Option<f64>,
    /// Paired t-test p, Holm-adjusted across the rows.
    pub t_p_holm: Option<f64>,
    /// Exact sign-flip p.
    pub sign_flip_p: Option<f64>,
    /// Sign-flip p, Holm-adjusted across the rows.
    pub sign_flip_p_holm: Option<f64>,
    /// The words the row allows (see [`paired::reading`]).
    pub reading: String,
}

impl PairedStat {
    /// The difference's 95 % interval, SD and MDE; for two or more pairs without variance
    /// (every difference the same: every pair 0 violations, say), that one difference as the
    /// interval and an SD and MDE of 0, as the headroom map's registration reads such a row.
    /// `None` for fewer than two pairs.
    pub fn interval(&self) -> Option<Interval> {
        match (self.ci_lo, self.ci_hi, self.mde) {
            (Some(lo), Some(hi), Some(mde)) => Some(Interval {
                lo,
                hi,
                sd: self.sd_diff,
                mde,
            }),
            _ if self.pairs >= 2 => self.mean.filter(|m| m.is_finite()).map(|m| Interval {
                lo: m,
                hi: m,
                sd: Some(0.0),
                mde: 0.0,
            }),
            _ => None,
        }
    }
}

/// A paired difference's 95 % interval, the SD of the differences and the MDE.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    /// 95 % interval, low.
    pub lo: f64,
    /// 95 % interval, high.
    pub hi: f64,
    /// Sample standard deviation of the differences.
    pub sd: Option<f64>,
    /// Minimum detectable effect at 80 % power, two-sided 5 %.
    pub mde: f64,
}

/// The statistics of each row, Holm across the rows (t-tests and sign-flip tests as two
/// families).
pub fn paired_stats(rows: &[PairedRow<'_>]) -> Vec<PairedStat> {
    let t: Vec<Option<paired::PairedT>> =
        rows.iter().map(|r| paired::paired_t(&r.diffs())).collect();
    let flip: Vec<Option<f64>> = rows
        .iter()
        .map(|r| {
            (r.pairs.len() >= 2)
                .then(|| paired::sign_flip_p(&r.diffs()))
                .flatten()
        })
        .collect();
    let t_holm = paired::holm(&t.iter().map(|x| x.map(|x| x.p)).collect::<Vec<_>>());
    let flip_holm = paired::holm(&flip);
    rows.iter()
        .enumerate()
        .map(|(k, row)| {
            let d = row.diffs();
            let n = d.len();
            let mean_of =
                |xs: &[f64]| (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64);
            let b: Vec<f64> = row.pairs.iter().map(|p| p.b).collect();
            let a: Vec<f64> = row.pairs.iter().map(|p| p.a).collect();
            let b_mean = mean_of(&b);
            let paper_effect = row.paper.map(PaperFigure::effect);
            let paper_effect_scaled = row.paper.zip(b_mean).and_then(|(p, m)| p.scaled(m));
            let ci = t[k].map(|t| (t.lo, t.hi));
            let against = |e: Option<f64>| ci.zip(e).map(|((lo, hi), e)| Against::of(lo, hi, e));
            let (own, scaled) = (against(paper_effect), against(paper_effect_scaled));
            let reading = match ci {
                Some((lo, hi)) => {
                    let paper: Vec<Against> = own.into_iter().chain(scaled).collect();
                    paired::reading(lo, hi, t_holm[k], &paper)
                }
                None if n < 2 => "too few pairs".to_owned(),
                None => "no variance: no test".to_owned(),
            };
            PairedStat {
                metric: row.metric.to_owned(),
                duration: row.duration.to_owned(),
                pairs: n,
                mean: mean_of(&d),
                ci_lo: t[k].map(|t| t.lo),
                ci_hi: t[k].map(|t| t.hi),
                sd_diff: t[k].map(|t| t.sd),
                mde: t[k].and_then(|t| paired::min_detectable_effect(t.sd, n)),
                arms_r: paired::correlation(&a, &b),
                b_mean,
                paper_effect,
                paper_effect_vs_ci: own.map(Against::word),
                paper_effect_scaled,
                paper_effect_scaled_vs_ci: scaled.map(Against::word),
                t_p: t[k].map(|t| t.p),
                t_p_holm: t_holm[k],
                sign_flip_p: flip[k],
                sign_flip_p_holm: flip_holm[k],
                reading,
            }
        })
        .collect()
}

/// A p-value to three decimals, "< 0.001" below that (never "0.000"), "–" where no test ran.
pub(crate) fn p_text(p: Option<f64>) -> String {
    match p {
        None => "–".to_owned(),
        Some(p) if p < 0.0005 => "< 0.001".to_owned(),
        Some(p) => format!("{p:.3}"),
    }
}

/// A number with a sign and two decimals, "–" for none.
pub fn signed(x: Option<f64>) -> String {
    x.map_or_else(|| "–".to_owned(), |v| format!("{v:+.2}"))
}

/// A number with two decimals, "–" for none.
pub fn plain(x: Option<f64>) -> String {
    x.map_or_else(|| "–".to_owned(), |v| format!("{v:.2}"))
}

/// The mean difference with its 95 % CI where there is one.
pub fn mean_ci_cell(mean: Option<f64>, lo: Option<f64>, hi: Option<f64>) -> String {
    match (mean, lo, hi) {
        (Some(m), Some(lo), Some(hi)) => format!("{m:+.2} [{lo:+.2}, {hi:+.2}]"),
        (Some(m), ..) => format!("{m:+.2}"),
        (None, ..) => "–".to_owned(),
    }
}

/// "p (Holm)", or "–" where no test ran.
pub fn p_holm(p: Option<f64>, adj: Option<f64>) -> String {
    match (p, adj) {
        (Some(_), Some(_)) => format!("{} ({})", p_text(p), p_text(adj)),
        _ => "–".to_owned(),
    }
}

/// The paper's-effect column of a row (` cell |`), or nothing where the table has none.
pub fn paper_column(st: &PairedStat, with_paper: bool) -> String {
    if !with_paper {
        return String::new();
    }
    let cell = paper_cell(
        st.paper_effect,
        st.paper_effect_vs_ci,
        st.paper_effect_scaled,
        st.paper_effect_scaled_vs_ci,
    );
    format!(" {cell} |")
}

/// The paper's effect cell: its own difference and the scaled one, each with its word ("–"
/// where the paper gives no figure).
pub fn paper_cell(
    own: Option<f64>,
    own_vs_ci: Option<&str>,
    scaled: Option<f64>,
    scaled_vs_ci: Option<&str>,
) -> String {
    let one = |x: Option<f64>, w: Option<&str>| match (x, w) {
        (Some(x), Some(w)) => format!("{x:+.2} {w}"),
        _ => signed(x),
    };
    match own {
        None => "–".to_owned(),
        Some(_) => format!("{} · {}", one(own, own_vs_ci), one(scaled, scaled_vs_ci)),
    }
}

/// What every paired table's header says: the detectable-effect formula, the correlation, the
/// paper's effect and the Holm families (`family`: what the rows are, e.g. "metric × duration").
pub fn header(stats: &[PairedStat], family: &str, with_paper: bool) -> String {
    let tests = stats.iter().filter(|s| s.t_p.is_some()).count();
    let flips = stats.iter().filter(|s| s.sign_flip_p.is_some()).count();
    let mut s = format!(
        "MDE: the minimum detectable effect, the true mean difference this row's n and SD of the \
         differences would detect with 80 % power at two-sided 5 %, {} (SD: sample standard \
         deviation of the differences). r: the correlation of the two sides' values over the \
         pairs (near 0, pairing by seed narrows the interval little). Holm's correction runs \
         across the {tests} paired t-tests of this table ({family}), and separately across its \
         {flips} sign-flip tests; no correction across reports.",
        paired::MDE_FORMULA
    );
    if with_paper {
        s.push_str(
            " Paper's effect: the paper's own difference agentic − baseline · the paper's \
             relative change applied to our baseline mean, each *excluded* (the CI lies wholly \
             on one side of it), *inside* (a CI touching it counts as inside), or – where the \
             paper gives no figure for the metric and experiment.",
        );
    }
    s.push_str(
        " Reading: \"no difference detected\" when the CI holds 0, else the CI's side and \
         whether its test holds after Holm; \"no effect of the paper's size\" only when both paper \
         figures are excluded.",
    );
    s
}

/// The table of a paired analysis: per row, the per-seed differences `names.0 − names.1`,
/// their mean with a 95 % CI, SD, MDE, r, the paper's effect (if `with_paper`), the paired t and
/// sign-flip tests (Holm across the rows) and the reading.
pub fn paired_table(
    s: &mut String,
    rows: &[PairedRow<'_>],
    names: (&str, &str),
    family: &str,
    with_paper: bool,
) {
    let stats = paired_stats(rows);
    let _ = writeln!(s, "{}\n", header(&stats, family, with_paper));
    let paper_head = if with_paper {
        " paper's effect (own · scaled) |"
    } else {
        ""
    };
    let _ = writeln!(
        s,
        "| metric | duration | pairs | differences (seed: {} − {}) | mean [95 % CI] | SD | MDE (80 %) | r |{paper_head} paired t p (Holm) | sign-flip p (Holm) | reading |\n|---|---|---|---|---|---|---|---|{}---|---|---|",
        names.0,
        names.1,
        if with_paper { "---|" } else { "" }
    );
    for (row, st) in rows.iter().zip(&stats) {
        let list: Vec<String> = row
            .pairs
            .iter()
            .map(|p| format!("{}: {:+.2}", p.seed, p.a - p.b))
            .collect();
        let mean = mean_ci_cell(st.mean, st.ci_lo, st.ci_hi);
        let paper = paper_column(st, with_paper);
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {mean} | {} | {} | {} |{paper} {} | {} | {} |",
            row.metric,
            row.duration,
            st.pairs,
            if list.is_empty() {
                "–".to_owned()
            } else {
                list.join(", ")
            },
            plain(st.sd_diff),
            plain(st.mde),
            plain(st.arms_r),
            p_holm(st.t_p, st.t_p_holm),
            p_holm(st.sign_flip_p, st.sign_flip_p_holm),
            st.reading
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_p_value_below_a_thousandth_is_not_shown_as_zero() {
        assert_eq!(p_text(Some(0.0004)), "< 0.001");
        assert_eq!(p_text(Some(0.0006)), "0.001");
        assert_eq!(p_text(Some(0.0123)), "0.012");
        assert_eq!(p_text(Some(1.0)), "1.000");
        assert_eq!(p_text(None), "–");
    }

    #[test]
    fn a_row_carries_its_detectable_effect_and_the_papers_effect_against_its_interval() {
        // Baseline 20, 30, 40, 50, 60 (mean 40); agentic 5 below, give or take: differences
        // −5, −3, −7, −4, −6 (mean −5, SD 1.5811). The paper: 40 → 16, an effect of −24, or
        // −60 % of our 40 = −24 too; both far below the CI [−6.96, −3.04].
        let pairs: Vec<Pair> = [
            (20.0, -5.0),
            (30.0, -3.0),
            (40.0, -7.0),
            (50.0, -4.0),
            (60.0, -6.0),
        ]
        .iter()
        .enumerate()
        .map(|(k, (b, d))| Pair {
            seed: k as u64,
            a: b + d,
            b: *b,
        })
        .collect();
        let paper = PaperFigure {
            baseline: 40.0,
            agentic: 16.0,
        };
        let rows = [
            PairedRow {
                metric: "violations",
                duration: "24 h",
                pairs: pairs.clone(),
                paper: Some(paper),
            },
            PairedRow {
                metric: "CPU",
                duration: "24 h",
                pairs: pairs[..1].to_vec(),
                paper: None,
            },
        ];
        let st = paired_stats(&rows);
        let v = &st[0];
        assert!((v.mean.unwrap() + 5.0).abs() < 1e-12);
        assert!((v.sd_diff.unwrap() - 2.5f64.sqrt()).abs() < 1e-12);
        // (2.776445 + 0.940965)·1.5811/√5 = 2.6286.
        assert!((v.mde.unwrap() - 2.6286).abs() < 1e-3, "{v:?}");
        assert_eq!(v.b_mean, Some(40.0));
        assert_eq!(v.paper_effect, Some(-24.0));
        assert!((v.paper_effect_scaled.unwrap() + 24.0).abs() < 1e-12);
        assert_eq!(v.paper_effect_vs_ci, Some("excluded"));
        assert_eq!(
            v.reading,
            "lower (CI below 0, holds after Holm); no effect of the paper's size"
        );
        // One pair: no interval, no test, no words beyond that.
        assert_eq!(st[1].reading, "too few pairs");
        assert_eq!(st[1].mde, None);
        let mut s = String::new();
        paired_table(
            &mut s,
            &rows,
            ("agentic", "baseline"),
            "metric × duration",
            true,
        );
        assert!(s.contains("| -24.00 excluded · -24.00 excluded |"), "{s}");
        assert!(
            s.contains("across the 1 paired t-tests of this table (metric × duration)"),
            "{s}"
        );
        assert!(s.contains("0: -5.00, 1: -3.00"), "{s}");
    }
}
