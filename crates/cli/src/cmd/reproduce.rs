//! `bmu reproduce`: every variant of the paper over the seeds, then its table, figures and graphs.
//!
//! The variants run through `train`'s per-seed machinery ([`train_seed`], [`write_seed`],
//! [`summarize`]), so `<out>/<variant>/` holds exactly what `bmu train` would write. Variants whose
//! agent is not in this build are rows with status "missing", never numbers. Times go to the
//! README only; `table.json` is a pure function of the seeds and options.

use std::path::{Path, PathBuf};

use anyhow::Context;

use agents::{
    BmuChipSingleOptions, BmuFloatOptions, BmuUpdateMode, ExplorationGate, QTableOptions, SynapticQOptions,
};
use gym::{ConvergenceCriteria, Env, EpisodeRecord, RewardShaping, RunOptions};
use report::{
    BollingerFigure, BollingerPanel, ConvergenceSummary, GraphSizeSummary, GrowthFigure, Outcome,
    PaperClaimInputs, PaperVariant, ResultsTable, VariantMeasurements, VariantRow, VariantStatus,
};

use super::train::{
    export_graph, json_bytes, summarize, summary_csv, train_seed, write_seed, write_utilization, AgentConfig,
    AgentName, Capture, SeedResult,
};
use crate::common::{load_chip, progress_bar, thread_pool, write_atomic, Done, Seeds};

/// Run every variant of the paper over the seeds and write the table, figures and graphs.
///
/// Writes under --out: table.md and table.json (the paper's table beside ours), per variant
/// `<variant>/seed-<n>/…` and `<variant>/summary.json`, SVG figures, graph-<variant>.{gexf,dot},
/// and README.md (what was run, times, links). Variants not built are reported as missing. A chip
/// running out of a resource is that variant's outcome; the command still exits 0.
///
/// Example: `bmu reproduce --out results/`
#[derive(clap::Args, Debug)]
pub struct Args {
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
    /// Output folder (created if missing).
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    /// Do not run DDQN (its row reads "missing").
    #[arg(long)]
    pub skip_ddqn: bool,
    /// DDQN: one gradient update every N environment steps.
    #[arg(long, default_value_t = 4, value_name = "N")]
    pub ddqn_update_every: usize,
    /// Chip or board config (RON) for the chip variants [default: the embedded Loihi-1 config].
    #[arg(long, value_name = "FILE")]
    pub chip: Option<PathBuf>,
}

/// One row of the reproduction.
struct Variant {
    /// Folder and file-name part, e.g. `bmu-chip-single-host`.
    slug: &'static str,
    name: &'static str,
    paper: Option<PaperVariant>,
    agent: AgentName,
    /// `Err(reason)`: not runnable in this build.
    config: Result<AgentConfig, String>,
    /// The paper's run-out episode, for the chip variants that reproduce it.
    paper_run_out: Option<f64>,
    footnotes: Vec<usize>,
}

/// The footnotes after the paper's own slips (numbered from 6).
const NOTE_EXPLORATION: usize = 6;
const NOTE_MEMORY: usize = 7;
const NOTE_FAN_IN: usize = 8;
const NOTE_DDQN: usize = 9;
const NOTE_PER_ENSEMBLE: usize = 10;
const NOTE_NEURONS: usize = 11;

fn our_footnotes(args: &Args) -> Vec<String> {
    vec![
        "Exploration gate: with probability ε a random action replaces the greedy one; ε starts at 0.1 and is \
         multiplied by 0.99 after every episode (the paper's conclusion proposes such a gate)."
            .to_string(),
        "Memory elements are the learned numbers a variant stores: its Q values (one synapse weight per state \
         and action on chip, 10^4 × 2 entries for the Q-table) and, for DDQN, every trainable weight and bias."
            .to_string(),
        "Fan-in is TRAINING.md's avg_fanin: distinct (pre, post) state edges per state. The single-ensemble \
         variant learns on the same state graph, so its fan-in matches the others'; the paper's 1.2 counts \
         something else, and its 33% claim is checked against our fan-ins as they are."
            .to_string(),
        format!(
            "DDQN: MLP 4-60-538-2, 600 neurons; parameters are the paper's neurons × fan-in convention (33,596 \
             weights), memory elements the 34,196 trainable numbers (weights + biases). One gradient update every \
             {} environment steps; its time is reported separately in README.md.",
            args.ddqn_update_every
        ),
        "Per-ensemble chip agent (the paper's Nengo-Loihi column): each new state's ensemble is spawned onto \
         the running chip. Under core-per-block every ensemble takes a core, so training stops when the 129th \
         state needs a core of the 128 (the paper's board ran out after about 25 episodes); under pack the same \
         run fits on one chip."
            .to_string(),
        "Neurons of the BMU variants count states, as the paper does; simulated LIF neurons and chip \
         compartments have their own column."
            .to_string(),
    ]
}

