//! Forged training checkpoints: a real `bmu train --checkpoint-every` checkpoint of every agent kind,
//! its JSON payload edited structurally (numbers replaced by edge values or nudged by one, array
//! elements removed, duplicated, swapped or cut off, object fields swapped or removed, a value
//! replaced by another part of the same payload), framed again with a valid checksum by
//! `chip::encode_frame` (what the checkpointer writes with), and handed to `bmu train --resume`,
//! which reads it with the same function as any resume and, when it is accepted, trains the
//! run's last two episodes after it.
//!
//! Whatever the edit, bmu must exit 0 (accepted and trained), 1 (refused naming the file, or an
//! agent error recorded in the results) or 3 (a chip ran out): never a panic (101), an abort
//! (out of memory under the address-space limit below), or a run past the time limit.
//!
//! Fixed ChaCha seed and case counts (`BMU_FUZZ_CASES` raises them, `BMU_FUZZ_SEED` changes the
//! seed); prints `FUZZ target=checkpoint-<agent> cases=<n> seconds=<t>`. A failing case writes its
//! payload to the temporary folder and names it in the panic; minimised ones are kept under
//! `tests/data/hostile/checkpoint/` and replayed by `saved_forged_checkpoints_are_refused_or_train`.

#[path = "support/bmu_binary.rs"]
mod bmu_binary;
#[path = "support/prop_runner.rs"]
mod prop_runner;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use proptest::prelude::*;
use proptest::test_runner::TestCaseError;

use bmu_binary::bmu_binary;

const SUITE: prop_runner::Suite = prop_runner::Suite { key_fill: 29, tag: "FUZZ" };
const CHECKPOINT_KIND: [u8; 4] = *b"TRNS";
/// A resume of these tiny runs takes well under a second; anything near this is a hang.
const RESUME_TIME_LIMIT: Duration = Duration::from_secs(60);
/// The address space a resume may take (KiB, `ulimit -v`): a hostile size that is allocated
/// before it is checked aborts instead of swapping the shared machine to a halt.
const ADDRESS_SPACE_LIMIT_KIB: u64 = 4 << 20;
/// Episodes before the checkpoint, and the run's total: an accepted forgery trains two more.
const EPISODES_BEFORE: usize = 3;
const EPISODES_TOTAL: usize = EPISODES_BEFORE + 2;

// ---- A JSON tree that keeps numbers as written (the PRNG states are 128-bit integers) ----------

#[derive(Debug, Clone, PartialEq)]
enum Json {
    Null,
    Bool(bool),
    Number(String),
    /// The text between the quotes, escapes kept as written.
    String(String),
    Array(Vec<Json>),
    Object(Vec<(String, Json)>),
}

struct JsonReader<'a> {
    text: &'a [u8],
    at: usize,
}

impl JsonReader<'_> {
    fn parse(text: &str) -> Json {
        let mut reader = JsonReader { text: text.as_bytes(), at: 0 };
        let value = reader.value();
        assert_eq!(reader.at, reader.text.len(), "trailing bytes in a checkpoint payload");
        value
    }
    fn skip_space(&mut self) {
        while self.at < self.text.len() && self.text[self.at].is_ascii_whitespace() {
            self.at += 1;
        }
    }
    fn string(&mut self) -> String {
        assert_eq!(self.text[self.at], b'"');
        let start = self.at + 1;
        let mut i = start;
        while self.text[i] != b'"' {
            i += if self.text[i] == b'\\' { 2 } else { 1 };
        }
        self.at = i + 1;
        String::from_utf8(self.text[start..i].to_vec()).unwrap()
    }
    fn value(&mut self) -> Json {
        self.skip_space();
        let value = match self.text[self.at] {
            b'n' => self.word("null", Json::Null),
            b't' => self.word("true", Json::Bool(true)),
            b'f' => self.word("false", Json::Bool(false)),
            b'"' => Json::String(self.string()),
            b'[' => {
                self.at += 1;
                let mut items = Vec::new();
                loop {
                    self.skip_space();
                    if self.text[self.at] == b']' {
                        self.at += 1;
                        break;
                    }
                    items.push(self.value());
                    self.skip_space();
                    if self.text[self.at] == b',' {
                        self.at += 1;
                    }
                }
                Json::Array(items)
            }
            b'{' => {
                self.at += 1;
                let mut fields = Vec::new();
                loop {
                    self.skip_space();
                    if self.text[self.at] == b'}' {
                        self.at += 1;
                        break;
                    }
                    let key = self.string();
                    self.skip_space();
                    assert_eq!(self.text[self.at], b':');
                    self.at += 1;
                    fields.push((key, self.value()));
                    self.skip_space();
                    if self.text[self.at] == b',' {
                        self.at += 1;
                    }
                }
                Json::Object(fields)
            }
            _ => {
                let start = self.at;
                while self.at < self.text.len() && b"+-.eE0123456789".contains(&self.text[self.at]) {
                    self.at += 1;
                }
                Json::Number(String::from_utf8(self.text[start..self.at].to_vec()).unwrap())
            }
        };
        self.skip_space();
        value
    }
    fn word(&mut self, word: &str, value: Json) -> Json {
        assert!(self.text[self.at..].starts_with(word.as_bytes()));
        self.at += word.len();
        value
    }
}

