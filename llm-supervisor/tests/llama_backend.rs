//! The llama backend and the answer grammar against the real SmolLM2 model (fetched by
//! scripts/bootstrap). The model is loaded once for the whole file (llama.cpp's backend can be
//! initialised once per process) and the tests are kept few and short.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;
use std::sync::{Mutex, OnceLock};

use ipc_types::LeverTool;
use llm_supervisor::backend::BackendError;
use llm_supervisor::backend::llama::{LlamaConfig, LlamaEngine};
use llm_supervisor::grammar::ToolGrammar;
use llm_supervisor::prompt::{PromptSet, PromptVersion};
use llm_supervisor::tool_call::in_range;
use llm_supervisor::window::WindowStats;

fn model_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models/SmolLM2-135M-Instruct.Q4_1.gguf")
}

fn engine() -> &'static LlamaEngine {
    static ENGINE: OnceLock<LlamaEngine> = OnceLock::new();
    ENGINE.get_or_init(|| {
        let path = model_path();
        assert!(
            path.is_file(),
            "{} missing: run scripts/bootstrap",
            path.display()
        );
        LlamaEngine::load(LlamaConfig {
            model: path,
            ..LlamaConfig::default()
        })
        .unwrap()
    })
}

/// Serialises the tests that run the model (one core's worth of work at a time).
fn lock() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// An answer in the form of `v`: v1 writes JSON with a space after `:` and `,`, v2 none.
fn call(v: PromptVersion, name: &str, args: &str) -> String {
    let json = format!("{{\"name\": \"{name}\", \"arguments\": {args}}}");
    let json = match v {
        PromptVersion::V1 => json,
        PromptVersion::V2 => json.replace(": ", ":").replace(", ", ","),
    };
    format!("Short episodes, explore more.\n{json}")
}

fn alpha(v: PromptVersion, name: &str, a: &str) -> String {
    call(v, name, &format!("{{\"alpha\": {a}}}"))
}

/// The longest justification line each version allows.
fn max_line(v: PromptVersion) -> usize {
    match v {
        PromptVersion::V1 => 80,
        PromptVersion::V2 => 32,
    }
}

#[test]
fn the_grammar_accepts_every_tool_and_both_ends_of_every_range() {
    let _g = lock();
    let model = engine().model();
    for v in PromptVersion::ALL {
        let mut g = ToolGrammar::new(model, PromptSet::new(v).unwrap().grammar()).unwrap();
        let longest = format!(
            "{}\n{}",
            "x".repeat(max_line(v)),
            call(v, "keep_alpha", "{}").split_once('\n').unwrap().1
        );
        let good = [
            alpha(v, "increase_exploration", "0.4"),
            alpha(v, "increase_exploration", "0.40"),
            alpha(v, "increase_exploration", "0.56"),
            alpha(v, "increase_exploration", "0.8"),
            alpha(v, "increase_exploration", "0.80"),
            alpha(v, "moderate_exploration", "0.2"),
            alpha(v, "moderate_exploration", "0.20"),
            alpha(v, "moderate_exploration", "0.33"),
            alpha(v, "moderate_exploration", "0.4"),
            alpha(v, "moderate_exploration", "0.40"),
            alpha(v, "decrease_exploration", "0.05"),
            alpha(v, "decrease_exploration", "0.1"),
            alpha(v, "decrease_exploration", "0.19"),
            alpha(v, "decrease_exploration", "0.2"),
            alpha(v, "decrease_exploration", "0.20"),
            call(v, "keep_alpha", "{}"),
            call(v, "reset_alpha", "{}"),
            longest,
        ];
        for text in &good {
            assert!(g.accepts(model, text), "{v} should accept: {text:?}");
            // What the grammar accepts, the parser accepts, inside the tool's range.
            let a = llm_supervisor::tool_call::parse_answer(text, 0.3).unwrap();
            assert!(in_range(a.tool, a.alpha), "{text}");
        }
    }
}

