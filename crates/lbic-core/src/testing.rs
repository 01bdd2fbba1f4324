//! Test support shared by the crates' property tests (feature `testing`, used only as a
//! dev-dependency): a proptest runner on a fixed seed, and mutations of valid input files
//! for the parser property tests (any input must give `Ok` or a clear error, never a
//! panic, abort or hang); a bounded wait for a condition of a test that involves threads.

use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

/// A proptest runner of `cases` cases whose random stream is fixed by `seed` (ChaCha, no
/// failure persistence): the same cases on every run and machine.
pub fn seeded_runner(cases: u32, seed: u8) -> TestRunner {
    let config = Config {
        cases,
        failure_persistence: None,
        rng_algorithm: RngAlgorithm::ChaCha,
        ..Config::default()
    };
    TestRunner::new_with_rng(
        config,
        TestRng::from_seed(RngAlgorithm::ChaCha, &[seed; 32]),
    )
}

/// Tokens that break parsers and validators: extreme, negative, non-finite and huge
/// integer values, wrong types and stray syntax.
pub const NASTY: &[&str] = &[
    "1e308",
    "-1e308",
    "1e300",
    "1e-300",
    "nan",
    "inf",
    "-inf",
    "NaN",
    "-1",
    "0",
    "-0",
    "4000000000",
    "1000000000",
    "18446744073709551615",
    "99999999999999999999999",
    "1e9",
    "0.0",
    "\"x\"",
    "true",
    "[",
    "]",
    "{",
    "}",
    ",",
    "=",
    ":",
    "\"",
    "\n",
    "",
    "[[]]",
    "#",
];

/// One edit of a text: at a position (fraction of the length), replace the next number
/// with a token, insert a token, or delete a few bytes.
pub type Edit = (f64, u8, usize, usize);

/// Sequences of one to four [`Edit`]s.
pub fn edits() -> impl Strategy<Value = Vec<Edit>> {
    prop::collection::vec((0.0f64..1.0, 0u8..3, 0..NASTY.len(), 0usize..8), 1..5)
}

/// The nearest char boundary at or before `i`.
pub fn boundary(s: &str, mut i: usize) -> usize {
    i = i.min(s.len());
    while !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

/// `base` with `edits` applied in order.
pub fn mutate(base: &str, edits: &[Edit]) -> String {
    let mut s = base.to_string();
    for &(at, kind, tok, del) in edits {
        let i = boundary(&s, (at * s.len() as f64) as usize);
        let token = NASTY[tok];
        match kind {
            0 => {
                let bytes = s.as_bytes();
                let start = (i..s.len()).find(|&j| bytes[j].is_ascii_digit());
                if let Some(start) = start {
                    let end = (start..s.len())
                        .find(|&j| {
                            !matches!(bytes[j], b'0'..=b'9' | b'.' | b'e' | b'E' | b'+' | b'-')
                        })
                        .unwrap_or(s.len());
                    s.replace_range(start..end, token);
                }
            }
            1 => s.insert_str(i, token),
            _ => {
                let j = boundary(&s, i + del);
                s.replace_range(i..j, "");
            }
        }
    }
    s
}

/// Waits until `cond` holds, polling every 2 ms; panics naming `what` after 20 s. For tests
/// of threads and sockets: no bound on the time it takes is asserted (timing belongs to the
/// benchmarks), the 20 s only turns a hang into a failure.
pub fn wait_until(what: &str, mut cond: impl FnMut() -> bool) {
    let t0 = std::time::Instant::now();
    while !cond() {
        assert!(
            t0.elapsed() < std::time::Duration::from_secs(20),
            "never: {what}"
        );
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
}
