//! A first chain from a cloud alone: voxel centroids, the density filter against
//! stray points, a minimum spanning forest, the longest path of its largest tree,
//! and `N` nodes resampled along that path by arclength.

use nalgebra::Vector3;

use crate::error::TrackError;

/// Occupied voxels above which the voxel edge is doubled (Prim's tree is O(V²)).
const MAX_VOXELS: usize = 4096;

/// Smoothing passes over the resampled chain: the voxel centroids zigzag at the
/// voxels' scale, a few nodes, and a chain that starts wiggly stays so (CPD's
/// coherence keeps the template's shape below the kernel's width).
const SMOOTHING_PASSES: usize = 10;

/// A voxel's centroid and point count.
type Voxel = (Vector3<f64>, usize);

/// `n` nodes along the cloud's skeleton, spanning `length` if given (else the
/// skeleton's own length), in one of the two directions.
pub(crate) fn chain_from_cloud(
    points: &[Vector3<f64>],
    n: usize,
    length: Option<f64>,
    voxel: f64,
) -> Result<Vec<Vector3<f64>>, TrackError> {
    let mut edge = voxel;
    let mut voxels = voxelise(points, edge);
    while voxels.len() > MAX_VOXELS {
        edge *= 2.0;
        voxels = voxelise(points, edge);
    }
    let voxels = dense_only(voxels);
    if voxels.len() < 2 {
        return Err(TrackError::NoSkeleton {
            reason: "fewer than 2 occupied voxels after the density filter",
        });
    }
    let path = longest_path(&voxels, 2.5 * edge);
    if path.len() < 2 {
        return Err(TrackError::NoSkeleton {
            reason: "no two voxels of the largest tree are neighbours",
        });
    }
    let mut chain = resample(&smooth(&path), n, length);
    for _ in 0..SMOOTHING_PASSES {
        chain = smooth(&chain);
    }
    Ok(chain)
}

/// Voxel centroids and counts, in the order of their integer keys.
fn voxelise(points: &[Vector3<f64>], edge: f64) -> Vec<Voxel> {
    let key = |p: &Vector3<f64>| p.map(|c| (c / edge).floor() as i64);
    let mut keyed: Vec<([i64; 3], usize)> = points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let k = key(p);
            ([k.x, k.y, k.z], i)
        })
        .collect();
    keyed.sort_unstable();
    let mut voxels: Vec<Voxel> = Vec::new();
    let mut last = None;
    for (k, i) in keyed {
        if last != Some(k) {
            voxels.push((Vector3::zeros(), 0));
            last = Some(k);
        }
        if let Some(v) = voxels.last_mut() {
            v.0 += points[i];
            v.1 += 1;
        }
    }
    voxels.into_iter().map(|(s, c)| (s / c as f64, c)).collect()
}

/// The voxels with at least a tenth of the median count (and 2): stray points
/// make sparse voxels, the cable dense ones.
fn dense_only(voxels: Vec<Voxel>) -> Vec<Voxel> {
    let mut counts: Vec<usize> = voxels.iter().map(|v| v.1).collect();
    counts.sort_unstable();
    let median = counts.get(counts.len() / 2).copied().unwrap_or(0);
    let threshold = (median / 10).max(2);
    voxels.into_iter().filter(|v| v.1 >= threshold).collect()
}

/// The minimum spanning forest (Prim, edges up to `max_edge`) as parent links;
/// `parent[i] == i` for a tree's root.
fn spanning_forest(voxels: &[Voxel], max_edge: f64) -> Vec<usize> {
    let n = voxels.len();
    let mut parent: Vec<usize> = (0..n).collect();
    let mut best = vec![f64::INFINITY; n];
    let mut done = vec![false; n];
    let mut current = 0;
    for _ in 0..n {
        done[current] = true;
        let mut next = None;
        for j in 0..n {
            if done[j] {
                continue;
            }
            let d = (voxels[j].0 - voxels[current].0).norm();
            if d <= max_edge && d < best[j] {
                best[j] = d;
                parent[j] = current;
            }
            if next.is_none_or(|k: usize| best[j] < best[k]) {
                next = Some(j);
            }
        }
        let Some(k) = next else { break };
        if best[k].is_infinite() {
            parent[k] = k; // a new tree
        }
        current = k;
    }
    parent
}