#[test]
fn the_grammar_rejects_everything_outside() {
    let _g = lock();
    let model = engine().model();
    for v in PromptVersion::ALL {
        let mut g = ToolGrammar::new(model, PromptSet::new(v).unwrap().grammar()).unwrap();
        let keep = call(v, "keep_alpha", "{}");
        let keep_json = keep.split_once('\n').unwrap().1.to_owned();
        let other = match v {
            PromptVersion::V1 => PromptVersion::V2,
            PromptVersion::V2 => PromptVersion::V1,
        };
        let bad = [
            // α just outside each range, or malformed.
            alpha(v, "increase_exploration", "0.39"),
            alpha(v, "increase_exploration", "0.81"),
            alpha(v, "increase_exploration", "0.9"),
            alpha(v, "increase_exploration", "1.0"),
            alpha(v, "increase_exploration", "0.405"),
            alpha(v, "moderate_exploration", "0.19"),
            alpha(v, "moderate_exploration", "0.41"),
            alpha(v, "moderate_exploration", "0.5"),
            alpha(v, "decrease_exploration", "0.04"),
            alpha(v, "decrease_exploration", "0.0"),
            alpha(v, "decrease_exploration", "0.21"),
            alpha(v, "decrease_exploration", "0.3"),
            alpha(v, "increase_exploration", "-0.5"),
            alpha(v, "increase_exploration", ".5"),
            alpha(v, "increase_exploration", "\"0.5\""),
            // Wrong arguments, unknown tools.
            call(v, "increase_exploration", "{}"),
            alpha(v, "keep_alpha", "0.3"),
            alpha(v, "reset_alpha", "0.2"),
            alpha(v, "explode", "0.5"),
            // The other version's JSON spacing.
            call(other, "keep_alpha", "{}"),
            alpha(other, "moderate_exploration", "0.3"),
            // Wrong shape.
            keep_json.clone(),
            format!("Why.\nStill why.\n{keep_json}"),
            format!("{}\n{keep_json}", "x".repeat(max_line(v) + 1)),
            format!("{keep} and more"),
            format!("{keep}\n"),
            format!("Keep it {keep_json}"),
            // Incomplete: the end is not allowed before the call is closed.
            keep.trim_end_matches('}').to_owned() + "}",
            "Short episodes.".to_owned(),
        ];
        for text in &bad {
            assert!(!g.accepts(model, text), "{v} should reject: {text:?}");
        }
    }
}

/// Each other lever's generated grammar: every value of each of its tools accepted (and
/// parsed back to itself), the values just outside the range, the other decimals, α's tools
/// and another lever's tools rejected.
#[test]
fn each_levers_grammar_accepts_exactly_its_tools_values() {
    use ipc_types::Lever;
    use llm_supervisor::lever_tools::{decimals, values};
    use llm_supervisor::tool_call::parse_answer_for;
    let _g = lock();
    let model = engine().model();
    let why = "Short episodes.";
    let text =
        |name: &str, args: &str| format!("{why}\n{{\"name\":\"{name}\",\"arguments\":{args}}}");
    for lever in [
        Lever::SafetyWeight,
        Lever::UtilisationWeight,
        Lever::CostTarget,
    ] {
        let p = PromptSet::for_lever(PromptVersion::V2, lever).unwrap();
        let mut g = ToolGrammar::new(model, p.grammar()).unwrap();
        let d = decimals(lever);
        let step = 10f64.powi(-(d as i32));
        for t in LeverTool::of(lever) {
            let vs = values(t);
            if vs.is_empty() {
                let ok = text(t.name(), "{}");
                assert!(g.accepts(model, &ok), "{lever}: {ok}");
                let a = parse_answer_for(&ok, lever, 0.3).unwrap();
                assert_eq!(a.tool, t);
                let with = text(t.name(), "{\"value\":0.5}");
                assert!(!g.accepts(model, &with), "{lever}: {with}");
                continue;
            }
            for &v in &vs {
                let ok = text(t.name(), &format!("{{\"value\":{v:.d$}}}"));
                assert!(g.accepts(model, &ok), "{lever}: {ok}");
                let a = parse_answer_for(&ok, lever, 0.3).unwrap();
                assert_eq!((a.tool, a.alpha), (t, v), "{ok}");
            }
            let (lo, hi) = (vs[0], vs[vs.len() - 1]);
            for v in [lo - step, hi + step] {
                let out = text(t.name(), &format!("{{\"value\":{v:.d$}}}"));
                assert!(!g.accepts(model, &out), "{lever}: {out}");
            }
            let more = text(t.name(), &format!("{{\"value\":{lo:.0$}}}", d + 1));
            assert!(!g.accepts(model, &more), "{lever}: {more}");
            let alpha = text(t.name(), &format!("{{\"alpha\":{lo:.d$}}}"));
            assert!(!g.accepts(model, &alpha), "{lever}: {alpha}");
        }
        for t in LeverTool::ALL.into_iter().filter(|t| t.lever() != lever) {
            let other = text(t.name(), "{}");
            assert!(!g.accepts(model, &other), "{lever}: {other}");
        }
    }
}

