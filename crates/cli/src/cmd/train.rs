//! `bmu train`: one agent, many seeds, in parallel; per-seed and aggregated results.
//!
//! Adding an agent is one arm in [`AgentConfig::from_args`] (its options) and one in [`train_seed`]
//! (how to build it); everything after the run (files, summary) works from [`SeedResult`].

use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::{Deserialize, Serialize};

use agents::{
    BmuChipEnsembleAgent, BmuChipEnsembleError, BmuChipEnsembleOptions, BmuChipSingleAgent,
    BmuChipSingleError, BmuChipSingleOptions, BmuEpisodeCounts, BmuFloatAgent, BmuFloatOptions,
    BmuUpdateMode, ExplorationGate, GraphSnapshot, GraphStats, ParameterCount, PcgQInit, QInit, QInitSource,
    QTableAgent, QTableOptions, SynapticQAgent, SynapticQOptions, TopologyReport, TopologySnapshot,
};
use gym::{
    run_episodes_observed, Agent, CartPole, Convergence, ConvergenceCriteria, ConvergenceRule,
    ConvergenceTracker, EpisodeRecord, RewardShaping, RunOptions, SpanEnd,
};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use crate::common::{load_chip, progress_bar, thread_pool, write_atomic, Done, Seeds};

/// Every agent name `bmu train` knows. Those not built yet are refused with exit code 1.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AgentName {
    /// Algorithm 1: greedy synaptic Q-learning on a growing graph.
    SynapticQ,
    /// ε-greedy tabular Q-learning, 10^4 x 2 table over the same bins.
    QTable,
    /// Double DQN baseline.
    Ddqn,
    /// Bellman Memory Units, floating-point reference.
    BmuFloat,
    /// Bellman Memory Units on the emulated chip, one core per ensemble.
    BmuChipPerEnsemble,
    /// Bellman Memory Units on the emulated chip, packed onto one chip.
    BmuChipSingle,
}

impl AgentName {
    pub(crate) fn cli_name(self) -> &'static str {
        match self {
            AgentName::SynapticQ => "synaptic-q",
            AgentName::QTable => "q-table",
            AgentName::Ddqn => "ddqn",
            AgentName::BmuFloat => "bmu-float",
            AgentName::BmuChipPerEnsemble => "bmu-chip-per-ensemble",
            AgentName::BmuChipSingle => "bmu-chip-single",
        }
    }
}

/// How new synapses' Q values start (synaptic-q).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum QInitArg {
    /// Q = 0 (with ties to action 0 the greedy rule gets stuck).
    Zero,
    /// U(-0.01, 0.01).
    Small,
    /// ±1, like 1-D Nengo encoders.
    Sign,
}

/// How the compiler places each new ensemble (bmu-chip-per-ensemble).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AllocatorArg {
    /// One core per ensemble (the paper's run-out on one chip).
    CorePerBlock,
    RoundRobin,
    Interchip,
    /// Fill each core before opening the next.
    Pack,
    Partition,
}

impl AllocatorArg {
    fn allocator(self) -> compiler::Allocator {
        match self {
            AllocatorArg::CorePerBlock => compiler::Allocator::CorePerBlock,
            AllocatorArg::RoundRobin => compiler::Allocator::RoundRobin,
            AllocatorArg::Interchip => compiler::Allocator::Interchip,
            AllocatorArg::Pack => compiler::Allocator::Pack,
            AllocatorArg::Partition => compiler::Allocator::Partition,
        }
    }
}

/// Who applies the Bellman update on chip (bmu-chip-single).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum UpdateArg {
    /// The host computes the target and writes the weight (the paper's hardware run).
    Host,
    /// The chip's learning engine applies the update.
    OnChip,
}

fn parse_explore(text: &str) -> Result<ExplorationGate, String> {
    let (eps0, decay) =
        text.split_once(',').ok_or_else(|| format!("`{text}`: expected EPS0,DECAY, e.g. 0.1,0.99"))?;
    let number = |t: &str| t.trim().parse::<f64>().map_err(|_| format!("`{t}` is not a number"));
    let gate = ExplorationGate { eps0: number(eps0)?, decay: number(decay)? };
    if !((0.0..=1.0).contains(&gate.eps0) && (0.0..=1.0).contains(&gate.decay)) {
        return Err(format!("`{text}`: EPS0 and DECAY must both lie in [0, 1]"));
    }
    Ok(gate)
}

/// Train an agent on CartPole-v1 over several seeds, in parallel, and write per-seed and
/// aggregated results.
///
/// Writes DIR/run.ron (every option, the seeds, the bmu version) first, then per seed
/// DIR/seed-<n>/episodes.{json,csv} and the final graph as DIR/seed-<n>/graph.{gexf,dot}, then
/// DIR/summary.{json,csv}. Each seed is deterministic whatever --threads is.
///
/// With --checkpoint-every N, every seed also saves its complete training state (agent, environment
/// RNG, episodes so far) every N episodes under DIR/checkpoints/; `bmu train --resume DIR` continues a
/// stopped or killed run from them and writes the same result files an uninterrupted run writes.
///
/// Example: `bmu train --agent synaptic-q --seeds 0..10 --episodes 500 --out results/alg1`
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The learner.
    #[arg(long, value_enum, required_unless_present = "resume")]
    pub agent: Option<AgentName>,
    /// Seeds `A..B` (half-open) or `N` (= 0..N).
    #[arg(long, default_value = "0..10")]
    pub seeds: Seeds,
    /// Episodes per seed.
    #[arg(long, default_value_t = 500)]
    pub episodes: usize,
    /// Episode step cap (CartPole-v1's TimeLimit).
    #[arg(long, default_value_t = gym::DEFAULT_MAX_STEPS)]
    pub max_steps: usize,
    /// Worker threads (default: all cores). Results never depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Print the summary as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Output folder (created if missing).
    #[arg(long, required_unless_present = "resume")]
    pub out: Option<PathBuf>,
    /// Initial Q of new synapses [synaptic-q; default small].
    #[arg(long, value_enum)]
    pub q_init: Option<QInitArg>,
    /// Bootstrap γV(s') on the failing step too [synaptic-q, q-table].
    #[arg(long)]
    pub terminal_bootstrap: bool,
    /// Exploration gate EPS0,DECAY: random action with probability EPS0·DECAY^episode [synaptic-q].
    #[arg(long, value_parser = parse_explore, value_name = "EPS0,DECAY")]
    pub explore: Option<ExplorationGate>,
    /// Stop each seed at the episode meeting the moving-average convergence rule.
    #[arg(long)]
    pub stop_at_convergence: bool,
    /// Learning rate [default: 0.9 synaptic-q, 0.1 q-table].
    #[arg(long)]
    pub alpha: Option<f64>,
    /// Discount [default: 0.99].
    #[arg(long)]
    pub gamma: Option<f64>,
    /// One gradient update every N environment steps [ddqn; default 1].
    #[arg(long, value_name = "N")]
    pub update_every: Option<usize>,
    /// Who applies the Bellman update [bmu-chip-single; default host].
    #[arg(long, value_enum)]
    pub update: Option<UpdateArg>,
    /// Let the readouts' membrane time constant apply the discount (γ = 0.99 is decay_v 41/4096,
    /// τ ≈ 99.5 steps) instead of the host; one more chip step per environment step
    /// (docs/bmu-chip.md) [bmu-chip-single].
    #[arg(long)]
    pub discount_in_tau: bool,
    /// How new ensembles are placed [bmu-chip-per-ensemble; default core-per-block].
    #[arg(long, value_enum)]
    pub allocator: Option<AllocatorArg>,
    /// Chip or board config (RON) [chip agents; default: the embedded Loihi-1 config].
    #[arg(long, value_name = "FILE")]
    pub chip: Option<PathBuf>,
    /// Save every seed's complete training state every N episodes (and at its end) under
    /// DIR/checkpoints/, so that `--resume` can continue after a crash or kill. Written atomically;
    /// the two newest per seed are kept. Results do not depend on it. [every agent]
    #[arg(long, value_name = "N")]
    pub checkpoint_every: Option<usize>,
    /// Continue the run in DIR: reads DIR/run.ron and each seed's newest valid checkpoint (an older
    /// one if the newest is damaged), and writes the result files an uninterrupted run would. A run
    /// without checkpoints starts again from scratch; a finished run exits 0 and changes nothing.
    /// Takes no other option.
    #[arg(long, value_name = "DIR", exclusive = true)]
    pub resume: Option<PathBuf>,
}

/// The options of a training run as run.ron records them under `arguments`: `--resume` rebuilds
/// the run from these (and checks that they still give the recorded `agent_options`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TrainArguments {
    agent: AgentName,
    seeds: SeedRange,
    episodes: usize,
    max_steps: usize,
    threads: Option<usize>,
    quiet: bool,
    json: bool,
    q_init: Option<QInitArg>,
    terminal_bootstrap: bool,
    explore: Option<ExplorationGate>,
    stop_at_convergence: bool,
    alpha: Option<f64>,
    gamma: Option<f64>,
    update_every: Option<usize>,
    update: Option<UpdateArg>,
    #[serde(default)]
    discount_in_tau: bool,
    allocator: Option<AllocatorArg>,
    chip: Option<PathBuf>,
    checkpoint_every: Option<usize>,
}

impl TrainArguments {
    fn from_args(args: &Args, agent: AgentName) -> Self {
        TrainArguments {
            agent,
            seeds: SeedRange { start: args.seeds.start, end: args.seeds.end },
            episodes: args.episodes,
            max_steps: args.max_steps,
            threads: args.threads,
            quiet: args.quiet,
            json: args.json,
            q_init: args.q_init,
            terminal_bootstrap: args.terminal_bootstrap,
            explore: args.explore,
            stop_at_convergence: args.stop_at_convergence,
            alpha: args.alpha,
            gamma: args.gamma,
            update_every: args.update_every,
            update: args.update,
            discount_in_tau: args.discount_in_tau,
            allocator: args.allocator,
            chip: args.chip.clone(),
            checkpoint_every: args.checkpoint_every,
        }
    }
}

