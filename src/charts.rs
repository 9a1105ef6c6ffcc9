//! Charts drawn with `plotters` (SVG backend): a flight's power and
//! cumulative energy against time (holes in the log shown as gaps, legs
//! marked), and the fleet report's fits and energies.

#[cfg(test)]
mod tests;

use crate::fleet_report::{DroneReport, FlightRow};
use crate::store::{FitRecord, SampleRecord, SegmentRecord, Totals};
use plotters::prelude::*;

/// A pause between samples longer than this many times the usual spacing
/// (and at least [`MIN_GAP_S`]) is a hole in the log, drawn as one.
const GAP_FACTOR: f64 = 10.0;
const MIN_GAP_S: f64 = 1.0;

/// Samples as (time s, power W, energy kJ so far), in runs without holes;
/// long runs thinned to about 2,000 points in all (mean power per bucket).
fn sample_runs(samples: &[SampleRecord]) -> Vec<Vec<(f64, f64, f64)>> {
    let mut totals = Totals::default();
    let pts: Vec<(f64, f64, f64)> = samples
        .iter()
        .map(|s| {
            totals.add(s);
            (s.t_us as f64 / 1e6, s.power_w(), totals.energy_kj)
        })
        .collect();
    let mut dts: Vec<f64> = pts.windows(2).map(|w| w[1].0 - w[0].0).collect();
    dts.sort_by(f64::total_cmp);
    let usual = dts.get(dts.len() / 2).copied().unwrap_or(0.0);
    let gap = (usual * GAP_FACTOR).max(MIN_GAP_S);
    let mut runs: Vec<Vec<(f64, f64, f64)>> = Vec::new();
    for (k, p) in pts.iter().enumerate() {
        if k == 0 || p.0 - pts[k - 1].0 > gap {
            runs.push(Vec::new());
        }
        if let Some(r) = runs.last_mut() {
            r.push(*p);
        }
    }
    let step = (pts.len() / 2000).max(1);
    runs.into_iter()
        .map(|r| {
            r.chunks(step)
                .map(|c| {
                    let p = c.iter().map(|x| x.1).sum::<f64>() / c.len() as f64;
                    let last = c[c.len() - 1];
                    (last.0, p, last.2)
                })
                .collect()
        })
        .collect()
}

/// Renders power (W) and cumulative energy (kJ) against time as SVG text:
/// holes in the log are left as gaps (shaded, "no samples"), and each leg
/// of the flight starts at a dotted line with its number (grey: take-off
/// and landing, green: calibration patterns, blue: survey legs).
pub fn power_chart(
    title: &str,
    samples: &[SampleRecord],
    legs: &[SegmentRecord],
) -> Result<String, String> {
    let runs = sample_runs(samples);
    let all = || runs.iter().flatten();
    let t_max = all().map(|p| p.0).fold(0.0, f64::max).max(1e-3);
    let p_max = all().map(|p| p.1).fold(1.0, f64::max) * 1.15;
    let e_max = all().map(|p| p.2).fold(0.0, f64::max).max(1e-3) * 1.05;
    let holes: Vec<(f64, f64)> =
        runs.windows(2).filter_map(|w| Some((w[0].last()?.0, w[1].first()?.0))).collect();
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, (1000, 680)).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        let root = root.titled(title, ("sans-serif", 22)).map_err(draw_err)?;
        let (top, bottom) = root.split_vertically(320);
        let panels = [
            (&top, "power (W)", p_max, RED, 1usize),
            (&bottom, "energy so far (kJ)", e_max, BLUE, 2usize),
        ];
        for (area, y_desc, y_max, colour, field) in panels {
            let mut b = ChartBuilder::on(area);
            b.margin(12).x_label_area_size(30).y_label_area_size(60);
            if field == 1 {
                b.caption(
                    "dotted: each leg's start, numbered (blue survey, grey climb/take-off/landing, green calibration); shaded: no samples logged",
                    ("sans-serif", 13),
                );
            }
            let mut c = b.build_cartesian_2d(0.0..t_max, 0.0..y_max).map_err(draw_err)?;
            c.configure_mesh().y_desc(y_desc).x_desc("time (s)").draw().map_err(draw_err)?;
            for &(a, b) in &holes {
                c.draw_series([Rectangle::new(
                    [(a, 0.0), (b, y_max)],
                    RGBColor(200, 200, 200).mix(0.5).filled(),
                )])
                .map_err(draw_err)?;
                c.draw_series([Text::new(" no samples", (a, y_max * 0.97), ("sans-serif", 12))])
                    .map_err(draw_err)?;
            }
            for l in legs {
                let t = l.t_start_us as f64 / 1e6;
                let leg_colour = match l.tag.as_deref() {
                    Some("climb" | "landing" | "takeoff" | "short") => RGBColor(120, 120, 120),
                    Some(_) => RGBColor(44, 160, 44),
                    None => RGBColor(31, 119, 180),
                };
                c.draw_series(DashedLineSeries::new(
                    [(t, 0.0), (t, y_max)],
                    3,
                    3,
                    leg_colour.mix(0.7).stroke_width(1),
                ))
                .map_err(draw_err)?;
                if field == 1 {
                    c.draw_series([Text::new(
                        format!("{}", l.seq),
                        (t, y_max * 0.9),
                        ("sans-serif", 11).into_font().color(&leg_colour),
                    )])
                    .map_err(draw_err)?;
                }
            }
            for r in &runs {
                let pts = r.iter().map(|p| (p.0, if field == 1 { p.1 } else { p.2 }));
                c.draw_series(LineSeries::new(pts, colour)).map_err(draw_err)?;
            }
        }
        root.present().map_err(draw_err)?;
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