impl Json {
    fn write(&self, out: &mut String) {
        match self {
            Json::Null => out.push_str("null"),
            Json::Bool(b) => out.push_str(if *b { "true" } else { "false" }),
            Json::Number(n) => out.push_str(n),
            Json::String(s) => {
                out.push('"');
                out.push_str(s);
                out.push('"');
            }
            Json::Array(items) => {
                out.push('[');
                for (i, item) in items.iter().enumerate() {
                    if i > 0 {
                        out.push(',');
                    }
                    item.write(out);
                }
                out.push(']');
            }
            Json::Object(fields) => {
                out.push('{');
                for (i, (key, value)) in fields.iter().enumerate() {
                    if i > 0 {
                        out.push(',');
                    }
                    out.push('"');
                    out.push_str(key);
                    out.push_str("\":");
                    value.write(out);
                }
                out.push('}');
            }
        }
    }
    fn text(&self) -> String {
        let mut out = String::new();
        self.write(&mut out);
        out
    }
    fn children(&self) -> usize {
        match self {
            Json::Array(items) => items.len(),
            Json::Object(fields) => fields.len(),
            _ => 0,
        }
    }
    fn child_mut(&mut self, i: usize) -> &mut Json {
        match self {
            Json::Array(items) => &mut items[i],
            Json::Object(fields) => &mut fields[i].1,
            _ => unreachable!("only arrays and objects have children"),
        }
    }
    /// The node at a JSON pointer (`/a/0/b`; `#k` is an object's k-th field, whatever its key).
    fn pointer_mut(&mut self, pointer: &str) -> Option<&mut Json> {
        let mut node = self;
        for segment in pointer.split('/').skip(1) {
            node = match node {
                Json::Array(items) => items.get_mut(segment.parse::<usize>().ok()?)?,
                Json::Object(fields) => match segment.strip_prefix('#') {
                    Some(k) => &mut fields.get_mut(k.parse::<usize>().ok()?)?.1,
                    None => &mut fields.iter_mut().find(|(key, _)| key == segment)?.1,
                },
                _ => return None,
            };
        }
        Some(node)
    }
    /// Nodes in this subtree, itself included.
    fn size(&self) -> usize {
        1 + match self {
            Json::Array(items) => items.iter().map(Json::size).sum(),
            Json::Object(fields) => fields.iter().map(|(_, v)| v.size()).sum(),
            _ => 0,
        }
    }
    /// The `n`th node in pre-order (`n < size()`).
    fn nth_mut(&mut self, mut n: usize) -> &mut Json {
        if n == 0 {
            return self;
        }
        n -= 1;
        for i in 0..self.children() {
            let size = self.child_mut(i).size();
            if n < size {
                return self.child_mut(i).nth_mut(n);
            }
            n -= size;
        }
        unreachable!("n is below size()")
    }
}

// ---- Edits --------------------------------------------------------------------------------------

/// What numbers are replaced by: signs, bit-width edges, sizes nobody should allocate, floats.
const EDGE_NUMBERS: &[&str] = &[
    "0",
    "1",
    "-1",
    "2",
    "127",
    "128",
    "255",
    "65535",
    "65536",
    "2147483647",
    "4294967295",
    "4294967296",
    "1000000000000",
    "9007199254740993",
    "9223372036854775807",
    "-9223372036854775808",
    "18446744073709551615",
    "340282366920938463463374607431768211455",
    "0.5",
    "-0.0",
    "1e300",
    "-1e300",
    "1e-300",
];

