//! Charts drawn with `plotters` (SVG backend): a flight's power and
//! cumulative energy against time.

use crate::store::{SampleRecord, Totals};
use plotters::prelude::*;

/// Renders power (W) and cumulative energy (kJ) against time as SVG text.
/// Long flights are thinned to about 2,000 points (mean power per bucket).
pub fn power_chart(title: &str, samples: &[SampleRecord]) -> Result<String, String> {
    let mut totals = Totals::default();
    let mut pts: Vec<(f64, f64, f64)> = Vec::with_capacity(samples.len());
    for s in samples {
        totals.add(s);
        pts.push((s.t_us as f64 / 1e6, s.power_w(), totals.energy_kj));
    }
    let step = (pts.len() / 2000).max(1);
    let thin: Vec<(f64, f64, f64)> = pts
        .chunks(step)
        .map(|c| {
            let p = c.iter().map(|x| x.1).sum::<f64>() / c.len() as f64;
            let last = c[c.len() - 1];
            (last.0, p, last.2)
        })
        .collect();
    let t_max = thin.last().map_or(1.0, |p| p.0).max(1e-3);
    let p_max = thin.iter().map(|p| p.1).fold(1.0, f64::max) * 1.1;
    let e_max = thin.last().map_or(1.0, |p| p.2).max(1e-3) * 1.05;
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, (1000, 640)).into_drawing_area();
        let e = |e: DrawingAreaErrorKind<_>| e.to_string();
        root.fill(&WHITE).map_err(e)?;
        let root = root.titled(title, ("sans-serif", 22)).map_err(e)?;
        let (top, bottom) = root.split_vertically(300);
        let mut power = ChartBuilder::on(&top)
            .margin(12)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t_max, 0.0..p_max)
            .map_err(e)?;
        power.configure_mesh().y_desc("power (W)").x_desc("time (s)").draw().map_err(e)?;
        power.draw_series(LineSeries::new(thin.iter().map(|p| (p.0, p.1)), &RED)).map_err(e)?;
        let mut energy = ChartBuilder::on(&bottom)
            .margin(12)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t_max, 0.0..e_max)
            .map_err(e)?;
        energy.configure_mesh().y_desc("energy (kJ)").x_desc("time (s)").draw().map_err(e)?;
        energy.draw_series(LineSeries::new(thin.iter().map(|p| (p.0, p.2)), &BLUE)).map_err(e)?;
        root.present().map_err(e)?;
    }
    Ok(text)
}
