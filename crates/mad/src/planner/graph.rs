//! The graph planner: long-horizon planning over a graph of learned distances between
//! dataset states, with Algorithm 1 for the local moves between them.
//!
//! Algorithm 1 sees H actions ahead, so wherever d̂ has a local minimum on the way (a wall
//! between start and goal that d̂ cuts through) it stops there. The idea, from *Search on
//! the Replay Buffer* (SoRB: Eysenbach, Salakhutdinov & Levine 2019) and the graph planners
//! of the issue (BGP, ALPS), is to trust d̂ only where it is short, and chain short hops
//! into a long route through states the data visited:
//!
//! 1. **Waypoints** are dataset states that cover the data: farthest-point sampling in φ's
//!    space over a uniform random subsample of `candidates` dataset states, under the
//!    symmetric max(d̂(a, b), d̂(b, a)) (so a quasimetric head covers both directions), up
//!    to `n_waypoints` of them, fewer when the candidates are covered before (a grid with
//!    94 states has at most 94 waypoints). Only the subsample is encoded, in batches of
//!    [`GRAPH_ENCODE_BATCH`](crate::limits::GRAPH_ENCODE_BATCH) rows; the waypoints are
//!    encoded again one at a time, as a decision encodes its state, so that a state on a
//!    waypoint is at d̂ 0 from it to the last bit.
//! 2. **Edges** join waypoint u to v when d̂(u, v) is within the trust rule ([`EdgeRule`]),
//!    weighted by d̂(u, v) in that order: a quasimetric head's graph is directed.
//!    `steps` (the default) trusts d̂ ≤ `max` steps, a step being the median d̂ between
//!    consecutive distinct states of the data, measured at the build: a radius in env
//!    steps whatever d̂'s scale, which differs by env and objective (1.6 per step on the
//!    grids with the paper's objective, about 1 with QRL's). `radius` trusts d̂ ≤ `max` in
//!    d̂'s own units; `nearest` trusts u → v when v is among u's k nearest successors (by
//!    d̂(u, ·)) or u among v's k nearest predecessors (by d̂(·, v)). With `transitions`, a
//!    sampled dataset transition from a state nearest u to one nearest v also joins u → v
//!    whatever d̂(u, v): the data witnessed the move (a doorway crossed, a key picked up,
//!    which d̂ may put farther than the radius), in its direction.
//! 3. **Cost-to-go**: the goal is fixed for an episode, so once per goal (cached: the same
//!    goal again reuses it), Dijkstra from the goal over the reversed edges gives every
//!    waypoint's D(w), the cheapest route w → … → g, and its next hop. One single-source
//!    run per goal costs O(E log V); all-pairs shortest paths (Floyd–Warshall, as SoRB)
//!    would cost O(V³) time and O(V²) memory up front (4 · 10⁹ steps and 16 MB at 2048
//!    waypoints), for the one column of the table an episode ever reads.
//! 4. **Attaching.** The goal attaches to the waypoints w whose d̂(w, g) is within trust
//!    (under `nearest`: its k nearest predecessors), or, when none is, to its nearest by
//!    d̂(w, g); D(w) starts at d̂(w, g) there. The current state s attaches likewise, to the
//!    waypoints w with d̂(s, w) within trust (under `nearest`: its k nearest successors).
//!    Each step the subgoal is chosen afresh (replanning every step, as the paper does):
//!    * the goal itself, when d̂(s, g) is within trust;
//!    * the goal itself, when the best route, min over s's attached waypoints of
//!      d̂(s, w) + D(w), is at most (1 + `detour`)·d̂(s, g): the graph sees no obstacle
//!      that the straight estimate cuts through, and Algorithm 1 heads for the goal
//!      (on the open grid, 95% of decisions);
//!    * the goal, planned for straight by Algorithm 1 and counted
//!      ([`GraphDecisions::no_path`]), when no attached waypoint has a route (D infinite);
//!    * else the waypoint w* of that best route, **advanced** along its route to the next
//!      hop n while n is within trust of s, or no farther from s than from the waypoint w
//!      it follows (d̂(s, n) ≤ d̂(w, n): s has reached or passed w), so the subgoal moves
//!      ahead as the agent does and never stalls on a waypoint it has reached (under
//!      `nearest`, the hop a waypoint's route takes need not be among the k nearest of a
//!      state sitting on it). When the next hop is the goal, the same test hands over to
//!      it: the subgoal is the goal once d̂(s, g) ≤ d̂(w, g) for the route's last waypoint w.
//! 5. **Local moves**: Algorithm 1 through ρ toward φ(subgoal), with the planner's own N, H
//!    and selection.
//!
//! **Where we depart from SoRB.** SoRB heads straight for the goal whenever d(s, g) is no
//! longer than the graph's route. Every distance head here (L1, L2, Lp, IQE, MRN) keeps the
//! triangle inequality, so d̂(s, g) ≤ d̂(s, w) + D(w) always holds: that test would never
//! take the graph's route, and the planner would be Algorithm 1 (the decisions where it
//! would have gone straight are counted, [`GraphDecisions::straight_no_longer`], to show
//! it). We go straight when the route is *no more than a detour* longer than the straight
//! estimate instead. SoRB's distances are Q-values of a goal-conditioned policy and its
//! edges a fixed maximum distance; ours are φ's d̂ and, by default, a radius in the data's
//! steps. SoRB's waypoints are a uniform sample of the replay buffer; ours are
//! farthest-point samples in φ's space, dense enough by default to hold every state of the
//! grids, because a graph with holes in its coverage routes around them as if they were
//! walls. Where the waypoints are too sparse for the radius (MountainCar-v0, whose d̂ per
//! step varies along a swing), the graph falls apart into pieces and most decisions are
//! Algorithm 1's alone, counted as without a path. A rule that joins no two waypoints at
//! all (cube-single's 28-dimensional states spread 2048 waypoints 4.2 d̂ apart, where 1.75
//! steps is 0.98) is refused when the graph is built, naming the `nearest` rule: every
//! decision would otherwise be the local planner's alone, reported under the graph's name.
//! `docs/deviations.md`, "The graph planner", has the measurements behind the defaults.

use super::jumps::{self, JumpModel};
use super::nearest_goal;
use super::speed::SpeedLimit;
use crate::data::Dataset;
use crate::embedding::Embedding;
use crate::error::{MadError, Result};
use crate::limits::{check_size, GRAPH_ENCODE_BATCH, MAX_GRAPH_CANDIDATES, MAX_WAYPOINTS};
use crate::nn::Matrix;
use mad_envs::Rng;
use rand::Rng as _;
use serde::{Deserialize, Serialize};
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Which waypoint pairs the graph trusts d̂ between, and what counts as within trust of
/// the current state and the goal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum EdgeRule {
    /// d̂(u, v) ≤ `max`, in d̂'s own units (which differ by env and objective).
    Radius {
        /// The longest trusted d̂ (> 0).
        max: f64,
    },
    /// d̂(u, v) ≤ `max` steps, a step being the median d̂ between consecutive, distinct
    /// states of the dataset's trajectories (measured when the graph is built): a radius
    /// in env steps whatever d̂'s scale. Scale-free.
    Steps {
        /// The longest trusted d̂, in steps (> 0).
        max: f64,
    },
    /// u → v when v is among u's `k` nearest successors or u among v's `k` nearest
    /// predecessors; s trusts its `k` nearest waypoints (and the goal when it is nearer
    /// than the k-th), the goal its `k` nearest predecessors. Scale-free.
    Nearest {
        /// Neighbours per waypoint (≥ 1, fewer than `n_waypoints`).
        k: usize,
    },
}

/// The graph planner's settings (see the module docs); [`GraphConfig::default`] holds the
/// defaults chosen by measurement (`docs/deviations.md`, "The graph planner").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraphConfig {
    /// The most waypoints (farthest-point samples; fewer when the candidates are covered
    /// first), 1 to [`MAX_WAYPOINTS`].
    pub n_waypoints: usize,
    /// Dataset states farthest-point sampling chooses among (a uniform sample without
    /// replacement, all of them when the dataset has fewer), `n_waypoints` to
    /// [`MAX_GRAPH_CANDIDATES`].
    pub candidates: usize,
    /// Which waypoint pairs are joined, and what is within trust of s and g.
    pub edges: EdgeRule,
    /// Also join waypoint u to v wherever a sampled dataset transition leads from a state
    /// nearest u to a state nearest v, whatever d̂(u, v): the data witnessed the move (a
    /// doorway, a key picked up), in its direction.
    pub transitions: bool,
    /// Head straight for the goal when the best route is no longer than (1 + `detour`)
    /// times d̂(s, g) (≥ 0): the graph then sees no obstacle that d̂ cuts through. At 0,
    /// only a route exactly as long as the straight estimate (the triangle inequality
    /// allows none shorter).
    pub detour: f64,
    /// Plan for expected, not optimistic, costs where the data's transitions jump (a
    /// teleporter): the jumps' outcomes estimated from the data, the edges and
    /// attachments a jump would explain dropped, and the cost-to-go by value iteration
    /// ([`super::jumps`]). Off by default.
    #[serde(default)]
    pub jumps: bool,
    /// Drop a waypoint for the rest of the episode, and route around it, after this many
    /// decisions in a row aim at it without s getting any nearer (by d̂): an edge d̂ puts
    /// short that the agent cannot walk (a wall, a corner), as Sparse Graphical Memory's
    /// cleanup drops edges that fail in execution (Emmons et al. 2020). Off (None) by
    /// default.
    #[serde(default)]
    pub patience: Option<usize>,
    /// Trust an edge, or an attachment of s or g, only where the data's per-step motion
    /// in every observation dimension, times this slack (≥ 1), covers it in the steps d̂
    /// puts between them ([`super::speed`]): the pairs φ maps too near are no shortcut.
    /// Off (None) by default.
    #[serde(default)]
    pub speed_limit: Option<f64>,
}