/// How the chip variants' boards run: settings that change speed, never results. `bmu reproduce`
/// uses the defaults (no option: cli.md has none for it); the unit tests below run both idle-skip
/// settings and compare the files.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct ChipBoardSettings {
    /// Skip idle cores and compartments (`chip::BoardOptions::skip_idle_cores`).
    pub(crate) skip_idle: bool,
    /// Worker threads per board (`chip::BoardOptions::threads`).
    pub(crate) board_threads: usize,
}

impl Default for ChipBoardSettings {
    fn default() -> Self {
        let o = BmuChipSingleOptions::default();
        ChipBoardSettings { skip_idle: o.skip_idle, board_threads: o.board_threads }
    }
}

fn variants(args: &Args, board: ChipBoardSettings) -> Vec<Variant> {
    let chip_single = |update| {
        AgentConfig::BmuChipSingle(BmuChipSingleOptions {
            update,
            skip_idle: board.skip_idle,
            board_threads: board.board_threads,
            ..BmuChipSingleOptions::default()
        })
    };
    #[cfg(feature = "ddqn")]
    let ddqn: Result<AgentConfig, String> = if args.skip_ddqn {
        Err("skipped (--skip-ddqn)".to_string())
    } else {
        Ok(AgentConfig::Ddqn(ddqn::DdqnOptions {
            update_every: args.ddqn_update_every,
            ..ddqn::DdqnOptions::default()
        }))
    };
    #[cfg(not(feature = "ddqn"))]
    let _ = args.skip_ddqn;
    #[cfg(not(feature = "ddqn"))]
    let ddqn: Result<AgentConfig, String> =
        Err("this bmu was built without the `ddqn` cargo feature".to_string());
    let per_ensemble = |allocator| {
        Ok(AgentConfig::BmuChipPerEnsemble(agents::BmuChipEnsembleOptions {
            allocator,
            skip_idle: board.skip_idle,
            board_threads: board.board_threads,
            ..agents::BmuChipEnsembleOptions::default()
        }))
    };
    vec![
        Variant {
            slug: "synaptic-q",
            name: "Synaptic Q (Algorithm 1)",
            paper: Some(PaperVariant::SynapticQ),
            agent: AgentName::SynapticQ,
            config: Ok(AgentConfig::SynapticQ(SynapticQOptions::default())),
            paper_run_out: None,
            footnotes: vec![1, 2],
        },
        Variant {
            slug: "synaptic-q-explore",
            name: "Synaptic Q + exploration gate",
            paper: None,
            agent: AgentName::SynapticQ,
            config: Ok(AgentConfig::SynapticQ(SynapticQOptions {
                exploration: Some(ExplorationGate { eps0: 0.1, decay: 0.99 }),
                ..SynapticQOptions::default()
            })),
            paper_run_out: None,
            footnotes: vec![NOTE_EXPLORATION],
        },
        Variant {
            slug: "bmu-float",
            name: "BMU float (LIF ensembles)",
            paper: Some(PaperVariant::BmuNengo),
            agent: AgentName::BmuFloat,
            config: Ok(AgentConfig::BmuFloat(BmuFloatOptions::default())),
            paper_run_out: None,
            footnotes: vec![NOTE_NEURONS],
        },
        Variant {
            slug: "bmu-chip-per-ensemble-core-per-block",
            name: "BMU per ensemble on chip, core-per-block",
            paper: Some(PaperVariant::BmuNengoLoihi),
            agent: AgentName::BmuChipPerEnsemble,
            config: per_ensemble(compiler::Allocator::CorePerBlock),
            paper_run_out: Some(25.0),
            footnotes: vec![3, NOTE_PER_ENSEMBLE],
        },
        Variant {
            slug: "bmu-chip-per-ensemble-pack",
            name: "BMU per ensemble on chip, pack",
            paper: Some(PaperVariant::BmuNengoLoihi),
            agent: AgentName::BmuChipPerEnsemble,
            config: per_ensemble(compiler::Allocator::Pack),
            paper_run_out: None,
            footnotes: vec![NOTE_PER_ENSEMBLE],
        },
        Variant {
            slug: "bmu-chip-single-host",
            name: "BMU single ensemble on chip, host updates",
            paper: Some(PaperVariant::BmuLoihi),
            agent: AgentName::BmuChipSingle,
            config: Ok(chip_single(BmuUpdateMode::Host)),
            paper_run_out: None,
            footnotes: vec![4, 5, NOTE_FAN_IN, NOTE_NEURONS],
        },
        Variant {
            slug: "bmu-chip-single-on-chip",
            name: "BMU single ensemble on chip, on-chip updates",
            paper: None,
            agent: AgentName::BmuChipSingle,
            config: Ok(chip_single(BmuUpdateMode::OnChip)),
            paper_run_out: None,
            footnotes: vec![NOTE_FAN_IN, NOTE_NEURONS],
        },
        Variant {
            slug: "q-table",
            name: "Q-table",
            paper: Some(PaperVariant::QTable),
            agent: AgentName::QTable,
            config: Ok(AgentConfig::QTable(QTableOptions::default())),
            paper_run_out: None,
            footnotes: vec![NOTE_MEMORY],
        },
        Variant {
            slug: "ddqn",
            name: "DDQN",
            paper: Some(PaperVariant::Ddqn),
            agent: AgentName::Ddqn,
            config: ddqn,
            paper_run_out: None,
            footnotes: vec![NOTE_DDQN, NOTE_MEMORY],
        },
    ]
}

