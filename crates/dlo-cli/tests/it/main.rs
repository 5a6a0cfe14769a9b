//! dlo-cli's integration tests, one crate (one build, one link): each module one
//! concern, the shared fixtures in `common`.

mod malformed;
mod outputs;
