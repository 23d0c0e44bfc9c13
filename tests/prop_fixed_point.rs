//! Property tests of the fixed-point laws, through the crates' public APIs only:
//! the decays never increase |u| or |v|; the wrap is the identity inside its range and exact
//! two's complement outside it; compiled weights sit on their group's weight grid; compile -> verify
//! holds on random networks; and splitting a population across cores does not change what the
//! network does.
//!
//! Fixed seed and case counts (`BMU_FUZZ_CASES` raises them, `BMU_FUZZ_SEED` changes the seed).
//!
//! Weight updates of the on-chip learning engine staying on the weight grid are in
//! `tests/prop_laws.rs`.

#[path = "support/prop_runner.rs"]
mod prop_runner;

use chip::{
    decay, keep_u, keep_v, wrap, wrap_q, wrap_u, BoardOptions, BoardSpec, DECAY_MAX, Q_BITS, U_BITS,
    WEIGHT_MANT_MAX, WEIGHT_MANT_MIN,
};
use compiler::{
    compile, verify, Compiled, Input, InputKind, Lif, Live, Network, Neuron, Options, Probe, ProbeKind,
};
use proptest::prelude::*;
use proptest::test_runner::TestCaseError;

const SUITE: prop_runner::Suite = prop_runner::Suite { key_fill: 7, tag: "PROP" };

/// Values around every edge the compartment update can produce, plus anything in i64.
fn interesting_i64() -> impl Strategy<Value = i64> {
    prop_oneof![
        4 => -(1i64 << 30)..(1i64 << 30),
        2 => (0u32..63, any::<bool>(), -3i64..=3).prop_map(|(b, neg, d)| {
            let x = (1i64 << b).wrapping_add(d);
            if neg { x.wrapping_neg() } else { x }
        }),
        1 => any::<i64>(),
    ]
}

#[test]
fn decay_never_increases_the_magnitude() {
    prop_runner::run(
        &SUITE,
        "decay-magnitude",
        20_000,
        (interesting_i64(), 0..=DECAY_MAX, 0..=DECAY_MAX),
        |(x, du, dv)| {
            // The state registers are at most 32 bits wide; beyond that the product is not meaningful.
            let x = x.clamp(-(1i64 << 40), 1i64 << 40);
            for keep in [keep_u(du), keep_v(dv)] {
                prop_assert!((0..=4096).contains(&keep), "keep {} for decay {}/{}", keep, du, dv);
                let y = decay(x, keep);
                prop_assert!(y.unsigned_abs() <= x.unsigned_abs(), "decay({}, {}) = {}", x, keep, y);
                // Same sign or zero: a decay never flips the state.
                prop_assert!(y == 0 || y.signum() == x.signum(), "decay({}, {}) = {}", x, keep, y);
            }
            // A larger decay constant never keeps more.
            if du < DECAY_MAX {
                prop_assert!(decay(x, keep_u(du + 1)).unsigned_abs() <= decay(x, keep_u(du)).unsigned_abs());
            }
            if dv < DECAY_MAX {
                prop_assert!(decay(x, keep_v(dv + 1)).unsigned_abs() <= decay(x, keep_v(dv)).unsigned_abs());
            }
            Ok(())
        },
    );
}

#[test]
fn decay_of_any_i64_does_not_panic() {
    // In debug builds an unchecked multiply would panic; the decay must wrap instead.
    prop_runner::run(&SUITE, "decay-total", 5_000, (any::<i64>(), any::<u16>()), |(x, d)| {
        let _ = decay(x, keep_u(d));
        let _ = decay(x, keep_v(d.min(DECAY_MAX)));
        Ok(())
    });
}

/// Two's-complement reference in i128: the unique value congruent to `x` mod 2^(bits+1) in
/// `[-2^bits, 2^bits)`.
fn wrap_reference(x: i64, bits: u32) -> i64 {
    let modulus = 1i128 << (bits + 1);
    let low = -(1i128 << bits);
    ((i128::from(x) - low).rem_euclid(modulus) + low) as i64
}

