//! The growing state graph and its statistics (TRAINING.md "Statistics"), shared by every agent that
//! reports a topology: synaptic Q-learning, the Q-table (over the states it visited) and the BMU agents.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use gym::StateLabel;

/// A neuron (one discretized state) in spawn order: 0, 1, 2, ...
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize)]
pub struct NeuronId(pub u32);

impl NeuronId {
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// TRAINING.md's graph statistics at one moment.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct GraphStats {
    /// Labels spawned.
    pub neurons: usize,
    /// One Q value per neuron and action.
    pub q_params: usize,
    /// Distinct `(pre, action, post)`.
    pub synapse_edges: usize,
    /// Distinct `(pre, post)`, self-loops included.
    pub neuron_edges: usize,
    /// `neuron_edges / neurons` (the average in-degree = the average out-degree).
    pub avg_fanin: f64,
    /// `synapse_edges / neurons`.
    pub avg_fanin_syn: f64,
    /// The most distinct predecessors of one neuron.
    pub max_indeg: usize,
    /// The largest in + out over distinct `(pre, post)` pairs (a self-loop counts once in each).
    pub max_degree: usize,
    /// The most distinct neighbours other than itself.
    pub max_undirected_degree: usize,
    /// Neurons `k` with an edge `(k, k)`.
    pub self_loops: usize,
    /// The paper's "parameters" column: neurons × fan-in, i.e. `neuron_edges`.
    pub parameters: usize,
}

/// Degree histograms: entry `d` is the number of neurons with degree `d`.
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct DegreeDistribution {
    pub in_degree: Vec<usize>,
    pub out_degree: Vec<usize>,
    /// in + out per neuron, over distinct `(pre, post)` pairs.
    pub total_degree: Vec<usize>,
}

/// Statistics at the end of a given episode, with the degree histograms.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GraphSnapshot {
    /// 1-based: the statistics after this many episodes.
    pub after_episode: usize,
    pub stats: GraphStats,
    pub degrees: DegreeDistribution,
}

/// Hashes a label by packing its four bin indices into one u64 and mixing (the default SipHash
/// costs more than the rest of a CartPole step).
#[derive(Default)]
struct LabelHasher(u64);

impl Hasher for LabelHasher {
    fn finish(&self) -> u64 {
        let z = self.0.wrapping_mul(0x9e37_79b9_7f4a_7c15);
        z ^ (z >> 29)
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(8) ^ u64::from(b)).wrapping_mul(0x100_0000_01b3);
        }
    }
    fn write_u64(&mut self, value: u64) {
        self.0 = (self.0.rotate_left(5) ^ value).wrapping_mul(0x517c_c1b7_2722_0a95);
    }
}

fn label_key(label: &StateLabel) -> u64 {
    let [a, b, c, d] = label.0;
    (u64::from(a) << 48) | (u64::from(b) << 32) | (u64::from(c) << 16) | u64::from(d)
}

/// Neurons by label, their spawn episode and visit count, the distinct `(pre, action, post)` edges,
/// and the statistics kept up to date edge by edge (so recording them every episode is free).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct TransitionGraph {
    n_actions: usize,
    labels: Vec<StateLabel>,
    spawn_episode: Vec<usize>,
    visits: Vec<u64>,
    by_label: HashMap<u64, NeuronId, BuildHasherDefault<LabelHasher>>,
    /// Distinct successors per synapse, indexed `pre * n_actions + action`, in insertion order.
    successors: Vec<Vec<NeuronId>>,
    in_degree: Vec<usize>,
    out_degree: Vec<usize>,
    undirected_degree: Vec<usize>,
    synapse_edges: usize,
    neuron_edges: usize,
    self_loops: usize,
    max_indeg: usize,
    max_degree: usize,
    max_undirected_degree: usize,
}

impl TransitionGraph {
    pub fn new(n_actions: usize) -> Self {
        TransitionGraph {
            n_actions,
            labels: Vec::new(),
            spawn_episode: Vec::new(),
            visits: Vec::new(),
            by_label: HashMap::default(),
            successors: Vec::new(),
            in_degree: Vec::new(),
            out_degree: Vec::new(),
            undirected_degree: Vec::new(),
            synapse_edges: 0,
            neuron_edges: 0,
            self_loops: 0,
            max_indeg: 0,
            max_degree: 0,
            max_undirected_degree: 0,
        }
    }

