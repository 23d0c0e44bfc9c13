//! The batched kernel against the general interpreter: random rules, traces, weights, layouts
//! and spikes; the two engines must end every step with the same weights, delays, tags and
//! traces, the same number of evaluated synapses, and must have drawn the same words (chip
//! randomness) or asked for the same sites with the same fractions (recorded randomness).

use microcode::{LearningLimits, Program};
use proptest::prelude::*;
use proptest::strategy::ValueTree;

use super::*;
use crate::ids::{AxonIdx, CompartmentIdx};

const VARIABLES: [&str; 12] = ["x0", "y0", "x1", "x2", "y1", "y2", "y3", "r0", "r1", "w", "d", "t"];
const DEPENDENCIES: [&str; 5] = ["x0", "y0", "u0", "u1", "u2"];

/// One factor: variable index, form (0 plain, 1 offset, 2 sgn, 3 sgn with offset), offset.
type FactorSpec = (usize, u8, i32);
/// One product: negated, |mantissa| 1..=8, exponent, dependency, factors.
type ProductSpec = (bool, i32, i32, usize, Vec<FactorSpec>);

fn factor_text(&(variable, form, offset): &FactorSpec) -> String {
    let v = VARIABLES[variable];
    let with_offset = if offset < 0 { format!("{v} - {}", -offset) } else { format!("{v} + {offset}") };
    match form {
        0 => v.to_string(),
        1 => format!("({with_offset})"),
        2 => format!("sgn({v})"),
        _ => format!("sgn({with_offset})"),
    }
}

fn rule_text(products: &[ProductSpec]) -> String {
    let mut text = String::new();
    for (i, (negated, magnitude, exponent, dependency, factors)) in products.iter().enumerate() {
        // -8 is a valid mantissa, +8 is not: a positive 8 becomes 7.
        let magnitude = if *negated { *magnitude } else { (*magnitude).min(7) };
        let sign = match (i, negated) {
            (0, false) => "",
            (0, true) => "-",
            (_, false) => " + ",
            (_, true) => " - ",
        };
        text.push_str(&format!("{sign}{magnitude}*2^{exponent}*{}", DEPENDENCIES[*dependency]));
        for f in factors {
            text.push('*');
            text.push_str(&factor_text(f));
        }
    }
    text
}

fn product_spec() -> impl Strategy<Value = ProductSpec> {
    (
        any::<bool>(),
        1..=8i32,
        -7..=3i32,
        0..DEPENDENCIES.len(),
        prop::collection::vec((0..VARIABLES.len(), 0..4u8, -128..=127i32), 0..=3),
    )
}

fn rule_spec() -> impl Strategy<Value = Vec<ProductSpec>> {
    prop::collection::vec(product_spec(), 1..=3)
}

fn trace_spec() -> impl Strategy<Value = Option<TraceParams>> {
    prop::option::weighted(
        0.7,
        (0.0..40.0f64, 0..12u32).prop_map(|(impulse, tau)| TraceParams { impulse, tau }),
    )
}

#[derive(Debug, Clone)]
struct Case {
    lava: bool,
    dw: Vec<ProductSpec>,
    dd: Option<Vec<ProductSpec>>,
    dt: Option<Vec<ProductSpec>>,
    t_epoch: u8,
    traces: [Option<TraceParams>; 6],
    sign_mode: SignMode,
    num_weight_bits: u8,
    n_axons: usize,
    n_compartments: usize,
    /// Row-major (every axon reaches a run of compartments, as the chip lays them out), or each
    /// synapse's pre and post drawn at random.
    row_major: bool,
    layout_seed: u64,
    spike_seed: u64,
    word_seed: u64,
    pre_rate: u32,
    post_rate: u32,
}

