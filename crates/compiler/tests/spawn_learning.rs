//! Learning-engine rules on connections spawned onto a running board: the connection becomes
//! plastic on the chip (a learning profile on the post core, its traces and reinforcement
//! channel), and learns exactly as the same connection compiled up front.

use chip::{BoardOptions, BoardSpec, SynapseEntryIdx};
use compiler::{
    compile, verify, verify_accounts, Allocator, Connection, Growth, Lif, Live, Network, Neuron, Options,
    PerNeuron, Population, Weights,
};

const REWARDED: &str = "dw = 2^-2 * x1 * y0 * r1 - 2^-3 * y1 * x0";
const STDP: &str = "dw = 2^-2 * x1 * y0 - 2^-2 * y1 * x0";

fn lif(bias: f64) -> Neuron {
    Neuron::Lif(Lif { bias: PerNeuron::All(bias), ..Lif::default() })
}

/// A driven `pre` and a `reward` population; the learning connection comes later.
fn base() -> Network {
    let mut net = Network::new("learn-later");
    net.add_population("pre", 6, lif(2.0));
    net.add_population("reward", 2, lif(3.0));
    net
}

fn learning_connection(rule: &str, reinforcement: Option<&str>) -> Connection {
    Connection {
        label: None,
        pre: "pre".into(),
        post: "post".into(),
        weights: Weights::All(3.0),
        tau_s: Some(0.005),
        delay: 0,
        learning_rule: Some(rule.into()),
        reinforcement: reinforcement.map(Into::into),
        weight_exp: None,
    }
}

/// A static connection with larger weights keeps the plastic weights mid-range, where the rule
/// can move them both ways.
fn static_connection() -> Connection {
    Connection {
        label: Some("drive".into()),
        pre: "reward".into(),
        learning_rule: None,
        weights: Weights::All(9.0),
        ..learning_connection("", None)
    }
}

fn growth(rule: &str, reinforcement: Option<&str>) -> Growth {
    Growth {
        populations: vec![Population { label: "post".into(), n_neurons: 3, neuron: lif(0.0) }],
        inputs: vec![],
        connections: vec![static_connection(), learning_connection(rule, reinforcement)],
        probes: vec![],
    }
}

fn start(net: &Network, spec: &BoardSpec, allocator: Allocator) -> Live {
    let c = compile(net, spec, &Options { allocator, ..Options::default() }).unwrap();
    verify_accounts(&c.image, spec, &c.alloc.cores).unwrap();
    Live::start(c, net, BoardOptions::default()).unwrap()
}

/// Every weight mantissa of the connection `pre->post` as the board uses it now.
fn weights(live: &Live) -> Vec<i16> {
    let post_block = live.compiled.blocks.iter().position(|b| b.label == "post").unwrap();
    let si = live.compiled.blocks[post_block].synapses.iter().position(|s| s.label == "pre->post").unwrap();
    let core = live.compiled.placements[post_block].core;
    let slot = live.slot(core).unwrap();
    let base = live.compiled.entry_bases[&(post_block, si)];
    let mut out = Vec::new();
    for e in 0..6 {
        for k in 0..3 {
            out.push(live.board.synapse_weight(slot, SynapseEntryIdx(base + e), 0, k).unwrap());
        }
    }
    out
}

fn whole(rule: &str, reinforcement: Option<&str>) -> Network {
    let mut net = base();
    let g = growth(rule, reinforcement);
    net.populations.extend(g.populations);
    net.connections.extend(g.connections);
    net
}

