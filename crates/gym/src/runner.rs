//! The episode loop every agent runs in, and the paper's reward shaping.

use crate::agent::{Agent, Env, StepResult, Transition};
use crate::convergence::{Convergence, ConvergenceCriteria, ConvergenceRule, ConvergenceTracker};

/// The reward the agent learns from, derived from the environment's step.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum RewardShaping {
    /// The environment's reward unchanged.
    None,
    /// The paper's: the given reward (−10) on a real failure (`terminated`), the environment's reward
    /// otherwise. A truncated step is not a failure and keeps its +1, unless the pole also fell on it.
    FailurePenalty(f64),
}

impl Default for RewardShaping {
    fn default() -> Self {
        RewardShaping::FailurePenalty(PAPER_FAILURE_REWARD)
    }
}

/// The paper's reward on a failing step.
pub const PAPER_FAILURE_REWARD: f64 = -10.0;

impl RewardShaping {
    pub fn shape(&self, step: &StepResult) -> f64 {
        match *self {
            RewardShaping::None => step.reward,
            RewardShaping::FailurePenalty(fail) => {
                if step.terminated {
                    fail
                } else {
                    step.reward
                }
            }
        }
    }
}

/// How many episodes to run and how.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOptions {
    pub episodes: usize,
    /// The seed of the first `reset`; later episodes keep drawing from the same stream.
    pub seed: u64,
    pub shaping: RewardShaping,
    pub criteria: ConvergenceCriteria,
    /// Stop after the episode at which this rule is first met.
    pub stop_at_convergence: Option<ConvergenceRule>,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            episodes: 500,
            seed: 0,
            shaping: RewardShaping::default(),
            criteria: ConvergenceCriteria::default(),
            stop_at_convergence: None,
        }
    }
}

/// One finished episode.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpisodeRecord {
    /// 0-based.
    pub episode: usize,
    /// The gymnasium return (sum of the environment's rewards, not the shaped ones).
    pub episode_return: f64,
    pub steps: usize,
    pub terminated: bool,
    pub truncated: bool,
}

/// Why a run stopped before its last episode.
#[derive(Debug, thiserror::Error)]
pub enum RunError<E: std::error::Error + 'static> {
    #[error("episode {episode}, step {step}: {source}")]
    Agent {
        episode: usize,
        /// Steps completed in that episode before the failing call.
        step: usize,
        #[source]
        source: E,
    },
    /// The agent broke the protocol: a bug in the agent, not the user's doing.
    #[error("episode {episode}, step {step}: the agent chose action {action}, but the environment has {n_actions}")]
    ActionOutOfRange { episode: usize, step: usize, action: usize, n_actions: usize },
}

/// Everything a run produced: the finished episodes and, if it stopped early on an error, the error.
/// An episode cut short by the error is not in `episodes`.
#[derive(Debug)]
pub struct RunOutcome<E: std::error::Error + 'static> {
    pub episodes: Vec<EpisodeRecord>,
    pub convergence: Convergence,
    pub error: Option<RunError<E>>,
}

impl<E: std::error::Error + 'static> RunOutcome<E> {
    pub fn returns(&self) -> Vec<f64> {
        self.episodes.iter().map(|e| e.episode_return).collect()
    }
    /// Total environment steps over the finished episodes.
    pub fn total_steps(&self) -> usize {
        self.episodes.iter().map(|e| e.steps).sum()
    }
}

/// Drives `agent` in `env` for `options.episodes` episodes: `reset` (seeded on the first episode
/// only), `begin_episode`, then per step `act`, `step`, `learn` until terminated or truncated, then
/// `end_episode` with the gymnasium return.
pub fn run_episodes<En: Env + ?Sized, A: Agent + ?Sized>(
    env: &mut En,
    agent: &mut A,
    options: &RunOptions,
) -> RunOutcome<A::Error> {
    run_episodes_observed(env, agent, options, &mut |_| {})
}

/// [`run_episodes`], calling `on_episode` after every finished episode (progress bars, logging).
pub fn run_episodes_observed<En: Env + ?Sized, A: Agent + ?Sized>(
    env: &mut En,
    agent: &mut A,
    options: &RunOptions,
    on_episode: &mut dyn FnMut(&EpisodeRecord),
) -> RunOutcome<A::Error> {
    let mut tracker = ConvergenceTracker::new(options.criteria);
    let mut episodes = Vec::with_capacity(options.episodes);
    let end =
        run_episode_span(env, agent, options, 0..options.episodes, &mut episodes, &mut tracker, on_episode);
    let error = match end {
        SpanEnd::Failed(e) => Some(e),
        SpanEnd::Continue | SpanEnd::Converged => None,
    };
    RunOutcome { episodes, convergence: tracker.found(), error }
}

/// How a span of episodes ended.
#[derive(Debug)]
pub enum SpanEnd<E: std::error::Error + 'static> {
    /// Every episode of the span ran; the run may go on.
    Continue,
    /// `options.stop_at_convergence` was met: the run is over.
    Converged,
    /// The agent failed: the run is over, with every finished episode kept.
    Failed(RunError<E>),
}

