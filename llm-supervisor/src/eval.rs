//! `llm-supervisor eval`: decision quality and speed of a backend on generated windows.
//!
//! Cases cycle through the nine combinations of the prompt's duration class and danger class
//! (low, medium, high each), so every utilisation regime and every "mixed" case is covered;
//! within a class the values, the gradient (0.01–0.3 °C/step, both sides of the prompt's 0.1),
//! the current α (0.05–0.8) and the episode count (1–30) are drawn from a seeded generator.
//!
//! Reported (one JSON object): `valid_rate` (answers that parse into a valid call),
//! `agreement_with_rules` (same tool as [`crate::backend::rules`] for the lever),
//! `alpha_in_range_rate` (the value inside the called tool's range, whatever the lever),
//! `latency_s` of each decision (p50, p90, p95, max of the wall time of the backend call, the
//! cached prefix reused; for the openai backend, the whole request),
//! `uncached_latency_s` (the same decision with the whole prompt decoded, on a spread subset),
//! `prompt_tps` and `gen_tps` (total tokens over total time, cached decisions), and `rss_mb`
//! (the process's peak resident memory).

use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use tracing::warn;

use ipc_types::Lever;

use crate::backend::Backend;
use crate::backend::rules;
use crate::tool_call::in_range;
use crate::window::WindowStats;

/// Settings of one evaluation.
#[derive(Debug, Clone, Copy)]
pub struct EvalConfig {
    /// Windows to generate.
    pub cases: usize,
    /// Seed of the generator.
    pub seed: u32,
    /// How many of the cases are also answered without the cached prefix.
    pub uncached_cases: usize,
    /// The lever the backend moves (its rules are the agreement's yardstick).
    pub lever: Lever,
}

/// Percentiles of a latency, s.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Latency {
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Maximum.
    pub max: f64,
}

/// Median of the uncached latency, s.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Median {
    /// Median.
    pub p50: f64,
}

/// The evaluation's result, printed as JSON.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct EvalResult {
    /// Cases run.
    pub cases: usize,
    /// Share of answers that are a valid call.
    pub valid_rate: f64,
    /// Share of cases where the backend called the same tool as the rules.
    pub agreement_with_rules: f64,
    /// Share of cases whose α is inside the called tool's range.
    pub alpha_in_range_rate: f64,
    /// Decision latency with the cached prefix.
    pub latency_s: Latency,
    /// Decision latency without it.
    pub uncached_latency_s: Median,
    /// Prompt processing, tokens/s.
    pub prompt_tps: f64,
    /// Generation, tokens/s.
    pub gen_tps: f64,
    /// Peak resident memory, MB.
    pub rss_mb: f64,
}

/// The generated window of case `i`.
pub fn case(i: usize, rng: &mut ChaCha8Rng) -> WindowStats {
    let duration = match i % 3 {
        0 => rng.random_range(1.0..10.0),
        1 => rng.random_range(10.0..=60.0),
        _ => rng.random_range(60.5..300.0),
    };
    let danger = match (i / 3) % 3 {
        0 => rng.random_range(0.0..20.0),
        1 => rng.random_range(20.0..=60.0),
        _ => rng.random_range(60.5..100.0),
    };
    let round = |x: f64, d: i32| (x * 10f64.powi(d)).round() / 10f64.powi(d);
    WindowStats {
        window_id: i as u64,
        end_s: (i as f64 + 1.0) * 3600.0,
        episodes: rng.random_range(1..=30),
        avg_duration_steps: round(duration, 1),
        avg_gradient: round(rng.random_range(0.01..0.3), 4),
        avg_danger_pct: round(danger, 1),
        current_alpha: round(rng.random_range(0.05..0.8), 3),
        current_levers: crate::window::CurrentLevers::DEFAULTS,
        limit_c: 60.0,
    }
}