impl Default for GraphConfig {
    /// Up to 2048 waypoints of 16 384 candidates, edges within 1.75 steps, straight to the
    /// goal within a detour of 20%: the measured choice over GridWorld-v0, four rooms,
    /// the maze, KeyDoor-v0 and MountainCar-v0 (`docs/deviations.md`, "The graph
    /// planner"). 2048 waypoints hold every state of the 40 × 40 grid, which 16 384 of its
    /// demo dataset's 20 100 rows cover; 1.75 steps join a grid cell to its neighbours and
    /// not to the cells two steps away, across a wall or a corner.
    fn default() -> Self {
        GraphConfig {
            n_waypoints: 2048,
            candidates: 16_384,
            edges: EdgeRule::Steps { max: 1.75 },
            transitions: false,
            detour: 0.2,
            jumps: false,
            patience: None,
            speed_limit: None,
        }
    }
}

impl GraphConfig {
    /// Check the settings: 1 to [`MAX_WAYPOINTS`] waypoints, at least as many candidates
    /// and at most [`MAX_GRAPH_CANDIDATES`], a positive finite radius or 1 ≤ k <
    /// `n_waypoints`.
    pub fn validate(&self) -> Result<()> {
        check_size("planner.graph.n_waypoints", self.n_waypoints, MAX_WAYPOINTS)?;
        check_size(
            "planner.graph.candidates",
            self.candidates,
            MAX_GRAPH_CANDIDATES,
        )?;
        if self.patience == Some(0) {
            return Err(MadError::setting(
                "planner.graph.patience",
                "must be at least 1 decision (or absent: never drop a waypoint)",
            ));
        }
        if let Some(slack) = self.speed_limit {
            super::speed::SpeedLimit::validate(slack)?;
        }
        if !(self.detour.is_finite() && self.detour >= 0.0) {
            return Err(MadError::setting(
                "planner.graph.detour",
                format!("must be a finite ratio ≥ 0, got {}", self.detour),
            ));
        }
        if self.candidates < self.n_waypoints {
            return Err(MadError::setting(
                "planner.graph.candidates",
                format!(
                    "{} candidates cannot hold {} waypoints; give at least planner.graph.n_waypoints",
                    self.candidates, self.n_waypoints
                ),
            ));
        }
        match self.edges {
            EdgeRule::Radius { max } | EdgeRule::Steps { max } => {
                if !(max.is_finite() && max > 0.0) {
                    return Err(MadError::setting(
                        "planner.graph.edges.max",
                        format!("must be a finite d̂ above 0, got {max}"),
                    ));
                }
            }
            EdgeRule::Nearest { k } => {
                if k == 0 || k >= self.n_waypoints {
                    return Err(MadError::setting(
                        "planner.graph.edges.k",
                        format!(
                            "must be 1 to n_waypoints − 1 = {}, got {k}",
                            self.n_waypoints.saturating_sub(1)
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// A trust rule in d̂'s units, what the graph's functions take: an [`EdgeRule`] with its
/// steps turned into d̂ ([`EdgeRule::resolve`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Trust {
    /// d̂ ≤ this.
    Radius(f32),
    /// The k nearest (see [`EdgeRule::Nearest`]).
    Nearest(usize),
}

impl EdgeRule {
    /// The rule in d̂'s units, a step being d̂ `step`.
    pub fn resolve(self, step: f32) -> Trust {
        match self {
            EdgeRule::Radius { max } => Trust::Radius(max as f32),
            EdgeRule::Steps { max } => Trust::Radius(max as f32 * step),
            EdgeRule::Nearest { k } => Trust::Nearest(k),
        }
    }
}

/// The d̂ up to which something is within trust, given its distances to (or from) every
/// waypoint in `dists`: the radius, or the k-th smallest of them (`scratch` is reused).
/// `others` excludes one index (a waypoint's own zero distance to itself).
fn threshold(rule: Trust, dists: &[f32], others: Option<usize>, scratch: &mut Vec<f32>) -> f32 {
    match rule {
        Trust::Radius(max) => max,
        Trust::Nearest(k) => {
            scratch.clear();
            scratch.extend(
                dists
                    .iter()
                    .enumerate()
                    .filter(|&(i, _)| Some(i) != others)
                    .map(|(_, &d)| d),
            );
            if scratch.is_empty() {
                return f32::NEG_INFINITY;
            }
            let k = k.min(scratch.len());
            *scratch
                .select_nth_unstable_by(k - 1, |a, b| a.total_cmp(b))
                .1
        }
    }
}

/// The waypoints attached to something whose distances to them are `dists` under the
/// trust threshold `limit`: those within it, else the nearest one alone.
fn attached(dists: &[f32], limit: f32) -> impl Iterator<Item = usize> + '_ {
    let any = dists.iter().any(|&d| d <= limit);
    let nearest = (!any).then(|| argmin(dists)).flatten();
    dists
        .iter()
        .enumerate()
        .filter(move |&(i, &d)| if any { d <= limit } else { Some(i) == nearest })
        .map(|(i, _)| i)
}

/// The waypoint of `0..n` whose d̂ `d(w)` is smallest (the first of ties; 0 when `n` is
/// 0): where a state attaches when it is given to the nearest waypoint alone.
pub(super) fn nearest_waypoint(n: usize, d: impl Fn(usize) -> f32) -> u32 {
    (0..n)
        .map(d)
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(0, |(w, _)| w as u32)
}

/// Whether waypoint `w` is dropped under `banned` (one flag per waypoint, or none).
pub(super) fn is_banned(banned: &[bool], w: usize) -> bool {
    banned.get(w).copied().unwrap_or(false)
}

/// One step in d̂ from the build's measured `step` (1 when it measured none).
fn unit(step: Option<f32>) -> f32 {
    step.filter(|s| s.is_finite() && *s > 0.0).unwrap_or(1.0)
}

/// Whether the raw observations `a` and `b`, `steps` steps apart by d̂, pass every raw
/// test the graph has on: with `jumps` a walk could join them (item 3 of
/// [`super::jumps`]), with `speed` the data's pace could cover them ([`super::speed`]).
/// The one test that edges, and the attachments of s and g, are held to.
fn raw_pair_ok(
    jumps: Option<&JumpModel>,
    speed: Option<&SpeedLimit>,
    a: &[f32],
    b: &[f32],
    steps: f32,
) -> bool {
    jumps.is_none_or(|m| m.walkable(a, b, steps)) && speed.is_none_or(|l| l.within(a, b, steps))
}

/// Take the waypoints `from` (one observation row, or a goal set's rows) cannot attach to
/// out of `slots` (d̂ to each waypoint, set to ∞): those dropped this episode, and those
/// no row of `from` passes [`raw_pair_ok`] with (`observations` the waypoints' raw
/// observations, empty when no raw test is on).
fn detach(
    jumps: Option<&JumpModel>,
    speed: Option<&SpeedLimit>,
    observations: &Matrix<f32>,
    banned: &[bool],
    unit: f32,
    from: &[f32],
    slots: &mut [f32],
) {
    let raw = jumps.is_some() || speed.is_some();
    for (w, slot) in slots.iter_mut().enumerate() {
        let attachable = !raw
            || from
                .chunks(observations.cols())
                .any(|x| raw_pair_ok(jumps, speed, observations.row(w), x, *slot / unit));
        if banned[w] || !attachable {
            *slot = f32::INFINITY;
        }
    }
}

/// The index of the smallest finite-or-not value (the first of ties); `None` when empty.
fn argmin(values: &[f32]) -> Option<usize> {
    (0..values.len()).reduce(|best, i| {
        if values[i].total_cmp(&values[best]) == Ordering::Less {
            i
        } else {
            best
        }
    })
}

/// A directed graph over waypoints with d̂ weights, stored by in-edges (compressed rows:
/// the edges into v are `from[start[v]..start[v + 1]]`), as Dijkstra from the goal over
/// reversed edges reads them.
#[derive(Debug, Clone, PartialEq)]
pub struct Graph {
    start: Vec<usize>,
    from: Vec<u32>,
    weight: Vec<f32>,
}

impl Graph {
    /// The edges of `rule` between `n` waypoints whose d̂ from u to v is `d(u, v)`
    /// (evaluated 2n² times under `nearest`, n² under `radius`, never stored as a table),
    /// and the edges u → v that `also(u, v)` names (the data's transitions), whatever
    /// their d̂.
    ///
    /// # Panics
    /// If `n` exceeds [`MAX_WAYPOINTS`] (the settings were not validated: a bug).
    pub fn build(
        n: usize,
        rule: Trust,
        d: impl Fn(usize, usize) -> f32,
        also: impl Fn(usize, usize) -> bool,
    ) -> Graph {
        assert!(n <= MAX_WAYPOINTS, "{n} waypoints: validate the settings");
        let mut scratch = Vec::with_capacity(n);
        let mut line = vec![0.0f32; n];
        // Under `nearest`, each waypoint's k-th nearest successor's d̂.
        let out_limit: Vec<f32> = match rule {
            Trust::Radius(max) => vec![max; n],
            Trust::Nearest(_) => (0..n)
                .map(|u| {
                    for (v, slot) in line.iter_mut().enumerate() {
                        *slot = d(u, v);
                    }
                    threshold(rule, &line, Some(u), &mut scratch)
                })
                .collect(),
        };
        let mut graph = Graph {
            start: Vec::with_capacity(n + 1),
            from: Vec::new(),
            weight: Vec::new(),
        };
        graph.start.push(0);
        for v in 0..n {
            for (u, slot) in line.iter_mut().enumerate() {
                *slot = d(u, v);
            }
            let in_limit = threshold(rule, &line, Some(v), &mut scratch);
            for (u, &w) in line.iter().enumerate() {
                // An infinite d̂ (an edge dropped as unwalkable) is no edge, even where a
                // waypoint has fewer than k finite neighbours and its k-th is infinite.
                if u != v && w.is_finite() && (w <= out_limit[u] || w <= in_limit || also(u, v)) {
                    graph.from.push(u as u32);
                    graph.weight.push(w);
                }
            }
            graph.start.push(graph.from.len());
        }
        graph
    }

    /// Waypoints.
    pub fn n_nodes(&self) -> usize {
        self.start.len() - 1
    }

    /// Directed edges.
    pub fn n_edges(&self) -> usize {
        self.from.len()
    }

    /// Each waypoint's out-edges, (v, weight) for every edge u → v: the forward view of
    /// the in-edge rows, which value iteration reads.
    pub fn out_edges(&self) -> Vec<Vec<(u32, f32)>> {
        let mut out = vec![Vec::new(); self.n_nodes()];
        for v in 0..self.n_nodes() {
            for e in self.start[v]..self.start[v + 1] {
                out[self.from[e] as usize].push((v as u32, self.weight[e]));
            }
        }
        out
    }

    /// Whether u → v is an edge, and its weight.
    pub fn edge(&self, u: usize, v: usize) -> Option<f32> {
        let range = self.start[v]..self.start[v + 1];
        self.from[range.clone()]
            .iter()
            .position(|&f| f as usize == u)
            .map(|i| self.weight[range.start + i])
    }

    /// Every waypoint's cost-to-go to the goal into `out`: the goal attaches to the
    /// waypoints within `rule`'s trust of `to_goal` (d̂(w, g) per waypoint; the nearest one
    /// when none is), then Dijkstra over the reversed edges.
    pub fn cost_to_go(
        &self,
        rule: Trust,
        to_goal: &[f32],
        scratch: &mut Vec<f32>,
        out: &mut CostToGo,
    ) {
        self.cost_to_go_avoiding(rule, to_goal, &[], scratch, out);
    }

    /// [`Graph::cost_to_go`] over the waypoints not `banned` (one flag per waypoint, or
    /// none): a banned waypoint has no route and no route passes through it.
    pub fn cost_to_go_avoiding(
        &self,
        rule: Trust,
        to_goal: &[f32],
        banned: &[bool],
        scratch: &mut Vec<f32>,
        out: &mut CostToGo,
    ) {
        let banned = |w: usize| is_banned(banned, w);
        let n = self.n_nodes();
        assert_eq!(to_goal.len(), n, "one distance to the goal per waypoint");
        out.cost.clear();
        out.cost.resize(n, f32::INFINITY);
        out.next.clear();
        out.next.resize(n, Hop::None);
        out.hop.clear();
        out.hop.resize(n, f32::INFINITY);
        let mut queue = BinaryHeap::new();
        let limit = threshold(rule, to_goal, None, scratch);
        for w in attached(to_goal, limit) {
            if to_goal[w].is_finite() && !banned(w) {
                out.cost[w] = to_goal[w];
                out.next[w] = Hop::Goal;
                out.hop[w] = to_goal[w];
                queue.push(Queued {
                    cost: to_goal[w],
                    node: w,
                });
            }
        }
        while let Some(Queued { cost, node: v }) = queue.pop() {
            if cost > out.cost[v] {
                continue;
            }
            for e in self.start[v]..self.start[v + 1] {
                let u = self.from[e] as usize;
                if banned(u) {
                    continue;
                }
                let through = cost + self.weight[e];
                if through < out.cost[u] {
                    out.cost[u] = through;
                    out.next[u] = Hop::Waypoint(v);
                    out.hop[u] = self.weight[e];
                    queue.push(Queued {
                        cost: through,
                        node: u,
                    });
                }
            }
        }
    }
}

/// A waypoint in Dijkstra's queue, cheapest first.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Queued {
    cost: f32,
    node: usize,
}

impl Eq for Queued {}

impl Ord for Queued {
    fn cmp(&self, other: &Self) -> Ordering {
        // BinaryHeap pops the largest: the cheapest is the largest here.
        other
            .cost
            .total_cmp(&self.cost)
            .then(other.node.cmp(&self.node))
    }
}

impl PartialOrd for Queued {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// Where a waypoint's cheapest route goes next.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hop {
    /// No route to the goal.
    None,
    /// The goal itself: the waypoint is one the goal attached to.
    Goal,
    /// This waypoint.
    Waypoint(usize),
}

/// Every waypoint's cost-to-go D(w) and the next hop of its cheapest route.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CostToGo {
    /// D(w), ∞ without a route.
    pub cost: Vec<f32>,
    /// The next hop of w's cheapest route.
    pub next: Vec<Hop>,
    /// d̂ from w to its next hop (the edge's weight, or d̂(w, g) for the goal).
    pub hop: Vec<f32>,
}

/// Why the subgoal is the goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Straight {
    /// d̂(s, g) is within trust.
    Near,
    /// The best route is no longer than (1 + `detour`)·d̂(s, g): the graph sees no
    /// obstacle on the straight way.
    NoDetour,
    /// s has reached the route's last waypoint w (d̂(s, g) ≤ d̂(w, g)), whose next hop is
    /// the goal.
    LastWaypoint,
    /// No waypoint s attached to has a route to the goal.
    NoPath,
}

/// The target of one decision.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Subgoal {
    /// The goal.
    Goal(Straight),
    /// This waypoint.
    Waypoint(usize),
}

/// One decision's subgoal and what the graph saw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Choice {
    /// Where Algorithm 1 plans toward.
    pub subgoal: Subgoal,
    /// The best route's cost, min over s's attached waypoints of d̂(s, w) + D(w) (∞
    /// without one; not computed, ∞, when d̂(s, g) was within trust).
    pub route: f32,
}

/// The subgoal from state s, whose d̂ to every waypoint is `to_waypoints` and to the goal
/// `to_goal`, under the cost-to-go `ctg` (see the module docs).
pub fn choose(
    rule: Trust,
    detour: f64,
    ctg: &CostToGo,
    to_waypoints: &[f32],
    to_goal: f32,
    scratch: &mut Vec<f32>,
) -> Choice {
    let limit = threshold(rule, to_waypoints, None, scratch);
    if to_goal <= limit {
        return Choice {
            subgoal: Subgoal::Goal(Straight::Near),
            route: f32::INFINITY,
        };
    }
    let mut best: Option<(usize, f32)> = None;
    for w in attached(to_waypoints, limit) {
        let through = to_waypoints[w] + ctg.cost[w];
        if through < best.map_or(f32::INFINITY, |b| b.1) {
            best = Some((w, through));
        }
    }
    let Some((mut w, route)) = best else {
        return Choice {
            subgoal: Subgoal::Goal(Straight::NoPath),
            route: f32::INFINITY,
        };
    };
    // The graph sees no obstacle between s and g: its route is no longer than the
    // straight estimate allows for.
    if f64::from(route) <= (1.0 + detour) * f64::from(to_goal) {
        return Choice {
            subgoal: Subgoal::Goal(Straight::NoDetour),
            route,
        };
    }
    // Advance along the route while its next hop is within trust of s, or no farther from
    // s than from the waypoint it follows (at most once per waypoint: the hops lead to
    // waypoints Dijkstra settled earlier, so they never loop).
    for _ in 0..to_waypoints.len() {
        let hop = ctg.hop[w];
        match ctg.next[w] {
            Hop::Waypoint(v) if to_waypoints[v] <= limit.max(hop) => w = v,
            Hop::Goal if to_goal <= hop => {
                return Choice {
                    subgoal: Subgoal::Goal(Straight::LastWaypoint),
                    route,
                }
            }
            _ => break,
        }
    }
    Choice {
        subgoal: Subgoal::Waypoint(w),
        route,
    }
}

/// How the graph was built.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GraphBuild {
    /// One step in d̂: the median d̂ between a sampled dataset state and its successor,
    /// over the transitions that changed the observation (absent when no sampled state
    /// had one), the unit of [`EdgeRule::Steps`].
    pub step: Option<f32>,
    /// Waypoint pairs (u, v) a sampled dataset transition leads between, with
    /// `transitions` (each an edge, whatever its d̂).
    pub witnessed: usize,
    /// Dataset states farthest-point sampling chose among (encoded by φ).
    pub candidates: usize,
    /// Waypoints chosen.
    pub waypoints: usize,
    /// With `jumps`: the dataset's transitions that jumped, the waypoints jumps start
    /// from, and the d̂ edges dropped as unwalkable.
    pub jumps_found: usize,
    /// See `jumps_found`.
    pub jump_waypoints: usize,
    /// With `jumps`: the landing waypoints that are traps (jumps land there and the data
    /// never leave; `super::jumps`, item 4).
    pub jump_traps: usize,
    /// See `jumps_found`.
    pub dropped_edges: usize,
    /// Directed edges.
    pub edges: usize,
    /// The largest symmetric d̂ from a candidate to its nearest waypoint when sampling
    /// stopped: how finely the waypoints cover the data, in d̂'s units.
    pub coverage: f32,
    /// The mean d̂ of an edge.
    pub mean_edge: f32,
}

