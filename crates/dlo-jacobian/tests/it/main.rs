//! dlo-jacobian's integration tests, one test crate (one binary to build and link) with a
//! module per concern; the seeded synthetic data they share is the module `common`.

mod batch;
mod common;
mod recovery;
mod robustness;
