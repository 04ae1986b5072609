//! What only a simulator knows: gates flown through and contacts, recorded by the
//! simulated vehicle and added to a run's summary.

/// A passage of a gate's plane, recorded as ground truth.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GateCrossing {
    pub gate: usize,
    pub time_s: f64,
    /// Through the opening (not around or over the gate).
    pub through_opening: bool,
    /// Where the plane was crossed: along the gate (m, right positive) and height (m).
    pub u_m: f64,
    pub height_m: f64,
}

/// A contact that would have damaged the vehicle.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Collision {
    pub time_s: f64,
    pub what: String,
    pub position_m: [f64; 3],
}
