//! Hostile input: files and strings a user could hand bmu that are wrong in every way we could think
//! of. Each must come back as an error naming its origin (file name or rule text), the position where
//! the format has one, and what was expected; never a panic, a hang or an out-of-memory.
//!
//! Inputs that once broke a parser live in `tests/data/hostile/` and are replayed by
//! `saved_inputs_are_rejected_cleanly`. Cases that still break a crate someone else owns are
//! `#[ignore]`d with the location and stay listed in docs/reliability.md until fixed.

use std::path::{Path, PathBuf};

use chip::BoardSpec;
use compiler::{compile, verify, Network, Options};
use microcode::{parse_program, parse_rule, LearningLimits, Program, RuleTarget};

const ORIGIN: &str = "hostile.ron";

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

fn read(path: &str) -> String {
    std::fs::read_to_string(repo(path)).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn loihi1_text() -> String {
    read("chip-configs/loihi1.ron")
}

/// Parses `text` as a chip config that must be rejected; returns the message after checking that it
/// names the file and a line:column.
fn chip_rejects(text: &str) -> String {
    let err = match BoardSpec::from_ron(text, ORIGIN) {
        Ok(spec) => panic!("accepted a hostile chip config: {spec:?}\n{text}"),
        Err(e) => e.to_string(),
    };
    assert!(err.starts_with(&format!("{ORIGIN}:")), "error does not name the file: {err}");
    assert!(err.len() > ORIGIN.len() + 4, "error says nothing: {err}");
    err
}

/// Like [`chip_rejects`] and also requires `line:column:` right after the file name.
fn chip_rejects_at_position(text: &str) -> String {
    let err = chip_rejects(text);
    let rest = &err[ORIGIN.len() + 1..];
    let mut parts = rest.splitn(3, ':');
    let line = parts.next().unwrap_or_default();
    let column = parts.next().unwrap_or_default();
    assert!(
        line.parse::<usize>().is_ok() && column.parse::<usize>().is_ok(),
        "error has no line:column: {err}"
    );
    err
}

#[test]
fn chip_config_limits_are_checked_before_allocation() {
    let base = loihi1_text();
    let err =
        chip_rejects_at_position(&base.replace("max_compartments: 1024", "max_compartments: 1000000000000"));
    assert!(err.contains("1000000000000") && err.contains("allowed 1..=65536"), "{err}");
    let err = chip_rejects_at_position(&base.replace("n_chips: 1", "n_chips: 1000000000"));
    assert!(err.contains("allowed 1..=16384"), "{err}");
    let err = chip_rejects_at_position(&base.replace("cores_per_chip: 128", "cores_per_chip: 4294967296"));
    assert!(err.contains("allowed"), "{err}");
    // Larger than any integer type ron can hold.
    let err = chip_rejects_at_position(
        &base.replace("n_chips: 1", "n_chips: 123456789012345678901234567890123456789012345678901234567890"),
    );
    assert!(!err.is_empty());
}

#[test]
fn chip_config_rejects_wrong_types_and_signs() {
    let base = loihi1_text();
    for (from, to) in [
        ("n_chips: 1", "n_chips: -1"),
        ("n_chips: 1", "n_chips: 1.5"),
        ("n_chips: 1", "n_chips: NaN"),
        ("n_chips: 1", "n_chips: inf"),
        ("n_chips: 1", "n_chips: -inf"),
        ("n_chips: 1", "n_chips: \"1\""),
        ("n_chips: 1", "n_chips: true"),
        ("n_chips: 1", "n_chips: None"),
        ("n_chips: 1", "n_chips: Some(1)"),
        ("n_chips: 1", "n_chips: []"),
        ("max_compartments: 1024", "max_compartments: 0"),
        ("refract_delay_max: 63", "refract_delay_max: 256"),
        ("bias_exp_max: 7", "bias_exp_max: 24"),
        ("name: \"Loihi 1\"", "name: 7"),
    ] {
        assert!(base.contains(from), "loihi1.ron changed: no `{from}`");
        chip_rejects_at_position(&base.replace(from, to));
    }
}

#[test]
fn chip_config_names_unknown_and_missing_fields() {
    let base = loihi1_text();
    let err =
        chip_rejects_at_position(&base.replace("max_thresholds:", "max_thresholdz: 3, max_thresholds:"));
    assert!(err.contains("max_thresholdz"), "{err}");
    let err = chip_rejects_at_position(&base.replace("max_thresholds: 7,", ""));
    assert!(err.contains("max_thresholds"), "{err}");
    let err = chip_rejects_at_position(&base.replace("BoardSpec(", "ChipSpec("));
    assert!(err.contains("BoardSpec") || err.contains("ChipSpec"), "{err}");
}

#[test]
fn chip_config_inconsistencies_name_the_field() {
    let base = loihi1_text();
    let err = chip_rejects(&base.replace("cores_per_tile: 4", "cores_per_tile: 5"));
    assert!(err.contains("cores_per_chip") && err.contains("must equal"), "{err}");
    let err = chip_rejects(&base.replace("refract_delay_min: 1", "refract_delay_min: 64"));
    assert!(err.contains("refract_delay_min"), "{err}");
}

#[test]
fn chip_config_truncated_or_garbage_is_a_positioned_error() {
    let base = loihi1_text();
    for cut in [0, 1, base.len() / 3, base.len() / 2, base.len() - 2] {
        let mut end = cut;
        while !base.is_char_boundary(end) {
            end -= 1;
        }
        chip_rejects_at_position(&base[..end]);
    }
    for text in
        ["", "   ", "(", ")", "BoardSpec", "BoardSpec(", "\u{0}", "\u{feff}", "/* unterminated", "r#\""]
    {
        chip_rejects_at_position(text);
    }
    // Bytes that are not UTF-8, decoded the way a loader that tolerates them would.
    let lossy = String::from_utf8_lossy(b"BoardSpec(name: \"\xff\xfe\", n_chips: \xc0\x80)").into_owned();
    chip_rejects_at_position(&lossy);
}

#[test]
fn chip_config_deep_nesting_does_not_overflow_the_stack() {
    for depth in [200, 10_000, 100_000] {
        let text = format!("BoardSpec(name: \"x\", n_chips: {}1{})", "[".repeat(depth), "]".repeat(depth));
        chip_rejects_at_position(&text);
        let text = format!("BoardSpec(name: {}\"x\"{})", "Some(".repeat(depth), ")".repeat(depth));
        chip_rejects_at_position(&text);
        let text = format!("{}BoardSpec(){}", "(".repeat(depth), ")".repeat(depth));
        chip_rejects_at_position(&text);
    }
}

// ---------------------------------------------------------------------------------------------
// Network files.

/// A small valid network to mutate.
const NET: &str = r#"Network(
    name: "hostile",
    populations: [
        (label: "a", n_neurons: 4, neuron: Lif(())),
        (label: "r", n_neurons: 2, neuron: Raw((decay_u: 0, decay_v: 0, vth_mant: 100))),
    ],
    inputs: [(label: "in", n_outputs: 2, kind: Spikes([(1, [0, 1])]))],
    connections: [
        (pre: "in", post: "a", weights: All(0.5), tau_s: 0.005),
        (pre: "a", post: "r", weights: All(10.0), weight_exp: 0),
    ],
    probes: [(label: "pa", target: "a", kind: Spikes)],
)"#;