#[test]
fn wrap_is_identity_inside_and_twos_complement_outside() {
    prop_runner::run(&SUITE, "wrap", 20_000, (interesting_i64(), 1u32..=62), |(x, bits)| {
        let lo = -(1i64 << bits);
        let hi = (1i64 << bits) - 1;
        let w = wrap(x, bits);
        prop_assert!((lo..=hi).contains(&w), "wrap({}, {}) = {} outside range", x, bits, w);
        if (lo..=hi).contains(&x) {
            prop_assert_eq!(w, x, "not the identity inside the range");
        }
        prop_assert_eq!(w, wrap_reference(x, bits), "wrap({}, {})", x, bits);
        prop_assert_eq!(wrap(w, bits), w, "not idempotent");
        Ok(())
    });
    prop_runner::run(&SUITE, "wrap-q-u", 20_000, interesting_i64(), |x| {
        prop_assert_eq!(wrap_q(x), wrap_reference(x, Q_BITS));
        prop_assert_eq!(wrap_u(x), wrap_reference(x, U_BITS));
        Ok(())
    });
}

#[test]
fn wrap_is_additive_modulo_its_range() {
    // wrap(a + b) = wrap(wrap(a) + wrap(b)): accumulating wrapped partial sums loses nothing.
    prop_runner::run(
        &SUITE,
        "wrap-additive",
        10_000,
        (interesting_i64(), interesting_i64(), 1u32..=40),
        |(a, b, bits)| {
            let a = a >> 2;
            let b = b >> 2;
            prop_assert_eq!(wrap(a + b, bits), wrap(wrap(a, bits) + wrap(b, bits), bits));
            Ok(())
        },
    );
}

// ---------------------------------------------------------------------------------------------
// Random networks.

#[derive(Debug, Clone)]
struct RawPop {
    n: usize,
    decay_u: u16,
    decay_v: u16,
    vth_mant: u32,
    bias_mant: i32,
    bias_exp: u8,
    refract_delay: u8,
}

#[derive(Debug, Clone)]
struct Conn {
    /// Index into inputs then populations.
    pre: usize,
    post: usize,
    /// (pre fraction, post fraction, weight) in 1/65536ths of the sizes.
    synapses: Vec<(u16, u16, i16)>,
    weight_exp: i8,
    delay: u8,
}

#[derive(Debug, Clone)]
struct RandomNet {
    /// Lif populations (float path) if true, raw chip integers otherwise.
    float: bool,
    pops: Vec<RawPop>,
    /// (n_outputs, spikes as (step, source fraction)).
    inputs: Vec<(usize, Vec<(u64, u16)>)>,
    conns: Vec<Conn>,
}

fn random_net(max_neurons: usize) -> impl Strategy<Value = RandomNet> {
    let pop = (1..=max_neurons, 0..=DECAY_MAX, 0..=DECAY_MAX, 1u32..3000, -200i32..200, 0u8..=3, 1u8..=4)
        .prop_map(|(n, decay_u, decay_v, vth_mant, bias_mant, bias_exp, refract_delay)| RawPop {
            n,
            decay_u,
            decay_v,
            vth_mant,
            bias_mant,
            bias_exp,
            refract_delay,
        });
    let input = (1usize..=8, prop::collection::vec((1u64..40, any::<u16>()), 0..40));
    (any::<bool>(), prop::collection::vec(pop, 1..=3), prop::collection::vec(input, 1..=2)).prop_flat_map(
        |(float, pops, inputs)| {
            let n_sources = pops.len() + inputs.len();
            let n_pops = pops.len();
            let conn = (
                0..n_sources,
                0..n_pops,
                prop::collection::vec((any::<u16>(), any::<u16>(), -256i16..=255), 1..60),
                0i8..=2,
                0u8..=3,
            )
                .prop_map(|(pre, post, synapses, weight_exp, delay)| Conn {
                    pre,
                    post,
                    synapses,
                    weight_exp,
                    delay,
                });
            prop::collection::vec(conn, 1..=5).prop_map(move |conns| RandomNet {
                float,
                pops: pops.clone(),
                inputs: inputs.clone(),
                conns,
            })
        },
    )
}

