//! Fitting λ and γ from tagged calibration legs, the way the paper does
//! (§III): λ is the slope through the origin of energy against distance
//! over the straight-line patterns; the turn energy of each turn pattern is
//! its energy less the straight-path energy (the 0° pattern's energy per
//! metre times its length), and γ is the slope through the origin of that
//! against the turn angle — without the 180° pattern, which is shown but
//! not fitted (its turn is a stop and a reversal, not a turn at speed).
//! Unlike the paper's plain least squares, each repetition is weighted by
//! the inverse square of its energy: the scatter of a repetition grows with
//! its energy, and unweighted slopes then come with intervals that are too
//! narrow (measured: 90 % instead of 95 % coverage).
//! The joint two-parameter fit of every pattern leg (`energy::fit`) is
//! reported alongside as a cross-check.

use super::patterns::{Pattern, PatternKind};
use super::plan::parse_tag;
use crate::energy::fit::{Fit, FitOptions, Observation, fit as joint_fit};
use crate::store::SegmentRecord;
use serde::Serialize;
use std::collections::BTreeMap;

/// One flown repetition of a pattern (its legs summed).
#[derive(Clone, Debug, Serialize)]
pub struct Instance {
    pub flight: u64,
    pub pattern: String,
    pub rep: usize,
    pub energy_kj: f64,
    pub distance_m: f64,
    pub speed_m_s: f64,
}

/// Mean ± standard deviation of one pattern's repetitions.
#[derive(Clone, Debug, Serialize)]
pub struct PatternStats {
    pub pattern: Pattern,
    pub n: usize,
    pub mean_kj: f64,
    pub std_kj: f64,
    pub mean_distance_m: f64,
    pub mean_speed_m_s: f64,
    /// Fewer repetitions than asked for.
    pub too_few: bool,
}

/// A slope through the origin with its uncertainty.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Slope {
    pub value: f64,
    pub se: f64,
    pub ci95: f64,
    /// 1 − SSE / Σ(y − ȳ)² (centred, so a line through the origin is not flattered).
    pub r2: f64,
    pub n: usize,
}

/// Everything `eecpp calibrate fit` reports.
#[derive(Clone, Debug, Serialize)]
pub struct CalibFit {
    pub lambda: Slope,
    pub gamma: Slope,
    /// Energy per metre of the 0° turn pattern, the straight reference subtracted from turns.
    pub straight_kj_per_m: f64,
    pub patterns: Vec<PatternStats>,
    pub instances: Vec<Instance>,
    pub joint: Option<Fit>,
    pub warnings: Vec<String>,
}

impl CalibFit {
    /// Whether the model may be written: both values positive.
    pub fn applicable(&self) -> Result<(), String> {
        if !(self.lambda.value > 0.0 && self.gamma.value > 0.0) {
            return Err(format!(
                "λ = {:.4} kJ/m, γ = {:.5} kJ/deg are not both positive: not applied (check the sensors and the tags)",
                self.lambda.value, self.gamma.value
            ));
        }
        Ok(())
    }
}

fn t975(dof: usize) -> f64 {
    if dof == 0 { f64::INFINITY } else { distrs::StudentsT::ppf(0.975, dof as f64) }
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = v.iter().sum::<f64>() / n;
    let s = if v.len() > 1 {
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    (m, s)
}

/// Fits λ and γ from the legs of `flights` ((flight id, legs)); `min_reps`
/// repetitions of every pattern are expected.
pub fn fit_calibration(
    flights: &[(u64, Vec<SegmentRecord>)],
    patterns: &[Pattern],
    min_reps: usize,
) -> Result<CalibFit, String> {
    let (groups, joint_obs) = group_legs(flights, patterns);
    let mut warnings = Vec::new();
    let instances = complete_repetitions(&groups, patterns, &mut warnings);
    let stats = pattern_stats(&instances, patterns, min_reps, &mut warnings);
    let lambda = fit_lambda(&instances, patterns)?;
    let (gamma, kappa) = fit_gamma(&instances, patterns, &lambda, &mut warnings)?;
    let joint = joint_fit(&joint_obs, &FitOptions::default()).ok();
    Ok(CalibFit {
        lambda,
        gamma,
        straight_kj_per_m: kappa,
        patterns: stats,
        instances,
        joint,
        warnings,
    })
}

/// A repetition's legs by index, under (flight, pattern, repetition).
type Groups<'a> = BTreeMap<(u64, String, usize), BTreeMap<usize, &'a SegmentRecord>>;

/// The tagged legs grouped by repetition, and the observations of the
/// patterns the joint fit uses (lines and turns below 179°).
fn group_legs<'a>(
    flights: &'a [(u64, Vec<SegmentRecord>)],
    patterns: &[Pattern],
) -> (Groups<'a>, Vec<Observation>) {
    let mut groups: Groups = BTreeMap::new();
    let mut joint_obs = Vec::new();
    for (flight, segs) in flights {
        for s in segs {
            let Some((name, rep, leg)) = s.tag.as_deref().and_then(parse_tag) else { continue };
            groups.entry((*flight, name.to_string(), rep)).or_default().insert(leg, s);
            let fitted = patterns.iter().find(|p| p.name == name).is_some_and(|p| match p.kind {
                PatternKind::Turn { turn_deg } => turn_deg < 179.0,
                PatternKind::Distance { .. } => true,
                PatternKind::Speed { .. } => false,
            });
            if fitted {
                joint_obs.push(Observation {
                    energy_kj: s.energy_kj,
                    distance_m: s.distance_m,
                    turn_deg: s.turn_deg,
                });
            }
        }
    }
    (groups, joint_obs)
}

