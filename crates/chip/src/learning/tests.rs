//! Engine tests against hand-computed values (the reference profiles are checked bit-exactly by
//! the conformance crate's `learning-oracle/1` replayer).

use microcode::{LearningLimits, Program};

use super::*;
use crate::ids::{AxonIdx, CompartmentIdx};

fn program(dw: Option<&str>, dd: Option<&str>, dt: Option<&str>) -> Program {
    Program::compile(dw, dd, dt, &LearningLimits::default()).unwrap()
}

/// Rounds half up, deterministically: carry when the fraction is at least 1/2.
fn half_up(_site: RandomSite, fraction: f64) -> i32 {
    i32::from(fraction >= 0.5)
}

struct OneSynapse {
    pre: Vec<AxonIdx>,
    post: Vec<CompartmentIdx>,
    weight: Vec<i16>,
    delay: Vec<u8>,
    tag: Vec<i16>,
}

impl OneSynapse {
    fn new(weight: i16) -> Self {
        OneSynapse {
            pre: vec![AxonIdx(0)],
            post: vec![CompartmentIdx(0)],
            weight: vec![weight],
            delay: vec![0],
            tag: vec![0],
        }
    }
    fn view(&mut self) -> PlasticSynapses<'_> {
        PlasticSynapses {
            pre_axon: &self.pre,
            post_compartment: &self.post,
            weight_mant: &mut self.weight,
            delay: &mut self.delay,
            tag: &mut self.tag,
        }
    }
}

fn reward_engine(dw: &str) -> LearningEngine {
    let mut profile = LearningProfile::new(ProfileKind::Loihi1, program(Some(dw), None, None));
    profile.t_epoch = 4;
    profile.traces.r1 = Some(TraceParams { impulse: 20.5, tau: 4 });
    let shape = EngineShape { n_axons: 1, n_compartments: 1, n_synapses: 1, n_reward_channels: 1 };
    LearningEngine::new(profile, shape).unwrap()
}

fn run_epoch(engine: &mut LearningEngine, synapse: &mut OneSynapse, reward_steps: &[u32]) {
    for _ in 0..4 {
        if reward_steps.contains(&engine.step()) {
            engine.record_reward_spike(RewardChannelIdx(0), &mut half_up).unwrap();
        }
        engine.end_step(&mut synapse.view(), &mut half_up).unwrap();
    }
}

#[test]
fn fixed_point_decay_multiplier_is_q12() {
    // round(4096 * exp(-1/4)) = round(3189.97) = 3190.
    assert_eq!(
        DecayStep::new(TraceDecay::FixedPointQ12, TraceParams { impulse: 0.0, tau: 4 }),
        DecayStep::Fixed { multiplier: 3190 }
    );
    assert_eq!(Impulse::from_f64(20.5), Impulse { whole: 20, fraction: 128 });
}

#[test]
fn reward_trace_matches_hand_computed_values() {
    // r1: impulse 20.5, tau 4 (multiplier 3190/4096), epochs of 4 steps, half-up carries.
    // Epoch 1, r0 at step 2: H = 0, 0, 0+20+1 = 21, 21*3190 = 66990 -> 16 (frac .355),
    //   16*3190 = 51040 -> 12 (frac .461). r1 = 12.
    // Epoch 2, no spike: 12 -> 9 (.346) -> 7 (.009) -> 5 (.452) -> 3 (.894, up) = 4.
    // dw = u0*r1, mixed 8-bit (grid 2): acc = (w << 7) + (r1 << 7), so w grows by r1 per epoch.
    let mut engine = reward_engine("u0*r1");
    let mut synapse = OneSynapse::new(10);
    run_epoch(&mut engine, &mut synapse, &[2]);
    assert_eq!(engine.trace(TraceKind::R1, 0), 12);
    assert_eq!(synapse.weight[0], 22);
    run_epoch(&mut engine, &mut synapse, &[]);
    assert_eq!(engine.trace(TraceKind::R1, 0), 4);
    assert_eq!(synapse.weight[0], 26);
    // A graded r1 set by the host counts for one epoch only; the trace runs on underneath:
    // 4 -> 3 (.115) -> 2 (.336) -> 2 (1.557 up) -> 2.
    engine.set_reward_trace(RewardChannelIdx(0), 100).unwrap();
    run_epoch(&mut engine, &mut synapse, &[]);
    assert_eq!(synapse.weight[0], 126);
    assert_eq!(engine.trace(TraceKind::R1, 0), 2);
    run_epoch(&mut engine, &mut synapse, &[]);
    assert_eq!(synapse.weight[0], 128);
    assert!(engine.set_reward_trace(RewardChannelIdx(0), 128).is_err());
    assert!(engine.set_reward_trace(RewardChannelIdx(1), 5).is_err());
}