/// SmolLM2 answers another lever's prompts with one of that lever's tools, in range, and
/// reproducibly for a seed.
#[test]
fn a_levers_prompts_get_a_valid_decision_of_that_lever() {
    let _g = lock();
    let p = PromptSet::for_lever(PromptVersion::V2, ipc_types::Lever::SafetyWeight).unwrap();
    let mut s = engine().session(p).unwrap();
    let w = window_4();
    let (text, r) = s.answer(&w, true).unwrap();
    assert_eq!(r.tool.lever(), ipc_types::Lever::SafetyWeight, "{text}");
    assert!(in_range(r.tool, r.alpha), "{text}");
    assert_eq!(s.answer(&w, true).unwrap().0, text);
}

#[test]
fn window_4_gets_a_valid_reproducible_decision_with_its_measurements() {
    let _g = lock();
    for v in PromptVersion::ALL {
        window_4_with(v);
    }
}

fn window_4_with(v: PromptVersion) {
    let mut s = engine().session(PromptSet::new(v).unwrap()).unwrap();
    assert!(s.prefix_tokens() > 300, "prefix {}", s.prefix_tokens());
    let w = window_4();
    let (text, r) = s.answer(&w, true).unwrap();
    assert!(in_range(r.tool, r.alpha), "{text}");
    assert!(!r.justification.is_empty() && !r.justification.contains('\n'));
    assert!(r.justification.chars().count() <= max_line(v), "{text}");
    assert!(
        r.prompt_tokens > 50 && (r.prompt_tokens as usize) < s.prefix_tokens(),
        "only the suffix is decoded: {} tokens",
        r.prompt_tokens
    );
    assert!(r.generated_tokens >= 1 && r.prompt_tokens_per_s > 0.0 && r.gen_tokens_per_s > 0.0);
    // Same window, same seed: the same answer, and again after another window.
    let (again, _) = s.answer(&w, true).unwrap();
    assert_eq!(again, text);
    let mut other = w.clone();
    other.window_id = 9;
    other.avg_duration_steps = 120.0;
    other.avg_danger_pct = 80.0;
    s.answer(&other, true).unwrap();
    assert_eq!(s.answer(&w, true).unwrap().0, text);
    // Without the cache, the whole prompt is decoded.
    let (_, u) = s.answer(&w, false).unwrap();
    assert_eq!(
        u.prompt_tokens as usize,
        s.prefix_tokens() + r.prompt_tokens as usize
    );
    assert!(in_range(u.tool, u.alpha));
    // Another limit gets its own prompt (57 °C, ISS) and still a valid call.
    let mut iss = w.clone();
    iss.limit_c = 57.0;
    let (_, r57) = s.answer(&iss, true).unwrap();
    assert!(in_range(r57.tool, r57.alpha));
    assert!(LeverTool::ALPHA.contains(&r57.tool));
}