/// What became of one variant.
struct VariantRun {
    results: Vec<SeedResult>,
    wall_seconds: f64,
}

fn svg_name(kind: &str, slug: &str) -> String {
    format!("{kind}-{slug}.svg")
}

pub fn run(args: Args) -> anyhow::Result<Done> {
    run_with(args, ChipBoardSettings::default())
}

/// [`run`] with the chip variants' boards run as `board` says.
pub(crate) fn run_with(args: Args, board: ChipBoardSettings) -> anyhow::Result<Done> {
    if args.episodes == 0 || args.episodes > super::train::MAX_EPISODES {
        anyhow::bail!("--episodes must be in 1..={}, got {}", super::train::MAX_EPISODES, args.episodes);
    }
    if args.max_steps == 0 {
        anyhow::bail!("--max-steps must be at least 1");
    }
    if args.ddqn_update_every == 0 {
        anyhow::bail!("--ddqn-update-every must be at least 1");
    }
    let chip_spec = load_chip(args.chip.as_deref())?;
    let chip_name = match &args.chip {
        Some(p) => p.display().to_string(),
        None => "chip-configs/loihi1.ron (embedded)".to_string(),
    };
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let mut variants = variants(&args, board);
    // A variant whose agent refuses its options here (e.g. a mode this build lacks) is missing.
    for v in &mut variants {
        if let Ok(config) = &v.config {
            if let Err(e) = config.check(&chip_spec) {
                v.config = Err(format!("{e:#}"));
            }
        }
    }
    let run = RunOptions {
        episodes: args.episodes,
        seed: 0,
        shaping: RewardShaping::default(),
        criteria: ConvergenceCriteria::default(),
        stop_at_convergence: None,
    };
    let snapshot_episodes: Vec<usize> =
        std::iter::once(1).chain((10..=80).step_by(10)).filter(|e| *e <= args.episodes).collect();
    let capture = Capture { snapshot_episodes };
    let seeds: Vec<u64> = args.seeds.iter().collect();
    let runnable: Vec<usize> = (0..variants.len()).filter(|i| variants[*i].config.is_ok()).collect();
    let total =
        (runnable.len() as u64).saturating_mul(seeds.len() as u64).saturating_mul(args.episodes as u64);
    let pool = thread_pool(args.threads)?;
    let bar = progress_bar(total, args.quiet, "reproduce");

    // DDQN costs far more than everything else together: it runs in a phase of its own, so its time
    // is measured apart.
    let phases: [Vec<usize>; 2] = [
        runnable.iter().copied().filter(|i| variants[*i].agent != AgentName::Ddqn).collect(),
        runnable.iter().copied().filter(|i| variants[*i].agent == AgentName::Ddqn).collect(),
    ];
    let mut runs: Vec<Option<VariantRun>> = (0..variants.len()).map(|_| None).collect();
    let mut phase_seconds = [0.0f64; 2];
    for (phase, members) in phases.iter().enumerate() {
        let started = std::time::Instant::now();
        let jobs: Vec<(usize, u64)> =
            members.iter().flat_map(|v| seeds.iter().map(move |s| (*v, *s))).collect();
        let outputs: Vec<anyhow::Result<(usize, SeedResult)>> = pool.install(|| {
            use rayon::prelude::*;
            jobs.par_iter()
                .map(|&(v, seed)| {
                    let variant = &variants[v];
                    let config = variant.config.as_ref().map_err(|e| anyhow::anyhow!("{e}"))?;
                    let mut tick = |_: &EpisodeRecord| bar.inc(1);
                    let result = train_seed(
                        seed,
                        variant.agent,
                        config,
                        &chip_spec,
                        args.max_steps,
                        &run,
                        &capture,
                        &mut tick,
                    )
                    .with_context(|| format!("variant {}, seed {seed}", variant.slug))?;
                    bar.inc(args.episodes.saturating_sub(result.episodes_run) as u64);
                    write_seed(&args.out.join(variant.slug), &result)?;
                    Ok((v, result))
                })
                .collect()
        });
        phase_seconds[phase] = started.elapsed().as_secs_f64();
        for output in outputs {
            let (v, result) = output?;
            let entry = runs[v].get_or_insert_with(|| VariantRun { results: Vec::new(), wall_seconds: 0.0 });
            entry.wall_seconds += result.wall_seconds;
            entry.results.push(result);
        }
    }
    bar.finish_and_clear();

    for (v, variant) in variants.iter().enumerate() {
        if let Some(r) = &runs[v] {
            let dir = args.out.join(variant.slug);
            let summary = summarize(variant.agent, args.episodes, &r.results);
            write_atomic(&dir.join("summary.json"), &json_bytes(&summary)?)?;
            write_atomic(&dir.join("summary.csv"), summary_csv(&summary).as_bytes())?;
            if matches!(variant.agent, AgentName::BmuChipSingle | AgentName::BmuChipPerEnsemble) {
                write_utilization(&dir, &r.results)?;
            }
        }
    }

    let table = results_table(&args, &variants, &runs);
    let markdown = table.to_markdown().context("cannot render the results table")?;
    write_atomic(&args.out.join("table.md"), markdown.as_bytes())?;
    write_atomic(
        &args.out.join("table.json"),
        table.to_json_string().context("cannot render the results table")?.as_bytes(),
    )?;

    let mut files: Vec<(String, String)> = vec![
        ("table.md".into(), "the results table (Markdown)".into()),
        ("table.json".into(), "the same table as JSON (deterministic)".into()),
    ];
    write_figures(&args, &variants, &runs, &mut files)?;
    for (v, variant) in variants.iter().enumerate() {
        let Some(first) = runs[v].as_ref().and_then(|r| r.results.first()) else { continue };
        if let Some(graph) = export_graph(first) {
            let gexf = format!("graph-{}.gexf", variant.slug);
            let dot = format!("graph-{}.dot", variant.slug);
            write_atomic(&args.out.join(&gexf), report::to_gexf(&graph).as_bytes())?;
            write_atomic(&args.out.join(&dot), report::to_dot(&graph).as_bytes())?;
            files.push((gexf, format!("{}: final topology of seed {} (Gephi)", variant.name, first.seed)));
            files.push((dot, format!("{}: final topology of seed {} (Graphviz)", variant.name, first.seed)));
        }
    }
    write_readme(&args, &chip_name, &variants, &runs, phase_seconds, &files, &markdown)?;

    if !args.quiet {
        eprintln!(
            "reproduce: all variants but DDQN in {:.1} s, DDQN in {:.1} s; results in {}",
            phase_seconds[0],
            phase_seconds[1],
            args.out.display()
        );
    }
    print!("{markdown}");
    for r in runs.iter().flatten().flat_map(|r| &r.results) {
        if let (Some(e), false) = (&r.error, r.resource_exhausted) {
            eprintln!("error: {} seed {}: {e}", r.agent.cli_name(), r.seed);
        }
    }
    Ok(Done::Ok)
}

