//! Growing a placed, running block in place (`Live::grow`): new neurons on the block's own core,
//! nothing moved or reset, the accounts and the independent recount kept true, and a typed error
//! when the core is full.

use chip::{BoardOptions, BoardSpec, Resource};
use compiler::{
    compile, verify_accounts, Allocator, CompileError, Connection, Growth, Input, InputKind, Lif, Live,
    Network, Neuron, Options, PerNeuron, Population, Probe, ProbeKind, Weights,
};

fn start(net: &Network, spec: &BoardSpec, allocator: Allocator) -> Live {
    let c = compile(net, spec, &Options { allocator, ..Options::default() }).unwrap();
    verify_accounts(&c.image, spec, &c.alloc.cores).unwrap();
    Live::start(c, net, BoardOptions::default()).unwrap()
}

fn check_accounts(live: &Live, spec: &BoardSpec) {
    verify_accounts(&live.image(), spec, &live.compiled.alloc.cores).unwrap_or_else(|e| panic!("{e}"));
}

/// A connection from `pre` into the population spawned when `p` is full.
fn to_p_more(pre: &str) -> Connection {
    Connection {
        label: None,
        pre: pre.into(),
        post: "p_more".into(),
        weights: Weights::All(3.0),
        tau_s: Some(0.005),
        delay: 0,
        learning_rule: None,
        reinforcement: None,
        weight_exp: None,
    }
}

fn lif(bias: f64) -> Neuron {
    Neuron::Lif(Lif { bias: PerNeuron::All(bias), ..Lif::default() })
}

/// `in` (regular spikes) -> `p` -> `q`, a constant current into `p`, probes on both. `q` comes
/// first so that under `pack` `p` is the last block of the shared core.
fn chain(n_p: usize) -> Network {
    let mut net = Network::new("chain");
    net.add_population("q", 3, lif(0.0));
    net.add_population("p", n_p, lif(0.5));
    net.add_input("in", 4, InputKind::Regular { period: 3, phase: 1 });
    net.inputs.push(Input {
        label: "bias_p".into(),
        n_outputs: 1,
        kind: InputKind::Current { target: "p".into(), amplitude: 0.25, start: 0, stop: None },
    });
    net.connect("in", "p", Weights::All(1.5), Some(0.005));
    net.connect("p", "q", Weights::All(2.0), Some(0.004));
    for (label, target, kind) in [("pv", "p", ProbeKind::Voltage), ("qu", "q", ProbeKind::Current)] {
        net.probes.push(Probe { label: label.into(), target: target.into(), kind, neurons: None });
    }
    net
}

#[test]
fn a_block_grown_before_step_0_runs_bit_identically_to_the_population_compiled_at_its_final_size() {
    let spec = BoardSpec::loihi1();
    for allocator in [Allocator::CorePerBlock, Allocator::Pack] {
        let mut grown = start(&chain(5), &spec, allocator);
        let cores_before = grown.board.n_cores();
        let report = grown.grow("p", 4).unwrap();
        assert_eq!(report.first_step, 1);
        assert_eq!(report.neurons, 5..9);
        assert_eq!(grown.board.n_cores(), cores_before, "growth in place opens no core");
        let p_block = grown.compiled.blocks.iter().position(|b| b.label == "p").unwrap();
        assert_eq!(report.core, grown.compiled.placements[p_block].core);
        check_accounts(&grown, &spec);
        let whole = compile(&chain(9), &spec, &Options { allocator, ..Options::default() }).unwrap();
        // The same resources as compiled at 9 neurons, core by core.
        let recount = verify_accounts(&grown.image(), &spec, &grown.compiled.alloc.cores).unwrap();
        let reference = verify_accounts(&whole.image, &spec, &whole.alloc.cores).unwrap();
        assert_eq!(recount, reference, "{allocator:?}");
        assert_eq!(grown.compiled.block_utilization(), whole.block_utilization());
        let mut whole = Live::start(whole, &chain(9), BoardOptions::default()).unwrap();
        let (mut p_spikes, mut q_spikes) = (0, 0);
        for _ in 0..200 {
            let a = grown.step(&[]).unwrap();
            let b = whole.step(&[]).unwrap();
            assert_eq!(a, b, "{allocator:?}");
            assert_eq!(grown.probe_values(), whole.probe_values(), "step {}", a.step);
            p_spikes += a.spikes.iter().filter(|&&(pop, k)| pop == 1 && k >= 5).count();
            q_spikes += a.spikes.iter().filter(|&&(pop, _)| pop == 0).count();
        }
        assert!(p_spikes > 0, "the new neurons never fired");
        assert!(q_spikes > 0, "q never fired");
    }
}

