//! What users run, one module per command family; each drives the engines through
//! [`run`].
//!
//! - [`run`]: one run of either method from a scenario to its result files (with an MCAP log
//!   if asked: [`run::record`]);
//! - [`replay`]: reading a log back, verifying it by re-simulation, exporting from it and
//!   resuming the run it holds;
//! - [`sweep`]: many runs from one base scenario, replicas and ramps, resumable;
//! - [`ignition`]: first passages between the quenched and ignited states, and the search for
//!   critical points;
//! - [`figures`]: the paper's figures from sweep results;
//! - [`validate`]: the long validations (DSMC against MD, error bars against seed scatter);
//! - [`signals`]: stopping cleanly on Ctrl-C and the other stop signals;
//! - [`slurm`]: batch scripts that run a sweep's shares as a Slurm job array;
//! - [`pool`]: the thread pools that run many runs at once.

pub mod figures;
pub mod ignition;
pub mod pool;
pub mod replay;
pub mod run;
pub mod signals;
pub mod slurm;
pub mod sweep;
pub mod validate;
