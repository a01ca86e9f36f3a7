//! Jumps: expected, not optimistic, costs over the graph where the data's transitions
//! are stochastic (issue 31; the graph planner's `jumps` setting).
//!
//! MAD counts a transition that happens with any positive probability as one step
//! (Steccanella & Jonsson 2022, §4: the minimum action distance is a shortest path in the
//! graph of transitions with positive probability), so on a teleporting maze d̂ puts a
//! teleporter one step from every one of its exits, the dead-end pocket among them, and a
//! graph weighted by d̂ routes through it as if the agent chose its exit. The paper's
//! future work is a distance for stochastic transitions; this is the stochastic shortest
//! path over the graph instead, with the outcome distribution of each jump estimated from
//! the data's transitions:
//!
//! 1. **What a jump is.** A dataset transition whose observation moves farther than
//!    [`JUMP_FACTOR`] times the median move of the transitions that moved (in raw
//!    observation space, L2): no action of the data's moved that far in one step, so the
//!    env moved the agent (a teleporter, a reset inside a trajectory). Every transition of
//!    the dataset is scanned, up to [`MAX_JUMPS`] jumps are kept (a uniform sample).
//! 2. **Where jumps happen, and where they land.** Each jump's start and landing attach to
//!    their nearest waypoints by d̂ (symmetrised) among those the walkability test of item 3
//!    admits (the nearest in raw space when none does): d̂ puts a teleporter's entrance one
//!    step from its exits, so the d̂-nearest waypoint of an entrance may sit at an exit,
//!    and a jump attached there would have the agent wait at the exit for a teleport that
//!    never comes (measured on teleport-navigate). A waypoint u where jumps start jumps with
//!    probability p(u) = (jumps from u) / (transitions from u), the denominator estimated
//!    from the graph's candidate sample (the candidates nearest u with a successor, scaled
//!    to the whole dataset), at most 1; its landings are distributed as the data's were.
//! 3. **Edges a jump would explain.** A d̂ edge u → v whose observations lie farther apart
//!    than a walk's reach times its length in steps (at least one) cannot be walked; d̂
//!    is short there because the data jumped. A walk's reach per step is [`WALK_SLACK`]
//!    times the 99th percentile of the moves that are not jumps: the test rejects an edge
//!    whose d̂ is less than half the fewest steps the data's moves could cover it in (d̂
//!    chains teleporter entrances, exits and what lies beside them, so a dead-end pocket
//!    sits a few d̂ steps from cells across a wall). It was first the jump threshold per
//!    step, which let those edges through (measured on teleport-navigate). An edge whose
//!    straight line passes within a walk's reach of a *jump pad* is not walkable either,
//!    unless the pad lies within that reach of one of its ends: the pads are the places
//!    the data's jumps started from (a greedy cover of the jump starts at spacing `reach`,
//!    at most [`MAX_PADS`]), and a walk through one is teleported before it arrives (on
//!    teleport-navigate, an edge from the cell below the teleporter (5, 1) to the cell
//!    beyond it held the agent beside the teleporter for the whole episode; an edge that
//!    ends at the pad, into the teleporter, stays). Those edges are dropped, and so are
//!    the goal's and the current state's attachments that fail the same tests: the jump
//!    model stands in for them.
//! 4. **Expected cost-to-go.** Value iteration on V(u) = (1 − p(u))·min(d̂(u, g) if the goal
//!    attached to u, min over edges u → v of d̂(u, v) + V(v)) + p(u)·(1 + Σ_l q_u(l) V(l)),
//!    from the Dijkstra values over the walkable edges (a waypoint only a jump reaches
//!    starts at a finite value above any route's), until no value moves by more than
//!    [`VALUE_TOLERANCE`] (relative) or after [`MAX_SWEEPS`] sweeps; a value still that
//!    high is no route. Being stuck costs that value too, so a jump that may land where no
//!    route leads is avoided where a surer route exists, and taken where none does.
//!    A landing in a **trap** costs it too, whatever edges lead out: a waypoint where at
//!    least [`TRAP_LANDINGS`] jumps landed with [`ESCAPE_EVIDENCE_STEPS`] steps of their
//!    trajectory left, and no such trajectory ever got farther from its landing than
//!    [`ESCAPE_STEPS`] walk steps' reach (on teleport-navigate all 375 trajectories that
//!    land in the dead-end pocket (1, 7) stay there, and d̂ still joins the pocket to cells
//!    across its walls, at seeds 1 and 2 by edges the raw tests pass).
//!    The next hop is the minimising edge. `mad::planner::ssp` checks the same Bellman
//!    equation against the exact expected distance of a teleporting grid.

