//! Random mutations of the shipped scenario files never panic, never take long, and
//! every error names a field or a line and column.
//!
//! Each case takes a shipped task and applies one to three mutations: a number
//! replaced by an extreme (0, huge, tiny, NaN, infinities, integers near 2^63 and
//! 2^64), a one-line list truncated or repeated, a field dropped or misspelt. The text
//! then goes through what `dlo check` does: parsing and validation (with the teaching
//! plan's increment count), then building the simulator's initial equilibrium and the
//! planner.

use std::time::{Duration, Instant};

use dlo_scenario::{BUILTIN, LoadedScenario, ScenarioError, check, parse};
use proptest::prelude::*;

/// What a number may become.
const EXTREMES: &[&str] = &[
    "0",
    "0.0",
    "-1",
    "-1e3",
    "1e-320",
    "1e300",
    "-1e300",
    "1e19",
    "NaN",
    "inf",
    "-inf",
    "4294967296",
    "9223372036854775807",
    "18446744073709551615",
    "2e12",
    "100000",
];

/// Byte ranges of the number literals of `text` outside comments.
fn numbers(text: &str) -> Vec<(usize, usize)> {
    let bytes = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'/' && bytes.get(i + 1) == Some(&b'/') {
            while i < bytes.len() && bytes[i] != b'\n' {
                i += 1;
            }
            continue;
        }
        let starts = bytes[i].is_ascii_digit()
            || (bytes[i] == b'-' && bytes.get(i + 1).is_some_and(u8::is_ascii_digit));
        let after_ident = i > 0 && (bytes[i - 1].is_ascii_alphanumeric() || bytes[i - 1] == b'_');
        if starts && !after_ident {
            let start = i;
            i += 1;
            while i < bytes.len()
                && (bytes[i].is_ascii_digit()
                    || matches!(bytes[i], b'.' | b'e' | b'E')
                    || (matches!(bytes[i], b'-' | b'+') && matches!(bytes[i - 1], b'e' | b'E')))
            {
                i += 1;
            }
            out.push((start, i));
        } else {
            i += 1;
        }
    }
    out
}

/// Byte ranges of field names (`name:`) outside comments.
fn fields(text: &str) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut offset = 0;
    for line in text.split_inclusive('\n') {
        let code = line.split("//").next().unwrap_or("");
        let bytes = code.as_bytes();
        for (k, _) in code.match_indices(':') {
            let mut s = k;
            while s > 0 && (bytes[s - 1].is_ascii_alphanumeric() || bytes[s - 1] == b'_') {
                s -= 1;
            }
            if s < k && bytes[s].is_ascii_lowercase() {
                out.push((offset + s, offset + k));
            }
        }
        offset += line.len();
    }
    out
}

/// One-line lists `[a, b, ...]` (innermost), as the byte range of their content.
fn lists(text: &str) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut open = None;
    for (i, c) in text.char_indices() {
        match c {
            '[' => open = Some(i + 1),
            ']' => {
                if let Some(s) = open.take()
                    && !text[s..i].contains(['\n', '['])
                    && !text[s..i].trim().is_empty()
                {
                    out.push((s, i));
                }
            }
            '\n' => open = None,
            _ => {}
        }
    }
    out
}

