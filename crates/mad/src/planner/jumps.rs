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
//!    step, which let those edges through (measured on teleport-navigate). Those edges
//!    are dropped, and so are the goal's and the current state's attachments that fail the
//!    same test: the jump model stands in for them.
//! 4. **Expected cost-to-go.** Value iteration on V(u) = (1 − p(u))·min(d̂(u, g) if the goal
//!    attached to u, min over edges u → v of d̂(u, v) + V(v)) + p(u)·(1 + Σ_l q_u(l) V(l)),
//!    from the Dijkstra values over the walkable edges (a waypoint only a jump reaches
//!    starts at a finite value above any route's), until no value moves by more than
//!    [`VALUE_TOLERANCE`] (relative) or after [`MAX_SWEEPS`] sweeps; a value still that
//!    high is no route. Being stuck costs that value too, so a jump that may land where no
//!    route leads is avoided where a surer route exists, and taken where none does.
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
    Some(Jumps {
        median_move,
        threshold,
        reach,
        found,
        rows,
    })
}

/// Where the graph's waypoints jump, and where to: the model of item 2.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct JumpModel {
    /// p(u) per waypoint (0 where no jump starts).
    pub p: Vec<f32>,
    /// The landing distribution q_u per waypoint: (waypoint, probability).
    pub landing: Vec<Vec<(u32, f32)>>,
    /// Each waypoint's raw observation (the edge and attachment test of item 3).
    pub observations: Matrix<f32>,
    /// The farthest a walk moves per step (raw, L2; [`Jumps::reach`]).
    pub reach: f32,
}

impl JumpModel {
    /// The model from the jumps' start and landing waypoints (`from`, `to`, one pair per
    /// kept jump), the number of jumps in the whole data (`found`, of which these are a
    /// sample), and each waypoint's estimated transitions in the whole data
    /// (`transitions`).
    pub fn new(
        from_to: &[(u32, u32)],
        found: usize,
        transitions: &[f64],
        observations: Matrix<f32>,
        reach: f32,
    ) -> JumpModel {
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
            observations,
            reach,
        }
    }

    /// Waypoints where jumps start.
    pub fn n_jump_waypoints(&self) -> usize {
        self.p.iter().filter(|&&p| p > 0.0).count()
    }

    /// Whether observations `a` and `b`, d̂ `steps` steps apart, could be joined by a
    /// walk: no farther apart than a walk's reach per step (at least one step).
    pub fn walkable(&self, a: &[f32], b: &[f32], steps: f32) -> bool {
        walkable(self.reach, a, b, steps)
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
                    let landed: f32 = self.landing[u]
                        .iter()
                        .map(|&(l, q)| q * ctg.cost[l as usize])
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
        let model = JumpModel::new(
            &[(7, 6), (7, 8), (7, 6), (7, 8)],
            4,
            &transitions,
            Matrix::zeros(9, 1),
            1.0,
        );
        (graph, out, model)
    }

    fn solve(back: f32) -> CostToGo {
        let (graph, out, model) = teleport_corridor(back);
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
        let m = JumpModel::new(
            &[(0, 1), (0, 1)],
            10,
            &[40.0, 10.0],
            Matrix::zeros(2, 1),
            1.0,
        );
        assert!((m.p[0] - 0.25).abs() < 1e-6 && m.p[1] == 0.0);
        // Walkable: within the reach per step, at least one step.
        assert!(m.walkable(&[0.0], &[0.9], 0.2) && !m.walkable(&[0.0], &[1.1], 0.2));
        assert!(m.walkable(&[0.0], &[2.9], 3.0) && !m.walkable(&[0.0], &[3.1], 3.0));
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
}