fn scaled(fraction: u16, n: usize) -> usize {
    (fraction as usize * n) >> 16
}

fn build(r: &RandomNet) -> Network {
    let mut net = Network::new("random");
    net.seed = 5;
    let mut labels = Vec::new();
    let mut sizes = Vec::new();
    for (i, (n, spikes)) in r.inputs.iter().enumerate() {
        let mut by_step: std::collections::BTreeMap<u64, Vec<usize>> = Default::default();
        for &(t, s) in spikes {
            let source = scaled(s, *n);
            let list = by_step.entry(t).or_default();
            if !list.contains(&source) {
                list.push(source);
            }
        }
        net.inputs.push(Input {
            label: format!("in{i}"),
            n_outputs: *n,
            kind: InputKind::Spikes(by_step.into_iter().collect()),
        });
        labels.push(format!("in{i}"));
        sizes.push(*n);
    }
    for (i, p) in r.pops.iter().enumerate() {
        let neuron = if r.float {
            Neuron::Lif(Lif {
                bias: compiler::PerNeuron::All(f64::from(p.bias_mant) / 100.0),
                ..Lif::default()
            })
        } else {
            Neuron::Raw(compiler::RawCompartments {
                decay_u: p.decay_u,
                decay_v: p.decay_v,
                vth_mant: p.vth_mant,
                bias_mant: p.bias_mant,
                bias_exp: p.bias_exp,
                refract_delay: p.refract_delay,
                vmin_exp: 0,
                vmax_exp: 7,
            })
        };
        net.add_population(&format!("p{i}"), p.n, neuron);
        net.probes.push(Probe {
            label: format!("v{i}"),
            target: format!("p{i}"),
            kind: ProbeKind::Voltage,
            neurons: None,
        });
        net.probes.push(Probe {
            label: format!("u{i}"),
            target: format!("p{i}"),
            kind: ProbeKind::Current,
            neurons: None,
        });
        labels.push(format!("p{i}"));
        sizes.push(p.n);
    }
    for c in &r.conns {
        let post_label = format!("p{}", c.post);
        let n_pre = sizes[c.pre];
        let n_post = r.pops[c.post].n;
        let mut seen = std::collections::BTreeSet::new();
        let mut triples = Vec::new();
        for &(a, b, w) in &c.synapses {
            let (i, j) = (scaled(a, n_pre), scaled(b, n_post));
            if seen.insert((i, j)) {
                let weight = if r.float { f64::from(w) / 64.0 } else { f64::from(w) };
                triples.push((i, j, weight));
            }
        }
        let k = net.connect(
            &labels[c.pre],
            &post_label,
            compiler::Weights::Sparse(triples),
            if r.float { Some(0.005) } else { None },
        );
        net.connections[k].delay = c.delay;
        if !r.float {
            net.connections[k].weight_exp = Some(c.weight_exp);
        }
    }
    net
}

fn weights_on_grid(c: &Compiled) -> Result<(), TestCaseError> {
    for core in &c.image.cores {
        for entry in &core.synapse_entries {
            let group = core.synapse_groups[entry.group.0 as usize];
            let step = 1i32 << 8u32.saturating_sub(u32::from(group.weight_bits)).min(8);
            for row in &entry.rows {
                for &w in &row.weight_mant {
                    prop_assert!(
                        (WEIGHT_MANT_MIN..=WEIGHT_MANT_MAX).contains(&w),
                        "weight {} out of range",
                        w
                    );
                    prop_assert!(
                        i32::from(w) % step == 0,
                        "weight {} off the grid of {} bits",
                        w,
                        group.weight_bits
                    );
                }
            }
        }
    }
    Ok(())
}