/// What the graph planner decided, over every decision since it was built.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct GraphDecisions {
    /// Decisions.
    pub decisions: usize,
    /// Toward a waypoint.
    pub to_waypoint: usize,
    /// Toward the goal because d̂(s, g) was within trust.
    pub near_goal: usize,
    /// Toward the goal because the route was no longer than (1 + `detour`)·d̂(s, g).
    pub no_detour: usize,
    /// Toward the goal because s had reached the route's last waypoint.
    pub last_waypoint: usize,
    /// Toward the goal, by Algorithm 1 alone, because no attached waypoint had a route.
    pub no_path: usize,
    /// Of the decisions with a route, those where d̂(s, g) was no longer than the route:
    /// where SoRB would have gone straight (with a head that keeps the triangle
    /// inequality, all of them; see the module docs).
    pub straight_no_longer: usize,
    /// Goals whose cost-to-go was computed (Dijkstra runs; a repeated goal reuses its).
    pub goals: usize,
    /// Waypoints dropped for an episode after `patience` decisions at them without
    /// getting nearer.
    pub dropped: usize,
}

/// The graph's figures for a report.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GraphStats {
    /// The build.
    pub build: GraphBuild,
    /// The decisions.
    pub decisions: GraphDecisions,
}

/// The graph planner's state beside Algorithm 1: waypoints, edges, the cached cost-to-go
/// of the current goal, and the figures.
#[derive(Debug, Clone)]
pub struct GraphPlanner {
    config: GraphConfig,
    /// The edge rule in d̂'s units.
    trust: Trust,
    graph: Graph,
    /// φ of the waypoints, one row each.
    codes: Matrix<f32>,
    /// The waypoints' rows in the dataset.
    rows: Vec<usize>,
    /// The goal (observations) whose cost-to-go `ctg` holds, and its codes.
    goal: Vec<f32>,
    goal_codes: Matrix<f32>,
    ctg: CostToGo,
    to_waypoints: Vec<f32>,
    scratch: Vec<f32>,
    build: GraphBuild,
    decisions: GraphDecisions,
    /// With `jumps`: the jump model and each waypoint's out-edges (value iteration reads
    /// them forward).
    jumps: Option<JumpModel>,
    out_edges: Vec<Vec<(u32, f32)>>,
    /// With `speed_limit`: the data's per-step speeds.
    speed: Option<SpeedLimit>,
    /// The waypoints' raw observations, one row each, which the raw tests of `jumps` and
    /// `speed` read ([`raw_pair_ok`]); empty when neither is on.
    observations: Matrix<f32>,
    /// With `patience`: the waypoints dropped this episode, and the subgoal being
    /// watched (waypoint, nearest d̂ from s so far, decisions without getting nearer).
    banned: Vec<bool>,
    watch: Option<(usize, f32, usize)>,
    /// The waypoint the last decision aimed at (None: the goal, or no decision yet).
    last: Option<usize>,
}

