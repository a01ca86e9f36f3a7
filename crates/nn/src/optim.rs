//! Adam and AdamW exactly as `torch.optim` computes them (single-tensor path), gradient
//! clipping by global norm (`clip_grad_norm_`), and the Polyak (soft) target update.
//!
//! The update, per element, at step t (from 1):
//! ```text
//! AdamW, wd ≠ 0:  p ← p·(1 − lr·wd)            (decoupled, before the moments)
//! Adam,  wd ≠ 0:  g ← g + wd·p                 (coupled L2)
//! m ← m + (1 − β1)(g − m)                      (torch's lerp)
//! v ← β2·v + (1 − β2)·g·g
//! v_max ← max(v_max, v), used instead of v     (amsgrad only)
//! p ← p − (lr / (1 − β1^t)) · m / (√v / √(1 − β2^t) + ε)
//! ```
//! Scalars are computed in f64 and cast to the element type, as torch does.

use super::error::NnError;
use super::param::{ParamGroup, Parameters};
use super::scalar::Scalar;
use serde::{Deserialize, Serialize};

/// Adam with coupled L2, or AdamW with decoupled weight decay.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AdamKind {
    /// Kingma & Ba (2015); weight decay is added to the gradient.
    Adam,
    /// Loshchilov & Hutter (2019); weight decay shrinks the parameters directly.
    AdamW,
}

/// Settings of [`Adam`] (defaults: none here; each caller cites its own).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdamConfig {
    /// Adam or AdamW.
    pub kind: AdamKind,
    /// Learning rate.
    pub lr: f64,
    /// β1, β2.
    pub betas: (f64, f64),
    /// ε, added after the bias correction.
    pub eps: f64,
    /// Weight decay (coupled for Adam, decoupled for AdamW).
    pub weight_decay: f64,
    /// Use the running maximum of v (Reddi et al. 2018).
    pub amsgrad: bool,
}

impl AdamConfig {
    /// Check the settings, naming what is wrong.
    pub fn validate(&self) -> Result<(), NnError> {
        let (b1, b2) = self.betas;
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(NnError::setting(
                "lr",
                format!("the learning rate must be positive, got {}", self.lr),
            ));
        }
        if !((0.0..1.0).contains(&b1) && (0.0..1.0).contains(&b2)) {
            return Err(NnError::setting(
                "betas",
                format!("must lie in [0, 1), got ({b1}, {b2})"),
            ));
        }
        if !(self.eps.is_finite() && self.eps >= 0.0) {
            return Err(NnError::setting(
                "eps",
                format!("must be non-negative, got {}", self.eps),
            ));
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return Err(NnError::setting(
                "weight_decay",
                format!("must be non-negative, got {}", self.weight_decay),
            ));
        }
        Ok(())
    }
}

/// Adam/AdamW state for one network (its groups, in order).
#[derive(Debug, Clone)]
pub struct Adam<T> {
    config: AdamConfig,
    step: u64,
    exp_avg: Vec<Vec<T>>,
    exp_avg_sq: Vec<Vec<T>>,
    max_exp_avg_sq: Vec<Vec<T>>,
}

/// The optimizer's moments, for checkpoints and conformance checks.
#[derive(Debug, Clone, PartialEq)]
pub struct AdamState<T> {
    /// Steps taken.
    pub step: u64,
    /// First moments, per group.
    pub exp_avg: Vec<Vec<T>>,
    /// Second moments, per group.
    pub exp_avg_sq: Vec<Vec<T>>,
    /// Running maxima of the second moments (empty without amsgrad).
    pub max_exp_avg_sq: Vec<Vec<T>>,
}

impl<T: Scalar> Adam<T> {
    /// A fresh optimizer (moments at zero).
    ///
    /// # Panics
    /// On an invalid config (validate user configs first).
    pub fn new(config: AdamConfig) -> Self {
        config.validate().expect("invalid AdamConfig");
        Adam {
            config,
            step: 0,
            exp_avg: Vec::new(),
            exp_avg_sq: Vec::new(),
            max_exp_avg_sq: Vec::new(),
        }
    }

    /// The settings.
    pub fn config(&self) -> &AdamConfig {
        &self.config
    }

    /// One update of every parameter of `net` from its gradients.
    pub fn step(&mut self, net: &mut impl Parameters<T>) {
        self.step_groups(&mut net.groups_mut());
    }

