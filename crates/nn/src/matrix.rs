//! Row-major matrices and the one place that calls the GEMM crate.

use super::scalar::Scalar;

/// A dense row-major matrix: element `(r, c)` is `data[r * cols + c]`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Matrix<T> {
    rows: usize,
    cols: usize,
    data: Vec<T>,
}

impl<T: Scalar> Matrix<T> {
    /// A `rows × cols` matrix of zeros.
    pub fn zeros(rows: usize, cols: usize) -> Self {
        Matrix {
            rows,
            cols,
            data: vec![T::zero(); rows * cols],
        }
    }

    /// Wrap row-major data.
    ///
    /// # Panics
    /// If `data.len() != rows * cols` (a bug in the caller).
    pub fn from_vec(rows: usize, cols: usize, data: Vec<T>) -> Self {
        assert_eq!(data.len(), rows * cols, "matrix data has the wrong length");
        Matrix { rows, cols, data }
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// The data, row-major.
    pub fn as_slice(&self) -> &[T] {
        &self.data
    }

    /// The data, row-major, mutably.
    pub fn as_mut_slice(&mut self) -> &mut [T] {
        &mut self.data
    }

    /// Row `r`.
    pub fn row(&self, r: usize) -> &[T] {
        &self.data[r * self.cols..(r + 1) * self.cols]
    }

    /// Row `r`, mutably.
    pub fn row_mut(&mut self, r: usize) -> &mut [T] {
        &mut self.data[r * self.cols..(r + 1) * self.cols]
    }

    /// Change the shape, reusing the allocation (contents are unspecified afterwards).
    /// Allocates only when the matrix grows beyond any size it had before.
    pub fn reshape(&mut self, rows: usize, cols: usize) {
        self.rows = rows;
        self.cols = cols;
        self.data.resize(rows * cols, T::zero());
    }

    /// Copy `other` into `self`, reshaping as needed.
    pub fn copy_from(&mut self, other: &Matrix<T>) {
        self.reshape(other.rows, other.cols);
        self.data.copy_from_slice(&other.data);
    }
}

/// A strided view of a matrix operand: element `(i, j)` is `data[i * row_stride + j * col_stride]`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct View<'a, T> {
    pub data: &'a [T],
    pub row_stride: usize,
    pub col_stride: usize,
}

impl<'a, T> View<'a, T> {
    /// A row-major `rows × cols` operand (`cols` is the row stride).
    pub fn rows(data: &'a [T], cols: usize) -> Self {
        View {
            data,
            row_stride: cols,
            col_stride: 1,
        }
    }

    /// The transpose of a row-major matrix with `cols` columns.
    pub fn transposed(data: &'a [T], cols: usize) -> Self {
        View {
            data,
            row_stride: 1,
            col_stride: cols,
        }
    }

    fn max_index(&self, rows: usize, cols: usize) -> usize {
        (rows - 1) * self.row_stride + (cols - 1) * self.col_stride
    }
}

/// `dst[m × n] (+)= lhs[m × k] · rhs[k × n]`, `dst` row-major with row stride `dst_stride`.
/// With `accumulate` the product is added to `dst`, otherwise it overwrites it.
///
/// # Panics
/// If any operand is too short for its shape and strides (a bug in the engine).
#[allow(clippy::too_many_arguments)] // a BLAS-shaped call: sizes, three operands
pub(crate) fn gemm<T: Scalar>(
    m: usize,
    n: usize,
    k: usize,
    dst: &mut [T],
    dst_stride: usize,
    accumulate: bool,
    lhs: View<'_, T>,
    rhs: View<'_, T>,
) {
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            for r in 0..m {
                dst[r * dst_stride..r * dst_stride + n].fill(T::zero());
            }
        }
        return;
    }
    assert!(
        dst.len() > (m - 1) * dst_stride + (n - 1),
        "gemm: dst too short"
    );
    assert!(lhs.data.len() > lhs.max_index(m, k), "gemm: lhs too short");
    assert!(rhs.data.len() > rhs.max_index(k, n), "gemm: rhs too short");
    // The strides are below the slice lengths (asserted above), so they fit in isize.
    let s = |x: usize| x as isize;
    // SAFETY: the asserts above guarantee that every index gemm touches,
    // (i·row_stride + j·col_stride) for i < rows and j < cols of each operand, lies inside
    // the corresponding slice; `dst` is borrowed mutably and cannot alias `lhs` or `rhs`.
    #[allow(unsafe_code)]
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            s(dst_stride),
            accumulate,
            lhs.data.as_ptr(),
            s(lhs.col_stride),
            s(lhs.row_stride),
            rhs.data.as_ptr(),
            s(rhs.col_stride),
            s(rhs.row_stride),
            T::one(),
            T::one(),
            false,
            false,
            false,
            // One thread per product: training parallelizes over the batch instead
            // (`DataParallel`), with thread counts passed by the caller, never global.
            gemm::Parallelism::None,
        );
    }
}