/// The agent's full options, as recorded in run.ron.
#[derive(Debug, Clone, Serialize)]
pub(crate) enum AgentConfig {
    SynapticQ(SynapticQOptions),
    QTable(QTableOptions),
    BmuFloat(BmuFloatOptions),
    BmuChipSingle(BmuChipSingleOptions),
    /// The board is replaced by `--chip` (or the embedded config) and the seed by the run's.
    BmuChipPerEnsemble(BmuChipEnsembleOptions),
    #[cfg(feature = "ddqn")]
    Ddqn(ddqn::DdqnOptions),
}

fn per_ensemble_options(
    o: &BmuChipEnsembleOptions,
    chip: &chip::BoardSpec,
    seed: u64,
) -> BmuChipEnsembleOptions {
    BmuChipEnsembleOptions { board: chip.clone(), seed, ..o.clone() }
}

impl AgentConfig {
    /// Builds (and drops) one agent, so that bad options are refused before anything is written.
    pub(crate) fn check(&self, chip: &chip::BoardSpec) -> anyhow::Result<()> {
        match self {
            AgentConfig::SynapticQ(o) => drop(SynapticQAgent::new(o.clone(), 0)?),
            AgentConfig::QTable(o) => drop(QTableAgent::new(o.clone(), 0)?),
            AgentConfig::BmuFloat(o) => drop(BmuFloatAgent::new(o.clone(), 0)?),
            AgentConfig::BmuChipSingle(o) => drop(BmuChipSingleAgent::new(o.clone(), chip, 0)?),
            AgentConfig::BmuChipPerEnsemble(o) => {
                drop(BmuChipEnsembleAgent::new(per_ensemble_options(o, chip, 0))?)
            }
            #[cfg(feature = "ddqn")]
            AgentConfig::Ddqn(o) => drop(ddqn::DdqnAgent::new(0, o)?),
        }
        Ok(())
    }

    fn from_args(args: &TrainArguments) -> anyhow::Result<Self> {
        let check_rate = |name: &str, v: Option<f64>| -> anyhow::Result<()> {
            match v {
                Some(x) if !(x.is_finite() && (0.0..=1.0).contains(&x)) => {
                    anyhow::bail!("--{name} {x}: must lie in [0, 1]")
                }
                _ => Ok(()),
            }
        };
        check_rate("alpha", args.alpha)?;
        check_rate("gamma", args.gamma)?;
        let not_for =
            |option: &str| anyhow::anyhow!("{option} does not apply to --agent {}", args.agent.cli_name());
        if args.update_every.is_some() && args.agent != AgentName::Ddqn {
            return Err(not_for("--update-every"));
        }
        if args.update.is_some()
            && !matches!(args.agent, AgentName::BmuChipSingle | AgentName::BmuChipPerEnsemble)
        {
            return Err(not_for("--update"));
        }
        if args.discount_in_tau && args.agent != AgentName::BmuChipSingle {
            return Err(not_for("--discount-in-tau"));
        }
        let chip_agent = matches!(args.agent, AgentName::BmuChipSingle | AgentName::BmuChipPerEnsemble);
        if args.chip.is_some() && !chip_agent {
            return Err(not_for("--chip"));
        }
        if args.allocator.is_some() && args.agent != AgentName::BmuChipPerEnsemble {
            return Err(not_for("--allocator"));
        }
        match args.agent {
            AgentName::SynapticQ => {
                let defaults = SynapticQOptions::default();
                Ok(AgentConfig::SynapticQ(SynapticQOptions {
                    alpha: args.alpha.unwrap_or(defaults.alpha),
                    gamma: args.gamma.unwrap_or(defaults.gamma),
                    q_init: match args.q_init {
                        None => defaults.q_init,
                        Some(QInitArg::Zero) => QInit::Zero,
                        Some(QInitArg::Small) => QInit::Small,
                        Some(QInitArg::Sign) => QInit::Sign,
                    },
                    terminal_bootstrap: args.terminal_bootstrap,
                    exploration: args.explore,
                    ..defaults
                }))
            }
            AgentName::QTable => {
                if args.q_init.is_some() {
                    return Err(not_for("--q-init"));
                }
                if args.explore.is_some() {
                    return Err(not_for("--explore (the Q-table has its own ε schedule)"));
                }
                let defaults = QTableOptions::default();
                Ok(AgentConfig::QTable(QTableOptions {
                    alpha: args.alpha.unwrap_or(defaults.alpha),
                    gamma: args.gamma.unwrap_or(defaults.gamma),
                    terminal_bootstrap: args.terminal_bootstrap,
                    ..defaults
                }))
            }
            AgentName::BmuFloat => {
                if args.explore.is_some() {
                    return Err(not_for("--explore"));
                }
                let defaults = BmuFloatOptions::default();
                Ok(AgentConfig::BmuFloat(BmuFloatOptions {
                    alpha: args.alpha.unwrap_or(defaults.alpha),
                    gamma: args.gamma.unwrap_or(defaults.gamma),
                    encoder_init: match args.q_init {
                        None => defaults.encoder_init,
                        Some(QInitArg::Zero) => QInit::Zero,
                        Some(QInitArg::Small) => QInit::Small,
                        Some(QInitArg::Sign) => QInit::Sign,
                    },
                    terminal_bootstrap: args.terminal_bootstrap,
                    ..defaults
                }))
            }
            AgentName::BmuChipSingle => {
                if args.explore.is_some() {
                    return Err(not_for("--explore"));
                }
                if args.q_init.is_some() {
                    return Err(not_for("--q-init (the chip's Q init is ±1 weight step)"));
                }
                if args.alpha.is_some() {
                    return Err(not_for("--alpha (on chip α is 7·2^-3)"));
                }
                let defaults = BmuChipSingleOptions::default();
                Ok(AgentConfig::BmuChipSingle(BmuChipSingleOptions {
                    gamma: args.gamma.unwrap_or(defaults.gamma),
                    update: match args.update {
                        None | Some(UpdateArg::Host) => BmuUpdateMode::Host,
                        Some(UpdateArg::OnChip) => BmuUpdateMode::OnChip,
                    },
                    terminal_bootstrap: args.terminal_bootstrap,
                    discount_in_time_constant: args.discount_in_tau,
                    ..defaults
                }))
            }
            AgentName::BmuChipPerEnsemble => {
                if args.explore.is_some() {
                    return Err(not_for("--explore"));
                }
                if args.q_init.is_some() {
                    return Err(not_for("--q-init (the chip's Q init is ±1 weight step)"));
                }
                if matches!(args.update, Some(UpdateArg::OnChip)) {
                    return Err(not_for("--update on-chip (this agent updates from the host)"));
                }
                let defaults = BmuChipEnsembleOptions::default();
                Ok(AgentConfig::BmuChipPerEnsemble(BmuChipEnsembleOptions {
                    alpha: args.alpha.unwrap_or(defaults.alpha),
                    gamma: args.gamma.unwrap_or(defaults.gamma),
                    allocator: args.allocator.map_or(defaults.allocator, AllocatorArg::allocator),
                    terminal_bootstrap: args.terminal_bootstrap,
                    ..defaults
                }))
            }
            #[cfg(feature = "ddqn")]
            AgentName::Ddqn => {
                for (given, option) in [
                    (args.q_init.is_some(), "--q-init"),
                    (args.explore.is_some(), "--explore (DDQN has its own ε schedule)"),
                    (args.alpha.is_some(), "--alpha (DDQN uses Adam at 10^-3)"),
                    (args.terminal_bootstrap, "--terminal-bootstrap"),
                ] {
                    if given {
                        return Err(not_for(option));
                    }
                }
                let defaults = ddqn::DdqnOptions::default();
                Ok(AgentConfig::Ddqn(ddqn::DdqnOptions {
                    gamma: args.gamma.unwrap_or(defaults.gamma),
                    update_every: args.update_every.unwrap_or(defaults.update_every),
                    ..defaults
                }))
            }
            #[allow(unreachable_patterns)]
            other => anyhow::bail!(
                "--agent {} is not built yet in this version of bmu (available: {})",
                other.cli_name(),
                AVAILABLE_AGENTS
            ),
        }
    }
}

#[cfg(feature = "ddqn")]
const AVAILABLE_AGENTS: &str = "synaptic-q, q-table, bmu-float, bmu-chip-per-ensemble, bmu-chip-single, ddqn";
#[cfg(not(feature = "ddqn"))]
const AVAILABLE_AGENTS: &str =
    "synaptic-q, q-table, bmu-float, bmu-chip-per-ensemble, bmu-chip-single; ddqn needs the default `ddqn` cargo feature";

/// DIR/run.ron: everything needed to rerun (or later resume) this training.
#[derive(Serialize)]
struct RunRecord {
    bmu_version: &'static str,
    command: &'static str,
    agent: AgentName,
    /// Each seed is the master seed of its own run: the environment's initial states and the agent's
    /// random streams derive from it (gym::derive_seed), so seed n gives the same bits alone or in a batch.
    master_seeds: SeedRange,
    episodes: usize,
    max_steps: usize,
    threads: Option<usize>,
    out: PathBuf,
    stop_at_convergence: Option<ConvergenceRule>,
    shaping: RewardShaping,
    criteria: ConvergenceCriteria,
    agent_options: AgentConfig,
    /// The chip or board config the chip agents ran on (recorded so that a resume uses the same).
    chip_spec: chip::BoardSpec,
    /// The options as given, from which `--resume` rebuilds everything above.
    arguments: TrainArguments,
}

/// What `--resume` reads back from run.ron; the rest is regenerated and compared.
#[derive(Deserialize)]
struct RunRecordHead {
    bmu_version: String,
    command: String,
    out: PathBuf,
    chip_spec: chip::BoardSpec,
    arguments: TrainArguments,
}

/// The half-open seed range `start..end`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SeedRange {
    start: u64,
    end: u64,
}

