//! The truncation of the E-step: for every point, the nodes whose centroid lies
//! within a radius, found through a spatial hash of the centroids and kept as a
//! compressed list that later iterations reuse while the nodes stay within it.
//!
//! Cells have edge `2 r`, so the ball of radius `r` about a point meets at most the
//! 2 × 2 × 2 cells nearest to it. Cells are hashed into a fixed table of buckets
//! (a counting sort of the nodes, no allocation after the first build); a bucket
//! shared by two cells only costs distance checks, and each of a point's buckets
//! is visited once, so no node is listed twice.

use nalgebra::Vector3;

/// Buckets of the hash table (a power of two).
const BUCKETS: usize = 1024;

/// The candidate lists and the hash table they are built with.
#[derive(Debug, Clone, Default)]
pub(crate) struct Candidates {
    /// Point `m`'s candidates are `nodes[offsets[m]..offsets[m + 1]]`.
    pub(crate) offsets: Vec<u32>,
    /// Node indices, point by point.
    pub(crate) nodes: Vec<u32>,
    /// The radius the lists were built with, metres.
    pub(crate) radius: f64,
    /// The centroids the lists were built from.
    pub(crate) built_at: Vec<Vector3<f64>>,
    bucket_start: Vec<u32>,
    bucket_nodes: Vec<u32>,
    node_bucket: Vec<u32>,
}

fn cell_of(p: &Vector3<f64>, h: f64) -> ([i64; 3], [i64; 3]) {
    let mut cell = [0_i64; 3];
    let mut side = [0_i64; 3];
    for k in 0..3 {
        let f = p[k] / h;
        // floor without a libm call; `as` saturates for huge or infinite
        // quotients (never a panic).
        let t = f as i64;
        let c = if (t as f64) > f { t.wrapping_sub(1) } else { t };
        cell[k] = c;
        side[k] = if f - (c as f64) < 0.5 { -1 } else { 1 };
    }
    (cell, side)
}

fn bucket(c: [i64; 3]) -> usize {
    let h = c[0].wrapping_mul(73_856_093)
        ^ c[1].wrapping_mul(19_349_663)
        ^ c[2].wrapping_mul(83_492_791);
    (h as u64 as usize) & (BUCKETS - 1)
}

impl Candidates {
    /// Rebuilds the lists: for each of `points`, the `centroids` within `radius`.
    pub(crate) fn build(
        &mut self,
        centroids: &[Vector3<f64>],
        points: &[Vector3<f64>],
        radius: f64,
    ) {
        self.radius = radius;
        self.built_at.clear();
        self.built_at.extend_from_slice(centroids);
        self.hash_nodes(centroids, 2.0 * radius);
        self.offsets.clear();
        self.nodes.clear();
        self.offsets.push(0);
        let r2 = radius * radius;
        for p in points {
            let (cell, side) = cell_of(p, 2.0 * radius);
            // Each node is in one bucket: visiting each of the point's buckets once
            // lists each node once.
            let mut seen = [usize::MAX; 8];
            for corner in 0..8 {
                let c = [0, 1, 2]
                    .map(|k| cell[k].wrapping_add(if corner >> k & 1 == 1 { side[k] } else { 0 }));
                let b = bucket(c);
                if seen[..corner].contains(&b) {
                    continue;
                }
                seen[corner] = b;
                for &node in &self.bucket_nodes
                    [self.bucket_start[b] as usize..self.bucket_start[b + 1] as usize]
                {
                    if (centroids[node as usize] - p).norm_squared() <= r2 {
                        self.nodes.push(node);
                    }
                }
            }
            self.offsets.push(self.nodes.len() as u32);
        }
    }