#[test]
fn reward_spike_factor_r0_is_one_bit() {
    // dw = 2^1*u0*r0: +2 per epoch with an r0 spike (on the grid of 2), nothing otherwise.
    let mut engine = reward_engine("2^1*u0*r0");
    let mut synapse = OneSynapse::new(0);
    run_epoch(&mut engine, &mut synapse, &[1, 3]);
    assert_eq!(synapse.weight[0], 2);
    run_epoch(&mut engine, &mut synapse, &[]);
    assert_eq!(synapse.weight[0], 2);
}

#[test]
fn loihi1_rounds_to_the_weight_grid_and_clips() {
    // dw = 2^3*u0 adds 8 per epoch: acc = 250*128 + 1024 = 33024 saturates at 2^15-1 = 32767,
    // which is 127.99 grid steps of 2; rounding up gives 256, clipped to the mixed maximum 254.
    let mut profile =
        LearningProfile::new(ProfileKind::Loihi1, program(Some("2^3*u0"), Some("2^6*u0"), None));
    profile.t_epoch = 1;
    let shape = EngineShape { n_axons: 1, n_compartments: 1, n_synapses: 1, n_reward_channels: 0 };
    let mut engine = LearningEngine::new(profile.clone(), shape).unwrap();
    let mut synapse = OneSynapse::new(250);
    let mut always_up = |_: RandomSite, f: f64| i32::from(f > 0.0);
    engine.end_step(&mut synapse.view(), &mut always_up).unwrap();
    assert_eq!(synapse.weight[0], 254);
    // The delay is clipped to 0..=62.
    assert_eq!(synapse.delay[0], 62);
    // Rounding down instead lands on 254 as well (floor of 127.99 steps = 127 -> 254).
    let mut engine = LearningEngine::new(profile.clone(), shape).unwrap();
    let mut synapse = OneSynapse::new(250);
    engine.end_step(&mut synapse.view(), &mut |_: RandomSite, _: f64| 0).unwrap();
    assert_eq!(synapse.weight[0], 254);
    // Excitatory 6-bit weights: grid 4, bounds 0..=252, and the accumulator saturates at 0.
    profile.weight = WeightFormat { sign_mode: SignMode::Excitatory, num_weight_bits: 6 };
    profile.program = program(Some("-2^3*u0 + 2^1*u0"), None, None);
    let mut engine = LearningEngine::new(profile, shape).unwrap();
    let mut synapse = OneSynapse::new(8);
    // -8 + 2 = -6 per epoch: 8 -> 2 -> floor to the grid of 4 = 0 (carry 0), then saturation.
    engine.end_step(&mut synapse.view(), &mut |_: RandomSite, _: f64| 0).unwrap();
    assert_eq!(synapse.weight[0], 0);
    engine.end_step(&mut synapse.view(), &mut |_: RandomSite, _: f64| 0).unwrap();
    assert_eq!(synapse.weight[0], 0);
}

#[test]
fn pair_stdp_on_loihi1_sees_traces_at_spike_times() {
    // T = 4. x1: impulse 16, tau 4. Pre spike at step 1, post spike at step 3.
    // x1 history (half-up): 0, 16, 16*3190/4096 = 12.46 -> 12, 12*3190 = 38280 -> 9.35 -> 9, 7.
    // dw = 2^-2*x1*y0: y0 product sees x1 at the post spike time (h = 3): 9/4 = 2.25.
    // acc = w<<7 + (9 << 5) = w*128 + 288; mixed 8-bit grid 2: 288/256 = 1.125 -> 1 step (half-up
    // carry on .125 = 0) -> +2.
    let mut profile =
        LearningProfile::new(ProfileKind::Loihi1, program(Some("2^-2*x1*y0 - 2^-2*y1*x0"), None, None));
    profile.t_epoch = 4;
    profile.traces.x1 = Some(TraceParams { impulse: 16.0, tau: 4 });
    profile.traces.y1 = Some(TraceParams { impulse: 16.0, tau: 4 });
    let shape = EngineShape { n_axons: 1, n_compartments: 1, n_synapses: 1, n_reward_channels: 0 };
    let mut engine = LearningEngine::new(profile, shape).unwrap();
    let mut synapse = OneSynapse::new(100);
    for step in 1..=4 {
        if step == 1 {
            engine.record_pre_spike(AxonIdx(0), &mut half_up).unwrap();
        }
        if step == 3 {
            engine.record_post_spike(CompartmentIdx(0), &mut half_up).unwrap();
        }
        let learned = engine.end_step(&mut synapse.view(), &mut half_up).unwrap();
        assert_eq!(learned, step == 4);
    }
    // The x0 product sees y1 at the pre spike (h = 1), when y1 was still 0: no depression.
    assert_eq!(synapse.weight[0], 102);
    assert_eq!(engine.trace(TraceKind::X1, 0), 7);
    // y1: 0, 0, 0, 16, 12.
    assert_eq!(engine.trace(TraceKind::Y1, 0), 12);
}