    pub fn n_actions(&self) -> usize {
        self.n_actions
    }
    pub fn n_neurons(&self) -> usize {
        self.labels.len()
    }
    pub fn find(&self, label: &StateLabel) -> Option<NeuronId> {
        self.by_label.get(&label_key(label)).copied()
    }

    /// Adds a neuron for a label that has none yet; returns the existing one otherwise.
    /// The bool says whether it was spawned now.
    pub fn find_or_spawn(&mut self, label: &StateLabel, episode: usize) -> (NeuronId, bool) {
        if let Some(id) = self.find(label) {
            return (id, false);
        }
        let id = NeuronId(self.labels.len() as u32);
        self.by_label.insert(label_key(label), id);
        self.labels.push(*label);
        self.spawn_episode.push(episode);
        self.visits.push(0);
        self.successors.extend(std::iter::repeat_with(Vec::new).take(self.n_actions));
        self.in_degree.push(0);
        self.out_degree.push(0);
        self.undirected_degree.push(0);
        (id, true)
    }

    /// Counts one arrival in `neuron` (an episode's first state or a step's next state).
    pub fn visit(&mut self, neuron: NeuronId) {
        self.visits[neuron.index()] += 1;
    }

    pub fn label(&self, neuron: NeuronId) -> StateLabel {
        self.labels[neuron.index()]
    }
    pub fn labels(&self) -> &[StateLabel] {
        &self.labels
    }
    /// 0-based episode in which each neuron was spawned.
    pub fn spawn_episodes(&self) -> &[usize] {
        &self.spawn_episode
    }
    pub fn visits(&self) -> &[u64] {
        &self.visits
    }
    /// Distinct predecessors per neuron.
    pub fn in_degrees(&self) -> &[usize] {
        &self.in_degree
    }
    /// Distinct successors per neuron.
    pub fn out_degrees(&self) -> &[usize] {
        &self.out_degree
    }

    /// The distinct successors of synapse `(pre, action)`, in the order they were first seen.
    pub fn successors(&self, pre: NeuronId, action: usize) -> &[NeuronId] {
        &self.successors[pre.index() * self.n_actions + action]
    }

    fn has_pair(&self, pre: NeuronId, post: NeuronId) -> bool {
        let base = pre.index() * self.n_actions;
        self.successors[base..base + self.n_actions].iter().any(|s| s.contains(&post))
    }

    /// Records the edge `(pre, action, post)`; repeated edges are counted once. Both neurons must exist
    /// and `action < n_actions`.
    pub fn add_edge(&mut self, pre: NeuronId, action: usize, post: NeuronId) {
        let slot = pre.index() * self.n_actions + action;
        if self.successors[slot].contains(&post) {
            return;
        }
        let new_pair = !self.has_pair(pre, post);
        let new_neighbours = pre != post && new_pair && !self.has_pair(post, pre);
        self.successors[slot].push(post);
        self.synapse_edges += 1;
        if !new_pair {
            return;
        }
        self.neuron_edges += 1;
        let (p, q) = (pre.index(), post.index());
        self.in_degree[q] += 1;
        self.out_degree[p] += 1;
        if p == q {
            self.self_loops += 1;
        }
        self.max_indeg = self.max_indeg.max(self.in_degree[q]);
        self.max_degree = self
            .max_degree
            .max(self.in_degree[q] + self.out_degree[q])
            .max(self.in_degree[p] + self.out_degree[p]);
        if new_neighbours {
            self.undirected_degree[p] += 1;
            self.undirected_degree[q] += 1;
            self.max_undirected_degree =
                self.max_undirected_degree.max(self.undirected_degree[p]).max(self.undirected_degree[q]);
        }
    }

    /// All distinct `(pre, action, post)`, sorted.
    pub fn edges(&self) -> Vec<(NeuronId, usize, NeuronId)> {
        let mut edges = Vec::with_capacity(self.synapse_edges);
        for (slot, posts) in self.successors.iter().enumerate() {
            let pre = NeuronId((slot / self.n_actions) as u32);
            for &post in posts {
                edges.push((pre, slot % self.n_actions, post));
            }
        }
        edges.sort_unstable();
        edges
    }

    pub fn stats(&self) -> GraphStats {
        let neurons = self.labels.len();
        let per_neuron = |count: usize| if neurons == 0 { 0.0 } else { count as f64 / neurons as f64 };
        GraphStats {
            neurons,
            q_params: self.n_actions * neurons,
            synapse_edges: self.synapse_edges,
            neuron_edges: self.neuron_edges,
            avg_fanin: per_neuron(self.neuron_edges),
            avg_fanin_syn: per_neuron(self.synapse_edges),
            max_indeg: self.max_indeg,
            max_degree: self.max_degree,
            max_undirected_degree: self.max_undirected_degree,
            self_loops: self.self_loops,
            parameters: self.neuron_edges,
        }
    }