/// One episode row of episodes.{json,csv}.
#[derive(Serialize)]
pub(crate) struct EpisodeRow {
    pub(crate) episode: usize,
    #[serde(rename = "return")]
    pub(crate) episode_return: f64,
    pub(crate) steps: usize,
    pub(crate) terminated: bool,
    pub(crate) truncated: bool,
    pub(crate) graph: Option<GraphStats>,
    /// Chip costs and resources of the episode [chip agents].
    pub(crate) chip: Option<BmuEpisodeCounts>,
}

/// A fixed-size network's counts in the table's units [ddqn].
#[derive(Serialize, Clone, Copy)]
pub(crate) struct FixedNetworkSize {
    pub(crate) neurons: usize,
    pub(crate) avg_fanin: f64,
    /// The paper's convention: neurons × fan-in (= connection weights).
    pub(crate) parameters: usize,
    /// Everything the optimiser trains (weights + biases).
    pub(crate) trainable_parameters: usize,
}

/// One core's use at the end of a seed, as fractions of the core's limits [chip agents].
#[derive(Serialize, Clone)]
pub(crate) struct CoreUse {
    pub(crate) label: String,
    pub(crate) compartments: f64,
    pub(crate) input_axons: f64,
    pub(crate) output_axons: f64,
    pub(crate) synapse_bits: f64,
}

/// What one seed produced.
#[derive(Serialize)]
pub(crate) struct SeedResult {
    pub(crate) seed: u64,
    pub(crate) agent: AgentName,
    pub(crate) episodes_run: usize,
    pub(crate) convergence: Convergence,
    pub(crate) last100_mean_return: f64,
    pub(crate) parameter_count: Option<ParameterCount>,
    pub(crate) stats_at_ma_convergence: Option<GraphSnapshot>,
    pub(crate) stats_at_last_episode: Option<GraphSnapshot>,
    /// Fixed-size networks (DDQN): the same counts at every episode.
    pub(crate) network_size: Option<FixedNetworkSize>,
    /// Set when the run stopped on an agent error; the episodes before it are all here.
    pub(crate) error: Option<String>,
    /// The error was a chip resource running out (exit code 3).
    pub(crate) resource_exhausted: bool,
    /// Which resource ran out, when one did.
    pub(crate) exhausted_resource: Option<String>,
    pub(crate) episodes: Vec<EpisodeRow>,
    #[serde(skip)]
    pub(crate) topology: Option<TopologySnapshot>,
    /// Topologies after the requested episodes (1-based), for the evolution figure.
    #[serde(skip)]
    pub(crate) snapshots: Vec<(usize, TopologySnapshot)>,
    /// Utilization summary lines at the start and at the end [chip agents].
    #[serde(skip)]
    pub(crate) utilization_start: Vec<String>,
    #[serde(skip)]
    pub(crate) utilization_end: Vec<String>,
    #[serde(skip)]
    pub(crate) core_use: Vec<CoreUse>,
    /// Wall time of the seed, kept out of the deterministic result files.
    #[serde(skip)]
    pub(crate) wall_seconds: f64,
}

fn mean_last(returns: &[f64], n: usize) -> f64 {
    let tail = &returns[returns.len().saturating_sub(n)..];
    if tail.is_empty() {
        0.0
    } else {
        tail.iter().sum::<f64>() / tail.len() as f64
    }
}

/// Passes every call through to the agent and keeps its topology after the requested episodes.
struct Snapshotting<'a, A> {
    inner: &'a mut A,
    at_episodes: &'a [usize],
    taken: Vec<(usize, TopologySnapshot)>,
}

impl<A: gym::Agent + TopologyReport> gym::Agent for Snapshotting<'_, A> {
    type Error = A::Error;
    fn begin_episode(&mut self, episode: usize, obs: &gym::Obs) -> Result<(), A::Error> {
        self.inner.begin_episode(episode, obs)
    }
    fn act(&mut self, obs: &gym::Obs) -> Result<usize, A::Error> {
        self.inner.act(obs)
    }
    fn learn(&mut self, transition: &gym::Transition) -> Result<(), A::Error> {
        self.inner.learn(transition)
    }
    fn end_episode(&mut self, episode: usize, episode_return: f64) -> Result<(), A::Error> {
        self.inner.end_episode(episode, episode_return)?;
        if self.at_episodes.contains(&(episode + 1)) {
            self.taken.push((episode + 1, self.inner.topology()));
        }
        Ok(())
    }
}

/// What a seed's run should keep besides the result files.
#[derive(Clone, Default)]
pub(crate) struct Capture {
    /// 1-based episodes after which the topology is kept.
    pub(crate) snapshot_episodes: Vec<usize>,
}

/// Runs one agent through the episodes and gathers its results. `exhausted` names the resource
/// when an agent error is a chip running out.
#[allow(clippy::too_many_arguments)]
fn collect<A: Agent + TopologyReport>(
    seed: u64,
    name: AgentName,
    agent: &mut A,
    max_steps: usize,
    run: &RunOptions,
    capture: &Capture,
    exhausted: &dyn Fn(&A::Error) -> Option<String>,
    on_episode: &mut dyn FnMut(&EpisodeRecord),
) -> SeedResult {
    let mut env = CartPole::new(max_steps);
    let mut wrapped =
        Snapshotting { inner: agent, at_episodes: &capture.snapshot_episodes, taken: Vec::new() };
    let outcome = run_episodes_observed(&mut env, &mut wrapped, run, on_episode);
    let snapshots = wrapped.taken;
    let exhausted_resource = match &outcome.error {
        Some(gym::RunError::Agent { source, .. }) => exhausted(source),
        _ => None,
    };
    let error = outcome.error.as_ref().map(|e| e.to_string());
    graph_result(
        seed,
        name,
        agent,
        &outcome.episodes,
        outcome.convergence,
        error,
        exhausted_resource,
        snapshots,
    )
}

/// A graph agent's results after its episodes (the same whether the run was resumed or not).
#[allow(clippy::too_many_arguments)]
fn graph_result<A: TopologyReport>(
    seed: u64,
    name: AgentName,
    agent: &A,
    records: &[EpisodeRecord],
    convergence: Convergence,
    error: Option<String>,
    exhausted_resource: Option<String>,
    snapshots: Vec<(usize, TopologySnapshot)>,
) -> SeedResult {
    let history = agent.stats_history();
    let returns: Vec<f64> = records.iter().map(|e| e.episode_return).collect();
    let episodes: Vec<EpisodeRow> = records
        .iter()
        .map(|e| EpisodeRow {
            episode: e.episode,
            episode_return: e.episode_return,
            steps: e.steps,
            terminated: e.terminated,
            truncated: e.truncated,
            graph: history.get(e.episode).copied(),
            chip: None,
        })
        .collect();
    SeedResult {
        seed,
        agent: name,
        episodes_run: episodes.len(),
        convergence,
        last100_mean_return: mean_last(&returns, 100),
        parameter_count: Some(agent.parameter_count()),
        stats_at_ma_convergence: agent.snapshot_at_convergence().cloned(),
        stats_at_last_episode: Some(agent.snapshot_now()),
        network_size: None,
        error,
        resource_exhausted: exhausted_resource.is_some(),
        exhausted_resource,
        episodes,
        topology: Some(agent.topology()),
        snapshots,
        utilization_start: Vec::new(),
        utilization_end: Vec::new(),
        core_use: Vec::new(),
        wall_seconds: 0.0,
    }
}

/// The chip columns and utilization of a chip agent's seed.
fn chip_extras(
    result: &mut SeedResult,
    counts: &[agents::BmuEpisodeCounts],
    utilization_start: Vec<String>,
    utilization_end: Vec<String>,
    per_core: &[compiler::BlockUtilization],
) {
    for (row, counts) in result.episodes.iter_mut().zip(counts) {
        row.chip = Some(*counts);
    }
    result.utilization_start = utilization_start;
    result.utilization_end = utilization_end;
    let fraction = |(used, max): (u64, u64)| if max == 0 { 0.0 } else { used as f64 / max as f64 };
    result.core_use = per_core
        .iter()
        .map(|b| CoreUse {
            label: b.label.clone(),
            compartments: fraction(b.compartments),
            input_axons: fraction(b.in_axons),
            output_axons: fraction(b.out_axons),
            synapse_bits: fraction(b.synapse_bits),
        })
        .collect();
}

/// [`chip_extras`] of a bmu-chip-single seed.
fn chip_single_extras(result: &mut SeedResult, agent: &BmuChipSingleAgent, utilization_start: Vec<String>) {
    chip_extras(
        result,
        agent.episode_counts(),
        utilization_start,
        agent.utilization_summary(),
        &agent.utilization(),
    );
}

/// [`chip_extras`] of a bmu-chip-per-ensemble seed.
fn per_ensemble_extras(
    result: &mut SeedResult,
    agent: &BmuChipEnsembleAgent,
    utilization_start: Vec<String>,
) {
    chip_extras(
        result,
        agent.episode_counts(),
        utilization_start,
        agent.utilization_summary(),
        &agent.utilization(),
    );
}

fn never_exhausted<E>(_: &E) -> Option<String> {
    None
}

fn per_ensemble_exhausted(e: &BmuChipEnsembleError) -> Option<String> {
    match e {
        BmuChipEnsembleError::ResourceExhausted { resource, .. } => Some(resource.to_string()),
        _ => None,
    }
}

fn chip_single_exhausted(e: &BmuChipSingleError) -> Option<String> {
    match e {
        BmuChipSingleError::ResourceExhausted { resource, .. } => Some(resource.clone()),
        _ => None,
    }
}

#[cfg(feature = "ddqn")]
fn collect_ddqn(
    seed: u64,
    options: &ddqn::DdqnOptions,
    max_steps: usize,
    run: &RunOptions,
    on_episode: &mut (dyn FnMut(&EpisodeRecord) + Send),
) -> anyhow::Result<SeedResult> {
    let mut agent = ddqn::DdqnAgent::new(seed, options)?;
    let mut env = CartPole::new(max_steps);
    let outcome = agent.pinned(|a| run_episodes_observed(&mut env, a, run, on_episode));
    let error = outcome.error.as_ref().map(|e| e.to_string());
    Ok(ddqn_result(seed, &agent, &outcome.episodes, outcome.convergence, error))
}