#[test]
fn compile_then_verify_holds_on_random_networks() {
    let spec = BoardSpec::loihi1();
    prop_runner::run(&SUITE, "compile-verify", 150, random_net(300), |r| {
        let net = build(&r);
        match compile(&net, &spec, &Options::default()) {
            Ok(c) => {
                if let Err(e) = verify(&c.image, &spec) {
                    return Err(TestCaseError::fail(format!("verify rejects a compiled image: {e}")));
                }
                weights_on_grid(&c)?;
            }
            Err(e) => {
                let msg = e.to_string();
                prop_assert!(!msg.contains("internal"), "internal error on a valid network: {}", msg);
            }
        }
        Ok(())
    });
}

/// A board of small cores, so that populations of a few dozen neurons are split.
fn small_core_spec() -> BoardSpec {
    let mut spec = BoardSpec::loihi1();
    spec.chip.core.max_compartments = 16;
    spec
}

/// A board whose cores hold any population here whole.
fn big_core_spec() -> BoardSpec {
    let mut spec = BoardSpec::loihi1();
    spec.chip.core.max_compartments = 4096;
    spec.chip.core.max_input_axons = 1 << 16;
    spec.chip.core.max_output_axons = 1 << 16;
    spec.chip.core.max_synapse_bits = 1 << 30;
    spec
}

const RUN_STEPS: u64 = 60;

/// Spikes and probe values per step, keyed by population neuron so that placement does not matter.
fn trajectory(
    c: Compiled,
    net: &Network,
) -> Result<Vec<(Vec<(usize, usize)>, Vec<Vec<(usize, i32)>>)>, String> {
    let probes: Vec<Vec<usize>> =
        c.probes.iter().map(|p| p.compartments.iter().map(|x| x.0).collect()).collect();
    let options = BoardOptions { threads: 1, master_seed: net.seed, ..BoardOptions::default() };
    let mut live = Live::start(c, net, options).map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    for _ in 0..RUN_STEPS {
        let s = live.step(&[]).map_err(|e| e.to_string())?;
        let values = live.probe_values();
        let keyed = probes
            .iter()
            .zip(values)
            .map(|(neurons, vals)| {
                let mut v: Vec<(usize, i32)> = neurons.iter().copied().zip(vals).collect();
                v.sort_unstable();
                v
            })
            .collect();
        out.push((s.spikes, keyed));
    }
    Ok(out)
}

#[test]
fn splitting_preserves_behaviour() {
    let small = small_core_spec();
    let big = big_core_spec();
    prop_runner::run(&SUITE, "split-behaviour", 60, random_net(60), |mut r| {
        // Splitting is only behaviour-preserving where discretization does not depend on the piece:
        // raw populations (no discretization) always qualify.
        r.float = false;
        let net = build(&r);
        let whole = match compile(&net, &big, &Options { split: false, ..Options::default() }) {
            Ok(c) => c,
            Err(e) => {
                let msg = e.to_string();
                prop_assert!(!msg.contains("internal"), "{}", msg);
                return Ok(());
            }
        };
        let split = match compile(&net, &small, &Options::default()) {
            Ok(c) => c,
            Err(e) if e.is_resource_exhausted() => return Ok(()),
            Err(e) => return Err(TestCaseError::fail(format!("compiles whole but not split: {e}"))),
        };
        let any_split = split.blocks.len() > whole.blocks.len();
        verify(&split.image, &small).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let a = trajectory(whole, &net).map_err(TestCaseError::fail)?;
        let b = trajectory(split, &net).map_err(TestCaseError::fail)?;
        for (t, (x, y)) in a.iter().zip(&b).enumerate() {
            prop_assert_eq!(x, y, "step {} differs (split into more blocks: {})", t + 1, any_split);
        }
        Ok(())
    });
}