fn case() -> impl Strategy<Value = Case> {
    (
        (
            any::<bool>(),
            rule_spec(),
            prop::option::weighted(0.3, rule_spec()),
            prop::option::weighted(0.3, rule_spec()),
        ),
        (1..=4u8, [trace_spec(), trace_spec(), trace_spec(), trace_spec(), trace_spec(), trace_spec()]),
        (prop_oneof![Just(SignMode::Mixed), Just(SignMode::Excitatory), Just(SignMode::Inhibitory)], 2..=8u8),
        (1..=5usize, prop_oneof![1..=9usize, 64..=80usize], any::<bool>()),
        (any::<u64>(), any::<u64>(), any::<u64>(), 2..=6u32, 2..=6u32),
    )
        .prop_map(
            |(
                (lava, dw, dd, dt),
                (t_epoch, traces),
                (sign_mode, num_weight_bits),
                (n_axons, n_compartments, row_major),
                (layout_seed, spike_seed, word_seed, pre_rate, post_rate),
            )| Case {
                lava,
                dw,
                dd,
                dt,
                t_epoch,
                traces,
                sign_mode,
                num_weight_bits,
                n_axons,
                n_compartments,
                row_major,
                layout_seed,
                spike_seed,
                word_seed,
                pre_rate,
                post_rate,
            },
        )
}

use super::tests::WordStream as Words;

/// Everything a run leaves behind, step by step.
#[derive(Debug, PartialEq)]
struct Trajectory {
    weights: Vec<Vec<i16>>,
    delays: Vec<Vec<u8>>,
    tags: Vec<Vec<i16>>,
    traces: Vec<Vec<u8>>,
    updates: Vec<u64>,
    /// Words drawn (chip randomness), or (site, fraction) asked (recorded randomness).
    draws: u64,
    sites: Vec<(RandomSite, u64)>,
}

const STEPS: u32 = 24;