impl GraphPlanner {
    /// Choose the waypoints from `dataset` with φ (`embedding`) and join them (see the
    /// module docs); the candidate subsample and the first waypoint are drawn from `rng`.
    ///
    /// # Errors
    /// Invalid settings, or a dataset of another env or observation width than φ's, or
    /// an empty one.
    pub fn build(
        config: &GraphConfig,
        embedding: &mut Embedding,
        dataset: &Dataset,
        rng: &mut Rng,
    ) -> Result<Self> {
        config.validate()?;
        super::check_dataset(embedding, dataset, "the graph planner's dataset")?;
        let n_rows = dataset.n_rows();
        if n_rows == 0 {
            return Err(MadError::input(
                "the graph planner's dataset",
                "has no states",
            ));
        }

        // A uniform subsample of the dataset's rows, encoded in bounded batches.
        let m = config.candidates.min(n_rows);
        let mut rows = if m == n_rows {
            (0..n_rows).collect::<Vec<_>>()
        } else {
            rand::seq::index::sample(rng, n_rows, m).into_vec()
        };
        rows.sort_unstable();
        let candidates = super::encode_rows(embedding, dataset, &rows)?;

        // Farthest-point sampling under the symmetric d̂.
        let head = embedding.spec.distance;
        let symmetric = |a: &[f32], b: &[f32]| {
            if head.is_symmetric() {
                head.forward(a, b)
            } else {
                head.forward(a, b).max(head.forward(b, a))
            }
        };
        // Each candidate's d̂ to its nearest waypoint so far, and that waypoint.
        let mut nearest = vec![f32::INFINITY; m];
        let mut owner = vec![0u32; m];
        let mut chosen = Vec::with_capacity(config.n_waypoints);
        let mut next = rng.random_range(0..m);
        let coverage = loop {
            let w = chosen.len() as u32;
            chosen.push(next);
            let c = candidates.row(next);
            for (j, (slot, who)) in nearest.iter_mut().zip(&mut owner).enumerate() {
                let d = symmetric(c, candidates.row(j));
                if d < *slot {
                    (*slot, *who) = (d, w);
                }
            }
            let far = argmax(&nearest);
            if chosen.len() == config.n_waypoints || nearest[far] <= 0.0 {
                break nearest[far];
            }
            next = far;
        };
        // One step in d̂: the median d̂ from a candidate to its successor in its
        // trajectory, over the transitions that moved (a random walk in a maze stays put
        // against a wall on half its steps, which would make the median 0); candidates on
        // a trajectory's last row have no successor.
        let last_rows: Vec<usize> = (0..dataset.n_trajectories())
            .map(|k| dataset.rows(k).end - 1)
            .collect();
        let with_successor: Vec<usize> = (0..m)
            .filter(|&j| {
                last_rows.binary_search(&rows[j]).is_err()
                    && dataset.observation(rows[j]) != dataset.observation(rows[j] + 1)
            })
            .collect();
        // With `transitions`, each of these transitions also joins its candidate's
        // waypoint to its successor's (the waypoint nearest the successor).
        let mut one_step = Vec::with_capacity(with_successor.len());
        let mut witnessed = std::collections::HashSet::new();
        let mut batch = Vec::with_capacity(GRAPH_ENCODE_BATCH.min(m) * dataset.obs_dim());
        for chunk in with_successor.chunks(GRAPH_ENCODE_BATCH) {
            batch.clear();
            for &j in chunk {
                batch.extend_from_slice(dataset.observation(rows[j] + 1));
            }
            let next = embedding.encode(&batch)?;
            for (i, &j) in chunk.iter().enumerate() {
                one_step.push(f64::from(head.forward(candidates.row(j), next.row(i))));
                if config.transitions {
                    let to = nearest_waypoint(chosen.len(), |w| {
                        symmetric(candidates.row(chosen[w]), next.row(i))
                    });
                    if to != owner[j] {
                        witnessed.insert((owner[j], to));
                    }
                }
            }
        }
        let step = (!one_step.is_empty()).then(|| crate::order_stats::median(&one_step) as f32);
        let trust = match (config.edges, step) {
            (EdgeRule::Steps { .. }, s) if !s.is_some_and(|s| s.is_finite() && s > 0.0) => {
                return Err(MadError::input(
                    "the graph planner's dataset",
                    format!(
                        "gives no step to measure planner.graph.edges in: the median d̂ between consecutive distinct states of {} sampled transitions is {}; use the nearest or radius rule",
                        one_step.len(),
                        s.map_or("undefined".to_string(), |s| s.to_string())
                    ),
                ))
            }
            (rule, s) => rule.resolve(s.unwrap_or(f32::NAN)),
        };
        drop(candidates);
        // The waypoints' codes, each encoded alone as a decision encodes its state: a
        // batch's product rounds differently in the last bits, and a state sitting on a
        // waypoint must be at d̂ 0 from it, and at exactly the waypoint's d̂ from the next
        // hop, for the subgoal to move on from it.
        let n = chosen.len();
        let mut codes = Matrix::<f32>::zeros(n, embedding.dim());
        for (i, &c) in chosen.iter().enumerate() {
            let code = embedding.encode(dataset.observation(rows[c]))?;
            codes.row_mut(i).copy_from_slice(code.row(0));
        }

        // The waypoints' raw observations, for the raw tests (`jumps`, `speed_limit`).
        let unit = unit(step);
        let observations = if config.jumps || config.speed_limit.is_some() {
            let mut observations = Matrix::<f32>::zeros(n, dataset.obs_dim());
            for (i, &c) in chosen.iter().enumerate() {
                observations
                    .row_mut(i)
                    .copy_from_slice(dataset.observation(rows[c]));
            }
            observations
        } else {
            Matrix::default()
        };
        // With `jumps`: the data's jumps, where they start and land.
        let mut n_jumps = 0usize;
        let jump_model = if config.jumps {
            let mut transitions = vec![0.0f64; n];
            for &j in &with_successor {
                transitions[owner[j] as usize] += 1.0;
            }
            let scale = if with_successor.is_empty() {
                0.0
            } else {
                dataset.n_transitions() as f64 / with_successor.len() as f64
            };
            transitions.iter_mut().for_each(|t| *t *= scale);
            Some(match jumps::find(dataset, rng) {
                Some(found) if !found.rows.is_empty() => {
                    n_jumps = found.found;
                    let (from, to) = jumps::encode_jumps(embedding, dataset, &found.rows)?;
                    let attach = |codes_of: &Matrix<f32>, offset: usize| {
                        let raw: Vec<&[f32]> = found
                            .rows
                            .iter()
                            .map(|&r| dataset.observation(r + offset))
                            .collect();
                        jumps::nearest_walkable(
                            codes_of,
                            &raw,
                            &codes,
                            &observations,
                            found.reach,
                            unit,
                            symmetric,
                        )
                    };
                    let (from, to) = (attach(&from, 0), attach(&to, 1));
                    let pairs: Vec<(u32, u32)> = from.into_iter().zip(to.iter().copied()).collect();
                    JumpModel::new(&pairs, found.found, &transitions, found.reach)
                        .with_pads(jumps::pads(dataset, &found))
                        .with_traps(&to, &found)
                }
                found => JumpModel::new(
                    &[],
                    0,
                    &transitions,
                    found.map_or(f32::INFINITY, |f| f.reach),
                ),
            })
        } else {
            None
        };
        let speed = config.speed_limit.map(|slack| {
            let transitions: Vec<usize> = with_successor.iter().map(|&j| rows[j]).collect();
            SpeedLimit::measure(dataset, &transitions, slack)
        });
        let raw = jump_model.is_some() || speed.is_some();
        let walkable = |u: usize, v: usize, d: f32| {
            !raw || raw_pair_ok(
                jump_model.as_ref(),
                speed.as_ref(),
                observations.row(u),
                observations.row(v),
                d / unit,
            )
        };
        let dropped = std::cell::Cell::new(0usize);
        let graph = Graph::build(
            n,
            trust,
            |u, v| {
                let d = head.forward(codes.row(u), codes.row(v));
                if walkable(u, v, d) {
                    d
                } else {
                    dropped.set(dropped.get() + 1);
                    f32::INFINITY
                }
            },
            |u, v| {
                witnessed.contains(&(u as u32, v as u32))
                    && walkable(u, v, head.forward(codes.row(u), codes.row(v)))
            },
        );
        // A graph whose rule joins no two waypoints has no route: every decision would
        // go straight to the goal, the planner without its graph, under the graph's name.
        if n > 1 && graph.n_edges() == 0 {
            return Err(MadError::setting(
                "planner.graph.edges",
                format!(
                    "joins none of the {n} waypoints: {} while the farthest candidate lies {coverage} in d̂ from its nearest waypoint{} (a high-dimensional state spreads them apart); use the nearest rule ({{\"kind\": \"nearest\", \"k\": 8}}), which joins every waypoint to its neighbours at any scale",
                    match trust {
                        Trust::Radius(r) => format!("it trusts d̂ up to {r}"),
                        Trust::Nearest(k) => {
                            format!("the edges to each waypoint's {k} nearest were all unwalkable")
                        }
                    },
                    step.map_or(String::new(), |s| format!(", one step of the data being {s}")),
                ),
            ));
        }
        let out_edges = if jump_model.is_some() {
            graph.out_edges()
        } else {
            Vec::new()
        };
        let mean_edge = if graph.n_edges() == 0 {
            0.0
        } else {
            (graph.weight.iter().map(|&w| f64::from(w)).sum::<f64>() / graph.n_edges() as f64)
                as f32
        };
        Ok(GraphPlanner {
            config: *config,
            trust,
            build: GraphBuild {
                step,
                witnessed: witnessed.len(),
                candidates: m,
                waypoints: n,
                jumps_found: n_jumps,
                jump_waypoints: jump_model.as_ref().map_or(0, JumpModel::n_jump_waypoints),
                jump_traps: jump_model.as_ref().map_or(0, JumpModel::n_traps),
                // Under `nearest` the d̂ table is read twice per pair; count a pair once.
                dropped_edges: match trust {
                    Trust::Nearest(_) => dropped.get() / 2,
                    Trust::Radius(_) => dropped.get(),
                },
                edges: graph.n_edges(),
                coverage,
                mean_edge,
            },
            graph,
            codes,
            rows: chosen.iter().map(|&c| rows[c]).collect(),
            goal: Vec::new(),
            goal_codes: Matrix::default(),
            ctg: CostToGo::default(),
            to_waypoints: vec![0.0; n],
            scratch: Vec::with_capacity(n),
            decisions: GraphDecisions::default(),
            jumps: jump_model,
            out_edges,
            speed,
            observations,
            banned: vec![false; n],
            watch: None,
            last: None,
        })
    }