/// DDQN's results after its episodes (the same whether the run was resumed or not).
#[cfg(feature = "ddqn")]
fn ddqn_result(
    seed: u64,
    agent: &ddqn::DdqnAgent,
    records: &[EpisodeRecord],
    convergence: Convergence,
    error: Option<String>,
) -> SeedResult {
    let size = agent.network_size().clone();
    let returns: Vec<f64> = records.iter().map(|e| e.episode_return).collect();
    let episodes: Vec<EpisodeRow> = records
        .iter()
        .map(|e| EpisodeRow {
            episode: e.episode,
            episode_return: e.episode_return,
            steps: e.steps,
            terminated: e.terminated,
            truncated: e.truncated,
            graph: None,
            chip: None,
        })
        .collect();
    SeedResult {
        seed,
        agent: AgentName::Ddqn,
        episodes_run: episodes.len(),
        convergence,
        last100_mean_return: mean_last(&returns, 100),
        parameter_count: Some(ParameterCount {
            q_values: size.trainable_parameters,
            q_values_meaning: format!(
                "trainable numbers: {} weights + {} biases of the {:?} MLP",
                size.weights, size.biases, size.layer_widths
            ),
            parameters: size.paper_parameters,
            parameters_meaning: "paper convention: neurons x fan-in = connection weights (biases excluded)"
                .to_owned(),
        }),
        stats_at_ma_convergence: None,
        stats_at_last_episode: None,
        network_size: Some(FixedNetworkSize {
            neurons: size.neurons,
            avg_fanin: size.avg_fanin,
            parameters: size.paper_parameters,
            trainable_parameters: size.trainable_parameters,
        }),
        error,
        resource_exhausted: false,
        exhausted_resource: None,
        episodes,
        topology: None,
        snapshots: Vec::new(),
        utilization_start: Vec::new(),
        utilization_end: Vec::new(),
        core_use: Vec::new(),
        wall_seconds: 0.0,
    }
}

/// Trains one seed of one configured agent.
#[allow(clippy::too_many_arguments)]
pub(crate) fn train_seed(
    seed: u64,
    name: AgentName,
    config: &AgentConfig,
    chip_spec: &chip::BoardSpec,
    max_steps: usize,
    run: &RunOptions,
    capture: &Capture,
    on_episode: &mut (dyn FnMut(&EpisodeRecord) + Send),
) -> anyhow::Result<SeedResult> {
    let started = std::time::Instant::now();
    let run = RunOptions { seed, ..run.clone() };
    let mut result = match config {
        AgentConfig::SynapticQ(options) => {
            let mut agent = SynapticQAgent::new(options.clone(), seed)?;
            collect(seed, name, &mut agent, max_steps, &run, capture, &never_exhausted, on_episode)
        }
        AgentConfig::QTable(options) => {
            let mut agent = QTableAgent::new(options.clone(), seed)?;
            collect(seed, name, &mut agent, max_steps, &run, capture, &never_exhausted, on_episode)
        }
        AgentConfig::BmuFloat(options) => {
            let mut agent = BmuFloatAgent::new(options.clone(), seed)?;
            collect(seed, name, &mut agent, max_steps, &run, capture, &never_exhausted, on_episode)
        }
        AgentConfig::BmuChipSingle(options) => {
            let mut agent = BmuChipSingleAgent::new(options.clone(), chip_spec, seed)?;
            let utilization_start = agent.utilization_summary();
            let mut result =
                collect(seed, name, &mut agent, max_steps, &run, capture, &chip_single_exhausted, on_episode);
            chip_single_extras(&mut result, &agent, utilization_start);
            result
        }
        AgentConfig::BmuChipPerEnsemble(options) => {
            let mut agent = BmuChipEnsembleAgent::new(per_ensemble_options(options, chip_spec, seed))?;
            let utilization_start = agent.utilization_summary();
            let mut result = collect(
                seed,
                name,
                &mut agent,
                max_steps,
                &run,
                capture,
                &per_ensemble_exhausted,
                on_episode,
            );
            per_ensemble_extras(&mut result, &agent, utilization_start);
            result
        }
        #[cfg(feature = "ddqn")]
        AgentConfig::Ddqn(options) => collect_ddqn(seed, options, max_steps, &run, on_episode)?,
    };
    result.wall_seconds = started.elapsed().as_secs_f64();
    Ok(result)
}

pub(crate) fn json_bytes<T: Serialize>(value: &T) -> anyhow::Result<Vec<u8>> {
    let mut bytes = serde_json::to_vec_pretty(value).context("cannot encode results as JSON")?;
    bytes.push(b'\n');
    Ok(bytes)
}

/// A CSV field: numbers as they print, absent values empty.
fn opt<T: std::fmt::Display>(v: Option<T>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

fn episodes_csv(result: &SeedResult) -> String {
    let mut out = String::from(
        "episode,return,steps,terminated,truncated,neurons,q_params,synapse_edges,neuron_edges,\
         avg_fanin,avg_fanin_syn,max_indeg,max_degree,max_undirected_degree,self_loops,parameters\n",
    );
    for row in &result.episodes {
        out.push_str(&format!(
            "{},{},{},{},{}",
            row.episode, row.episode_return, row.steps, row.terminated, row.truncated
        ));
        match &row.graph {
            Some(g) => out.push_str(&format!(
                ",{},{},{},{},{},{},{},{},{},{},{}\n",
                g.neurons,
                g.q_params,
                g.synapse_edges,
                g.neuron_edges,
                g.avg_fanin,
                g.avg_fanin_syn,
                g.max_indeg,
                g.max_degree,
                g.max_undirected_degree,
                g.self_loops,
                g.parameters
            )),
            None => out.push_str(",,,,,,,,,,,\n"),
        }
    }
    out
}

pub(crate) fn export_graph(result: &SeedResult) -> Option<report::ExportGraph> {
    let topology = result.topology.as_ref()?;
    Some(report::ExportGraph {
        description: format!(
            "bmu {} {}, seed {}, after {} episodes",
            env!("CARGO_PKG_VERSION"),
            result.agent.cli_name(),
            result.seed,
            result.episodes_run
        ),
        nodes: topology
            .nodes
            .iter()
            .map(|n| report::ExportNode {
                label: n.label.clone(),
                in_degree: n.in_degree,
                out_degree: n.out_degree,
                visits: n.visits,
                value: n.value,
            })
            .collect(),
        edges: topology
            .edges
            .iter()
            .map(|e| report::ExportEdge {
                source: e.source,
                target: e.target,
                action: e.action,
                q: e.q,
                gate_open: e.gate_open,
            })
            .collect(),
    })
}

pub(crate) fn write_seed(out: &Path, result: &SeedResult) -> anyhow::Result<()> {
    let dir = out.join(format!("seed-{}", result.seed));
    write_atomic(&dir.join("episodes.json"), &json_bytes(result)?)?;
    write_atomic(&dir.join("episodes.csv"), episodes_csv(result).as_bytes())?;
    if let Some(graph) = export_graph(result) {
        write_atomic(&dir.join("graph.gexf"), report::to_gexf(&graph).as_bytes())?;
        write_atomic(&dir.join("graph.dot"), report::to_dot(&graph).as_bytes())?;
    }
    Ok(())
}

/// Mean and sample standard deviation (n - 1; 0 for a single value) over some seeds.
#[derive(Serialize, Clone, Copy)]
struct MeanStd {
    n: usize,
    mean: Option<f64>,
    std: Option<f64>,
}

fn mean_std(values: &[f64]) -> MeanStd {
    let n = values.len();
    if n == 0 {
        return MeanStd { n, mean: None, std: None };
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let var =
        if n > 1 { values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64 } else { 0.0 };
    MeanStd { n, mean: Some(mean), std: Some(var.sqrt()) }
}

#[derive(Serialize)]
struct RuleSummary {
    converged: usize,
    of: usize,
    /// Over the converged seeds only.
    episodes_to_converge: MeanStd,
}

#[derive(Serialize)]
struct GraphSummary {
    neurons: MeanStd,
    avg_fanin: MeanStd,
    parameters: MeanStd,
    q_params: MeanStd,
}

fn graph_summary<'a>(snapshots: impl Iterator<Item = &'a GraphSnapshot> + Clone) -> GraphSummary {
    let field =
        |f: fn(&GraphStats) -> f64| mean_std(&snapshots.clone().map(|s| f(&s.stats)).collect::<Vec<_>>());
    GraphSummary {
        neurons: field(|s| s.neurons as f64),
        avg_fanin: field(|s| s.avg_fanin),
        parameters: field(|s| s.parameters as f64),
        q_params: field(|s| s.q_params as f64),
    }
}

#[derive(Serialize)]
struct SeedLine {
    seed: u64,
    episodes_run: usize,
    streak_episode: Option<usize>,
    ma_episode: Option<usize>,
    last100_mean_return: f64,
    neurons_at_ma: Option<usize>,
    avg_fanin_at_ma: Option<f64>,
    parameters_at_ma: Option<usize>,
    neurons_final: Option<usize>,
    avg_fanin_final: Option<f64>,
    parameters_final: Option<usize>,
    error: Option<String>,
}

#[derive(Serialize)]
pub(crate) struct Summary {
    bmu_version: &'static str,
    agent: AgentName,
    seeds: usize,
    episodes: usize,
    streak_rule: RuleSummary,
    ma_rule: RuleSummary,
    last100_mean_return: MeanStd,
    at_ma_convergence: GraphSummary,
    at_last_episode: GraphSummary,
    /// Fixed-size networks (DDQN): neurons, fan-in and parameters at every episode.
    network_size: Option<FixedNetworkSize>,
    /// The labelled model-size figures of the first seed (constant across seeds for the Q-table;
    /// for graph agents see `at_last_episode`).
    parameter_count_first_seed: Option<ParameterCount>,
    failed_seeds: usize,
    per_seed: Vec<SeedLine>,
}

fn rule_summary(results: &[SeedResult], rule: ConvergenceRule) -> RuleSummary {
    let episodes: Vec<f64> =
        results.iter().filter_map(|r| r.convergence.episode(rule)).map(|e| e as f64).collect();
    RuleSummary { converged: episodes.len(), of: results.len(), episodes_to_converge: mean_std(&episodes) }
}

pub(crate) fn summarize(agent: AgentName, episodes: usize, results: &[SeedResult]) -> Summary {
    let last100: Vec<f64> = results.iter().map(|r| r.last100_mean_return).collect();
    Summary {
        bmu_version: env!("CARGO_PKG_VERSION"),
        agent,
        seeds: results.len(),
        episodes,
        network_size: results.first().and_then(|r| r.network_size),
        streak_rule: rule_summary(results, ConvergenceRule::Streak),
        ma_rule: rule_summary(results, ConvergenceRule::MovingAverage),
        last100_mean_return: mean_std(&last100),
        at_ma_convergence: graph_summary(results.iter().filter_map(|r| r.stats_at_ma_convergence.as_ref())),
        at_last_episode: graph_summary(results.iter().filter_map(|r| r.stats_at_last_episode.as_ref())),
        parameter_count_first_seed: results.first().and_then(|r| r.parameter_count.clone()),
        failed_seeds: results.iter().filter(|r| r.error.is_some()).count(),
        per_seed: results
            .iter()
            .map(|r| {
                let at = |s: &Option<GraphSnapshot>| s.as_ref().map(|s| s.stats);
                let (ma, last) = (at(&r.stats_at_ma_convergence), at(&r.stats_at_last_episode));
                SeedLine {
                    seed: r.seed,
                    episodes_run: r.episodes_run,
                    streak_episode: r.convergence.streak_episode,
                    ma_episode: r.convergence.ma_episode,
                    last100_mean_return: r.last100_mean_return,
                    neurons_at_ma: ma.map(|s| s.neurons),
                    avg_fanin_at_ma: ma.map(|s| s.avg_fanin),
                    parameters_at_ma: ma.map(|s| s.parameters),
                    neurons_final: last.map(|s| s.neurons),
                    avg_fanin_final: last.map(|s| s.avg_fanin),
                    parameters_final: last.map(|s| s.parameters),
                    error: r.error.clone(),
                }
            })
            .collect(),
    }
}

pub(crate) fn summary_csv(summary: &Summary) -> String {
    let mut out = String::from(
        "seed,episodes_run,streak_episode,ma_episode,last100_mean_return,neurons_at_ma,avg_fanin_at_ma,\
         parameters_at_ma,neurons_final,avg_fanin_final,parameters_final,error\n",
    );
    for s in &summary.per_seed {
        let error = s.error.as_deref().unwrap_or("").replace(['"', '\n'], " ");
        out.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},\"{}\"\n",
            s.seed,
            s.episodes_run,
            opt(s.streak_episode),
            opt(s.ma_episode),
            s.last100_mean_return,
            opt(s.neurons_at_ma),
            opt(s.avg_fanin_at_ma),
            opt(s.parameters_at_ma),
            opt(s.neurons_final),
            opt(s.avg_fanin_final),
            opt(s.parameters_final),
            error
        ));
    }
    for (row, pick) in [("mean", 0usize), ("std", 1)] {
        let v = |m: MeanStd| opt(if pick == 0 { m.mean } else { m.std });
        let (ma, last) = (&summary.at_ma_convergence, &summary.at_last_episode);
        out.push_str(&format!(
            "{row},,,{},{},{},{},{},{},{},{},\n",
            v(summary.ma_rule.episodes_to_converge),
            v(summary.last100_mean_return),
            v(ma.neurons),
            v(ma.avg_fanin),
            v(ma.parameters),
            v(last.neurons),
            v(last.avg_fanin),
            v(last.parameters)
        ));
    }
    out
}