#[test]
fn silent_synapses_cost_no_randomness_and_do_not_change() {
    let mut profile =
        LearningProfile::new(ProfileKind::Loihi1, program(Some("2^-2*x1*y0 - 2^-2*y1*x0"), None, None));
    profile.traces.x1 = Some(TraceParams { impulse: 16.0, tau: 4 });
    let shape = EngineShape { n_axons: 2, n_compartments: 2, n_synapses: 4, n_reward_channels: 0 };
    let mut engine = LearningEngine::new(profile, shape).unwrap();
    let pre: Vec<AxonIdx> = [0, 1, 0, 1].map(AxonIdx).to_vec();
    let post: Vec<CompartmentIdx> = [0, 0, 1, 1].map(CompartmentIdx).to_vec();
    let mut weight = vec![10, 20, 30, 40];
    let mut synaptic_draws = 0;
    let mut counting = |site: RandomSite, _: f64| {
        if matches!(site, RandomSite::Synaptic { .. }) {
            synaptic_draws += 1;
        }
        0
    };
    engine.record_post_spike(CompartmentIdx(1), &mut counting).unwrap();
    let mut view = PlasticSynapses {
        pre_axon: &pre,
        post_compartment: &post,
        weight_mant: &mut weight,
        delay: &mut [],
        tag: &mut [],
    };
    engine.end_step(&mut view, &mut counting).unwrap();
    // Only the two synapses onto compartment 1 were evaluated (x1 is 0 there: no change), and a
    // change of 0 leaves the weight on its grid, so no rounding decision is asked for.
    assert_eq!(engine.last_updates(), 2);
    assert_eq!(synaptic_draws, 0);
    assert_eq!(weight, vec![10, 20, 30, 40]);
}

#[test]
fn stochastic_rounding_is_unbiased() {
    let mut state = 0x1234_5678_u64;
    let mut rounding = StochasticRounding(|| {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        state
    });
    let n = 100_000;
    let ups: i32 = (0..n)
        .map(|_| rounding.carry(RandomSite::Synaptic { target: microcode::RuleTarget::Dw, synapse: 0 }, 0.25))
        .sum();
    let mean = f64::from(ups) / f64::from(n);
    // Binomial standard deviation sqrt(.25*.75/1e5) = 0.0014; 5 sigma band.
    assert!((mean - 0.25).abs() < 0.007, "mean {mean}");
    let downs: i32 = (0..1000)
        .map(|_| rounding.carry(RandomSite::Synaptic { target: microcode::RuleTarget::Dw, synapse: 0 }, -0.5))
        .sum();
    assert!((-600..=-400).contains(&downs), "{downs}");
    assert_eq!(
        rounding.carry(RandomSite::Synaptic { target: microcode::RuleTarget::Dw, synapse: 0 }, 0.0),
        0
    );
}

