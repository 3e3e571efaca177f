//! The command line's spellings of the library's enumerated options. The library's types stay
//! free of clap; each is mirrored here and converted where the command runs.

use clap::ValueEnum;
use shearbox::app::replay::{Resimulate, export};
use shearbox::scenario::Compress;
use shearbox::theory::table::TableKind;

/// An enum of the command line, with the same variants as the library's `$lib`.
macro_rules! mirror {
    ($(#[$m:meta])* $name:ident => $lib:ty { $($(#[$vm:meta])* $v:ident),+ $(,)? }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
        pub enum $name { $($(#[$vm])* $v),+ }

        impl From<$name> for $lib {
            fn from(choice: $name) -> Self {
                match choice { $($name::$v => <$lib>::$v),+ }
            }
        }
    };
}

mirror! {
    /// Chunk compression of a log (`--mcap-compression`).
    CompressArg => Compress {
        /// zstd, level 1.
        Zstd,
        /// lz4 (faster, larger).
        Lz4,
        /// Uncompressed chunks.
        None,
    }
}

mirror! {
    /// Which segments a replay re-simulates (`replay --resimulate`).
    ResimulateArg => Resimulate {
        /// The first, the last and every 10th segment (about a tenth of the run's cost).
        Sample,
        /// Every segment, on every core (about the run's cost, divided by the cores).
        All,
        /// None: only the checks of the log against itself (what --quick does).
        None,
    }
}

mirror! {
    /// Formats of exported frames (`replay --format`).
    FormatArg => export::Format {
        /// One row per particle and state: t,particle,x,y,z,cx,cy,cz.
        Csv,
        /// XYZ frames: the particle count, a comment line with the time and box side, then
        /// "P x y z" per particle.
        Xyz,
    }
}

mirror! {
    /// Which table (`shearbox theory KIND`).
    TableArg => TableKind {
        /// Ignited state, linear drag (section 3): St, Theta, T, N1, N2, the stresses.
        Ignited,
        /// Quenched state (section 4): the stresses and tau_c.
        Quenched,
        /// Positive roots of the quartic (5.5).
        Roots,
        /// Critical points of the quartic over `phi` (5.13): St_c1 and St_c2.
        Critical,
        /// Ignited state with nonlinear drag (6.2), section 6.
        Nonlinear,
        /// Growth rate of a hot minority in the quenched state (the Boltzmann equation
        /// linearized about a cold bath, by Monte Carlo).
        Growth,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_is_named_in_errors_as_on_the_command_line() {
        for &kind in TableArg::value_variants() {
            let value = kind.to_possible_value().expect("every kind is a value");
            assert_eq!(value.get_name(), TableKind::from(kind).name());
        }
    }

    #[test]
    fn every_compression_reads_back_from_a_scenario_as_on_the_command_line() {
        for &c in CompressArg::value_variants() {
            let name = c
                .to_possible_value()
                .expect("a value")
                .get_name()
                .to_owned();
            let ron = match name.as_str() {
                "zstd" => "Zstd",
                "lz4" => "Lz4",
                _ => "None",
            };
            let parsed: Compress = ron::from_str(ron).expect("a scenario spelling");
            assert_eq!(parsed, Compress::from(c), "{name}");
        }
    }
}
