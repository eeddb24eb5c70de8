//! Exact and similarity solutions.

pub mod collapse;
pub mod euler_grid;
pub mod riemann;
pub mod rt_mode;
pub mod sedov;
pub mod shear_mode;
