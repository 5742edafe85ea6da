//! Dense linear algebra for the small matrices of the passes, in preallocated buffers.
//!
//! The backward passes call these once or several times per time step on m×m (m ≈ 6) and m×n
//! matrices. nalgebra's decompositions take their input by value and allocate their results,
//! which would allocate on every time step; these kernels write into buffers owned by a pass
//! workspace instead. They are plain loops, so their results are bitwise reproducible.
//!
//! | file | what it holds |
//! |---|---|
//! | `cholesky.rs` | A = L Lᵀ, and the solves, inverses and log-determinants from L |
//! | `products.rs` | `out = alpha a b + beta out` for small and n×n-sized matrices |
//! | `elementwise.rs` | symmetrization, diagonal shifts, differences, u·diag(d)·uᵀ, tr(a b) |
//! | `jacobi.rs` | the symmetric eigendecomposition by Jacobi rotations |
//! | `specialize.rs` | the kernels' dimension specialization (runtime n → constant N) |

mod cholesky;
mod elementwise;
mod jacobi;
mod products;
mod specialize;
#[cfg(test)]
pub(crate) mod test_matrices;

pub use cholesky::{
    cholesky_into, cholesky_inverse_into, cholesky_log_det, cholesky_solve_in_place,
    cholesky_solve_vec_in_place, lower_inverse_into,
};
pub use elementwise::{
    add_diagonal, add_with_transpose, max_abs_diff, scaled_outer_into, symmetrize, trace_of_product,
};
pub use jacobi::jacobi_eigen;
pub use products::{gemm_into, gemm_small, mul_small_into, tr_mul_small_into};
