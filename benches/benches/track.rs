//! Cost of one `dlo_track::Tracker::update` (85 nodes, warm start from the previous
//! frame, the ends held, the cable moving 2 to 3 mm a frame) with 2 000 and 10 000
//! points and with a fifth of the cable hidden; and, measured in the same run as
//! the yardsticks the medians are reported against, the per-update cost of only
//! computing all N × P squared distances, and of the same update with an
//! untruncated (dense) E-step.
//!
//! Report the update against the baselines of the same run: machines differ, and
//! shared ones differ from run to run.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use dlo_track::{Tracker, TrackerConfig};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const N: usize = 85;
const RADIUS: f64 = 0.0025;

/// The chain at phase `t`: a 0.5 m helix piece bending and moving with `t`.
fn chain(t: f64) -> Vec<Point3<f64>> {
    let edge = 0.5 / (N - 1) as f64;
    let mut p = Vector3::new(0.002 * t, 0.001 * t, 0.1);
    let mut out = vec![Point3::from(p)];
    for k in 0..N - 1 {
        let s = k as f64 / (N - 1) as f64;
        let (yaw, pitch) = ((1.5 + 0.01 * t) * s - 0.7, 0.3 * (6.0 * s).sin());
        p += Vector3::new(
            yaw.cos() * pitch.cos(),
            yaw.sin() * pitch.cos(),
            pitch.sin(),
        ) * edge;
        out.push(Point3::from(p));
    }
    out
}

/// `points` on the upper half of the tube seen from above, 0.75 mm depth noise,
/// 5 % stray points; nodes in `hidden` (a share of the cable's middle) unseen.
fn cloud(nodes: &[Point3<f64>], points: usize, hidden: f64, rng: &mut ChaCha8Rng) -> Vec<[f64; 3]> {
    let mut out = Vec::with_capacity(points);
    let (lo, hi) = (0.5 - hidden / 2.0, 0.5 + hidden / 2.0);
    while out.len() < points * 95 / 100 {
        let s = rng.random::<f64>() * (N - 1) as f64;
        if (lo..hi).contains(&(s / (N - 1) as f64)) {
            continue;
        }
        let e = (s as usize).min(N - 2);
        let (a, b) = (nodes[e].coords, nodes[e + 1].coords);
        let tangent = (b - a).normalize();
        let up = (Vector3::z() - tangent * tangent.z).normalize();
        let u = RADIUS * (2.0 * rng.random::<f64>() - 1.0);
        let depth =
            0.00075 * (rng.random::<f64>() + rng.random::<f64>() + rng.random::<f64>() - 1.5) * 2.0;
        let p = a
            + (b - a) * (s - e as f64)
            + tangent.cross(&up) * u
            + up * (RADIUS * RADIUS - u * u).sqrt()
            + Vector3::z() * depth;
        out.push([p.x, p.y, p.z]);
    }
    while out.len() < points {
        out.push([
            rng.random::<f64>() * 0.6 - 0.05,
            rng.random::<f64>() * 0.5 - 0.1,
            0.05 + 0.1 * rng.random::<f64>(),
        ]);
    }
    out
}

/// 64 frames going out and back, so that consecutive frames (cyclically) differ
/// by one small step, with their held ends.
type Frame = (Vec<[f64; 3]>, [(usize, Point3<f64>); 2]);

fn frames(points: usize, hidden: f64) -> Vec<Frame> {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    (0..32)
        .chain((0..32).rev())
        .map(|t| {
            let nodes = chain(f64::from(t));
            (
                cloud(&nodes, points, hidden, &mut rng),
                [(0, nodes[0]), (N - 1, nodes[N - 1])],
            )
        })
        .collect()
}

fn bench_update(
    c: &mut Criterion,
    group: &str,
    id: &str,
    config: TrackerConfig,
    points: usize,
    hidden: f64,
) {
    let frames = frames(points, hidden);
    let mut tracker = Tracker::new(&chain(0.0), config).expect("a valid chain");
    let mut iterations = 0;
    for (cloud, held) in &frames {
        iterations += tracker
            .update(cloud, held)
            .expect("a valid frame")
            .iterations();
    }
    println!(
        "{group}/{id}: {:.1} EM iterations per update",
        iterations as f64 / frames.len() as f64
    );
    let mut k = 0;
    c.benchmark_group(group)
        .bench_function(BenchmarkId::from_parameter(id), |b| {
            b.iter(|| {
                let (cloud, held) = &frames[k % frames.len()];
                k += 1;
                let state = tracker.update(black_box(cloud), held);
                black_box(state.map(|s| s.sigma2()).ok())
            })
        });
}

fn bench(c: &mut Criterion) {
    let cfg = TrackerConfig::default;
    bench_update(c, "track/update", "85 nodes, 2000 points", cfg(), 2000, 0.0);
    bench_update(
        c,
        "track/update",
        "85 nodes, 10000 points",
        cfg(),
        10_000,
        0.0,
    );
    bench_update(
        c,
        "track/update",
        "85 nodes, 2000 points, 20% hidden",
        cfg(),
        2000,
        0.2,
    );
    // The yardsticks: all N × P squared distances once, and a dense E-step.
    let nodes = chain(0.0);
    let cloud = &frames(2000, 0.0)[0].0;
    c.benchmark_group("track/baseline").bench_function(
        BenchmarkId::from_parameter("all N x P squared distances, 2000 points"),
        |b| {
            b.iter(|| {
                let mut sum = 0.0;
                for p in black_box(cloud) {
                    for n in &nodes {
                        sum += (Vector3::from(*p) - n.coords).norm_squared().min(1.0);
                    }
                }
                black_box(sum)
            })
        },
    );
    let dense = TrackerConfig {
        truncation: 1000.0,
        ..cfg()
    };
    bench_update(
        c,
        "track/baseline",
        "dense E-step update, 2000 points",
        dense,
        2000,
        0.0,
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