#[test]
fn a_block_grown_while_running_keeps_its_state_and_new_neurons_start_at_zero() {
    let spec = BoardSpec::loihi1();
    let mut live = start(&chain(5), &spec, Allocator::CorePerBlock);
    let mut reference = start(&chain(5), &spec, Allocator::CorePerBlock);
    for _ in 0..40 {
        assert_eq!(live.step(&[]).unwrap(), reference.step(&[]).unwrap());
    }
    let v_before = live.probe_values()[0].clone();
    let report = live.grow("p", 3).unwrap();
    assert_eq!(report.first_step, 41);
    assert_eq!(report.compartments.len(), 3);
    check_accounts(&live, &spec);
    // The existing compartments keep u and v; the new ones start at 0.
    let v_after = live.probe_values()[0].clone();
    assert_eq!(v_after[..5], v_before[..]);
    assert_eq!(v_after[5..], [0, 0, 0]);
    let mut new_fired = false;
    for _ in 0..200 {
        let a = live.step(&[]).unwrap();
        let b = reference.step(&[]).unwrap();
        // p's old neurons get exactly the input they got before (nothing feeds back into p).
        let old_p = |s: &compiler::StepSpikes| -> Vec<(usize, usize)> {
            s.spikes.iter().copied().filter(|&(pop, k)| pop == 1 && k < 5).collect()
        };
        assert_eq!(old_p(&a), old_p(&b), "step {}", a.step);
        new_fired |= a.spikes.iter().any(|&(pop, k)| pop == 1 && k >= 5);
    }
    assert!(new_fired);
}

#[test]
fn growth_reaches_exactly_the_core_limit_and_one_more_is_a_typed_error_that_changes_nothing() {
    let spec = BoardSpec::loihi1();
    let limit = spec.chip.core.max_compartments as usize;
    let mut net = Network::new("full");
    net.add_population("p", limit - 24, lif(0.0));
    net.add_input("in", 2, InputKind::Regular { period: 2, phase: 1 });
    net.connect("in", "p", Weights::All(3.0), Some(0.005));
    let mut live = start(&net, &spec, Allocator::CorePerBlock);
    live.step(&[]).unwrap();
    live.grow("p", 20).unwrap();
    live.grow("p", 4).unwrap();
    check_accounts(&live, &spec);
    let p_core = live.compiled.placements[0].core;
    assert_eq!(live.compiled.alloc.cores[0].compartments, limit as u64);
    live.step(&[]).unwrap();
    let hash = live.board.state_hash();
    let image = live.image();
    match live.grow("p", 1).unwrap_err() {
        CompileError::ResourceExhausted { object, resource, needed, available, utilization } => {
            assert!(object.contains("population 'p'") && object.contains(&p_core.to_string()), "{object}");
            assert_eq!(resource, Resource::Compartments);
            assert_eq!((needed, available), (limit as u64 + 1, limit as u64));
            assert!(utilization.contains(&format!("{limit} of {limit} compartments")), "{utilization}");
            assert!(utilization.starts_with("1 of 128 cores"), "{utilization}");
        }
        other => panic!("{other}"),
    }
    assert_eq!(live.board.state_hash(), hash);
    assert_eq!(live.image(), image);
    check_accounts(&live, &spec);
    // The caller continues by spawning the extra neurons as a new population on another core.
    let report = live
        .spawn(&Growth {
            populations: vec![Population { label: "p_more".into(), n_neurons: 1, neuron: lif(0.0) }],
            connections: vec![to_p_more("in")],
            ..Growth::default()
        })
        .unwrap_err();
    // Existing inputs cannot gain destinations; a new input drives the new block.
    assert!(report.to_string().contains("existing input"), "{report}");
    let report = live
        .spawn(&Growth {
            populations: vec![Population { label: "p_more".into(), n_neurons: 1, neuron: lif(0.0) }],
            inputs: vec![Input { label: "in_more".into(), n_outputs: 2, kind: InputKind::Host }],
            connections: vec![to_p_more("in_more")],
            ..Growth::default()
        })
        .unwrap();
    assert_ne!(report.blocks[0].1, p_core);
    check_accounts(&live, &spec);
    let mut fired = 0;
    for _ in 0..50 {
        fired += live.step(&[]).unwrap().spikes.len();
    }
    assert!(fired > 0);
}

#[test]
fn a_core_full_of_input_axons_is_the_error_when_a_pre_population_grows() {
    // p -> q with q on its own core: each new p neuron needs an input axon on q's core.
    let mut spec = BoardSpec::loihi1();
    spec.chip.core.max_input_axons = 10;
    let mut net = Network::new("axons");
    net.add_population("q", 2, lif(0.0));
    net.add_population("p", 8, lif(1.0));
    net.connect("p", "q", Weights::All(1.0), Some(0.005));
    let mut live = start(&net, &spec, Allocator::CorePerBlock);
    live.grow("p", 2).unwrap();
    check_accounts(&live, &spec);
    match live.grow("p", 1).unwrap_err() {
        CompileError::ResourceExhausted { object, resource, needed, available, .. } => {
            assert!(object.contains("population 'p'"), "{object}");
            assert_eq!(resource, Resource::InputAxons);
            assert_eq!((needed, available), (11, 10));
        }
        other => panic!("{other}"),
    }
    check_accounts(&live, &spec);
}

