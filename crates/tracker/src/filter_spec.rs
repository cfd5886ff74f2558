//! One name per filter: [`FilterSpec`], the filter and its sampling blocks
//! as the experiments, the Python package and the result files name them
//! (`pf`, `cpf`, `cpf-object`, `cpf-split`, `cpf-limb`, `cpf-coupled`),
//! parsed once.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::config::{BlockKind, FilterKind};

/// A filter and its blocks, by one name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum FilterSpec {
    /// The bootstrap particle filter: one block of every coordinate.
    Pf,
    /// CPF with one block per scalar coordinate (the paper).
    Cpf,
    /// CPF with one block per box (the authors' later tracker); for a
    /// robot, one block per tree.
    CpfObject,
    /// CPF with two blocks per box: translation, then rotation (boxes only).
    CpfSplit,
    /// CPF with one block per limb of a robot (each group of the robot
    /// file: each arm, each hand; robots only).
    CpfLimb,
    /// CPF with one block per coupled group of a robot file (a shoulder's
    /// three axes, a finger's two joints; robots only).
    CpfCoupled,
}

impl FilterSpec {
    /// Every filter, in output order.
    pub const ALL: [FilterSpec; 6] = [
        FilterSpec::Pf,
        FilterSpec::Cpf,
        FilterSpec::CpfObject,
        FilterSpec::CpfSplit,
        FilterSpec::CpfLimb,
        FilterSpec::CpfCoupled,
    ];

    /// The name in flags and files.
    pub fn name(self) -> &'static str {
        match self {
            FilterSpec::Pf => "pf",
            FilterSpec::Cpf => "cpf",
            FilterSpec::CpfObject => "cpf-object",
            FilterSpec::CpfSplit => "cpf-split",
            FilterSpec::CpfLimb => "cpf-limb",
            FilterSpec::CpfCoupled => "cpf-coupled",
        }
    }

    /// The tracker's filter and block settings
    /// ([`crate::track::TrackConfig::filter`] and `blocks`).
    pub fn kinds(self) -> (FilterKind, BlockKind) {
        match self {
            FilterSpec::Pf => (FilterKind::Pf, BlockKind::Coordinate),
            FilterSpec::Cpf => (FilterKind::Cpf, BlockKind::Coordinate),
            FilterSpec::CpfObject => (FilterKind::Cpf, BlockKind::Object),
            FilterSpec::CpfSplit => (FilterKind::Cpf, BlockKind::Split),
            FilterSpec::CpfLimb => (FilterKind::Cpf, BlockKind::Limb),
            FilterSpec::CpfCoupled => (FilterKind::Cpf, BlockKind::Coupled),
        }
    }

    /// The filter named by the tracker's filter and block settings (the PF
    /// whatever its blocks: it has one block).
    pub fn from_kinds(filter: FilterKind, blocks: BlockKind) -> FilterSpec {
        match (filter, blocks) {
            (FilterKind::Pf, _) => FilterSpec::Pf,
            (FilterKind::Cpf, BlockKind::Coordinate) => FilterSpec::Cpf,
            (FilterKind::Cpf, BlockKind::Object) => FilterSpec::CpfObject,
            (FilterKind::Cpf, BlockKind::Split) => FilterSpec::CpfSplit,
            (FilterKind::Cpf, BlockKind::Limb) => FilterSpec::CpfLimb,
            (FilterKind::Cpf, BlockKind::Coupled) => FilterSpec::CpfCoupled,
        }
    }

    /// A stable number per filter, mixed into the seeds of experiment runs.
    pub fn seed_word(self) -> u64 {
        match self {
            FilterSpec::Pf => 1,
            FilterSpec::Cpf => 2,
            FilterSpec::CpfObject => 3,
            FilterSpec::CpfSplit => 4,
            FilterSpec::CpfLimb => 5,
            FilterSpec::CpfCoupled => 6,
        }
    }

    /// The names of `specs`, comma-separated (for messages).
    pub fn names(specs: &[FilterSpec]) -> String {
        specs
            .iter()
            .map(|f| f.name())
            .collect::<Vec<_>>()
            .join(", ")
    }
}

impl fmt::Display for FilterSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A filter name that is none of [`FilterSpec::ALL`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown filter {name:?} (expected one of {})", FilterSpec::names(&FilterSpec::ALL))]
pub struct UnknownFilter {
    /// The name given.
    pub name: String,
}

impl FromStr for FilterSpec {
    type Err = UnknownFilter;

    fn from_str(s: &str) -> Result<FilterSpec, UnknownFilter> {
        FilterSpec::ALL
            .into_iter()
            .find(|f| f.name() == s)
            .ok_or_else(|| UnknownFilter {
                name: s.to_string(),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_names_are_listed() {
        for f in FilterSpec::ALL {
            assert_eq!(f.name().parse::<FilterSpec>(), Ok(f));
            assert_eq!(f.to_string(), f.name());
            let (filter, blocks) = f.kinds();
            assert_eq!(FilterSpec::from_kinds(filter, blocks), f);
        }
        let e = "cpf-joint".parse::<FilterSpec>().unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown filter \"cpf-joint\" (expected one of pf, cpf, cpf-object, cpf-split, cpf-limb, cpf-coupled)"
        );
        let words: std::collections::HashSet<u64> =
            FilterSpec::ALL.iter().map(|f| f.seed_word()).collect();
        assert_eq!(words.len(), FilterSpec::ALL.len());
    }
}
