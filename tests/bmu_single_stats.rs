//! Statistical test of the single-block chip BMU (`BmuChipSingleAgent`) over seeds, with pass
//! bands from an independent reference of the same rule at the same quantisation.
//!
//! The reference (`ReferenceAgent` below) is a plain-Rust table learner written from
//! TRAINING.md and docs/bmu-chip.md only: Q held as integer steps, targets rounded half-to-even
//! onto the 128-level r1 window, `w + α(T − w)` with α = 7·2⁻³ stochastically rounded with its own
//! SplitMix64 stream, greedy with ties to action 0. It shares no code with the agent (no chip, no
//! readout, no weight grid). The bands: over 40 seeds each, the agent's moving-average
//! convergences differ from the reference's by at most 10 and its mean last-100 return by at most
//! 40, and its mean state count by at most 15%. The negative control (Q initialised to 0, what
//! U(±0.01) rounds to) must fail the band. Run with `--release` (CI: `cargo test --release`).

use agents::{BmuChipSingleAgent, BmuChipSingleOptions, BmuQInit, BmuUpdateMode};
use chip::BoardSpec;
use gym::{
    convergence, run_episodes, Agent, CartPole, ConvergenceCriteria, Discretizer, Obs, RunOptions,
    StateLabel, Transition,
};
use rayon::prelude::*;
use std::collections::HashMap;

const EPISODES: usize = 500;
const SEEDS: u64 = 40;

/// SplitMix64, the reference's own generator.
struct SplitMix(u64);
impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
}

/// The same rule at the same quantisation, as a table.
struct ReferenceAgent {
    discretizer: Discretizer,
    index: HashMap<StateLabel, usize>,
    /// Q in steps of 1.0, two per state.
    q: Vec<[i32; 2]>,
    rng: SplitMix,
    zero_init: bool,
}

impl ReferenceAgent {
    const Q_MIN: i32 = -16;
    const LEVELS: i32 = 128;
    const ALPHA_NUM: i64 = 7;
    const ALPHA_SHIFT: u32 = 3;
    const GAMMA: f64 = 0.99;

    fn new(seed: u64, zero_init: bool) -> Self {
        ReferenceAgent {
            discretizer: Discretizer::default(),
            index: HashMap::new(),
            q: Vec::new(),
            rng: SplitMix(seed ^ 0x005e_ed0f_4ef0),
            zero_init,
        }
    }

    fn state(&mut self, obs: &Obs) -> usize {
        let label = self.discretizer.label(obs);
        if let Some(&s) = self.index.get(&label) {
            return s;
        }
        let mut row = [0i32; 2];
        if !self.zero_init {
            for q in &mut row {
                *q = if self.rng.next() >> 63 == 1 { 1 } else { -1 };
            }
        }
        self.q.push(row);
        self.index.insert(label, self.q.len() - 1);
        self.q.len() - 1
    }
}

impl Agent for ReferenceAgent {
    type Error = std::convert::Infallible;
    fn begin_episode(&mut self, _: usize, obs: &Obs) -> Result<(), Self::Error> {
        self.state(obs);
        Ok(())
    }
    fn act(&mut self, obs: &Obs) -> Result<usize, Self::Error> {
        let s = self.state(obs);
        Ok(usize::from(self.q[s][1] > self.q[s][0]))
    }
    fn learn(&mut self, t: &Transition) -> Result<(), Self::Error> {
        let s = self.state(&t.obs);
        let k = self.state(&t.next_obs);
        let v = if t.terminated { 0.0 } else { f64::from(self.q[k][0].max(self.q[k][1])) };
        let target = t.reward + Self::GAMMA * v;
        let level =
            (target - f64::from(Self::Q_MIN)).round_ties_even().clamp(0.0, f64::from(Self::LEVELS - 1));
        let target = level as i32 + Self::Q_MIN;
        let old = self.q[s][t.action];
        let num = (i64::from(old) << Self::ALPHA_SHIFT) + Self::ALPHA_NUM * i64::from(target - old);
        let whole = num >> Self::ALPHA_SHIFT;
        let rem = (num - (whole << Self::ALPHA_SHIFT)) as u64;
        let carry = (self.rng.next() >> (64 - Self::ALPHA_SHIFT)) < rem;
        let new = (whole + i64::from(carry))
            .clamp(i64::from(Self::Q_MIN), i64::from(Self::Q_MIN + Self::LEVELS - 1));
        self.q[s][t.action] = new as i32;
        Ok(())
    }
    fn end_episode(&mut self, _: usize, _: f64) -> Result<(), Self::Error> {
        Ok(())
    }
}

#[derive(Debug, Clone, Copy)]
struct SeedResult {
    ma_converged: bool,
    last100: f64,
    states: usize,
}

fn summarise(returns: &[f64], states: usize) -> SeedResult {
    let found = convergence(returns, ConvergenceCriteria::default());
    let tail = &returns[returns.len().saturating_sub(100)..];
    SeedResult {
        ma_converged: found.ma_episode.is_some(),
        last100: tail.iter().sum::<f64>() / tail.len() as f64,
        states,
    }
}