    /// One update over explicit groups.
    pub fn step_groups(&mut self, groups: &mut [ParamGroup<'_, T>]) {
        if self.exp_avg.is_empty() {
            let zeros = |g: &ParamGroup<'_, T>| vec![T::zero(); g.params.len()];
            self.exp_avg = groups.iter().map(zeros).collect();
            self.exp_avg_sq = groups.iter().map(zeros).collect();
            if self.config.amsgrad {
                self.max_exp_avg_sq = groups.iter().map(zeros).collect();
            }
        }
        assert_eq!(
            groups.len(),
            self.exp_avg.len(),
            "Adam: the set of groups changed"
        );
        self.step += 1;
        let c = self.config;
        let (b1, b2) = c.betas;
        let t = self.step as i32;
        let bias_correction1 = 1.0 - b1.powi(t);
        let bias_correction2 = 1.0 - b2.powi(t);
        let step_size = T::of(c.lr / bias_correction1);
        let bc2_sqrt = T::of(bias_correction2.sqrt());
        let decay = T::of(1.0 - c.lr * c.weight_decay);
        let wd = T::of(c.weight_decay);
        let one_minus_b1 = T::of(1.0 - b1);
        let (b2t, one_minus_b2) = (T::of(b2), T::of(1.0 - b2));
        let eps = T::of(c.eps);
        let scalars = AdamScalars {
            step_size,
            bc2_sqrt,
            one_minus_b1,
            b2: b2t,
            one_minus_b2,
            eps,
        };
        // Adam's coupled L2 enters the gradient the moments see (out of place, as torch
        // does: the caller's gradient buffer is left as it is).
        let l2 = (c.kind == AdamKind::Adam && c.weight_decay != 0.0).then_some(wd);
        let decoupled = c.kind == AdamKind::AdamW && c.weight_decay != 0.0;
        for (gi, group) in groups.iter_mut().enumerate() {
            assert_eq!(
                group.params.len(),
                self.exp_avg[gi].len(),
                "Adam: a group changed size"
            );
            if decoupled {
                group.params.iter_mut().for_each(|x| *x = *x * decay);
            }
            adam_update(
                group.params,
                group.grads,
                &mut self.exp_avg[gi],
                &mut self.exp_avg_sq[gi],
                self.max_exp_avg_sq.get_mut(gi).map(Vec::as_mut_slice),
                scalars,
                l2,
            );
        }
    }

    /// The moments (for checkpoints and tests).
    pub fn state(&self) -> AdamState<T> {
        AdamState {
            step: self.step,
            exp_avg: self.exp_avg.clone(),
            exp_avg_sq: self.exp_avg_sq.clone(),
            max_exp_avg_sq: self.max_exp_avg_sq.clone(),
        }
    }

    /// Restore moments saved by [`Adam::state`] (resuming a run).
    pub fn set_state(&mut self, state: AdamState<T>) {
        self.step = state.step;
        self.exp_avg = state.exp_avg;
        self.exp_avg_sq = state.exp_avg_sq;
        self.max_exp_avg_sq = state.max_exp_avg_sq;
    }
}

/// The per-step scalars of the update, already cast to the element type.
#[derive(Debug, Clone, Copy)]
struct AdamScalars<T> {
    step_size: T,
    bc2_sqrt: T,
    one_minus_b1: T,
    b2: T,
    one_minus_b2: T,
    eps: T,
}

/// The moment and parameter update over one buffer, in loops without per-element
/// branches so that they vectorize. `l2` is Adam's coupled weight decay.
fn adam_update<T: Scalar>(
    p: &mut [T],
    g: &[T],
    m: &mut [T],
    v: &mut [T],
    vmax: Option<&mut [T]>,
    s: AdamScalars<T>,
    l2: Option<T>,
) {
    let n = p.len();
    let (p, g, m, v) = (&mut p[..n], &g[..n], &mut m[..n], &mut v[..n]);
    for j in 0..n {
        let gj = match l2 {
            Some(wd) => g[j] + wd * p[j],
            None => g[j],
        };
        m[j] = m[j] + s.one_minus_b1 * (gj - m[j]);
        v[j] = v[j] * s.b2 + s.one_minus_b2 * gj * gj;
    }
    let second: &[T] = match vmax {
        Some(vmax) => {
            let vmax = &mut vmax[..n];
            for j in 0..n {
                vmax[j] = vmax[j].max(v[j]);
            }
            vmax
        }
        None => v,
    };
    for j in 0..n {
        let denom = second[j].sqrt() / s.bc2_sqrt + s.eps;
        p[j] = p[j] - s.step_size * (m[j] / denom);
    }
}

/// Scale the gradients of `groups` so that their global L2 norm is at most `max_norm`, as
/// `torch.nn.utils.clip_grad_norm_`: `coef = min(max_norm / (norm + 1e-6), 1)`, each
/// gradient multiplied by `coef`. Returns the norm before clipping.
pub fn clip_grad_norm<T: Scalar>(groups: &mut [ParamGroup<'_, T>], max_norm: f64) -> T {
    let total = groups
        .iter()
        .flat_map(|g| g.grads.iter())
        .map(|&x| x * x)
        .sum::<T>()
        .sqrt();
    let coef = (T::of(max_norm) / (total + T::of(1e-6))).min(T::one());
    for g in groups.iter_mut() {
        g.grads.iter_mut().for_each(|x| *x = *x * coef);
    }
    total
}

/// Polyak (soft) target update `target ← τ·online + (1 − τ)·target`.
pub fn polyak_update<T: Scalar>(target: &mut [T], online: &[T], tau: f64) {
    assert_eq!(target.len(), online.len(), "polyak_update: sizes differ");
    let (tau, keep) = (T::of(tau), T::of(1.0 - tau));
    for (t, &o) in target.iter_mut().zip(online) {
        *t = tau * o + keep * *t;
    }
}

/// [`polyak_update`] over every parameter buffer of two networks of the same shape.
pub fn soft_update<T: Scalar, N: Parameters<T>>(target: &mut N, online: &N, tau: f64) {
    let online = online.param_buffers();
    let mut groups = target.groups_mut();
    assert_eq!(groups.len(), online.len(), "soft_update: networks differ");
    for (g, o) in groups.iter_mut().zip(online) {
        polyak_update(g.params, o, tau);
    }
}