    pub fn degree_distribution(&self) -> DegreeDistribution {
        fn histogram(values: impl Iterator<Item = usize>) -> Vec<usize> {
            let mut counts = Vec::new();
            for v in values {
                if counts.len() <= v {
                    counts.resize(v + 1, 0);
                }
                counts[v] += 1;
            }
            counts
        }
        DegreeDistribution {
            in_degree: histogram(self.in_degree.iter().copied()),
            out_degree: histogram(self.out_degree.iter().copied()),
            total_degree: histogram(self.in_degree.iter().zip(&self.out_degree).map(|(i, o)| i + o)),
        }
    }

    pub fn snapshot(&self, after_episode: usize) -> GraphSnapshot {
        GraphSnapshot { after_episode, stats: self.stats(), degrees: self.degree_distribution() }
    }

    /// Checks a graph read back from a checkpoint against itself, before anything indexes by it:
    /// every per-neuron vector one entry per label, the label index naming each label's own
    /// neuron, every successor an existing neuron (once per synapse), the degree counts and
    /// statistics those edges give, and spawn episodes in order among the `episodes_run`.
    pub fn check_restored(&self, episodes_run: usize) -> Result<(), String> {
        let n = self.labels.len();
        let per_neuron = [
            self.spawn_episode.len(),
            self.visits.len(),
            self.in_degree.len(),
            self.out_degree.len(),
            self.undirected_degree.len(),
            self.by_label.len(),
        ];
        if per_neuron.iter().any(|&len| len != n) {
            return Err("its per-neuron vectors are not one entry per label".into());
        }
        if self.n_actions == 0 || n.checked_mul(self.n_actions) != Some(self.successors.len()) {
            return Err("its synapses are not one per label and action".into());
        }
        for (i, label) in self.labels.iter().enumerate() {
            if self.find(label).map(NeuronId::index) != Some(i) {
                return Err("its label index does not name each label's own neuron".into());
            }
        }
        if self.spawn_episode.windows(2).any(|w| w[0] > w[1])
            || self.spawn_episode.last().is_some_and(|&e| e > episodes_run)
        {
            return Err("its spawn episodes are not among the episodes run, in order".into());
        }
        if self.visits.iter().any(|&v| v > MAX_RESTORED_VISITS) {
            return Err("a neuron has more visits than any run makes".into());
        }
        // The statistics the edges give, counted from scratch.
        let mut pairs = std::collections::BTreeSet::new();
        let mut neighbours = std::collections::BTreeSet::new();
        let mut synapse_edges = 0;
        for (slot, posts) in self.successors.iter().enumerate() {
            let pre = slot / self.n_actions;
            let mut seen = std::collections::BTreeSet::new();
            for &post in posts {
                if post.index() >= n || !seen.insert(post) {
                    return Err("a synapse names a missing neuron or one neuron twice".into());
                }
                synapse_edges += 1;
                pairs.insert((pre, post.index()));
                if pre != post.index() {
                    neighbours.insert((pre.min(post.index()), pre.max(post.index())));
                }
            }
        }
        let (mut in_degree, mut out_degree, mut undirected) = (vec![0; n], vec![0; n], vec![0; n]);
        for &(p, q) in &pairs {
            in_degree[q] += 1;
            out_degree[p] += 1;
        }
        for &(p, q) in &neighbours {
            undirected[p] += 1;
            undirected[q] += 1;
        }
        let max = |v: &[usize]| v.iter().copied().max().unwrap_or(0);
        let total: Vec<usize> = in_degree.iter().zip(&out_degree).map(|(i, o)| i + o).collect();
        let consistent = self.in_degree == in_degree
            && self.out_degree == out_degree
            && self.undirected_degree == undirected
            && self.synapse_edges == synapse_edges
            && self.neuron_edges == pairs.len()
            && self.self_loops == pairs.iter().filter(|(p, q)| p == q).count()
            && self.max_indeg == max(&in_degree)
            && self.max_degree == max(&total)
            && self.max_undirected_degree == max(&undirected);
        if !consistent {
            return Err("its degree counts and statistics are not those of its edges".into());
        }
        Ok(())
    }
}

