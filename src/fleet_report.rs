//! The fleet report: per drone and flight the logged energy, distance and
//! turning of its coverage legs and what the flight's planning model
//! predicted for them, and each drone's fitted λ and γ with their 95 %
//! intervals over time — a drifting model (a motor or battery ageing)
//! shows there. Read from a fleet store (`eecpp pull`) or a single store;
//! written as SVG or PNG (the chart) or HTML (the chart and the table).

use crate::store::{FitRecord, Store, StoreConfig};
use serde::Serialize;
use std::path::Path;

/// One flight's figures.
#[derive(Clone, Debug, Serialize)]
pub struct FlightRow {
    pub drone: String,
    pub flight: u64,
    pub started_unix_ms: u64,
    pub duration_s: f64,
    /// The whole flight as logged (take-off and landing included).
    pub energy_kj: f64,
    /// Coverage legs (untagged: no climb, landing, hold or calibration leg).
    pub legs: usize,
    pub distance_m: f64,
    pub turns_deg: f64,
    /// Logged energy of those legs.
    pub legs_kj: f64,
    /// What the flight's planning model predicted for them (λ·d + γ·θ).
    pub predicted_kj: f64,
}

impl FlightRow {
    /// Predicted over logged, for the coverage legs (none without legs).
    pub fn ratio(&self) -> Option<f64> {
        (self.legs_kj > 0.0).then(|| self.predicted_kj / self.legs_kj)
    }
}

/// One drone's part of the report.
#[derive(Clone, Debug, Serialize)]
pub struct DroneReport {
    pub drone: String,
    pub flights: Vec<FlightRow>,
    pub fits: Vec<FitRecord>,
}

/// Reads one store's flights and fits (read-only: the store must exist).
pub fn read_drone(name: &str, store_dir: &Path) -> Result<DroneReport, String> {
    let (store, _) = Store::open(StoreConfig { create: false, ..StoreConfig::new(store_dir) })
        .map_err(|e| e.to_string())?;
    let mut flights = Vec::new();
    for m in store.flights().map_err(|e| e.to_string())? {
        let Some(t) = m.totals else { continue };
        let data = store.read_flight(m.id).map_err(|e| e.to_string())?;
        let legs: Vec<_> = data.segments.iter().filter(|s| s.tag.is_none()).collect();
        let distance_m: f64 = legs.iter().map(|s| s.distance_m).sum();
        let turns_deg: f64 = legs.iter().map(|s| s.turn_deg.abs()).sum();
        flights.push(FlightRow {
            drone: name.to_string(),
            flight: m.id,
            started_unix_ms: m.started_unix_ms,
            duration_s: t.duration_s,
            energy_kj: t.energy_kj,
            legs: legs.len(),
            distance_m,
            turns_deg,
            legs_kj: legs.iter().map(|s| s.energy_kj).sum(),
            predicted_kj: m.model.lambda_kj_per_m * distance_m
                + m.model.gamma_kj_per_deg * turns_deg,
        });
    }
    let fits = store.fits().map_err(|e| e.to_string())?;
    Ok(DroneReport { drone: name.to_string(), flights, fits })
}

/// The report as an HTML page: the chart inline, then the table.
pub fn html(drones: &[DroneReport], chart_svg: &str) -> String {
    let mut rows = String::new();
    for d in drones {
        for f in &d.flights {
            rows.push_str(&format!(
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{:.0}</td><td>{:.1}</td><td>{}</td><td>{:.0}</td><td>{:.0}</td><td>{:.2}</td><td>{:.2}</td><td>{}</td></tr>\n",
                escape(&d.drone),
                f.flight,
                crate::store::utc_text(f.started_unix_ms),
                f.duration_s,
                f.energy_kj,
                f.legs,
                f.distance_m,
                f.turns_deg,
                f.legs_kj,
                f.predicted_kj,
                f.ratio().map_or("–".into(), |r| format!("{:+.1} %", (r - 1.0) * 100.0)),
            ));
        }
    }
    let mut fits = String::new();
    for d in drones {
        for f in &d.fits {
            fits.push_str(&format!(
                "<tr><td>{}</td><td>{}</td><td>{:.4} ± {:.4}</td><td>{:.5} ± {:.5}</td><td>{}</td><td>{}</td></tr>\n",
                escape(&d.drone),
                crate::store::utc_text(f.unix_ms),
                f.lambda_kj_per_m,
                1.96 * f.lambda_se,
                f.gamma_kj_per_deg,
                1.96 * f.gamma_se,
                f.segments,
                if f.adopted { "adopted" } else { "" },
            ));
        }
    }
    format!(
        "<!doctype html>\n<html><head><meta charset=\"utf-8\"><title>eecpp fleet report</title>\n<style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:3px 8px;text-align:right}}</style></head><body>\n<h1>Fleet energy report</h1>\n{chart_svg}\n<h2>Flights</h2>\n<p>Coverage legs only (climb, landing, holds and calibration legs left out); predicted with the model each flight was planned with.</p>\n<table><tr><th>drone</th><th>flight</th><th>started (UTC)</th><th>duration s</th><th>energy kJ</th><th>legs</th><th>distance m</th><th>turns °</th><th>legs kJ</th><th>predicted kJ</th><th>predicted − logged</th></tr>\n{rows}</table>\n<h2>Fits of λ and γ</h2>\n<p>± is the 95 % interval (1.96 standard errors).</p>\n<table><tr><th>drone</th><th>when (UTC)</th><th>λ kJ/m</th><th>γ kJ/deg</th><th>legs</th><th></th></tr>\n{fits}</table>\n</body></html>\n"
    )
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}
