//! What the property tests of ASTREA's parsers of untrusted input share (a dev-dependency
//! only): the run configuration and the generators that are not specific to one format.
//!
//! [`toml`] generates documents of a config's schema.
//!
//! Each crate's `tests/*_props.rs` holds its own target's generators; `make test` runs them
//! with [`config`]'s defaults (proptest's 256 cases per property, a fixed seed), `make fuzz`
//! the same properties with `PROPTEST_CASES` raised and a seed of its own (printed, so that a
//! failure is reproduced with `PROPTEST_RNG_SEED`).
//!
//! ```
//! use proptest::prelude::*;
//! let texts = prop_inputs::mutated_text(Just("key = 1\n".to_owned()), &["=", "[", "\""]);
//! let mut runner = proptest::test_runner::TestRunner::new(prop_inputs::config(1));
//! runner.run(&texts, |t| { let _ = t.len(); Ok(()) }).unwrap();
//! ```
#![deny(missing_docs)]

pub mod toml;

use proptest::prelude::*;
use proptest::sample::Index;
use proptest::test_runner::{Config, RngSeed};

/// The run configuration of a property test: proptest's defaults and environment
/// (`PROPTEST_CASES`, 256 when unset), no failure files written into the source tree, and
/// `seed` unless `PROPTEST_RNG_SEED` is set, so `make test` sees the same inputs every time.
pub fn config(seed: u64) -> Config {
    let mut c = Config {
        failure_persistence: None,
        ..Config::default()
    };
    if std::env::var_os("PROPTEST_RNG_SEED").is_none() {
        c.rng_seed = RngSeed::Fixed(seed);
    }
    c
}

/// Which branch of a property a case reached, for [`run_reaching`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reached {
    /// The input was accepted and the property checked what was accepted.
    Accepted,
    /// The input was refused and the property checked the refusal.
    Refused,
}

/// Runs a property over `strategy` as `proptest!` does (the [`config`] of `seed`), and then
/// fails unless at least `min_share` of the cases reached each branch: a property of the form
/// "whatever is accepted is sound" passes by accepting nothing, so a generator that stops
/// producing acceptable inputs (or a parser that refuses everything) must show up.
///
/// `test` returns the branch it checked. `min_share` is a fraction of the cases run, set well
/// below what the generator gives (about half of it), so that `make fuzz`'s other seeds pass.
///
/// # Panics
/// When the property fails (with proptest's shrunk input) or a branch is reached too rarely.
pub fn run_reaching<S: Strategy>(
    seed: u64,
    strategy: &S,
    min_share: f64,
    test: impl Fn(S::Value) -> Result<Reached, TestCaseError>,
) {
    use std::sync::atomic::{AtomicU64, Ordering};
    let accepted = AtomicU64::new(0);
    let refused = AtomicU64::new(0);
    let mut runner = proptest::test_runner::TestRunner::new(config(seed));
    let result = runner.run(strategy, |v| {
        let counter = match test(v)? {
            Reached::Accepted => &accepted,
            Reached::Refused => &refused,
        };
        counter.fetch_add(1, Ordering::Relaxed);
        Ok(())
    });
    if let Err(e) = result {
        panic!("{e}");
    }
    let (a, r) = (accepted.into_inner(), refused.into_inner());
    let total = (a + r).max(1) as f64;
    eprintln!("{a} cases accepted, {r} refused");
    for (what, n) in [("accepted", a), ("refused", r)] {
        assert!(
            n as f64 >= min_share * total,
            "only {n} of {total} cases {what} (at least {:.0}% expected): the generator no \
             longer reaches that branch, so the property checks little there",
            min_share * 100.0
        );
    }
}

/// One edit of a byte string.
#[derive(Debug, Clone)]
pub enum Edit {
    /// Flip one bit of the byte at the index.
    FlipBit(Index, u8),
    /// Overwrite the byte at the index.
    SetByte(Index, u8),
    /// Insert these bytes at the index.
    Insert(Index, Vec<u8>),
    /// Insert one of the caller's tokens at the index.
    InsertToken(Index, Index),
    /// Replace the byte at the index by one of the caller's tokens.
    ReplaceWithToken(Index, Index),
    /// Remove up to this many bytes from the index on.
    Delete(Index, usize),
    /// Repeat up to this many bytes from the index, this many times.
    Duplicate(Index, usize, usize),
    /// Cut the input at the index.
    Truncate(Index),
}

fn edit() -> impl Strategy<Value = Edit> {
    let interesting = prop::sample::select(vec![0u8, 0x7f, 0x80, 0xff, b'\n', b'\r', b' ', b'\\']);
    prop_oneof![
        2 => (any::<Index>(), 0u8..8).prop_map(|(i, b)| Edit::FlipBit(i, b)),
        2 => (any::<Index>(), prop_oneof![any::<u8>(), interesting]).prop_map(|(i, b)| Edit::SetByte(i, b)),
        1 => (any::<Index>(), prop::collection::vec(any::<u8>(), 1..8)).prop_map(|(i, b)| Edit::Insert(i, b)),
        3 => (any::<Index>(), any::<Index>()).prop_map(|(i, t)| Edit::InsertToken(i, t)),
        2 => (any::<Index>(), any::<Index>()).prop_map(|(i, t)| Edit::ReplaceWithToken(i, t)),
        2 => (any::<Index>(), 1usize..16).prop_map(|(i, n)| Edit::Delete(i, n)),
        1 => (any::<Index>(), 1usize..32, 1usize..4).prop_map(|(i, n, k)| Edit::Duplicate(i, n, k)),
        1 => any::<Index>().prop_map(Edit::Truncate),
    ]
}

