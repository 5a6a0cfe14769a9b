//! The beam search over gripper waypoints: from a simulated cable, moves of one
//! actuated DOF by one step at a time, each simulated quasi-statically, keeping the
//! configurations whose cable is nearest the goal (MSE plus winding error), until one
//! is within the hand-off MSE.

use std::collections::HashSet;

use dlo_planner::DofLimit;
use rayon::prelude::*;

use super::shape_mse;
use super::winding::windings;
use crate::sim::Simulation;
use crate::spec::AutoGoals;

/// What the search needs to know of the scene, in the simulator's units (radians).
#[derive(Debug, Clone)]
pub(super) struct SearchSpace {
    /// One move per actuated DOF and sign: `+step` or `-step` on that DOF.
    pub moves: Vec<Vec<f64>>,
    /// The simulator's largest increment per DOF along a move.
    pub increments: Vec<f64>,
    /// Each DOF's allowed interval (`None`: unbounded).
    pub limits: Vec<Option<DofLimit>>,
    /// The cell size per DOF of the visited set (half a step).
    pub cells: Vec<f64>,
    /// The obstacles' vertical axes, seen from above.
    pub centres: Vec<[f64; 2]>,
    /// How far a rigid cable's farthest point moves per unit of each DOF: 1 for a
    /// translation, the cable length for a rotation.
    pub levers: Vec<f64>,
    /// [`AutoGoals::max_jump`].
    pub max_jump: f64,
}

impl SearchSpace {
    /// The search space of `sim`'s actuated DOF with `opts`' steps.
    pub(super) fn new(
        sim: &Simulation,
        opts: &AutoGoals,
        limits: Vec<Option<DofLimit>>,
        centres: Vec<[f64; 2]>,
        length: f64,
    ) -> Self {
        let rotations = sim.rotation_dofs();
        let pick = |rot: bool, lin: f64, deg: f64| if rot { deg.to_radians() } else { lin };
        let steps: Vec<f64> = rotations
            .iter()
            .map(|&rot| pick(rot, opts.step, opts.step_deg))
            .collect();
        let names = sim.dof_names();
        let mut moves = Vec::with_capacity(2 * steps.len());
        for (k, step) in steps.iter().enumerate() {
            if opts.fixed.contains(&names[k]) {
                continue;
            }
            for sign in [1.0, -1.0] {
                let mut d = vec![0.0; steps.len()];
                d[k] = sign * step;
                moves.push(d);
            }
        }
        Self {
            moves,
            increments: rotations
                .iter()
                .map(|&rot| pick(rot, opts.increment, opts.increment_deg))
                .collect(),
            limits,
            cells: steps.iter().map(|s| 0.5 * s).collect(),
            centres,
            levers: rotations
                .iter()
                .map(|&rot| if rot { length } else { 1.0 })
                .collect(),
            max_jump: opts.max_jump,
        }
    }
}

/// A way found to a goal: the waypoints and the twin's MSE to the goal at the last.
/// Walking them from the search's start with the search's increments gives the
/// search's cable again, bit for bit (the same solves in the same order).
#[derive(Debug, Clone)]
pub(super) struct Way {
    /// Gripper configurations, one per segment, in order.
    pub waypoints: Vec<Vec<f64>>,
    /// The twin's MSE to the goal at the last waypoint.
    pub mse: f64,
}

/// Why no way was found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct NoWay {
    /// The smallest MSE to the goal any searched configuration reached.
    pub best_mse: f64,
    /// Segments simulated.
    pub expansions: usize,
    /// Whether the budget (`max_expansions`) ran out, rather than the depth or the
    /// configurations.
    pub budget_spent: bool,
}

/// A searched configuration: the twin there, where it came from and what it scored.
#[derive(Clone)]
struct Node {
    sim: Simulation,
    /// Index of its segment in the arena (`None` for the start).
    at: Option<usize>,
    cost: f64,
    mse: f64,
    /// Its visited-set key ([`key`]).
    key: Vec<i64>,
}