/// The repetitions with every leg present, summed; the rest are counted in
/// a warning (as are legs of unknown patterns).
fn complete_repetitions(
    groups: &Groups,
    patterns: &[Pattern],
    warnings: &mut Vec<String>,
) -> Vec<Instance> {
    let mut instances = Vec::new();
    let (mut incomplete, mut unmeasured) = (0, 0);
    for ((flight, name, rep), legs) in groups {
        let Some(p) = patterns.iter().find(|p| &p.name == name) else {
            warnings.push(format!(
                "flight {flight}: legs tagged with an unknown pattern '{name}' ignored"
            ));
            continue;
        };
        let want = p.points().len() - 1;
        if legs.len() != want || !(0..want).all(|k| legs.contains_key(&k)) {
            incomplete += 1;
            continue;
        }
        let e: f64 = legs.values().map(|s| s.energy_kj).sum();
        let d: f64 = legs.values().map(|s| s.distance_m).sum();
        let t: f64 = legs.values().map(|s| (s.t_end_us - s.t_start_us) as f64 / 1e6).sum();
        // A repetition's flown distance weighs it: none, and it says nothing.
        if !(d > 0.0 && d.is_finite() && e.is_finite()) {
            unmeasured += 1;
            continue;
        }
        instances.push(Instance {
            flight: *flight,
            pattern: name.clone(),
            rep: *rep,
            energy_kj: e,
            distance_m: d,
            speed_m_s: if t > 0.0 { d / t } else { 0.0 },
        });
    }
    if incomplete > 0 {
        warnings.push(format!("{incomplete} repetitions with missing legs (a gap, a replan or an early landing) left out"));
    }
    if unmeasured > 0 {
        warnings.push(format!(
            "{unmeasured} repetitions with no distance flown (no position track) left out"
        ));
    }
    instances
}

/// Each pattern's repetition count, mean energy and scatter, distance and speed.
fn pattern_stats(
    instances: &[Instance],
    patterns: &[Pattern],
    min_reps: usize,
    warnings: &mut Vec<String>,
) -> Vec<PatternStats> {
    let mut stats = Vec::new();
    for p in patterns {
        let mine: Vec<&Instance> = instances.iter().filter(|i| i.pattern == p.name).collect();
        let e: Vec<f64> = mine.iter().map(|i| i.energy_kj).collect();
        let (mean, std) = mean_std(&e);
        let too_few = mine.len() < min_reps;
        if too_few {
            warnings.push(format!("{}: {} repetitions, fewer than {min_reps}", p.name, mine.len()));
        }
        stats.push(PatternStats {
            pattern: p.clone(),
            n: mine.len(),
            mean_kj: mean,
            std_kj: std,
            mean_distance_m: mean_std(&mine.iter().map(|i| i.distance_m).collect::<Vec<_>>()).0,
            mean_speed_m_s: mean_std(&mine.iter().map(|i| i.speed_m_s).collect::<Vec<_>>()).0,
            too_few,
        });
    }
    stats
}