fn print_summary(summary: &Summary) {
    let f = |m: MeanStd| match (m.mean, m.std) {
        (Some(mean), Some(std)) => format!("{mean:.1} ± {std:.1}"),
        _ => "-".to_owned(),
    };
    let g = |m: MeanStd| match (m.mean, m.std) {
        (Some(mean), Some(std)) => format!("{mean:.3} ± {std:.3}"),
        _ => "-".to_owned(),
    };
    println!(
        "agent {} over {} seeds, {} episodes",
        summary.agent.cli_name(),
        summary.seeds,
        summary.episodes
    );
    for (name, rule) in [
        ("paper streak (20 x >= 200)", &summary.streak_rule),
        ("moving average (20-ep mean >= 200)", &summary.ma_rule),
    ] {
        println!(
            "  {name}: {}/{} converged, episodes {}",
            rule.converged,
            rule.of,
            f(rule.episodes_to_converge)
        );
    }
    println!("  last-100 mean return: {}", f(summary.last100_mean_return));
    for (name, graph) in
        [("at MA convergence", &summary.at_ma_convergence), ("at last episode", &summary.at_last_episode)]
    {
        println!(
            "  {name}: neurons {}, avg fan-in {}, parameters {} (n = {})",
            f(graph.neurons),
            g(graph.avg_fanin),
            f(graph.parameters),
            graph.neurons.n
        );
    }
    if let Some(n) = &summary.network_size {
        println!(
            "  network: {} neurons, avg fan-in {:.2}, {} parameters (paper convention: weights), {} trainable",
            n.neurons, n.avg_fanin, n.parameters, n.trainable_parameters
        );
    }
    if let Some(p) = &summary.parameter_count_first_seed {
        println!(
            "  seed {}: Q values {} ({}); parameters {} ({})",
            summary.per_seed[0].seed, p.q_values, p.q_values_meaning, p.parameters, p.parameters_meaning
        );
    }
}

/// Writes DIR/utilization.{txt,json}: per seed the summary lines at the start and at the end.
pub(crate) fn write_utilization(out: &Path, results: &[SeedResult]) -> anyhow::Result<()> {
    #[derive(Serialize)]
    struct SeedUtilization<'a> {
        seed: u64,
        start: &'a [String],
        end: &'a [String],
        cores_at_end: &'a [CoreUse],
    }
    let mut text = String::new();
    for r in results {
        text.push_str(&format!("seed {} at the start:\n", r.seed));
        for line in &r.utilization_start {
            text.push_str(&format!("  {line}\n"));
        }
        text.push_str(&format!("seed {} at the end ({} episodes):\n", r.seed, r.episodes_run));
        for line in &r.utilization_end {
            text.push_str(&format!("  {line}\n"));
        }
    }
    let json: Vec<SeedUtilization> = results
        .iter()
        .map(|r| SeedUtilization {
            seed: r.seed,
            start: &r.utilization_start,
            end: &r.utilization_end,
            cores_at_end: &r.core_use,
        })
        .collect();
    write_atomic(&out.join("utilization.txt"), text.as_bytes())?;
    write_atomic(&out.join("utilization.json"), &json_bytes(&json)?)
}

/// The most episodes one run may ask for: per-episode results are kept in memory, so the count is
/// checked before anything is allocated.
pub(crate) const MAX_EPISODES: usize = 10_000_000;

pub fn run(args: Args) -> anyhow::Result<Done> {
    if let Some(dir) = &args.resume {
        return resume(dir);
    }
    let agent = args.agent.ok_or_else(|| anyhow::anyhow!("--agent is required (or --resume DIR)"))?;
    let out = args.out.clone().ok_or_else(|| anyhow::anyhow!("--out is required (or --resume DIR)"))?;
    let arguments = TrainArguments::from_args(&args, agent);
    let chip_spec = load_chip(args.chip.as_deref())?;
    execute(&arguments, &out, chip_spec, false)
}

/// The run options every seed shares.
fn run_options(arguments: &TrainArguments) -> RunOptions {
    RunOptions {
        episodes: arguments.episodes,
        seed: 0,
        shaping: RewardShaping::default(),
        criteria: ConvergenceCriteria::default(),
        stop_at_convergence: arguments.stop_at_convergence.then_some(ConvergenceRule::MovingAverage),
    }
}

/// The bytes of DIR/run.ron for a run.
fn run_record_text(
    arguments: &TrainArguments,
    config: &AgentConfig,
    out: &Path,
    chip_spec: &chip::BoardSpec,
) -> anyhow::Result<String> {
    let run = run_options(arguments);
    let record = RunRecord {
        bmu_version: env!("CARGO_PKG_VERSION"),
        command: "train",
        agent: arguments.agent,
        master_seeds: arguments.seeds,
        episodes: arguments.episodes,
        max_steps: arguments.max_steps,
        threads: arguments.threads,
        out: out.to_path_buf(),
        stop_at_convergence: run.stop_at_convergence,
        shaping: run.shaping,
        criteria: run.criteria,
        agent_options: config.clone(),
        chip_spec: chip_spec.clone(),
        arguments: arguments.clone(),
    };
    let ron_text = ron::ser::to_string_pretty(&record, ron::ser::PrettyConfig::default())
        .context("cannot encode run.ron")?;
    Ok(format!("{ron_text}\n"))
}

/// `bmu train --resume DIR`.
fn resume(dir: &Path) -> anyhow::Result<Done> {
    let path = dir.join("run.ron");
    let text =
        std::fs::read_to_string(&path).map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))?;
    let head: RunRecordHead = ron::from_str(&text).map_err(|e| {
        anyhow::anyhow!("{}:{}:{}: {}", path.display(), e.span.start.line, e.span.start.col, e.code)
    })?;
    if head.command != "train" {
        anyhow::bail!("{}: records a `{}` run; only `train` runs resume", path.display(), head.command);
    }
    if head.bmu_version != env!("CARGO_PKG_VERSION") {
        anyhow::bail!(
            "{}: written by bmu {}, this is bmu {}; resume it with that version",
            path.display(),
            head.bmu_version,
            env!("CARGO_PKG_VERSION")
        );
    }
    let config = AgentConfig::from_args(&head.arguments).with_context(|| format!("{}", path.display()))?;
    let expected = run_record_text(&head.arguments, &config, &head.out, &head.chip_spec)?;
    if expected != text {
        let line = expected
            .lines()
            .zip(text.lines())
            .position(|(a, b)| a != b)
            .map_or_else(|| expected.lines().count().min(text.lines().count()) + 1, |i| i + 1);
        anyhow::bail!(
            "{}:{line}: differs from the run its `arguments` describe (edited by hand?); \
             run.ron is a record, change options with a new `bmu train` instead",
            path.display()
        );
    }
    if dir.join("summary.json").exists() {
        eprintln!("{}: this run is finished; nothing to do", dir.display());
        return Ok(Done::Ok);
    }
    execute(&head.arguments, dir, head.chip_spec, true)
}