/// Scores a configuration for the search's goal: its cost, MSE and visited-set key,
/// from one read of its tracking points.
struct Scorer<'a> {
    space: &'a SearchSpace,
    goal: &'a [[f64; 3]],
    goal_windings: Vec<f64>,
    winding_weight: f64,
}

impl Scorer<'_> {
    /// The node of `sim`, come from the segment `at`.
    fn node(&self, sim: Simulation, at: Option<usize>) -> Node {
        let shape = sim.tracking();
        let mse = shape_mse(&shape, self.goal);
        let turns = windings(&shape, &self.space.centres);
        let w: f64 = turns
            .iter()
            .zip(&self.goal_windings)
            .map(|(a, b)| (a - b).powi(2))
            .sum();
        Node {
            key: key(self.space, &sim.r(), &turns),
            sim,
            at,
            cost: mse + self.winding_weight * w,
            mse,
        }
    }
}

/// The segments of the beams kept, each with its parent: the ways found so far.
#[derive(Default)]
struct Arena {
    parent: Vec<Option<usize>>,
    waypoint: Vec<Vec<f64>>,
}

impl Arena {
    fn push(&mut self, parent: Option<usize>, sim: &Simulation) -> usize {
        self.parent.push(parent);
        self.waypoint.push(sim.r());
        self.parent.len() - 1
    }

    /// The waypoints from the start to `at`, in order.
    fn way(&self, mut at: Option<usize>) -> Vec<Vec<f64>> {
        let mut chain = Vec::new();
        while let Some(i) = at {
            chain.push(self.waypoint[i].clone());
            at = self.parent[i];
        }
        chain.reverse();
        chain
    }
}

/// The goal of one search: its shape, its windings and the MSE that ends the search.
pub(super) struct Target<'a> {
    /// The goal's tracking points.
    pub shape: &'a [[f64; 3]],
    /// The twin's MSE to it at which the search stops.
    pub reach: f64,
}

/// The beam search from `start` to `target`; `spent` counts the segments simulated
/// (shared over a scenario's goals, bounded by `opts.max_expansions`); `report` is
/// called after each depth with the segments spent and the best MSE so far.
pub(super) fn search(
    space: &SearchSpace,
    opts: &AutoGoals,
    start: &Simulation,
    target: &Target<'_>,
    spent: &mut usize,
    report: &mut dyn FnMut(usize, f64),
) -> Result<Way, NoWay> {
    let scorer = Scorer {
        space,
        goal: target.shape,
        goal_windings: windings(target.shape, &space.centres),
        winding_weight: opts.winding_weight,
    };
    let mut arena = Arena::default();
    let done = |node: &Node, arena: &Arena| Way {
        waypoints: arena.way(node.at),
        mse: node.mse,
    };
    let first = scorer.node(start.clone(), None);
    if first.mse <= target.reach {
        return Ok(done(&first, &arena));
    }
    let mut visited: HashSet<Vec<i64>> = HashSet::new();
    visited.insert(first.key.clone());
    let mut best = first.mse;
    let mut beam = vec![first];
    for _depth in 0..opts.max_segments {
        if *spent >= opts.max_expansions {
            return Err(NoWay {
                best_mse: best,
                expansions: *spent,
                budget_spent: true,
            });
        }
        // The last depth the budget allows expands only as many segments as are left.
        let jobs = (beam.len() * space.moves.len()).min(opts.max_expansions - *spent);
        let children = expand(&scorer, &beam, jobs);
        *spent += jobs;
        let mut children = keep_best(children, &mut visited, opts.beam_width);
        if children.is_empty() {
            break;
        }
        for child in &mut children {
            let parent = child.at;
            child.at = Some(arena.push(parent, &child.sim));
        }
        best = children.iter().map(|c| c.mse).fold(best, f64::min);
        report(*spent, best);
        let arrived = children
            .iter()
            .filter(|c| c.mse <= target.reach)
            .min_by(|a, b| a.cost.total_cmp(&b.cost));
        if let Some(node) = arrived {
            return Ok(done(node, &arena));
        }
        beam = children;
    }
    Err(NoWay {
        best_mse: best,
        expansions: *spent,
        budget_spent: false,
    })
}