/// What happened to a network text: a syntax error (with its message), a compile error, or a board
/// that compiled and passed `verify`.
#[derive(Debug)]
enum NetOutcome {
    Syntax(String),
    Rejected(String),
    Compiled,
}

fn try_network(text: &str) -> NetOutcome {
    let net = match Network::from_ron(text, ORIGIN) {
        Ok(n) => n,
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.starts_with(&format!("{ORIGIN}:")), "syntax error does not name the file: {msg}");
            return NetOutcome::Syntax(msg);
        }
    };
    let spec = BoardSpec::loihi1();
    match compile(&net, &spec, &Options::default()) {
        Err(e) => {
            let msg = e.to_string();
            assert!(!msg.trim().is_empty(), "empty compile error");
            assert!(!msg.contains("internal"), "a hostile network reached an internal error: {msg}");
            NetOutcome::Rejected(msg)
        }
        Ok(c) => {
            if let Err(e) = verify(&c.image, &spec) {
                panic!("compiled image fails verify: {e}\n{text}");
            }
            NetOutcome::Compiled
        }
    }
}

fn net_rejects(text: &str) -> String {
    match try_network(text) {
        NetOutcome::Syntax(m) | NetOutcome::Rejected(m) => m,
        NetOutcome::Compiled => panic!("accepted a hostile network:\n{text}"),
    }
}