fn execute(
    arguments: &TrainArguments,
    out: &Path,
    chip_spec: chip::BoardSpec,
    resuming: bool,
) -> anyhow::Result<Done> {
    let config = AgentConfig::from_args(arguments)?;
    if arguments.episodes == 0 || arguments.episodes > MAX_EPISODES {
        anyhow::bail!("--episodes must be in 1..={MAX_EPISODES}, got {}", arguments.episodes);
    }
    if arguments.max_steps == 0 {
        anyhow::bail!("--max-steps must be at least 1");
    }
    if arguments.seeds.end <= arguments.seeds.start {
        anyhow::bail!("the seed range {}..{} is empty", arguments.seeds.start, arguments.seeds.end);
    }
    if let Some(every) = arguments.checkpoint_every {
        if every == 0 {
            anyhow::bail!("--checkpoint-every must be at least 1");
        }
        if !checkpointable(arguments.agent) {
            anyhow::bail!(
                "--checkpoint-every: --agent {} cannot save its training state yet (available for {})",
                arguments.agent.cli_name(),
                CHECKPOINT_AGENTS
            );
        }
    }
    // Refuse bad options before anything is written.
    config.check(&chip_spec)?;
    let run = run_options(arguments);
    let record_text = run_record_text(arguments, &config, out, &chip_spec)?;
    if resuming {
        remove_torn_writes(out);
        for seed in arguments.seeds.start..arguments.seeds.end {
            remove_torn_writes(&out.join(format!("seed-{seed}")));
        }
    }
    if !resuming {
        std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
        // A new run in an old folder: results and checkpoints of the old run must not be taken for
        // this one's by a later --resume.
        for stale in ["summary.json", "summary.csv"] {
            let p = out.join(stale);
            if p.exists() {
                std::fs::remove_file(&p).with_context(|| format!("cannot remove {}", p.display()))?;
            }
        }
        let checkpoints = out.join(CHECKPOINT_DIR);
        if checkpoints.exists() {
            std::fs::remove_dir_all(&checkpoints)
                .with_context(|| format!("cannot remove the old checkpoints in {}", checkpoints.display()))?;
        }
        write_atomic(&out.join("run.ron"), record_text.as_bytes())?;
    }

    let is_chip = matches!(config, AgentConfig::BmuChipSingle(_) | AgentConfig::BmuChipPerEnsemble(_));
    if is_chip && !arguments.json {
        // Every seed starts from the same layout; show it once.
        let lines = match &config {
            AgentConfig::BmuChipSingle(o) => {
                BmuChipSingleAgent::new(o.clone(), &chip_spec, arguments.seeds.start)?.utilization_summary()
            }
            AgentConfig::BmuChipPerEnsemble(o) => {
                BmuChipEnsembleAgent::new(per_ensemble_options(o, &chip_spec, arguments.seeds.start))?
                    .utilization_summary()
            }
            _ => Vec::new(),
        };
        println!("utilization at the start:");
        for line in lines {
            println!("  {line}");
        }
    }

    let pool = thread_pool(arguments.threads)?;
    let n_seeds =
        crate::common::Seeds { start: arguments.seeds.start, end: arguments.seeds.end }.len() as u64;
    let bar = progress_bar(
        n_seeds.saturating_mul(arguments.episodes as u64),
        arguments.quiet,
        arguments.agent.cli_name(),
    );
    let started = std::time::Instant::now();
    let seeds: Vec<u64> = (arguments.seeds.start..arguments.seeds.end).collect();
    let capture = Capture::default();
    let results: Vec<anyhow::Result<SeedResult>> = pool.install(|| {
        use rayon::prelude::*;
        seeds
            .par_iter()
            .map(|&seed| {
                let mut tick = |_: &EpisodeRecord| bar.inc(1);
                let result = match arguments.checkpoint_every {
                    Some(every) => {
                        let checkpointer = Checkpointer { dir: seed_checkpoint_dir(out, seed), every };
                        let saved = if resuming {
                            newest_checkpoint(&checkpointer.dir, seed, arguments.agent)?
                        } else {
                            None
                        };
                        if let Some(cp) = &saved {
                            bar.inc(cp.records.len() as u64);
                        }
                        train_seed_resumable(
                            seed,
                            arguments.agent,
                            &config,
                            &chip_spec,
                            arguments.max_steps,
                            &run,
                            &checkpointer,
                            saved,
                            &mut tick,
                        )?
                    }
                    None => train_seed(
                        seed,
                        arguments.agent,
                        &config,
                        &chip_spec,
                        arguments.max_steps,
                        &run,
                        &capture,
                        &mut tick,
                    )?,
                };
                // Stopped early (convergence or error): account for the episodes never run.
                bar.inc(arguments.episodes.saturating_sub(result.episodes_run) as u64);
                write_seed(out, &result)?;
                Ok(result)
            })
            .collect()
    });
    bar.finish_and_clear();
    let results = results.into_iter().collect::<anyhow::Result<Vec<_>>>()?;
    let summary = summarize(arguments.agent, arguments.episodes, &results);
    if is_chip {
        write_utilization(out, &results)?;
    }
    write_atomic(&out.join("summary.csv"), summary_csv(&summary).as_bytes())?;
    // Last: its presence marks the run as finished for --resume.
    write_atomic(&out.join("summary.json"), &json_bytes(&summary)?)?;
    if arguments.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_summary(&summary);
        if is_chip {
            for r in &results {
                println!("utilization at the end, seed {} ({} episodes):", r.seed, r.episodes_run);
                for line in &r.utilization_end {
                    println!("  {line}");
                }
            }
        }
        if !arguments.quiet {
            let steps: usize = results.iter().flat_map(|r| &r.episodes).map(|e| e.steps).sum();
            eprintln!("{} environment steps in {:.2} s", steps, started.elapsed().as_secs_f64());
        }
    }
    for r in &results {
        if let Some(e) = &r.error {
            eprintln!("error: seed {}: {e}", r.seed);
        }
    }
    Ok(if results.iter().any(|r| r.resource_exhausted) {
        Done::ResourceExhausted
    } else if summary.failed_seeds > 0 {
        Done::Failed
    } else {
        Done::Ok
    })
}

// ---- Checkpoints ---------------------------------------------------------------------------------

/// Under DIR: one folder per seed, `seed-<n>/episode-<k>.snap` after k finished episodes.
const CHECKPOINT_DIR: &str = "checkpoints";
/// The payload kind of a training checkpoint in chip's snapshot frame (magic, version, checksum).
const CHECKPOINT_KIND: [u8; 4] = *b"TRNS";
/// Checkpoints kept per seed: the newest, and an older one to fall back on if it is damaged.
const CHECKPOINTS_KEPT: usize = 2;
const CHECKPOINT_AGENTS: &str = AVAILABLE_AGENTS;

fn checkpointable(agent: AgentName) -> bool {
    match agent {
        AgentName::SynapticQ
        | AgentName::QTable
        | AgentName::BmuFloat
        | AgentName::BmuChipPerEnsemble
        | AgentName::BmuChipSingle => true,
        // Without the feature there is no DDQN to train at all (refused before this is asked).
        AgentName::Ddqn => cfg!(feature = "ddqn"),
    }
}

fn seed_checkpoint_dir(out: &Path, seed: u64) -> PathBuf {
    out.join(CHECKPOINT_DIR).join(format!("seed-{seed}"))
}

/// The agent part of a checkpoint, borrowed for writing ([`AgentStateIn`] reads the same encoding).
#[derive(Serialize)]
#[allow(clippy::large_enum_variant)] // built once per checkpoint, right before it is written
enum AgentStateOut<'a> {
    SynapticQ {
        agent: &'a SynapticQAgent,
        /// Values drawn so far from the Q-init stream (`derive_seed(seed, SEED_PURPOSE_Q_INIT)`).
        q_init_draws: u64,
    },
    QTable {
        agent: &'a QTableAgent,
    },
    /// The encoder-init stream is not saved: its position is the agent's
    /// `encoder_values_drawn()`, replayed on resume.
    BmuFloat {
        agent: &'a BmuFloatAgent,
    },
    /// The running board (a board snapshot payload) and the compiler's accounts (`compiler::Live`).
    BmuChipPerEnsemble {
        agent: &'a BmuChipEnsembleAgent,
    },
    BmuChipSingle {
        agent: &'a BmuChipSingleAgent,
    },
    #[cfg(feature = "ddqn")]
    Ddqn {
        agent: ddqn::DdqnSnapshot,
    },
}

#[derive(Deserialize)]
enum AgentStateIn {
    SynapticQ {
        agent: SynapticQAgent,
        q_init_draws: u64,
    },
    QTable {
        agent: QTableAgent,
    },
    BmuFloat {
        agent: Box<BmuFloatAgent>,
    },
    BmuChipPerEnsemble {
        agent: Box<BmuChipEnsembleAgent>,
    },
    BmuChipSingle {
        agent: Box<BmuChipSingleAgent>,
    },
    #[cfg(feature = "ddqn")]
    Ddqn {
        agent: ddqn::DdqnSnapshot,
    },
}

/// One seed between two episodes: what it has done and what it needs to go on.
struct Progress {
    records: Vec<EpisodeRecord>,
    tracker: ConvergenceTracker,
    env: CartPole,
    finished: bool,
    error: Option<String>,
    exhausted_resource: Option<String>,
    utilization_start: Vec<String>,
}

impl Progress {
    fn fresh(run: &RunOptions, max_steps: usize, utilization_start: Vec<String>) -> Self {
        Progress {
            records: Vec::new(),
            tracker: ConvergenceTracker::new(run.criteria),
            env: CartPole::new(max_steps),
            finished: false,
            error: None,
            exhausted_resource: None,
            utilization_start,
        }
    }
}

