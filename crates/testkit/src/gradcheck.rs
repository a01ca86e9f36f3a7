//! Finite-difference gradient checks in f64 (central differences).

use mad_nn::{Matrix, Rng};
use rand::Rng as _;

/// The step of the central differences.
pub const EPS: f64 = 1e-6;

/// A `rows × cols` matrix of values uniform in [−1.5, 1.5).
pub fn random_matrix(rows: usize, cols: usize, rng: &mut Rng) -> Matrix<f64> {
    Matrix::from_vec(
        rows,
        cols,
        (0..rows * cols)
            .map(|_| rng.random_range(-1.5..1.5))
            .collect(),
    )
}

/// Assert an analytic derivative matches its finite difference (1e-6 + 1e-5·|numeric|).
#[track_caller]
pub fn assert_close(what: &str, analytic: f64, numeric: f64) {
    let err = (analytic - numeric).abs();
    assert!(
        err <= 1e-6 + 1e-5 * numeric.abs(),
        "{what}: analytic {analytic:e}, finite difference {numeric:e}"
    );
}

/// Check ∂loss/∂input of a matrix-input loss `f(x, grad) -> loss` by finite differences.
pub fn check_loss(what: &str, x: &Matrix<f64>, f: impl Fn(&Matrix<f64>, &mut Matrix<f64>) -> f64) {
    let mut grad = Matrix::zeros(0, 0);
    f(x, &mut grad);
    let mut scratch = Matrix::zeros(0, 0);
    for i in 0..x.as_slice().len() {
        let mut xp = x.clone();
        xp.as_mut_slice()[i] += EPS;
        let mut xm = x.clone();
        xm.as_mut_slice()[i] -= EPS;
        let numeric = (f(&xp, &mut scratch) - f(&xm, &mut scratch)) / (2.0 * EPS);
        assert_close(&format!("{what} input {i}"), grad.as_slice()[i], numeric);
    }
}
