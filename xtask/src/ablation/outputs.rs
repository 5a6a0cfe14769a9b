//! The ablation's outputs, rebuilt from the cells' results: `cells.csv`, `table.md`
//! (per goal, the success rates by noise, the friction section), the heat maps, the
//! MSE trends and the success plot.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Result;
use dlo_scenario::output::{CsvTable, write_atomic};
use dlo_scenario::plot::{self, MseSeries};

use super::*;

/// `cells.csv`: one row per cell, sorted.
pub(crate) fn cells_csv(results: &[CellResult]) -> String {
    let goals = results.iter().map(|r| r.final_mse.len()).max().unwrap_or(0);
    let mut header: Vec<String> = [
        "task",
        "estimator",
        "n_max",
        "t_max",
        "noise",
        "repeat",
        "decision",
        "window",
        "prior",
        "friction",
        "success",
        "failure",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    header.extend((1..=goals).map(|g| format!("final_mse_cfg{g}")));
    header.extend(
        [
            "samples",
            "refits",
            "max_penetration",
            "gripper_corrections",
            "wall_seconds",
        ]
        .iter()
        .map(|s| s.to_string()),
    );
    let mut t = CsvTable::new(header);
    for r in results {
        let mut row = vec![
            r.cell.task.clone(),
            r.cell.estimator.clone(),
            r.cell.n_max.to_string(),
            r.cell.t_max.to_string(),
            r.cell.noise.0.to_string(),
            r.cell.repeat.to_string(),
            r.cell.decision.clone(),
            r.cell.window.clone(),
            r.cell.prior.clone(),
            r.cell.friction.0.to_string(),
            r.success.to_string(),
            r.failure.clone().unwrap_or_default(),
        ];
        row.extend((0..goals).map(|g| {
            r.final_mse
                .get(g)
                .copied()
                .flatten()
                .map(|v| format!("{v:?}"))
                .unwrap_or_default()
        }));
        row.push(r.samples.to_string());
        row.push(r.refits.to_string());
        row.push(format!("{:?}", r.max_penetration));
        row.push(r.gripper_corrections.to_string());
        row.push(format!("{:.3}", r.wall_seconds));
        t.push(row);
    }
    t.to_csv()
}

/// One Table 3.7 cell: the final MSE on the thesis's scale, "Fail" for the goal the
/// run failed on, "—" after it, "*" when an inaccurate gripper action was seen.
fn table_entry(r: &CellResult, g: usize) -> String {
    match (
        r.final_mse.get(g).copied().flatten(),
        r.reached.get(g).copied(),
    ) {
        (Some(v), Some(true)) => {
            let mark = if r.inaccurate.get(g).copied().unwrap_or(false) {
                "*"
            } else {
                ""
            };
            format!("{:.2}{mark}", v / 3.0)
        }
        (Some(_), _) => "Fail".into(),
        (None, _) => {
            if g == 0 && r.failure.is_some() {
                "Fail".into()
            } else {
                "—".into()
            }
        }
    }
}

/// `table.md`: for each task and estimator, final MSE per goal against n_max (at
/// each t_max), in the form of the thesis's Table 3.7.
pub(crate) fn table_md(results: &[CellResult]) -> String {
    let mut out = String::from(
        "# Ablation: final MSE per goal\n\n\
         Values are the final MSE of each goal on the thesis's scale (scikit-learn's mean over\n\
         coordinates, eq. 2.13 / 3), as in Table 3.7. **Fail**: the run failed on that goal\n\
         (collision, stall/oscillation or budget; see `cells.csv`); **—**: not reached because an\n\
         earlier goal failed; **\\***: inaccurate gripper action observed, i.e. at least one control\n\
         decision for that goal raised its MSE by more than 25 % before the next decision\n\
         (`dlo_scenario::INACCURATE_ACTION_RISE`).\n",
    );
    let (plain, noisy): (Vec<&CellResult>, Vec<&CellResult>) = results
        .iter()
        .partition(|r| r.cell.noise.0 == 0.0 && r.cell.repeat == 0);
    let mut groups: BTreeMap<(String, String, usize), Vec<&CellResult>> = BTreeMap::new();
    for r in plain {
        groups
            .entry((r.cell.task.clone(), r.cell.variant(), r.cell.t_max))
            .or_default()
            .push(r);
    }
    for ((task, est, t_max), rows) in groups {
        let goals = rows
            .iter()
            .map(|r| r.final_mse.len())
            .max()
            .unwrap_or(0)
            .max(1);
        out.push_str(&format!("\n## {task}, {est}, t_max = {t_max}\n\n| n_max |"));
        for g in 1..=goals {
            out.push_str(&format!(" Cfg {g} |"));
        }
        out.push_str(" samples | result |\n|---|");
        out.push_str(&"---|".repeat(goals + 2));
        out.push('\n');
        for r in rows {
            out.push_str(&format!("| {} |", r.cell.n_max));
            for g in 0..goals {
                out.push_str(&format!(" {} |", table_entry(r, g)));
            }
            out.push_str(&format!(
                " {} | {} |\n",
                r.samples,
                if r.success { "success" } else { "fail" }
            ));
        }
    }
    if !noisy.is_empty() {
        // Every cell, the noise-free ones too, so that sigma = 0 is a column.
        out.push_str(&success_rates_md(&results.iter().collect::<Vec<_>>()));
    }
    if results.iter().any(|r| r.cell.friction.0 != 0.0) {
        out.push_str(&friction_md(results));
    }
    out
}

/// The friction section of `table.md`: per task, estimator (without friction), n_max,
/// t_max, noise and seed, one column per friction coefficient, `result, samples,
/// refits`.
fn friction_md(results: &[CellResult]) -> String {
    type Key = (String, String, usize, usize, Noise, usize);
    let mut rows: BTreeMap<Key, BTreeMap<Level, &CellResult>> = BTreeMap::new();
    for r in results {
        let c = Cell {
            friction: Level(0.0),
            ..r.cell.clone()
        };
        let key = (
            c.task.clone(),
            c.variant(),
            c.n_max,
            c.t_max,
            c.noise,
            c.repeat,
        );
        rows.entry(key).or_default().insert(r.cell.friction, r);
    }
    let mut levels: Vec<Level> = results.iter().map(|r| r.cell.friction).collect();
    levels.sort();
    levels.dedup();
    let mut out = String::from(
        "\n# Friction on the board\n\n\
         Each entry is the run's result (success or fail), its samples and its refits, for\n\
         the table's Coulomb coefficient mu (`dlo run --friction`).\n\n\
         | task | estimator | n_max | t_max | sigma | seed |",
    );
    for l in &levels {
        out.push_str(&format!(" mu = {} |", l.0));
    }
    out.push_str("\n|---|---|---|---|---|---|");
    out.push_str(&"---|".repeat(levels.len()));
    out.push('\n');
    for ((task, est, n, t, sigma, repeat), by_level) in &rows {
        out.push_str(&format!(
            "| {task} | {est} | {n} | {t} | {} | {repeat} |",
            sigma.0
        ));
        for l in &levels {
            match by_level.get(l) {
                Some(r) => out.push_str(&format!(
                    " {}, {}, {} |",
                    if r.success { "success" } else { "fail" },
                    r.samples,
                    r.refits
                )),
                None => out.push_str(" — |"),
            }
        }
        out.push('\n');
    }
    out
}

/// Success over seeds per task, estimator, n_max and t_max, for each noise level.
type RateKey = (String, String, usize, usize);

/// Successes and runs per grid cell (over its repeats) and noise level.
fn success_rates(results: &[&CellResult]) -> BTreeMap<RateKey, BTreeMap<Noise, (usize, usize)>> {
    let mut rates: BTreeMap<RateKey, BTreeMap<Noise, (usize, usize)>> = BTreeMap::new();
    for r in results {
        let key = (
            r.cell.task.clone(),
            r.cell.variant(),
            r.cell.n_max,
            r.cell.t_max,
        );
        let entry = rates
            .entry(key)
            .or_default()
            .entry(r.cell.noise)
            .or_default();
        entry.0 += usize::from(r.success);
        entry.1 += 1;
    }
    rates
}

/// The success-rate section of `table.md`: one row per cell, one column per noise
/// level, `successes/runs` over the seeds.
fn success_rates_md(results: &[&CellResult]) -> String {
    let rates = success_rates(results);
    let mut levels: Vec<Noise> = rates.values().flat_map(|m| m.keys().copied()).collect();
    levels.sort();
    levels.dedup();
    let mut out = String::from(
        "\n# Success over seeds against the tracker's noise\n\n\
         Each entry is successes / runs over the seeds of that cell, a success judged on the\n\
         simulator's true MSE (every goal's true MSE at most its threshold).\n\n\
         | task | estimator | n_max | t_max |",
    );
    for l in &levels {
        out.push_str(&format!(" sigma = {} |", l.0));
    }
    out.push_str("\n|---|---|---|---|");
    out.push_str(&"---|".repeat(levels.len()));
    out.push('\n');
    for ((task, est, n, t), by_level) in &rates {
        out.push_str(&format!("| {task} | {est} | {n} | {t} |"));
        for l in &levels {
            match by_level.get(l) {
                Some((ok, all)) => out.push_str(&format!(" {ok}/{all} |")),
                None => out.push_str(" — |"),
            }
        }
        out.push('\n');
    }
    out
}

/// `success_noise.svg`: success rate against sigma, one line per task and estimator
/// (over all their n_max, t_max and seeds).
fn success_plot(out: &Path, results: &[CellResult]) -> Result<()> {
    let mut by: BTreeMap<(String, String), BTreeMap<Noise, (usize, usize)>> = BTreeMap::new();
    for r in results {
        let e = by
            .entry((r.cell.task.clone(), r.cell.variant()))
            .or_default()
            .entry(r.cell.noise)
            .or_default();
        e.0 += usize::from(r.success);
        e.1 += 1;
    }
    let series: Vec<MseSeries> = by
        .into_iter()
        .map(|((task, est), levels)| MseSeries {
            label: format!("{task}, {est}"),
            points: levels
                .into_iter()
                .map(|(l, (ok, all))| (l.0, ok as f64 / all.max(1) as f64))
                .collect(),
        })
        .collect();
    plot::rate_plot(
        &out.join("success_noise.svg"),
        "Success rate against the tracker's noise",
        "sigma (mm per coordinate)",
        "success rate over seeds",
        &series,
    )
    .map_err(|e| anyhow::anyhow!("{e}"))
}

fn write_md(path: &Path, text: &str) -> Result<()> {
    write_atomic(path, text.as_bytes()).map_err(|e| anyhow::anyhow!("{e}"))
}

/// Writes `cells.csv`, `table.md`, `mse_t_max.svg` and one heat map per task and
/// estimator into `out`.
pub(crate) fn write_outputs(out: &Path, results: &[CellResult]) -> Result<()> {
    write_md(&out.join("cells.csv"), &cells_csv(results))?;
    write_md(&out.join("table.md"), &table_md(results))?;
    if results
        .iter()
        .any(|r| r.cell.noise.0 > 0.0 || r.cell.repeat > 0)
    {
        success_plot(out, results)?;
    }
    // Figure 3.19: Task A's MSE trend for each t_max (at n_max = 2000 when present).
    let task_a: Vec<&CellResult> = results
        .iter()
        .filter(|r| r.cell.task == "task-a" && r.cell.noise.0 == 0.0 && r.cell.repeat == 0)
        .collect();
    if !task_a.is_empty() {
        let n_pick = if task_a.iter().any(|r| r.cell.n_max == 2000) {
            2000
        } else {
            task_a[0].cell.n_max
        };
        let series: Vec<MseSeries> = task_a
            .iter()
            .filter(|r| r.cell.n_max == n_pick)
            .map(|r| MseSeries {
                label: format!("{} t_max = {}", r.cell.variant(), r.cell.t_max),
                points: r.trend.iter().map(|&(s, m)| (s as f64, m)).collect(),
            })
            .collect();
        plot::mse_plot(
            &out.join("mse_t_max.svg"),
            &format!("Task A: MSE trend for each t_max (n_max = {n_pick})"),
            &series,
            &[],
            &[],
        )
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    // Heat maps: samples to success over n_max x t_max, per task and estimator.
    let mut groups: BTreeMap<(String, String), Vec<&CellResult>> = BTreeMap::new();
    for r in results
        .iter()
        .filter(|r| r.cell.noise.0 == 0.0 && r.cell.repeat == 0)
    {
        groups
            .entry((r.cell.task.clone(), r.cell.variant()))
            .or_default()
            .push(r);
    }
    for ((task, est), rs) in groups {
        let mut ns: Vec<usize> = rs.iter().map(|r| r.cell.n_max).collect();
        let mut ts: Vec<usize> = rs.iter().map(|r| r.cell.t_max).collect();
        ns.sort_unstable();
        ns.dedup();
        ts.sort_unstable();
        ts.dedup();
        let values: Vec<Vec<Option<f64>>> = ns
            .iter()
            .map(|&n| {
                ts.iter()
                    .map(|&t| {
                        rs.iter()
                            .find(|r| r.cell.n_max == n && r.cell.t_max == t && r.success)
                            .map(|r| r.samples as f64)
                    })
                    .collect()
            })
            .collect();
        plot::heat_map(
            // A file name without spaces: `forward-ls, adaptive, mu 0.3` gives
            // `forward-ls_adaptive_mu-0.3`.
            &out.join(format!(
                "heatmap_{task}_{}.svg",
                est.replace(", ", "_").replace(' ', "-")
            )),
            &format!("{task}, {est}: samples to success (grey: failed)"),
            "n_max",
            "t_max",
            &ns.iter().map(|n| n.to_string()).collect::<Vec<_>>(),
            &ts.iter().map(|t| t.to_string()).collect::<Vec<_>>(),
            &values,
        )
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    Ok(())
}