/// Applies `edits` in turn to `bytes`; tokens come from `tokens` (ignored when empty).
pub fn apply<T: AsRef<[u8]>>(mut bytes: Vec<u8>, edits: &[Edit], tokens: &[T]) -> Vec<u8> {
    let at = |i: &Index, len: usize| if len == 0 { 0 } else { i.index(len + 1) };
    for e in edits {
        let len = bytes.len();
        match e {
            Edit::FlipBit(i, b) if len > 0 => bytes[i.index(len)] ^= 1 << b,
            Edit::SetByte(i, b) if len > 0 => bytes[i.index(len)] = *b,
            Edit::Insert(i, b) => {
                let p = at(i, len);
                bytes.splice(p..p, b.iter().copied());
            }
            Edit::InsertToken(i, t) if !tokens.is_empty() => {
                let p = at(i, len);
                bytes.splice(p..p, tokens[t.index(tokens.len())].as_ref().iter().copied());
            }
            Edit::ReplaceWithToken(i, t) if len > 0 && !tokens.is_empty() => {
                let p = i.index(len);
                bytes.splice(
                    p..p + 1,
                    tokens[t.index(tokens.len())].as_ref().iter().copied(),
                );
            }
            Edit::Delete(i, n) if len > 0 => {
                let p = i.index(len);
                bytes.drain(p..(p + n).min(len));
            }
            Edit::Duplicate(i, n, k) if len > 0 => {
                let p = i.index(len);
                let piece = bytes[p..(p + n).min(len)].to_vec();
                for _ in 0..*k {
                    bytes.splice(p..p, piece.iter().copied());
                }
            }
            Edit::Truncate(i) => bytes.truncate(at(i, len)),
            _ => {}
        }
    }
    bytes
}

/// `valid` after one to eight edits (bit flips, bytes set, inserted or deleted, `tokens` of
/// the format inserted, pieces repeated, truncation). Tokens are text (`&str`) or raw bytes.
pub fn mutated_bytes<T: AsRef<[u8]> + Sync>(
    valid: impl Strategy<Value = Vec<u8>>,
    tokens: &'static [T],
) -> impl Strategy<Value = Vec<u8>> {
    (valid, prop::collection::vec(edit(), 1..=8))
        .prop_map(move |(bytes, edits)| apply(bytes, &edits, tokens))
}

/// [`mutated_bytes`] of a text, read back as UTF-8 (invalid sequences replaced), for parsers
/// that take `&str`.
pub fn mutated_text(
    valid: impl Strategy<Value = String>,
    tokens: &'static [&'static str],
) -> impl Strategy<Value = String> {
    mutated_bytes(valid.prop_map(String::into_bytes), tokens)
        .prop_map(|b| String::from_utf8_lossy(&b).into_owned())
}

/// Any text: arbitrary Unicode, printable ASCII, `tokens` of the format strung together, and
/// the UTF-8 reading of random bytes.
pub fn any_text(tokens: &'static [&'static str]) -> impl Strategy<Value = String> {
    let strung = prop::collection::vec(
        prop_oneof![
            3 => prop::sample::select(tokens.to_vec()).prop_map(str::to_owned),
            1 => "[ -~]{0,8}",
        ],
        0..24,
    )
    .prop_map(|parts| parts.concat());
    prop_oneof![
        2 => any::<String>(),
        2 => "[ -~\n\t]{0,200}",
        3 => strung,
        1 => prop::collection::vec(any::<u8>(), 0..256)
            .prop_map(|b| String::from_utf8_lossy(&b).into_owned()),
    ]
}

/// Text nested `depth` times: `open` repeated, then `close` repeated (a parser must refuse
/// it without exhausting the stack).
pub fn deep(open: &str, close: &str, depth: usize) -> String {
    let mut s = open.repeat(depth);
    s.push_str(&close.repeat(depth));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_reaching_counts_each_branch() {
        // Half the numbers are even: both branches at about 50%, so 30% passes...
        run_reaching(7, &(0u32..1000), 0.3, |n| {
            Ok(if n % 2 == 0 {
                Reached::Accepted
            } else {
                Reached::Refused
            })
        });
        // ...and a branch never reached fails.
        let never = std::panic::catch_unwind(|| {
            run_reaching(7, &(0u32..1000), 0.01, |_| Ok(Reached::Refused));
        });
        let msg = never.unwrap_err();
        let msg = msg.downcast_ref::<String>().unwrap();
        assert!(msg.contains("only 0 of 256 cases accepted"), "{msg}");
    }

    #[test]
    fn run_reaching_reports_a_failing_case() {
        let failed = std::panic::catch_unwind(|| {
            run_reaching(7, &(0u32..1000), 0.0, |n| {
                prop_assert!(n < 500);
                Ok(Reached::Accepted)
            });
        });
        let msg = failed.unwrap_err();
        let msg = msg.downcast_ref::<String>().unwrap();
        assert!(msg.contains("500"), "{msg}");
    }

    proptest! {
        #![proptest_config(config(1))]

        #[test]
        fn edits_stay_inside_any_input(
            bytes in prop::collection::vec(any::<u8>(), 0..64),
            edits in prop::collection::vec(edit(), 0..16),
        ) {
            let _ = apply(bytes.clone(), &edits, &["tok", ""]);
            let _ = apply::<&[u8]>(bytes, &edits, &[]);
        }
    }
}