/// λ: energy against distance over the straight lines at the cruise speed.
fn fit_lambda(instances: &[Instance], patterns: &[Pattern]) -> Result<Slope, String> {
    let straight: Vec<&Instance> = instances
        .iter()
        .filter(|i| {
            patterns
                .iter()
                .any(|p| p.name == i.pattern && matches!(p.kind, PatternKind::Distance { .. }))
        })
        .collect();
    // A repetition's scatter grows with its length: weight by 1/d².
    slope(&straight.iter().map(|i| (i.distance_m, i.energy_kj, i.distance_m)).collect::<Vec<_>>())
        .ok_or_else(|| {
            format!(
                "{} straight-line repetitions: λ needs at least 3 (fly the dist-20/40/60 patterns, --repeats ≥ 3)",
                straight.len()
            )
        })
}

/// γ: turn energy (less the straight-path energy) against the turn angle;
/// with the straight reference (kJ/m) it was measured against.
fn fit_gamma(
    instances: &[Instance],
    patterns: &[Pattern],
    lambda: &Slope,
    warnings: &mut Vec<String>,
) -> Result<(Slope, f64), String> {
    let turn_of = |i: &Instance| {
        patterns.iter().find(|p| p.name == i.pattern).and_then(|p| match p.kind {
            PatternKind::Turn { turn_deg } => Some(turn_deg),
            _ => None,
        })
    };
    let zero: Vec<f64> = instances
        .iter()
        .filter(|i| turn_of(i) == Some(0.0) && i.distance_m > 0.0)
        .map(|i| i.energy_kj / i.distance_m)
        .collect();
    let (kappa, kappa_var) = if zero.len() >= 2 {
        let (m, sd) = mean_std(&zero);
        (m, sd.powi(2) / zero.len() as f64)
    } else {
        warnings.push("fewer than 2 repetitions of turn-0: the straight reference is λ from the straight lines".into());
        (lambda.value, lambda.se.powi(2))
    };
    let turns: Vec<(f64, f64, f64)> = instances
        .iter()
        .filter_map(|i| {
            turn_of(i)
                .filter(|&t| t > 0.0 && t < 179.0)
                .map(|t| (t, i.energy_kj - kappa * i.distance_m, i.distance_m))
        })
        .collect();
    // Each point scatters with its whole energy (straight part and turn):
    // weight by the energy a first, unweighted slope predicts for it.
    let plain = slope(&turns.iter().map(|&(t, y, _)| (t, y, 1.0)).collect::<Vec<_>>());
    let g0 = plain.map_or(0.0, |s| s.value.max(0.0));
    let mut gamma = slope(
        &turns.iter().map(|&(t, y, d)| (t, y, (kappa * d + g0 * t).max(1e-6))).collect::<Vec<_>>(),
    )
    .ok_or_else(|| {
        format!(
            "{} turn repetitions (45/90/135°): γ needs at least 3 (fly the turn patterns, --repeats ≥ 3)",
            turns.len()
        )
    })?;
    // The straight reference is itself uncertain and shared by every point.
    let stt: f64 = turns.iter().map(|&(t, _, _)| t * t).sum();
    let std_: f64 = turns.iter().map(|&(t, _, d)| t * d).sum();
    gamma.se = (gamma.se.powi(2) + kappa_var * (std_ / stt).powi(2)).sqrt();
    gamma.ci95 = t975(gamma.n - 1) * gamma.se;
    Ok((gamma, kappa))
}

