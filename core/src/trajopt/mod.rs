//! The CGPS trajectory optimization iteration (Algorithm 2 of Section 3.1).
//!
//! | file | what it holds |
//! |---|---|
//! | [`backward`] | the mean backward pass, Eq. 3–5, in perturbation coordinates |
//! | [`eq8`] | the closed-form solution of the covariance equation, Eq. 8 |
//! | [`dense`] | allocation-free small dense kernels the passes share |

pub mod backward;
pub mod dense;
pub mod eq8;