/// A seed's checkpoint, as written.
#[derive(Serialize)]
struct CheckpointOut<'a> {
    bmu_version: &'static str,
    agent_name: AgentName,
    seed: u64,
    /// The seed's run is over (all episodes, convergence or an agent error): resume only rebuilds
    /// its results.
    finished: bool,
    error: &'a Option<String>,
    exhausted_resource: &'a Option<String>,
    records: &'a [EpisodeRecord],
    tracker: &'a ConvergenceTracker,
    /// The environment, with its initial-state RNG where the next episode's reset draws from.
    env: &'a CartPole,
    utilization_start: &'a [String],
    agent: AgentStateOut<'a>,
}

/// A seed's checkpoint, as read back.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CheckpointIn {
    bmu_version: String,
    agent_name: AgentName,
    seed: u64,
    finished: bool,
    error: Option<String>,
    exhausted_resource: Option<String>,
    records: Vec<EpisodeRecord>,
    tracker: ConvergenceTracker,
    env: CartPole,
    utilization_start: Vec<String>,
    agent: AgentStateIn,
    /// Where it was read from (not in the file).
    #[serde(skip)]
    path: PathBuf,
}

impl CheckpointIn {
    fn split(self) -> (Progress, AgentStateIn, PathBuf) {
        let progress = Progress {
            records: self.records,
            tracker: self.tracker,
            env: self.env,
            finished: self.finished,
            error: self.error,
            exhausted_resource: self.exhausted_resource,
            utilization_start: self.utilization_start,
        };
        (progress, self.agent, self.path)
    }
}

struct Checkpointer {
    dir: PathBuf,
    every: usize,
}

/// The checkpoint files of a seed, newest first.
fn checkpoint_files(dir: &Path) -> anyhow::Result<Vec<(usize, PathBuf)>> {
    let mut files = Vec::new();
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(files),
        Err(e) => anyhow::bail!("cannot list {}: {e}", dir.display()),
    };
    for entry in entries {
        let entry = entry.with_context(|| format!("cannot list {}", dir.display()))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let number = name.strip_prefix("episode-").and_then(|n| n.strip_suffix(".snap"));
        if let Some(k) = number.and_then(|n| n.parse::<usize>().ok()) {
            files.push((k, entry.path()));
        }
    }
    files.sort_by_key(|f| std::cmp::Reverse(f.0));
    Ok(files)
}

impl Checkpointer {
    fn write(
        &self,
        seed: u64,
        name: AgentName,
        progress: &Progress,
        agent: AgentStateOut<'_>,
    ) -> anyhow::Result<()> {
        let checkpoint = CheckpointOut {
            bmu_version: env!("CARGO_PKG_VERSION"),
            agent_name: name,
            seed,
            finished: progress.finished,
            error: &progress.error,
            exhausted_resource: &progress.exhausted_resource,
            records: &progress.records,
            tracker: &progress.tracker,
            env: &progress.env,
            utilization_start: &progress.utilization_start,
            agent,
        };
        let payload = serde_json::to_vec(&checkpoint).context("cannot encode a checkpoint")?;
        let bytes = chip::encode_frame(CHECKPOINT_KIND, &payload);
        let path = self.dir.join(format!("episode-{:08}.snap", progress.records.len()));
        write_atomic(&path, &bytes)?;
        for (_, old) in checkpoint_files(&self.dir)?.into_iter().skip(CHECKPOINTS_KEPT) {
            std::fs::remove_file(&old).with_context(|| format!("cannot remove {}", old.display()))?;
        }
        Ok(())
    }
}

fn read_checkpoint(path: &Path, seed: u64, name: AgentName) -> anyhow::Result<CheckpointIn> {
    let bytes = std::fs::read(path).map_err(|e| anyhow::anyhow!("cannot read: {e}"))?;
    let payload = chip::decode_frame(&bytes, CHECKPOINT_KIND)?;
    let mut cp: CheckpointIn =
        serde_json::from_slice(payload).map_err(|e| anyhow::anyhow!("does not decode: {e}"))?;
    cp.path = path.to_path_buf();
    if cp.bmu_version != env!("CARGO_PKG_VERSION") {
        anyhow::bail!("written by bmu {}, this is bmu {}", cp.bmu_version, env!("CARGO_PKG_VERSION"));
    }
    if cp.seed != seed || cp.agent_name != name {
        anyhow::bail!(
            "holds seed {} of {}, expected seed {seed} of {}",
            cp.seed,
            cp.agent_name.cli_name(),
            name.cli_name()
        );
    }
    if cp.records.iter().enumerate().any(|(i, r)| r.episode != i) {
        anyhow::bail!("its episodes are not numbered 0, 1, 2, ...");
    }
    if !cp.finished && cp.error.is_some() {
        anyhow::bail!("records an error but not the end of the run");
    }
    // The parts a decoder cannot check alone: the graph's indices into itself first (the agents'
    // checks index by it), then the agent's own into its graph, board or simulators.
    let graph = match &cp.agent {
        AgentStateIn::SynapticQ { agent, .. } => Some(agent.graph()),
        AgentStateIn::QTable { agent } => Some(agent.graph()),
        AgentStateIn::BmuFloat { agent } => Some(agent.graph()),
        AgentStateIn::BmuChipPerEnsemble { agent } => Some(agent.graph()),
        AgentStateIn::BmuChipSingle { agent } => Some(agent.graph()),
        #[cfg(feature = "ddqn")]
        AgentStateIn::Ddqn { .. } => None,
    };
    if let Some(graph) = graph {
        graph
            .check_restored(cp.records.len())
            .map_err(|e| anyhow::anyhow!("its graph is inconsistent: {e}"))?;
    }
    match &cp.agent {
        AgentStateIn::SynapticQ { agent, .. } => agent.check_restored()?,
        AgentStateIn::QTable { agent } => agent.check_restored()?,
        AgentStateIn::BmuFloat { agent } => agent.check_restored()?,
        AgentStateIn::BmuChipPerEnsemble { agent } => agent.check_restored()?,
        AgentStateIn::BmuChipSingle { agent } => agent.check_restored()?,
        #[cfg(feature = "ddqn")]
        AgentStateIn::Ddqn { .. } => {}
    }
    Ok(cp)
}

/// The newest checkpoint of a seed that reads back; older ones are tried when the newest is
/// damaged (said on stderr). `None` when the seed has none. When every checkpoint is damaged the
/// resume stops with the newest one's error rather than silently start the seed over.
fn newest_checkpoint(dir: &Path, seed: u64, name: AgentName) -> anyhow::Result<Option<CheckpointIn>> {
    remove_torn_writes(dir);
    let mut first_damage: Option<anyhow::Error> = None;
    for (_, path) in checkpoint_files(dir)? {
        match read_checkpoint(&path, seed, name) {
            Ok(cp) => {
                if first_damage.is_some() {
                    eprintln!("warning: seed {seed}: resuming from the older {}", path.display());
                }
                return Ok(Some(cp));
            }
            Err(e) => {
                let e = anyhow::anyhow!("{}: {e:#}", path.display());
                eprintln!("warning: damaged checkpoint {e:#}");
                first_damage.get_or_insert(e);
            }
        }
    }
    match first_damage {
        None => Ok(None),
        Some(e) => Err(e.context(format!(
            "seed {seed} has no readable checkpoint; delete {} to train it again from scratch",
            dir.display()
        ))),
    }
}

/// Removes the temporary files of writes a killed run never renamed into place (only one process
/// works in a run folder, so any such file is dead). Best effort: a file left behind
/// is ignored anyway.
fn remove_torn_writes(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        // write_atomic's temporary names: `.<file>.tmp-<pid>`.
        if name.starts_with('.') && name.contains(".tmp-") && entry.path().is_file() {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// A Q-init stream that counts its draws, so that a checkpoint can store where it is.
struct CountingQInit {
    inner: PcgQInit,
    draws: Arc<AtomicU64>,
}

impl QInitSource for CountingQInit {
    fn next_value(&mut self) -> Option<f64> {
        let v = self.inner.next_value();
        if v.is_some() {
            self.draws.fetch_add(1, Ordering::Relaxed);
        }
        v
    }
}

/// Runs one span of episodes of an agent ([`plain_span`], or for DDQN on its own thread pool).
type SpanRunner<A> = fn(
    &mut A,
    &mut Progress,
    &RunOptions,
    std::ops::Range<usize>,
    &mut (dyn FnMut(&EpisodeRecord) + Send),
) -> SpanEnd<<A as Agent>::Error>;

/// What every agent kind's resumable run shares: the seed, where it saves, who hears of episodes,
/// and the checkpoint it continues from (taken by the one [`SeedRun::train`] call).
struct SeedRun<'r> {
    seed: u64,
    name: AgentName,
    run: &'r RunOptions,
    max_steps: usize,
    checkpointer: &'r Checkpointer,
    /// The checkpoint's progress and agent state, and its file (which refusals name).
    saved: Option<(Progress, AgentStateIn, PathBuf)>,
    on_episode: &'r mut (dyn FnMut(&EpisodeRecord) + Send),
}

impl SeedRun<'_> {
    /// Starts the agent (`new`: the agent and its start-of-run utilization lines) or takes it out
    /// of the checkpoint (`restore`, which refuses another agent kind's state with [`mismatch`]), then runs
    /// spans of `every` episodes, saving the agent as `save` puts it after each (and once more when
    /// the run is over).
    fn train<A: Agent>(
        &mut self,
        new: impl FnOnce() -> anyhow::Result<(A, Vec<String>)>,
        restore: impl FnOnce(AgentStateIn) -> anyhow::Result<A>,
        save: impl for<'x> Fn(&'x A) -> anyhow::Result<AgentStateOut<'x>>,
        exhausted: fn(&A::Error) -> Option<String>,
        run_span: SpanRunner<A>,
    ) -> anyhow::Result<(A, Progress)> {
        let (seed, name, run) = (self.seed, self.name, self.run);
        let (mut agent, mut progress) = match self.saved.take() {
            None => {
                let (agent, utilization_start) = new()?;
                (agent, Progress::fresh(run, self.max_steps, utilization_start))
            }
            Some((progress, state, path)) => {
                (restore(state).with_context(|| format!("{}", path.display()))?, progress)
            }
        };
        while !progress.finished {
            let start = progress.records.len();
            let end = start.saturating_add(self.checkpointer.every).min(run.episodes);
            match run_span(&mut agent, &mut progress, run, start..end, &mut *self.on_episode) {
                SpanEnd::Continue => progress.finished = end >= run.episodes,
                SpanEnd::Converged => progress.finished = true,
                SpanEnd::Failed(e) => {
                    progress.exhausted_resource = match &e {
                        gym::RunError::Agent { source, .. } => exhausted(source),
                        _ => None,
                    };
                    progress.error = Some(e.to_string());
                    progress.finished = true;
                }
            }
            self.checkpointer.write(seed, name, &progress, save(&agent)?)?;
        }
        Ok((agent, progress))
    }
}