#[test]
fn a_rule_spawned_before_step_0_learns_bit_identically_to_the_same_rule_compiled_up_front() {
    let spec = BoardSpec::loihi1();
    for (rule, reinforcement) in [(REWARDED, Some("reward")), (STDP, None)] {
        for allocator in [Allocator::CorePerBlock, Allocator::Pack] {
            let mut grown = start(&base(), &spec, allocator);
            grown.spawn(&growth(rule, reinforcement)).unwrap();
            let mut up_front = start(&whole(rule, reinforcement), &spec, allocator);
            // The grown board holds what the compiler would have emitted.
            let image = grown.image();
            verify_accounts(&image, &spec, &grown.compiled.alloc.cores).unwrap();
            let post_core = grown.compiled.placements[grown.compiled.blocks.len() - 1].core;
            let core = image.cores.iter().find(|c| c.address == post_core).unwrap();
            let reference = up_front.image();
            let reference_core = reference.cores.iter().find(|c| c.address == post_core).unwrap();
            assert_eq!(core.learning_profiles, reference_core.learning_profiles, "{rule} {allocator:?}");
            assert_eq!(core.reward_channels, reference_core.reward_channels);
            assert_eq!(core.synapse_groups, reference_core.synapse_groups);
            assert!(core.synapse_groups.iter().any(|g| g.plastic));
            let all_rewards = |im: &chip::BoardImage| {
                let mut v: Vec<_> = im.cores.iter().flat_map(|c| c.reward_outputs.clone()).collect();
                v.sort_by_key(|r| (r.core, r.channel.0, r.compartment));
                v
            };
            assert_eq!(all_rewards(&image), all_rewards(&reference));
            let v = verify(&image, &spec).unwrap();
            let vr = verify(&reference, &spec).unwrap();
            assert_eq!(v, vr, "the independent recount sees the same profiles, words and traces");

            let initial = weights(&grown);
            assert_eq!(initial, weights(&up_front));
            for _ in 0..300 {
                let a = grown.step(&[]).unwrap();
                let b = up_front.step(&[]).unwrap();
                assert_eq!(a, b);
                assert_eq!(weights(&grown), weights(&up_front), "step {}", a.step);
            }
            assert_eq!(grown.board.state_hash(), up_front.board.state_hash());
            assert_ne!(weights(&grown), initial, "{rule}: the rule never changed a weight");
        }
    }
}

#[test]
fn a_rule_spawned_while_running_learns_from_the_next_step() {
    let spec = BoardSpec::loihi1();
    let mut live = start(&base(), &spec, Allocator::CorePerBlock);
    for _ in 0..40 {
        live.step(&[]).unwrap();
    }
    let report = live.spawn(&growth(REWARDED, Some("reward"))).unwrap();
    assert_eq!(report.first_step, 41);
    verify_accounts(&live.image(), &spec, &live.compiled.alloc.cores).unwrap();
    let initial = weights(&live);
    let mut changed = false;
    for _ in 0..300 {
        live.step(&[]).unwrap();
        changed |= weights(&live) != initial;
    }
    assert!(changed, "the spawned plastic synapses never learned");
    assert!(live.board.total_counters().learning_updates > 0);
}

#[test]
fn a_second_connection_with_the_same_rule_reuses_the_profile_and_channel() {
    let spec = BoardSpec::loihi1();
    let mut live = start(&base(), &spec, Allocator::CorePerBlock);
    live.spawn(&growth(REWARDED, Some("reward"))).unwrap();
    let mut second = learning_connection(REWARDED, Some("reward"));
    second.pre = "reward".into();
    second.label = Some("reward->post".into());
    live.spawn(&Growth { connections: vec![second], ..Growth::default() }).unwrap();
    let image = live.image();
    verify_accounts(&image, &spec, &live.compiled.alloc.cores).unwrap();
    let post_block = live.compiled.blocks.iter().position(|b| b.label == "post").unwrap();
    let post_core = live.compiled.placements[post_block].core;
    let core = image.cores.iter().find(|c| c.address == post_core).unwrap();
    assert_eq!(core.learning_profiles.len(), 1);
    assert_eq!(core.reward_channels, 1);
    assert_eq!(core.synapse_groups.iter().filter(|g| g.plastic).count(), 1);
    assert_eq!(live.compiled.learning.len(), 2);
    let plastic_entries =
        core.synapse_entries.iter().filter(|e| core.synapse_groups[e.group.index()].plastic).count();
    assert_eq!(plastic_entries, 6 + 2);
}

#[test]
fn a_spawned_rule_that_does_not_compile_or_has_no_reward_changes_nothing() {
    let spec = BoardSpec::loihi1();
    let mut live = start(&base(), &spec, Allocator::CorePerBlock);
    live.step(&[]).unwrap();
    let hash = live.board.state_hash();
    let cores = live.board.n_cores();
    let e = live.spawn(&growth("dw = x1 * y0 * q7", None)).unwrap_err().to_string();
    assert!(e.contains("connection 'pre->post'") && e.contains("`q7`"), "{e}");
    let e = live.spawn(&growth(REWARDED, None)).unwrap_err().to_string();
    assert!(e.contains("reinforcement"), "{e}");
    let e = live.spawn(&growth(REWARDED, Some("nobody"))).unwrap_err().to_string();
    assert!(e.contains("'nobody'"), "{e}");
    assert_eq!(live.board.state_hash(), hash);
    assert_eq!(live.board.n_cores(), cores);
    assert_eq!(live.compiled.alloc.cores.len(), cores);
    // The label "post" is still free.
    live.spawn(&growth(STDP, None)).unwrap();
}
