//! QRL's objective (Wang, Torralba, Isola & Zhang, ICML 2023, "Optimal Goal-Reaching
//! Reinforcement Learning via Quasimetric Learning", Sec. 3 and eq. 4): among distances
//! that never exceed one step's cost on an observed transition, pick one that makes random
//! pairs as far apart as possible:
//!
//! `max_φ E_{s, g random} [−softplus(offset − d̂(s, g), β)]`
//! `subject to E_{(s, s′) transition} [relu(d̂(s, s′) − 1)²] ≤ ε²`,
//!
//! solved as the Lagrangian `L = E[softplus(offset − d̂(s, g), β)] + λ (E[relu(d̂(s, s′) − 1)²] − ε²)`,
//! minimised over φ and maximised over λ = softplus(λ_raw) ≥ 0 by dual ascent. For a
//! quasimetric the largest d̂ with d̂ ≤ 1 on every transition is the shortest-path
//! distance (the triangle inequality chains the one-step bounds), so the MAD is recovered
//! without any pair of states having to share a trajectory — which is what the paper's
//! trajectory bounds need, and what random-walk data on a maze does not give.
//!
//! As QRL's code does it (`GlobalPushLoss`, `LocalConstraintLoss` of
//! `quasimetric-rl`): the batch is `B` one-step transitions `(s_t, s_{t+1})` drawn
//! uniformly from the data (consecutive rows of one trajectory); the random pairs are
//! `(s_i, s′_{i−1})`, each state paired with the next state of the transition before it
//! in the (randomly ordered) batch, so a step encodes `2B` rows like the paper's; the
//! softplus transform (offset 15, β = 0.1) weakens the push on pairs already far apart;
//! λ starts at 0.01 and its raw value takes Adam steps up the Lagrangian's gradient.
//!
//! Departures (also in `docs/deviations.md`):
//! * ε defaults to 0.05, not QRL's 0.25: the tolerance lets d̂ exceed the MAD by up to a
//!   factor 1 + ε, and the calibration (`mad` issue 13) measured 1.26× on a spiral
//!   corridor with 0.25 against 0.90–1.06 with 0.05.
//! * The pairing of random pairs is within each worker's share of the batch, so the
//!   pairs (not their distribution) depend on the thread count.
//! * The multiplier's Adam (lr 1e-2, β = (0.9, 0.999)) is a small scalar optimizer of this
//!   module, not the network's optimizer. The 1e-2 is our setting: the reference code
//!   gives λ an optimizer of its own, whose learning rate we could not confirm. λ grows by
//!   at most ~lr per step, so small graphs whose equilibrium λ is large (tens) need
//!   thousands of steps or a larger lr (the tiny-graph test uses 5e-2).
//! * The distance head is whatever the config names ([`Distance`]); with a symmetric head
//!   (the paper's L1) the recovered distance is the symmetrized MAD.

use super::{sigmoid, softplus, Batch, ObjectiveRun, PairEntries, Sums};
use crate::data::Dataset;
use crate::embedding::distance::Distance;
use crate::error::{MadError, Result};
use crate::nn::tensor_file::TensorRef;
use crate::nn::{Matrix, Scalar};
use crate::run::checkpoint::SavedCheckpoint;
use mad_envs::Rng;
use rand::Rng as _;
use serde::{Deserialize, Serialize};

/// QRL's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
/// A field left out takes its value from [`Default`] (`{"kind": "qrl"}` alone is the
/// default objective).
#[serde(default, deny_unknown_fields)]
pub struct QrlConfig {
    /// The push transform's offset: random pairs pay softplus(offset − d̂, β) (QRL: 15;
    /// it should exceed most true distances between random pairs).
    pub push_offset: f64,
    /// The push transform's sharpness β (QRL: 0.1; smaller is smoother).
    pub push_beta: f64,
    /// The tolerated RMS violation ε of d̂ ≤ 1 on transitions (QRL: 0.25; ours 0.05, see
    /// the module docs).
    pub tolerance: f64,
    /// λ at the start (QRL: 0.01).
    pub initial_multiplier: f64,
    /// Adam learning rate of λ's raw value (ours: 1e-2, see the module docs).
    pub multiplier_lr: f64,
}

impl Default for QrlConfig {
    fn default() -> Self {
        QrlConfig {
            push_offset: 15.0,
            push_beta: 0.1,
            tolerance: 0.05,
            initial_multiplier: 0.01,
            multiplier_lr: 1e-2,
        }
    }
}

