//! The two convergence rules the paper's results are counted with.

/// Threshold and window shared by both rules (the paper: 200 over 20 episodes).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ConvergenceCriteria {
    pub threshold: f64,
    pub window: usize,
}

impl Default for ConvergenceCriteria {
    fn default() -> Self {
        ConvergenceCriteria { threshold: 200.0, window: 20 }
    }
}

/// Which rule decides "converged" where only one can (e.g. stopping early).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum ConvergenceRule {
    /// The paper's: `window` consecutive returns >= threshold; converged at the episode ending the run.
    Streak,
    /// The first episode `e >= window` whose mean over the last `window` returns is >= threshold.
    MovingAverage,
}

/// The 1-based episodes at which each rule was first met, `None` if never.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct Convergence {
    pub streak_episode: Option<usize>,
    pub ma_episode: Option<usize>,
}

impl Convergence {
    pub fn episode(&self, rule: ConvergenceRule) -> Option<usize> {
        match rule {
            ConvergenceRule::Streak => self.streak_episode,
            ConvergenceRule::MovingAverage => self.ma_episode,
        }
    }
}

/// Follows both rules one return at a time, so agents and runners can react the moment a rule is met.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ConvergenceTracker {
    criteria: ConvergenceCriteria,
    recent: std::collections::VecDeque<f64>,
    episodes_seen: usize,
    current_streak: usize,
    found: Convergence,
}

impl ConvergenceTracker {
    pub fn new(criteria: ConvergenceCriteria) -> Self {
        ConvergenceTracker {
            criteria,
            recent: std::collections::VecDeque::with_capacity(criteria.window + 1),
            episodes_seen: 0,
            current_streak: 0,
            found: Convergence::default(),
        }
    }

    /// Records the next episode's return and says what has been found so far.
    pub fn push(&mut self, episode_return: f64) -> Convergence {
        let window = self.criteria.window.max(1);
        self.episodes_seen += 1;
        self.current_streak =
            if episode_return >= self.criteria.threshold { self.current_streak + 1 } else { 0 };
        if self.found.streak_episode.is_none() && self.current_streak >= window {
            self.found.streak_episode = Some(self.episodes_seen);
        }
        self.recent.push_back(episode_return);
        if self.recent.len() > window {
            self.recent.pop_front();
        }
        if self.found.ma_episode.is_none() && self.recent.len() == window {
            // Summed afresh each time: returns are whole numbers, so the sum is exact either way,
            // and this keeps non-integer returns free of running-sum drift.
            let mean = self.recent.iter().sum::<f64>() / window as f64;
            if mean >= self.criteria.threshold {
                self.found.ma_episode = Some(self.episodes_seen);
            }
        }
        self.found
    }

    pub fn found(&self) -> Convergence {
        self.found
    }
    pub fn criteria(&self) -> ConvergenceCriteria {
        self.criteria
    }
}

/// Both rules over a whole list of returns.
pub fn convergence(returns: &[f64], criteria: ConvergenceCriteria) -> Convergence {
    let mut tracker = ConvergenceTracker::new(criteria);
    for &r in returns {
        tracker.push(r);
    }
    tracker.found()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streak_and_moving_average_differ() {
        let c = ConvergenceCriteria::default();
        let mut returns = vec![10.0; 5];
        returns.extend(std::iter::repeat_n(500.0, 10));
        returns.extend(std::iter::repeat_n(150.0, 5));
        // 10 x 500 + 5 x 150 + 5 x 10 = 5800 over 20: MA met at episode 20 already.
        let found = convergence(&returns, c);
        assert_eq!(found.ma_episode, Some(20));
        assert_eq!(found.streak_episode, None);
        let all = vec![200.0; 25];
        let found = convergence(&all, c);
        assert_eq!(found, Convergence { streak_episode: Some(20), ma_episode: Some(20) });
        assert_eq!(convergence(&[500.0; 19], c), Convergence::default());
    }
}
