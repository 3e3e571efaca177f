//! What is done with a log after its run (docs/log-format.md): reading it back and verifying
//! it ([`verify`]: checks against itself, `checks`, and a re-simulation segment by segment,
//! [`segments`] on the threads of `pipeline`, that must reproduce the logged states and
//! collisions bit for bit), exporting from it ([`export`]), and continuing the run it holds
//! ([`resume`]).

mod checks;
pub mod export;
mod pipeline;
pub mod resume;
pub mod segments;
pub mod verify;

pub use checks::CONTACT_TOLERANCE;
pub use resume::{Checkpoint, resume_run};
pub use segments::{Reproduced, Resimulate};
pub use verify::{Replay, ReplayOptions, replay};
