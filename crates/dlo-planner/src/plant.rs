//! The optional closed loop: a [`Plant`] trait and the [`Outcome`] of a run.

use dlo_jacobian::Estimator;

use crate::failure::Failure;
use crate::observation::Observation;
use crate::trace::Trace;

/// Something the planner can drive: a simulator, a robot, a test double.
///
/// Only [`Planner::run`](crate::Planner::run) uses it; callers who own their loop
/// call [`Planner::step`](crate::Planner::step) directly instead.
pub trait Plant {
    /// The plant's own error; its message ends up in [`Failure::Plant`].
    type Error: std::error::Error;

    /// The current observation: tracking points, gripper configuration, contacts.
    ///
    /// # Errors
    /// Whatever stops the plant from observing.
    fn observe(&mut self) -> Result<Observation, Self::Error>;

    /// Moves the grippers by the increment `dr` (length `m`) and lets the cable
    /// settle (or advances time) before the next [`observe`](Self::observe).
    ///
    /// # Errors
    /// E.g. a refused gripper move.
    fn apply(&mut self, dr: &[f64]) -> Result<(), Self::Error>;
}

/// What [`Planner::run`](crate::Planner::run) returns.
#[derive(Debug)]
pub struct Outcome {
    /// `Ok` if every goal was reached, else the reason.
    pub result: Result<(), Failure>,
    /// Everything that happened (serialisable).
    pub trace: Trace,
    /// The estimator, holding the last model.
    pub estimator: Box<dyn Estimator>,
}

impl Outcome {
    /// Whether every goal was reached.
    pub fn is_done(&self) -> bool {
        self.result.is_ok()
    }
}
