//! What is measured of a run, and how well (docs/physics.md §5 and §10).
//!
//! - [`observe`]: the exact integrals of the kinetic and collisional stress over free flights and
//!   collisions, collected in time bins, and the energy identity;
//! - [`marginal`]: marginal velocity distributions;
//! - [`report`]: bins reduced to moments (temperature, viscosity, normal stress differences) with
//!   their error bars;
//! - [`stats`]: the error-bar estimators (block averages, autocorrelation times, calibration).

pub mod fit;
pub mod marginal;
pub mod observe;
pub mod report;
pub mod stats;
