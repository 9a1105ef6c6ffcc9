//! The energy model of the paper (§III): a drone spends λ kJ per metre flown
//! and γ kJ per degree of exterior turn. This module owns the model's
//! parameters and the evaluation of any flown polyline against it; it knows
//! nothing about grids or tours. `fit` refits λ and γ from measured legs.

pub mod fit;
mod model;
mod polyline;

pub use model::{EnergyModel, ModelError};
pub use polyline::{
    PathStats, TurnCounts, evaluate_polyline, exterior_angle_deg, exterior_angle_eq5_deg,
};