use super::graph::{CostToGo, Graph, Hop};
use crate::data::Dataset;
use crate::error::Result;
use crate::nn::Matrix;
use mad_envs::Rng;

/// A transition jumps when its observation moves farther than this many times the median
/// move of the data's transitions that moved.
pub const JUMP_FACTOR: f32 = 10.0;
/// A walk reaches this many times the 99th percentile of the data's moves (those that
/// are not jumps) per step: the slack left for d̂ underestimating a short distance.
pub const WALK_SLACK: f32 = 2.0;
/// At most this many jumps are kept (a uniform sample beyond).
pub const MAX_JUMPS: usize = 8_192;
/// At most this many jump pads (item 3).
pub const MAX_PADS: usize = 256;
/// A landing escapes when the rest of its trajectory gets farther from it than this many
/// walk steps' reach (item 4).
pub const ESCAPE_STEPS: f32 = 20.0;
/// A landing is evidence about escaping only with at least this many steps left in its
/// trajectory (item 4).
pub const ESCAPE_EVIDENCE_STEPS: usize = 100;
/// A waypoint is a trap when at least this many landings there are evidence, and none
/// escaped (item 4).
pub const TRAP_LANDINGS: usize = 3;
/// Value iteration stops when no value moves by more than this, relative.
pub const VALUE_TOLERANCE: f32 = 1e-4;
/// Value iteration stops after this many sweeps whatever the tolerance.
pub const MAX_SWEEPS: usize = 10_000;

/// The data's jumps: the raw-space threshold and the dataset rows a jump starts from.
#[derive(Debug, Clone, PartialEq)]
pub struct Jumps {
    /// The median move (L2, raw observations) of the transitions that moved.
    pub median_move: f32,
    /// A move longer than this is a jump.
    pub threshold: f32,
    /// The farthest a walk moves per step (item 3): [`WALK_SLACK`] times the 99th
    /// percentile of the moves that are not jumps.
    pub reach: f32,
    /// Jumps found in the whole dataset (before sampling).
    pub found: usize,
    /// The rows a kept jump starts from (its landing is the next row).
    pub rows: Vec<usize>,
    /// For each kept jump, whether the rest of its trajectory escaped its landing (item 4):
    /// `None` with fewer than [`ESCAPE_EVIDENCE_STEPS`] steps left.
    pub escaped: Vec<Option<bool>>,
}

/// The L2 distance between two raw observations.
fn l2(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f32>()
        .sqrt()
}

/// Whether observations `a` and `b`, `steps` steps apart, could be joined by a walk that
/// moves at most `reach` per step: no farther apart than `reach` per step (at least one).
fn walkable(reach: f32, a: &[f32], b: &[f32], steps: f32) -> bool {
    l2(a, b) <= reach * steps.max(1.0)
}

/// How far the transition from `row` moved the observation.
fn moved(dataset: &Dataset, row: usize) -> f32 {
    l2(dataset.observation(row), dataset.observation(row + 1))
}

