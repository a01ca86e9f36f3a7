//! ρ's held-out prediction errors: one step, and an open-loop rollout of
//! [`DynamicsConfig::eval_horizon`](super::DynamicsConfig::eval_horizon) steps.

use super::actions::action_inputs;
use super::model::add_residual;
use crate::data::Dataset;
use crate::nn::{BranchNet, Matrix};

/// Mean squared error per latent dimension of one-step predictions on `rows`, and of
/// `horizon`-step open-loop rollouts from the rows where the trajectory is long enough
/// (at most 2 000 of each, in a fixed order). The network reads the dataset's own actions
/// (one-hot or raw), so raw models are measured on the actions taken, not on candidates.
pub(super) fn held_out_errors(
    dataset: &Dataset,
    codes: &Matrix<f32>,
    rows: &[usize],
    net: &mut BranchNet<f32>,
    residual: bool,
    horizon: usize,
) -> (Option<f64>, Option<f64>) {
    if rows.is_empty() {
        return (None, None);
    }
    let d = codes.cols();
    let action_width = net.right.config().sizes[0];
    let take: Vec<usize> = rows
        .iter()
        .step_by(rows.len().div_ceil(2000))
        .copied()
        .collect();
    let gather = |rs: &[usize]| {
        let mut m = Matrix::zeros(rs.len(), d);
        for (j, &r) in rs.iter().enumerate() {
            m.row_mut(j).copy_from_slice(codes.row(r));
        }
        m
    };
    let mse_rows = |pred: &Matrix<f32>, rs: &[usize], offset: usize| -> f64 {
        let mut s = 0.0;
        for (j, &r) in rs.iter().enumerate() {
            for (p, t) in pred.row(j).iter().zip(codes.row(r + offset)) {
                s += f64::from(p - t).powi(2);
            }
        }
        s / (rs.len() * d) as f64
    };
    // ρ's next embeddings of `z` under the actions of dataset rows `rs`.
    let mut predict = |z: &Matrix<f32>, rs: &[usize]| {
        let a = action_inputs(dataset.actions(), rs, action_width);
        let mut next = net.forward(z, &a).clone();
        if residual {
            add_residual(&mut next, z);
        }
        next
    };
    let one = mse_rows(&predict(&gather(&take), &take), &take, 1);
    // Rows whose trajectory has `horizon` more transitions.
    let end_of = |r: usize| {
        let k = dataset.ends().partition_point(|&e| e <= r);
        dataset.ends()[k] - 1
    };
    let starts: Vec<usize> = take
        .iter()
        .copied()
        .filter(|&r| r + horizon <= end_of(r))
        .collect();
    if starts.is_empty() {
        return (Some(one), None);
    }
    let mut z = gather(&starts);
    for h in 0..horizon {
        let rows_h: Vec<usize> = starts.iter().map(|&r| r + h).collect();
        z = predict(&z, &rows_h);
    }
    (Some(one), Some(mse_rows(&z, &starts, horizon)))
}