fn values<'a>(results: &'a [SeedResult], f: impl Fn(&'a SeedResult) -> Option<f64> + 'a) -> Vec<f64> {
    results.iter().filter_map(f).collect()
}

/// The table row of a variant that ran, from its per-seed results only.
fn measurements(variant: &Variant, results: &[SeedResult]) -> VariantMeasurements {
    let n = results.len();
    let convergence = |rule: gym::ConvergenceRule| ConvergenceSummary {
        converged_episodes: values(results, move |r| r.convergence.episode(rule).map(|e| e as f64)),
        n_seeds: n,
    };
    let at = |pick: fn(&SeedResult) -> Option<(f64, f64, f64)>| {
        let triples: Vec<(f64, f64, f64)> = results.iter().filter_map(pick).collect();
        GraphSizeSummary {
            neurons: triples.iter().map(|t| t.0).collect(),
            fan_in: triples.iter().map(|t| t.1).collect(),
            parameters: triples.iter().map(|t| t.2).collect(),
        }
    };
    let at_convergence = at(|r| match (&r.stats_at_ma_convergence, r.convergence.ma_episode) {
        (Some(s), _) => Some((s.stats.neurons as f64, s.stats.avg_fanin, s.stats.parameters as f64)),
        (None, Some(_)) => r.network_size.map(|s| (s.neurons as f64, s.avg_fanin, s.parameters as f64)),
        (None, None) => None,
    });
    let at_last = at(|r| match &r.stats_at_last_episode {
        Some(s) => Some((s.stats.neurons as f64, s.stats.avg_fanin, s.stats.parameters as f64)),
        None => r.network_size.map(|s| (s.neurons as f64, s.avg_fanin, s.parameters as f64)),
    });
    let last_chip = |f: fn(&agents::BmuEpisodeCounts) -> f64| -> Option<Vec<f64>> {
        let v: Vec<f64> = values(results, move |r| r.episodes.last().and_then(|e| e.chip.as_ref()).map(f));
        (!v.is_empty()).then_some(v)
    };
    let is_chip = matches!(variant.agent, AgentName::BmuChipSingle | AgentName::BmuChipPerEnsemble);
    let q_values = values(results, |r| r.parameter_count.as_ref().map(|p| p.q_values as f64));
    let energy: Vec<f64> = values(results, |r| {
        let per: Vec<f64> = r.episodes.iter().filter_map(|e| e.chip.map(|c| c.energy_estimate_nj)).collect();
        (!per.is_empty()).then(|| per.iter().sum::<f64>() / per.len() as f64 / 1000.0)
    });
    let exhausted: Vec<f64> =
        values(results, |r| r.resource_exhausted.then_some((r.episodes_run + 1) as f64));
    let outcome = if exhausted.is_empty() {
        Outcome::Completed
    } else {
        Outcome::RanOut {
            resource: results
                .iter()
                .find_map(|r| r.exhausted_resource.clone())
                .unwrap_or_else(|| "a resource".to_string()),
            episodes: exhausted,
            n_seeds: n,
            paper_episode: variant.paper_run_out,
        }
    };
    VariantMeasurements {
        convergence_paper_rule: convergence(gym::ConvergenceRule::Streak),
        convergence_moving_average: convergence(gym::ConvergenceRule::MovingAverage),
        at_convergence,
        at_last_episode: at_last,
        compartments: if is_chip { last_chip(|c| c.compartments as f64) } else { None },
        cores: if is_chip { last_chip(|c| c.cores as f64) } else { None },
        chips: if is_chip { last_chip(|c| c.chips as f64) } else { None },
        q_values: (variant.agent != AgentName::Ddqn && !q_values.is_empty()).then_some(q_values.clone()),
        memory_elements: (!q_values.is_empty()).then_some(q_values),
        energy_per_episode_uj: (is_chip && !energy.is_empty()).then_some(energy),
        outcome,
    }
}