/// Runs the evaluation; an error when no case gave a valid answer (a server out of reach,
/// say), with the first case's error.
pub fn run(cfg: &EvalConfig, backend: &mut dyn Backend) -> anyhow::Result<EvalResult> {
    if cfg.cases == 0 {
        return Err(ipc_types::exit::usage(
            "--cases must be at least 1 (the number of windows to evaluate)",
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(u64::from(cfg.seed));
    let bar = ProgressBar::new(cfg.cases as u64);
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {elapsed} (eta {eta}) {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_prefix(backend.name());
    let uncached_every = cfg
        .cases
        .checked_div(cfg.uncached_cases)
        .map_or(usize::MAX, |k| k.max(1));
    let (mut valid, mut agree, mut in_range_n) = (0_usize, 0_usize, 0_usize);
    let mut first_error: Option<String> = None;
    let mut latencies = Vec::with_capacity(cfg.cases);
    let mut uncached = Vec::new();
    let mut speed = Speed::default();
    for i in 0..cfg.cases {
        let w = case(i, &mut rng);
        let started = Instant::now();
        let result = backend.recommend(&w);
        latencies.push(started.elapsed().as_secs_f64());
        match result {
            Ok(r) => {
                valid += 1;
                if r.tool == rules::decide_lever(&w, cfg.lever).0 {
                    agree += 1;
                }
                if in_range(r.tool, r.alpha) {
                    in_range_n += 1;
                }
                speed.add(&r);
                bar.set_message(format!("{} {:.2}", r.tool, r.alpha));
            }
            Err(e) => {
                warn!(case = i, error = %e, "invalid answer");
                first_error.get_or_insert_with(|| e.to_string());
            }
        }
        if i % uncached_every == 0 && uncached.len() < cfg.uncached_cases {
            let started = Instant::now();
            if let Err(e) = backend.recommend_uncached(&w) {
                warn!(case = i, error = %e, "invalid answer (uncached)");
            }
            uncached.push(started.elapsed().as_secs_f64());
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    if let (0, Some(e)) = (valid, &first_error) {
        anyhow::bail!(
            "no case of {} gave a valid answer (a server out of reach, say), so there is \
             nothing to evaluate; the first error: {e}",
            cfg.cases
        );
    }
    let n = cfg.cases as f64;
    Ok(EvalResult {
        cases: cfg.cases,
        valid_rate: valid as f64 / n,
        agreement_with_rules: agree as f64 / n,
        alpha_in_range_rate: in_range_n as f64 / n,
        latency_s: Latency {
            p50: percentile(&mut latencies, 0.5),
            p90: percentile(&mut latencies, 0.9),
            p95: percentile(&mut latencies, 0.95),
            max: percentile(&mut latencies, 1.0),
        },
        uncached_latency_s: Median {
            p50: percentile(&mut uncached, 0.5),
        },
        prompt_tps: Speed::rate(speed.prompt),
        gen_tps: Speed::rate(speed.generated),
        rss_mb: peak_rss_mb(),
    })
}

/// Tokens and the seconds they took, prompt and generation, over the answers that report them.
#[derive(Default)]
struct Speed {
    prompt: (f64, f64),
    generated: (f64, f64),
}

impl Speed {
    fn add(&mut self, r: &crate::backend::Recommendation) {
        for (acc, tokens, per_s) in [
            (&mut self.prompt, r.prompt_tokens, r.prompt_tokens_per_s),
            (&mut self.generated, r.generated_tokens, r.gen_tokens_per_s),
        ] {
            if per_s > 0.0 {
                acc.0 += f64::from(tokens);
                acc.1 += f64::from(tokens) / f64::from(per_s);
            }
        }
    }

    /// Tokens per second, 0 where none were timed.
    fn rate((tokens, s): (f64, f64)) -> f64 {
        if s > 0.0 { tokens / s } else { 0.0 }
    }
}

/// The `q` quantile (nearest rank) of `xs`; 0 for none.
pub fn percentile(xs: &mut [f64], q: f64) -> f64 {
    if xs.is_empty() {
        return 0.0;
    }
    xs.sort_by(f64::total_cmp);
    let rank = ((q * xs.len() as f64).ceil() as usize).clamp(1, xs.len());
    xs[rank - 1]
}

/// Peak resident memory of this process (`VmHWM`), MB; 0 where `/proc` has none.
pub fn peak_rss_mb() -> f64 {
    let Ok(status) = std::fs::read_to_string("/proc/self/status") else {
        return 0.0;
    };
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map_or(0.0, |kb| kb / 1024.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::rules::{RulesBackend, Utilisation, classify};
    use crate::backend::{BackendError, Recommendation};

    #[test]
    fn cases_span_every_regime() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let classes: Vec<Utilisation> = (0..9).map(|i| classify(&case(i, &mut rng))).collect();
        for c in [
            Utilisation::Low,
            Utilisation::Medium,
            Utilisation::High,
            Utilisation::Mixed,
        ] {
            assert!(classes.contains(&c), "{c:?} missing: {classes:?}");
        }
    }

    /// Answers as the rules every `every`-th case, else fails as a server out of reach does.
    struct Flaky {
        every: usize,
        seen: usize,
    }

    impl Backend for Flaky {
        fn name(&self) -> &'static str {
            "flaky"
        }
        fn recommend(&mut self, w: &WindowStats) -> Result<Recommendation, BackendError> {
            self.seen += 1;
            if self.seen % self.every == 0 {
                RulesBackend::default().recommend(w)
            } else {
                Err(BackendError::Failed(
                    "cannot reach http://127.0.0.1:1".into(),
                ))
            }
        }
    }

    /// Regression: no case at all was a failed run (exit 1), not a bad command line (2).
    #[test]
    fn an_evaluation_of_no_case_is_a_usage_error() {
        let cfg = EvalConfig {
            cases: 0,
            seed: 1,
            uncached_cases: 0,
            lever: Lever::Alpha,
        };
        let e = run(&cfg, &mut RulesBackend::default()).unwrap_err();
        assert_eq!(ipc_types::exit::code_of(&e), ipc_types::exit::USAGE);
        assert!(e.to_string().contains("--cases must be at least 1"), "{e}");
    }

    /// Regression: an evaluation of a server out of reach reported a valid rate of 0 and
    /// ended as a success.
    #[test]
    fn an_evaluation_with_no_answer_fails_with_the_first_error() {
        let cfg = EvalConfig {
            cases: 6,
            seed: 1,
            uncached_cases: 0,
            lever: Lever::Alpha,
        };
        let mut never = Flaky {
            every: usize::MAX,
            seen: 0,
        };
        let e = run(&cfg, &mut never).unwrap_err().to_string();
        assert!(
            e.contains("no case of 6 gave a valid answer") && e.contains("cannot reach"),
            "{e}"
        );
        let half = run(&cfg, &mut Flaky { every: 2, seen: 0 }).unwrap();
        assert!((half.valid_rate - 0.5).abs() < 1e-12, "{half:?}");
    }

    #[test]
    fn rules_agree_with_themselves_and_report_the_fields() {
        let cfg = EvalConfig {
            cases: 200,
            seed: 3,
            uncached_cases: 5,
            lever: Lever::Alpha,
        };
        let r = run(&cfg, &mut RulesBackend::default()).unwrap();
        assert_eq!(r.cases, 200);
        assert_eq!(
            (r.valid_rate, r.agreement_with_rules, r.alpha_in_range_rate),
            (1.0, 1.0, 1.0)
        );
        let text = serde_json::to_string(&r).unwrap();
        let keys = [
            "cases",
            "valid_rate",
            "agreement_with_rules",
            "alpha_in_range_rate",
            "latency_s",
            "uncached_latency_s",
            "prompt_tps",
            "gen_tps",
            "rss_mb",
        ];
        let at: Vec<usize> = keys
            .iter()
            .map(|k| text.find(&format!("\"{k}\":")).unwrap())
            .collect();
        assert!(at.windows(2).all(|w| w[0] < w[1]), "{text}");
        let json: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(json.as_object().unwrap().len(), keys.len(), "{text}");
        assert!(json["latency_s"]["p90"].is_number());
        assert!(json["latency_s"]["p95"].is_number());
        assert!(json["uncached_latency_s"]["p50"].is_number());
    }

    #[test]
    fn percentiles_by_nearest_rank() {
        let mut xs = vec![5.0, 1.0, 3.0, 2.0, 4.0];
        assert_eq!(percentile(&mut xs, 0.5), 3.0);
        assert_eq!(percentile(&mut xs, 0.9), 5.0);
        assert_eq!(percentile(&mut xs, 1.0), 5.0);
        assert_eq!(percentile(&mut [], 0.5), 0.0);
    }
}