    /// One step in d̂ (1 when the build measured none).
    fn unit_step(&self) -> f32 {
        unit(self.build.step)
    }

    /// The waypoints' rows in the dataset.
    pub fn waypoint_rows(&self) -> &[usize] {
        &self.rows
    }

    /// The graph.
    pub fn graph(&self) -> &Graph {
        &self.graph
    }

    /// The current goal's cost-to-go over the waypoints (empty before the first goal):
    /// each waypoint's D(w), its next hop and that hop's d̂, as the decisions read them
    /// (the expected costs with `jumps`; a dropped waypoint has none).
    pub fn routes(&self) -> &CostToGo {
        &self.ctg
    }

    /// Each waypoint's jump probability p(u) (item 2 of [`super::jumps`]), with `jumps`.
    pub fn jump_probabilities(&self) -> Option<&[f32]> {
        self.jumps.as_ref().map(|m| m.p.as_slice())
    }

    /// The dataset row of the waypoint the last decision aimed at; None when it went
    /// straight to the goal (or before the first decision).
    pub fn subgoal(&self) -> Option<usize> {
        self.last.map(|w| self.rows[w])
    }

    /// The figures so far.
    pub fn stats(&self) -> GraphStats {
        GraphStats {
            build: self.build,
            decisions: self.decisions,
        }
    }