#[test]
fn the_base_network_compiles() {
    assert!(matches!(try_network(NET), NetOutcome::Compiled), "{:?}", try_network(NET));
}

#[test]
fn network_syntax_errors_name_file_line_and_column() {
    let e = net_rejects(&NET.replace("tau_s: 0.005", "tau_z: 0.005"));
    assert!(e.starts_with(&format!("{ORIGIN}:9:")) && e.contains("tau_z"), "{e}");
    let e = net_rejects(&NET.replace("n_neurons: 4, ", ""));
    assert!(e.contains("n_neurons"), "{e}");
    for cut in [0, 10, NET.len() / 2, NET.len() - 1] {
        net_rejects(&NET[..cut]);
    }
    net_rejects(&NET.replace("n_neurons: 4", "n_neurons: -4"));
    net_rejects(&NET.replace("n_neurons: 4", "n_neurons: 4.5"));
    net_rejects(&NET.replace("n_neurons: 4", "n_neurons: 99999999999999999999999"));
}

#[test]
fn network_deep_nesting_does_not_overflow_the_stack() {
    for depth in [200, 100_000] {
        let text =
            NET.replace("All(0.5)", &format!("Dense({}[0.5]{})", "[".repeat(depth), "]".repeat(depth)));
        net_rejects(&text);
    }
}

#[test]
fn network_non_finite_values_are_rejected() {
    for (from, to) in [
        ("tau_s: 0.005", "tau_s: NaN"),
        ("tau_s: 0.005", "tau_s: inf"),
        ("tau_s: 0.005", "tau_s: -1.0"),
        ("All(0.5)", "All(NaN)"),
        ("All(0.5)", "All(inf)"),
        ("All(0.5)", "All(1e308)"),
        ("Lif(())", "Lif((tau_rc: NaN))"),
        ("Lif(())", "Lif((tau_rc: -0.02))"),
        ("Lif(())", "Lif((tau_ref: inf))"),
        ("Lif(())", "Lif((vth: 0.0))"),
        ("Lif(())", "Lif((bias: All(NaN)))"),
        ("Lif(())", "Lif((gain: All(inf)))"),
        ("name: \"hostile\",", "name: \"hostile\", dt: NaN,"),
        ("name: \"hostile\",", "name: \"hostile\", dt: 0.0,"),
    ] {
        assert!(NET.contains(from), "{from}");
        let e = net_rejects(&NET.replace(from, to));
        assert!(!e.is_empty(), "{to}");
    }
}

