//! The deterministic proptest runner of the `prop_*` suites: a fixed ChaCha seed per suite and
//! target (so CI always tries the same inputs), a case count that `BMU_FUZZ_CASES` raises for long
//! runs by hand, another seed with `BMU_FUZZ_SEED`, no failure persistence files, and one line per
//! target (`PROP target=... cases=... seconds=...`) for docs/reliability.md's figures.

use proptest::strategy::Strategy;
use proptest::test_runner::{Config, RngAlgorithm, TestCaseError, TestRng, TestRunner};

/// Which suite is running: its seed byte keeps the suites' input streams apart, and its tag
/// (`PROP` or `FUZZ`) starts its report lines.
pub struct Suite {
    pub key_fill: u8,
    pub tag: &'static str,
}

/// `default`, or `BMU_FUZZ_CASES` when set.
pub fn cases(default: u32) -> u32 {
    std::env::var("BMU_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// Runs `check` on `cases(default_cases)` values of `strategy`; panics with the shrunk input.
pub fn run<S: Strategy>(
    suite: &Suite,
    name: &str,
    default_cases: u32,
    strategy: S,
    check: impl Fn(S::Value) -> Result<(), TestCaseError>,
) where
    S::Value: std::fmt::Debug,
{
    let seed: u64 = std::env::var("BMU_FUZZ_SEED").ok().and_then(|v| v.parse().ok()).unwrap_or(0);
    let mut key = [suite.key_fill; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    for (i, b) in name.bytes().enumerate() {
        key[8 + i % 24] ^= b;
    }
    let n = cases(default_cases);
    let config = Config {
        cases: n,
        failure_persistence: None,
        rng_algorithm: RngAlgorithm::ChaCha,
        ..Config::default()
    };
    let started = std::time::Instant::now();
    let result = TestRunner::new_with_rng(config, TestRng::from_seed(RngAlgorithm::ChaCha, &key))
        .run(&strategy, check);
    println!("{} target={name} cases={n} seconds={:.3}", suite.tag, started.elapsed().as_secs_f64());
    if let Err(e) = result {
        panic!("{name}: {e}");
    }
}