/// Runs episodes `span` of the run `options` describes, appending to `episodes` and feeding
/// `tracker`: the loop of [`run_episodes_observed`] cut into pieces, so that a caller can save the
/// agent and environment between spans (checkpoints) and continue later. Running `0..a` then `a..b`
/// with the same env, agent and tracker is exactly running `0..b`. The environment is reseeded only
/// at episode 0.
pub fn run_episode_span<En: Env + ?Sized, A: Agent + ?Sized>(
    env: &mut En,
    agent: &mut A,
    options: &RunOptions,
    span: std::ops::Range<usize>,
    episodes: &mut Vec<EpisodeRecord>,
    tracker: &mut ConvergenceTracker,
    on_episode: &mut dyn FnMut(&EpisodeRecord),
) -> SpanEnd<A::Error> {
    let n_actions = env.n_actions();
    'episodes: for episode in span {
        let mut obs = env.reset(if episode == 0 { Some(options.seed) } else { None });
        let agent_error = |step, source| RunError::Agent { episode, step, source };
        if let Err(e) = agent.begin_episode(episode, &obs) {
            return SpanEnd::Failed(agent_error(0, e));
        }
        let mut episode_return = 0.0;
        let mut steps = 0;
        let (terminated, truncated) = loop {
            let action = match agent.act(&obs) {
                Ok(a) => a,
                Err(e) => return SpanEnd::Failed(agent_error(steps, e)),
            };
            if action >= n_actions {
                return SpanEnd::Failed(RunError::ActionOutOfRange {
                    episode,
                    step: steps,
                    action,
                    n_actions,
                });
            }
            let step = env.step(action);
            steps += 1;
            episode_return += step.reward;
            let transition = Transition {
                obs,
                action,
                reward: options.shaping.shape(&step),
                next_obs: step.obs,
                terminated: step.terminated,
                truncated: step.truncated,
            };
            if let Err(e) = agent.learn(&transition) {
                return SpanEnd::Failed(agent_error(steps - 1, e));
            }
            obs = step.obs;
            if step.terminated || step.truncated {
                break (step.terminated, step.truncated);
            }
        };
        if let Err(e) = agent.end_episode(episode, episode_return) {
            return SpanEnd::Failed(agent_error(steps, e));
        }
        let record = EpisodeRecord { episode, episode_return, steps, terminated, truncated };
        on_episode(&record);
        episodes.push(record);
        let found = tracker.push(episode_return);
        if let Some(rule) = options.stop_at_convergence {
            if found.episode(rule).is_some() {
                break 'episodes;
            }
        }
    }
    match options.stop_at_convergence {
        Some(rule) if tracker.found().episode(rule).is_some() => SpanEnd::Converged,
        _ => SpanEnd::Continue,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cartpole::CartPole;
    use crate::Obs;

    #[derive(Debug, thiserror::Error)]
    #[error("out of budget")]
    struct OutOfBudget;

    /// Always pushes right; fails once it has learned from `budget` steps.
    struct PushRight {
        budget: usize,
        learned: usize,
        rewards: Vec<f64>,
        ends: Vec<(usize, f64)>,
    }

    impl Agent for PushRight {
        type Error = OutOfBudget;
        fn begin_episode(&mut self, _episode: usize, _obs: &Obs) -> Result<(), OutOfBudget> {
            Ok(())
        }
        fn act(&mut self, _obs: &Obs) -> Result<usize, OutOfBudget> {
            Ok(1)
        }
        fn learn(&mut self, t: &Transition) -> Result<(), OutOfBudget> {
            if self.learned == self.budget {
                return Err(OutOfBudget);
            }
            self.learned += 1;
            self.rewards.push(t.reward);
            Ok(())
        }
        fn end_episode(&mut self, episode: usize, r: f64) -> Result<(), OutOfBudget> {
            self.ends.push((episode, r));
            Ok(())
        }
    }

    #[test]
    fn shaped_failure_and_error_keeps_finished_episodes() {
        let mut env = CartPole::new(500);
        let mut agent = PushRight { budget: 1000, learned: 0, rewards: vec![], ends: vec![] };
        let out = run_episodes(&mut env, &mut agent, &RunOptions { episodes: 3, ..RunOptions::default() });
        assert!(out.error.is_none());
        assert_eq!(out.episodes.len(), 3);
        let first = out.episodes[0];
        assert!(first.terminated && !first.truncated);
        assert_eq!(first.episode_return, first.steps as f64);
        assert_eq!(agent.rewards[first.steps - 1], PAPER_FAILURE_REWARD);
        assert!(agent.rewards[..first.steps - 1].iter().all(|&r| r == 1.0));

        let budget = first.steps + 2;
        let mut env = CartPole::new(500);
        let mut agent = PushRight { budget, learned: 0, rewards: vec![], ends: vec![] };
        let out = run_episodes(&mut env, &mut agent, &RunOptions { episodes: 3, ..RunOptions::default() });
        assert_eq!(out.episodes.len(), 1);
        match out.error {
            Some(RunError::Agent { episode: 1, step: 2, .. }) => {}
            other => panic!("unexpected {other:?}"),
        }
    }

    #[test]
    fn truncation_is_not_shaped() {
        let step = StepResult { obs: [0.0; 4], reward: 1.0, terminated: false, truncated: true };
        assert_eq!(RewardShaping::default().shape(&step), 1.0);
        let fell = StepResult { truncated: true, terminated: true, ..step };
        assert_eq!(RewardShaping::default().shape(&fell), -10.0);
    }
}