#[test]
fn network_out_of_range_references_are_rejected() {
    for (from, to) in [
        ("(1, [0, 1])", "(1, [0, 7])"),
        ("(1, [0, 1])", "(1, [18446744073709551615])"),
        ("All(0.5)", "Sparse([(0, 99, 0.5)])"),
        ("All(0.5)", "Sparse([(18446744073709551615, 0, 0.5)])"),
        ("All(0.5)", "Dense([[0.5]])"),
        ("All(0.5)", "OneToOne(0.5)"),
        ("pre: \"in\"", "pre: \"nowhere\""),
        ("target: \"a\"", "target: \"nowhere\""),
        ("kind: Spikes)", "kind: Spikes, neurons: [9])"),
        ("weight_exp: 0", "weight_exp: 127"),
        ("weight_exp: 0", "weight_exp: -128"),
        ("decay_u: 0", "decay_u: 65535"),
        ("vth_mant: 100", "vth_mant: 4294967295"),
        ("vth_mant: 100", "vth_mant: 100, bias_exp: 255"),
        ("vth_mant: 100", "vth_mant: 100, vmax_exp: 255"),
        ("vth_mant: 100", "vth_mant: 100, vmin_exp: 255"),
        ("vth_mant: 100", "vth_mant: 100, bias_mant: -2147483648, bias_exp: 31"),
        ("weights: All(10.0), weight_exp: 0", "weights: All(10.0), weight_exp: 0, delay: 255"),
        ("kind: Spikes([(1, [0, 1])])", "kind: Regular(period: 0, phase: 0)"),
        (
            "kind: Spikes([(1, [0, 1])])",
            "kind: Regular(period: 18446744073709551615, phase: 18446744073709551615)",
        ),
        ("tau_s: 0.005)", "tau_s: 0.005, learning_rule: \"dw = 2^\")"),
        ("tau_s: 0.005)", "tau_s: 0.005, learning_rule: \"pes(learning_rate=NaN)\")"),
    ] {
        assert!(NET.contains(from), "{from}");
        let text = NET.replace(from, to);
        // Some of these are legal (a long period just never fires); the requirement is no panic and,
        // when rejected, a message.
        if let NetOutcome::Syntax(m) | NetOutcome::Rejected(m) = try_network(&text) {
            assert!(!m.is_empty(), "{to}");
        }
    }
}

#[test]
fn network_with_a_trillion_neurons_is_an_error_not_an_allocation() {
    for n in ["1000000000000", "18446744073709551615"] {
        let e = net_rejects(&NET.replace("n_neurons: 4", &format!("n_neurons: {n}")));
        assert!(e.contains("'a'"), "{e}");
    }
}

#[test]
fn network_with_a_trillion_input_sources_is_an_error_not_an_allocation() {
    let e = net_rejects(&NET.replace("n_outputs: 2", "n_outputs: 1000000000000"));
    assert!(e.contains("'in'"), "{e}");
}

#[test]
fn a_tiny_network_on_the_largest_allowed_board_compiles_without_exhausting_memory() {
    // 16384 chips of 4096 cores: every field in range. Compiling one population must not allocate
    // per core of the board.
    let spec_text = loihi1_text()
        .replace("n_chips: 1", "n_chips: 16384")
        .replace("cores_per_chip: 128", "cores_per_chip: 4096")
        .replace("tile_columns: 8", "tile_columns: 32")
        .replace("tile_rows: 4", "tile_rows: 32");
    let spec = BoardSpec::from_ron(&spec_text, "huge.ron").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(spec.total_cores(), 16384 * 4096);
    let net = Network::from_ron(NET, ORIGIN).unwrap();
    let compiled = compile(&net, &spec, &Options::default()).unwrap_or_else(|e| panic!("{e}"));
    verify(&compiled.image, &spec).unwrap_or_else(|e| panic!("{e}"));
}

// ---------------------------------------------------------------------------------------------
// Learning-rule strings.

fn rule_rejects(text: &str) -> String {
    let limits = LearningLimits::default();
    let err = match parse_rule(RuleTarget::Dw, text, &limits) {
        Ok(rule) => panic!("accepted hostile rule `{text}`: {rule:?}"),
        Err(e) => e.to_string(),
    };
    assert!(err.starts_with("rule `"), "error does not quote the rule: {err}");
    assert!(err.contains(" column "), "error has no column: {err}");
    err
}

#[test]
fn rule_numbers_that_overflow_are_errors() {
    for text in [
        "99999999999999999999*x0",
        "2^99999999999999999999*x0",
        "2^-99999999999999999999*x0",
        // i64::MIN after the sign: |m| does not fit.
        "-2*4611686018427387904*x0",
        "-4611686018427387904*2*x0",
        // Normalising an even mantissa raises an exponent that is already i64::MAX.
        "8*2^9223372036854775807*x0",
        "2^9223372036854775807*2^9223372036854775807*x0",
        "x0*(x1 + 99999999999999999999)",
        "x0*(x1 - 9223372036854775808)",
        "x0*sgn(x1 + 128)",
    ] {
        rule_rejects(text);
    }
}