#[test]
fn profiles_are_validated() {
    let shape = EngineShape { n_axons: 1, n_compartments: 1, n_synapses: 1, n_reward_channels: 1 };
    let mut profile = LearningProfile::new(ProfileKind::Loihi1, program(Some("x0"), None, None));
    profile.t_epoch = 64;
    assert!(matches!(LearningEngine::new(profile.clone(), shape), Err(LearningError::InvalidProfile { .. })));
    profile.t_epoch = 0;
    assert!(LearningEngine::new(profile, shape).is_err());
    let b2l = LearningProfile::new(ProfileKind::Brian2Loihi, program(Some("x0*r1"), None, None));
    let e = LearningEngine::new(b2l, shape).unwrap_err();
    assert!(e.to_string().contains("r1"), "{e}");
    let b2l = LearningProfile::new(ProfileKind::Brian2Loihi, program(Some("x0"), None, Some("y0")));
    assert!(LearningEngine::new(b2l, shape).is_err());
    let mut reads_channel_3 = LearningProfile::new(ProfileKind::Loihi1, program(Some("u0*r1"), None, None));
    reads_channel_3.reward_channel = RewardChannelIdx(3);
    assert!(LearningEngine::new(reads_channel_3, shape).is_err());
    let mut engine = LearningEngine::new(
        LearningProfile::new(ProfileKind::Loihi1, program(Some("x0"), None, None)),
        shape,
    )
    .unwrap();
    assert!(matches!(
        engine.record_pre_spike(AxonIdx(1), &mut half_up),
        Err(LearningError::OutOfRange { .. })
    ));
    let mut synapse = OneSynapse::new(0);
    synapse.post = vec![CompartmentIdx(0), CompartmentIdx(0)];
    assert!(matches!(
        engine.end_step(&mut synapse.view(), &mut half_up),
        Err(LearningError::SynapseViewMismatch { .. })
    ));
}

#[test]
fn brian_decay_factor_is_printed_to_15_digits() {
    assert_eq!(brian_decay_factor(6), 0.833333333333333);
    assert_ne!(brian_decay_factor(6), 1.0 - 1.0 / 6.0);
    assert_eq!(brian_decay_factor(8), 0.875);
}

#[test]
fn pes_stochastic_round_and_hand_computed_update() {
    assert_eq!(stochastic_round(2.25, 0.3, 127.0), 2.0);
    assert_eq!(stochastic_round(2.25, 0.2, 127.0), 3.0);
    assert_eq!(stochastic_round(-2.25, 0.2, 127.0), -3.0);
    assert_eq!(stochastic_round(500.0, 0.9, 127.0), 127.0);
    let params = PesParams {
        train_epoch: 2,
        learn_epoch: 2,
        trace_decay: 0.5,
        tracing_mag: 10.0,
        lr_int: 1,
        lr_exp: -7,
        real_weight_exp: 10,
        learn_frac: 7,
        overflow_bits: 2,
        shift_bits: 1,
        n_errors: 1,
    };
    let mut pes = PesLearner::new(params, 1).unwrap();
    let mut row = vec![0i64, 0];
    let mut p = || 0.5;
    pes.record_axon_hit(0).unwrap();
    let step = pes.end_step(&[8], &mut [&mut row[..]], &mut p).unwrap();
    assert_eq!(step, PesStep::default());
    let step = pes.end_step(&[8], &mut [&mut row[..]], &mut p).unwrap();
    assert!(step.traces_updated && step.weights_updated);
    // trace = 0.5*0 + 10 = 10. e = [-8, 8]; d = -80, 80; prod = shift(d, 7 - 7 - 2) = -20, 20;
    // lw = 0 + prod; lw * 2^-8 = -0.078, 0.078 -> 0 (p = .5): weights stay 0.
    assert_eq!(pes.traces(), &[10]);
    assert_eq!(row, vec![0, 0]);
}