/// Scan every transition of `dataset` for jumps; `None` when no transition moved.
pub fn find(dataset: &Dataset, rng: &mut Rng) -> Option<Jumps> {
    let mut moves = Vec::new();
    for k in 0..dataset.n_trajectories() {
        let rows = dataset.rows(k);
        for row in rows.start..rows.end.saturating_sub(1) {
            let m = moved(dataset, row);
            if m > 0.0 && m.is_finite() {
                moves.push(f64::from(m));
            }
        }
    }
    if moves.is_empty() {
        return None;
    }
    let median_move = crate::order_stats::median(&moves) as f32;
    let threshold = JUMP_FACTOR * median_move;
    let walks: Vec<f64> = moves
        .into_iter()
        .filter(|&m| m <= f64::from(threshold))
        .collect();
    let reach = WALK_SLACK * crate::order_stats::quantile(&walks, 0.99) as f32;
    let mut rows = Vec::new();
    for k in 0..dataset.n_trajectories() {
        let range = dataset.rows(k);
        for row in range.start..range.end.saturating_sub(1) {
            if moved(dataset, row) > threshold {
                rows.push(row);
            }
        }
    }
    let found = rows.len();
    if rows.len() > MAX_JUMPS {
        let keep = rand::seq::index::sample(rng, rows.len(), MAX_JUMPS).into_vec();
        let mut kept: Vec<usize> = keep.into_iter().map(|i| rows[i]).collect();
        kept.sort_unstable();
        rows = kept;
    }
    let escape = ESCAPE_STEPS * reach;
    let escaped = rows
        .iter()
        .map(|&row| {
            let landing = row + 1;
            let ends = dataset.ends();
            let end = ends[ends.partition_point(|&e| e <= landing)];
            (end - landing > ESCAPE_EVIDENCE_STEPS).then(|| {
                let at = dataset.observation(landing);
                (landing + 1..end).any(|r| l2(dataset.observation(r), at) > escape)
            })
        })
        .collect();
    Some(Jumps {
        median_move,
        threshold,
        reach,
        found,
        rows,
        escaped,
    })
}

/// Where the graph's waypoints jump, and where to: the model of item 2.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct JumpModel {
    /// p(u) per waypoint (0 where no jump starts).
    pub p: Vec<f32>,
    /// The landing distribution q_u per waypoint: (waypoint, probability).
    pub landing: Vec<Vec<(u32, f32)>>,
    /// The farthest a walk moves per step (raw, L2; [`Jumps::reach`]).
    pub reach: f32,
    /// The jump pads' raw observations (item 3; none unless [`JumpModel::with_pads`]).
    pub pads: Matrix<f32>,
    /// The waypoints jumps land in and never leave (item 4; none unless
    /// [`JumpModel::with_traps`]).
    pub traps: Vec<bool>,
}

/// Item 3's jump pads: a greedy cover of the raw observations the kept jumps of `jumps`
/// start from, each pad farther than `jumps.reach` from the others, at most [`MAX_PADS`].
pub fn pads(dataset: &Dataset, jumps: &Jumps) -> Matrix<f32> {
    let mut kept: Vec<&[f32]> = Vec::new();
    for &row in &jumps.rows {
        let start = dataset.observation(row);
        if kept.len() < MAX_PADS && kept.iter().all(|p| l2(p, start) > jumps.reach) {
            kept.push(start);
        }
    }
    let mut pads = Matrix::zeros(kept.len(), dataset.obs_dim());
    for (i, p) in kept.iter().enumerate() {
        pads.row_mut(i).copy_from_slice(p);
    }
    pads
}

/// The L2 distance from `p` to the segment from `a` to `b`.
fn to_segment(p: &[f32], a: &[f32], b: &[f32]) -> f32 {
    let (mut along, mut length) = (0.0f32, 0.0f32);
    for ((&pi, &ai), &bi) in p.iter().zip(a).zip(b) {
        along += (pi - ai) * (bi - ai);
        length += (bi - ai) * (bi - ai);
    }
    let t = if length > 0.0 {
        (along / length).clamp(0.0, 1.0)
    } else {
        0.0
    };
    p.iter()
        .zip(a)
        .zip(b)
        .map(|((&pi, &ai), &bi)| {
            let q = ai + t * (bi - ai) - pi;
            q * q
        })
        .sum::<f32>()
        .sqrt()
}

impl JumpModel {
    /// The model from the jumps' start and landing waypoints (`from`, `to`, one pair per
    /// kept jump), the number of jumps in the whole data (`found`, of which these are a
    /// sample), and each waypoint's estimated transitions in the whole data
    /// (`transitions`).
    pub fn new(from_to: &[(u32, u32)], found: usize, transitions: &[f64], reach: f32) -> JumpModel {
        let n = transitions.len();
        let scale = if from_to.is_empty() {
            0.0
        } else {
            found as f64 / from_to.len() as f64
        };
        let mut counts = vec![std::collections::BTreeMap::<u32, f64>::new(); n];
        for &(u, v) in from_to {
            *counts[u as usize].entry(v).or_default() += 1.0;
        }
        let mut p = vec![0.0f32; n];
        let mut landing = vec![Vec::new(); n];
        for u in 0..n {
            let jumps: f64 = counts[u].values().sum();
            if jumps == 0.0 {
                continue;
            }
            p[u] = if transitions[u] > 0.0 {
                ((jumps * scale) / transitions[u]).min(1.0) as f32
            } else {
                1.0
            };
            landing[u] = counts[u]
                .iter()
                .map(|(&v, &c)| (v, (c / jumps) as f32))
                .collect();
        }
        JumpModel {
            p,
            landing,
            reach,
            pads: Matrix::default(),
            traps: vec![false; n],
        }
    }