impl QrlConfig {
    /// Check the settings, naming what is wrong.
    pub fn validate(&self) -> Result<()> {
        let positive = [
            ("objective.push_beta", self.push_beta),
            ("objective.tolerance", self.tolerance),
            ("objective.initial_multiplier", self.initial_multiplier),
            ("objective.multiplier_lr", self.multiplier_lr),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(MadError::setting(name, format!("must be > 0, got {v}")));
            }
        }
        if !(self.push_offset.is_finite() && self.push_offset >= 0.0) {
            return Err(MadError::setting(
                "objective.push_offset",
                format!("must be ≥ 0, got {}", self.push_offset),
            ));
        }
        Ok(())
    }
}

/// The parts of QRL's Lagrangian on one batch, summed over its pairs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QrlLossValue<T> {
    /// push + penalty: the part of the Lagrangian that depends on φ (summed).
    pub loss: T,
    /// Σ softplus(offset − d̂(s_i, s′_{i−1}), β).
    pub push: T,
    /// Σ relu(d̂(s_i, s′_i) − 1)².
    pub constraint: T,
    /// λ · constraint.
    pub penalty: T,
    /// Transitions with d̂ > 1.
    pub violations: usize,
}

/// QRL's Lagrangian on a transition batch (see the module docs), summed over pairs:
/// `Σ_i softplus(offset − d̂(s_i, s′_{i−1}), β) + λ Σ_i relu(d̂(s_i, s′_i) − 1)²`,
/// indices mod B.
///
/// `phi` holds φ(s) in rows `0..B` and φ(s′) in rows `B..2B`. `dist` receives the
/// transitions' d̂(s_i, s′_i); `grad` receives ∂loss/∂phi (λ held fixed).
///
/// # Panics
/// On inconsistent shapes.
pub fn qrl_loss<T: Scalar>(
    phi: &Matrix<T>,
    distance: Distance,
    multiplier: T,
    config: &QrlConfig,
    dist: &mut [T],
    grad: &mut Matrix<T>,
) -> QrlLossValue<T> {
    let b = dist.len();
    assert_eq!(phi.rows(), 2 * b, "qrl_loss: phi must hold 2·B rows");
    grad.reshape(phi.rows(), phi.cols());
    grad.as_mut_slice().fill(T::zero());
    let k = phi.cols();
    let (top, bottom) = grad.as_mut_slice().split_at_mut(b * k);
    let (offset, beta) = (config.push_offset, config.push_beta);
    let (mut push, mut constraint, mut violations) = (0.0f64, T::zero(), 0usize);
    let two = T::of(2.0);
    for i in 0..b {
        let s = phi.row(i);
        // Constraint: d̂(s_i, s′_i) ≤ 1.
        let next = phi.row(b + i);
        let dh = distance.forward(s, next);
        dist[i] = dh;
        let over = (dh - T::one()).max(T::zero());
        constraint = constraint + over * over;
        if over > T::zero() {
            violations += 1;
            distance.backward(
                s,
                next,
                dh,
                two * multiplier * over,
                &mut top[i * k..(i + 1) * k],
                &mut bottom[i * k..(i + 1) * k],
            );
        }
        // Push: the random pair (s_i, s′_{i−1}).
        let j = (i + b - 1) % b;
        let goal = phi.row(b + j);
        let dg = distance.forward(s, goal);
        let x = offset - dg.f64();
        push += softplus(x, beta);
        // d softplus(offset − d̂, β)/dd̂ = −σ(β (offset − d̂)).
        let slope = T::of(-sigmoid(beta * x));
        distance.backward(
            s,
            goal,
            dg,
            slope,
            &mut top[i * k..(i + 1) * k],
            &mut bottom[j * k..(j + 1) * k],
        );
    }
    let push = T::of(push);
    let penalty = multiplier * constraint;
    QrlLossValue {
        loss: push + penalty,
        push,
        constraint,
        penalty,
        violations,
    }
}

/// λ = softplus(λ_raw) and the Adam state of λ_raw, which ascends the Lagrangian.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DualMultiplier {
    raw: f64,
    m: f64,
    v: f64,
    t: f64,
    lr: f64,
}

impl DualMultiplier {
    const BETAS: (f64, f64) = (0.9, 0.999);
    const EPS: f64 = 1e-8;

    /// λ starting at `initial` (> 0), stepped with learning rate `lr`.
    pub fn new(initial: f64, lr: f64) -> Self {
        // softplus⁻¹, as QRL's `softplus_inv_float`.
        let raw = if initial > 20.0 {
            initial
        } else {
            initial.exp_m1().ln()
        };
        DualMultiplier {
            raw,
            m: 0.0,
            v: 0.0,
            t: 0.0,
            lr,
        }
    }

    /// λ.
    pub fn value(&self) -> f64 {
        softplus(self.raw, 1.0)
    }