/// nengo-loihi's `l_pes` case: its learning synapse is driven only by host inputs, so the PES
/// learner can be replayed alone against the checkpoints' weights and traces.
#[test]
fn pes_replays_the_l_pes_case() {
    use serde_json::Value;
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/data/oracle/nengo-loihi/l_pes.json");
    let case: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let synapse = &case["blocks"][0]["synapses"][0];
    let l = &synapse["learning"];
    let int = |v: &Value| v.as_i64().unwrap();
    let params = PesParams {
        train_epoch: int(&l["train_epoch"]) as u32,
        learn_epoch: int(&l["learn_epoch"]) as u32,
        trace_decay: l["trace_decay"].as_f64().unwrap(),
        tracing_mag: l["tracing_mag"].as_f64().unwrap(),
        lr_int: int(&l["lr_int"]),
        lr_exp: int(&l["lr_exp"]) as i32,
        real_weight_exp: int(&l["real_weight_exp"]) as i32,
        learn_frac: int(&l["learn_frac"]) as i32,
        overflow_bits: int(&l["overflow_bits"]) as i32,
        shift_bits: int(&synapse["shift_bits"]) as i32,
        n_errors: int(&l["n_errors"]) as usize,
    };
    let n_axons = int(&synapse["n_axons"]) as usize;
    assert!(
        synapse["axon_to_weight_map"].is_null() && case["inputs"][0]["axons"][0]["compartment_map"].is_null()
    );
    let mut pes = PesLearner::new(params, n_axons).unwrap();
    let mut rows: Vec<Vec<i64>> = synapse["weights"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e[0].as_array().unwrap().iter().map(int).collect())
        .collect();
    let n_steps = int(&case["n_steps"]) as usize;
    let mut spikes_at = vec![Vec::new(); n_steps + 1];
    for entry in case["inputs"][0]["spikes"].as_array().unwrap() {
        let t = int(&entry[0]) as usize;
        if t <= n_steps {
            spikes_at[t] = entry[1].as_array().unwrap().iter().map(|v| int(v) as usize).collect();
        }
    }
    let checkpoints = case["expected"]["checkpoints"].as_array().unwrap();
    let mut checked = 0;
    for t in 1..=n_steps {
        for &axon in &spikes_at[t - 1] {
            pes.record_axon_hit(axon).unwrap();
        }
        let errors: Vec<i32> = case["stimulus"]["pes_errors"][t - 1][0]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| int(v) as i32)
            .collect();
        let draws: Vec<f64> = case["stimulus"]["learn_draws"][t - 1]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|a| a.as_array().unwrap().iter().map(|k| int(k) as f64 / 2f64.powi(53)))
            .collect();
        let mut next = draws.iter().copied();
        let mut uniform = || next.next().expect("a recorded draw");
        let mut row_refs: Vec<&mut [i64]> = rows.iter_mut().map(|r| &mut r[..]).collect();
        pes.end_step(&errors, &mut row_refs, &mut uniform).unwrap();
        assert!(next.next().is_none(), "step {t} left draws unused");
        if let Some(cp) = checkpoints.iter().find(|c| int(&c["step"]) as usize == t) {
            let traces: Vec<i64> = cp["traces"][0].as_array().unwrap().iter().map(int).collect();
            assert_eq!(pes.traces(), &traces[..], "traces at step {t}");
            let weights: Vec<Vec<i64>> = cp["weights"][0]
                .as_array()
                .unwrap()
                .iter()
                .map(|e| e[0].as_array().unwrap().iter().map(int).collect())
                .collect();
            assert_eq!(rows, weights, "weights at step {t}");
            checked += 1;
        }
    }
    assert_eq!(checked, checkpoints.len());
}

#[test]
fn loihi1_with_the_core_prng_rounds_without_bias() {
    // dw = 2^-3*u0 asks for +1/8 weight unit per epoch; on the mixed 8-bit grid of 2 that is a
    // step of 2 with probability 1/16. Over 3200 epochs from -256 the expected end is -256 + 400
    // = 144, with binomial sigma 2*sqrt(3200/16*15/16) = 27.4: the band is 5 sigma.
    let profile = LearningProfile::new(ProfileKind::Loihi1, program(Some("2^-3*u0"), None, None));
    let shape = EngineShape { n_axons: 1, n_compartments: 1, n_synapses: 1, n_reward_channels: 0 };
    for seed in 0..4 {
        let mut engine = LearningEngine::new(profile.clone(), shape).unwrap();
        let mut synapse = OneSynapse::new(-256);
        let mut prng = crate::CorePrng::for_core(seed, 0);
        let mut rounding = StochasticRounding(|| prng.next_u64());
        for _ in 0..3200 {
            engine.end_step(&mut synapse.view(), &mut rounding).unwrap();
        }
        let end = i32::from(synapse.weight[0]);
        assert!((144 - 137..=144 + 137).contains(&end), "seed {seed}: {end}");
        assert_eq!(end % 2, 0, "stays on the grid");
    }
}

