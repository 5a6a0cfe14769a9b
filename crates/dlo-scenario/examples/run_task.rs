//! Run a built-in task end to end and write its outputs.
//!
//! Run it with `cargo run -p dlo-scenario --example run_task`.
//!
//! [`dlo_scenario::load`] reads the thesis's Task A (one goal in free space) from the
//! scenarios embedded in the crate; [`dlo_scenario::run`] teaches its goal in the
//! simulator, resets the cable and drives the planner over the simulated cable,
//! calling back with its [`Progress`] every few hundred samples. The returned
//! [`RunRecord`](dlo_scenario::RunRecord) holds the summary, the planner's trace and
//! the scene's snapshots; the example prints the thesis-style table and writes the
//! outputs (`trace.csv`, `summary.json`, `cable.csv`, `grippers.csv`, `mse.svg`,
//! `shapes.svg`; the animation is skipped to keep the example quick) to
//! `dlo-examples/run_task` in the system's temporary folder.
//!
//! `dlo run task-a` does the same from the command line. The example caps the run at
//! 20 000 samples ([`RunOptions::max_samples_total`]; Task A needs about 2 000) and
//! returns an error if the task did not succeed, saying why it stopped.

use dlo_scenario::{Progress, RunOptions, WriteOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let loaded = dlo_scenario::load("task-a")?;
    println!("{} ({})", loaded.scenario.description, loaded.origin);

    let options = RunOptions {
        max_samples_total: Some(20_000),
        ..RunOptions::default()
    };
    // The callback sees where the run is; a CLI would drive a progress bar with it.
    let mut progress = |p: Progress| {
        if p.phase == "teaching" {
            println!("  teaching {} goal(s) in the simulator", p.goals);
        } else {
            println!(
                "  {:<16} goal {}/{}, MSE {:>9.3}, {} samples",
                p.phase, p.goal, p.goals, p.mse, p.samples
            );
        }
    };
    let record = dlo_scenario::run(&loaded, &options, &mut progress)?;
    println!("\n{}", record.report());

    // The outputs, as `dlo run` writes them (without the animation).
    let dir = std::env::temp_dir().join("dlo-examples").join("run_task");
    dlo_scenario::output::prepare_dir(&dir)?;
    record.write_with(&dir, &WriteOptions { animation: false })?;
    println!("outputs written to {}", dir.display());

    // A failed task is a record, not an error: say why it stopped.
    let summary = &record.summary;
    if !summary.success {
        let why = summary
            .failure
            .as_deref()
            .unwrap_or("a goal's true MSE is above its threshold");
        return Err(format!("{} did not succeed: {why}", summary.scenario).into());
    }
    Ok(())
}
