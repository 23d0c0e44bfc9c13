//! Property tests of the fixed-point law tests/prop_fixed_point.rs leaves out: the on-chip
//! learning engine's weight updates stay on the weight grid. prop_fixed_point.rs covers the decay,
//! the wrap, compile -> verify and splitting; this file covers `chip::learning`, which is now built
//! by default.
//!
//! Random programs (dw with x0/y0/u-gated products over every trace, `w`, offsets and `sgn`, and
//! for the profiles that have them dd and dt rules), random trace parameters, weight formats,
//! epochs, synapse tables and spike trains drive a [`LearningEngine`] directly; after every step
//! every weight must be inside the profile's bounds, and for bmu's Loihi-1 profile on the grid of
//! `num_weight_bits` (`WeightFormat::precision`); delays and tags must stay in their clip ranges.
//!
//! Fixed seed and case counts (`BMU_FUZZ_CASES` raises them, `BMU_FUZZ_SEED` changes the seed).
//! brian2-loihi and Lava are only checked against their bounds: brian2-loihi clips to
//! 0..=255 (excitatory) after rounding, so its upper bound is off the grid when the grid is
//! coarser than 1, and Lava rounds to whole units by design.

#[path = "support/prop_runner.rs"]
mod prop_runner;

use std::sync::atomic::{AtomicU32, Ordering};

use chip::learning::{
    EngineShape, LearningEngine, LearningProfile, PlasticSynapses, ProfileKind, RewardChannelIdx, SignMode,
    StochasticRounding, TraceKind, TraceParams, WeightFormat,
};
use chip::{AxonIdx, CompartmentIdx};
use microcode::{LearningLimits, Program};
use proptest::prelude::*;
use proptest::test_runner::TestCaseError;

const SUITE: prop_runner::Suite = prop_runner::Suite { key_fill: 11, tag: "PROP" };

/// The variables a factor may read, per profile (brian2-loihi refuses r0, r1, d and t).
fn factor_names(kind: ProfileKind) -> &'static [&'static str] {
    match kind {
        ProfileKind::Brian2Loihi => &["x1", "x2", "y1", "y2", "y3", "w"],
        _ => &["x1", "x2", "y1", "y2", "y3", "w", "r1", "d", "t"],
    }
}

/// One product's text: an optional scale, a dependency, 0-2 factors (plain, offset or sgn).
fn product(kind: ProfileKind) -> impl Strategy<Value = String> {
    let names = factor_names(kind);
    let factor = (0..names.len(), 0u8..3, -128i32..=127).prop_map(move |(v, form, c)| {
        let v = names[v];
        // The grammar writes a negative offset as a subtraction.
        let offset = if c < 0 { format!("{v} - {}", -c) } else { format!("{v} + {c}") };
        match form {
            0 => v.to_owned(),
            1 => format!("({offset})"),
            _ => format!("sgn({offset})"),
        }
    });
    let deps: &'static [&'static str] = match kind {
        ProfileKind::Brian2Loihi => &["x0", "y0"],
        _ => &["x0", "y0", "u0", "u1", "u2"],
    };
    (
        prop_oneof![
            Just(String::new()),
            (1i32..=7).prop_map(|m| format!("{m}*")),
            (-7i32..=8).prop_map(|e| format!("2^{e}*")),
            (-8i32..=7, -7i32..=8).prop_map(|(m, e)| format!("{m}*2^{e}*")),
        ],
        0..deps.len(),
        prop::collection::vec(factor, 0..=2),
    )
        .prop_map(move |(scale, dep, factors)| {
            let mut text = format!("{scale}{}", deps[dep]);
            for f in factors {
                text.push('*');
                text.push_str(&f);
            }
            text
        })
}

fn rule(kind: ProfileKind) -> impl Strategy<Value = String> {
    prop::collection::vec((any::<bool>(), product(kind)), 1..=3).prop_map(|terms| {
        let mut text = String::new();
        for (i, (minus, p)) in terms.into_iter().enumerate() {
            if i > 0 {
                text.push_str(if minus { " - " } else { " + " });
            }
            text.push_str(&p);
        }
        text
    })
}

#[derive(Debug, Clone)]
struct EngineCase {
    kind: ProfileKind,
    dw: String,
    dd: Option<String>,
    dt: Option<String>,
    sign_mode: SignMode,
    num_weight_bits: u8,
    t_epoch: u8,
    /// x1 x2 y1 y2 y3 r1, each `(impulse, tau)` or disabled.
    traces: Vec<Option<(f64, u32)>>,
    n_axons: usize,
    n_compartments: usize,
    /// (pre axon, post compartment, initial weight seed, delay seed, tag seed) per synapse.
    synapses: Vec<(usize, usize, u16, u8, i16)>,
    /// Per step: pre-spike mask, post-spike mask, reward spike.
    spikes: Vec<(u8, u8, bool)>,
    rng_seed: u64,
}