/// The longest path (by length) in the largest tree (by points) of the forest.
fn longest_path(voxels: &[Voxel], max_edge: f64) -> Vec<Vector3<f64>> {
    let parent = spanning_forest(voxels, max_edge);
    let n = voxels.len();
    let mut adj = vec![Vec::new(); n];
    for (i, &p) in parent.iter().enumerate() {
        if p != i {
            let w = (voxels[i].0 - voxels[p].0).norm();
            adj[i].push((p, w));
            adj[p].push((i, w));
        }
    }
    let root_of = |mut i: usize| {
        while parent[i] != i {
            i = parent[i];
        }
        i
    };
    let mut weight = vec![0_usize; n];
    for i in 0..n {
        weight[root_of(i)] += voxels[i].1;
    }
    let root = (0..n)
        .max_by_key(|&i| (weight[i], std::cmp::Reverse(i)))
        .unwrap_or(0);
    let (far, _) = farthest(&adj, root);
    let (other, back) = farthest(&adj, far);
    let mut path = vec![voxels[other].0];
    let mut at = other;
    while at != far {
        at = back[at];
        path.push(voxels[at].0);
    }
    path
}

/// The node farthest from `start` in its tree and the links back toward `start`.
fn farthest(adj: &[Vec<(usize, f64)>], start: usize) -> (usize, Vec<usize>) {
    let mut dist = vec![f64::INFINITY; adj.len()];
    let mut back: Vec<usize> = (0..adj.len()).collect();
    dist[start] = 0.0;
    let mut stack = vec![start];
    while let Some(i) = stack.pop() {
        for &(j, w) in &adj[i] {
            if dist[j].is_infinite() {
                dist[j] = dist[i] + w;
                back[j] = i;
                stack.push(j);
            }
        }
    }
    let far = (0..adj.len())
        .filter(|&i| dist[i].is_finite())
        .max_by(|&a, &b| dist[a].total_cmp(&dist[b]))
        .unwrap_or(start);
    (far, back)
}

/// A three-point moving average, ends kept: the voxel centroids zigzag.
fn smooth(path: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
    let n = path.len();
    (0..n)
        .map(|i| {
            if i == 0 || i + 1 == n {
                path[i]
            } else {
                (path[i - 1] + path[i] * 2.0 + path[i + 1]) / 4.0
            }
        })
        .collect()
}

/// `n` points evenly spaced by arclength over `length` (centred on the path,
/// extended along the end tangents if the path is shorter).
fn resample(path: &[Vector3<f64>], n: usize, length: Option<f64>) -> Vec<Vector3<f64>> {
    let mut arc = vec![0.0; path.len()];
    for i in 1..path.len() {
        arc[i] = arc[i - 1] + (path[i] - path[i - 1]).norm();
    }
    let total = arc[path.len() - 1];
    let length = length.unwrap_or(total);
    let start = 0.5 * (total - length);
    (0..n)
        .map(|k| point_at(path, &arc, start + length * k as f64 / (n - 1) as f64))
        .collect()
}

/// The point at arclength `s` of the polyline, extrapolated beyond its ends.
fn point_at(path: &[Vector3<f64>], arc: &[f64], s: f64) -> Vector3<f64> {
    let last = path.len() - 1;
    let seg = arc.partition_point(|&a| a <= s).clamp(1, last);
    let (a, b) = (path[seg - 1], path[seg]);
    let len = arc[seg] - arc[seg - 1];
    if len <= 0.0 {
        return a;
    }
    a + (b - a) * ((s - arc[seg - 1]) / len)
}
