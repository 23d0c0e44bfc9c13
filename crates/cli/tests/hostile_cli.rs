//! Hostile command lines: invalid option values and bad files give exit code 1 (bad input) or 2
//! (usage), one clear message on stderr, and never a panic (exit code 101) or a hang. The contract is
//! shared/guides/cli.md; the saved inputs are under tests/data/hostile/ of the workspace.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const BMU: &str = env!("CARGO_BIN_EXE_bmu");
/// Longest a rejected command may take before it counts as a hang.
const TIME_LIMIT: Duration = Duration::from_secs(60);

fn workspace(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(path)
}

/// A scratch folder of this test binary, unique per test name.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("bmu-hostile-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

struct Finished {
    code: Option<i32>,
    stderr: String,
    stdout: String,
}

fn bmu(args: &[&str]) -> Finished {
    let mut child = Command::new(BMU)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("bmu runs");
    let started = Instant::now();
    // Poll rather than wait, so a hang fails the test instead of the CI job. Output is read after
    // exit; the rejected commands here print little, well within the pipe buffer.
    loop {
        if child.try_wait().expect("wait").is_some() {
            break;
        }
        if started.elapsed() > TIME_LIMIT {
            let _ = child.kill();
            let _ = child.wait();
            panic!("bmu {args:?} still running after {TIME_LIMIT:?}: a hang on bad input");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().expect("output");
    Finished {
        code: out.status.code(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
    }
}

/// Runs `args`, requires exit code 1 or 2, no panic, and a message on stderr containing every
/// string of `mentions`. Returns stderr.
fn rejects(args: &[&str], mentions: &[&str]) -> String {
    let f = bmu(args);
    assert!(!f.stderr.contains("panicked"), "bmu {args:?} panicked:\n{}", f.stderr);
    assert!(
        matches!(f.code, Some(1) | Some(2)),
        "bmu {args:?}: exit code {:?}\nstderr: {}\nstdout: {}",
        f.code,
        f.stderr,
        f.stdout
    );
    assert!(!f.stderr.trim().is_empty(), "bmu {args:?}: no message on stderr");
    for m in mentions {
        assert!(f.stderr.contains(m), "bmu {args:?}: message does not mention `{m}`:\n{}", f.stderr);
    }
    f.stderr
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> String {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path.display().to_string()
}

#[test]
fn usage_errors_exit_2() {
    for args in [
        &[][..],
        &["no-such-command"],
        &["train"],
        &["train", "--agent", "nope", "--out", "x"],
        &["train", "--agent", "q-table", "--seeds", "5..2", "--out", "x"],
        &["train", "--agent", "q-table", "--seeds", "x", "--out", "x"],
        &["train", "--agent", "q-table", "--seeds", "99999999999999999999999", "--out", "x"],
        &["train", "--agent", "q-table", "--seeds", "0..2000000", "--out", "x"],
        &["train", "--agent", "q-table", "--episodes", "-1", "--out", "x"],
        &["train", "--agent", "q-table", "--episodes", "1e3", "--out", "x"],
        &["train", "--agent", "q-table", "--threads", "-2", "--out", "x"],
        &["train", "--agent", "q-table", "--explore", "0.1", "--out", "x"],
        &["train", "--agent", "q-table", "--explore", "NaN,0.9", "--out", "x"],
        &["train", "--agent", "q-table", "--explore", "2,0.9", "--out", "x"],
        &["run", "x.ron", "--steps", "18446744073709551616"],
        &["run", "x.ron"],
        &["compile"],
    ] {
        let f = bmu(args);
        assert_eq!(f.code, Some(2), "bmu {args:?}: {}", f.stderr);
        assert!(!f.stderr.contains("panicked"), "{}", f.stderr);
        assert!(!f.stderr.trim().is_empty());
    }
}

#[test]
fn invalid_option_values_exit_1_with_a_message() {
    let dir = scratch("values");
    let out = dir.join("out").display().to_string();
    rejects(
        &["train", "--agent", "q-table", "--threads", "0", "--episodes", "1", "--seeds", "1", "--out", &out],
        &["--threads"],
    );
    rejects(&["train", "--agent", "q-table", "--episodes", "0", "--out", &out], &["--episodes"]);
    rejects(&["train", "--agent", "q-table", "--max-steps", "0", "--out", &out], &["--max-steps"]);
    for value in ["NaN", "inf", "-1", "1e400"] {
        let f = bmu(&[
            "train",
            "--agent",
            "q-table",
            "--alpha",
            value,
            "--episodes",
            "1",
            "--seeds",
            "1",
            "--out",
            &out,
        ]);
        assert!(!f.stderr.contains("panicked"), "--alpha {value}: {}", f.stderr);
        assert!(matches!(f.code, Some(0) | Some(1) | Some(2)), "--alpha {value}: {:?} {}", f.code, f.stderr);
        let f = bmu(&[
            "train",
            "--agent",
            "synaptic-q",
            "--gamma",
            value,
            "--episodes",
            "1",
            "--seeds",
            "1",
            "--out",
            &out,
        ]);
        assert!(!f.stderr.contains("panicked"), "--gamma {value}: {}", f.stderr);
        assert!(matches!(f.code, Some(0) | Some(1) | Some(2)), "--gamma {value}: {:?} {}", f.code, f.stderr);
    }
    rejects(
        &["train", "--agent", "synaptic-q", "--discount-in-tau", "--episodes", "1", "--out", &out],
        &["--discount-in-tau", "synaptic-q"],
    );
    // The option reaches the agent, and run.ron records it.
    let f = bmu(&[
        "train",
        "--agent",
        "bmu-chip-single",
        "--discount-in-tau",
        "--episodes",
        "2",
        "--seeds",
        "1",
        "--quiet",
        "--out",
        &out,
    ]);
    assert_eq!(f.code, Some(0), "{}", f.stderr);
    let run_ron = std::fs::read_to_string(dir.join("out/run.ron")).unwrap();
    assert!(run_ron.contains("discount_in_time_constant: true"), "{run_ron}");
    let demo = workspace("examples/networks/demo.ron").display().to_string();
    rejects(&["compile", &demo, "--allocator", "nope"], &["--allocator"]);
    rejects(&["run", &demo, "--steps", "3", "--probe", "nope", "--out", &out], &["nope"]);
}

#[test]
fn huge_episode_counts_do_not_overflow_the_progress_total() {
    // `seeds * episodes` for the progress bar must not overflow (a debug build panics on it).
    let dir = scratch("overflow");
    let out = dir.join("out").display().to_string();
    let mut child = Command::new(BMU)
        .args([
            "train",
            "--agent",
            "q-table",
            "--seeds",
            "1000000",
            "--episodes",
            "18446744073709551615",
            "--quiet",
            "--out",
            &out,
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The run itself is legitimately endless; only its first seconds are checked.
    std::thread::sleep(Duration::from_secs(5));
    let status = child.try_wait().unwrap();
    if status.is_none() {
        let _ = child.kill();
    }
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    if let Some(code) = status.and_then(|s| s.code()) {
        assert!(code == 1 || code == 2, "exit {code}: {stderr}");
    }
}

#[test]
fn bad_files_name_the_file_and_position() {
    let dir = scratch("files");
    let missing = dir.join("missing.ron").display().to_string();
    rejects(&["compile", &missing], &["missing.ron"]);
    rejects(&["compile", &dir.display().to_string()], &[]);

    let not_utf8 = write(&dir, "latin1.ron", b"Network(name: \"caf\xe9\")");
    rejects(&["compile", &not_utf8], &["latin1.ron"]);
    let syntax = write(&dir, "syntax.ron", b"Network(\n  name: \"x\",\n  populations: [(label: \"a\", n_neurons: 2, neuron: Lif((tau_rcc: 1.0)))],\n)");
    rejects(&["compile", &syntax], &["syntax.ron:3:", "tau_rcc"]);
    let empty = write(&dir, "empty.ron", b"");
    rejects(&["compile", &empty], &["empty.ron:"]);

    let demo = workspace("examples/networks/demo.ron").display().to_string();
    let loihi = std::fs::read_to_string(workspace("chip-configs/loihi1.ron")).unwrap();
    let huge = write(
        &dir,
        "huge.ron",
        loihi.replace("max_compartments: 1024", "max_compartments: 1000000000000").as_bytes(),
    );
    rejects(&["compile", &demo, "--chip", &huge], &["huge.ron:", "allowed 1..=65536"]);
    let chips = write(&dir, "chips.ron", loihi.replace("n_chips: 1", "n_chips: 1000000000").as_bytes());
    rejects(&["run", &demo, "--steps", "1", "--chip", &chips], &["chips.ron:", "allowed 1..=16384"]);
    let bad_chip = write(&dir, "bad-chip.ron", b"\xff\xfe garbage");
    rejects(&["compile", &demo, "--chip", &bad_chip], &["bad-chip.ron"]);

    let trillion = write(
        &dir,
        "trillion.ron",
        b"Network(name: \"t\", populations: [(label: \"a\", n_neurons: 1000000000000, neuron: Lif(()))])",
    );
    // A population larger than the whole board is a resource error (exit 3), found before allocation.
    let f = bmu(&["compile", &trillion]);
    assert!(!f.stderr.contains("panicked"), "{}", f.stderr);
    assert_eq!(f.code, Some(3), "{}", f.stderr);
    assert!(f.stderr.contains("'a'") && f.stderr.contains("trillion.ron"), "{}", f.stderr);
}

#[test]
fn conformance_on_bad_paths_and_cases_exits_1() {
    let dir = scratch("conformance");
    rejects(&["conformance", &dir.join("nowhere").display().to_string()], &["nowhere"]);
    write(&dir, "truncated.json", b"{\"format\": \"nengo-loihi-oracle/1\", \"n_steps\": ");
    write(&dir, "not-utf8.json", b"{\"format\": \"learning-oracle/1\", \"x\": \"\xff\"}");
    write(&dir, "fields.json", b"{\"format\": \"cartpole-oracle/1\"}");
    let f = bmu(&["conformance", &dir.display().to_string()]);
    assert!(!f.stderr.contains("panicked"), "{}", f.stderr);
    assert_eq!(f.code, Some(1), "{}\n{}", f.stdout, f.stderr);
    // Whether an unreadable file is a FAIL line or an error, it must be named.
    let all = format!("{}{}", f.stdout, f.stderr);
    assert!(all.contains("not-utf8") || all.contains("truncated"), "{all}");
}

#[test]
fn saved_hostile_inputs_do_not_panic_the_cli() {
    let root = workspace("tests/data/hostile");
    for (kind, args) in [("network", &["compile"][..]), ("chip-config", &["compile", "--chip"][..])] {
        let Ok(entries) = std::fs::read_dir(root.join(kind)) else { continue };
        for entry in entries.flatten() {
            let path = entry.path().display().to_string();
            let mut argv: Vec<&str> = args.to_vec();
            argv.push(&path);
            let demo = workspace("examples/networks/demo.ron").display().to_string();
            if kind == "chip-config" {
                argv.push(&demo);
            }
            let f = bmu(&argv);
            assert!(!f.stderr.contains("panicked"), "bmu {argv:?}: {}", f.stderr);
            assert!(matches!(f.code, Some(0) | Some(1) | Some(3)), "bmu {argv:?}: {:?} {}", f.code, f.stderr);
        }
    }
}
