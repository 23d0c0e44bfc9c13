//! Same seed, same bits, whatever the thread count and whether idle cores are skipped
//! (docs/determinism.md).
//!
//! - chip: compiled example networks (one with on-chip learning, one split over three cores) and a
//!   hand-built multi-core board with noise, stepped at 1 and 2 worker threads with and without
//!   `BoardOptions::skip_idle_cores`, compared by per-step `Board::state_hash` (which includes the
//!   learned weights) and spikes.
//! - compiler: the same network compiled in the same process (fresh hash-map seeds each time) on
//!   a 1-thread and a 2-thread rayon pool gives the same image, report and probes.
//! - agents (synaptic-Q, Q-table, BMU float, BMU per-ensemble on chip, BMU single ensemble on chip
//!   with host and with on-chip updates, DDQN): two seeds trained one after the other on one
//!   thread and side by side on two give identical returns, statistics, topology (and DDQN
//!   parameters). The chip agents are also trained under all four board settings (their options'
//!   `board_threads` 1 and 2, `skip_idle` on and off): per-episode returns, statistics, topology
//!   (with every Q weight) and the final board's `state_hash` are identical; and the board each
//!   of them built is stepped again under the four combinations.
//! - `bmu reproduce` at `--threads 1` and `2` is covered by crates/cli/tests/reproduce.rs, with the
//!   idle skip on and off by a unit test in crates/cli/src/cmd/reproduce.rs.
//!
//! Sizes are small (tens of episodes): the point is equality, not learning.

use std::fmt::Debug;

use agents::{
    BmuChipEnsembleAgent, BmuChipEnsembleOptions, BmuChipSingleAgent, BmuChipSingleOptions, BmuFloatAgent,
    BmuFloatOptions, BmuUpdateMode, QTableAgent, QTableOptions, SynapticQAgent, SynapticQOptions,
    TopologyReport,
};
use chip::{
    AxonIdx, AxonTarget, Board, BoardImage, BoardOptions, BoardSpec, CompartmentIdx, CompartmentParams,
    CoreAddress, CoreImage, CoreNoise, CoreSlot, CurrentInjection, HostInputs, HostSource, HostSourceIdx,
    InputAxon, SynapseEntry, SynapseEntryIdx, SynapseGroup, SynapseGroupIdx, SynapseRow,
};
use compiler::{compile, Live, Network, Options};
use gym::{run_episodes, Agent, CartPole, RunOptions};
use rayon::prelude::*;

const SEEDS: [u64; 2] = [0, 1];

/// The four option combinations every chip run is repeated under.
const CHIP_MODES: [(usize, bool); 4] = [(1, true), (1, false), (2, true), (2, false)];

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a thread pool")
}

/// `run(seed)` for every seed, one after another on one thread, then side by side on two threads:
/// the results must be equal, and must differ between the seeds (else the fingerprint is blind).
fn same_at_one_and_two_threads<T: PartialEq + Debug + Send>(what: &str, run: impl Fn(u64) -> T + Sync) {
    let one: Vec<T> = pool(1).install(|| SEEDS.par_iter().map(|&s| run(s)).collect());
    let two: Vec<T> = pool(2).install(|| SEEDS.par_iter().map(|&s| run(s)).collect());
    for (seed, (a, b)) in SEEDS.iter().zip(one.iter().zip(&two)) {
        assert!(a == b, "{what}: seed {seed} differs between 1 and 2 threads:\n{a:?}\n{b:?}");
    }
    assert!(one[0] != one[1], "{what}: seeds 0 and 1 give the same result, the fingerprint sees nothing");
}

fn options_for(threads: usize, skip_idle: bool, master_seed: u64) -> BoardOptions {
    BoardOptions {
        threads,
        // Parallel stepping even on boards of a few cores.
        min_cores_per_thread: 1,
        skip_idle_cores: skip_idle,
        master_seed,
        ..BoardOptions::default()
    }
}

// ---------------------------------------------------------------------------------------------
// Chip.

