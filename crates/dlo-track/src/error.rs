//! The error types of every fallible operation in this crate.

/// A [`TrackerConfig`](crate::TrackerConfig) field that broke its rule.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid tracker config: `{field}` = {value}: {rule}")]
pub struct ConfigError {
    /// The field's path, as in the config struct (e.g. `"beta"`).
    pub field: &'static str,
    /// The value that was given, formatted.
    pub value: String,
    /// The rule it broke, e.g. "must be > 0".
    pub rule: &'static str,
}

/// What went wrong in building or updating a [`Tracker`](crate::Tracker).
///
/// Every variant names the input, the offending value and the rule it broke. An
/// update that returns an error leaves the tracker exactly as it was.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrackError {
    /// The configuration broke a rule.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// An input had a length outside its allowed range.
    #[error("`{field}` has {got} entries: {rule}")]
    Length {
        /// Which input (`"initial"`, `"n_nodes"`, `"cloud"`, ...).
        field: &'static str,
        /// Its length (or the number given).
        got: usize,
        /// The rule, e.g. "must be at least 2".
        rule: &'static str,
    },
    /// The cloud is longer than the hard limit; nothing sized by it was allocated.
    #[error("cloud has {len} points, more than the hard limit `max_input_points` = {limit}")]
    CloudTooLarge {
        /// Points given.
        len: usize,
        /// [`TrackerConfig::max_input_points`](crate::TrackerConfig::max_input_points).
        limit: usize,
    },
    /// An input value was NaN or infinite.
    #[error("non-finite value in `{field}` at index {index}: {value}")]
    NonFinite {
        /// Which input (`"initial"`, `"held"`, `"expected_length"`).
        field: &'static str,
        /// Index of the entry (node or held pair).
        index: usize,
        /// The offending coordinate.
        value: f64,
    },
    /// A held pair names a node the chain does not have.
    #[error("held[{index}] names node {node}, but the chain has {n_nodes} nodes")]
    HeldOutOfRange {
        /// Position in the `held` slice.
        index: usize,
        /// The node index given.
        node: usize,
        /// Nodes of the chain.
        n_nodes: usize,
    },
    /// Two held pairs name the same node.
    #[error("held[{index}] names node {node} a second time")]
    HeldTwice {
        /// Position in the `held` slice of the repeat.
        index: usize,
        /// The node named twice.
        node: usize,
    },
    /// An input value was finite but broke a rule (e.g. a zero-length edge).
    #[error("`{field}` = {value}: {rule}")]
    Invalid {
        /// Which input.
        field: &'static str,
        /// The value, formatted.
        value: String,
        /// The rule it broke.
        rule: &'static str,
    },
    /// [`Tracker::from_cloud`](crate::Tracker::from_cloud) found no chain in the cloud.
    #[error("no chain found in the cloud: {reason}")]
    NoSkeleton {
        /// Why, e.g. "fewer than 2 occupied voxels after the density filter".
        reason: &'static str,
    },
    /// The fit produced a non-finite number (a bug guard: the state was not changed).
    #[error("numerical failure in {stage}: the tracker's state was not changed")]
    Numerical {
        /// Where (`"coherence solve"`, `"fit"`).
        stage: &'static str,
    },
}
