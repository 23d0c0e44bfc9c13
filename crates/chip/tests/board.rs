//! The running board against hand-computed values, the scalar reference model and itself at
//! different thread counts.

mod common_boards;

use chip::*;
use common_boards::{random_board, random_inputs, Reference};

fn one_core(params: CompartmentParams, n: usize) -> CoreImage {
    let mut core = CoreImage::new(CoreAddress::new(0, 0));
    for _ in 0..n {
        core.push_compartment(params);
    }
    core
}

/// Every core's u, v, refractory counters and spikes against the reference after a step; returns
/// the step's spike count.
fn assert_matches_reference(board: &Board, reference: &Reference, context: &str) -> usize {
    let mut spikes = 0;
    for c in 0..reference.u.len() {
        let s = board.core_state(CoreSlot(c as u32)).unwrap();
        let widen = |x: &[i32]| x.iter().map(|&x| x as i64).collect::<Vec<_>>();
        assert_eq!(widen(s.u), reference.u[c], "{context} core {c} u");
        assert_eq!(widen(s.v), reference.v[c], "{context} core {c} v");
        let r: Vec<i64> = s.refractory.iter().map(|&x| x as i64).collect();
        assert_eq!(r, reference.refr[c], "{context} core {c} refractory");
        let sp: Vec<usize> = s.spiked.iter().map(|c| c.index()).collect();
        assert_eq!(sp, reference.spiked[c], "{context} core {c} spikes");
        spikes += sp.len();
    }
    spikes
}

/// A core whose axon 0 reaches compartment 0 with weight mant `w` (current `w << 6`) and `delay`.
fn delay_board(w: i16, delay: u8) -> Board {
    let p = CompartmentParams { decay_u: 4095, decay_v: 4095, vth_mant: 1 << 16, ..Default::default() };
    let mut core = one_core(p, 2);
    core.synapse_groups.push(SynapseGroup::default());
    core.synapse_entries.push(SynapseEntry {
        group: SynapseGroupIdx(0),
        rows: vec![SynapseRow { targets: vec![0, 1], weight_mant: vec![w, w], delays: vec![delay, 0] }],
    });
    core.input_axons.push(InputAxon { entry: SynapseEntryIdx(0), compartment_base: 0 });
    Board::new(
        &BoardSpec::loihi1(),
        BoardImage { cores: vec![core], host_sources: vec![] },
        BoardOptions::default(),
    )
    .unwrap()
}

#[test]
fn synaptic_delay_integrates_d_steps_late() {
    // decay_u = 4095 forgets u each step, so u(t) is exactly the input integrated at t.
    for delay in [0u8, 1, 5, 62] {
        let mut board = delay_board(3, delay);
        let spike = HostInputs {
            axon_spikes: vec![AxonSpike { core: CoreSlot(0), axon: AxonIdx(0), atom: 0 }],
            ..Default::default()
        };
        let none = HostInputs::default();
        let mut u0 = Vec::new();
        let mut u1 = Vec::new();
        for t in 1..=70u64 {
            // Host spike in step 1 with SameStep timing = a spike emitted at step 0.
            board.step(if t == 1 { &spike } else { &none }).unwrap();
            let s = board.core_state(CoreSlot(0)).unwrap();
            u0.push(s.u[0]);
            u1.push(s.u[1]);
        }
        for t in 1..=70usize {
            let expect0 = if t == 1 + delay as usize { 3 << 6 } else { 0 };
            let expect1 = if t == 1 { 3 << 6 } else { 0 };
            assert_eq!(u0[t - 1], expect0, "delay {delay}, step {t}");
            assert_eq!(u1[t - 1], expect1, "delay {delay}, step {t}, undelayed synapse");
        }
    }
}

