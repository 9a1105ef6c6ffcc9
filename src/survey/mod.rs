//! What a surveyor plans with besides the tour: the camera's footprint
//! (cell size and GSD from altitude and overlaps), camera triggers in the
//! missions, and flight time, energy and battery estimates.

mod camera;
mod estimate;
mod triggers;

pub use camera::{Camera, Footprint, SurveyError};
pub use estimate::{Estimate, FlightProfile};
pub use triggers::{CameraTrigger, Step, SurveySteps, TriggerMode};