fn mean_of(values: &[f64]) -> Option<f64> {
    report::mean_and_std(values).map(|m| m.mean)
}

fn results_table(args: &Args, variants: &[Variant], runs: &[Option<VariantRun>]) -> ResultsTable {
    let mut rows = Vec::new();
    let mut measured: Vec<Option<VariantMeasurements>> = Vec::new();
    for (v, variant) in variants.iter().enumerate() {
        let status = match (&runs[v], &variant.config) {
            (Some(r), _) => {
                let m = measurements(variant, &r.results);
                measured.push(Some(m.clone()));
                VariantStatus::Ran(Box::new(m))
            }
            (None, Err(reason)) => {
                measured.push(None);
                VariantStatus::Missing { reason: reason.clone() }
            }
            (None, Ok(_)) => {
                measured.push(None);
                VariantStatus::Missing { reason: "did not run".to_string() }
            }
        };
        rows.push(VariantRow {
            name: variant.name.to_string(),
            paper: variant.paper,
            status,
            footnotes: variant.footnotes.clone(),
        });
    }
    let find = |slug: &str| variants.iter().position(|v| v.slug == slug).and_then(|i| measured[i].as_ref());
    let memory = |slug: &str| find(slug).and_then(|m| m.memory_elements.as_deref().and_then(mean_of));
    let neurons = |slug: &str| find(slug).and_then(|m| mean_of(&m.at_last_episode.neurons));
    let fan_in = |slug: &str| find(slug).and_then(|m| mean_of(&m.at_last_episode.fan_in));
    let inputs = PaperClaimInputs {
        bmu_chip_memory_elements: memory("bmu-chip-single-host"),
        q_table_memory_elements: memory("q-table"),
        bmu_neurons: neurons("bmu-chip-single-host").or_else(|| neurons("bmu-float")),
        ddqn_neurons: neurons("ddqn"),
        single_ensemble_fan_in: fan_in("bmu-chip-single-host"),
        other_bmu_fan_in: fan_in("bmu-chip-per-ensemble-pack").or_else(|| fan_in("bmu-float")),
    };
    let mut footnotes = report::paper_discrepancy_footnotes();
    footnotes.extend(our_footnotes(args));
    ResultsTable { rows, claims: report::paper_claims(&inputs), footnotes }
}

fn returns_of(r: &SeedResult) -> Vec<f64> {
    r.episodes.iter().map(|e| e.episode_return).collect()
}

fn graph_view(topology: &agents::TopologySnapshot) -> report::GraphView {
    report::GraphView {
        nodes: topology
            .nodes
            .iter()
            .map(|n| report::NodeView {
                label: n.label.clone(),
                in_degree: n.in_degree as u32,
                out_degree: n.out_degree as u32,
            })
            .collect(),
        edges: topology
            .edges
            .iter()
            .map(|e| report::EdgeView { src: e.source, dst: e.target, gate_open: e.gate_open })
            .collect(),
    }
}