/// A deterministic word stream (splitmix64) for the index-vs-scan and kernel comparisons.
pub(super) struct WordStream(pub(super) u64);
impl WordStream {
    pub(super) fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

/// The learning phase finds its synapses from the spiking neurons; it must give the same
/// weights, tags, traces and the same number of draws from the same stream as evaluating every
/// synapse at every epoch end, for rules gated by x0/y0 dependencies, x0/y0/r0 factors and uK.
#[test]
#[allow(clippy::manual_is_multiple_of)] // is_multiple_of is newer than the workspace's rust-version
fn indexed_learning_matches_a_scan_over_every_synapse() {
    let rules: [(&str, Option<&str>, u8); 5] = [
        ("2^-2*x1*y0 - 2^-2*y1*x0", None, 1),
        ("2^-2*x1*y0 - 2^-2*y1*x0", None, 3),
        ("-7*2^-3*x0*y0*w + 7*2^-2*x0*y0*(r1 - 16)", None, 1),
        ("u0*x0*y1 - 2^-1*u1*y0*x1 + 2^-3*u2*r0*w", Some("2^3*x0*y0 - u1*t"), 2),
        ("2^-3*u1*w - x0*y1 + 3*y0*(x1 - 4)", None, 1),
    ];
    let (n_axons, n_compartments, n_synapses) = (8usize, 16usize, 90usize);
    for (rule_index, &(dw, dt, t_epoch)) in rules.iter().enumerate() {
        let mut layout = WordStream(17 + rule_index as u64);
        let pre: Vec<AxonIdx> =
            (0..n_synapses).map(|_| AxonIdx((layout.next_u64() % n_axons as u64) as u32)).collect();
        let post: Vec<CompartmentIdx> = (0..n_synapses)
            .map(|_| CompartmentIdx((layout.next_u64() % n_compartments as u64) as u32))
            .collect();
        let initial_weight: Vec<i16> =
            (0..n_synapses).map(|_| ((layout.next_u64() % 200) as i16 - 100) * 2).collect();
        let mut profile = LearningProfile::new(ProfileKind::Loihi1, program(Some(dw), None, dt));
        profile.t_epoch = t_epoch;
        profile.traces.x1 = Some(TraceParams { impulse: 24.5, tau: 6 });
        profile.traces.y1 = Some(TraceParams { impulse: 18.25, tau: 4 });
        profile.traces.r1 = Some(TraceParams { impulse: 30.0, tau: 5 });
        let shape = EngineShape { n_axons, n_compartments, n_synapses, n_reward_channels: 1 };
        let mut runs = Vec::new();
        for full_scan in [true, false] {
            let mut engine = LearningEngine::new(profile.clone(), shape).unwrap();
            engine.full_scan = full_scan;
            let mut weight = initial_weight.clone();
            let mut tag = vec![0i16; n_synapses];
            let mut delay = vec![0u8; n_synapses];
            let mut spikes = WordStream(99 + rule_index as u64);
            let mut words = WordStream(5);
            let mut draws = 0u64;
            let mut traces = Vec::new();
            let mut updates = 0u64;
            for step in 0..240u32 {
                let mut next = || {
                    draws += 1;
                    words.next_u64()
                };
                let mut rng = StochasticRounding(&mut next);
                for a in 0..n_axons {
                    if spikes.next_u64() % 5 == 0 {
                        engine.record_pre_spike(AxonIdx(a as u32), &mut rng).unwrap();
                    }
                }
                for c in 0..n_compartments {
                    if spikes.next_u64() % 7 == 0 {
                        engine.record_post_spike(CompartmentIdx(c as u32), &mut rng).unwrap();
                    }
                }
                if spikes.next_u64() % 4 == 0 {
                    engine.record_reward_spike(RewardChannelIdx(0), &mut rng).unwrap();
                }
                if step % 3 == 0 {
                    engine.set_reward_trace(RewardChannelIdx(0), (step % 128) as u8).unwrap();
                }
                let mut view = PlasticSynapses {
                    pre_axon: &pre,
                    post_compartment: &post,
                    weight_mant: &mut weight,
                    delay: &mut delay,
                    tag: &mut tag,
                };
                engine.end_step(&mut view, &mut rng).unwrap();
                updates += engine.last_updates();
                for kind in [TraceKind::X1, TraceKind::Y1] {
                    let owners = if kind == TraceKind::X1 { n_axons } else { n_compartments };
                    traces.extend((0..owners).map(|o| engine.trace(kind, o)));
                }
                traces.push(engine.trace(TraceKind::R1, 0));
            }
            runs.push((weight, tag, traces, draws, updates));
        }
        let (scan, indexed) = (&runs[0], &runs[1]);
        assert_ne!(scan.0, initial_weight, "rule {dw}: the weights must move for the test to mean anything");
        assert_eq!(scan.0, indexed.0, "rule {dw}: weights");
        assert_eq!(scan.1, indexed.1, "rule {dw}: tags");
        assert_eq!(scan.2, indexed.2, "rule {dw}: traces");
        assert_eq!(scan.3, indexed.3, "rule {dw}: draws");
        assert!(indexed.4 <= scan.4, "rule {dw}: the index evaluates no more synapses than the scan");
        if rule_index == 2 {
            // x0 * y0 gates: only synapses with both spikes are evaluated.
            assert!(indexed.4 * 3 < scan.4, "rule {dw}: {} vs {} evaluations", indexed.4, scan.4);
        }
    }
}