#[test]
fn compartment_spike_through_delay_arrives_at_t_plus_1_plus_d() {
    // Compartment 0 (bias, spikes at step 1) -> core's axon 0 -> compartment 1 with delay 2:
    // emitted at t = 1, integrated at t = 1 + 1 + 2 = 4.
    let mut core = CoreImage::new(CoreAddress::new(0, 0));
    core.push_compartment(CompartmentParams {
        decay_u: 4095,
        decay_v: 4095,
        vth_mant: 0,
        bias_mant: 1,
        refract_delay: 63,
        ..Default::default()
    });
    core.push_compartment(CompartmentParams {
        decay_u: 4095,
        decay_v: 4095,
        vth_mant: 1000,
        ..Default::default()
    });
    core.synapse_groups.push(SynapseGroup::default());
    core.synapse_entries.push(SynapseEntry {
        group: SynapseGroupIdx(0),
        rows: vec![SynapseRow { targets: vec![1], weight_mant: vec![7], delays: vec![2] }],
    });
    core.input_axons.push(InputAxon { entry: SynapseEntryIdx(0), compartment_base: 0 });
    core.output_axons[0].push(AxonTarget { core: CoreAddress::new(0, 0), axon: AxonIdx(0), atom: 0 });
    let mut board = Board::new(
        &BoardSpec::loihi1(),
        BoardImage { cores: vec![core], host_sources: vec![] },
        BoardOptions::default(),
    )
    .unwrap();
    let mut u1 = Vec::new();
    let mut spikes0 = Vec::new();
    for _ in 0..8 {
        board.step(&HostInputs::default()).unwrap();
        let s = board.core_state(CoreSlot(0)).unwrap();
        u1.push(s.u[1]);
        spikes0.push(s.spiked.contains(&CompartmentIdx(0)));
    }
    assert!(spikes0[0], "v = 1 > 0 at step 1");
    assert_eq!(spikes0[1..].iter().filter(|&&s| s).count(), 0, "refractory for 62 steps");
    assert_eq!(u1, vec![0, 0, 0, 7 << 6, 0, 0, 0, 0]);
}

#[test]
fn next_step_timing_equals_same_step_one_later() {
    let (spec, image) = random_board(5, 8, 24, true);
    let run = |timing: HostInputTiming| {
        let options = BoardOptions { host_input_timing: timing, master_seed: 9, ..Default::default() };
        let mut board = Board::new(&spec, image.clone(), options).unwrap();
        let mut hashes = Vec::new();
        for t in 1..=60u64 {
            // The inputs integrated in step t + 1 are `random_inputs(t + 1)` in both runs: NextStep
            // gets them one step early.
            let inputs = match timing {
                HostInputTiming::NextStep => random_inputs(3, t + 1, 8, 8, 24),
                HostInputTiming::SameStep if t == 1 => HostInputs::default(),
                HostInputTiming::SameStep => random_inputs(3, t, 8, 8, 24),
            };
            board.step(&inputs).unwrap();
            let s = board.core_state(CoreSlot(1)).unwrap();
            hashes.push((s.u.to_vec(), s.v.to_vec()));
        }
        (hashes, board.total_counters().spikes)
    };
    let (next, spikes) = run(HostInputTiming::NextStep);
    let (same, _) = run(HostInputTiming::SameStep);
    assert!(spikes > 20);
    for t in 0..60 {
        assert!(next[t] == same[t], "step {} differs", t + 1);
    }
}

#[test]
fn fast_step_matches_the_scalar_reference() {
    for (seed, delays) in [(1u64, false), (2, true), (3, true)] {
        let (spec, image) = random_board(seed, 8, 32, delays);
        let options =
            BoardOptions { master_seed: seed, skip_idle_cores: seed % 2 == 0, ..Default::default() };
        let mut board = Board::new(&spec, image.clone(), options).unwrap();
        let mut reference = Reference::new(image, seed, spec.chip.cores_per_chip as u64);
        let mut spikes = 0;
        for t in 1..=150u64 {
            let inputs = random_inputs(seed, t, 8, 8, 32);
            board.step(&inputs).unwrap();
            reference.step(&inputs);
            spikes += assert_matches_reference(&board, &reference, &format!("seed {seed} step {t}"));
        }
        assert!(spikes > 100, "the test network is active ({spikes} spikes)");
    }
}