fn write_svg(out: &Path, name: &str, svg: Result<String, report::ReportError>) -> anyhow::Result<()> {
    let svg = svg.with_context(|| format!("cannot draw {name}"))?;
    write_atomic(&out.join(name), svg.as_bytes())
}

fn write_figures(
    args: &Args,
    variants: &[Variant],
    runs: &[Option<VariantRun>],
    files: &mut Vec<(String, String)>,
) -> anyhow::Result<()> {
    let out = &args.out;
    let ran = |slug: &str| {
        variants.iter().position(|v| v.slug == slug).and_then(|i| runs[i].as_ref().map(|r| (&variants[i], r)))
    };
    // Bollinger plots, one per variant.
    for (v, variant) in variants.iter().enumerate() {
        let Some(r) = &runs[v] else { continue };
        let all: Vec<Vec<f64>> = r.results.iter().map(returns_of).collect();
        let first = &r.results[0];
        let figure = BollingerFigure {
            title: format!("{}: episode reward over {} seeds", variant.name, r.results.len()),
            panels: vec![BollingerPanel {
                variant: variant.name.to_string(),
                single_run: Some(report::Series {
                    label: format!("seed {}", first.seed),
                    x: (1..=first.episodes.len()).map(|e| e as f64).collect(),
                    y: returns_of(first),
                }),
                band: report::bollinger_band(variant.name, &all, 20, 2.0),
            }],
            ..BollingerFigure::default()
        };
        let name = svg_name("bollinger", variant.slug);
        write_svg(out, &name, report::bollinger_svg(&figure))?;
        files.push((
            name,
            format!("{}: reward of seed {} and the 20-episode MA ± 2σ over seeds", variant.name, first.seed),
        ));
    }
    // Growth of every graph-growing variant.
    let mut growth = GrowthFigure {
        title: "Network growth: mean ± 2σ over seeds".to_string(),
        ..GrowthFigure::default()
    };
    for (v, variant) in variants.iter().enumerate() {
        let Some(r) = &runs[v] else { continue };
        if r.results.iter().all(|s| s.episodes.iter().all(|e| e.graph.is_none())) {
            continue;
        }
        let series = |f: fn(&agents::GraphStats) -> f64| -> Vec<Vec<f64>> {
            r.results
                .iter()
                .map(|s| s.episodes.iter().filter_map(|e| e.graph.as_ref().map(f)).collect())
                .collect()
        };
        growth.neurons.push(report::band_over_seeds(variant.name, &series(|g| g.neurons as f64), 2.0));
        growth.fan_in.push(report::band_over_seeds(variant.name, &series(|g| g.avg_fanin), 2.0));
    }
    if !growth.neurons.is_empty() {
        write_svg(out, "growth.svg", report::growth_svg(&growth))?;
        files.push(("growth.svg".into(), "neurons and fan-in over episodes, mean ± 2σ over seeds".into()));
    }
    // Degree distribution and final graph: BMU float's, or synaptic Q's while BMU float is missing.
    if let Some((variant, r)) = ran("bmu-float").or_else(|| ran("synaptic-q")) {
        let first = &r.results[0];
        if let Some(topology) = &first.topology {
            let degrees: Vec<u32> = topology.nodes.iter().map(|n| n.in_degree as u32).collect();
            let distribution = report::DegreeDistribution {
                title: format!("{}, seed {}: in-degree of the final graph", variant.name, first.seed),
                degree_kind: "in-degree".to_string(),
                counts: report::degree_counts(&degrees),
            };
            write_svg(out, "degree-distribution.svg", report::degree_distribution_svg(&distribution))?;
            files.push((
                "degree-distribution.svg".into(),
                format!("in-degree distribution of {}'s final graph (seed {})", variant.name, first.seed),
            ));
            let options = report::NetworkRenderOptions {
                title: format!(
                    "{}, seed {}: final graph after {} episodes",
                    variant.name, first.seed, first.episodes_run
                ),
                ..report::NetworkRenderOptions::default()
            };
            write_svg(out, "final-graph.svg", report::network_graph_svg(&graph_view(topology), &options))?;
            files.push((
                "final-graph.svg".into(),
                format!(
                    "{}'s final graph (seed {}): size = in-degree, opacity = out-degree, open gates highlighted",
                    variant.name, first.seed
                ),
            ));
        }
    }
    // Network evolution: the chip variants when they ran, else synaptic Q.
    let evolution: Vec<(&Variant, &VariantRun)> =
        ["bmu-chip-per-ensemble-core-per-block", "bmu-chip-single-host"]
            .iter()
            .filter_map(|s| ran(s))
            .collect();
    let evolution = if evolution.is_empty() { ran("synaptic-q").into_iter().collect() } else { evolution };
    for (variant, r) in evolution {
        let first = &r.results[0];
        if first.snapshots.is_empty() {
            continue;
        }
        let snapshots: Vec<report::GraphSnapshot> = first
            .snapshots
            .iter()
            .map(|(episode, t)| report::GraphSnapshot { episode: *episode as u32, graph: graph_view(t) })
            .collect();
        let options = report::NetworkRenderOptions {
            title: format!(
                "{}, seed {}: the graph after episodes {}",
                variant.name,
                first.seed,
                first.snapshots.iter().map(|(e, _)| e.to_string()).collect::<Vec<_>>().join(", ")
            ),
            panel_px: 320,
            ..report::NetworkRenderOptions::default()
        };
        let name = svg_name("network-evolution", variant.slug);
        write_svg(out, &name, report::network_evolution_svg(&snapshots, &options))?;
        files.push((name, format!("{}: snapshots of the graph of seed {}", variant.name, first.seed)));
    }
    // Utilization per core of the chip variants.
    for (v, variant) in variants.iter().enumerate() {
        let Some(r) = &runs[v] else { continue };
        let first = &r.results[0];
        if first.core_use.is_empty() {
            continue;
        }
        let figure = report::UtilizationFigure {
            title: format!("{}, seed {}: utilization per core at the end", variant.name, first.seed),
            cores: first
                .core_use
                .iter()
                .map(|c| report::CoreUtilizationView {
                    label: c.label.clone(),
                    compartments: c.compartments,
                    input_axons: c.input_axons,
                    output_axons: c.output_axons,
                    synapses: c.synapse_bits,
                })
                .collect(),
        };
        let name = svg_name("utilization", variant.slug);
        write_svg(out, &name, report::utilization_svg(&figure))?;
        files.push((
            name,
            format!("{}: per-core utilization at the end of seed {}", variant.name, first.seed),
        ));
    }
    // Phase portrait: one episode of the trained synaptic-Q controller, replayed greedily.
    if let Some((_, r)) = ran("synaptic-q") {
        let best = r
            .results
            .iter()
            .max_by(|a, b| a.last100_mean_return.total_cmp(&b.last100_mean_return).then(b.seed.cmp(&a.seed)))
            .unwrap_or(&r.results[0]);
        let (xs, thetas) = replay_greedy(best.seed, args)?;
        let portrait = report::PhasePortrait {
            title: format!(
                "Synaptic Q, seed {} (trained {} episodes): one greedy episode, {} steps",
                best.seed,
                best.episodes_run,
                xs.len().saturating_sub(1)
            ),
            cart_position_m: xs,
            pole_angle_rad: thetas,
            ..report::PhasePortrait::default()
        };
        write_svg(out, "phase-portrait.svg", report::phase_portrait_svg(&portrait))?;
        files.push((
            "phase-portrait.svg".into(),
            format!("cart position vs pole angle, synaptic Q seed {}", best.seed),
        ));
    }
    Ok(())
}