/// Visits past this are not reachable by any run (one per environment step) and could overflow.
const MAX_RESTORED_VISITS: u64 = 1 << 53;

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::{HashMap as Map, HashSet};

    fn label(i: u16) -> StateLabel {
        StateLabel([i, 0, 0, 0])
    }

    /// The statistics recomputed from the edge list alone, as TRAINING.md defines them.
    fn from_scratch(n: usize, edges: &[(usize, usize, usize)]) -> GraphStats {
        let syn: HashSet<_> = edges.iter().copied().collect();
        let pairs: HashSet<(usize, usize)> = syn.iter().map(|&(i, _, k)| (i, k)).collect();
        let mut indeg = vec![0; n];
        let mut outdeg = vec![0; n];
        let mut und: Map<usize, HashSet<usize>> = Map::new();
        for &(i, k) in &pairs {
            indeg[k] += 1;
            outdeg[i] += 1;
            if i != k {
                und.entry(i).or_default().insert(k);
                und.entry(k).or_default().insert(i);
            }
        }
        GraphStats {
            neurons: n,
            q_params: 2 * n,
            synapse_edges: syn.len(),
            neuron_edges: pairs.len(),
            avg_fanin: pairs.len() as f64 / n as f64,
            avg_fanin_syn: syn.len() as f64 / n as f64,
            max_indeg: *indeg.iter().max().unwrap(),
            max_degree: (0..n).map(|j| indeg[j] + outdeg[j]).max().unwrap(),
            max_undirected_degree: und.values().map(|s| s.len()).max().unwrap_or(0),
            self_loops: pairs.iter().filter(|(i, k)| i == k).count(),
            parameters: pairs.len(),
        }
    }

    #[test]
    fn incremental_stats_match_a_recount() {
        let mut graph = TransitionGraph::new(2);
        let mut edges = Vec::new();
        // A deterministic pseudo-random edge stream over 12 neurons, with repeats and self-loops.
        let mut x = 12345u64;
        for _ in 0..300 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let (i, a, k) = (((x >> 33) % 12) as u16, ((x >> 20) % 2) as usize, ((x >> 40) % 12) as u16);
            let (pi, _) = graph.find_or_spawn(&label(i), 0);
            let (pk, _) = graph.find_or_spawn(&label(k), 0);
            graph.add_edge(pi, a, pk);
            edges.push((pi.index(), a, pk.index()));
            assert_eq!(graph.stats(), from_scratch(graph.n_neurons(), &edges));
        }
        let dist = graph.degree_distribution();
        assert_eq!(dist.in_degree.iter().sum::<usize>(), graph.n_neurons());
        assert_eq!(graph.edges().len(), graph.stats().synapse_edges);
    }

    #[test]
    fn spawn_is_idempotent_per_label() {
        let mut graph = TransitionGraph::new(2);
        assert_eq!(graph.find_or_spawn(&label(3), 0), (NeuronId(0), true));
        assert_eq!(graph.find_or_spawn(&label(4), 1), (NeuronId(1), true));
        assert_eq!(graph.find_or_spawn(&label(3), 2), (NeuronId(0), false));
        assert_eq!(graph.spawn_episodes(), &[0, 1]);
        assert_eq!(graph.stats().avg_fanin, 0.0);
    }

    #[test]
    fn restored_graphs_are_checked_against_themselves() {
        let mut graph = TransitionGraph::new(2);
        for (i, episode) in [(3u16, 0usize), (4, 1), (5, 1)] {
            graph.find_or_spawn(&label(i), episode);
        }
        graph.add_edge(NeuronId(0), 1, NeuronId(1));
        graph.add_edge(NeuronId(1), 0, NeuronId(1));
        graph.add_edge(NeuronId(2), 0, NeuronId(0));
        assert_eq!(graph.check_restored(2), Ok(()));
        assert!(graph.check_restored(0).is_err(), "spawned in an episode not run");
        let edits: [fn(&mut TransitionGraph); 5] = [
            |g| g.in_degree[0] += 1,
            |g| g.successors[0].push(NeuronId(7)),
            |g| g.successors[2].push(NeuronId(1)),
            |g| g.labels.swap(0, 1),
            |g| g.max_degree = 1 << 40,
        ];
        for (k, edit) in edits.iter().enumerate() {
            let mut forged = graph.clone();
            edit(&mut forged);
            assert!(forged.check_restored(2).is_err(), "edit {k} is refused");
        }
    }
}
