//! shearbox: exact event-driven simulation of dilute gas–solid suspensions in simple shear
//! (Tsao & Koch, J. Fluid Mech. 1995). Physics reference: `docs/physics.md`.
//!
//! Architecture, after DynamO's split of an event-driven engine:
//! - free flight and its exact integrals: [`trajectory`], [`observe`]; velocity distributions:
//!   [`marginal`];
//! - interactions: [`screen`] (which pairs may touch), [`predict`] (when two spheres touch, via
//!   [`root`]) and [`collision`] (what happens then);
//! - globals: [`boundary`] (sliding-brick images) and [`cells`] (neighbourhoods and transits);
//! - the loop: [`scheduler`] (the calendar) and [`md`] (events in time order);
//! - the other method: [`dsmc`] (homogeneous direct simulation Monte Carlo, sharing the free
//!   flight, the collision rule and the observer with MD);
//! - around it: [`scenario`] (input), [`init`] (initial states), [`run`] (driving a run and its
//!   results), [`stats`] (error bars), [`audit`] (independent overlap checks with parry),
//!   [`log`] (MCAP trajectory logs and their verified replay);
//! - beside it: [`theory`] (the paper's moment theory, printed and re-derived, to plot against),
//!   [`sweep`] (many runs from one base scenario), [`ignition`] (first passages between the
//!   states and the critical points), [`plot`] and [`figures`] (the paper's figures).

#![warn(missing_docs)]

pub mod audit;
pub mod boundary;
pub mod cells;
pub mod collision;
pub mod dsmc;
pub mod figures;
pub mod ignition;
pub mod init;
pub mod log;
pub mod marginal;
pub mod md;
pub mod observe;
pub mod output;
pub mod plot;
pub mod predict;
pub mod report;
pub mod root;
pub mod run;
pub mod scenario;
pub mod scheduler;
pub mod screen;
pub mod signals;
pub mod stats;
pub mod sweep;
pub mod theory;
pub mod trajectory;
pub mod validate;

/// The vector type of the engine.
pub type Vec3 = nalgebra::Vector3<f64>;

/// The smaller of two numbers that are never NaN (times, windows, bounds): one `minsd`, where
/// `f64::min` adds the instructions that make a NaN lose, in loops run per candidate pair.
#[inline(always)]
pub(crate) fn min_num(a: f64, b: f64) -> f64 {
    if a < b { a } else { b }
}

/// The larger of two numbers that are never NaN (see [`min_num`]).
#[inline(always)]
pub(crate) fn max_num(a: f64, b: f64) -> f64 {
    if a > b { a } else { b }
}