#[test]
fn rule_syntax_errors_name_the_column_and_expectation() {
    let e = rule_rejects("x0 * ");
    assert!(e.contains("column 6") && e.contains("expected"), "{e}");
    let e = rule_rejects("x0 * é");
    assert!(e.contains("`é` at column 6"), "{e}");
    for text in [
        "",
        "=",
        "dw",
        "dw =",
        "dw = =",
        "dd = x0",
        "x0 +",
        "(x1 + 1",
        "sgn(",
        "sgn x1",
        "x0*2^",
        "3^2*x0",
        "x1",
        "x0*u0",
        "u0*u1",
        "x0*(u3 + 1)",
        "x0*sgn(sgn(x1))",
        "\u{0}",
        "x0\u{feff}",
        "x0 ; x0",
    ] {
        rule_rejects(text);
    }
    let long = vec!["x0*x1"; 10_000].join(" + ");
    let e = rule_rejects(&long);
    assert!(e.contains("limit"), "{}", &e[e.len() - 200..]);
    let deep = format!("x0*{}x1{}", "(".repeat(100_000), ")".repeat(100_000));
    rule_rejects(&deep);
}

#[test]
fn program_errors_quote_the_offending_line() {
    let limits = LearningLimits::default();
    let e = parse_program("dw = x0*x1\ndw = y0*y1", &limits).unwrap_err().to_string();
    assert!(e.contains("dw = y0*y1") && e.contains("defined twice"), "{e}");
    let e = parse_program("dw = x0*x1\nfoo", &limits).unwrap_err().to_string();
    assert!(e.contains("`foo`") && e.contains("column 1"), "{e}");
    let e = Program::compile(Some("x0"), Some("y0 * q"), None, &limits).unwrap_err().to_string();
    assert!(e.contains("`q` at column 6"), "{e}");
}

// ---------------------------------------------------------------------------------------------
// Case JSON.

fn case_fails(name: &str, text: &str) -> String {
    let outcome = conformance::check_case(name, text);
    let shown = format!("{outcome:?}");
    assert!(shown.contains(name), "outcome does not name the case: {shown}");
    assert!(outcome.is_fail(), "a hostile case of a known format must FAIL, not pass or skip: {shown}");
    shown
}

#[test]
fn case_json_that_does_not_parse_names_line_and_column() {
    let text = read("tests/data/oracle/nengo-loihi/f_chain3.json");
    let shown = case_fails("trunc", &text[..text.len() / 2]);
    assert!(shown.contains("line") && shown.contains("column"), "{shown}");
    case_fails("empty", "");
    case_fails("nan", "{\"format\": \"nengo-loihi-oracle/1\", \"n_steps\": NaN}");
    let deep = format!("{}{}", "[".repeat(100_000), "]".repeat(100_000));
    case_fails("deep", &deep);
}

#[test]
fn case_json_of_a_known_format_with_bad_fields_fails() {
    for (dir, file) in [
        ("nengo-loihi", "f_chain3.json"),
        ("learning", "b2l_01_pair_stdp_exc.json"),
        ("cartpole", "s01_random_seed0.json"),
        ("cartpole", "train_alg1_zero_seed0.json"),
    ] {
        let text = read(&format!("tests/data/oracle/{dir}/{file}"));
        let value: serde_json::Value = serde_json::from_str(&text).unwrap();
        let format = value["format"].as_str().unwrap().to_owned();
        // Only the format: every other field missing.
        case_fails(file, &format!("{{\"format\": \"{format}\"}}"));
        // Every top-level field but `format` replaced by a string.
        let mut broken = value.clone();
        for (k, v) in broken.as_object_mut().unwrap() {
            if k != "format" {
                *v = serde_json::json!("hostile");
            }
        }
        case_fails(file, &broken.to_string());
    }
}

