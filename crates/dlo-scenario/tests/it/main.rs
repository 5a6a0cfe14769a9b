//! dlo-scenario's integration tests, one crate (one build, one link): each module one
//! concern, the shared fixtures in `common`.

mod common;

mod auto_goals;
mod camera;
mod friction;
mod mutations;
mod names;
mod noise;
mod obstacles;
mod outputs;
mod prior;
mod tasks;
