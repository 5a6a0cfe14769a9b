//! The error type of scenario loading, teaching and running.

/// What went wrong with a scenario.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read: missing, a folder, a FIFO or device, larger than
    /// [`MAX_FILE_BYTES`](crate::limits::MAX_FILE_BYTES), or not UTF-8.
    #[error("cannot read scenario file `{path}`: {source}")]
    Io {
        /// The path as given.
        path: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The RON text did not parse (syntax error, unknown field, wrong type...).
    #[error("{origin}:{line}:{column}: {message}")]
    Syntax {
        /// File path or `builtin:<name>`.
        origin: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The parser's message.
        message: String,
    },
    /// A value broke its rule.
    #[error("invalid value for `{field}` = {value}: {rule}")]
    Invalid {
        /// Field path, e.g. `cable.radius` or `goals.waypoints[2][3]`.
        field: String,
        /// The value given.
        value: String,
        /// The rule it broke.
        rule: String,
    },
    /// Neither a built-in task nor an existing file.
    #[error("`{name}` is neither a built-in task nor a file; the built-in tasks are {known}")]
    UnknownTask {
        /// What was asked for.
        name: String,
        /// The built-in names.
        known: String,
    },
    /// A goal CSV file is malformed.
    #[error("goal file `{path}`: {detail}")]
    GoalFile {
        /// The file.
        path: String,
        /// What is wrong, with the line number.
        detail: String,
    },
    /// The simulator refused the scene itself (bad cable, unreachable clamps...).
    #[error("the simulator refused the scene: {0}")]
    Scene(String),
    /// A goal could not be taught because the simulator refused a waypoint.
    #[error("goal {goal} cannot be taught: the simulator refused waypoint {waypoint:?}: {reason}")]
    Teach {
        /// 1-based goal index.
        goal: usize,
        /// The waypoint (actuated DOF, degrees for angles).
        waypoint: Vec<f64>,
        /// The simulator's reason.
        reason: String,
    },
    /// The search for intermediate goals (`intermediate_goals: Auto(..)`) found no way
    /// to a goal in the digital twin.
    #[error(
        "no way to goal {goal} found in the digital twin ({reason}, {expansions} segments \
         simulated): the best MSE reached was {best_mse:.4}"
    )]
    NoWay {
        /// 1-based index of the scenario's goal.
        goal: usize,
        /// The smallest MSE to it the search reached.
        best_mse: f64,
        /// Segments simulated in all.
        expansions: usize,
        /// Why the search stopped.
        reason: String,
    },
    /// Writing an output file failed.
    #[error("cannot write `{path}`: {detail}")]
    Output {
        /// The file.
        path: String,
        /// The reason.
        detail: String,
    },
}