/// The purpose under the master seed of the replayed episode's initial state.
const SEED_PURPOSE_PHASE_PORTRAIT: u64 = 0x5048_4153_4550; // "PHASEP"

/// Retrains synaptic Q on `seed` (bit-identical to the run), then plays one greedy episode without
/// learning and returns the cart position and pole angle at every step (the start included).
fn replay_greedy(seed: u64, args: &Args) -> anyhow::Result<(Vec<f64>, Vec<f64>)> {
    let options = SynapticQOptions::default();
    let mut agent = agents::SynapticQAgent::new(options.clone(), seed)?;
    let mut env = gym::CartPole::new(args.max_steps);
    let run = RunOptions { episodes: args.episodes, seed, ..RunOptions::default() };
    let outcome = gym::run_episodes(&mut env, &mut agent, &run);
    if let Some(e) = outcome.error {
        anyhow::bail!("synaptic Q replay, seed {seed}: {e}");
    }
    let discretizer = gym::Discretizer::new(options.discretizer.clone())?;
    let mut env = gym::CartPole::new(args.max_steps);
    let mut obs = env.reset(Some(gym::derive_seed(seed, SEED_PURPOSE_PHASE_PORTRAIT)));
    let (mut xs, mut thetas) = (vec![f64::from(obs[0])], vec![f64::from(obs[2])]);
    loop {
        let action = match agent.graph().find(&discretizer.label(&obs)) {
            Some(neuron) => agents::greedy_first(agent.q_row(neuron)),
            None => 0,
        };
        let step = env.step(action);
        obs = step.obs;
        xs.push(f64::from(obs[0]));
        thetas.push(f64::from(obs[2]));
        if step.terminated || step.truncated {
            break;
        }
    }
    Ok((xs, thetas))
}

