//! dlo-track's integration tests, one test crate with a module per concern; the
//! seeded synthetic cable and camera they share is the module `common`.

mod accuracy;
mod common;
mod init;
mod robustness;
