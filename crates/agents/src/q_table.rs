//! The tabular baseline: a dense Q-table over the same discretizer, ε-greedy.

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use gym::{
    derive_seed, unit_f64_from_u64, ConvergenceCriteria, Discretizer, DiscretizerConfig, DiscretizerError,
    Obs, Transition, STATE_DIMS,
};

use crate::graph::TransitionGraph;
use crate::metrics::{ParameterCount, TopologyRecorder, TopologyReport, TopologySnapshot};

/// Options of [`QTableAgent`].
///
/// The exploration schedule: episode `e` (0-based) explores with probability
/// `max(eps_min, eps0 * eps_decay^e)` (applied multiplicatively after every episode, floored),
/// picking a uniformly random action; otherwise it is greedy with ties broken uniformly at random.
/// Defaults: α 0.1, γ 0.99, ε from 1.0, ×0.99 per episode, floor 0.01, no bootstrap on failure.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct QTableOptions {
    pub discretizer: DiscretizerConfig,
    pub n_actions: usize,
    pub alpha: f64,
    pub gamma: f64,
    pub eps0: f64,
    pub eps_decay: f64,
    pub eps_min: f64,
    pub terminal_bootstrap: bool,
    pub criteria: ConvergenceCriteria,
}

impl Default for QTableOptions {
    fn default() -> Self {
        QTableOptions {
            discretizer: DiscretizerConfig::default(),
            n_actions: 2,
            alpha: 0.1,
            gamma: 0.99,
            eps0: 1.0,
            eps_decay: 0.99,
            eps_min: 0.01,
            terminal_bootstrap: false,
            criteria: ConvergenceCriteria::default(),
        }
    }
}

/// The largest table [`QTableAgent`] allocates (rows × actions).
pub const MAX_Q_TABLE_ENTRIES: u64 = 1 << 26;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QTableError {
    #[error("invalid discretizer: {0}")]
    Discretizer(#[from] DiscretizerError),
    #[error("n_actions must be at least 1")]
    NoActions,
    #[error("a table of {rows} rows x {n_actions} actions exceeds the limit of {limit} entries")]
    TooLarge { rows: u64, n_actions: usize, limit: u64 },
    #[error("learn() got action {action}, but the agent has {n_actions} actions")]
    ActionOutOfRange { action: usize, n_actions: usize },
    /// A deserialized agent (a training checkpoint) that this code could not have built.
    #[error("restored agent: {0}")]
    Restored(String),
}

pub const SEED_PURPOSE_Q_TABLE: u64 = 0x5154_4142_4c45; // "QTABLE"

/// ε-greedy tabular Q-learning. It also records the transition graph over the rows it visits, so
/// that it reports the same statistics as the graph agents.
#[derive(serde::Serialize, serde::Deserialize)]
pub struct QTableAgent {
    options: QTableOptions,
    discretizer: Discretizer,
    /// `row * n_actions + action`, every row allocated up front.
    q: Vec<f64>,
    rng: Pcg64,
    epsilon: f64,
    episode: usize,
    graph: TransitionGraph,
    recorder: TopologyRecorder,
}

impl std::fmt::Debug for QTableAgent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("QTableAgent")
            .field("options", &self.options)
            .field("epsilon", &self.epsilon)
            .finish_non_exhaustive()
    }
}

impl QTableAgent {
    pub fn new(options: QTableOptions, seed: u64) -> Result<Self, QTableError> {
        let discretizer = Discretizer::new(options.discretizer.clone())?;
        if options.n_actions == 0 {
            return Err(QTableError::NoActions);
        }
        let rows = discretizer.n_labels();
        let entries = rows.saturating_mul(options.n_actions as u64);
        if entries > MAX_Q_TABLE_ENTRIES {
            return Err(QTableError::TooLarge {
                rows,
                n_actions: options.n_actions,
                limit: MAX_Q_TABLE_ENTRIES,
            });
        }
        Ok(QTableAgent {
            q: vec![0.0; entries as usize],
            rng: Pcg64::seed_from_u64(derive_seed(seed, SEED_PURPOSE_Q_TABLE)),
            epsilon: options.eps0,
            episode: 0,
            graph: TransitionGraph::new(options.n_actions),
            recorder: TopologyRecorder::new(options.criteria),
            discretizer,
            options,
        })
    }

    pub fn options(&self) -> &QTableOptions {
        &self.options
    }
    /// Checks that a deserialized agent (a training checkpoint) is one this code could have built:
    /// its discretizer is its options', its table has a row per label, its graph its action count.
    pub fn check_restored(&self) -> Result<(), QTableError> {
        let bad = |m: String| Err(QTableError::Restored(m));
        let n = self.options.n_actions;
        if self.discretizer.config() != &self.options.discretizer || self.graph.n_actions() != n {
            return bad("its discretizer or graph is not the one its options name".into());
        }
        let entries = self.discretizer.n_labels().checked_mul(n as u64);
        if entries != Some(self.q.len() as u64) {
            return bad(format!("{} Q values, not one per label and action", self.q.len()));
        }
        if !(0.0..=1.0).contains(&self.epsilon) {
            return bad(format!("exploration probability {} is not in 0..=1", self.epsilon));
        }
        Ok(())
    }
    pub fn epsilon(&self) -> f64 {
        self.epsilon
    }
    /// The rows visited so far, as a graph (one neuron per visited row).
    pub fn graph(&self) -> &TransitionGraph {
        &self.graph
    }
    pub fn q_row(&self, obs: &Obs) -> &[f64] {
        let row = self.row(obs);
        &self.q[row * self.options.n_actions..(row + 1) * self.options.n_actions]
    }

    fn row(&self, obs: &Obs) -> usize {
        self.discretizer.dense_index(&self.discretizer.label(obs)) as usize
    }