    /// The model with the traps among the landing waypoints `to` (one per kept jump, as
    /// [`JumpModel::new`] took them) by the escapes of `jumps` (item 4): a waypoint where at
    /// least [`TRAP_LANDINGS`] landings had [`ESCAPE_EVIDENCE_STEPS`] steps left, and none
    /// of them escaped.
    pub fn with_traps(mut self, to: &[u32], jumps: &Jumps) -> JumpModel {
        let n = self.traps.len();
        let (mut evidence, mut escapes) = (vec![0usize; n], vec![0usize; n]);
        for (&l, escaped) in to.iter().zip(&jumps.escaped) {
            if let Some(e) = *escaped {
                evidence[l as usize] += 1;
                escapes[l as usize] += usize::from(e);
            }
        }
        self.traps = (0..n)
            .map(|l| evidence[l] >= TRAP_LANDINGS && escapes[l] == 0)
            .collect();
        self
    }

    /// Landing waypoints that are traps.
    pub fn n_traps(&self) -> usize {
        self.traps.iter().filter(|&&t| t).count()
    }

    /// The model with jump `pads` ([`pads`]): walks through them are not walkable.
    pub fn with_pads(mut self, pads: Matrix<f32>) -> JumpModel {
        self.pads = pads;
        self
    }

    /// Whether the straight walk from `a` to `b` passes within a walk's reach of a jump
    /// pad that neither end is within that reach of (item 3).
    fn crosses_pad(&self, a: &[f32], b: &[f32]) -> bool {
        (0..self.pads.rows()).any(|i| {
            let p = self.pads.row(i);
            l2(p, a) > self.reach && l2(p, b) > self.reach && to_segment(p, a, b) < self.reach
        })
    }

    /// Waypoints where jumps start.
    pub fn n_jump_waypoints(&self) -> usize {
        self.p.iter().filter(|&&p| p > 0.0).count()
    }

    /// Whether observations `a` and `b`, d̂ `steps` steps apart, could be joined by a
    /// walk: no farther apart than a walk's reach per step (at least one step).
    pub fn walkable(&self, a: &[f32], b: &[f32], steps: f32) -> bool {
        walkable(self.reach, a, b, steps) && !self.crosses_pad(a, b)
    }