    /// The counting sort of the nodes into the buckets of cells of edge `h`.
    fn hash_nodes(&mut self, centroids: &[Vector3<f64>], h: f64) {
        let n = centroids.len();
        self.node_bucket.clear();
        self.node_bucket
            .extend(centroids.iter().map(|c| bucket(cell_of(c, h).0) as u32));
        self.bucket_start.clear();
        self.bucket_start.resize(BUCKETS + 1, 0);
        for &b in &self.node_bucket {
            self.bucket_start[b as usize + 1] += 1;
        }
        for b in 0..BUCKETS {
            self.bucket_start[b + 1] += self.bucket_start[b];
        }
        self.bucket_nodes.clear();
        self.bucket_nodes.resize(n, 0);
        let mut fill = [0_u32; BUCKETS];
        for (i, &b) in self.node_bucket.iter().enumerate() {
            let b = b as usize;
            self.bucket_nodes[(self.bucket_start[b] + fill[b]) as usize] = i as u32;
            fill[b] += 1;
        }
    }

    /// Shrinks the lists to the nodes now within `radius` of their point, if the
    /// old lists are known to hold all of them (`radius` plus the centroids' motion
    /// since the build within the old radius); `false` (lists unchanged) if not.
    pub(crate) fn shrink(
        &mut self,
        centroids: &[Vector3<f64>],
        points: &[Vector3<f64>],
        radius: f64,
    ) -> bool {
        if radius + self.moved(centroids) > self.radius {
            return false;
        }
        let r2 = radius * radius;
        let mut kept = 0;
        for m in 0..points.len() {
            let (a, b) = (self.offsets[m] as usize, self.offsets[m + 1] as usize);
            self.offsets[m] = kept as u32;
            for k in a..b {
                let node = self.nodes[k];
                if (centroids[node as usize] - points[m]).norm_squared() <= r2 {
                    self.nodes[kept] = node;
                    kept += 1;
                }
            }
        }
        self.offsets[points.len()] = kept as u32;
        self.nodes.truncate(kept);
        self.radius = radius;
        self.built_at.clear();
        self.built_at.extend_from_slice(centroids);
        true
    }

    /// The largest distance a centroid moved since the lists were built.
    fn moved(&self, centroids: &[Vector3<f64>]) -> f64 {
        centroids
            .iter()
            .zip(&self.built_at)
            .map(|(c, b)| (c - b).norm_squared())
            .fold(0.0, f64::max)
            .sqrt()
    }

    /// Whether the lists still hold every node within `needed` of every point: the
    /// centroids moved less than `radius − needed` since they were built.
    pub(crate) fn still_cover(&self, centroids: &[Vector3<f64>], needed: f64) -> bool {
        if self.built_at.len() != centroids.len() {
            return false;
        }
        needed + self.moved(centroids) <= self.radius
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lists_hold_exactly_the_nodes_within_the_radius() {
        let centroids: Vec<Vector3<f64>> = (0..40)
            .map(|i| {
                let t = f64::from(i) * 0.3;
                Vector3::new(0.01 * t.cos(), 0.01 * t.sin(), 0.002 * t)
            })
            .collect();
        let points: Vec<Vector3<f64>> = (0..200)
            .map(|m| {
                let t = f64::from(m) * 0.061;
                Vector3::new(0.011 * (1.3 * t).cos(), 0.009 * t.sin(), 0.0023 * t - 0.001)
            })
            .collect();
        let mut c = Candidates::default();
        let r = 0.004;
        c.build(&centroids, &points, r);
        assert_exact(&c, &centroids, &points, r);
        // Moved by 0.5 mm, the lists shrink to 2 mm and stay exact; to 3.8 mm they
        // cannot be proved complete and are kept.
        let moved: Vec<Vector3<f64>> = centroids
            .iter()
            .map(|c| c + Vector3::new(0.0005, 0.0, 0.0))
            .collect();
        assert!(!c.shrink(&moved, &points, 0.0038));
        assert!(c.shrink(&moved, &points, 0.002));
        assert_exact(&c, &moved, &points, 0.002);
    }

    fn assert_exact(c: &Candidates, centroids: &[Vector3<f64>], points: &[Vector3<f64>], r: f64) {
        for (m, p) in points.iter().enumerate() {
            let mut got: Vec<u32> =
                c.nodes[c.offsets[m] as usize..c.offsets[m + 1] as usize].to_vec();
            got.sort_unstable();
            let want: Vec<u32> = (0..centroids.len() as u32)
                .filter(|&i| (centroids[i as usize] - p).norm() <= r)
                .collect();
            assert_eq!(got, want, "point {m}");
        }
    }
}
