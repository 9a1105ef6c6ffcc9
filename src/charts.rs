//! Charts drawn with `plotters` (SVG backend): a flight's power and
//! cumulative energy against time.

use crate::fleet_report::{DroneReport, FlightRow};
use crate::store::{FitRecord, SampleRecord, Totals};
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

/// One colour per drone, in order.
const DRONE_COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// The fleet report's chart: each drone's λ and γ fits over time with
/// their 95 % intervals, and each flight's predicted against logged
/// energy of its coverage legs (on the diagonal: the model was right).
pub fn fleet_chart(drones: &[DroneReport]) -> Result<String, String> {
    let axis = TimeAxis::of(drones);
    let fits: Vec<&FitRecord> = drones.iter().flat_map(|d| d.fits.iter()).collect();
    let l_range = padded_range(fits.iter().map(|f| (f.lambda_kj_per_m, 1.96 * f.lambda_se)));
    let g_range = padded_range(fits.iter().map(|f| (f.gamma_kj_per_deg, 1.96 * f.gamma_se)));
    let rows: Vec<(usize, &FlightRow)> = drones
        .iter()
        .enumerate()
        .flat_map(|(k, d)| d.flights.iter().filter(|f| f.legs > 0).map(move |f| (k, f)))
        .collect();
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, (1100, 900)).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        let title = format!(
            "Fleet energy report: {} drone(s), {} flight(s), {} fit(s)",
            drones.len(),
            drones.iter().map(|d| d.flights.len()).sum::<usize>(),
            fits.len()
        );
        let root = root.titled(&title, ("sans-serif", 22)).map_err(draw_err)?;
        let (top, bottom) = root.split_vertically(520);
        let (lam, gam) = top.split_vertically(260);
        fit_panel(&lam, drones, &axis, "λ (kJ/m), 95 % interval", l_range, Fitted::Lambda)?;
        fit_panel(&gam, drones, &axis, "γ (kJ/deg), 95 % interval", g_range, Fitted::Gamma)?;
        energy_panel(&bottom, &rows)?;
        root.present().map_err(draw_err)?;
    }
    Ok(text)
}

type Panel<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;

fn draw_err(e: DrawingAreaErrorKind<std::io::Error>) -> String {
    e.to_string()
}

/// The fits' time axis: hours (days beyond 48 h) since the first fit.
struct TimeAxis {
    t0: u64,
    unit: &'static str,
    per_ms: f64,
    span: f64,
}

impl TimeAxis {
    fn of(drones: &[DroneReport]) -> Self {
        let times: Vec<u64> =
            drones.iter().flat_map(|d| d.fits.iter().map(|f| f.unix_ms)).collect();
        let t0 = times.iter().copied().min().unwrap_or(0);
        let span_h = times.iter().copied().max().map_or(0.0, |t| (t - t0) as f64 / 3.6e6);
        let (unit, per_ms) = if span_h > 48.0 { ("days", 86.4e6) } else { ("hours", 3.6e6) };
        TimeAxis { t0, unit, per_ms, span: (span_h * 3.6e6 / per_ms).max(1e-3) }
    }

    fn x(&self, ms: u64) -> f64 {
        (ms.saturating_sub(self.t0)) as f64 / self.per_ms
    }

    fn range(&self) -> std::ops::Range<f64> {
        (-0.05 * self.span)..(self.span * 1.05)
    }

    fn label(&self) -> String {
        format!("{} since {} UTC", self.unit, crate::store::utc_text(self.t0))
    }
}

/// A value axis holding every (value, half-interval), padded.
fn padded_range(v: impl Iterator<Item = (f64, f64)>) -> std::ops::Range<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (value, half) in v {
        lo = lo.min(value - half);
        hi = hi.max(value + half);
    }
    if lo.is_finite() && hi.is_finite() {
        let pad = ((hi - lo) * 0.15).max(hi.abs() * 0.02).max(1e-6);
        (lo - pad)..(hi + pad)
    } else {
        0.0..1.0
    }
}