fn engine_case() -> impl Strategy<Value = EngineCase> {
    prop_oneof![
        3 => Just(ProfileKind::Loihi1),
        1 => Just(ProfileKind::Brian2Loihi),
        1 => Just(ProfileKind::LavaBitApprox),
    ]
    .prop_flat_map(|kind| {
        let extra_rules = kind != ProfileKind::Brian2Loihi;
        let opt_rule = move || {
            if extra_rules {
                prop::option::weighted(0.3, rule(kind)).boxed()
            } else {
                Just(None).boxed()
            }
        };
        let trace = prop::option::weighted(0.8, (0.0f64..=127.0, 0u32..40));
        (
            (Just(kind), rule(kind), opt_rule(), opt_rule()),
            (
                prop_oneof![Just(SignMode::Excitatory), Just(SignMode::Inhibitory), Just(SignMode::Mixed)],
                1u8..=8,
                if kind == ProfileKind::Brian2Loihi { (1u8..=1).boxed() } else { (1u8..=6).boxed() },
                prop::collection::vec(trace, 6),
            ),
            (1usize..=4, 1usize..=4).prop_flat_map(|(n_axons, n_compartments)| {
                (
                    Just(n_axons),
                    Just(n_compartments),
                    prop::collection::vec(
                        (0..n_axons, 0..n_compartments, any::<u16>(), any::<u8>(), any::<i16>()),
                        1..=8,
                    ),
                )
            }),
            prop::collection::vec((any::<u8>(), any::<u8>(), prop::bool::weighted(0.2)), 1..=40),
            any::<u64>(),
        )
    })
    .prop_map(
        |(
            (kind, dw, dd, dt),
            (sign_mode, bits, t_epoch, traces),
            (n_axons, n_compartments, synapses),
            spikes,
            rng_seed,
        )| {
            // A mixed group needs a sign bit besides its magnitude.
            let num_weight_bits = if sign_mode == SignMode::Mixed { bits.max(2) } else { bits };
            EngineCase {
                kind,
                dw,
                dd,
                dt,
                sign_mode,
                num_weight_bits,
                t_epoch,
                traces,
                n_axons,
                n_compartments,
                synapses,
                spikes,
                rng_seed,
            }
        },
    )
}