fn write_readme(
    args: &Args,
    chip_name: &str,
    variants: &[Variant],
    runs: &[Option<VariantRun>],
    phase_seconds: [f64; 2],
    files: &[(String, String)],
    markdown: &str,
) -> anyhow::Result<()> {
    let mut text = String::from("# bmu reproduce: what was run\n\n");
    text.push_str(&format!(
        "- bmu {} (`bmu reproduce --seeds {}..{} --episodes {} --max-steps {}`)\n- seeds {}..{} (half-open), {} episodes each, step cap {}\n- chip config: {}\n- DDQN: one update every {} environment steps\n- wall time: {:.1} s for every variant but DDQN, {:.1} s for DDQN ({} worker threads)\n\n",
        env!("CARGO_PKG_VERSION"),
        args.seeds.start,
        args.seeds.end,
        args.episodes,
        args.max_steps,
        args.seeds.start,
        args.seeds.end,
        args.episodes,
        args.max_steps,
        chip_name,
        args.ddqn_update_every,
        phase_seconds[0],
        phase_seconds[1],
        args.threads.map_or_else(|| "all".to_string(), |t| t.to_string()),
    ));
    text.push_str("## Variants\n\n| Variant | Folder | Status | Seed CPU time (s, summed) |\n| --- | --- | --- | --- |\n");
    for (v, variant) in variants.iter().enumerate() {
        match (&runs[v], &variant.config) {
            (Some(r), _) => text.push_str(&format!(
                "| {} | [{}/]({}/summary.json) | ran | {:.1} |\n",
                variant.name, variant.slug, variant.slug, r.wall_seconds
            )),
            (None, Err(reason)) => {
                text.push_str(&format!("| {} | — | missing: {} | — |\n", variant.name, reason))
            }
            (None, Ok(_)) => text.push_str(&format!("| {} | — | did not run | — |\n", variant.name)),
        }
    }
    text.push_str("\nPer variant: `<variant>/summary.{json,csv}` and `<variant>/seed-<n>/episodes.{json,csv}` (+ `graph.{gexf,dot}`), as `bmu train` writes them.\n\n## Files\n\n");
    for (file, what) in files {
        text.push_str(&format!("- [{file}]({file}): {what}\n"));
    }
    text.push('\n');
    text.push_str(markdown);
    write_atomic(&args.out.join("README.md"), text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn files_under(root: &Path) -> std::collections::BTreeMap<String, Vec<u8>> {
        fn walk(root: &Path, dir: &Path, out: &mut std::collections::BTreeMap<String, Vec<u8>>) {
            for entry in std::fs::read_dir(dir).unwrap() {
                let path = entry.unwrap().path();
                if path.is_dir() {
                    walk(root, &path, out);
                } else {
                    let rel = path.strip_prefix(root).unwrap().to_string_lossy().into_owned();
                    out.insert(rel, std::fs::read(&path).unwrap());
                }
            }
        }
        let mut out = std::collections::BTreeMap::new();
        walk(root, root, &mut out);
        out
    }

    /// The cheapest reproduction (one seed, a few short episodes; DDQN left out, since it never
    /// touches a chip) with the chip boards' idle skip on and off, and at 1 and 2 board threads:
    /// table.json and every per-seed result file are byte-identical.
    #[test]
    fn reproduce_writes_the_same_files_with_and_without_the_idle_skip() {
        let base = std::env::temp_dir().join(format!("bmu-reproduce-skip-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        let settings = [
            ChipBoardSettings { skip_idle: true, board_threads: 1 },
            ChipBoardSettings { skip_idle: false, board_threads: 1 },
            ChipBoardSettings { skip_idle: false, board_threads: 2 },
        ];
        let mut outputs = Vec::new();
        for (k, board) in settings.into_iter().enumerate() {
            let out = base.join(format!("run-{k}"));
            let args = Args {
                seeds: Seeds { start: 0, end: 1 },
                episodes: 12,
                max_steps: 120,
                threads: Some(1),
                quiet: true,
                out: out.clone(),
                skip_ddqn: true,
                ddqn_update_every: 4,
                chip: None,
            };
            run_with(args, board).unwrap();
            outputs.push(out);
        }
        let reference = files_under(&outputs[0]);
        assert!(reference.contains_key("table.json"));
        assert!(reference.keys().any(|k| k.starts_with("bmu-chip-per-ensemble-pack/seed-0/")));
        assert!(reference.keys().any(|k| k.starts_with("bmu-chip-single-on-chip/seed-0/")));
        for (out, board) in outputs.iter().zip(settings).skip(1) {
            let other = files_under(out);
            assert_eq!(reference.keys().collect::<Vec<_>>(), other.keys().collect::<Vec<_>>());
            for (name, bytes) in &reference {
                // README.md records wall times; everything else is a pure function of the run.
                if name != "README.md" {
                    assert!(bytes == &other[name], "{name} differs under {board:?}");
                }
            }
        }
        let _ = std::fs::remove_dir_all(&base);
    }
}
