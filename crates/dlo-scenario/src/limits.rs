//! The documented maximums of a scenario, and the checks of sizes, costs and files
//! that run before anything proportional to a user's number is allocated.
//!
//! `docs/scenario-format.md` lists every limit with its reason. A check names the
//! field as written in the file, the value, the limit and what the value would cost.

use std::io::Read;
use std::path::Path;

use crate::error::ScenarioError;

/// Largest scenario file or goal CSV file read, in bytes (4 MiB; the shipped
/// scenarios are under 10 kB, a goal of [`MAX_TRACKING_POINTS`] rows under 1 MB).
pub const MAX_FILE_BYTES: u64 = 4 << 20;

/// Longest scenario name, in bytes: it names the output folder, and file systems
/// refuse names over 255 bytes.
pub const MAX_NAME_LEN: usize = 100;

/// Most rod nodes: the simulator's cost per solve grows with the nodes (a banded
/// Newton step), and teaching and running take thousands of solves.
pub const MAX_NODES: usize = 2_000;

/// Most tracking points N_t: each sample keeps `3 N_t` values in the window.
pub const MAX_TRACKING_POINTS: usize = 5_000;

/// Most obstacles (contact checks, the planner's constraint rows and plots).
pub const MAX_OBSTACLES: usize = 10_000;

/// Most points of one convex mesh (its hull is computed when the scene is built).
pub const MAX_MESH_POINTS: usize = 10_000;

/// Most goals.
pub const MAX_GOALS: usize = 10_000;

/// Most waypoints over all initial paths.
pub const MAX_WAYPOINTS: usize = 100_000;

/// Most samples a run may be given (`planner.max_samples_total`,
/// `planner.max_samples_per_goal`, `planner.stall_window`): the trace keeps about
/// half a kilobyte per sample.
pub const MAX_SAMPLES: usize = 2_000_000;

/// Most teaching increments over all goals: each is one solve of the simulator
/// (about 0.3 ms on Task C's cable), so this is about half a minute.
pub const MAX_TEACH_INCREMENTS: f64 = 100_000.0;

/// Largest beam of the search for intermediate goals
/// (`planner.intermediate_goals.beam_width`): each configuration kept is a copy of
/// the simulator, and each is expanded into two children per actuated DOF.
pub const MAX_BEAM_WIDTH: usize = 256;

/// Most simulator solves the search for intermediate goals may take (its
/// `max_expansions` segments times the increments of a segment): each is one
/// quasi-static solve, about 0.1 to 0.3 ms on Task C's cable, so a search stays
/// within about ten minutes.
pub const MAX_SEARCH_SOLVES: f64 = 2_000_000.0;

/// Largest memory the sample window may reach, in bytes (512 MiB): its samples
/// `min(n_max, max_samples_total)` times `(m + 3 N_t)` values of 8 bytes.
pub const MAX_WINDOW_BYTES: f64 = 512.0 * 1024.0 * 1024.0;

/// Work allowed for a scene's initial equilibrium, in node-iterations (nodes times
/// Newton iterations): a Newton iteration costs about 1 to 5 µs per node with its line
/// search, so this bounds the equilibrium `dlo check` solves to about a second. Task C
/// (85 nodes) takes 11 iterations of the 2 941 it may.
pub const INITIAL_NODE_ITERATIONS: usize = 250_000;

/// The Newton iterations a scene's initial equilibrium may take (at least 20).
pub(crate) fn initial_iterations(nodes: usize) -> usize {
    (INITIAL_NODE_ITERATIONS / nodes.max(1)).max(20)
}

/// Largest magnitude of any number in a scenario (coordinates, lengths, angles,
/// moduli, thresholds...): beyond it squares and sums of squares lose every digit
/// that matters and plots cannot place their ticks.
pub const MAX_MAGNITUDE: f64 = 1e12;

fn too_large(field: &str, value: impl ToString, rule: String) -> ScenarioError {
    ScenarioError::Invalid {
        field: field.to_string(),
        value: value.to_string(),
        rule,
    }
}

/// `value <= limit`, or an error naming the field, the value and the limit.
pub(crate) fn at_most(
    field: &str,
    value: usize,
    limit: usize,
    reason: &str,
) -> Result<(), ScenarioError> {
    if value > limit {
        return Err(too_large(
            field,
            value,
            format!("must be at most {limit} ({reason})"),
        ));
    }
    Ok(())
}

/// `|value| <= MAX_MAGNITUDE` (the caller checks finiteness).
pub(crate) fn magnitude(field: &str, value: f64) -> Result<(), ScenarioError> {
    if value.abs() > MAX_MAGNITUDE {
        return Err(too_large(
            field,
            value,
            format!("its magnitude must be at most {MAX_MAGNITUDE:e}"),
        ));
    }
    Ok(())
}

