//! What every agent reports besides its returns: graph statistics per episode, snapshots at
//! convergence and at the end, parameter counts, and the final topology for export.

use gym::{Convergence, ConvergenceCriteria, ConvergenceTracker};

use crate::graph::{GraphSnapshot, GraphStats, TransitionGraph};

/// A model-size figure with what it counts, because the paper's columns mean different things for
/// different agents.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ParameterCount {
    pub q_values: usize,
    pub q_values_meaning: String,
    /// The paper's "parameters" column.
    pub parameters: usize,
    pub parameters_meaning: String,
}

/// One node of an exported topology.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TopologyNode {
    /// The paper's label, e.g. `3_4_6_5_`.
    pub label: String,
    pub in_degree: usize,
    pub out_degree: usize,
    pub visits: u64,
    /// The neuron's value V (max over its Q).
    pub value: f64,
    pub spawn_episode: usize,
}

/// One distinct `(pre, action, post)` edge of an exported topology.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TopologyEdge {
    pub source: usize,
    pub target: usize,
    pub action: usize,
    /// Q of the synapse `(source, action)`.
    pub q: f64,
    /// Whether `action` is the greedy choice at `source` (the open gate).
    pub gate_open: bool,
}

/// The graph as it stands, with node indices = neuron ids.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct TopologySnapshot {
    pub nodes: Vec<TopologyNode>,
    pub edges: Vec<TopologyEdge>,
}

/// Reporting shared by the agents that grow a [`TransitionGraph`].
pub trait TopologyReport {
    /// The state graph and its per-episode bookkeeping, from which the statistics below are read.
    fn topology_parts(&self) -> (&TransitionGraph, &TopologyRecorder);
    /// The graph statistics after each finished episode (entry `e` = after episode `e`, 0-based).
    fn stats_history(&self) -> &[GraphStats] {
        self.topology_parts().1.history()
    }
    /// Statistics at the first episode meeting the moving-average rule, if it was met.
    fn snapshot_at_convergence(&self) -> Option<&GraphSnapshot> {
        self.topology_parts().1.at_convergence()
    }
    /// Statistics as they stand now (after the last finished episode).
    fn snapshot_now(&self) -> GraphSnapshot {
        let (graph, recorder) = self.topology_parts();
        graph.snapshot(recorder.episodes_recorded())
    }
    /// Both rules over the returns seen so far.
    fn convergence(&self) -> Convergence {
        self.topology_parts().1.convergence()
    }
    fn parameter_count(&self) -> ParameterCount;
    fn topology(&self) -> TopologySnapshot;
}

/// Per-episode bookkeeping an agent embeds: the statistics history and the snapshot taken the moment
/// the moving-average rule is met (the paper counts its network at convergence).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct TopologyRecorder {
    tracker: ConvergenceTracker,
    history: Vec<GraphStats>,
    at_convergence: Option<GraphSnapshot>,
}

impl TopologyRecorder {
    pub fn new(criteria: ConvergenceCriteria) -> Self {
        TopologyRecorder {
            tracker: ConvergenceTracker::new(criteria),
            history: Vec::new(),
            at_convergence: None,
        }
    }

    /// Call once per finished episode, after the episode's last update.
    pub fn end_episode(&mut self, graph: &TransitionGraph, episode_return: f64) {
        self.history.push(graph.stats());
        let found = self.tracker.push(episode_return);
        if self.at_convergence.is_none() {
            if let Some(episode) = found.ma_episode {
                self.at_convergence = Some(graph.snapshot(episode));
            }
        }
    }

    pub fn history(&self) -> &[GraphStats] {
        &self.history
    }
    pub fn at_convergence(&self) -> Option<&GraphSnapshot> {
        self.at_convergence.as_ref()
    }
    pub fn convergence(&self) -> Convergence {
        self.tracker.found()
    }
    pub fn episodes_recorded(&self) -> usize {
        self.history.len()
    }
}

/// The greedy action over `q` with ties going to the lowest action (TRAINING.md: ties pick 0).
pub fn greedy_first(q: &[f64]) -> usize {
    let mut best = 0;
    for a in 1..q.len() {
        if q[a] > q[best] {
            best = a;
        }
    }
    best
}

/// Builds the exported topology from a graph and a flat `neuron * n_actions + action` Q array.
pub fn topology_from(graph: &TransitionGraph, q: &[f64], values: &[f64]) -> TopologySnapshot {
    let n_actions = graph.n_actions();
    let nodes = (0..graph.n_neurons())
        .map(|n| TopologyNode {
            label: graph.labels()[n].to_string(),
            in_degree: graph.in_degrees()[n],
            out_degree: graph.out_degrees()[n],
            visits: graph.visits()[n],
            value: values[n],
            spawn_episode: graph.spawn_episodes()[n],
        })
        .collect();
    let edges = graph
        .edges()
        .into_iter()
        .map(|(pre, action, post)| {
            let row = &q[pre.index() * n_actions..(pre.index() + 1) * n_actions];
            TopologyEdge {
                source: pre.index(),
                target: post.index(),
                action,
                q: row[action],
                gate_open: greedy_first(row) == action,
            }
        })
        .collect();
    TopologySnapshot { nodes, edges }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ties_pick_the_first_action() {
        assert_eq!(greedy_first(&[0.0, 0.0]), 0);
        assert_eq!(greedy_first(&[0.0, 1e-300]), 1);
        assert_eq!(greedy_first(&[2.0, 1.0, 2.0]), 0);
    }
}
