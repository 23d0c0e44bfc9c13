//! The simulator's serde form: a simulator saved mid-run (grown, with weights, gains and biases
//! changed, host spikes pushed and input in flight behind a delay) and read back steps on exactly
//! as the original; equal states give equal bytes; a state that does not fit its network is refused.

use compiler::{
    Connection, Input, InputKind, Lif, Network, Neuron, PerNeuron, Population, Probe, ProbeKind, Weights,
};
use floatsim::{LifStepping, SimOptions, Simulator};

fn lif(bias: f64) -> Neuron {
    Neuron::Lif(Lif { bias: PerNeuron::All(bias), ..Lif::default() })
}

/// A network using delays, filters, currents, regular and host inputs, and every probe kind.
fn busy(stepping: LifStepping) -> Simulator {
    let mut net = Network::new("busy");
    net.add_population("a", 3, lif(1.3));
    net.add_population("b", 2, lif(0.4));
    net.add_input("host", 2, InputKind::Host);
    net.add_input("reg", 1, InputKind::Regular { period: 4, phase: 1 });
    let c = net.connect(
        "a",
        "b",
        Weights::Dense(vec![vec![0.3, 0.1], vec![0.2, 0.5], vec![0.4, 0.0]]),
        Some(0.005),
    );
    net.connections[c].delay = 3;
    net.connect("host", "a", Weights::All(0.7), None);
    net.connect("reg", "b", Weights::Dense(vec![vec![0.6, 0.6]]), None);
    net.add_input(
        "i",
        1,
        InputKind::Current { target: "b".into(), amplitude: 0.8, start: 10, stop: Some(40) },
    );
    for (label, target, kind) in
        [("sa", "a", ProbeKind::Spikes), ("vb", "b", ProbeKind::Voltage), ("ub", "b", ProbeKind::Current)]
    {
        net.probes.push(Probe { label: label.into(), target: target.into(), kind, neurons: None });
    }
    Simulator::new(&net, SimOptions { lif_stepping: stepping }).unwrap()
}

fn drive(sim: &mut Simulator, from: u64, steps: u64) {
    let host = sim.input_id("host").unwrap();
    for t in from..from + steps {
        if t % 3 == 0 {
            sim.push_spikes(host, &[(t % 2) as usize]).unwrap();
        }
        sim.step();
    }
}

fn fingerprint(sim: &Simulator) -> String {
    let mut out = String::new();
    for label in ["sa", "vb", "ub", "late"] {
        if let Some(p) = sim.probe_by_label(label) {
            out.push_str(&format!("{label}: {:?} {:?}\n", p.samples, p.spikes));
        }
    }
    for label in ["a", "b", "late"] {
        if let Some(p) = sim.population_id(label) {
            out.push_str(&format!("{label}: {:?} {:?}\n", sim.voltages(p), sim.synaptic_input(p)));
        }
    }
    out
}

#[test]
fn a_saved_simulator_continues_bit_for_bit() {
    for stepping in [LifStepping::Exact, LifStepping::ChipLike] {
        let mut sim = busy(stepping);
        drive(&mut sim, 0, 23);
        // Grow and edit mid-run, so the saved network is not the one the simulator started from.
        sim.add_population(Population { label: "late".into(), n_neurons: 2, neuron: lif(1.1) }).unwrap();
        sim.add_input(Input { label: "d".into(), n_outputs: 1, kind: InputKind::Host }).unwrap();
        let c = sim
            .add_connection(Connection {
                label: Some("d_late".into()),
                pre: "a".into(),
                post: "late".into(),
                weights: Weights::All(0.25),
                tau_s: Some(0.002),
                delay: 2,
                learning_rule: None,
                reinforcement: None,
                weight_exp: None,
            })
            .unwrap();
        sim.set_weight(c, 1, 0, -0.5).unwrap();
        let late = sim.population_id("late").unwrap();
        sim.set_gain(late, 1, 1.7).unwrap();
        sim.set_bias(late, 0, 1.4).unwrap();
        sim.add_probe(Probe {
            label: "late".into(),
            target: "late".into(),
            kind: ProbeKind::Voltage,
            neurons: Some(vec![1]),
        })
        .unwrap();
        drive(&mut sim, 23, 9);
        let host = sim.input_id("host").unwrap();
        sim.push_spikes(host, &[0, 1]).unwrap();

        let bytes = serde_json::to_vec(&sim).unwrap();
        let mut back: Simulator = serde_json::from_slice(&bytes).unwrap();
        assert_eq!(serde_json::to_vec(&back).unwrap(), bytes, "{stepping:?}: the bytes do not read back");
        assert_eq!(back.time_step(), sim.time_step());
        assert_eq!(back.warnings(), sim.warnings());
        drive(&mut sim, 32, 60);
        drive(&mut back, 32, 60);
        let (a, b) = (fingerprint(&sim), fingerprint(&back));
        assert_eq!(a, b, "{stepping:?}: the restored simulator diverges");
        assert!(sim.probe_by_label("sa").unwrap().spikes.len() > 3, "{stepping:?}: too quiet to tell");
        assert_eq!(serde_json::to_vec(&back).unwrap(), serde_json::to_vec(&sim).unwrap());
    }
}

/// A named edit of a saved state.
type Edit = (&'static str, fn(&mut serde_json::Value));

#[test]
fn a_state_that_does_not_fit_its_network_is_refused() {
    let mut sim = busy(LifStepping::Exact);
    drive(&mut sim, 0, 12);
    let text = serde_json::to_string(&sim).unwrap();
    let value: serde_json::Value = serde_json::from_str(&text).unwrap();
    let edits: Vec<Edit> = vec![
        ("short u", |v| {
            v["populations"][0]["u"].as_array_mut().unwrap().pop();
        }),
        ("ring head", |v| v["populations"][1]["head"] = 99.into()),
        ("ring slots", |v| {
            v["populations"][1]["pending"].as_array_mut().unwrap().pop();
        }),
        ("pushed source", |v| v["host_pushed"][0] = serde_json::json!([5])),
        ("pushed to a regular input", |v| v["host_pushed"][1] = serde_json::json!([0])),
        ("missing population", |v| {
            v["populations"].as_array_mut().unwrap().pop();
        }),
        ("probe samples", |v| {
            v["probes"][1]["samples"].as_array_mut().unwrap().pop();
        }),
        ("spike of an unrecorded neuron", |v| {
            v["probes"][0]["spikes"] = serde_json::json!([{"step": 1, "probed_index": 7, "time": 0.0}])
        }),
        ("bad network", |v| v["network"]["dt"] = (-1.0).into()),
        ("unknown field", |v| v["extra"] = 1.into()),
        ("a trillion neurons", |v| v["network"]["populations"][0]["n_neurons"] = 1_000_000_000_000u64.into()),
        ("a trillion sources", |v| v["network"]["inputs"][1]["n_outputs"] = 1_000_000_000_000u64.into()),
    ];
    for (what, edit) in edits {
        let mut v = value.clone();
        edit(&mut v);
        let result = serde_json::from_value::<Simulator>(v);
        assert!(result.is_err(), "{what}: accepted");
    }
    assert!(serde_json::from_value::<Simulator>(value).is_ok());
}