fn reference_seed(seed: u64, zero_init: bool) -> SeedResult {
    let mut env = CartPole::new(500);
    let mut agent = ReferenceAgent::new(seed, zero_init);
    let out =
        run_episodes(&mut env, &mut agent, &RunOptions { episodes: EPISODES, seed, ..RunOptions::default() });
    summarise(&out.returns(), agent.q.len())
}

fn agent_seed(seed: u64, options: &BmuChipSingleOptions) -> SeedResult {
    let mut env = CartPole::new(500);
    let mut agent =
        BmuChipSingleAgent::new(options.clone(), &BoardSpec::loihi1(), seed).expect("valid options");
    let out =
        run_episodes(&mut env, &mut agent, &RunOptions { episodes: EPISODES, seed, ..RunOptions::default() });
    assert!(out.error.is_none(), "seed {seed}: {:?}", out.error);
    summarise(&out.returns(), agent.n_states())
}

#[derive(Debug, Clone, Copy)]
struct Aggregate {
    converged: usize,
    mean_last100: f64,
    mean_states: f64,
}

fn aggregate(results: &[SeedResult]) -> Aggregate {
    let n = results.len() as f64;
    Aggregate {
        converged: results.iter().filter(|r| r.ma_converged).count(),
        mean_last100: results.iter().map(|r| r.last100).sum::<f64>() / n,
        mean_states: results.iter().map(|r| r.states as f64).sum::<f64>() / n,
    }
}

fn within_band(agent: &Aggregate, reference: &Aggregate) -> bool {
    agent.converged.abs_diff(reference.converged) <= 10
        && (agent.mean_last100 - reference.mean_last100).abs() <= 40.0
        && (agent.mean_states - reference.mean_states).abs() <= 0.15 * reference.mean_states
}

#[test]
fn host_mode_matches_the_reference_band_and_the_zero_init_control_fails_it() {
    let reference: Vec<SeedResult> = (0..SEEDS).into_par_iter().map(|s| reference_seed(s, false)).collect();
    let reference = aggregate(&reference);
    let options = BmuChipSingleOptions::default();
    let host: Vec<SeedResult> = (0..SEEDS).into_par_iter().map(|s| agent_seed(s, &options)).collect();
    let host = aggregate(&host);
    let control_options = BmuChipSingleOptions { q_init: BmuQInit { half_width_steps: 0 }, ..options };
    let control: Vec<SeedResult> =
        (0..SEEDS).into_par_iter().map(|s| agent_seed(s, &control_options)).collect();
    let control = aggregate(&control);
    eprintln!("reference {reference:?}\nhost      {host:?}\ncontrol   {control:?}");
    // The variant must learn at all: a band around a reference that never converges proves nothing.
    assert!(reference.converged >= 8, "the reference converges in too few seeds: {reference:?}");
    assert!(within_band(&host, &reference), "host {host:?} outside the band of {reference:?}");
    assert!(
        !within_band(&control, &reference),
        "the negative control {control:?} passed the band of {reference:?}"
    );
}

/// The acceptance for on-chip learning: over 40 seeds, on-chip and host differ by at most
/// 10 moving-average convergences and 40 in mean last-100 return, on-chip sits in the reference
/// band, and the zero-init negative control run on chip falls outside it. The learning engine
/// evaluates only the synapses whose x0 and y0 both fired (one per learning step), so on-chip
/// costs about twice host mode (~0.4 s per seed in release on this 2-core machine).
#[test]
fn on_chip_matches_host_over_40_seeds() {
    let reference: Vec<SeedResult> = (0..SEEDS).into_par_iter().map(|s| reference_seed(s, false)).collect();
    let reference = aggregate(&reference);
    let options = BmuChipSingleOptions::default();
    let host: Vec<SeedResult> = (0..SEEDS).into_par_iter().map(|s| agent_seed(s, &options)).collect();
    let host = aggregate(&host);
    let on_chip_options = BmuChipSingleOptions { update: BmuUpdateMode::OnChip, ..options };
    let on_chip: Vec<SeedResult> =
        (0..SEEDS).into_par_iter().map(|s| agent_seed(s, &on_chip_options)).collect();
    let on_chip = aggregate(&on_chip);
    let control_options =
        BmuChipSingleOptions { q_init: BmuQInit { half_width_steps: 0 }, ..on_chip_options };
    let control: Vec<SeedResult> =
        (0..SEEDS).into_par_iter().map(|s| agent_seed(s, &control_options)).collect();
    let control = aggregate(&control);
    eprintln!("reference {reference:?}\nhost      {host:?}\non-chip   {on_chip:?}\ncontrol   {control:?}");
    assert!(within_band(&on_chip, &reference), "on-chip {on_chip:?} outside the band of {reference:?}");
    assert!(
        !within_band(&control, &reference),
        "the on-chip negative control {control:?} passed the band of {reference:?}"
    );
    assert!(on_chip.converged.abs_diff(host.converged) <= 10, "host {host:?} vs on-chip {on_chip:?}");
    assert!((on_chip.mean_last100 - host.mean_last100).abs() <= 40.0, "host {host:?} vs on-chip {on_chip:?}");
}
