//! CartPole-v1, bit for bit as gymnasium 1.4.0 steps it, and the episode loop that every bmu agent runs in.
//!
//! This crate is the environment side of the reproduction: the physics, the paper's reward shaping,
//! the state discretizer, the `Env`/`Agent` traits and the episode runner with its convergence rules.
//! It knows nothing about chips, networks or learning rules; agents live in `agents` (and `ddqn`).
//!
//! Initial states come from rand_pcg (see [`PcgInitialStates`]), not numpy's PCG64, so a seed here
//! draws different (equally distributed) states than `env.reset(seed=...)` in gymnasium.

mod agent;
mod cartpole;
mod convergence;
mod discretize;
mod runner;
mod seeding;

pub use agent::{Agent, Env, Obs, StepResult, Transition};
pub use cartpole::{
    is_failure, observe, step_dynamics, theta_threshold_radians, unit_f64_from_u64, CartPole, CartPoleState,
    InitialStateSource, ListedInitialStates, PcgInitialStates, DEFAULT_MAX_STEPS, FORCE_MAG, GRAVITY,
    HALF_POLE_LENGTH, INITIAL_STATE_HALF_WIDTH, MASS_CART, MASS_POLE, TAU, X_THRESHOLD,
};
pub use convergence::{convergence, Convergence, ConvergenceCriteria, ConvergenceRule, ConvergenceTracker};
pub use discretize::{Discretizer, DiscretizerConfig, DiscretizerError, StateLabel, STATE_DIMS};
pub use runner::{
    run_episode_span, run_episodes, run_episodes_observed, EpisodeRecord, RewardShaping, RunError,
    RunOptions, RunOutcome, SpanEnd, PAPER_FAILURE_REWARD,
};
pub use seeding::derive_seed;