/// Runs the case on one engine; `interpreter` forces the general interpreter, `recorded` asks
/// a site-keyed source (not `StochasticRounding`) for every decision.
#[allow(clippy::manual_is_multiple_of)] // is_multiple_of is newer than the workspace's rust-version
fn run(c: &Case, program: &Program, interpreter: bool, recorded: bool) -> Trajectory {
    let kind = if c.lava { ProfileKind::LavaBitApprox } else { ProfileKind::Loihi1 };
    let mut profile = LearningProfile::new(kind, program.clone());
    profile.t_epoch = c.t_epoch;
    for (kind, params) in TraceKind::ALL.into_iter().zip(c.traces) {
        profile.traces.set(kind, params);
    }
    profile.weight = WeightFormat { sign_mode: c.sign_mode, num_weight_bits: c.num_weight_bits };
    let mut layout = Words(c.layout_seed);
    let (mut pre, mut post) = (Vec::new(), Vec::new());
    if c.row_major {
        for a in 0..c.n_axons {
            let first = (layout.next_u64() % c.n_compartments as u64) as usize;
            let count = 1 + (layout.next_u64() % c.n_compartments as u64) as usize;
            for k in 0..count {
                pre.push(AxonIdx(a as u32));
                post.push(CompartmentIdx(((first + k) % c.n_compartments) as u32));
            }
        }
    } else {
        for _ in 0..c.n_axons * c.n_compartments.min(12) {
            pre.push(AxonIdx((layout.next_u64() % c.n_axons as u64) as u32));
            post.push(CompartmentIdx((layout.next_u64() % c.n_compartments as u64) as u32));
        }
    }
    let n = pre.len();
    let shape = EngineShape {
        n_axons: c.n_axons,
        n_compartments: c.n_compartments,
        n_synapses: n,
        n_reward_channels: 1,
    };
    let mut engine = LearningEngine::new(profile, shape).expect("the case builds a valid profile");
    engine.force_interpreter = interpreter;
    // Off-grid weights, delays and tags too: the rounding must treat them alike.
    let mut weight: Vec<i16> = (0..n).map(|_| (layout.next_u64() % 512) as i16 - 256).collect();
    let mut delay: Vec<u8> = (0..n).map(|_| (layout.next_u64() % 63) as u8).collect();
    let mut tag: Vec<i16> = (0..n).map(|_| (layout.next_u64() % 512) as i16 - 256).collect();
    let mut spikes = Words(c.spike_seed);
    let mut words = Words(c.word_seed);
    let mut out = Trajectory {
        weights: Vec::new(),
        delays: Vec::new(),
        tags: Vec::new(),
        traces: Vec::new(),
        updates: Vec::new(),
        draws: 0,
        sites: Vec::new(),
    };
    for step in 0..STEPS {
        let mut next = || {
            out.draws += 1;
            words.next_u64()
        };
        let mut chip = StochasticRounding(&mut next);
        let mut recorder = |site: RandomSite, fraction: f64| -> i32 {
            // A deterministic, site-independent answer; the sites themselves are compared.
            out.sites.push((site, fraction.to_bits()));
            i32::from(fraction.to_bits() % 3 == 0)
        };
        let rng: &mut dyn LearningRandomness = if recorded { &mut recorder } else { &mut chip };
        for a in 0..c.n_axons {
            if spikes.next_u64() % u64::from(c.pre_rate) == 0 {
                engine.record_pre_spike(AxonIdx(a as u32), rng).unwrap();
            }
        }
        for p in 0..c.n_compartments {
            if spikes.next_u64() % u64::from(c.post_rate) == 0 {
                engine.record_post_spike(CompartmentIdx(p as u32), rng).unwrap();
            }
        }
        if spikes.next_u64() % 3 == 0 {
            engine.record_reward_spike(RewardChannelIdx(0), rng).unwrap();
        }
        if step % 5 == 2 {
            engine.set_reward_trace(RewardChannelIdx(0), (spikes.next_u64() % 128) as u8).unwrap();
        }
        let mut view = PlasticSynapses {
            pre_axon: &pre,
            post_compartment: &post,
            weight_mant: &mut weight,
            delay: &mut delay,
            tag: &mut tag,
        };
        engine.end_step(&mut view, rng).unwrap();
        out.updates.push(engine.last_updates());
        out.weights.push(weight.clone());
        out.delays.push(delay.clone());
        out.tags.push(tag.clone());
        let mut traces = Vec::new();
        for kind in TraceKind::PRE {
            traces.extend((0..c.n_axons).map(|o| engine.trace(kind, o)));
        }
        for kind in TraceKind::POST {
            traces.extend((0..c.n_compartments).map(|o| engine.trace(kind, o)));
        }
        traces.push(engine.trace(TraceKind::R1, 0));
        out.traces.push(traces);
    }
    out
}

fn compile(c: &Case) -> Option<Program> {
    let dw = rule_text(&c.dw);
    let dd = c.dd.as_deref().map(rule_text);
    let dt = c.dt.as_deref().map(rule_text);
    Program::compile(Some(&dw), dd.as_deref(), dt.as_deref(), &LearningLimits::default()).ok()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn kernel_matches_the_general_interpreter(c in case()) {
        let Some(program) = compile(&c) else {
            // Out of the rule limits (e.g. a product with two uK); the parser's own tests cover it.
            return Ok(());
        };
        // Both sources of randomness: the chip's word stream (the kernel compares in integers)
        // and a site-keyed recorded source (every decision through `carry`).
        for recorded in [false, true] {
            let kernel = run(&c, &program, false, recorded);
            let interpreter = run(&c, &program, true, recorded);
            prop_assert_eq!(&kernel.updates, &interpreter.updates, "updates; program {}", program);
            prop_assert_eq!(kernel.draws, interpreter.draws, "draws; program {}", program);
            prop_assert_eq!(&kernel.sites, &interpreter.sites, "sites; program {}", program);
            prop_assert_eq!(&kernel.traces, &interpreter.traces, "traces; program {}", program);
            prop_assert_eq!(&kernel.weights, &interpreter.weights, "weights; program {}", program);
            prop_assert_eq!(&kernel.delays, &interpreter.delays, "delays; program {}", program);
            prop_assert_eq!(&kernel.tags, &interpreter.tags, "tags; program {}", program);
        }
    }
}

