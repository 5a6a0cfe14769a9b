//! dlo-planner's integration tests, one crate (one build, one link): each module one
//! concern, the shared fixtures in `common`.

mod common;

mod cadence;
mod constraints;
mod excitation;
mod failures;
mod goal_test;
mod linear;
mod noise;
mod nonlinear;
mod prior;
mod real_estimators;
mod recovery;
mod trace_retention;