/// SplitMix64: the engine's stochastic rounding needs uniform words, any good stream will do.
fn splitmix(mut state: u64) -> impl FnMut() -> u64 {
    move || {
        state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
}

/// Picks a value of `lo..=hi` from `seed` that is a multiple of `grid`, if `grid > 1`.
fn on_grid(seed: i64, (lo, hi): (i32, i32), grid: i32) -> i16 {
    let (lo, hi, grid) = (i64::from(lo), i64::from(hi), i64::from(grid));
    let first = lo.div_euclid(grid) * grid + if lo.rem_euclid(grid) == 0 { 0 } else { grid };
    let n = (hi - first).div_euclid(grid) + 1;
    (first + seed.rem_euclid(n) * grid) as i16
}

static ACCEPTED_PROGRAMS: AtomicU32 = AtomicU32::new(0);
static WEIGHT_CHANGES: AtomicU32 = AtomicU32::new(0);

fn check_engine_case(c: EngineCase) -> Result<(), TestCaseError> {
    let limits = LearningLimits::default();
    let program = match Program::compile(Some(&c.dw), c.dd.as_deref(), c.dt.as_deref(), &limits) {
        Ok(p) => p,
        // The generator writes some scales the parser normalises out of range; those are the
        // parser fuzzers' business.
        Err(_) => return Ok(()),
    };
    let mut profile = LearningProfile::new(c.kind, program);
    profile.t_epoch = c.t_epoch;
    profile.weight = WeightFormat { sign_mode: c.sign_mode, num_weight_bits: c.num_weight_bits };
    profile.reward_channel = RewardChannelIdx(0);
    for (kind, params) in TraceKind::ALL.into_iter().zip(&c.traces) {
        if c.kind == ProfileKind::Brian2Loihi && kind == TraceKind::R1 {
            continue;
        }
        profile.traces.set(kind, params.map(|(impulse, tau)| TraceParams { impulse, tau }));
    }
    let shape = EngineShape {
        n_axons: c.n_axons,
        n_compartments: c.n_compartments,
        n_synapses: c.synapses.len(),
        n_reward_channels: 1,
    };
    let bounds = profile.weight_bounds();
    let grid = if c.kind == ProfileKind::Loihi1 { profile.weight.precision() } else { 1 };
    let mut engine = match LearningEngine::new(profile, shape) {
        Ok(e) => e,
        Err(e) => return Err(TestCaseError::fail(format!("a valid profile is refused: {e}"))),
    };
    ACCEPTED_PROGRAMS.fetch_add(1, Ordering::Relaxed);
    let strategies = *engine.strategies();
    let pre_axon: Vec<AxonIdx> = c.synapses.iter().map(|s| AxonIdx(s.0 as u32)).collect();
    let post_compartment: Vec<CompartmentIdx> =
        c.synapses.iter().map(|s| CompartmentIdx(s.1 as u32)).collect();
    let mut weight_mant: Vec<i16> =
        c.synapses.iter().map(|s| on_grid(i64::from(s.2), bounds, grid)).collect();
    engine.prepare_initial_weights(&mut weight_mant);
    let (dlo, dhi) = strategies.delay_range;
    let mut delay: Vec<u8> =
        c.synapses.iter().map(|s| (i32::from(s.3).rem_euclid(dhi - dlo + 1) + dlo) as u8).collect();
    let (tlo, thi) = strategies.tag_range;
    let mut tag: Vec<i16> =
        c.synapses.iter().map(|s| (i32::from(s.4).rem_euclid(thi - tlo + 1) + tlo) as i16).collect();
    let initial = weight_mant.clone();
    let mut rng = StochasticRounding(splitmix(c.rng_seed));
    for (step, &(pre_mask, post_mask, reward)) in c.spikes.iter().enumerate() {
        for a in 0..c.n_axons {
            if pre_mask >> a & 1 == 1 {
                engine
                    .record_pre_spike(AxonIdx(a as u32), &mut rng)
                    .map_err(|e| TestCaseError::fail(e.to_string()))?;
            }
        }
        for p in 0..c.n_compartments {
            if post_mask >> p & 1 == 1 {
                engine
                    .record_post_spike(CompartmentIdx(p as u32), &mut rng)
                    .map_err(|e| TestCaseError::fail(e.to_string()))?;
            }
        }
        if reward && c.kind != ProfileKind::Brian2Loihi {
            engine
                .record_reward_spike(RewardChannelIdx(0), &mut rng)
                .map_err(|e| TestCaseError::fail(e.to_string()))?;
        }
        let mut view = PlasticSynapses {
            pre_axon: &pre_axon,
            post_compartment: &post_compartment,
            weight_mant: &mut weight_mant,
            delay: &mut delay,
            tag: &mut tag,
        };
        engine.end_step(&mut view, &mut rng).map_err(|e| TestCaseError::fail(e.to_string()))?;
        for (s, &w) in weight_mant.iter().enumerate() {
            let w32 = i32::from(w);
            prop_assert!(
                (bounds.0..=bounds.1).contains(&w32),
                "step {}: synapse {} weight {} outside {:?}",
                step + 1,
                s,
                w,
                bounds
            );
            prop_assert!(
                w32.rem_euclid(grid) == 0,
                "step {}: synapse {} weight {} is off the grid of {} ({:?} {} bits)",
                step + 1,
                s,
                w,
                grid,
                c.sign_mode,
                c.num_weight_bits
            );
        }
        for (s, &d) in delay.iter().enumerate() {
            prop_assert!((dlo..=dhi).contains(&i32::from(d)), "step {}: synapse {} delay {}", step + 1, s, d);
        }
        for (s, &t) in tag.iter().enumerate() {
            prop_assert!((tlo..=thi).contains(&i32::from(t)), "step {}: synapse {} tag {}", step + 1, s, t);
        }
    }
    if weight_mant != initial {
        WEIGHT_CHANGES.fetch_add(1, Ordering::Relaxed);
    }
    Ok(())
}

#[test]
fn learning_weight_updates_stay_on_the_weight_grid() {
    const CASES: u32 = 5000;
    prop_runner::run(&SUITE, "learning-weight-grid", CASES, engine_case(), check_engine_case);
    let accepted = ACCEPTED_PROGRAMS.load(Ordering::Relaxed);
    let changed = WEIGHT_CHANGES.load(Ordering::Relaxed);
    println!("PROP target=learning-weight-grid accepted_programs={accepted} weights_changed={changed}");
    // The property is only as good as the cases that reach the engine and move a weight.
    let n = prop_runner::cases(CASES);
    assert!(accepted * 2 >= n, "only {accepted} of {n} generated programs parse");
    assert!(changed * 4 >= n, "only {changed} of {n} cases changed any weight");
}

#[test]
fn on_grid_picks_multiples_inside_the_bounds() {
    for seed in [-5i64, 0, 1, 77, 1000, i64::from(u16::MAX)] {
        for (bounds, grid) in [((-256, 254), 2), ((0, 192), 64), ((-256, 0), 128), ((0, 255), 1)] {
            let w = i32::from(on_grid(seed, bounds, grid));
            assert!((bounds.0..=bounds.1).contains(&w) && w % grid == 0, "{w} {bounds:?} {grid}");
        }
    }
}
