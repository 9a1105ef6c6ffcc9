//! The command line's names for the planner's and the mission's choices.
//! `plan` and `mission` stay free of clap: these mirror their enums for
//! argument parsing (the doc comments are the help text) and convert.

use clap::ValueEnum;
use eecpp::mission::MissionEnd;
use eecpp::plan::{Algo, Split};

/// Which planner to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum AlgoArg {
    /// LKH-D: turn-aware local search (the default).
    Lkhd,
    /// The same search scoring moves by distance only (turn-blind), then
    /// charged with the full model: the paper's LKH comparison.
    Lkh,
    /// Boustrophedon sweep, best of both axes.
    Raster,
    /// Depth-limited search with backtracking (Barrientos et al.).
    Dls,
    /// Held–Karp optimum, small areas only.
    Exact,
}

impl From<AlgoArg> for Algo {
    fn from(a: AlgoArg) -> Algo {
        match a {
            AlgoArg::Lkhd => Algo::Lkhd,
            AlgoArg::Lkh => Algo::Lkh,
            AlgoArg::Raster => Algo::Raster,
            AlgoArg::Dls => Algo::Dls,
            AlgoArg::Exact => Algo::Exact,
        }
    }
}

/// How cells are divided among drones.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum SplitArg {
    /// Balanced region growing plus tour-aware border transfers (contiguous).
    Grow,
    /// The paper's eq. 11 on distance only (greedy), as the reference does.
    MinMaxDistance,
}

impl From<SplitArg> for Split {
    fn from(s: SplitArg) -> Split {
        match s {
            SplitArg::Grow => Split::Grow,
            SplitArg::MinMaxDistance => Split::MinMaxDistance,
        }
    }
}

/// How the drone ends its mission.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum EndArg {
    /// NAV_RETURN_TO_LAUNCH: the autopilot flies home and lands.
    Rtl,
    /// NAV_LAND at the home position (the tour already ends there).
    Land,
}

impl From<EndArg> for MissionEnd {
    fn from(e: EndArg) -> MissionEnd {
        match e {
            EndArg::Rtl => MissionEnd::Rtl,
            EndArg::Land => MissionEnd::Land,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The command line's names are the ones the JSON outputs use.
    #[test]
    fn names_match_the_serialized_ones() {
        for a in AlgoArg::value_variants() {
            let name = a.to_possible_value().map(|v| v.get_name().to_string());
            assert_eq!(name.as_deref(), Some(Algo::from(*a).name()));
        }
        for s in SplitArg::value_variants() {
            let name = s.to_possible_value().map(|v| v.get_name().to_string());
            let json = serde_json::to_value(Split::from(*s)).ok();
            assert_eq!(json.as_ref().and_then(|j| j.as_str()), name.as_deref());
        }
        for e in EndArg::value_variants() {
            let name = e.to_possible_value().map(|v| v.get_name().to_string());
            let json = serde_json::to_value(MissionEnd::from(*e)).ok();
            assert_eq!(json.as_ref().and_then(|j| j.as_str()), name.as_deref());
        }
    }
}