/// The `width` cheapest of `children` whose configuration was not kept before (the
/// cheapest of each), in order of cost (ties in the children's order); their keys
/// join `visited`.
fn keep_best(mut children: Vec<Node>, visited: &mut HashSet<Vec<i64>>, width: usize) -> Vec<Node> {
    children.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    let mut kept = Vec::with_capacity(width);
    for child in children {
        if kept.len() == width {
            break;
        }
        if visited.insert(child.key.clone()) {
            kept.push(child);
        }
    }
    kept
}

/// The first `jobs` moves of the beam in the order (parent, move), simulated in
/// parallel; the children come back in that order, whatever the thread count. A
/// child's `at` is its parent's segment until it is kept.
fn expand(scorer: &Scorer<'_>, beam: &[Node], jobs: usize) -> Vec<Node> {
    let space = scorer.space;
    let jobs: Vec<(usize, usize)> = (0..beam.len())
        .flat_map(|b| (0..space.moves.len()).map(move |m| (b, m)))
        .take(jobs)
        .collect();
    jobs.par_iter()
        .filter_map(|&(b, m)| {
            let parent = &beam[b];
            let sim = segment(space, &parent.sim, &space.moves[m])?;
            Some(scorer.node(sim, parent.at))
        })
        .collect()
}

/// The twin after moving from `from` by `delta` (clipped to the DOF limits), or
/// `None` if the move is empty, the simulator refuses it or the cable jumps
/// ([`SearchSpace::max_jump`]) on the way.
fn segment(space: &SearchSpace, from: &Simulation, delta: &[f64]) -> Option<Simulation> {
    let r = from.r();
    let to: Vec<f64> = r
        .iter()
        .zip(delta)
        .zip(&space.limits)
        .map(|((x, d), lim)| match lim {
            Some(l) => (x + d).clamp(l.min, l.max),
            None => x + d,
        })
        .collect();
    if to.iter().zip(&r).all(|(a, b)| (a - b).abs() < 1e-12) {
        return None;
    }
    let mut sim = from.clone();
    let mut before = (sim.r(), sim.tracking());
    let mut smooth = true;
    sim.walk_to_with(&to, &space.increments, &mut |now| {
        let after = (now.r(), now.tracking());
        smooth &= !jumped(space, &before, &after);
        before = after;
    })
    .ok()?;
    smooth.then_some(sim)
}

/// Whether the cable jumped from `before` to `after` (configuration, tracking
/// points): its RMS displacement beyond `max_jump` times the rigid bound.
fn jumped(space: &SearchSpace, before: &super::Sample, after: &super::Sample) -> bool {
    let bound: f64 = before
        .0
        .iter()
        .zip(&after.0)
        .zip(&space.levers)
        .map(|((a, b), lever)| (a - b).abs() * lever)
        .sum();
    let squared: f64 = before
        .1
        .iter()
        .zip(&after.1)
        .map(|(p, q)| (0..3).map(|i| (p[i] - q[i]).powi(2)).sum::<f64>())
        .sum();
    let rms = (squared / before.1.len().max(1) as f64).sqrt();
    rms > space.max_jump * bound
}

/// The visited-set key of a configuration `r` whose cable winds `turns` about the
/// obstacles: its cell in r and each winding to the nearest radian (two cables at the
/// same gripper pose that go round a peg differently are different configurations).
fn key(space: &SearchSpace, r: &[f64], turns: &[f64]) -> Vec<i64> {
    let cells = r
        .iter()
        .zip(&space.cells)
        .map(|(x, c)| (x / c).round() as i64);
    cells
        .chain(turns.iter().map(|w| w.round() as i64))
        .collect()
}
