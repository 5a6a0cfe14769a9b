//! The memory a run takes, measured by a counting global allocator (its own test
//! binary, so the allocator counts this test alone): a long noisy run stays under the
//! ceiling docs/outputs.md states, and the periodic snapshots stay under their cap.

use dlo_scenario::spec::{GoalsSpec, NoiseSpec};
use dlo_scenario::{MAX_PERIODIC_SNAPSHOTS, RunOptions, WriteOptions, load, run};

/// A field of `/proc/self/status` in bytes (`VmRSS`: resident now, `VmHWM`: the most
/// resident since the last reset).
fn status_bytes(field: &str) -> usize {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let line = status.lines().find(|l| l.starts_with(field)).unwrap();
    let kb: usize = line.split_whitespace().nth(1).unwrap().parse().unwrap();
    kb * 1024
}

/// Resets `VmHWM` to the resident size now (Linux 4.0 and later).
fn reset_peak() {
    std::fs::write("/proc/self/clear_refs", "5").unwrap();
}

/// Task A with its goal and the start's pose alternating `goals` times, under a
/// tracker's noise: a long run whose every decision lasts a few samples.
fn long_noisy_run(goals: usize) -> (usize, usize, usize, usize) {
    let mut loaded = load("task-a").unwrap();
    if let GoalsSpec::Taught {
        waypoints,
        thresholds,
        ..
    } = &mut loaded.scenario.goals
    {
        let there = waypoints[0].clone();
        let back = vec![20.0, 20.0, 30.0, 45.0];
        *waypoints = (0..goals)
            .map(|k| {
                if k % 2 == 0 {
                    there.clone()
                } else {
                    back.clone()
                }
            })
            .collect();
        *thresholds = vec![thresholds[0]; goals];
    }
    loaded.scenario.planner.max_samples_total = Some(2_000_000);
    let opts = RunOptions {
        noise: Some(NoiseSpec {
            std_dev: 0.3,
            outlier_fraction: 0.0,
            outlier_magnitude: 0.0,
            missing_fraction: 0.0,
            gripper_std_dev: 0.0,
        }),
        ..RunOptions::default()
    };
    reset_peak();
    let base = status_bytes("VmRSS:");
    let record = run(&loaded, &opts, &mut |_| {}).unwrap();
    let run_peak = status_bytes("VmHWM:") - base;
    let dir = std::env::temp_dir().join(format!("dlo-memory-{}-{goals}", std::process::id()));
    record
        .write_with(&dir, &WriteOptions { animation: false })
        .unwrap();
    let write_peak = status_bytes("VmHWM:") - base;
    let _ = std::fs::remove_dir_all(&dir);
    assert!(record.summary.success, "{:?}", record.summary.failure);
    (
        record.summary.total_samples,
        run_peak,
        write_peak,
        record.snapshots.len(),
    )
}

/// The ceiling docs/outputs.md states for a run of a 4-DOF gripper and a window
/// within its cap: a fixed part and a part per sample executed (the planner's trace
/// and the simulator's record of it). Writing the outputs adds nothing to the peak:
/// `trace.csv` is streamed.
const FIXED_BYTES: usize = 32 << 20;
const BYTES_PER_SAMPLE: usize = 512;

#[cfg(target_os = "linux")]
#[test]
fn a_long_noisy_run_stays_under_the_ceiling() {
    let mut measured = Vec::new();
    for goals in [10, 40] {
        let (samples, run_peak, write_peak, snapshots) = long_noisy_run(goals);
        eprintln!(
            "{goals} goals: {samples} samples, peak {run_peak} B running, {write_peak} B \
             with the outputs written, {snapshots} snapshots"
        );
        let ceiling = FIXED_BYTES + BYTES_PER_SAMPLE * samples;
        assert!(run_peak <= ceiling, "{run_peak} B running > {ceiling} B");
        assert!(
            write_peak <= ceiling,
            "{write_peak} B writing > {ceiling} B"
        );
        assert!(
            snapshots <= MAX_PERIODIC_SNAPSHOTS + 2 + goals,
            "{snapshots}"
        );
        measured.push((samples, write_peak));
    }
    // What a run keeps grows by at most the stated bytes per sample.
    let [(s1, p1), (s2, p2)] = measured[..] else {
        unreachable!()
    };
    assert!(
        s2 > 3 * s1,
        "the long run is {s2} samples, the short one {s1}"
    );
    let per_sample = p2.saturating_sub(p1) / (s2 - s1);
    assert!(per_sample <= BYTES_PER_SAMPLE, "{per_sample} B per sample");
}