    /// Set the episode's goal: `goal` its observations (one row or a goal set) and
    /// `goal_codes` their φ. The cost-to-go is computed unless it is this goal's already.
    pub fn set_goal(&mut self, embedding: &Embedding, goal: &[f32], goal_codes: &Matrix<f32>) {
        if self.goal == goal && !self.ctg.cost.is_empty() {
            return;
        }
        self.goal.clear();
        self.goal.extend_from_slice(goal);
        self.goal_codes.copy_from(goal_codes);
        self.route(embedding);
        self.decisions.goals += 1;
    }

    /// A new episode: the waypoints dropped in the last one are back (the routes are
    /// computed again at the next goal if any was dropped).
    pub fn start_episode(&mut self) {
        self.watch = None;
        self.last = None;
        if self.banned.iter().any(|&b| b) {
            self.banned.iter_mut().for_each(|b| *b = false);
            self.ctg.cost.clear();
        }
    }

    /// The cost-to-go of the current goal over the waypoints not dropped.
    fn route(&mut self, embedding: &Embedding) {
        for (w, slot) in self.to_waypoints.iter_mut().enumerate() {
            *slot = nearest_goal(embedding, self.codes.row(w), &self.goal_codes);
        }
        let unit = self.unit_step();
        detach(
            self.jumps.as_ref(),
            self.speed.as_ref(),
            &self.observations,
            &self.banned,
            unit,
            &self.goal,
            &mut self.to_waypoints,
        );
        self.graph.cost_to_go_avoiding(
            self.trust,
            &self.to_waypoints,
            &self.banned,
            &mut self.scratch,
            &mut self.ctg,
        );
        if let Some(model) = &self.jumps {
            let limit = threshold(self.trust, &self.to_waypoints, None, &mut self.scratch);
            let mut attached_to = vec![false; self.to_waypoints.len()];
            for w in attached(&self.to_waypoints, limit) {
                attached_to[w] = true;
            }
            model.expected_cost_to_go(
                &self.graph,
                &self.out_edges,
                &attached_to,
                &self.to_waypoints,
                &self.banned,
                &mut self.ctg,
            );
        }
    }

    /// Whether the decision aiming at waypoint `w` is the `patience`-th in a row at it
    /// without d̂ to it falling by a twentieth of a step (the watch is updated; it is
    /// cleared when the answer is yes).
    fn stuck_at(&mut self, w: usize, patience: usize) -> bool {
        let (near, margin) = (self.to_waypoints[w], 0.05 * self.unit_step());
        self.watch = match self.watch {
            Some((v, best, count)) if v == w && near > best - margin => Some((w, best, count + 1)),
            _ => Some((w, near, 0)),
        };
        let stuck = self.watch.is_some_and(|(_, _, count)| count >= patience);
        if stuck {
            self.watch = None;
        }
        stuck
    }

    /// The subgoal from the state whose code is `z`, counted in the figures; returns the
    /// codes Algorithm 1 plans toward (the goal set, or one waypoint's row).
    ///
    /// # Panics
    /// Before [`GraphPlanner::set_goal`] (a bug: a policy sets the goal at every start).
    pub fn aim(&mut self, embedding: &Embedding, obs: &[f32], z: &[f32]) -> Target<'_> {
        assert!(
            !self.ctg.cost.is_empty(),
            "the graph planner decides before its goal is set"
        );
        for (w, slot) in self.to_waypoints.iter_mut().enumerate() {
            *slot = embedding.distance(z, self.codes.row(w));
        }
        let unit = self.unit_step();
        detach(
            self.jumps.as_ref(),
            self.speed.as_ref(),
            &self.observations,
            &self.banned,
            unit,
            obs,
            &mut self.to_waypoints,
        );
        let to_goal = nearest_goal(embedding, z, &self.goal_codes);
        let choice = choose(
            self.trust,
            self.config.detour,
            &self.ctg,
            &self.to_waypoints,
            to_goal,
            &mut self.scratch,
        );
        if let (Subgoal::Waypoint(w), Some(patience)) = (choice.subgoal, self.config.patience) {
            if self.stuck_at(w, patience) {
                // Drop w for the episode, route again, and aim anew (this decision is
                // counted there, once).
                self.banned[w] = true;
                self.decisions.dropped += 1;
                self.route(embedding);
                return self.aim(embedding, obs, z);
            }
        }
        self.last = match choice.subgoal {
            Subgoal::Waypoint(w) => Some(w),
            Subgoal::Goal(_) => None,
        };
        let d = &mut self.decisions;
        d.decisions += 1;
        if choice.route.is_finite() && to_goal <= choice.route {
            d.straight_no_longer += 1;
        }
        match choice.subgoal {
            Subgoal::Goal(why) => {
                match why {
                    Straight::Near => d.near_goal += 1,
                    Straight::NoDetour => d.no_detour += 1,
                    Straight::LastWaypoint => d.last_waypoint += 1,
                    Straight::NoPath => d.no_path += 1,
                }
                Target::Goal(&self.goal_codes)
            }
            Subgoal::Waypoint(w) => {
                d.to_waypoint += 1;
                Target::Waypoint(self.codes.row(w))
            }
        }
    }
}

/// What Algorithm 1 plans toward.
#[derive(Debug, Clone, Copy)]
pub enum Target<'a> {
    /// The goal set's codes.
    Goal(&'a Matrix<f32>),
    /// One waypoint's code.
    Waypoint(&'a [f32]),
}

impl Target<'_> {
    /// d̂ from the code `z` to the target: to the nearest goal, or to the waypoint.
    pub fn distance(&self, embedding: &Embedding, z: &[f32]) -> f32 {
        match *self {
            Target::Goal(codes) => nearest_goal(embedding, z, codes),
            Target::Waypoint(code) => embedding.distance(z, code),
        }
    }
}

/// The index of the largest value (the first of ties).
fn argmax(values: &[f32]) -> usize {
    (1..values.len()).fold(0, |best, i| if values[i] > values[best] { i } else { best })
}

#[cfg(test)]
mod tests {
    use super::*;

    const NEAREST_1: Trust = Trust::Nearest(1);

    /// A detour allowance no route stays within (routes are never shorter than d̂(s, g)
    /// in these tables, so −1 disables going straight on that test).
    const NO_SHORTCUT: f64 = -1.0;

