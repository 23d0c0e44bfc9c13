//! The learning-epoch clock, shared by the rule engine and PES.

/// Longest learning epoch, in steps (6-bit field).
pub const MAX_T_EPOCH: u8 = 63;

/// Counts steps and says when an epoch of `period` steps ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct EpochClock {
    period: u32,
    /// Steps completed so far; the step being run is `completed + 1`.
    completed: u32,
}

impl EpochClock {
    /// `period` must be at least 1 (callers validate it).
    pub fn new(period: u32) -> Self {
        EpochClock { period: period.max(1), completed: 0 }
    }

    pub fn period(&self) -> u32 {
        self.period
    }

    /// The 1-based index of the step being run.
    pub fn step(&self) -> u32 {
        self.completed.wrapping_add(1)
    }

    /// The 1-based time of the running step within its epoch, `1..=period`.
    pub fn time_in_epoch(&self) -> u32 {
        self.completed % self.period + 1
    }

    /// Whether the running step is the last of its epoch.
    #[allow(clippy::manual_is_multiple_of)] // is_multiple_of is newer than the workspace's rust-version
    pub fn epoch_ends(&self) -> bool {
        self.step() % self.period == 0
    }

    /// The 1-based index of the epoch the running step belongs to.
    pub fn epoch(&self) -> u32 {
        self.completed / self.period + 1
    }

    pub fn advance(&mut self) {
        self.completed = self.completed.wrapping_add(1);
    }
}
