//! Files: what shearbox writes and reads, and nothing of how runs are driven.
//!
//! - [`output`]: result sets written atomically into a locked folder, and the file utilities
//!   every command shares;
//! - [`input`]: reading the RON input files that hold a base scenario (sweeps, protocols);
//! - [`log`]: the MCAP trajectory log format, its writer and its reader;
//! - [`plot`]: PNG and SVG figures with plotters.

pub mod input;
pub mod log;
pub mod output;
pub mod plot;