#[test]
fn growth_in_place_is_refused_where_it_cannot_be_exact_and_says_what_to_do() {
    let spec = BoardSpec::loihi1();
    // Under pack, `q` is followed by `p` on the shared core.
    let mut live = start(&chain(5), &spec, Allocator::Pack);
    let e = live.grow("q", 1).unwrap_err().to_string();
    assert!(e.contains("not the last block") && e.contains("Live::spawn"), "{e}");
    let e = live.grow("nobody", 1).unwrap_err().to_string();
    assert!(e.contains("'nobody'"), "{e}");
    let e = live.grow("p", 0).unwrap_err().to_string();
    assert!(e.contains("at least 1"), "{e}");
    // Per-neuron parameters and weights do not say what new neurons get.
    let mut net = chain(5);
    net.populations[1].neuron =
        Neuron::Lif(Lif { bias: PerNeuron::Each(vec![0.1, 0.2, 0.3, 0.4, 0.5]), ..Lif::default() });
    let mut live = start(&net, &spec, Allocator::CorePerBlock);
    let e = live.grow("p", 1).unwrap_err().to_string();
    assert!(e.contains("per-neuron"), "{e}");
    let mut net = chain(5);
    net.connections[1].weights = Weights::Dense(vec![vec![1.0; 3]; 5]);
    let mut live = start(&net, &spec, Allocator::CorePerBlock);
    let hash = live.board.state_hash();
    let e = live.grow("p", 1).unwrap_err().to_string();
    assert!(e.contains("connection 'p->q'") && e.contains("Weights::All"), "{e}");
    assert_eq!(live.board.state_hash(), hash);
    // A block that was split over several cores.
    let mut net = Network::new("big");
    net.add_population("big", spec.chip.core.max_compartments as usize + 1, lif(0.0));
    let mut live = start(&net, &spec, Allocator::CorePerBlock);
    let e = live.grow("big", 1).unwrap_err().to_string();
    assert!(e.contains("split"), "{e}");
}

#[test]
fn a_grown_reinforcement_population_sends_rewards_from_its_new_neurons() {
    let spec = BoardSpec::loihi1();
    let mut net = Network::new("rewarded");
    net.add_population("pre", 4, lif(2.0));
    net.add_population("post", 3, lif(0.0));
    net.add_population("reward", 2, lif(3.0));
    let k = net.connect("pre", "post", Weights::All(2.0), Some(0.005));
    net.connections[k].learning_rule = Some("dw = 2^-2 * x1 * y0 * r1".into());
    net.connections[k].reinforcement = Some("reward".into());
    let mut live = start(&net, &spec, Allocator::CorePerBlock);
    live.grow("reward", 3).unwrap();
    check_accounts(&live, &spec);
    let image = live.image();
    let reward_core = live.compiled.placements[2].core;
    let core = image.cores.iter().find(|c| c.address == reward_core).unwrap();
    assert_eq!(core.reward_outputs.len(), 5);
    let mut whole = net.clone();
    whole.populations[2].n_neurons = 5;
    let c = compile(&whole, &spec, &Options::default()).unwrap();
    let reference = c.image.cores.iter().find(|c| c.address == reward_core).unwrap();
    assert_eq!(core.reward_outputs, reference.reward_outputs);
}

#[test]
fn a_raw_block_grows_in_place_like_one_compiled_at_its_final_size() {
    let raw = |n: usize| {
        let mut net = Network::new("raw");
        net.add_population("drive", 2, lif(3.0));
        net.add_population(
            "r",
            n,
            Neuron::Raw(compiler::RawCompartments {
                decay_u: 410,
                decay_v: 200,
                vth_mant: 300,
                bias_mant: 0,
                bias_exp: 0,
                refract_delay: 2,
                vmin_exp: 0,
                vmax_exp: 7,
            }),
        );
        let k = net.connect("drive", "r", Weights::All(40.0), None);
        net.connections[k].weight_exp = Some(2);
        net.probes.push(Probe {
            label: "rv".into(),
            target: "r".into(),
            kind: ProbeKind::Voltage,
            neurons: None,
        });
        net
    };
    let spec = BoardSpec::loihi1();
    let mut grown = start(&raw(3), &spec, Allocator::CorePerBlock);
    grown.grow("r", 5).unwrap();
    check_accounts(&grown, &spec);
    let mut whole = start(&raw(8), &spec, Allocator::CorePerBlock);
    let mut new_fired = false;
    for _ in 0..100 {
        let a = grown.step(&[]).unwrap();
        assert_eq!(a, whole.step(&[]).unwrap());
        assert_eq!(grown.probe_values(), whole.probe_values());
        new_fired |= a.spikes.iter().any(|&(p, k)| p == 1 && k >= 3);
    }
    assert!(new_fired);
}