    /// Item 4: the expected cost-to-go over `graph` into `ctg`, starting from the
    /// optimistic values already there (Dijkstra's, over the same graph), with the goal
    /// attached to the waypoints `attached` at d̂ `to_goal`. Returns the sweeps it took.
    pub fn expected_cost_to_go(
        &self,
        graph: &Graph,
        out_edges: &[Vec<(u32, f32)>],
        attached: &[bool],
        to_goal: &[f32],
        banned: &[bool],
        ctg: &mut CostToGo,
    ) -> usize {
        let n = graph.n_nodes();
        debug_assert_eq!(out_edges.len(), n);
        // Dijkstra leaves ∞ where only a jump leads, and ∞ never comes down in the
        // Bellman update: start those at a finite `far` instead, above every expected cost
        // a route could have, and read a value still at or above it as no route. `far` is
        // also what being stuck costs (a dead end a jump may land in), so a jump that
        // reaches the goal only with some probability is still a route when no surer one
        // is: OGBench scores the chance of arriving, which a stuck episode has not.
        let longest = ctg
            .cost
            .iter()
            .copied()
            .filter(|c| c.is_finite())
            .fold(0.0f32, f32::max);
        let widest = out_edges
            .iter()
            .flatten()
            .map(|e| e.1)
            .fold(0.0f32, f32::max);
        let far = 10.0 * (longest + n as f32 * widest.max(1.0));
        for c in ctg.cost.iter_mut() {
            if !c.is_finite() {
                *c = far;
            }
        }
        let mut sweeps = MAX_SWEEPS;
        for sweep in 1..=MAX_SWEEPS {
            let mut change = 0.0f32;
            for u in 0..n {
                if super::graph::is_banned(banned, u) {
                    (ctg.cost[u], ctg.next[u], ctg.hop[u]) = (far, Hop::None, f32::INFINITY);
                    continue;
                }
                let (mut best, mut next, mut hop) = (f32::INFINITY, Hop::None, f32::INFINITY);
                if attached[u] && to_goal[u].is_finite() {
                    (best, next, hop) = (to_goal[u], Hop::Goal, to_goal[u]);
                }
                for &(v, w) in &out_edges[u] {
                    let through = w + ctg.cost[v as usize];
                    if through < best {
                        (best, next, hop) = (through, Hop::Waypoint(v as usize), w);
                    }
                }
                let p = self.p[u];
                let value = if p > 0.0 {
                    // A landing in a trap is stuck, whatever d̂ edges lead out of it.
                    let landed: f32 = self.landing[u]
                        .iter()
                        .map(|&(l, q)| {
                            q * if self.traps[l as usize] {
                                far
                            } else {
                                ctg.cost[l as usize]
                            }
                        })
                        .sum();
                    if p >= 1.0 {
                        1.0 + landed
                    } else {
                        (1.0 - p) * best + p * (1.0 + landed)
                    }
                } else {
                    best
                };
                // Being stuck costs `far`: a jump that may land where no route leads is
                // worth taking when nothing surer reaches the goal.
                let value = value.min(far);
                let old = ctg.cost[u];
                let moved = if old.is_finite() && value.is_finite() {
                    (value - old).abs() / old.abs().max(1.0)
                } else if old == value {
                    0.0
                } else {
                    f32::INFINITY
                };
                change = change.max(moved);
                ctg.cost[u] = value;
                ctg.next[u] = next;
                ctg.hop[u] = hop;
            }
            if change <= VALUE_TOLERANCE {
                sweeps = sweep;
                break;
            }
        }
        for u in 0..n {
            if ctg.cost[u] >= far {
                (ctg.cost[u], ctg.next[u], ctg.hop[u]) = (f32::INFINITY, Hop::None, f32::INFINITY);
            }
        }
        sweeps
    }
}

/// The waypoint each of `codes`' rows attaches to (item 2): the nearest under the
/// symmetric `d`, in steps of `unit`, among the waypoints (raw observations
/// `waypoint_obs`) a walk moving at most `reach` per step could reach from the row's raw
/// observation `raw[i]` (item 3); the nearest in raw space when none could.
pub fn nearest_walkable(
    codes: &Matrix<f32>,
    raw: &[&[f32]],
    waypoint_codes: &Matrix<f32>,
    waypoint_obs: &Matrix<f32>,
    reach: f32,
    unit: f32,
    d: impl Fn(&[f32], &[f32]) -> f32,
) -> Vec<u32> {
    debug_assert_eq!(codes.rows(), raw.len());
    let n = waypoint_codes.rows();
    (0..codes.rows())
        .map(|i| {
            (0..n)
                .filter_map(|w| {
                    let dhat = d(codes.row(i), waypoint_codes.row(w));
                    walkable(reach, waypoint_obs.row(w), raw[i], dhat / unit).then_some((w, dhat))
                })
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map_or_else(
                    || super::graph::nearest_waypoint(n, |w| l2(waypoint_obs.row(w), raw[i])),
                    |(w, _)| w as u32,
                )
        })
        .collect()
}