fn mismatch(seed: u64, name: AgentName) -> anyhow::Error {
    anyhow::anyhow!("seed {seed}: the checkpoint holds another agent's state than {}", name.cli_name())
}

/// A checkpoint's agent must have been written with the options this run was started with.
fn same_options(seed: u64, same: bool) -> anyhow::Result<()> {
    if !same {
        anyhow::bail!("seed {seed}: the checkpoint was written with other agent options");
    }
    Ok(())
}

/// Trains one seed with checkpoints, from scratch or from `saved`. The result is the same as
/// [`train_seed`]'s for the same options, however often the run was stopped and resumed.
#[allow(clippy::too_many_arguments)]
fn train_seed_resumable(
    seed: u64,
    name: AgentName,
    config: &AgentConfig,
    chip_spec: &chip::BoardSpec,
    max_steps: usize,
    run: &RunOptions,
    checkpointer: &Checkpointer,
    saved: Option<CheckpointIn>,
    on_episode: &mut (dyn FnMut(&EpisodeRecord) + Send),
) -> anyhow::Result<SeedResult> {
    let started = std::time::Instant::now();
    let run = RunOptions { seed, ..run.clone() };
    let saved = saved.map(CheckpointIn::split);
    let mut seed_run = SeedRun { seed, name, run: &run, max_steps, checkpointer, saved, on_episode };
    let mut result = match config {
        AgentConfig::SynapticQ(options) => {
            let draws = Arc::new(AtomicU64::new(0));
            let stream =
                || PcgQInit::new(options.q_init, gym::derive_seed(seed, agents::SEED_PURPOSE_Q_INIT));
            let (agent, progress) = seed_run.train(
                || {
                    let source = CountingQInit { inner: stream(), draws: Arc::clone(&draws) };
                    Ok((
                        SynapticQAgent::with_q_init_source(options.clone(), seed, Box::new(source))?,
                        Vec::new(),
                    ))
                },
                |state| {
                    let AgentStateIn::SynapticQ { mut agent, q_init_draws } = state else {
                        return Err(mismatch(seed, name));
                    };
                    same_options(seed, agent.options() == options)?;
                    let most =
                        (agent.graph().n_neurons() as u64 + 1).saturating_mul(options.n_actions as u64);
                    if q_init_draws > most {
                        anyhow::bail!(
                            "seed {seed}: the checkpoint's Q-init stream is past its {most} possible draws"
                        );
                    }
                    let mut inner = stream();
                    for _ in 0..q_init_draws {
                        inner.next_value();
                    }
                    draws.store(q_init_draws, Ordering::Relaxed);
                    agent.set_q_init_source(Box::new(CountingQInit { inner, draws: Arc::clone(&draws) }));
                    Ok(agent)
                },
                |agent| Ok(AgentStateOut::SynapticQ { agent, q_init_draws: draws.load(Ordering::Relaxed) }),
                never_exhausted,
                plain_span,
            )?;
            resumable_graph_result(seed, name, &agent, progress)
        }
        AgentConfig::QTable(options) => {
            let (agent, progress) = seed_run.train(
                || Ok((QTableAgent::new(options.clone(), seed)?, Vec::new())),
                |state| {
                    let AgentStateIn::QTable { agent } = state else { return Err(mismatch(seed, name)) };
                    same_options(seed, agent.options() == options)?;
                    Ok(agent)
                },
                |agent| Ok(AgentStateOut::QTable { agent }),
                never_exhausted,
                plain_span,
            )?;
            resumable_graph_result(seed, name, &agent, progress)
        }
        AgentConfig::BmuChipSingle(options) => {
            let (agent, progress) = seed_run.train(
                || {
                    let agent = BmuChipSingleAgent::new(options.clone(), chip_spec, seed)?;
                    let start = agent.utilization_summary();
                    Ok((agent, start))
                },
                |state| {
                    let AgentStateIn::BmuChipSingle { agent } = state else {
                        return Err(mismatch(seed, name));
                    };
                    same_options(seed, agent.options() == options && agent.board().spec() == chip_spec)?;
                    Ok(*agent)
                },
                |agent| Ok(AgentStateOut::BmuChipSingle { agent }),
                chip_single_exhausted,
                plain_span,
            )?;
            resumable_chip_result(seed, name, &agent, progress, chip_single_extras)
        }
        #[cfg(feature = "ddqn")]
        AgentConfig::Ddqn(options) => {
            let (agent, progress) = seed_run.train(
                || Ok((ddqn::DdqnAgent::new(seed, options)?, Vec::new())),
                |state| {
                    let AgentStateIn::Ddqn { agent: snapshot } = state else {
                        return Err(mismatch(seed, name));
                    };
                    same_options(seed, &snapshot.options == options)?;
                    Ok(ddqn::DdqnAgent::restore(&snapshot)?)
                },
                |agent| Ok(AgentStateOut::Ddqn { agent: agent.snapshot()? }),
                never_exhausted,
                |a, p, run, r, on_episode| {
                    let (env, records, tracker) = (&mut p.env, &mut p.records, &mut p.tracker);
                    a.pinned(|a| gym::run_episode_span(env, a, run, r, records, tracker, on_episode))
                },
            )?;
            ddqn_result(seed, &agent, &progress.records, progress.tracker.found(), progress.error)
        }
        AgentConfig::BmuFloat(options) => {
            let (agent, progress) = seed_run.train(
                || Ok((BmuFloatAgent::new(options.clone(), seed)?, Vec::new())),
                |state| {
                    let AgentStateIn::BmuFloat { mut agent } = state else {
                        return Err(mismatch(seed, name));
                    };
                    same_options(seed, agent.options() == options)?;
                    // The stream BmuFloatAgent::new draws from, advanced to where the agent was.
                    let mut stream = PcgQInit::new(
                        options.encoder_init,
                        gym::derive_seed(seed, agents::SEED_PURPOSE_Q_INIT),
                    );
                    for _ in 0..agent.encoder_values_drawn() {
                        stream.next_value();
                    }
                    agent.set_encoder_source(Box::new(stream));
                    Ok(*agent)
                },
                |agent| Ok(AgentStateOut::BmuFloat { agent }),
                never_exhausted,
                plain_span,
            )?;
            resumable_graph_result(seed, name, &agent, progress)
        }
        AgentConfig::BmuChipPerEnsemble(options) => {
            let options = per_ensemble_options(options, chip_spec, seed);
            let (agent, progress) = seed_run.train(
                || {
                    let agent = BmuChipEnsembleAgent::new(options.clone())?;
                    let start = agent.utilization_summary();
                    Ok((agent, start))
                },
                |state| {
                    let AgentStateIn::BmuChipPerEnsemble { agent } = state else {
                        return Err(mismatch(seed, name));
                    };
                    same_options(seed, agent.options() == &options)?;
                    Ok(*agent)
                },
                |agent| Ok(AgentStateOut::BmuChipPerEnsemble { agent }),
                per_ensemble_exhausted,
                plain_span,
            )?;
            resumable_chip_result(seed, name, &agent, progress, per_ensemble_extras)
        }
    };
    result.wall_seconds = started.elapsed().as_secs_f64();
    Ok(result)
}

fn resumable_graph_result<A: TopologyReport>(
    seed: u64,
    name: AgentName,
    agent: &A,
    progress: Progress,
) -> SeedResult {
    let convergence = progress.tracker.found();
    graph_result(
        seed,
        name,
        agent,
        &progress.records,
        convergence,
        progress.error,
        progress.exhausted_resource,
        Vec::new(),
    )
}

/// [`resumable_graph_result`] with the chip columns and utilization `extras` adds.
fn resumable_chip_result<A: TopologyReport>(
    seed: u64,
    name: AgentName,
    agent: &A,
    mut progress: Progress,
    extras: fn(&mut SeedResult, &A, Vec<String>),
) -> SeedResult {
    let utilization_start = std::mem::take(&mut progress.utilization_start);
    let mut result = resumable_graph_result(seed, name, agent, progress);
    extras(&mut result, agent, utilization_start);
    result
}

fn plain_span<A: Agent>(
    agent: &mut A,
    progress: &mut Progress,
    run: &RunOptions,
    range: std::ops::Range<usize>,
    on_episode: &mut (dyn FnMut(&EpisodeRecord) + Send),
) -> SpanEnd<A::Error> {
    gym::run_episode_span(
        &mut progress.env,
        agent,
        run,
        range,
        &mut progress.records,
        &mut progress.tracker,
        on_episode,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn explore_parses_and_rejects() {
        assert_eq!(parse_explore("0.1,0.99"), Ok(ExplorationGate { eps0: 0.1, decay: 0.99 }));
        assert!(parse_explore("0.1").is_err());
        assert!(parse_explore("2,0.5").is_err());
        assert!(parse_explore("a,b").is_err());
    }

    #[test]
    fn mean_std_uses_sample_deviation() {
        let m = mean_std(&[1.0, 3.0]);
        assert_eq!(m.mean, Some(2.0));
        assert_eq!(m.std, Some(2f64.sqrt()));
        assert_eq!(mean_std(&[]).mean, None);
    }
}