/// Weighted least squares through the origin of y on x, each point
/// `(x, y, scale)` weighted by 1/scale² (its scatter is proportional to
/// `scale`); `None` with fewer than 3 points.
fn slope(pts: &[(f64, f64, f64)]) -> Option<Slope> {
    let n = pts.len();
    if n < 3 || pts.iter().any(|p| p.2.is_nan() || p.2 <= 0.0) {
        return None;
    }
    let w = |p: &(f64, f64, f64)| 1.0 / (p.2 * p.2);
    let swxx: f64 = pts.iter().map(|p| w(p) * p.0 * p.0).sum();
    if swxx <= 0.0 {
        return None;
    }
    let b = pts.iter().map(|p| w(p) * p.0 * p.1).sum::<f64>() / swxx;
    let swsse: f64 = pts.iter().map(|p| w(p) * (p.1 - b * p.0).powi(2)).sum();
    let sse: f64 = pts.iter().map(|p| (p.1 - b * p.0).powi(2)).sum();
    let ybar = pts.iter().map(|p| p.1).sum::<f64>() / n as f64;
    let sst: f64 = pts.iter().map(|p| (p.1 - ybar).powi(2)).sum();
    let se = (swsse / (n - 1) as f64 / swxx).sqrt();
    Some(Slope {
        value: b,
        se,
        ci95: t975(n - 1) * se,
        r2: if sst > 0.0 { 1.0 - sse / sst } else { f64::NAN },
        n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::patterns::standard;

    fn leg(tag: &str, e: f64, d: f64, t: f64) -> SegmentRecord {
        SegmentRecord {
            seq: 0,
            t_start_us: 0,
            t_end_us: (d / 5.0 * 1e6) as u64,
            energy_kj: e,
            distance_m: d,
            turn_deg: t,
            speed_m_s: 5.0,
            tag: Some(tag.into()),
            source: None,
            climb_m: None,
        }
    }

    /// Exact legs of the standard patterns for λ, γ.
    fn exact(lambda: f64, gamma: f64, reps: usize) -> Vec<SegmentRecord> {
        let mut v = Vec::new();
        for p in standard() {
            for rep in 1..=reps {
                let pts = p.points();
                for (k, w) in pts.windows(2).enumerate() {
                    let d = (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1);
                    let t = if k == 1 { p.turn_deg() } else { 0.0 };
                    v.push(leg(&format!("cal:{}:{rep}:{k}", p.name), lambda * d + gamma * t, d, t));
                }
            }
        }
        v
    }

    #[test]
    fn exact_legs_give_the_model_back() {
        let f = fit_calibration(&[(1, exact(0.1, 0.02, 3))], &standard(), 3).unwrap();
        assert!((f.lambda.value - 0.1).abs() < 1e-12, "{:?}", f.lambda);
        assert!((f.gamma.value - 0.02).abs() < 1e-12, "{:?}", f.gamma);
        assert!(f.warnings.is_empty(), "{:?}", f.warnings);
        assert!(f.applicable().is_ok());
        let j = f.joint.unwrap();
        assert!((j.lambda_kj_per_m - 0.1).abs() < 1e-9 && (j.gamma_kj_per_deg - 0.02).abs() < 1e-9);
    }

    #[test]
    fn the_180_degree_pattern_is_not_fitted() {
        // A 180° turn that costs three times the line: γ must not move.
        let mut legs = exact(0.1, 0.02, 3);
        for l in legs
            .iter_mut()
            .filter(|l| l.tag.as_deref().is_some_and(|t| t.starts_with("cal:turn-180:")))
        {
            l.energy_kj *= 3.0;
        }
        let f = fit_calibration(&[(1, legs)], &standard(), 3).unwrap();
        assert!((f.gamma.value - 0.02).abs() < 1e-12);
        let s180 = f.patterns.iter().find(|s| s.pattern.name == "turn-180").unwrap();
        assert_eq!(s180.n, 3, "shown in the table");
    }

    #[test]
    fn too_few_legs_or_negative_values_are_refused() {
        let few = exact(0.1, 0.02, 1);
        let e = fit_calibration(&[(1, few[..2].to_vec())], &standard(), 3).unwrap_err();
        assert!(e.contains("λ needs at least 3"), "{e}");
        let f = fit_calibration(&[(1, exact(0.1, 0.02, 2))], &standard(), 3).unwrap();
        assert!(f.warnings.iter().any(|w| w.contains("fewer than 3")));
        let neg = fit_calibration(&[(1, exact(0.1, -0.01, 3))], &standard(), 3).unwrap();
        assert!(neg.applicable().unwrap_err().contains("not both positive"));
    }

    #[test]
    fn a_repetition_without_distance_is_left_out_not_fatal() {
        // A leg placed at one instant (its track lost): zero metres, zero kJ.
        let mut legs = exact(0.1, 0.02, 3);
        let lost = legs.iter_mut().find(|l| l.tag.as_deref() == Some("cal:dist-40:2:0")).unwrap();
        (lost.distance_m, lost.energy_kj) = (0.0, 0.0);
        let f = fit_calibration(&[(1, legs)], &standard(), 3).unwrap();
        assert!((f.lambda.value - 0.1).abs() < 1e-12, "{:?}", f.lambda);
        assert_eq!(f.lambda.n, 8);
        assert!(
            f.warnings.iter().any(|w| w.contains("1 repetitions with no distance")),
            "{:?}",
            f.warnings
        );
    }
}