/// Encode the rows `rows` of `dataset` (jump starts) and the rows after them (landings).
pub fn encode_jumps(
    embedding: &mut crate::embedding::Embedding,
    dataset: &Dataset,
    rows: &[usize],
) -> Result<(Matrix<f32>, Matrix<f32>)> {
    let next: Vec<usize> = rows.iter().map(|&r| r + 1).collect();
    Ok((
        super::encode_rows(embedding, dataset, rows)?,
        super::encode_rows(embedding, dataset, &next)?,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::graph::Trust;

    /// A corridor 0–1–…–6 (the goal at 6), a teleporter 7 beside 0 that lands on the goal
    /// or in a pocket 8 with equal chance, and the pocket's way back to 0 costing `back`.
    fn teleport_corridor(back: f32) -> (Graph, Vec<Vec<(u32, f32)>>, JumpModel) {
        let edge = |u: usize, v: usize| -> Option<f32> {
            match (u.min(v), u.max(v)) {
                (a, b) if b <= 6 && b == a + 1 => Some(1.0),
                (0, 7) => Some(1.0),
                _ if u == 8 && v == 0 => Some(back),
                _ => None,
            }
        };
        let graph = Graph::build(
            9,
            Trust::Radius(f32::MAX),
            |u, v| edge(u, v).unwrap_or(f32::INFINITY),
            |_, _| false,
        );
        let out = graph.out_edges();
        let mut transitions = vec![10.0; 9];
        transitions[7] = 4.0;
        let model = JumpModel::new(&[(7, 6), (7, 8), (7, 6), (7, 8)], 4, &transitions, 1.0);
        (graph, out, model)
    }

    fn solve(back: f32) -> CostToGo {
        solve_with(teleport_corridor(back))
    }

    fn solve_with((graph, out, model): (Graph, Vec<Vec<(u32, f32)>>, JumpModel)) -> CostToGo {
        let mut to_goal = vec![f32::INFINITY; 9];
        to_goal[6] = 0.0;
        let mut attached = vec![false; 9];
        attached[6] = true;
        let mut ctg = CostToGo::default();
        let mut scratch = Vec::new();
        graph.cost_to_go(Trust::Radius(0.5), &to_goal, &mut scratch, &mut ctg);
        let sweeps = model.expected_cost_to_go(&graph, &out, &attached, &to_goal, &[], &mut ctg);
        assert!(sweeps < MAX_SWEEPS);
        ctg
    }

    #[test]
    fn a_jump_attaches_to_the_nearest_waypoint_it_could_walk_to_not_the_exit_dhat_confuses_it_with()
    {
        // Waypoints at raw 0, 1 and 10 (a teleporter's exit). d̂ (here the code's absolute
        // difference) puts the entrance at raw 0.1 nearer the exit (0.5) than the waypoint
        // beside it (1.0), as a symmetric MAD does across a teleporter.
        let waypoint_obs = Matrix::from_vec(3, 1, vec![0.0, 1.0, 10.0]);
        let waypoint_codes = Matrix::from_vec(3, 1, vec![0.0, 3.0, 1.5]);
        let d = |a: &[f32], b: &[f32]| (a[0] - b[0]).abs();
        let codes = Matrix::from_vec(3, 1, vec![1.0, 2.9, 1.4]);
        let raw: [&[f32]; 3] = [&[0.1], &[0.9], &[50.0]];
        let attached = nearest_walkable(&codes, &raw, &waypoint_codes, &waypoint_obs, 2.0, 1.0, d);
        // The entrance goes to raw 0 (the exit is 9.9 away, more than 2 per step); the
        // state at 0.9 to its d̂-nearest walkable waypoint, raw 1; a state no waypoint
        // could be walked to from (raw 50) to the nearest in raw space, the exit.
        assert_eq!(attached, vec![0, 1, 2]);
        // Without the test (an infinite reach) d̂ alone decides: the entrance goes to
        // the exit.
        let by_dhat = nearest_walkable(
            &codes,
            &raw,
            &waypoint_codes,
            &waypoint_obs,
            f32::INFINITY,
            1.0,
            d,
        );
        assert_eq!(by_dhat, vec![2, 1, 2]);
    }

    #[test]
    fn the_model_reads_jump_probabilities_and_landings_from_the_counts() {
        let (_, _, model) = teleport_corridor(20.0);
        assert_eq!(model.p[7], 1.0);
        assert_eq!(model.p[0], 0.0);
        assert_eq!(model.landing[7], vec![(6, 0.5), (8, 0.5)]);
        assert_eq!(model.n_jump_waypoints(), 1);
        // A sample of the jumps scales up to the jumps found: 2 kept of 10 found, from a
        // waypoint with 40 transitions.
        let m = JumpModel::new(&[(0, 1), (0, 1)], 10, &[40.0, 10.0], 1.0);
        assert!((m.p[0] - 0.25).abs() < 1e-6 && m.p[1] == 0.0);
        // Walkable: within the reach per step, at least one step.
        assert!(m.walkable(&[0.0], &[0.9], 0.2) && !m.walkable(&[0.0], &[1.1], 0.2));
        assert!(m.walkable(&[0.0], &[2.9], 3.0) && !m.walkable(&[0.0], &[3.1], 3.0));
    }

    /// A walk through a jump pad is teleported before it arrives: not walkable; a walk
    /// into the pad, or past it farther than a step, is.
    #[test]
    fn a_walk_through_a_jump_pad_is_not_walkable_and_one_into_it_is() {
        let pads = Matrix::from_vec(1, 2, vec![0.0f32, 0.0]);
        let m = JumpModel::new(&[], 0, &[1.0, 1.0], 0.5).with_pads(pads);
        let far = 100.0;
        assert!(
            !m.walkable(&[-2.0, 0.1], &[2.0, 0.1], far),
            "through the pad"
        );
        assert!(
            m.walkable(&[-2.0, 0.6], &[2.0, 0.6], far),
            "past it, beyond a step"
        );
        assert!(
            m.walkable(&[-2.0, 0.0], &[-0.4, 0.0], far),
            "into it: the pad is at b"
        );
        assert!(
            m.walkable(&[0.3, 0.0], &[3.0, 0.0], far),
            "out of it: the pad is at a"
        );
        // The segment's nearest point is its end: a pad beyond b is not crossed.
        assert!(m.walkable(&[-3.0, 0.0], &[-1.0, 0.0], far));
        assert_eq!(to_segment(&[0.0, 1.0], &[-1.0, 0.0], &[1.0, 0.0]), 1.0);
        assert_eq!(to_segment(&[3.0, 0.0], &[-1.0, 0.0], &[1.0, 0.0]), 2.0);
    }

    #[test]
    fn a_teleporter_into_a_costly_pocket_is_walked_around() {
        // Through the teleporter: 1 + V(7), V(7) = 1 + (V(6) + V(8)) / 2 with
        // V(8) = 20 + V(0): 12 + V(0)/2 from 0, against 6 along the corridor.
        let ctg = solve(20.0);
        assert!((ctg.cost[0] - 6.0).abs() < 1e-3, "{}", ctg.cost[0]);
        assert_eq!(ctg.next[0], Hop::Waypoint(1));
        assert!((ctg.cost[7] - (1.0 + (20.0 + 6.0) / 2.0)).abs() < 1e-3);
    }

    #[test]
    fn a_region_only_a_jump_reaches_gets_its_expected_cost_and_a_dead_end_none() {
        // Without the corridor's last edge 5 → 6 the goal is reached only by the
        // teleporter: 50% straight to it, else the pocket and back (cost 1) to try again,
        // so V(0) = 2 + (1 + V(0)) / 2 = 5 although Dijkstra finds no route from 0.
        let (full, _, model) = teleport_corridor(1.0);
        let graph = Graph::build(
            9,
            Trust::Radius(f32::MAX),
            |u, v| {
                if (u, v) == (5, 6) {
                    f32::INFINITY
                } else {
                    full.edge(u, v).unwrap_or(f32::INFINITY)
                }
            },
            |_, _| false,
        );
        let out = graph.out_edges();
        let mut to_goal = vec![f32::INFINITY; 9];
        to_goal[6] = 0.0;
        let mut attached = vec![false; 9];
        attached[6] = true;
        let mut ctg = CostToGo::default();
        graph.cost_to_go(Trust::Radius(0.5), &to_goal, &mut Vec::new(), &mut ctg);
        assert!(ctg.cost[0].is_infinite());
        model.expected_cost_to_go(&graph, &out, &attached, &to_goal, &[], &mut ctg);
        assert!((ctg.cost[0] - 5.0).abs() < 1e-3, "{}", ctg.cost[0]);
        assert_eq!(ctg.next[0], Hop::Waypoint(7));
        // With no way back from the pocket, the pocket has no route, and the teleporter,
        // which still arrives half the time, is the route from 0: costlier than any sure
        // one, finite.
        let (_, mut out, model) = teleport_corridor(1.0);
        out[8].clear();
        out[5].retain(|e| e.0 != 6);
        let mut ctg = CostToGo::default();
        graph.cost_to_go(Trust::Radius(0.5), &to_goal, &mut Vec::new(), &mut ctg);
        model.expected_cost_to_go(&graph, &out, &attached, &to_goal, &[], &mut ctg);
        assert!(ctg.cost[8].is_infinite() && ctg.next[8] == Hop::None);
        assert!(ctg.cost[0].is_finite() && ctg.cost[0] > 6.0 && ctg.next[0] == Hop::Waypoint(7));
        // And where a sure route exists, the gamble is not taken.
        let (full_graph, mut out, model) = teleport_corridor(1.0);
        out[8].clear();
        let mut ctg = CostToGo::default();
        full_graph.cost_to_go(Trust::Radius(0.5), &to_goal, &mut Vec::new(), &mut ctg);
        model.expected_cost_to_go(&full_graph, &out, &attached, &to_goal, &[], &mut ctg);
        assert!((ctg.cost[0] - 6.0).abs() < 1e-3 && ctg.next[0] == Hop::Waypoint(1));
    }

    #[test]
    fn a_teleporter_worth_its_risk_is_taken_at_its_expected_cost() {
        // With the pocket one step from 0: V(0) = 2.5 + V(0)/2, so 5 through the
        // teleporter, below the corridor's 6.
        let ctg = solve(1.0);
        assert!((ctg.cost[0] - 5.0).abs() < 1e-3, "{}", ctg.cost[0]);
        assert_eq!(ctg.next[0], Hop::Waypoint(7));
        assert!((ctg.cost[8] - 6.0).abs() < 1e-3);
    }

    /// The same cheap way back from the pocket, but the pocket a trap: landing there is
    /// stuck, and the corridor is walked.
    #[test]
    fn a_teleporter_into_a_trap_is_walked_around_whatever_edges_leave_the_trap() {
        let (graph, out, mut model) = teleport_corridor(1.0);
        model.traps[8] = true;
        assert_eq!(model.n_traps(), 1);
        let ctg = solve_with((graph, out, model));
        assert!((ctg.cost[0] - 6.0).abs() < 1e-3, "{}", ctg.cost[0]);
        assert_eq!(ctg.next[0], Hop::Waypoint(1));
    }

    /// A trajectory that lands and stays near its landing is a trap's evidence; one that
    /// walks away escapes; one that ends soon after is no evidence. Traps need
    /// TRAP_LANDINGS landings of evidence, none escaping.
    #[test]
    fn escapes_are_read_from_the_rest_of_each_landing_s_trajectory() {
        // Steps of 0.1; a jump of 50 after 10 steps; then: wander within 0.5 of the
        // landing (a pocket), walk away at 0.1 a step, or end after 20 steps.
        let after = |kind: usize| -> Vec<f32> {
            match kind {
                0 => (0..300)
                    .map(|i| 50.0 + 0.5 * ((i as f32) * 0.3).sin())
                    .collect(),
                1 => (0..300).map(|i| 50.0 + 0.1 * i as f32).collect(),
                _ => (0..20).map(|_| 50.0).collect(),
            }
        };
        let trajectories: Vec<Vec<f32>> = [0, 0, 0, 1, 2]
            .into_iter()
            .map(|kind| {
                let mut obs: Vec<f32> = (0..=10).map(|i| 0.1 * i as f32).collect();
                obs.extend(after(kind));
                obs
            })
            .collect();
        let d = crate::data::pairs::tests::dataset_of(&trajectories);
        let jumps = find(&d, &mut crate::seed::stream(0, crate::seed::Stream::Graph)).unwrap();
        assert_eq!(jumps.rows.len(), 5);
        assert_eq!(
            jumps.escaped,
            vec![Some(false), Some(false), Some(false), Some(true), None]
        );
        let model = |to: &[u32]| {
            let pairs: Vec<(u32, u32)> = to.iter().map(|&l| (0, l)).collect();
            JumpModel::new(&pairs, 5, &[10.0, 1.0, 1.0], jumps.reach).with_traps(to, &jumps)
        };
        // All five land at 1: one escaped, so 1 is no trap.
        assert_eq!(model(&[1, 1, 1, 1, 1]).n_traps(), 0);
        // The three that stayed land at 1, the others at 2: 1 is a trap, 2 is not.
        assert_eq!(model(&[1, 1, 1, 2, 2]).traps, vec![false, true, false]);
        // Two that stayed are too few.
        assert_eq!(model(&[1, 1, 2, 2, 2]).n_traps(), 0);
    }
}
