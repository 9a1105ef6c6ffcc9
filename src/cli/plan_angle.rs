//! `eecpp plan --angle`: the cell grid of a geo area turned by a given angle,
//! or (`auto`) by the one whose plan has the cheapest dearest drone, among
//! 0°, the area's longest edge directions and a 15° sweep.

use serde::Serialize;

/// What `--angle` asks for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AngleArg {
    Auto,
    Deg(f64),
}

/// Parses `auto` or degrees (−180..180).
pub fn parse_angle(s: &str) -> Result<AngleArg, String> {
    if s.eq_ignore_ascii_case("auto") {
        return Ok(AngleArg::Auto);
    }
    match s.trim().parse::<f64>() {
        Ok(d) if d.is_finite() && d.abs() <= 180.0 => Ok(AngleArg::Deg(d)),
        _ => Err(format!("'{s}' is not an angle: use auto or degrees from -180 to 180 (e.g. 30)")),
    }
}

/// The angles `auto` tries: 0°, the directions of the area's longest outer
/// edges (up to four, each once within a degree) and every 15°, in [0, 90)
/// (a grid turned by 90° is the same grid).
pub fn candidates(edge_directions: &[f64]) -> Vec<f64> {
    let mut out: Vec<f64> = vec![0.0];
    let edges = edge_directions.iter().map(|a| (a * 10.0).round() / 10.0);
    for a in edges.take(16).chain((1..6).map(|k| 15.0 * f64::from(k))) {
        let a = a.rem_euclid(90.0);
        let near = |b: &f64| ((a - b).rem_euclid(90.0)).min((b - a).rem_euclid(90.0)) < 1.0;
        if !out.iter().any(near) && out.len() < 10 {
            out.push(a);
        }
    }
    out
}

/// How `auto` chose: every angle tried with its fleet's dearest drone.
#[derive(Clone, Debug, Serialize)]
pub struct AngleChoice {
    pub chosen_deg: f64,
    pub max_kj: f64,
    pub at_zero_kj: f64,
    pub tried: Vec<(f64, f64)>,
    pub seconds: f64,
}

impl AngleChoice {
    /// The choice among `tried` ((angle, dearest drone kJ), 0° first).
    pub fn best(tried: Vec<(f64, f64)>, seconds: f64) -> Option<AngleChoice> {
        let at_zero_kj = tried.first().map(|t| t.1)?;
        let &(chosen_deg, max_kj) = tried.iter().min_by(|a, b| a.1.total_cmp(&b.1))?;
        Some(AngleChoice { chosen_deg, max_kj, at_zero_kj, tried, seconds })
    }

    pub fn line(&self) -> String {
        format!(
            "grid angle {:.1}° (auto, {} angles tried in {:.1} s): dearest drone {:.2} kJ, at 0° {:.2} kJ ({:+.2} %)",
            self.chosen_deg,
            self.tried.len(),
            self.seconds,
            self.max_kj,
            self.at_zero_kj,
            (self.max_kj / self.at_zero_kj - 1.0) * 100.0
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angles_parse_or_say_what_would_do() {
        assert_eq!(parse_angle("auto"), Ok(AngleArg::Auto));
        assert_eq!(parse_angle("-30.5"), Ok(AngleArg::Deg(-30.5)));
        assert!(parse_angle("north").unwrap_err().contains("auto or degrees"));
        assert!(parse_angle("400").is_err());
    }

    #[test]
    fn candidates_hold_zero_the_edges_and_the_sweep_once_each() {
        let c = candidates(&[23.44, 113.4, 23.9, 0.3]);
        assert_eq!(c, vec![0.0, 23.4, 15.0, 30.0, 45.0, 60.0, 75.0]);
    }

    #[test]
    fn the_cheapest_dearest_drone_wins() {
        let c = AngleChoice::best(vec![(0.0, 10.0), (20.0, 9.0), (45.0, 9.5)], 1.0).unwrap();
        assert_eq!((c.chosen_deg, c.max_kj, c.at_zero_kj), (20.0, 9.0, 10.0));
        assert!(c.line().contains("-10.00 %"), "{}", c.line());
    }
}
