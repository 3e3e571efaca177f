//! shearbox: exact event-driven simulation of dilute gas–solid suspensions in simple shear
//! (Tsao & Koch, J. Fluid Mech. 1995). Physics reference: `docs/physics.md`; architecture:
//! `docs/design.md`.
//!
//! The layers, each using only those above it in this list:
//! - [`physics`]: the model itself, shared by both methods: units, exact free flight, the
//!   collision rule, the sliding-brick box, initial states;
//! - [`measure`]: what is measured of a run and how well: the exact flight integrals of the
//!   stress, velocity distributions, moments and their error bars;
//! - [`theory`]: the paper's moment theory, printed and re-derived, to compare with;
//! - [`md`] and [`dsmc`]: the two methods: exact event-driven molecular dynamics (after
//!   DynamO's split into interactions, globals and the calendar), and homogeneous direct
//!   simulation Monte Carlo;
//! - [`scenario`]: the input: one run's parameters, read and checked;
//! - [`io`]: files: atomic result sets, the MCAP log format, plots;
//! - [`app`]: what users run: one run, sweeps, first passages and critical points, figures,
//!   validations, replay and resume of logs.
//!
//! # Example
//!
//! Read a scenario, run it, and read its summary (a smaller and shorter run than the shipped
//! `scenarios/quickstart.ron`):
//!
//! ```
//! use shearbox::app::run::{self, Control};
//! use shearbox::scenario::Scenario;
//!
//! let text = "(method: MD, particles: 100, volume_fraction: 0.01, shear_rate: 1.0,
//!              drag_time: Some(10.0), initial_temperature: 3000.0, seed: 1,
//!              warmup: 0.0, measure: 2.0)";
//! let sc = Scenario::from_ron_str(text, "example").unwrap();
//! sc.validate().unwrap();
//! let outcome = run::execute(&sc, &Control::default()).unwrap();
//! let t = outcome.summary["temperature"].as_f64().unwrap();
//! let t_err = outcome.summary["temperature_stderr"].as_f64().unwrap();
//! assert!(t > 0.0 && t_err > 0.0);
//! ```

#![warn(missing_docs)]

pub mod app;
pub mod dsmc;
pub mod io;
pub mod md;
pub mod measure;
pub mod physics;
pub mod scenario;
pub mod theory;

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

/// Ask for the cache line holding `x`: a hint that changes no value, for reads known to come
/// later than the memory could deliver them.
#[inline(always)]
pub(crate) fn prefetch<T>(x: &T) {
    hint_line((x as *const T).cast::<i8>());
}

/// [`prefetch`] of every line `x` spans: a value larger than its alignment may straddle two.
#[inline(always)]
pub(crate) fn prefetch_whole<T>(x: &T) {
    let first = (x as *const T).cast::<i8>();
    hint_line(first);
    hint_line(first.wrapping_add(std::mem::size_of::<T>() - 1));
}

/// The prefetch of the line holding the byte at `at`.
#[inline(always)]
fn hint_line(at: *const i8) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch reads nothing into the program and cannot fault, whatever the address.
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(at);
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = at;
}