#[test]
fn a_missing_or_corrupt_model_is_model_unavailable() {
    let missing = LlamaEngine::load(LlamaConfig {
        model: PathBuf::from("/nonexistent/model.gguf"),
        ..LlamaConfig::default()
    })
    .unwrap_err();
    assert!(
        matches!(missing, BackendError::ModelUnavailable(ref m) if m.contains("does not exist")),
        "{missing}"
    );
    let dir = tempfile::tempdir().unwrap();
    let corrupt = dir.path().join("corrupt.gguf");
    std::fs::write(&corrupt, b"GGUF this is not a model").unwrap();
    let err = LlamaEngine::load(LlamaConfig {
        model: corrupt,
        ..LlamaConfig::default()
    })
    .unwrap_err();
    assert!(
        matches!(err, BackendError::ModelUnavailable(ref m) if m.contains("cannot load")),
        "{err}"
    );
}

fn window_4() -> WindowStats {
    WindowStats::paper_window_4()
}

/// The prompt cache: a second start loads the prefix instead of decoding it and answers as a
/// start without a cache does; a corrupt entry, an entry llama.cpp refuses and an unwritable
/// directory each fall back to decoding with the same answer.
#[test]
fn the_prompt_cache_is_used_when_sound_and_decoded_again_when_not() {
    let _g = lock();
    let v = PromptVersion::V2;
    let w = window_4();
    let want = engine()
        .session(PromptSet::new(v).unwrap())
        .unwrap()
        .answer(&w, true)
        .unwrap()
        .0;
    let dir = tempfile::tempdir().unwrap();
    let with_cache = |cache: PathBuf| {
        LlamaEngine::load(LlamaConfig {
            model: model_path(),
            prompt_cache: Some(cache),
            ..LlamaConfig::default()
        })
        .unwrap()
    };
    let cached = with_cache(dir.path().join("cache"));
    let start = |answer: bool| {
        let mut s = cached.session(PromptSet::new(v).unwrap()).unwrap();
        let entry = s.prepare(60.0).unwrap();
        let from_cache = s.prefix_from_cache();
        if answer {
            assert_eq!(
                s.answer(&w, true).unwrap().0,
                want,
                "from cache: {from_cache}"
            );
        }
        (from_cache, entry)
    };
    // First start: decoded and written; second: loaded, the same answer.
    let (from_cache, entry) = start(true);
    assert!(!from_cache && entry.kv.is_file() && entry.json.is_file());
    assert!(start(true).0, "the second start loads the entry");
    // A changed byte in the state: refused by its digest, decoded, written again.
    let mut bytes = std::fs::read(&entry.kv).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x55;
    std::fs::write(&entry.kv, &bytes).unwrap();
    assert!(!start(true).0, "a corrupt entry is not used");
    assert!(start(false).0, "and it was written again");
    // A file that is not a state at all but carries the recorded digest: llama.cpp refuses it.
    let junk = b"not a llama.cpp state file";
    std::fs::write(&entry.kv, junk).unwrap();
    let mut side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&entry.json).unwrap()).unwrap();
    side["kv_sha256"] = llm_supervisor::backend::prompt_cache::sha256_hex(junk).into();
    side["kv_bytes"] = junk.len().into();
    std::fs::write(&entry.json, side.to_string()).unwrap();
    assert!(!start(true).0, "a state llama.cpp refuses is not used");
    assert!(start(false).0);
    // A cache that cannot be written (its directory is a file): a warning, the same answer.
    let file = dir.path().join("a-file");
    std::fs::write(&file, b"").unwrap();
    let unwritable = with_cache(file);
    let mut s = unwritable.session(PromptSet::new(v).unwrap()).unwrap();
    assert!(!s.prefix_from_cache());
    assert_eq!(s.answer(&w, true).unwrap().0, want);
}