    fn uniform_action(&mut self) -> usize {
        let n = self.options.n_actions;
        ((unit_f64_from_u64(self.rng.next_u64()) * n as f64) as usize).min(n - 1)
    }

    fn visit(&mut self, obs: &Obs) -> (crate::graph::NeuronId, gym::StateLabel) {
        let label = self.discretizer.label(obs);
        let (id, _) = self.graph.find_or_spawn(&label, self.episode);
        self.graph.visit(id);
        (id, label)
    }
}

impl gym::Agent for QTableAgent {
    type Error = QTableError;

    fn begin_episode(&mut self, episode: usize, obs: &Obs) -> Result<(), QTableError> {
        self.episode = episode;
        self.visit(obs);
        Ok(())
    }

    fn act(&mut self, obs: &Obs) -> Result<usize, QTableError> {
        if unit_f64_from_u64(self.rng.next_u64()) < self.epsilon {
            return Ok(self.uniform_action());
        }
        let row = self.q_row(obs);
        let best = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let n_best = row.iter().filter(|&&v| v == best).count();
        if n_best <= 1 {
            return Ok(row.iter().position(|&v| v == best).unwrap_or(0));
        }
        // Uniform among the tied actions.
        let ties: Vec<usize> = (0..row.len()).filter(|&a| row[a] == best).collect();
        let pick =
            ((unit_f64_from_u64(self.rng.next_u64()) * ties.len() as f64) as usize).min(ties.len() - 1);
        Ok(ties[pick])
    }

    fn learn(&mut self, t: &Transition) -> Result<(), QTableError> {
        let n = self.options.n_actions;
        if t.action >= n {
            return Err(QTableError::ActionOutOfRange { action: t.action, n_actions: n });
        }
        let pre = self.visit_pre(&t.obs);
        let (post, post_label) = self.visit(&t.next_obs);
        self.graph.add_edge(pre, t.action, post);

        let row = self.row(&t.obs);
        let next_row = self.discretizer.dense_index(&post_label) as usize;
        let next_best =
            self.q[next_row * n..(next_row + 1) * n].iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let bootstrap = if t.terminated && !self.options.terminal_bootstrap { 0.0 } else { next_best };
        let slot = row * n + t.action;
        let q = self.q[slot];
        self.q[slot] = q + self.options.alpha * (t.reward + self.options.gamma * bootstrap - q);
        Ok(())
    }

    fn end_episode(&mut self, _episode: usize, episode_return: f64) -> Result<(), QTableError> {
        self.recorder.end_episode(&self.graph, episode_return);
        self.epsilon = (self.epsilon * self.options.eps_decay).max(self.options.eps_min);
        Ok(())
    }
}

impl QTableAgent {
    fn visit_pre(&mut self, obs: &Obs) -> crate::graph::NeuronId {
        let label = self.discretizer.label(obs);
        // Already entered by begin_episode or the previous learn, so this only looks it up.
        self.graph.find_or_spawn(&label, self.episode).0
    }
}

impl TopologyReport for QTableAgent {
    fn topology_parts(&self) -> (&TransitionGraph, &TopologyRecorder) {
        (&self.graph, &self.recorder)
    }
    fn parameter_count(&self) -> ParameterCount {
        let rows = self.discretizer.n_labels() as usize;
        ParameterCount {
            q_values: rows * self.options.n_actions,
            q_values_meaning: format!("{rows} table rows x {} actions", self.options.n_actions),
            parameters: rows * STATE_DIMS,
            parameters_meaning: format!(
                "{rows} table rows x fan-in {STATE_DIMS} (the state inputs), the paper's convention"
            ),
        }
    }
    fn topology(&self) -> TopologySnapshot {
        // Q and V of each visited row, laid out by neuron id.
        let n = self.options.n_actions;
        let mut q = Vec::with_capacity(self.graph.n_neurons() * n);
        let mut values = Vec::with_capacity(self.graph.n_neurons());
        for label in self.graph.labels() {
            let row = self.discretizer.dense_index(label) as usize;
            let slice = &self.q[row * n..(row + 1) * n];
            q.extend_from_slice(slice);
            values.push(slice.iter().copied().fold(f64::NEG_INFINITY, f64::max));
        }
        crate::metrics::topology_from(&self.graph, &q, &values)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gym::{run_episodes, CartPole, RunOptions};

    #[test]
    fn parameter_counts_are_the_papers() {
        let agent = QTableAgent::new(QTableOptions::default(), 0).unwrap();
        let count = agent.parameter_count();
        assert_eq!(count.q_values, 20_000);
        assert_eq!(count.parameters, 40_000);
        assert!(count.parameters_meaning.contains("fan-in 4"));
    }

    #[test]
    fn epsilon_schedule_and_learning() {
        let mut env = CartPole::new(500);
        let mut agent = QTableAgent::new(QTableOptions::default(), 1).unwrap();
        let out = run_episodes(
            &mut env,
            &mut agent,
            &RunOptions { episodes: 300, seed: 1, ..RunOptions::default() },
        );
        assert!(out.error.is_none());
        let expected = (0..300).fold(1.0f64, |e, _| (e * 0.99).max(0.01));
        assert_eq!(agent.epsilon(), expected);
        let r = out.returns();
        let early = r[..50].iter().sum::<f64>() / 50.0;
        let late = r[250..].iter().sum::<f64>() / 50.0;
        assert!(late > early, "no learning: first 50 mean {early}, last 50 mean {late}");
        assert_eq!(agent.stats_history().len(), 300);
        assert!(agent.graph().n_neurons() > 10);
        assert!(QTableAgent::new(QTableOptions { n_actions: 0, ..QTableOptions::default() }, 0).is_err());
    }
}
