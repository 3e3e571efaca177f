//! The model shared by both methods (docs/physics.md §1–4): smooth hard spheres of radius
//! [`RADIUS`] in a simple shear flow `u = gamma y e_x` with Stokes drag.
//!
//! - [`trajectory`]: the exact ballistic-plus-Stokes free flight and its integrals;
//! - [`collision`]: the collision rule with restitution;
//! - [`boundary`]: the sliding-brick (Lees–Edwards) periodic images;
//! - [`init`]: initial states (non-overlapping positions, Maxwellian velocities).

pub mod boundary;
pub mod collision;
pub mod init;
pub mod trajectory;

/// Particle radius: the unit of length.
pub const RADIUS: f64 = 1.0;