/// One edit: which node (`pick`, and `walk` for a descent that gives every level the same weight,
/// else a node uniformly over the whole tree), which change (`op`) and its arguments.
#[derive(Debug, Clone, Copy)]
struct Edit {
    walk: bool,
    pick: u64,
    op: u8,
    a: u64,
    b: u64,
}

fn edits() -> impl Strategy<Value = Vec<Edit>> {
    prop::collection::vec(
        (any::<bool>(), any::<u64>(), any::<u8>(), any::<u64>(), any::<u64>())
            .prop_map(|(walk, pick, op, a, b)| Edit { walk, pick, op, a, b }),
        1..=3,
    )
}

/// Nudges an integer by one either way, or doubles it: indices just past their table.
fn nudged(number: &str, how: u64) -> Option<String> {
    let n: i128 = number.parse().ok()?;
    Some(
        match how % 3 {
            0 => n.saturating_add(1),
            1 => n.saturating_sub(1),
            _ => n.saturating_mul(2),
        }
        .to_string(),
    )
}

fn apply(root: &mut Json, edit: Edit) {
    let donor = {
        let n = root.size();
        root.nth_mut((edit.b as usize) % n).clone()
    };
    let node = if edit.walk {
        // Descend from the root, stopping at each level with probability 1/4 (from `pick`'s bits).
        let mut node = &mut *root;
        let mut bits = edit.pick;
        while node.children() > 0 && !bits.is_multiple_of(4) {
            let i = ((bits >> 2) as usize) % node.children();
            bits = bits.rotate_right(9).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            node = node.child_mut(i);
        }
        node
    } else {
        let n = root.size();
        root.nth_mut((edit.pick as usize) % n)
    };
    // Every third edit transplants another part of the payload here, whatever this node is.
    if edit.op % 3 == 0 {
        *node = donor;
        return;
    }
    match node {
        Json::Number(n) => {
            *n = match edit.a % 2 {
                0 => EDGE_NUMBERS[(edit.b as usize) % EDGE_NUMBERS.len()].to_owned(),
                _ => nudged(n, edit.b).unwrap_or_else(|| "-1".to_owned()),
            }
        }
        Json::Array(items) if !items.is_empty() => {
            let len = items.len();
            let (i, j) = ((edit.a as usize) % len, (edit.b as usize) % len);
            match edit.op % 5 {
                0 => items.truncate(i),
                1 => drop(items.remove(i)),
                2 => items.insert(i, items[j].clone()),
                3 => items.swap(i, j),
                _ => items.clear(),
            }
        }
        Json::Object(fields) if !fields.is_empty() => {
            let len = fields.len();
            let (i, j) = ((edit.a as usize) % len, (edit.b as usize) % len);
            match edit.op % 2 {
                0 => {
                    let value = std::mem::replace(&mut fields[i].1, Json::Null);
                    fields[i].1 = std::mem::replace(&mut fields[j].1, value);
                }
                _ => drop(fields.remove(i)),
            }
        }
        Json::Bool(b) => *b = !*b,
        Json::Null => *node = Json::Number(EDGE_NUMBERS[(edit.a as usize) % EDGE_NUMBERS.len()].to_owned()),
        other => *other = Json::Array(Vec::new()),
    }
}

// ---- Runs ---------------------------------------------------------------------------------------

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("bmu-forged-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// What a resume did, within the time and address-space limits.
struct Outcome {
    code: Option<i32>,
    stderr: String,
    timed_out: bool,
}

fn resume(dir: &Path) -> Outcome {
    // `ulimit -v` through the shell: the limit applies to bmu alone, not to this test.
    let mut child = Command::new("sh")
        .arg("-c")
        .arg(format!("ulimit -v {ADDRESS_SPACE_LIMIT_KIB} && exec \"$0\" train --resume \"$1\""))
        .arg(bmu_binary())
        .arg(dir)
        .env("RAYON_NUM_THREADS", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("sh starts bmu");
    let stderr_pipe = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut text = String::new();
        std::io::Read::read_to_string(&mut { stderr_pipe }, &mut text).ok();
        text
    });
    let started = Instant::now();
    let (status, timed_out) = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break (status, false);
        }
        if started.elapsed() > RESUME_TIME_LIMIT {
            child.kill().unwrap();
            break (child.wait().unwrap(), true);
        }
        std::thread::sleep(Duration::from_millis(3));
    };
    Outcome { code: status.code(), stderr: reader.join().unwrap(), timed_out }
}