fn example(name: &str) -> Network {
    let path = format!("{}/examples/networks/{name}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap();
    Network::from_ron(&text, &path).unwrap()
}

/// Per-step state hashes and spikes of a compiled network run for `steps` steps.
fn live_trace(
    net: &Network,
    spec: &BoardSpec,
    steps: u64,
    threads: usize,
    skip_idle: bool,
) -> Vec<(u64, String)> {
    let compiled = compile(net, spec, &Options::default()).unwrap();
    let mut live = Live::start(compiled, net, options_for(threads, skip_idle, net.seed)).unwrap();
    (0..steps)
        .map(|_| {
            let spikes = live.step(&[]).unwrap();
            (live.board.state_hash(), format!("{spikes:?}"))
        })
        .collect()
}

#[test]
fn compiled_networks_step_identically_at_1_and_2_threads_with_and_without_the_idle_skip() {
    let mut small_cores = BoardSpec::loihi1();
    // demo's 20 neurons on cores of 4 compartments: six cores, so two threads share real work.
    small_cores.chip.core.max_compartments = 4;
    for (name, spec, steps) in [
        ("demo.ron", small_cores.clone(), 200),
        ("reward_learning.ron", small_cores, 300),
        ("split_2500.ron", BoardSpec::loihi1(), 60),
    ] {
        let net = example(name);
        let reference = live_trace(&net, &spec, steps, 1, true);
        assert!(
            reference.windows(2).any(|w| w[0].0 != w[1].0),
            "{name}: the state never changes, the comparison would be blind"
        );
        for (threads, skip) in CHIP_MODES {
            let trace = live_trace(&net, &spec, steps, threads, skip);
            for (t, (a, b)) in reference.iter().zip(&trace).enumerate() {
                assert!(a == b, "{name}: step {} differs at threads={threads} skip_idle={skip}", t + 1);
            }
        }
    }
}

/// SplitMix64 for the test's own random choices.
fn mix(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

const NOISY_CORES: u32 = 6;
const NOISY_COMPARTMENTS: u32 = 16;

/// Six cores of 16 compartments, noise on in half of them, every core fanning out to the next
/// two, and one host source per core: exercises the core PRNG streams, cross-core spikes and
/// cores that fall idle between input bursts.
fn noisy_board() -> (BoardSpec, BoardImage) {
    let spec = BoardSpec::loihi1();
    let mut image = BoardImage::default();
    for c in 0..NOISY_CORES {
        let mut core = CoreImage::new(CoreAddress::new(0, c));
        core.noise = CoreNoise { exp: 4, mant_offset: 0, at_membrane: c % 2 == 0 };
        for i in 0..NOISY_COMPARTMENTS {
            let r = mix(u64::from(c * 100 + i));
            // Few distinct parameter sets: Loihi 1 holds 7 thresholds and 31 compartment configs a core.
            core.push_compartment(CompartmentParams {
                decay_u: [300, 900, 2000][(r % 3) as usize],
                decay_v: [100, 400][(r >> 8) as usize % 2],
                vth_mant: [40, 70, 100][(r >> 16) as usize % 3],
                bias_mant: 0,
                bias_exp: 0,
                refract_delay: 1 + (r >> 24) as u8 % 2,
                noise_enabled: c % 2 == 0 && i % 3 != 0,
            });
        }
        core.synapse_groups.push(SynapseGroup::default());
        let mut row = SynapseRow::default();
        for k in 0..NOISY_COMPARTMENTS {
            row.weight_mant.push(20 + (mix(u64::from(c * 1000 + k)) % 100) as i16);
            row.targets.push(k as u16);
        }
        core.synapse_entries.push(SynapseEntry { group: SynapseGroupIdx(0), rows: vec![row] });
        core.input_axons.push(InputAxon { entry: SynapseEntryIdx(0), compartment_base: 0 });
        for i in 0..NOISY_COMPARTMENTS as usize {
            for hop in 1..=2 {
                if i % (hop + 1) == 0 {
                    core.output_axons[i].push(AxonTarget {
                        core: CoreAddress::new(0, (c + hop as u32) % NOISY_CORES),
                        axon: AxonIdx(0),
                        atom: 0,
                    });
                }
            }
        }
        image.cores.push(core);
        let mut source = HostSource::default();
        source.destinations.push(AxonTarget { core: CoreAddress::new(0, c), axon: AxonIdx(0), atom: 0 });
        image.host_sources.push(source);
    }
    (spec, image)
}

/// The host's inputs at step `t`: bursts of source spikes and currents, silence in between so that
/// cores fall idle.
fn burst_inputs(t: u64, n_sources: usize, cores: &[(CoreSlot, usize)]) -> HostInputs {
    let mut inputs = HostInputs::default();
    if t % 50 >= 6 {
        return inputs;
    }
    for s in 0..n_sources {
        if mix(t * 7919 + s as u64) % 3 == 0 {
            inputs.source_spikes.push(HostSourceIdx(s as u32));
        }
    }
    for (k, &(core, n)) in cores.iter().enumerate() {
        if n > 0 && mix(t * 104_729 + k as u64) % 2 == 0 {
            let compartment = (mix(t + k as u64) % n as u64) as u32;
            inputs.currents.push(CurrentInjection {
                core,
                compartment: CompartmentIdx(compartment),
                current: 500 + (mix(t ^ k as u64) % 4000) as i32,
            });
        }
    }
    inputs
}

/// What a run of a board image under one option combination did.
struct ImageRun {
    hashes: Vec<u64>,
    spikes: u64,
    /// Compartment updates computed (what the idle skip saves; not a result).
    visited: u64,
}

/// Steps a fresh board of `image` for `steps` steps under every option combination and checks the
/// per-step state hashes agree. Returns the runs with and without the idle skip (one thread).
fn image_runs_identically(
    what: &str,
    spec: &BoardSpec,
    image: &BoardImage,
    steps: u64,
    master_seed: u64,
) -> (ImageRun, ImageRun) {
    let run = |threads: usize, skip: bool| {
        let mut board = Board::new(spec, image.clone(), options_for(threads, skip, master_seed)).unwrap();
        let cores: Vec<(CoreSlot, usize)> = (0..board.n_cores())
            .map(|c| {
                let slot = CoreSlot(c as u32);
                (slot, board.core_state(slot).map_or(0, |s| s.u.len()))
            })
            .collect();
        let n_sources = board.host_sources().len();
        let (mut spikes, mut visited) = (0, 0);
        let hashes: Vec<u64> = (1..=steps)
            .map(|t| {
                spikes += board.step(&burst_inputs(t, n_sources, &cores)).unwrap().spikes;
                visited += board.last_compartments_visited();
                board.state_hash()
            })
            .collect();
        ImageRun { hashes, spikes, visited }
    };
    let reference = run(1, true);
    assert!(
        reference.hashes.windows(2).any(|w| w[0] != w[1]),
        "{what}: the state never changes, the comparison would be blind"
    );
    let mut unskipped = None;
    for (threads, skip) in CHIP_MODES {
        let other = run(threads, skip);
        for (t, (a, b)) in reference.hashes.iter().zip(&other.hashes).enumerate() {
            assert!(a == b, "{what}: step {} differs at threads={threads} skip_idle={skip}", t + 1);
        }
        if threads == 1 && !skip {
            unskipped = Some(other);
        }
    }
    (reference, unskipped.expect("CHIP_MODES has threads=1 skip_idle=false"))
}

#[test]
fn a_noisy_multi_core_board_steps_identically_at_1_and_2_threads_with_and_without_the_idle_skip() {
    let (spec, image) = noisy_board();
    let (skipping, not_skipping) = image_runs_identically("noisy board", &spec, &image, 300, 42);
    assert!(skipping.spikes > 100, "the noisy board is active ({} spikes)", skipping.spikes);
    // The comparison is only worth something if the skip really skipped work.
    assert!(
        skipping.visited < not_skipping.visited,
        "the idle skip saved nothing ({} vs {} compartment updates)",
        skipping.visited,
        not_skipping.visited
    );
    // The hash sees the noise: another master seed gives another trajectory.
    let mut a = Board::new(&spec, image.clone(), options_for(1, true, 42)).unwrap();
    let mut b = Board::new(&spec, image, options_for(1, true, 43)).unwrap();
    for _ in 0..20 {
        a.step(&HostInputs::default()).unwrap();
        b.step(&HostInputs::default()).unwrap();
    }
    assert_ne!(a.state_hash(), b.state_hash());
}

// ---------------------------------------------------------------------------------------------
// Compiler.

#[test]
fn compiling_gives_the_same_image_on_1_and_2_threads_and_every_time() {
    let mut small_cores = BoardSpec::loihi1();
    small_cores.chip.core.max_compartments = 4;
    for (name, spec) in [
        ("demo.ron", small_cores.clone()),
        ("reward_learning.ron", small_cores),
        ("split_2500.ron", BoardSpec::loihi1()),
    ] {
        let net = example(name);
        let fingerprint = || {
            let c = compile(&net, &spec, &Options::default()).unwrap();
            format!("{:?}\n{:?}\n{:?}", c.image, c.blocks, c.probes)
        };
        let first = fingerprint();
        assert_eq!(first, fingerprint(), "{name}: a second compile differs");
        assert_eq!(first, pool(1).install(fingerprint), "{name}: compile on a 1-thread pool differs");
        assert_eq!(first, pool(2).install(fingerprint), "{name}: compile on a 2-thread pool differs");
    }
}

// ---------------------------------------------------------------------------------------------
// Agents.

fn train<A: Agent>(agent: &mut A, seed: u64, episodes: usize, max_steps: u64) -> Vec<u64> {
    let mut env = CartPole::new(max_steps as usize);
    let out = run_episodes(&mut env, agent, &RunOptions { episodes, seed, ..RunOptions::default() });
    assert!(out.error.is_none(), "seed {seed}: {:?}", out.error);
    out.returns().iter().map(|r| r.to_bits()).collect()
}

/// What a graph agent's run leaves behind: returns, statistics per episode, final topology.
fn graph_fingerprint<A: Agent + TopologyReport>(agent: &mut A, seed: u64, episodes: usize) -> String {
    let returns = train(agent, seed, episodes, 500);
    format!("{returns:?}\n{:?}\n{:?}", agent.stats_history(), agent.topology())
}

#[test]
fn synaptic_q_is_the_same_at_1_and_2_threads() {
    same_at_one_and_two_threads("synaptic-q", |seed| {
        let mut agent = SynapticQAgent::new(SynapticQOptions::default(), seed).unwrap();
        graph_fingerprint(&mut agent, seed, 150)
    });
}

#[test]
fn q_table_is_the_same_at_1_and_2_threads() {
    same_at_one_and_two_threads("q-table", |seed| {
        let mut agent = QTableAgent::new(QTableOptions::default(), seed).unwrap();
        graph_fingerprint(&mut agent, seed, 150)
    });
}

#[test]
fn bmu_float_is_the_same_at_1_and_2_threads() {
    same_at_one_and_two_threads("bmu-float", |seed| {
        let mut agent = BmuFloatAgent::new(BmuFloatOptions::default(), seed).unwrap();
        format!("{}\n{:?}", graph_fingerprint(&mut agent, seed, 30), agent.q_values())
    });
}

/// The agent's board after training, rebuilt from its core images and host sources.
fn image_of(board: &Board) -> BoardImage {
    BoardImage {
        cores: (0..board.n_cores()).filter_map(|c| board.core_image(CoreSlot(c as u32)).cloned()).collect(),
        host_sources: board.host_sources().to_vec(),
    }
}

#[test]
fn bmu_chip_per_ensemble_is_the_same_at_1_and_2_threads_and_its_board_with_and_without_the_idle_skip() {
    let options = |seed| BmuChipEnsembleOptions { seed, ..BmuChipEnsembleOptions::default() };
    same_at_one_and_two_threads("bmu-chip-per-ensemble", |seed| {
        let mut agent = BmuChipEnsembleAgent::new(options(seed)).unwrap();
        graph_fingerprint(&mut agent, seed, 40)
    });
    let mut agent = BmuChipEnsembleAgent::new(options(0)).unwrap();
    train(&mut agent, 0, 40, 500);
    let board = &agent.live().board;
    let image = image_of(board);
    image_runs_identically("bmu-chip-per-ensemble board", board.spec(), &image, 150, 0);
}

#[test]
fn bmu_chip_single_host_and_on_chip_are_the_same_at_1_and_2_threads_and_their_boards_with_and_without_the_idle_skip(
) {
    for update in [BmuUpdateMode::Host, BmuUpdateMode::OnChip] {
        let options = BmuChipSingleOptions { update, ..BmuChipSingleOptions::default() };
        let spec = BoardSpec::loihi1();
        same_at_one_and_two_threads(&format!("bmu-chip-single {update:?}"), |seed| {
            let mut agent = BmuChipSingleAgent::new(options.clone(), &spec, seed).unwrap();
            let fingerprint = graph_fingerprint(&mut agent, seed, 40);
            format!("{fingerprint}\n{:x}", agent.board().state_hash())
        });
        let mut agent = BmuChipSingleAgent::new(options.clone(), &spec, 0).unwrap();
        train(&mut agent, 0, 40, 500);
        let image = image_of(agent.board());
        image_runs_identically(&format!("bmu-chip-single {update:?} board"), &spec, &image, 150, 0);
    }
}

/// `run(threads, skip_idle)` under every combination of [`CHIP_MODES`] gives what `run(1, true)`
/// gives (the defaults).
fn same_under_every_board_mode(what: &str, run: impl Fn(usize, bool) -> String) {
    let reference = run(1, true);
    for (threads, skip_idle) in CHIP_MODES {
        let other = run(threads, skip_idle);
        assert!(
            other == reference,
            "{what}: training differs at board_threads={threads} skip_idle={skip_idle}:\n{reference}\n{other}"
        );
    }
}

/// The board an agent built runs with the options its configuration carries (else the
/// comparison would compare a setting with itself).
fn assert_board_runs_with(what: &str, board: &Board, threads: usize, skip_idle: bool) {
    let o = board.options();
    assert!(o.threads == threads && o.skip_idle_cores == skip_idle, "{what}: board options {o:?}");
    if threads > 1 {
        assert!(
            board.n_cores() >= 2 * o.min_cores_per_thread,
            "{what}: {} cores never step in parallel",
            board.n_cores()
        );
    }
}

#[test]
fn bmu_chip_per_ensemble_trains_identically_with_and_without_the_idle_skip_at_1_and_2_board_threads() {
    // Under pack, cores of 32 compartments (16 ensembles), so that the states span several cores.
    let mut small_cores = BoardSpec::loihi1();
    small_cores.chip.core.max_compartments = 32;
    for (allocator, board) in
        [(compiler::Allocator::CorePerBlock, BoardSpec::loihi1()), (compiler::Allocator::Pack, small_cores)]
    {
        let what = format!("bmu-chip-per-ensemble {}", allocator.name());
        same_under_every_board_mode(&what, |threads, skip_idle| {
            let options = BmuChipEnsembleOptions {
                allocator,
                board: board.clone(),
                seed: 3,
                board_threads: threads,
                board_min_cores_per_thread: 1,
                skip_idle,
                ..BmuChipEnsembleOptions::default()
            };
            let mut agent = BmuChipEnsembleAgent::new(options).unwrap();
            let fingerprint = graph_fingerprint(&mut agent, 3, 30);
            let board = &agent.live().board;
            assert_board_runs_with(&what, board, threads, skip_idle);
            format!("{fingerprint}\n{:?}\n{:x}", agent.episode_counts(), board.state_hash())
        });
    }
}

#[test]
fn bmu_chip_single_host_and_on_chip_train_identically_with_and_without_the_idle_skip_at_1_and_2_board_threads(
) {
    // Cores of 48 compartments, so that the grown block spans several cores and two board threads
    // really step cores side by side.
    let mut spec = BoardSpec::loihi1();
    spec.chip.core.max_compartments = 48;
    for update in [BmuUpdateMode::Host, BmuUpdateMode::OnChip] {
        let what = format!("bmu-chip-single {update:?}");
        same_under_every_board_mode(&what, |threads, skip_idle| {
            let options = BmuChipSingleOptions {
                update,
                block: agents::BlockSizing::Grow { compartments: 24 },
                board_threads: threads,
                board_min_cores_per_thread: 1,
                skip_idle,
                ..BmuChipSingleOptions::default()
            };
            let mut agent = BmuChipSingleAgent::new(options, &spec, 5).unwrap();
            let fingerprint = graph_fingerprint(&mut agent, 5, 30);
            assert_board_runs_with(&what, agent.board(), threads, skip_idle);
            format!("{fingerprint}\n{:?}\n{:x}", agent.episode_counts(), agent.board().state_hash())
        });
    }
}

#[test]
fn ddqn_is_the_same_at_1_and_2_threads() {
    let options = ddqn::DdqnOptions {
        hidden_layers: vec![16, 16],
        learning_starts: 64,
        batch_size: 16,
        target_sync_every: 20,
        ..ddqn::DdqnOptions::default()
    };
    same_at_one_and_two_threads("ddqn", |seed| {
        let mut agent = ddqn::DdqnAgent::new(seed, &options).unwrap();
        let returns = train(&mut agent, seed, 25, 200);
        let parameters: Vec<u32> = agent.online_parameters().unwrap().iter().map(|p| p.to_bits()).collect();
        assert!(agent.stats().gradient_updates > 0, "seed {seed}: DDQN never updated");
        (returns, parameters)
    });
}