/// The generator must reach the kernel's paths, or the property above means little: rules that
/// compile, the fused table shape and the general batch, row-major and random layouts, and
/// weights that move.
#[test]
fn the_differential_cases_reach_every_kernel_path() {
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let (mut compiled, mut tabled, mut general, mut moved) = (0, 0, 0, 0);
    for _ in 0..300 {
        let c = case().new_tree(&mut runner).unwrap().current();
        let Some(program) = compile(&c) else { continue };
        compiled += 1;
        let kind = if c.lava { ProfileKind::LavaBitApprox } else { ProfileKind::Loihi1 };
        let mut profile = LearningProfile::new(kind, program.clone());
        profile.t_epoch = c.t_epoch;
        match super::kernel::Kernel::compile(&profile, &kind.strategies()) {
            Some(k) if k.is_tabled() => tabled += 1,
            Some(_) => general += 1,
            None => {}
        }
        let t = run(&c, &program, false, false);
        if t.weights.first() != t.weights.last() {
            moved += 1;
        }
    }
    assert!(compiled >= 150, "{compiled} of 300 cases compile");
    assert!(tabled >= 20 && general >= 20, "fused {tabled}, general {general}");
    assert!(moved >= 50, "{moved} cases move their weights");
}

/// Found by the property above: under `lava_bitapprox` a tag of -257 enters the accumulator
/// below its range, so the interpreter's clip after the first product's addition must not be
/// taken up front when that product is active.
#[test]
fn an_accumulator_starting_below_its_range_clips_after_the_first_addition() {
    let c = Case {
        lava: true,
        dw: vec![(false, 1, 0, 0, vec![])],
        dd: None,
        dt: Some(vec![(false, 1, 0, 0, vec![]), (true, 1, 2, 0, vec![(3, 0, 0), (1, 0, 0)])]),
        t_epoch: 1,
        traces: [None, Some(TraceParams { impulse: 35.41183946695204, tau: 0 }), None, None, None, None],
        sign_mode: SignMode::Mixed,
        num_weight_bits: 2,
        n_axons: 1,
        n_compartments: 2,
        row_major: false,
        layout_seed: 19884998785857152,
        spike_seed: 4149354505956855971,
        word_seed: 0,
        pre_rate: 2,
        post_rate: 2,
    };
    let program = compile(&c).unwrap();
    for recorded in [false, true] {
        let kernel = run(&c, &program, false, recorded);
        if recorded {
            assert!(kernel.tags.iter().any(|t| t.contains(&-257)), "the case must reach the tag minimum");
        }
        assert_eq!(kernel, run(&c, &program, true, recorded));
    }
}

/// Found by the property above: a uK product reads its post trace at the epoch's end, not at
/// the row's pre spike time (here with t_epoch 3, so the two differ).
#[test]
fn a_time_product_reads_post_traces_at_the_epoch_end() {
    let c = Case {
        lava: false,
        dw: vec![(false, 1, 0, 2, vec![(4, 0, 0)])],
        dd: None,
        dt: None,
        t_epoch: 3,
        traces: [None, None, Some(TraceParams { impulse: 20.5, tau: 4 }), None, None, None],
        sign_mode: SignMode::Mixed,
        num_weight_bits: 8,
        n_axons: 2,
        n_compartments: 70,
        row_major: true,
        layout_seed: 7,
        spike_seed: 11,
        word_seed: 13,
        pre_rate: 2,
        post_rate: 3,
    };
    let program = compile(&c).unwrap();
    assert_eq!(program.to_string().trim(), "dw = u0*y1");
    for recorded in [false, true] {
        let kernel = run(&c, &program, false, recorded);
        assert_ne!(kernel.weights.first(), kernel.weights.last(), "the weights must move");
        assert_eq!(kernel, run(&c, &program, true, recorded));
    }
}
