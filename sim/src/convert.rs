//! The one place where rapier's glam vectors meet nalgebra.
//!
//! rapier 0.36 speaks glam (`DVec2`) for poses and velocities but nalgebra (`DVector`,
//! `DMatrix`) for multibody generalized coordinates and Jacobians; the rest of the project uses
//! nalgebra only. Every conversion goes through these functions so the boundary stays visible.

use nalgebra::{DVector, Vector2};
use rapier2d_f64::prelude::Vector;

/// glam → nalgebra.
pub fn to_na(v: Vector) -> Vector2<f64> {
    Vector2::new(v.x, v.y)
}

/// nalgebra → glam.
pub fn to_glam(v: Vector2<f64>) -> Vector {
    Vector::new(v.x, v.y)
}

/// `[x, y]` → glam.
pub fn glam(xy: [f64; 2]) -> Vector {
    Vector::new(xy[0], xy[1])
}

/// A state or action slice as an owned nalgebra vector.
pub fn dvector(values: &[f64]) -> DVector<f64> {
    DVector::from_column_slice(values)
}
