//! Writing results: atomic files, CSV tables and goal CSV files.

use std::io::Write;
use std::path::Path;

use crate::error::ScenarioError;

/// Writes `bytes` to `path` atomically: into a temporary file beside it, then a
/// rename, so a reader never sees a half-written file.
///
/// # Errors
/// [`ScenarioError::Output`] naming the path.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ScenarioError> {
    write_atomic_with(path, |f| f.write_all(bytes))
}

/// Writes a file atomically as [`write_atomic`] does, its bytes streamed by `fill`
/// (buffered), so a large file is never held in memory whole.
///
/// # Errors
/// [`ScenarioError::Output`] naming the path.
pub fn write_atomic_with(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), ScenarioError> {
    let out_err = |e: std::io::Error| ScenarioError::Output {
        path: path.display().to_string(),
        detail: e.to_string(),
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(out_err)?;
    }
    let file_name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp = path.with_file_name(format!(".{file_name}.tmp-{}", std::process::id()));
    let written = (|| {
        let mut f = std::io::BufWriter::new(std::fs::File::create(&tmp)?);
        fill(&mut f)?;
        f.into_inner().map_err(|e| e.into_error())?.sync_all()
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(out_err(e));
    }
    std::fs::rename(&tmp, path).map_err(out_err)
}

/// Makes sure `dir` is a folder results can be written into, before a run: creates
/// it if needed and writes (then removes) a probe file.
///
/// # Errors
/// [`ScenarioError::Output`] if `dir` is a file, cannot be created or is not writable.
pub fn prepare_dir(dir: &Path) -> Result<(), ScenarioError> {
    let out_err = |detail: String| ScenarioError::Output {
        path: dir.display().to_string(),
        detail,
    };
    if dir.exists() && !dir.is_dir() {
        return Err(out_err(
            "it exists and is not a folder (the output folder)".into(),
        ));
    }
    std::fs::create_dir_all(dir).map_err(|e| out_err(e.to_string()))?;
    let probe = dir.join(format!(".dlo-probe-{}", std::process::id()));
    std::fs::write(&probe, b"").map_err(|e| out_err(format!("not writable: {e}")))?;
    std::fs::remove_file(&probe).map_err(|e| out_err(e.to_string()))
}

/// Checks, before a run, that a file can be written at `file` after it: its folder
/// exists and is writable, and `file` is not a folder. Creates nothing but a probe,
/// removed at once.
///
/// # Errors
/// [`ScenarioError::Output`] naming the file and why.
pub fn check_file_writable(file: &Path) -> Result<(), ScenarioError> {
    let out_err = |detail: String| ScenarioError::Output {
        path: file.display().to_string(),
        detail,
    };
    if file.is_dir() {
        return Err(out_err("it is a folder, not a file".into()));
    }
    let parent = match file.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !parent.is_dir() {
        return Err(out_err(format!(
            "its folder `{}` does not exist",
            parent.display()
        )));
    }
    let probe = parent.join(format!(".dlo-probe-{}", std::process::id()));
    std::fs::write(&probe, b"").map_err(|e| out_err(format!("its folder is not writable: {e}")))?;
    std::fs::remove_file(&probe).map_err(|e| out_err(e.to_string()))
}

/// A CSV table built in memory: a header and rows of already formatted fields,
/// written into the table's text as they come (one string for the whole table, not
/// one per field: a row of `trace.csv` costs its text alone).
#[derive(Debug, Clone, Default)]
pub struct CsvTable {
    text: String,
    rows: usize,
}

impl CsvTable {
    /// A table with these column names.
    pub fn new<S: AsRef<str>>(header: impl IntoIterator<Item = S>) -> Self {
        let mut table = Self::default();
        table.line(header);
        table
    }

    /// Appends a row (fields are quoted if they hold a comma, quote or newline).
    pub fn push<S: AsRef<str>>(&mut self, row: impl IntoIterator<Item = S>) {
        self.line(row);
        self.rows += 1;
    }

    fn line<S: AsRef<str>>(&mut self, fields: impl IntoIterator<Item = S>) {
        for (k, f) in fields.into_iter().enumerate() {
            if k > 0 {
                self.text.push(',');
            }
            push_quoted(&mut self.text, f.as_ref());
        }
        self.text.push('\n');
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.rows
    }

    /// Whether the table has no rows.
    pub fn is_empty(&self) -> bool {
        self.rows == 0
    }

    /// The CSV text.
    pub fn to_csv(&self) -> String {
        self.text.clone()
    }

    /// The CSV text, without a copy.
    pub fn into_csv(self) -> String {
        self.text
    }

    /// Bytes of text held (written by [`drain_to`](Self::drain_to) or not yet).
    pub fn buffered(&self) -> usize {
        self.text.len()
    }

    /// Writes the text held so far to `w` and forgets it: a table streamed to a
    /// file holds at most one chunk of text.
    ///
    /// # Errors
    /// The writer's.
    pub fn drain_to(&mut self, w: &mut dyn Write) -> std::io::Result<()> {
        w.write_all(self.text.as_bytes())?;
        self.text.clear();
        Ok(())
    }
}

fn push_quoted(out: &mut String, f: &str) {
    if f.contains([',', '"', '\n']) {
        out.push('"');
        out.push_str(&f.replace('"', "\"\""));
        out.push('"');
    } else {
        out.push_str(f);
    }
}

/// Formats a float for CSV with full round-trip precision (`NaN` never appears in
/// our outputs; an absent value is an empty field).
pub fn num(v: f64) -> String {
    format!("{v:?}")
}

/// Writes points as CSV rows `x,y,z` with a header.
///
/// # Errors
/// [`ScenarioError::Output`].
pub fn write_points_csv(path: &Path, points: &[[f64; 3]]) -> Result<(), ScenarioError> {
    let mut t = CsvTable::new(["x", "y", "z"]);
    for p in points {
        t.push(p.iter().map(|v| num(*v)));
    }
    write_atomic(path, t.to_csv().as_bytes())
}

/// Reads a goal configuration: `expected` rows of `x,y,z`. Blank lines and lines
/// starting with `#` are skipped anywhere; the first other line may be the header
/// `x,y,z` (any case), and any other text there is an error. The file must be a
/// regular file of at most [`MAX_FILE_BYTES`](crate::limits::MAX_FILE_BYTES).
///
/// # Errors
/// [`ScenarioError::GoalFile`] naming the line that is wrong, or the row count.
pub fn read_points_csv(path: &Path, expected: usize) -> Result<Vec<[f64; 3]>, ScenarioError> {
    /// At most this many characters of a line go into a message.
    const EXCERPT: usize = 60;
    let excerpt = |line: &str| -> String {
        match line.char_indices().nth(EXCERPT) {
            Some((cut, _)) => format!("{}... ({} characters)", &line[..cut], line.chars().count()),
            None => line.to_owned(),
        }
    };
    let err = |detail: String| ScenarioError::GoalFile {
        path: path.display().to_string(),
        detail,
    };
    let text = crate::limits::read_text(path).map_err(|e| err(e.to_string()))?;
    let mut points = Vec::new();
    let mut first = true;
    for (k, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let parsed: Result<Vec<f64>, _> = fields.iter().map(|f| f.parse::<f64>()).collect();
        let is_first = std::mem::replace(&mut first, false);
        match parsed {
            Err(_)
                if is_first
                    && fields.len() == 3
                    && fields
                        .iter()
                        .zip(["x", "y", "z"])
                        .all(|(f, name)| f.eq_ignore_ascii_case(name)) =>
            {
                continue; // the header row
            }
            Err(_) if is_first => {
                return Err(err(format!(
                    "line {}: a header must be `x,y,z`, found `{}`",
                    k + 1,
                    excerpt(line)
                )));
            }
            Err(e) => return Err(err(format!("line {}: {e}: `{}`", k + 1, excerpt(line)))),
            Ok(v) if v.len() != 3 => {
                return Err(err(format!(
                    "line {}: expected 3 values x,y,z, found {}",
                    k + 1,
                    v.len()
                )));
            }
            Ok(v) => {
                if let Some(bad) = v.iter().find(|x| !x.is_finite()) {
                    return Err(err(format!("line {}: non-finite value {bad}", k + 1)));
                }
                let max = crate::limits::MAX_MAGNITUDE;
                if let Some(bad) = v.iter().find(|x| x.abs() > max) {
                    return Err(err(format!(
                        "line {}: {bad} is beyond the largest magnitude, {max:e}",
                        k + 1
                    )));
                }
                if points.len() == expected {
                    return Err(err(format!(
                        "line {}: more than tracking_points = {expected} points",
                        k + 1
                    )));
                }
                points.push([v[0], v[1], v[2]]);
            }
        }
    }
    if points.len() != expected {
        return Err(err(format!(
            "found {} points, expected tracking_points = {expected}",
            points.len()
        )));
    }
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_to_write_after_the_run_is_checked_before_it() {
        let dir = std::env::temp_dir().join(format!("dlo-writable-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert!(check_file_writable(&dir.join("x.rrd")).is_ok());
        let missing = check_file_writable(&dir.join("no-such").join("x.rrd")).unwrap_err();
        assert!(missing.to_string().contains("does not exist"), "{missing}");
        let folder = check_file_writable(&dir).unwrap_err();
        assert!(folder.to_string().contains("is a folder"), "{folder}");
        // Nothing is left behind.
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn points_round_trip_and_errors() {
        let dir = std::env::temp_dir().join(format!("dlo-out-{}", std::process::id()));
        let p = dir.join("goal.csv");
        let pts = vec![[1.0, 2.0, 3.0], [0.1, -0.2, 1e-9]];
        write_points_csv(&p, &pts).unwrap();
        assert_eq!(read_points_csv(&p, 2).unwrap(), pts);
        assert!(matches!(
            read_points_csv(&p, 3),
            Err(ScenarioError::GoalFile { .. })
        ));
        std::fs::write(&p, "x,y,z\n1,2,3\n1,2\n").unwrap();
        let e = read_points_csv(&p, 2).unwrap_err().to_string();
        assert!(e.contains("line 3"), "{e}");
        std::fs::write(&p, "1,2,3\n1,oops,3\n").unwrap();
        let e = read_points_csv(&p, 2).unwrap_err().to_string();
        assert!(e.contains("line 2"), "{e}");
        // A long line is quoted in part, with its length: a message stays a line.
        std::fs::write(&p, format!("1,2,3\n{}\n", "9,".repeat(100_000))).unwrap();
        let e = read_points_csv(&p, 2).unwrap_err().to_string();
        assert!(
            e.len() < 400 && e.contains("(200000 characters)"),
            "{}",
            e.len()
        );
        // Comments before the header, a byte-order mark, a header in capitals.
        std::fs::write(&p, "\u{feff}# goal 1\n\n# by hand\nX, Y, Z\n1,2,3\n4,5,6\n").unwrap();
        assert_eq!(read_points_csv(&p, 2).unwrap().len(), 2);
        // A header with an unknown column is named, not skipped.
        std::fs::write(&p, "x,y,z,w\n1,2,3\n4,5,6\n").unwrap();
        let e = read_points_csv(&p, 2).unwrap_err().to_string();
        assert!(e.contains("line 1") && e.contains("x,y,z,w"), "{e}");
        // Rows beyond tracking_points stop the read at that line.
        std::fs::write(&p, "1,2,3\n4,5,6\n7,8,9\n").unwrap();
        let e = read_points_csv(&p, 2).unwrap_err().to_string();
        assert!(e.contains("line 3"), "{e}");
        // A folder is not a goal file.
        let e = read_points_csv(&dir, 2).unwrap_err().to_string();
        assert!(e.contains("folder"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn csv_quotes_fields() {
        let mut t = CsvTable::new(["a", "b"]);
        t.push(["1", "x,y"]);
        assert_eq!(t.to_csv(), "a,b\n1,\"x,y\"\n");
    }
}
