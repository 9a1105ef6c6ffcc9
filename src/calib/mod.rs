//! Calibration flights (the paper's §III): the patterns, a mission that
//! flies them inside a box around home with the table of which leg is
//! which, the fit of λ and γ from the tagged legs, and the Fig. 2 plots.

pub mod applied;
pub mod fit;
pub mod patterns;
pub mod plan;
pub mod report;

pub use fit::{CalibFit, fit_calibration};
pub use patterns::{Pattern, PatternKind, standard};
pub use plan::{CalibPlan, CalibSettings, LegTable, LegTag, check, parse_tag, plan_calibration};
pub use report::report_svg;