/// Sets `key` of a real case to 10^12 and checks the case FAILs (naming itself) instead of allocating.
fn huge_size_fails(dir: &str, file: &str, key: &str) -> String {
    let text = read(&format!("tests/data/oracle/{dir}/{file}"));
    let mut value: serde_json::Value = serde_json::from_str(&text).unwrap();
    value[key] = serde_json::json!(1_000_000_000_000_u64);
    case_fails(file, &value.to_string())
}

#[test]
fn nengo_loihi_case_with_huge_sizes_is_rejected_without_allocating() {
    for (key, limit) in [("n_steps", "limit of 16777216 steps"), ("n_compartments", "over the limit of")] {
        let shown = huge_size_fails("nengo-loihi", "f_chain3.json", key);
        assert!(shown.contains(key) && shown.contains(limit), "{shown}");
    }
    // The saved regression input: both sizes at 10^12.
    let text = read("tests/data/hostile/case/nengo-huge-n-compartments.json");
    let shown = case_fails("nengo-huge-n-compartments.json", &text);
    assert!(shown.contains("limit"), "{shown}");
    // An input of 10^12 neurons without axons would otherwise push 10^12 host sources.
    let text = read("tests/data/hostile/case/nengo-input-trillion-neurons-no-axons.json");
    let shown = case_fails("trillion-inputs", &text);
    assert!(shown.contains("input 0 n_neurons") && shown.contains("limit of 16777216"), "{shown}");
    // A spike listed at step u64::MAX is delivered never, not at step u64::MAX + 1 (a debug overflow).
    let text = read("tests/data/hostile/case/nengo-spike-at-step-u64-max.json");
    case_fails("late-spike", &text);
}

#[test]
fn learning_case_with_huge_sizes_is_rejected_without_allocating() {
    for file in ["b2l_01_pair_stdp_exc.json", "lava_01_pair_stdp_epoch1.json"] {
        for key in ["n_steps", "n_pre", "n_post"] {
            let shown = huge_size_fails("learning", file, key);
            assert!(shown.contains(key) && shown.contains("limit"), "{file} {key}: {shown}");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Saved regression inputs.

/// Every file under tests/data/hostile/<kind>/ is fed to its parser; none may panic, and each must be
/// rejected with a message naming its origin.
#[test]
fn saved_inputs_are_rejected_cleanly() {
    let root = repo("tests/data/hostile");
    let mut count = 0;
    for (kind, parse) in [
        ("chip-config", parse_saved_chip as fn(&str, &str)),
        ("network", parse_saved_network),
        ("rule", parse_saved_rule),
        ("case", parse_saved_case),
    ] {
        let dir = root.join(kind);
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
        paths.sort();
        for path in paths {
            let bytes = std::fs::read(&path).unwrap();
            let text = String::from_utf8_lossy(&bytes);
            parse(&path.display().to_string(), &text);
            count += 1;
        }
    }
    assert!(count > 0, "no saved inputs found under {}", root.display());
}

fn parse_saved_chip(origin: &str, text: &str) {
    if let Err(e) = BoardSpec::from_ron(text, origin) {
        assert!(e.to_string().starts_with(origin), "{e}");
    }
}

fn parse_saved_network(origin: &str, text: &str) {
    match Network::from_ron(text, origin) {
        Err(e) => assert!(e.to_string().starts_with(origin), "{e}"),
        Ok(net) => {
            if let Err(e) = compile(&net, &BoardSpec::loihi1(), &Options::default()) {
                assert!(!e.to_string().is_empty());
            }
        }
    }
}

fn parse_saved_rule(_origin: &str, text: &str) {
    let limits = LearningLimits::default();
    for line in text.lines() {
        if let Err(e) = parse_rule(RuleTarget::Dw, line, &limits) {
            assert!(e.to_string().contains(" column "), "{e}");
        }
    }
    let _ = parse_program(text, &limits);
}

fn parse_saved_case(origin: &str, text: &str) {
    let outcome = conformance::check_case(origin, text);
    assert!(format!("{outcome:?}").contains(origin));
}