/// A run folder whose seed 0 stops after [`EPISODES_BEFORE`] episodes, with one checkpoint.
struct Template {
    dir: PathBuf,
    checkpoint_name: String,
    payload: String,
}

fn template(name: &str, agent: &str, extra: &[&str]) -> Template {
    let dir = scratch(&format!("{name}-template"));
    let (before, total) = (EPISODES_BEFORE.to_string(), EPISODES_TOTAL.to_string());
    let mut args = vec![
        "train",
        "--agent",
        agent,
        "--seeds",
        "1",
        "--quiet",
        "--episodes",
        &total,
        "--checkpoint-every",
    ];
    args.extend_from_slice(&[&before, "--out", dir.to_str().unwrap()]);
    args.extend_from_slice(extra);
    let out = Command::new(bmu_binary()).args(&args).env("RAYON_NUM_THREADS", "1").output().unwrap();
    assert!(out.status.success(), "bmu {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    let seed_dir = dir.join("checkpoints").join("seed-0");
    let name = format!("episode-{EPISODES_BEFORE:08}.snap");
    let bytes = std::fs::read(seed_dir.join(&name)).unwrap();
    let payload = String::from_utf8(chip::decode_frame(&bytes, CHECKPOINT_KIND).unwrap().to_vec()).unwrap();
    // Only run.ron stays: the resume reads the forged checkpoint and nothing else.
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.file_name().unwrap() != "run.ron" {
            if path.is_dir() {
                std::fs::remove_dir_all(&path).unwrap();
            } else {
                std::fs::remove_file(&path).unwrap();
            }
        }
    }
    Template { dir, checkpoint_name: name, payload }
}

/// Resumes `template`'s run from `payload` (framed with a valid checksum) and checks the outcome;
/// `Err` says what went wrong, naming a copy of the payload.
fn resume_forged(template: &Template, case_dir: &Path, payload: &str) -> Result<bool, String> {
    let _ = std::fs::remove_dir_all(case_dir);
    let seed_dir = case_dir.join("checkpoints").join("seed-0");
    std::fs::create_dir_all(&seed_dir).unwrap();
    std::fs::copy(template.dir.join("run.ron"), case_dir.join("run.ron")).unwrap();
    let checkpoint = seed_dir.join(&template.checkpoint_name);
    std::fs::write(&checkpoint, chip::encode_frame(CHECKPOINT_KIND, payload.as_bytes())).unwrap();
    let outcome = resume(case_dir);
    let trained = case_dir.join("summary.json").exists();
    let problem = if outcome.timed_out {
        Some(format!("ran past {RESUME_TIME_LIMIT:?}"))
    } else if outcome.stderr.contains("panicked") || outcome.code == Some(101) {
        Some("panicked".to_owned())
    } else {
        match outcome.code {
            Some(0) | Some(3) if trained => None,
            Some(0) | Some(3) => Some("exited without writing summary.json".to_owned()),
            // Refused: the message names the checkpoint. Or trained and recorded an agent error.
            Some(1) if trained || outcome.stderr.contains(&template.checkpoint_name) => None,
            Some(1) => Some("exit 1 without naming the checkpoint".to_owned()),
            Some(code) => Some(format!("exit code {code}")),
            None => Some("killed by a signal (an abort: out of memory?)".to_owned()),
        }
    };
    let _ = std::fs::remove_dir_all(case_dir);
    match problem {
        None => Ok(trained),
        Some(problem) => {
            let kept = std::env::temp_dir().join(format!(
                "bmu-forged-failure-{}-{}.json",
                std::process::id(),
                fnv(payload)
            ));
            std::fs::write(&kept, payload).unwrap();
            Err(format!(
                "{problem} (exit {:?}); payload kept in {}\nstderr: {}",
                outcome.code,
                kept.display(),
                outcome.stderr
            ))
        }
    }
}

fn fnv(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3))
}

