//! Network fields outside what the chip can encode are errors naming the object and the allowed
//! range, found before anything is allocated (never an image that `verify` refuses).

use chip::{BoardSpec, Resource};
use compiler::{compile, verify, CompileError, Network, Options};

const NET: &str = r#"Network(
    name: "limits",
    populations: [
        (label: "a", n_neurons: 4, neuron: Lif(())),
        (label: "r", n_neurons: 2, neuron: Raw((decay_u: 0, decay_v: 0, vth_mant: 100))),
    ],
    inputs: [(label: "in", n_outputs: 2, kind: Spikes([(1, [0, 1])]))],
    connections: [
        (pre: "in", post: "a", weights: All(0.5), tau_s: 0.005),
        (pre: "a", post: "r", weights: All(10.0), weight_exp: 0),
    ],
)"#;

fn compile_text(text: &str) -> Result<(), CompileError> {
    let net = Network::from_ron(text, "limits.ron").unwrap_or_else(|e| panic!("{e}"));
    let spec = BoardSpec::loihi1();
    let c = compile(&net, &spec, &Options::default())?;
    verify(&c.image, &spec).unwrap_or_else(|e| panic!("compiled an image verify refuses: {e}"));
    Ok(())
}

fn rejects(from: &str, to: &str) -> String {
    assert!(NET.contains(from), "{from}");
    match compile_text(&NET.replace(from, to)) {
        Ok(()) => panic!("accepted {to}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn the_base_network_compiles() {
    compile_text(NET).unwrap();
}

/// The network with raw population `r` given `fields`.
fn with_raw(fields: &str) -> String {
    NET.replace("decay_u: 0, decay_v: 0, vth_mant: 100", fields)
}

#[test]
fn raw_fields_outside_the_registers_or_the_chip_config_name_the_population_and_range() {
    for (fields, expected) in [
        ("decay_u: 65535, decay_v: 0, vth_mant: 100", "decay_u = 65535 is out of range: allowed 0..=4095"),
        ("decay_u: 0, decay_v: 4096, vth_mant: 100", "decay_v = 4096 is out of range: allowed 0..=4095"),
        (
            "decay_u: 0, decay_v: 0, vth_mant: 100, vmin_exp: 32",
            "vmin_exp = 32 is out of range: allowed 0..=31",
        ),
        ("decay_u: 0, decay_v: 0, vth_mant: 100, vmax_exp: 8", "vmax_exp = 8 is out of range: allowed 0..=7"),
        ("decay_u: 0, decay_v: 0, vth_mant: 131072", "vth_mant = 131072 is out of range: allowed 0..=131071"),
        (
            "decay_u: 0, decay_v: 0, vth_mant: 100, bias_mant: -4096",
            "bias_mant = -4096 is out of range: allowed -4095..=4095",
        ),
        ("decay_u: 0, decay_v: 0, vth_mant: 100, bias_exp: 8", "bias_exp = 8 is out of range: allowed 0..=7"),
        (
            "decay_u: 0, decay_v: 0, vth_mant: 100, refract_delay: 0",
            "refract_delay = 0 is out of range: allowed 1..=63 steps",
        ),
    ] {
        let e = compile_text(&with_raw(fields)).unwrap_err().to_string();
        assert!(e.starts_with("population 'r': "), "{e}");
        assert!(e.contains(expected), "{e}");
    }
}

#[test]
fn the_largest_raw_values_in_range_compile() {
    compile_text(&with_raw(
        "decay_u: 4095, decay_v: 4095, vth_mant: 131071, bias_mant: -4095, bias_exp: 7, refract_delay: 63, vmin_exp: 31, vmax_exp: 7",
    ))
    .unwrap();
}

#[test]
fn a_synaptic_delay_longer_than_the_chip_allows_names_the_connection() {
    let e = rejects("weight_exp: 0)", "weight_exp: 0, delay: 63)");
    assert!(e.contains("connection 'a->r'") && e.contains("delay = 63 steps") && e.contains("0..=62"), "{e}");
    compile_text(&NET.replace("weight_exp: 0)", "weight_exp: 0, delay: 62)")).unwrap();
}

#[test]
fn populations_and_inputs_larger_than_the_board_are_resource_errors_before_any_allocation() {
    for n in ["1000000000000", "18446744073709551615"] {
        let net = Network::from_ron(&NET.replace("n_neurons: 4", &format!("n_neurons: {n}")), "x").unwrap();
        match compile(&net, &BoardSpec::loihi1(), &Options::default()).unwrap_err() {
            CompileError::ResourceExhausted { object, resource, .. } => {
                assert_eq!(object, "population 'a'");
                assert_eq!(resource, Resource::Compartments);
            }
            other => panic!("{other}"),
        }
    }
    let net = Network::from_ron(&NET.replace("n_outputs: 2", "n_outputs: 1000000000000"), "x").unwrap();
    let e = compile(&net, &BoardSpec::loihi1(), &Options::default()).unwrap_err().to_string();
    assert!(e.starts_with("input 'in'"), "{e}");
}