    /// A table-driven d̂: `table[u][v]`.
    fn from_table<'a>(table: &'a [&'a [f32]]) -> impl Fn(usize, usize) -> f32 + 'a {
        move |u, v| table[u][v]
    }

    const INF: f32 = f32::INFINITY;

    /// A line of five waypoints 0 — 1 — 2 — 3 — 4, one unit apart, d̂ the true distance.
    fn line() -> Vec<Vec<f32>> {
        (0..5)
            .map(|u| (0..5).map(|v| (u as f32 - v as f32).abs()).collect())
            .collect()
    }

    fn rows(t: &[Vec<f32>]) -> Vec<&[f32]> {
        t.iter().map(|r| r.as_slice()).collect()
    }

    /// The raw tests compose: a pair is kept only where every test that is on passes it,
    /// and `detach` attaches a goal set to a waypoint when any one of its rows passes.
    #[test]
    fn a_pair_is_kept_only_where_every_raw_test_on_passes() {
        // One dimension walked 0.1 a step: the speed limit at slack 1 allows 0.1 a step;
        // the jump model's reach allows 1 a step.
        let walk: Vec<f32> = (0..11).map(|t| 0.1 * t as f32).collect();
        let data = crate::data::pairs::tests::dataset_of_width(1, &[walk]);
        let rows: Vec<usize> = (0..10).collect();
        let speed = SpeedLimit::measure(&data, &rows, 1.0);
        let jumps = JumpModel::new(&[], 0, &[1.0, 1.0], 1.0);
        let (a, b) = ([0.0f32], [0.5f32]);
        assert!(raw_pair_ok(None, None, &a, &[100.0], 1.0), "no test on");
        assert!(raw_pair_ok(Some(&jumps), Some(&speed), &a, &b, 6.0));
        // In 2 steps a walk could cover 0.5, the data's pace could not.
        assert!(raw_pair_ok(Some(&jumps), None, &a, &b, 2.0));
        assert!(!raw_pair_ok(None, Some(&speed), &a, &b, 2.0));
        assert!(!raw_pair_ok(Some(&jumps), Some(&speed), &a, &b, 2.0));
        // Through a jump pad at 0.25 no walk goes, at any pace (a reach of 0.1 a step
        // covers 0.5 in 6 steps, and leaves both ends off the pad).
        let padded = JumpModel::new(&[], 0, &[1.0, 1.0], 0.1).with_pads(Matrix::from_vec(
            1,
            1,
            vec![0.25f32],
        ));
        assert!(raw_pair_ok(Some(&padded), Some(&speed), &a, &[-0.5], 6.0));
        assert!(!raw_pair_ok(Some(&padded), Some(&speed), &a, &b, 6.0));

        // Two waypoints, at 0 and 3; d̂ from the state to them 6 and 1 steps.
        let observations = Matrix::from_vec(2, 1, vec![0.0f32, 3.0]);
        let detached = |from: &[f32], banned: &[bool]| {
            let mut slots = [6.0f32, 1.0];
            detach(
                None,
                Some(&speed),
                &observations,
                banned,
                1.0,
                from,
                &mut slots,
            );
            slots
        };
        // One row 0.5 from waypoint 0 in 6 steps: attached; 2.5 from waypoint 1 in 1: not.
        assert_eq!(detached(&[0.5], &[false, false]), [6.0, INF]);
        // A goal set whose second row sits by waypoint 1 attaches to both.
        assert_eq!(detached(&[0.5, 2.95], &[false, false]), [6.0, 1.0]);
        // A dropped waypoint is detached whatever the rows.
        assert_eq!(detached(&[0.5, 2.95], &[true, false]), [INF, 1.0]);
        // Without raw tests only the dropped one is.
        let mut slots = [6.0f32, 1.0];
        detach(
            None,
            None,
            &Matrix::default(),
            &[false, true],
            1.0,
            &[9.0],
            &mut slots,
        );
        assert_eq!(slots, [6.0, INF]);
    }

    #[test]
    fn radius_edges_join_close_pairs_only_and_dijkstra_finds_the_route() {
        let t = line();
        let table = rows(&t);
        let g = Graph::build(5, Trust::Radius(1.0), from_table(&table), |_, _| false);
        assert_eq!(g.n_edges(), 8, "four neighbouring pairs, both ways");
        assert_eq!(g.edge(0, 1), Some(1.0));
        assert_eq!(g.edge(0, 2), None);
        // Goal at waypoint 4 (d̂(w, g) = the line's distance to 4).
        let to_goal = [4.0, 3.0, 2.0, 1.0, 0.0];
        let mut ctg = CostToGo::default();
        g.cost_to_go(Trust::Radius(1.0), &to_goal, &mut Vec::new(), &mut ctg);
        // 3 and 4 attach (within 1 of the goal); 0's route is 0 → 1 → 2 → 3 → goal.
        assert_eq!(ctg.cost, vec![4.0, 3.0, 2.0, 1.0, 0.0]);
        assert_eq!(ctg.next[0], Hop::Waypoint(1));
        assert_eq!(ctg.next[3], Hop::Goal);
        assert_eq!(ctg.next[4], Hop::Goal);
    }

    #[test]
    fn a_route_around_a_wall_beats_the_short_cut_the_graph_does_not_trust() {
        // Waypoints 0, 1, 2 form a detour from 0 to 3; d̂(0, 3) is short (the wall d̂ cuts
        // through) but above the radius, so the route goes 0 → 1 → 2 → 3.
        let table: [&[f32]; 4] = [
            &[0.0, 1.0, 2.0, 1.5],
            &[1.0, 0.0, 1.0, 2.0],
            &[2.0, 1.0, 0.0, 1.0],
            &[1.5, 2.0, 1.0, 0.0],
        ];
        let rule = Trust::Radius(1.0);
        let g = Graph::build(4, rule, from_table(&table), |_, _| false);
        assert_eq!(g.edge(0, 3), None);
        let mut ctg = CostToGo::default();
        // The goal is waypoint 3's state.
        g.cost_to_go(rule, table[3], &mut Vec::new(), &mut ctg);
        assert_eq!(ctg.cost[0], 3.0);
        assert_eq!(ctg.next[0], Hop::Waypoint(1));
        // From s at waypoint 0 (d̂(s, g) = 1.5: not within trust), the subgoal is 1.
        let c = choose(rule, NO_SHORTCUT, &ctg, table[0], 1.5, &mut Vec::new());
        assert_eq!(c.subgoal, Subgoal::Waypoint(1));
        assert_eq!(c.route, 3.0);
        // SoRB's test (straight when d̂(s, g) ≤ the route) would have gone straight.
        assert!(1.5 <= c.route);
        // The detour test: the route is twice the straight estimate, so the graph's
        // route is taken unless a detour of 100% is allowed.
        let c = choose(rule, 0.0, &ctg, table[0], 1.5, &mut Vec::new());
        assert_eq!(c.subgoal, Subgoal::Waypoint(1));
        let c = choose(rule, 1.0, &ctg, table[0], 1.5, &mut Vec::new());
        assert_eq!(c.subgoal, Subgoal::Goal(Straight::NoDetour));
    }

    #[test]
    fn a_route_as_long_as_the_straight_estimate_goes_straight() {
        // On the line the route to the goal at 4 is exactly d̂(s, g): no obstacle.
        let t = line();
        let table = rows(&t);
        let rule = Trust::Radius(1.0);
        let g = Graph::build(5, rule, from_table(&table), |_, _| false);
        let mut ctg = CostToGo::default();
        g.cost_to_go(rule, table[4], &mut Vec::new(), &mut ctg);
        let c = choose(rule, 0.0, &ctg, table[0], 4.0, &mut Vec::new());
        assert_eq!(c.subgoal, Subgoal::Goal(Straight::NoDetour));
        assert_eq!(c.route, 4.0);
    }

    #[test]
    fn the_subgoal_advances_as_the_agent_moves_and_ends_at_the_goal() {
        let t = line();
        let table = rows(&t);
        let rule = Trust::Radius(1.0);
        let g = Graph::build(5, rule, from_table(&table), |_, _| false);
        let mut ctg = CostToGo::default();
        let to_goal = [4.5, 3.5, 2.5, 1.5, 0.5];
        g.cost_to_go(rule, &to_goal, &mut Vec::new(), &mut ctg);
        let at = |x: f32| -> Vec<f32> { (0..5).map(|w| (x - w as f32).abs()).collect() };
        let mut s = Vec::new();
        // s on the line at x, the goal at 4.5.
        let mut subgoal = |x: f32| choose(rule, NO_SHORTCUT, &ctg, &at(x), 4.5 - x, &mut s).subgoal;
        // At waypoint 0: 0's next hop 1 is within trust, so the subgoal is 1, not 0.
        assert_eq!(subgoal(0.0), Subgoal::Waypoint(1));
        // Between 0 and 1: 1 is the farthest waypoint within trust.
        assert_eq!(subgoal(0.5), Subgoal::Waypoint(1));
        // At 1 it moves on to 2 without the agent dwelling on 1.
        assert_eq!(subgoal(1.0), Subgoal::Waypoint(2));
        assert_eq!(subgoal(2.2), Subgoal::Waypoint(3));
        // At 2.9 the subgoal is 3: the last waypoint, 4, is not yet within trust.
        assert_eq!(subgoal(2.9), Subgoal::Waypoint(3));
        assert_eq!(subgoal(3.0), Subgoal::Waypoint(4));
        // Within trust of the goal.
        assert_eq!(subgoal(3.6), Subgoal::Goal(Straight::Near));
    }

    #[test]
    fn the_last_waypoint_once_reached_hands_over_to_the_goal() {
        // One waypoint at x = 0; the goal at x = 1.5 (attached as its nearest, out of
        // trust); s on the line at x.
        let g = Graph::build(1, Trust::Radius(1.0), |_, _| 0.0, |_, _| false);
        let mut ctg = CostToGo::default();
        let rule = Trust::Radius(1.0);
        g.cost_to_go(rule, &[1.5], &mut Vec::new(), &mut ctg);
        assert_eq!((ctg.next[0], ctg.hop[0]), (Hop::Goal, 1.5));
        let subgoal = |x: f32| {
            choose(
                rule,
                NO_SHORTCUT,
                &ctg,
                &[x.abs()],
                (1.5 - x).abs(),
                &mut Vec::new(),
            )
            .subgoal
        };
        // Before the waypoint: aim for it; at it or past it: for the goal (no stall on it).
        assert_eq!(subgoal(-3.0), Subgoal::Waypoint(0));
        assert_eq!(subgoal(-0.1), Subgoal::Waypoint(0));
        assert_eq!(subgoal(0.0), Subgoal::Goal(Straight::LastWaypoint));
        assert_eq!(subgoal(0.2), Subgoal::Goal(Straight::LastWaypoint));
    }

    #[test]
    fn a_state_on_a_waypoint_moves_on_to_its_next_hop_beyond_its_own_k_nearest() {
        // Waypoints at x = 0, 1, 2, the goal at 2; k = 1. A state on waypoint 0 trusts only
        // its nearest waypoint (itself, d̂ 0), yet its route's next hop, 1, is no farther
        // from it than from waypoint 0: the subgoal is 1, not the state itself.
        let x = [0.0f32, 1.0, 2.0];
        let g = Graph::build(3, NEAREST_1, |u, v| (x[u] - x[v]).abs(), |_, _| false);
        let mut ctg = CostToGo::default();
        g.cost_to_go(NEAREST_1, &[2.0, 1.0, 0.0], &mut Vec::new(), &mut ctg);
        assert_eq!(ctg.next[0], Hop::Waypoint(1));
        let c = choose(
            NEAREST_1,
            NO_SHORTCUT,
            &ctg,
            &[0.0, 1.0, 2.0],
            2.0,
            &mut Vec::new(),
        );
        assert_eq!(c.subgoal, Subgoal::Waypoint(1));
    }

    #[test]
    fn a_witnessed_transition_joins_what_the_radius_does_not_in_its_direction() {
        // Two islands {0, 1} and {2, 3}, 9 apart; the data went from 1 to 2.
        let table: [&[f32]; 4] = [
            &[0.0, 1.0, 9.0, 9.0],
            &[1.0, 0.0, 9.0, 9.0],
            &[9.0, 9.0, 0.0, 1.0],
            &[9.0, 9.0, 1.0, 0.0],
        ];
        let rule = Trust::Radius(1.0);
        let g = Graph::build(4, rule, from_table(&table), |u, v| (u, v) == (1, 2));
        assert_eq!(g.edge(1, 2), Some(9.0));
        assert_eq!(g.edge(2, 1), None);
        let mut ctg = CostToGo::default();
        g.cost_to_go(rule, &[9.0, 9.0, 9.0, 0.5], &mut Vec::new(), &mut ctg);
        assert_eq!(ctg.cost[0], 1.0 + 9.0 + 1.0 + 0.5);
        assert_eq!(ctg.next[1], Hop::Waypoint(2));
        // Back from the goal's island there is still no route.
        g.cost_to_go(rule, &[0.5, 1.5, 9.0, 9.0], &mut Vec::new(), &mut ctg);
        assert_eq!(ctg.cost[3], INF);
    }

    #[test]
    fn without_a_path_the_subgoal_is_the_goal_and_says_so() {
        // Two islands {0, 1} and {2, 3}: the goal attaches to 3 only.
        let table: [&[f32]; 4] = [
            &[0.0, 1.0, 9.0, 9.0],
            &[1.0, 0.0, 9.0, 9.0],
            &[9.0, 9.0, 0.0, 1.0],
            &[9.0, 9.0, 1.0, 0.0],
        ];
        let rule = Trust::Radius(1.0);
        let g = Graph::build(4, rule, from_table(&table), |_, _| false);
        let mut ctg = CostToGo::default();
        g.cost_to_go(rule, &[9.0, 9.0, 9.0, 0.5], &mut Vec::new(), &mut ctg);
        assert_eq!(&ctg.cost[..2], &[INF, INF]);
        assert_eq!(ctg.next[0], Hop::None);
        let c = choose(
            rule,
            NO_SHORTCUT,
            &ctg,
            &[0.0, 1.0, 9.0, 9.0],
            9.0,
            &mut Vec::new(),
        );
        assert_eq!(c.subgoal, Subgoal::Goal(Straight::NoPath));
    }

    #[test]
    fn a_quasimetric_graph_is_directed_and_routes_follow_its_order() {
        // A one-way ring 0 → 1 → 2 → 0: each step forward costs 1, backward 5.
        let d = |u: usize, v: usize| -> f32 {
            match (v + 3 - u) % 3 {
                0 => 0.0,
                1 => 1.0,
                _ => 5.0,
            }
        };
        let rule = Trust::Radius(1.0);
        let g = Graph::build(3, rule, d, |_, _| false);
        assert_eq!(g.n_edges(), 3);
        assert_eq!(g.edge(0, 1), Some(1.0));
        assert_eq!(g.edge(1, 0), None);
        // Goal at waypoint 0's state: d̂(w, g) = d(w, 0). From 1 the route is forward,
        // 1 → 2 → goal (2 + … = 1 + 1), never the untrusted 5 straight back.
        let to_goal: Vec<f32> = (0..3).map(|w| d(w, 0)).collect();
        let mut ctg = CostToGo::default();
        g.cost_to_go(rule, &to_goal, &mut Vec::new(), &mut ctg);
        assert_eq!(ctg.cost, vec![0.0, 2.0, 1.0]);
        assert_eq!(ctg.next[1], Hop::Waypoint(2));
        // The reverse direction (the symmetric reading) would give 1 a route of 5.
        assert_ne!(ctg.cost[1], 5.0);
    }

    #[test]
    fn an_infinite_dhat_is_no_edge_even_where_fewer_than_k_neighbours_are_finite() {
        // Waypoint 2 is cut off (every d̂ to or from it infinite, as unwalkable edges are):
        // under k = 2 its 2nd nearest is infinite, and no edge of weight ∞ may join it.
        let d = |u: usize, v: usize| {
            if u == v {
                0.0
            } else if u == 2 || v == 2 {
                f32::INFINITY
            } else {
                1.0
            }
        };
        let g = Graph::build(4, Trust::Nearest(2), d, |_, _| false);
        for w in [0, 1, 3] {
            assert_eq!(g.edge(2, w), None);
            assert_eq!(g.edge(w, 2), None);
        }
        assert_eq!(g.n_edges(), 6, "0, 1 and 3 join each other both ways");
    }

    #[test]
    fn nearest_edges_give_every_waypoint_k_out_and_k_in() {
        // Points on a line at uneven spacing; k = 1.
        let x = [0.0f32, 1.0, 1.5, 10.0, 10.2];
        let d = |u: usize, v: usize| (x[u] - x[v]).abs();
        let g = Graph::build(5, NEAREST_1, d, |_, _| false);
        for v in 0..5 {
            let ins = (0..5).filter(|&u| g.edge(u, v).is_some()).count();
            let outs = (0..5).filter(|&w| g.edge(v, w).is_some()).count();
            assert!(ins >= 1 && outs >= 1, "waypoint {v}: {ins} in, {outs} out");
        }
        // The far pair joins by the in/out rule although no radius would fit both scales.
        assert!(g.edge(3, 4).is_some() && g.edge(0, 1).is_some());
        // The islands stay apart: 2's nearest is 1, 3's nearest is 4.
        assert_eq!(g.edge(2, 3), None);
        assert_eq!(g.edge(3, 2), None);
        // s trusts its k nearest: at 1.2 its nearest waypoint is 1 (d 0.2); the goal at
        // 1.3 (0.1 away) is nearer than that, so it is within trust.
        let mut ctg = CostToGo::default();
        let to_goal: Vec<f32> = x.iter().map(|&w| (w - 1.3).abs()).collect();
        g.cost_to_go(NEAREST_1, &to_goal, &mut Vec::new(), &mut ctg);
        let at: Vec<f32> = x.iter().map(|&w| (w - 1.2f32).abs()).collect();
        let c = choose(NEAREST_1, NO_SHORTCUT, &ctg, &at, 0.1, &mut Vec::new());
        assert_eq!(c.subgoal, Subgoal::Goal(Straight::Near));
        let c = choose(NEAREST_1, NO_SHORTCUT, &ctg, &at, 0.5, &mut Vec::new());
        assert_ne!(c.subgoal, Subgoal::Goal(Straight::Near));
    }

    #[test]
    fn settings_out_of_range_are_refused_naming_them() {
        let ok = GraphConfig::default();
        assert!(ok.validate().is_ok());
        let refused = |c: GraphConfig, setting: &str| {
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains(setting), "{e}");
        };
        refused(
            GraphConfig {
                n_waypoints: 0,
                ..ok
            },
            "`planner.graph.n_waypoints`",
        );
        refused(
            GraphConfig {
                n_waypoints: MAX_WAYPOINTS + 1,
                candidates: MAX_GRAPH_CANDIDATES,
                ..ok
            },
            "`planner.graph.n_waypoints`",
        );
        refused(
            GraphConfig {
                candidates: ok.n_waypoints - 1,
                ..ok
            },
            "`planner.graph.candidates`",
        );
        refused(
            GraphConfig {
                candidates: MAX_GRAPH_CANDIDATES + 1,
                ..ok
            },
            "`planner.graph.candidates`",
        );
        for max in [-1.0, 0.0, f64::NAN, f64::INFINITY] {
            for edges in [EdgeRule::Radius { max }, EdgeRule::Steps { max }] {
                refused(GraphConfig { edges, ..ok }, "`planner.graph.edges.max`");
            }
            if !max.is_nan() && max != 0.0 && max.is_finite() {
                refused(GraphConfig { detour: max, ..ok }, "`planner.graph.detour`");
            }
        }
        for k in [0, ok.n_waypoints] {
            refused(
                GraphConfig {
                    edges: EdgeRule::Nearest { k },
                    ..ok
                },
                "`planner.graph.edges.k`",
            );
        }
    }
}