#[derive(Clone, Copy)]
enum Fitted {
    Lambda,
    Gamma,
}

/// One coefficient's fits over time, a line and error bars per drone (the
/// λ panel carries the legend).
fn fit_panel(
    area: &Panel,
    drones: &[DroneReport],
    axis: &TimeAxis,
    y_desc: &str,
    y_range: std::ops::Range<f64>,
    which: Fitted,
) -> Result<(), String> {
    let mut c = ChartBuilder::on(area)
        .margin(10)
        .x_label_area_size(32)
        .y_label_area_size(80)
        .build_cartesian_2d(axis.range(), y_range)
        .map_err(draw_err)?;
    let x_desc = axis.label();
    c.configure_mesh().x_desc(x_desc.as_str()).y_desc(y_desc).draw().map_err(draw_err)?;
    for (k, d) in drones.iter().enumerate() {
        let colour = DRONE_COLOURS[k % DRONE_COLOURS.len()];
        let pts: Vec<(f64, f64, f64)> = d
            .fits
            .iter()
            .map(|f| {
                let (v, se) = match which {
                    Fitted::Lambda => (f.lambda_kj_per_m, f.lambda_se),
                    Fitted::Gamma => (f.gamma_kj_per_deg, f.gamma_se),
                };
                (axis.x(f.unix_ms), v, 1.96 * se)
            })
            .collect();
        c.draw_series(
            pts.iter()
                .map(|&(t, v, h)| ErrorBar::new_vertical(t, v - h, v, v + h, colour.filled(), 8)),
        )
        .map_err(draw_err)?
        .label(d.drone.as_str())
        .legend(move |(px, py)| Circle::new((px + 8, py), 4, colour.filled()));
        c.draw_series(LineSeries::new(pts.iter().map(|p| (p.0, p.1)), colour.stroke_width(1)))
            .map_err(draw_err)?;
    }
    if matches!(which, Fitted::Lambda) {
        c.configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(draw_err)?;
    }
    Ok(())
}

/// Predicted against logged energy of each flight's coverage legs, with the diagonal.
fn energy_panel(area: &Panel, rows: &[(usize, &FlightRow)]) -> Result<(), String> {
    let e_hi = rows.iter().map(|(_, f)| f.legs_kj.max(f.predicted_kj)).fold(f64::MIN, f64::max);
    let e_lo = rows.iter().map(|(_, f)| f.legs_kj.min(f.predicted_kj)).fold(f64::MAX, f64::min);
    let (e_lo, e_max) = if e_hi > e_lo {
        let pad = (e_hi - e_lo).max(e_hi * 0.05) * 0.2;
        ((e_lo - pad).max(0.0), e_hi + pad)
    } else if e_hi > 0.0 {
        (e_hi * 0.8, e_hi * 1.2)
    } else {
        (0.0, 1.0)
    };
    let mut p = ChartBuilder::on(area)
        .margin(10)
        .x_label_area_size(32)
        .y_label_area_size(80)
        .caption(
            "each flight's coverage legs: predicted by its planning model against logged",
            ("sans-serif", 16),
        )
        .build_cartesian_2d(e_lo..e_max, e_lo..e_max)
        .map_err(draw_err)?;
    p.configure_mesh().x_desc("logged (kJ)").y_desc("predicted (kJ)").draw().map_err(draw_err)?;
    p.draw_series(LineSeries::new([(e_lo, e_lo), (e_max, e_max)], BLACK.mix(0.4)))
        .map_err(draw_err)?;
    for (k, f) in rows {
        let colour = DRONE_COLOURS[k % DRONE_COLOURS.len()];
        p.draw_series([Circle::new((f.legs_kj, f.predicted_kj), 5, colour.filled())])
            .map_err(draw_err)?;
        p.draw_series([Text::new(
            format!(" {} #{}", f.drone, f.flight),
            (f.legs_kj, f.predicted_kj),
            ("sans-serif", 12).into_font().color(&colour),
        )])
        .map_err(draw_err)?;
    }
    Ok(())
}
