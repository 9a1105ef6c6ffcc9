//! The paper's Fig. 2 for this airframe: energy against distance, against
//! speed and against turn angle, each pattern's mean with ±1 standard
//! deviation bars and every repetition as a dot beside its bar (spread
//! side by side, so none hides under the mean), with the fitted lines
//! (λ·d; the straight reference plus γ·θ). The 180° point is drawn in grey:
//! shown, not fitted. Each panel's legend says what the marks are.

use super::fit::CalibFit;
use super::patterns::PatternKind;
use plotters::prelude::*;

const GREY: RGBColor = RGBColor(150, 150, 150);

/// A panel: caption, x axis label, and the pattern variable it plots.
type Panel = (&'static str, &'static str, fn(&PatternKind) -> Option<f64>);

const PANELS: [Panel; 3] = [
    ("a) energy vs distance (cruise speed)", "distance (m)", |k| match k {
        PatternKind::Distance { distance_m } => Some(*distance_m),
        _ => None,
    }),
    ("b) energy vs speed (40 m)", "speed (m/s)", |k| match k {
        PatternKind::Speed { speed_m_s } => Some(*speed_m_s),
        _ => None,
    }),
    ("c) energy vs turn angle (20 m + turn + 20 m)", "turn (deg)", |k| match k {
        PatternKind::Turn { turn_deg } => Some(*turn_deg),
        _ => None,
    }),
];

type Area<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;

fn draw_err(e: DrawingAreaErrorKind<std::io::Error>) -> String {
    e.to_string()
}

/// Renders the three panels as SVG text.
pub fn report_svg(f: &CalibFit, title: &str) -> Result<String, String> {
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, (1500, 560)).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        let root = root.titled(title, ("sans-serif", 22)).map_err(draw_err)?;
        let (root, foot) = root.split_vertically(510);
        foot.draw(&Text::new(
            "red: each pattern's mean, bars ±1 standard deviation of its repetitions; blue dots: every repetition, spread beside its bar; grey: 180° (shown, not fitted)",
            (20, 14),
            ("sans-serif", 14),
        ))
        .map_err(draw_err)?;
        for (area, panel) in root.split_evenly((1, 3)).iter().zip(PANELS) {
            draw_panel(area, f, panel)?;
        }
        root.present().map_err(draw_err)?;
    }
    Ok(text)
}

/// Each pattern's (x, mean, standard deviation, name) and every
/// repetition's (x, energy) on one panel.
#[allow(clippy::type_complexity)]
fn panel_points(
    f: &CalibFit,
    x_of: fn(&PatternKind) -> Option<f64>,
) -> (Vec<(f64, f64, f64, &str)>, Vec<(f64, f64)>) {
    let means = f
        .patterns
        .iter()
        .filter(|s| s.n > 0)
        .filter_map(|s| {
            x_of(&s.pattern.kind).map(|x| (x, s.mean_kj, s.std_kj, s.pattern.name.as_str()))
        })
        .collect();
    let dots = f
        .instances
        .iter()
        .filter_map(|i| {
            let p = f.patterns.iter().find(|s| s.pattern.name == i.pattern)?;
            x_of(&p.pattern.kind).map(|x| (x, i.energy_kj))
        })
        .collect();
    (means, dots)
}

/// Repetitions moved beside their pattern's bar: the k-th of a pattern at
/// `gap + k·step` to its right, so that every one stays visible.
fn spread(dots: &[(f64, f64)], gap: f64, step: f64) -> Vec<(f64, f64)> {
    let mut seen: Vec<(f64, usize)> = Vec::new();
    dots.iter()
        .map(|&(x, y)| {
            let k = match seen.iter_mut().find(|s| s.0 == x) {
                Some(s) => {
                    s.1 += 1;
                    s.1
                }
                None => {
                    seen.push((x, 0));
                    0
                }
            };
            (x + gap + step * k as f64, y)
        })
        .collect()
}

/// One panel: the repetitions as dots, each pattern's mean with ±1 sd
/// bars, and the fitted line where there is one.
fn draw_panel(area: &Area, f: &CalibFit, (caption, xdesc, x_of): Panel) -> Result<(), String> {
    let (pts, dots) = panel_points(f, x_of);
    let x_max = pts.iter().map(|p| p.0).fold(1.0, f64::max) * 1.2;
    let y_max =
        pts.iter().map(|p| p.1 + p.2).chain(dots.iter().map(|d| d.1)).fold(1.0, f64::max) * 1.15;
    let mut c = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 16))
        .margin(14)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..x_max, 0.0..y_max)
        .map_err(draw_err)?;
    c.configure_mesh().x_desc(xdesc).y_desc("energy (kJ)").draw().map_err(draw_err)?;
    let beside = spread(&dots, x_max * 0.02, x_max * 0.006);
    c.draw_series(beside.iter().map(|&(x, y)| Circle::new((x, y), 3, BLUE.mix(0.6).filled())))
        .map_err(draw_err)?
        .label("each repetition")
        .legend(|(x, y)| Circle::new((x + 9, y), 3, BLUE.mix(0.6).filled()));
    let mut labelled = false;
    for &(x, m, sd, name) in &pts {
        let colour = if name == "turn-180" { GREY } else { RED };
        let w = x_max * 0.012;
        let bar = vec![(x, m - sd), (x, m + sd)];
        c.draw_series(std::iter::once(PathElement::new(bar, colour.stroke_width(2))))
            .map_err(draw_err)?;
        for yy in [m - sd, m + sd] {
            c.draw_series(std::iter::once(PathElement::new(
                vec![(x - w, yy), (x + w, yy)],
                colour.stroke_width(2),
            )))
            .map_err(draw_err)?;
        }
        let mean = c
            .draw_series(std::iter::once(Circle::new((x, m), 4, colour.filled())))
            .map_err(draw_err)?;
        if !labelled {
            mean.label("pattern mean ± 1 sd").legend(|(x, y)| {
                PathElement::new(vec![(x + 9, y - 6), (x + 9, y + 6)], RED.stroke_width(2))
            });
            labelled = true;
        }
    }
    if let Some((l, label)) = fitted_line(f, caption, x_max) {
        c.draw_series(LineSeries::new(l, BLACK.stroke_width(2)))
            .map_err(draw_err)?
            .label(label)
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.stroke_width(2)));
    }
    c.configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .border_style(BLACK)
        .background_style(WHITE.mix(0.9))
        .draw()
        .map_err(draw_err)?;
    Ok(())
}

/// The fitted line of panel a (λ·d) or c (the straight reference plus
/// γ·θ), with its legend text.
fn fitted_line(f: &CalibFit, caption: &str, x_max: f64) -> Option<(Vec<(f64, f64)>, String)> {
    match caption.as_bytes()[0] {
        b'a' => Some((
            vec![(0.0, 0.0), (x_max, f.lambda.value * x_max)],
            format!(
                "λ = {:.4} ± {:.4} kJ/m (R² {:.3})",
                f.lambda.value, f.lambda.ci95, f.lambda.r2
            ),
        )),
        b'c' => Some((
            vec![
                (0.0, 40.0 * f.straight_kj_per_m),
                (180.0, 40.0 * f.straight_kj_per_m + 180.0 * f.gamma.value),
            ],
            format!(
                "γ = {:.5} ± {:.5} kJ/deg (R² {:.3}); 180° not fitted",
                f.gamma.value, f.gamma.ci95, f.gamma.r2
            ),
        )),
        _ => None,
    }
}