/// Checks the window's memory: `min(n_max, max_samples_total)` samples of
/// `m + 3 n_t` values.
pub(crate) fn window_memory(
    n_max: usize,
    max_samples_total: usize,
    m: usize,
    n_t: usize,
) -> Result<(), ScenarioError> {
    let samples = n_max.min(max_samples_total) as f64;
    let bytes = samples * (m as f64 + 3.0 * n_t as f64) * 8.0;
    if bytes > MAX_WINDOW_BYTES {
        return Err(too_large(
            "planner.n_max",
            n_max,
            format!(
                "a full window of min(n_max, max_samples_total) = {samples} samples of \
                 {m} + 3 x {n_t} values would take {:.2} GB; the limit is {:.2} GB \
                 (lower n_max or tracking_points)",
                bytes / 1e9,
                MAX_WINDOW_BYTES / 1e9
            ),
        ));
    }
    Ok(())
}

/// Why a file cannot be read, as an I/O error.
fn refused(detail: String) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidInput, detail)
}

/// Reads a text file that must be a regular file of at most [`MAX_FILE_BYTES`],
/// valid UTF-8; a leading byte-order mark is dropped. Nothing is opened before the
/// file is known to be regular, so a FIFO never blocks.
///
/// # Errors
/// A missing file, a folder, a FIFO or device, an oversized file or invalid UTF-8
/// (the last four as [`std::io::ErrorKind::InvalidInput`] with a sentence).
pub(crate) fn read_text(path: &Path) -> Result<String, std::io::Error> {
    let meta = std::fs::metadata(path)?;
    if meta.is_dir() {
        return Err(refused("it is a folder, not a file".into()));
    }
    if !meta.is_file() {
        return Err(refused(
            "it is not a regular file (a FIFO, a device or a socket)".into(),
        ));
    }
    if meta.len() > MAX_FILE_BYTES {
        return Err(refused(format!(
            "it holds {} bytes; the limit is {MAX_FILE_BYTES} bytes",
            meta.len()
        )));
    }
    let mut bytes = Vec::new();
    // The cap holds even if the file grew after its size was read.
    std::fs::File::open(path)?
        .take(MAX_FILE_BYTES + 1)
        .read_to_end(&mut bytes)?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(refused(format!(
            "it holds more than {MAX_FILE_BYTES} bytes, the limit"
        )));
    }
    let text = String::from_utf8(bytes).map_err(|e| {
        refused(format!(
            "it is not UTF-8 text (invalid byte at offset {})",
            e.utf8_error().valid_up_to()
        ))
    })?;
    Ok(match text.strip_prefix('\u{feff}') {
        Some(rest) => rest.to_string(),
        None => text,
    })
}

/// Teaching increments of one move: the largest `|delta| / step` over the DOF,
/// rounded up, at least 1; `f64` so a huge move cannot wrap.
pub(crate) fn increments(from: &[f64], to: &[f64], steps: &[f64]) -> f64 {
    from.iter()
        .zip(to)
        .zip(steps)
        .map(|((a, b), s)| ((b - a).abs() / s).ceil())
        .fold(1.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_that_are_not_regular_or_too_big_are_refused() {
        let dir = std::env::temp_dir().join(format!("dlo-limits-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let e = read_text(&dir).unwrap_err().to_string();
        assert!(e.contains("folder"), "{e}");
        #[cfg(unix)]
        {
            let e = read_text(Path::new("/dev/zero")).unwrap_err().to_string();
            assert!(e.contains("not a regular file"), "{e}");
        }
        let big = dir.join("big.ron");
        std::fs::write(&big, vec![b' '; MAX_FILE_BYTES as usize + 1]).unwrap();
        let e = read_text(&big).unwrap_err().to_string();
        assert!(e.contains("limit"), "{e}");
        let bom = dir.join("bom.ron");
        std::fs::write(&bom, "\u{feff}x").unwrap();
        assert_eq!(read_text(&bom).unwrap(), "x");
        std::fs::write(&bom, [0xff, 0xfe, 0x00]).unwrap();
        assert!(read_text(&bom).unwrap_err().to_string().contains("UTF-8"));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn increments_never_wrap() {
        assert_eq!(increments(&[0.0], &[1e300], &[1e-300]), f64::INFINITY);
        assert_eq!(increments(&[0.0, 0.0], &[0.0, 0.0], &[0.5, 1.0]), 1.0);
        assert_eq!(increments(&[0.0, 0.0], &[2.0, 3.5], &[0.5, 1.0]), 4.0);
    }
}