/// One mutation: `kind` picks what, `at` where, `arg` how.
fn mutate(text: &str, kind: u8, at: usize, arg: usize) -> String {
    let splice = |(s, e): (usize, usize), with: &str| format!("{}{with}{}", &text[..s], &text[e..]);
    match kind % 5 {
        0 | 1 => {
            let n = numbers(text);
            splice(n[at % n.len()], EXTREMES[arg % EXTREMES.len()])
        }
        2 => {
            // Drop a field: its line (a field on a line of its own, or the whole line).
            let f = fields(text);
            let (s, _) = f[at % f.len()];
            let line_start = text[..s].rfind('\n').map_or(0, |k| k + 1);
            let line_end = text[s..].find('\n').map_or(text.len(), |k| s + k + 1);
            splice((line_start, line_end), "")
        }
        3 => {
            // Misspell a field: double or drop one of its letters.
            let f = fields(text);
            let (s, e) = f[at % f.len()];
            let name = &text[s..e];
            let k = arg % name.len();
            let typo = if arg.is_multiple_of(2) {
                format!("{}{}", &name[..=k], &name[k..])
            } else {
                format!("{}{}", &name[..k], &name[k + 1..])
            };
            splice((s, e), &typo)
        }
        _ => {
            // A list truncated to its first item, or its items repeated.
            let l = lists(text);
            let (s, e) = l[at % l.len()];
            let items = &text[s..e];
            let first = items.split(',').next().unwrap_or(items);
            let with = match arg % 3 {
                0 => first.to_string(),
                1 => String::new(),
                _ => vec![items; 2 + arg % 40].join(", "),
            };
            splice((s, e), &with)
        }
    }
}

/// Whether an error names where it is: a line and column, or a field of the file.
fn names_a_place(e: &ScenarioError) -> bool {
    const ROOTS: &[&str] = &[
        "name",
        "cable",
        "gravity",
        "tracking_points",
        "grippers",
        "gripper",
        "table",
        "obstacle",
        "initial_motions",
        "goal",
        "planner",
        "noise",
        "simulator",
        "seed",
    ];
    match e {
        ScenarioError::Syntax { line, column, .. } => *line > 0 && *column > 0,
        ScenarioError::Invalid { field, .. } => !field.is_empty(),
        other => {
            let text = other.to_string();
            ROOTS.iter().any(|r| text.contains(r))
        }
    }
}

/// Seconds after which a check counts as hung.
const HANG: u64 = 30;

/// Runs one case; `Ok(true)` if the mutated scenario was accepted.
fn run_case(task: usize, mutations: &[(u8, usize, usize)]) -> Result<bool, TestCaseError> {
    let (name, file, original) = BUILTIN[task % BUILTIN.len()];
    let mut text = original.to_string();
    for &(kind, at, arg) in mutations {
        text = mutate(&text, kind, at, arg);
    }
    let start = Instant::now();
    let outcome = parse(&text, file).and_then(|scenario| {
        let loaded = LoadedScenario {
            scenario,
            base_dir: None,
            origin: file.into(),
        };
        check(&loaded)
    });
    let took = start.elapsed();
    // A guard against hangs, not a benchmark: the slowest check of these cases takes
    // about 1 s in this debug profile on an idle 2-core machine, and more on a loaded
    // one; a hang or an unbounded loop takes far longer than this bound.
    prop_assert!(
        took < Duration::from_secs(HANG),
        "{name} {mutations:?}: {took:?}"
    );
    if let Err(e) = &outcome {
        prop_assert!(
            names_a_place(e),
            "{name} {mutations:?}: `{e}` names no field or line"
        );
    }
    Ok(outcome.is_ok())
}

proptest! {
    // Modest: the debug-profile suite stays quick (each case builds an equilibrium).
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn mutated_scenarios_fail_cleanly_and_quickly(
        task in 0usize..4,
        mutations in prop::collection::vec((any::<u8>(), any::<usize>(), any::<usize>()), 1..4),
    ) {
        run_case(task, &mutations)?;
    }
}

/// Every extreme in every number of Task A, one at a time (the exhaustive version
/// of the property above for one file and one mutation kind).
#[test]
fn every_number_of_task_a_at_every_extreme() {
    let text = BUILTIN[0].2;
    let count = numbers(text).len();
    assert!(count > 30, "{count} numbers found");
    let mut accepted = 0;
    for at in 0..count {
        for arg in 0..EXTREMES.len() {
            accepted += usize::from(run_case(0, &[(0, at, arg)]).unwrap());
        }
    }
    // Both outcomes occur: the extremes are not all rejected by the parser.
    let cases = count * EXTREMES.len();
    assert!(
        accepted > 0 && accepted < cases,
        "{accepted} of {cases} accepted"
    );
    eprintln!("{accepted} of {cases} accepted");
}