/// `name` tells one agent's variants apart (scratch folders, the target's name).
fn forged_checkpoints_never_panic(name: &str, agent: &str, extra: &[&str], cases: u32) {
    let template = template(name, agent, extra);
    let original = JsonReader::parse(&template.payload);
    assert_eq!(original.text(), template.payload, "the payload round-trips through the editor");
    let case_dir = scratch(&format!("{name}-case"));
    // The untouched checkpoint resumes and trains.
    assert!(resume_forged(&template, &case_dir, &template.payload).unwrap(), "the original trains");
    let trained = std::sync::atomic::AtomicUsize::new(0);
    prop_runner::run(&SUITE, &format!("checkpoint-{name}"), cases, edits(), |edits| {
        let mut forged = original.clone();
        for edit in edits {
            apply(&mut forged, edit);
        }
        let ran = resume_forged(&template, &case_dir, &forged.text()).map_err(TestCaseError::fail)?;
        trained.fetch_add(usize::from(ran), std::sync::atomic::Ordering::Relaxed);
        Ok(())
    });
    // How many forgeries were accepted (or trained into an agent error): the rest were refused.
    println!("FUZZ target=checkpoint-{name} trained={}", trained.into_inner());
    let _ = std::fs::remove_dir_all(&template.dir);
}

#[test]
fn forged_synaptic_q_checkpoints_never_panic() {
    forged_checkpoints_never_panic("synaptic-q", "synaptic-q", &[], 40);
}

#[test]
fn forged_q_table_checkpoints_never_panic() {
    forged_checkpoints_never_panic("q-table", "q-table", &["--max-steps", "100"], 40);
}

#[test]
fn forged_bmu_float_checkpoints_never_panic() {
    forged_checkpoints_never_panic("bmu-float", "bmu-float", &["--max-steps", "40"], 30);
}

#[test]
fn forged_bmu_chip_per_ensemble_checkpoints_never_panic() {
    forged_checkpoints_never_panic(
        "bmu-chip-per-ensemble",
        "bmu-chip-per-ensemble",
        &["--max-steps", "40"],
        30,
    );
}

#[test]
fn forged_bmu_chip_single_checkpoints_never_panic() {
    forged_checkpoints_never_panic("bmu-chip-single", "bmu-chip-single", &["--max-steps", "40"], 30);
}

#[test]
fn forged_bmu_chip_single_on_chip_checkpoints_never_panic() {
    forged_checkpoints_never_panic(
        "bmu-chip-single-on-chip",
        "bmu-chip-single",
        &["--max-steps", "40", "--update", "on-chip"],
        20,
    );
}

#[test]
fn forged_ddqn_checkpoints_never_panic() {
    forged_checkpoints_never_panic("ddqn", "ddqn", &["--max-steps", "40"], 20);
}

/// Every forgery under `tests/data/hostile/checkpoint/` (one edit of a fresh checkpoint: `pointer`
/// set to `value`, or an array there cut to `truncate` elements) is refused, naming the file.
#[test]
fn saved_forged_checkpoints_are_refused_naming_the_file() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/hostile/checkpoint");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    assert!(!files.is_empty());
    for file in files {
        let case: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
        let agent = case["agent"].as_str().unwrap();
        let extra: Vec<&str> =
            case["extra"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
        let name = format!("saved-{}", file.file_stem().unwrap().to_string_lossy());
        let template = template(&name, agent, &extra);
        let mut forged = JsonReader::parse(&template.payload);
        let pointer = case["pointer"].as_str().unwrap();
        let node = forged.pointer_mut(pointer).unwrap_or_else(|| panic!("{}: no {pointer}", file.display()));
        match (&case["value"], &case["truncate"]) {
            (serde_json::Value::String(value), _) => *node = JsonReader::parse(value),
            (_, serde_json::Value::Number(n)) => match node {
                Json::Array(items) => items.truncate(n.as_u64().unwrap() as usize),
                _ => panic!("{}: {pointer} is not an array", file.display()),
            },
            _ => panic!("{}: neither value nor truncate", file.display()),
        }
        let forged = forged.text();
        assert_ne!(forged, template.payload, "{}: the edit changed nothing", file.display());
        let case_dir = scratch(&format!("{name}-case"));
        let trained = resume_forged(&template, &case_dir, &forged)
            .unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        assert!(!trained, "{}: the forgery was accepted", file.display());
        let _ = std::fs::remove_dir_all(&template.dir);
    }
}
