//! Reference throughput of the llama.cpp build the supervisor links, measured the way
//! `llama-bench` does (no sampler, no grammar): prompt processing of N tokens in one batch, and
//! generation of M tokens one decode at a time, on a fresh context each repetition.
//!
//! ```text
//! cargo run --release -p llm-supervisor --example llama_reference -- \
//!     [MODEL] [THREADS] [PP_TOKENS,...] [TG_TOKENS] [REPS]
//! ```
//! Defaults: SmolLM2, 1 thread, pp 90 and 640 (the suffix and the whole prompt of a decision),
//! each from an empty context and after the 547-token cached prefix; tg 45 from an empty
//! context and after 640 tokens; 3 repetitions. Prints medians as JSON.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::num::NonZeroU32;
use std::time::Instant;

use llama_cpp_2::context::params::LlamaContextParams;
use llama_cpp_2::llama_batch::LlamaBatch;
use llama_cpp_2::model::LlamaModel;
use llama_cpp_2::model::params::LlamaModelParams;
use llama_cpp_2::token::LlamaToken;

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let model_path = args
        .first()
        .cloned()
        .unwrap_or_else(|| "models/SmolLM2-135M-Instruct.Q4_1.gguf".into());
    let threads: i32 = args.get(1).map_or(1, |s| s.parse().unwrap());
    let pps: Vec<usize> = args.get(2).map_or(vec![90, 640], |s| {
        s.split(',').map(|x| x.parse().unwrap()).collect()
    });
    let tg: usize = args.get(3).map_or(45, |s| s.parse().unwrap());
    let reps: usize = args.get(4).map_or(3, |s| s.parse().unwrap());

    let backend = llm_supervisor::backend::llama_runtime::runtime().unwrap();
    let model =
        LlamaModel::load_from_file(backend, &model_path, &LlamaModelParams::default()).unwrap();
    let n_vocab = model.n_vocab();
    let params = || {
        LlamaContextParams::default()
            .with_n_ctx(NonZeroU32::new(2048))
            .with_n_batch(2048)
            .with_n_threads(threads)
            .with_n_threads_batch(threads)
    };
    // Arbitrary but fixed tokens, as llama-bench uses.
    let token = |i: usize| LlamaToken((1000 + (i * 7919) % (n_vocab as usize - 2000)) as i32);
    let mut out = serde_json::Map::new();
    // Prompt processing from an empty context (llama-bench's pp) and, for the decision's
    // suffix, after the cached prefix (547 tokens for SmolLM2 and prompts v1).
    for &pp in &pps {
        for depth in [0_usize, 547] {
            let mut rates = Vec::new();
            for _ in 0..reps {
                let mut ctx = model.new_context(backend, params()).unwrap();
                if depth > 0 {
                    let mut batch = LlamaBatch::new(depth, 1);
                    for i in 0..depth {
                        batch.add(token(i), i as i32, &[0], i + 1 == depth).unwrap();
                    }
                    ctx.decode(&mut batch).unwrap();
                }
                let mut batch = LlamaBatch::new(pp, 1);
                for i in 0..pp {
                    batch
                        .add(token(depth + i), (depth + i) as i32, &[0], i + 1 == pp)
                        .unwrap();
                }
                let t0 = Instant::now();
                ctx.decode(&mut batch).unwrap();
                rates.push(pp as f64 / t0.elapsed().as_secs_f64());
            }
            out.insert(format!("pp{pp}_at_depth{depth}_tps"), median(rates).into());
        }
    }
    // Generation from an empty context (llama-bench's tg) and after a decision's prompt.
    for depth in [0_usize, 640] {
        let mut rates = Vec::new();
        for _ in 0..reps {
            let mut ctx = model.new_context(backend, params()).unwrap();
            if depth > 0 {
                let mut batch = LlamaBatch::new(depth, 1);
                for i in 0..depth {
                    batch.add(token(i), i as i32, &[0], i + 1 == depth).unwrap();
                }
                ctx.decode(&mut batch).unwrap();
            }
            let mut batch = LlamaBatch::new(1, 1);
            let t0 = Instant::now();
            for i in 0..tg {
                batch.clear();
                batch
                    .add(token(depth + i), (depth + i) as i32, &[0], true)
                    .unwrap();
                ctx.decode(&mut batch).unwrap();
            }
            rates.push(tg as f64 / t0.elapsed().as_secs_f64());
        }
        out.insert(format!("tg{tg}_at_depth{depth}_tps"), median(rates).into());
    }
    out.insert("threads".into(), threads.into());
    println!("{}", serde_json::Value::Object(out));
}