    /// One Adam step of λ_raw up ∂L/∂λ_raw = (mean constraint − ε²) · σ(λ_raw).
    pub fn ascend(&mut self, mean_constraint: f64, tolerance: f64) {
        let g = -(mean_constraint - tolerance * tolerance) * sigmoid(self.raw);
        let (b1, b2) = Self::BETAS;
        self.t += 1.0;
        self.m = b1 * self.m + (1.0 - b1) * g;
        self.v = b2 * self.v + (1.0 - b2) * g * g;
        let m_hat = self.m / (1.0 - b1.powf(self.t));
        let v_hat = self.v / (1.0 - b2.powf(self.t));
        self.raw -= self.lr * m_hat / (v_hat.sqrt() + Self::EPS);
    }

    fn state(&self) -> [f64; 4] {
        [self.raw, self.m, self.v, self.t]
    }

    fn set_state(&mut self, s: &[f64]) {
        (self.raw, self.m, self.v, self.t) = (s[0], s[1], s[2], s[3]);
    }
}

/// QRL's state: the dataset's transitions and the multiplier.
pub struct QrlRun {
    /// Dataset rows `r` whose next row `r + 1` is the same trajectory's next state.
    starts: Vec<usize>,
    config: QrlConfig,
    distance: Distance,
    multiplier: DualMultiplier,
    state: [f64; 4],
}

impl QrlRun {
    /// Index the one-step transitions of `dataset`.
    pub fn new(dataset: &Dataset, distance: Distance, config: QrlConfig) -> Result<Self> {
        config.validate()?;
        let mut starts = Vec::with_capacity(dataset.n_transitions());
        for k in 0..dataset.n_trajectories() {
            let rows = dataset.rows(k);
            starts.extend(rows.start..rows.end - 1);
        }
        if starts.is_empty() {
            return Err(MadError::input(
                "the dataset",
                "has no transitions to train on (every trajectory needs at least one)",
            ));
        }
        let multiplier = DualMultiplier::new(config.initial_multiplier, config.multiplier_lr);
        Ok(QrlRun {
            starts,
            config,
            distance,
            state: multiplier.state(),
            multiplier,
        })
    }
}

impl ObjectiveRun for QrlRun {
    fn sample(&mut self, rng: &mut Rng, batch_size: usize, batch: &mut Batch) {
        batch.clear();
        for _ in 0..batch_size {
            let r = self.starts[rng.random_range(0..self.starts.len())];
            batch.from.push(r);
            batch.to.push(r + 1);
            batch.target.push(1.0);
            batch.weight.push(1.0);
        }
    }

    fn loss(
        &self,
        phi: &Matrix<f32>,
        _bootstrap: Option<&Matrix<f32>>,
        _pairs: PairEntries<'_>,
        dist: &mut [f32],
        grad: &mut Matrix<f32>,
    ) -> Sums {
        let lambda = self.multiplier.value() as f32;
        let v = qrl_loss(phi, self.distance, lambda, &self.config, dist, grad);
        Sums {
            objective: f64::from(v.push),
            penalty: f64::from(v.penalty),
            violations: v.violations as f64,
            constraint: f64::from(v.constraint),
        }
    }

    fn update(&mut self, batch: &Batch, _dist: &[f32], sums: &Sums) {
        // Dual ascent on λ from this batch's mean squared violation.
        self.multiplier
            .ascend(sums.constraint / batch.len() as f64, self.config.tolerance);
        self.state = self.multiplier.state();
    }

    fn multiplier(&self) -> Option<f64> {
        Some(self.multiplier.value())
    }

    fn buffers(&self) -> Vec<(&'static str, TensorRef<'_>)> {
        vec![("multiplier", TensorRef::F64(&self.state))]
    }

    fn restore(&mut self, saved: &mut SavedCheckpoint) -> Result<()> {
        let s = saved.take_f64("multiplier", 4)?;
        self.multiplier.set_state(&s);
        self.state = self.multiplier.state();
        Ok(())
    }

    fn n_pairs(&self) -> u64 {
        self.starts.len() as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_multiplier_rises_while_violated_and_falls_when_slack() {
        let mut up = DualMultiplier::new(0.01, 1e-2);
        assert!((up.value() - 0.01).abs() < 1e-12);
        let mut down = up;
        for _ in 0..100 {
            up.ascend(0.5, 0.05);
            down.ascend(0.0, 0.05);
        }
        assert!(up.value() > 0.02, "{}", up.value());
        assert!(
            down.value() < 0.01 && down.value() > 0.0,
            "{}",
            down.value()
        );
    }
}