#[test]
fn results_are_identical_at_1_2_and_3_threads() {
    let (spec, image) = random_board(11, 12, 48, true);
    let hashes = |threads: usize| {
        let options =
            BoardOptions { threads, min_cores_per_thread: 1, master_seed: 77, ..Default::default() };
        let mut board = Board::new(&spec, image.clone(), options).unwrap();
        let mut out = Vec::new();
        let mut cross_chip = 0u64;
        for t in 1..=200u64 {
            let c = board.step(&random_inputs(4, t, 8, 12, 48)).unwrap();
            cross_chip += c.axon_spikes;
            out.push(board.state_hash());
        }
        assert!(cross_chip > 500);
        out
    };
    let one = hashes(1);
    assert_eq!(one, hashes(2));
    assert_eq!(one, hashes(3));
    // The hash sees the state: a different seed changes the noise and so the hashes.
    let options = BoardOptions { master_seed: 78, ..Default::default() };
    let mut other = Board::new(&spec, image.clone(), options).unwrap();
    for t in 1..=200u64 {
        other.step(&random_inputs(4, t, 8, 12, 48)).unwrap();
    }
    assert_ne!(*one.last().unwrap(), other.state_hash());
}

#[test]
fn idle_core_skipping_is_bit_exact() {
    let (spec, image) = random_board(21, 8, 32, false);
    let run = |skip: bool| {
        let options = BoardOptions { skip_idle_cores: skip, master_seed: 1, ..Default::default() };
        let mut board = Board::new(&spec, image.clone(), options).unwrap();
        (1..=120u64)
            .map(|t| {
                // Sparse input so that cores fall idle.
                let inputs = if t % 40 < 3 { random_inputs(8, t, 8, 8, 32) } else { HostInputs::default() };
                board.step(&inputs).unwrap();
                board.state_hash()
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(run(true), run(false));
}

/// The per-compartment skip (the awake list) against the plain step and the scalar reference:
/// one large quiet core (few biased compartments, input on a few steps) and a dense one. With
/// `common_shift`, every synapse group has the same weight exponent and host currents come only on
/// some steps, so that narrow steps accumulate unshifted mantissas (see `uniform_row_shift`).
#[test]
fn idle_compartment_skipping_is_bit_exact_and_skips() {
    for (seed, n_cx, quiet, common_shift) in [
        (41u64, 512usize, true, false),
        (42, 512, true, false),
        (43, 64, false, false),
        (44, 512, true, true),
    ] {
        let (spec, mut image) = random_board(seed, 2, n_cx, false);
        for core in &mut image.cores {
            if common_shift {
                core.synapse_groups.iter_mut().for_each(|g| g.weight_exp = 2);
            }
            core.noise = CoreNoise::default();
            core.compartments.noise_enabled.iter_mut().for_each(|e| *e = false);
            if quiet {
                // Decays that reach 0 (decay 0 keeps u or v forever), and 1 biased compartment in
                // 40 (of 1 in 5), so that most of the core can fall asleep between inputs.
                let cx = &mut core.compartments;
                cx.decay_u.iter_mut().for_each(|d| *d = (*d).max(400));
                cx.decay_v.iter_mut().for_each(|d| *d = (*d).max(256));
                // Little recurrence, or the network excites itself into sustained activity.
                for (i, targets) in core.output_axons.iter_mut().enumerate() {
                    if i % 8 != 0 {
                        targets.clear();
                    }
                }
                for (i, b) in core.compartments.bias_mant.iter_mut().enumerate() {
                    if i % 40 != 0 {
                        *b = 0;
                    }
                }
            }
        }
        let inputs = |t: u64| {
            if !quiet || t % 9 < 2 {
                let mut hi = random_inputs(seed, t, 8, 2, n_cx);
                if common_shift && t.is_multiple_of(2) {
                    hi.currents.clear();
                }
                hi
            } else {
                HostInputs::default()
            }
        };
        for strict in [false, true] {
            let run = |skip: bool| {
                let options = BoardOptions {
                    skip_idle_cores: skip,
                    strict_overflow: strict,
                    master_seed: seed,
                    ..Default::default()
                };
                let mut board = Board::new(&spec, image.clone(), options).unwrap();
                let mut trace = Vec::new();
                let mut visited = 0u64;
                for t in 1..=300u64 {
                    let result = board.step(&inputs(t)).map_err(|e| e.to_string());
                    visited += board.last_compartments_visited();
                    let spiked: Vec<Vec<u32>> = (0..2)
                        .map(|c| board.core_state(CoreSlot(c)).unwrap().spiked.iter().map(|x| x.0).collect())
                        .collect();
                    trace.push((board.state_hash(), spiked, board.last_counters(), result));
                }
                (trace, visited)
            };
            let (plain, plain_visited) = run(false);
            let (skipping, skip_visited) = run(true);
            for (t, (a, b)) in plain.iter().zip(&skipping).enumerate() {
                assert_eq!(a, b, "seed {seed} strict {strict}: step {} differs", t + 1);
            }
            let spikes: usize = plain.iter().map(|(_, s, _, _)| s.iter().map(Vec::len).sum::<usize>()).sum();
            assert!(spikes > 50, "seed {seed}: the network is active ({spikes} spikes)");
            assert_eq!(plain_visited, 300 * 2 * n_cx as u64);
            if quiet {
                assert!(
                    skip_visited * 5 < plain_visited,
                    "seed {seed}: the skip visited {skip_visited} of {plain_visited} compartment updates"
                );
            }
        }
        // And against the scalar reference model.
        let options = BoardOptions { master_seed: seed, ..Default::default() };
        let mut board = Board::new(&spec, image.clone(), options).unwrap();
        let mut reference = Reference::new(image.clone(), seed, spec.chip.cores_per_chip as u64);
        for t in 1..=300u64 {
            let hi = inputs(t);
            board.step(&hi).unwrap();
            reference.step(&hi);
            assert_matches_reference(&board, &reference, &format!("seed {seed} step {t}"));
        }
    }
}

#[test]
fn reset_keeps_weights_and_clears_state() {
    let (spec, image) = random_board(31, 4, 16, true);
    let mut board = Board::new(&spec, image, BoardOptions::default()).unwrap();
    let fresh = board.state_hash();
    board.set_synapse_weight(CoreSlot(0), SynapseEntryIdx(0), 0, 0, -17).unwrap();
    for t in 1..=30 {
        board.step(&random_inputs(1, t, 8, 4, 16)).unwrap();
    }
    assert_eq!(board.total_counters().host_weight_writes, 1);
    board.reset_state();
    for c in 0..4 {
        let s = board.core_state(CoreSlot(c)).unwrap();
        assert!(s.u.iter().chain(s.v).all(|&x| x == 0) && s.refractory.iter().all(|&r| r == 0));
    }
    assert_eq!(board.synapse_weight(CoreSlot(0), SynapseEntryIdx(0), 0, 0), Some(-17));
    assert_ne!(fresh, board.state_hash(), "noise streams and time continue");
}

#[test]
fn growth_keeps_state_and_checks_limits() {
    let tiny = BoardSpec::from_ron(
        &std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../chip-configs/tiny.ron"))
            .unwrap(),
        "tiny.ron",
    )
    .unwrap();
    let p =
        CompartmentParams { decay_u: 100, decay_v: 100, vth_mant: 50, bias_mant: 300, ..Default::default() };
    let core = one_core(p, 10);
    let mut board =
        Board::new(&tiny, BoardImage { cores: vec![core], host_sources: vec![] }, BoardOptions::default())
            .unwrap();
    for _ in 0..5 {
        board.step(&HostInputs::default()).unwrap();
    }
    let before = board.core_state(CoreSlot(0)).unwrap().v.to_vec();
    let first = board.add_compartments(CoreSlot(0), &[p; 4]).unwrap();
    assert_eq!(first, CompartmentIdx(10));
    let s = board.core_state(CoreSlot(0)).unwrap();
    assert_eq!(&s.v[..10], &before[..]);
    assert_eq!(&s.v[10..], &[0, 0, 0, 0]);
    // 64 compartments per core on the tiny chip.
    let err = board.add_compartments(CoreSlot(0), &[p; 51]).unwrap_err();
    assert!(
        matches!(
            err,
            ChipError::ResourceExhausted { resource: Resource::Compartments, needed: 65, available: 64, .. }
        ),
        "{err}"
    );
    // A second core, a synapse entry, an axon, output axons from core 0 into it.
    let slot = board.add_core(CoreImage::new(CoreAddress::new(0, 1))).unwrap();
    board.add_compartments(slot, &[p; 2]).unwrap();
    let g = board.add_synapse_group(slot, SynapseGroup::default()).unwrap();
    let e =
        board.add_synapse_entry(slot, SynapseEntry { group: g, rows: vec![SynapseRow::default()] }).unwrap();
    board.add_synapse(slot, e, 0, 1, 100, 0).unwrap();
    board.add_synapse(slot, e, 0, 0, -100, 3).unwrap();
    let ax = board.add_input_axon(slot, InputAxon { entry: e, compartment_base: 0 }).unwrap();
    board
        .add_output_axon(
            CoreSlot(0),
            CompartmentIdx(0),
            AxonTarget { core: CoreAddress::new(0, 1), axon: ax, atom: 0 },
        )
        .unwrap();
    // Bad target compartment (base + index >= n).
    let err = board.add_input_axon(slot, InputAxon { entry: e, compartment_base: 1 }).unwrap_err();
    assert!(matches!(err, ChipError::InvalidImage { .. }), "{err}");
    let err = board
        .add_output_axon(
            CoreSlot(0),
            CompartmentIdx(1),
            AxonTarget { core: CoreAddress::new(0, 3), axon: ax, atom: 0 },
        )
        .unwrap_err();
    assert!(err.to_string().contains("not a core in use"), "{err}");
    let mut saw = false;
    for _ in 0..30 {
        board.step(&HostInputs::default()).unwrap();
        saw |= board.core_state(slot).unwrap().u[1] != 0;
    }
    assert!(saw, "spikes of core 0 reach the grown core");
    // 4 cores on the tiny chip.
    board.add_core(CoreImage::new(CoreAddress::new(0, 2))).unwrap();
    board.add_core(CoreImage::new(CoreAddress::new(0, 3))).unwrap();
    let err = board.add_core(CoreImage::new(CoreAddress::new(0, 3))).unwrap_err();
    assert!(matches!(err, ChipError::ResourceExhausted { resource: Resource::Cores, .. }), "{err}");
}

#[test]
fn limits_are_checked_from_counts() {
    let spec = BoardSpec::loihi1();
    let p = CompartmentParams::default();
    let mut core = one_core(p, 1025);
    let err = Board::new(
        &spec,
        BoardImage { cores: vec![core.clone()], host_sources: vec![] },
        BoardOptions::default(),
    )
    .err()
    .unwrap();
    assert_eq!(err.to_string(), "chip 0 core 0: compartments (1025) exceeded max (1024)");
    core = one_core(p, 8);
    for i in 0..8 {
        core.compartments.vth_mant[i] = i as u32;
    }
    let err = check_core(&spec, &core).unwrap_err();
    assert!(matches!(
        err,
        ChipError::ResourceExhausted { resource: Resource::Thresholds, needed: 8, available: 7, .. }
    ));
    core = one_core(p, 1);
    core.compartments.vth_mant[0] = 1 << 17;
    assert!(check_core(&spec, &core).unwrap_err().to_string().contains("allowed 0..=131071"));
    core = one_core(p, 1);
    core.compartments.refract_delay[0] = 64;
    assert!(check_core(&spec, &core).unwrap_err().to_string().contains("allowed 1..=63"));
    core = one_core(p, 1);
    core.vmin = -5;
    assert!(check_core(&spec, &core).is_err());
    // A Pohoiki Springs board with two cores in use on far-apart chips costs only those cores.
    let springs = BoardSpec { n_chips: 768, name: "Pohoiki Springs".into(), ..BoardSpec::loihi1() };
    let cores = vec![one_core(p, 4), CoreImage { address: CoreAddress::new(767, 127), ..one_core(p, 4) }];
    let mut board =
        Board::new(&springs, BoardImage { cores, host_sources: vec![] }, BoardOptions::default()).unwrap();
    board.step(&HostInputs::default()).unwrap();
    assert_eq!(board.n_cores(), 2);
}

#[test]
fn strict_mode_reports_the_overflow() {
    let p = CompartmentParams { decay_u: 0, decay_v: 4095, vth_mant: 131071, ..Default::default() };
    let mut core = one_core(p, 1);
    core.synapse_groups.push(SynapseGroup { weight_exp: 7, ..Default::default() });
    core.synapse_entries.push(SynapseEntry {
        group: SynapseGroupIdx(0),
        rows: vec![SynapseRow { targets: vec![0], weight_mant: vec![255], delays: vec![] }],
    });
    core.input_axons.push(InputAxon { entry: SynapseEntryIdx(0), compartment_base: 0 });
    let image = BoardImage { cores: vec![core], host_sources: vec![] };
    let spike = HostInputs {
        axon_spikes: vec![AxonSpike { core: CoreSlot(0), axon: AxonIdx(0), atom: 0 }],
        ..Default::default()
    };
    let mut lenient = Board::new(&BoardSpec::loihi1(), image.clone(), BoardOptions::default()).unwrap();
    let mut strict =
        Board::new(&BoardSpec::loihi1(), image, BoardOptions { strict_overflow: true, ..Default::default() })
            .unwrap();
    // 255 << 13 = 2088960 < 2^21: no q overflow, but u (no decay) overflows 2^23 after 5 spikes.
    let mut step = 0;
    loop {
        step += 1;
        lenient.step(&spike).unwrap();
        match strict.step(&spike) {
            Ok(_) => assert!(step < 10),
            Err(ChipError::Overflow { kind, step: s, .. }) => {
                assert_eq!(kind, OverflowKind::U);
                assert_eq!(s, 5);
                break;
            }
            Err(e) => panic!("{e}"),
        }
    }
    assert_eq!(lenient.total_counters().overflow_u, 1);
    assert_eq!(lenient.state_hash(), strict.state_hash(), "strict mode completes the step");
    let bad = HostInputs {
        axon_spikes: vec![AxonSpike { core: CoreSlot(0), axon: AxonIdx(3), atom: 0 }],
        ..Default::default()
    };
    assert!(matches!(lenient.step(&bad), Err(ChipError::InvalidInput { .. })));
}

#[test]
fn w_network_generator_has_the_statistics() {
    let o = workload::WOptions { n: 2048, f: 64, p: 0.05, steps: 100, seed: 1, cores_per_chip: 128 };
    let w = workload::w_network(&o).unwrap();
    assert_eq!(w.image.cores.len(), 2);
    let spikes: usize = w.inputs.iter().map(|h| h.axon_spikes.len()).sum();
    let expected = 2048.0 * 100.0 * 0.05;
    assert!((spikes as f64 - expected).abs() < 0.1 * expected, "{spikes}");
    let row = &w.image.cores[1].synapse_entries[5].rows[0];
    let mut t = row.targets.clone();
    t.sort();
    t.dedup();
    assert_eq!(t.len(), 64, "distinct targets");
    assert!(row.weight_mant.iter().all(|w| (-64..=127).contains(w)));
    let mut board = Board::new(&BoardSpec::loihi1(), w.image.clone(), BoardOptions::default()).unwrap();
    for hi in &w.inputs {
        board.step(hi).unwrap();
    }
    assert_eq!(board.total_counters().synaptic_events, w.events_per_run);
    let rate = board.total_counters().spikes as f64 / (2048.0 * 100.0);
    assert!(rate > 0.01 && rate < 0.2, "compartments fire at a few percent ({rate})");
}

/// The 32-bit (narrow) accumulation and compartment kernels against the scalar reference, on
/// cores built to reach every kernel: uniform parameters with and without bias, per-compartment
/// parameters, and rows heavy enough that a step's input bound passes 2^31 (the 64-bit path) or
/// stays just under it while q still overflows its 21 bits. Overflow counts are compared too.
#[test]
fn narrow_and_wide_accumulation_match_the_scalar_reference() {
    for seed in [31u64, 32, 33] {
        let (spec, mut image) = random_board(seed, 6, 32, false);
        for (c, core) in image.cores.iter_mut().enumerate() {
            let cx = &mut core.compartments;
            if c % 3 != 1 {
                // Noise takes the general loop: keep it to the cores random_board gives a noise setup.
                cx.noise_enabled.fill(false);
            }
            if c % 2 == 0 {
                let first = cx.get(0).unwrap();
                cx.decay_u.fill(first.decay_u);
                cx.decay_v.fill(first.decay_v);
                cx.vth_mant.fill(first.vth_mant);
                cx.refract_delay.fill(first.refract_delay);
                if c % 4 == 0 {
                    cx.bias_mant.fill(0);
                }
            }
            if c % 3 == 0 {
                // weight_exp 7: one synapse delivers 255 << 13. Entry 0 (2056 synapses into one
                // compartment) passes the 2^31 bound alone: its sum, 2^32 - 2^16, wraps 32 bits to
                // a value inside q's 21-bit range, so 32-bit accumulation would miss the q overflow.
                // Entry 1 (600, spread, never compartment 3) stays under the bound and still wraps q.
                for g in &mut core.synapse_groups {
                    g.weight_exp = 7;
                }
                let row = &mut core.synapse_entries[0].rows[0];
                row.targets = vec![3; 2056];
                row.weight_mant = vec![255; 2056];
                let row = &mut core.synapse_entries[1].rows[0];
                row.targets = (0..600).map(|k| [k * 7 % 32, 4][(k * 7 % 32 == 3) as usize] as u16).collect();
                row.weight_mant = (0..600).map(|k| if k % 3 == 0 { -256 } else { 255 }).collect();
            }
        }
        let options =
            BoardOptions { master_seed: seed, skip_idle_cores: seed % 2 == 1, ..Default::default() };
        let mut board = Board::new(&spec, image.clone(), options).unwrap();
        let mut reference = Reference::new(image, seed, spec.chip.cores_per_chip as u64);
        let (mut spikes, mut q_overflows) = (0, 0);
        for t in 1..=150u64 {
            let mut inputs = random_inputs(seed, t, 8, 6, 32);
            // The heavy rows (discrete axons 0 and 1 of core 0) on some steps.
            for axon in [0u32, 1] {
                if (t + axon as u64).is_multiple_of(4) {
                    inputs.axon_spikes.push(AxonSpike { core: CoreSlot(0), axon: AxonIdx(axon), atom: 0 });
                }
            }
            let counters = board.step(&inputs).unwrap();
            reference.step(&inputs);
            let [q, u, u2] = reference.overflows;
            assert_eq!(
                (counters.overflow_q, counters.overflow_u, counters.overflow_u2),
                (q, u, u2),
                "seed {seed} step {t} overflow counts"
            );
            q_overflows += q;
            spikes += assert_matches_reference(&board, &reference, &format!("seed {seed} step {t}"));
        }
        assert!(spikes > 100, "the test network is active ({spikes} spikes)");
        assert!(q_overflows > 0, "the heavy rows wrap q");
    }
}
