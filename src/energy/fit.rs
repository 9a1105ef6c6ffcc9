//! Refitting λ and γ from measured flight segments: least squares through
//! the origin of `E = λ·d + γ·θ`, with standard errors, 95 % intervals,
//! residuals, one documented outlier rule, and the rule deciding when a new
//! fit replaces the model the planner uses.
//!
//! **Weighting.** A leg's energy scatters in proportion to the leg (gusts,
//! speed hold and sensor gain act over its whole length), so a 140 m leg
//! scatters ten times as much, in kJ, as a 10 m one. Plain least squares
//! lets the long legs dominate, and because nearly every coverage leg turns
//! by 90°, γ is then decided by the few short legs and wanders by ±7 %.
//! With [`Weighting::Relative`] (the default) each leg is weighted by
//! 1/Ê², Ê its energy under a preliminary fit (floored at a tenth of the
//! median so a tiny leg cannot take over), refined twice — weighted least
//! squares for a relative-error model, which is what the measured scatter
//! follows. [`Weighting::Uniform`] is plain least squares.
//!
//! **Outliers.** After a first fit, a segment whose (weighted) residual is
//! more than [`FitOptions::outlier_k`] robust standard deviations from zero
//! (σ̂ = 1.4826 · median |residual|) is set aside and the fit is repeated
//! once. A gust, a wrong waypoint event or a sensor spike affects one
//! segment; the rule removes it without letting one bad leg steer λ and γ.
//!
//! **Adoption.** A fit replaces the current model only when all hold:
//! at least [`FitOptions::min_segments`] segments remain, the data have
//! both distance and turn content (the two columns are not collinear),
//! both estimates are positive, the current model is rejected by an F test
//! at 95 % (the current λ, γ lie outside the fit's joint 95 % confidence
//! region: `F = ((SSE_current − SSE_fit)/2) / (SSE_fit/(n−2)) > F₀.₉₅(2, n−2)`,
//! both sums weighted alike),
//! and λ or γ moves by at least [`FitOptions::min_change`]. Small,
//! insignificant wobbles therefore never change plans in flight.

use super::EnergyModel;
use serde::{Deserialize, Serialize};

/// One measured leg: energy spent over a distance with a turn at its start.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    pub energy_kj: f64,
    pub distance_m: f64,
    pub turn_deg: f64,
}

/// A leg counts as turn content for the fit only from this turn (degrees).
pub const MIN_TURN_CONTENT_DEG: f64 = 5.0;

/// Knobs of the fit and of the adoption rule.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FitOptions {
    /// Fewest segments (after outliers) a fit may be adopted from.
    pub min_segments: usize,
    /// Residuals beyond this many robust standard deviations are outliers.
    pub outlier_k: f64,
    /// Smallest relative change of λ or γ worth adopting (0.02 = 2 %).
    pub min_change: f64,
    /// How legs are weighted (see the module documentation).
    pub weighting: Weighting,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            min_segments: 8,
            outlier_k: 3.5,
            min_change: 0.02,
            weighting: Weighting::Relative,
        }
    }
}

/// The error model behind the least squares.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Weighting {
    /// Scatter proportional to the leg's energy: weights 1/Ê².
    #[default]
    Relative,
    /// The same scatter for every leg: plain least squares.
    Uniform,
}

/// The result of one fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fit {
    pub lambda_kj_per_m: f64,
    pub gamma_kj_per_deg: f64,
    /// Standard errors.
    pub lambda_se: f64,
    pub gamma_se: f64,
    /// Half-widths of the 95 % confidence intervals.
    pub lambda_ci95: f64,
    pub gamma_ci95: f64,
    /// Segments used, and those set aside as outliers (indices into the input).
    pub used: usize,
    pub outliers: Vec<usize>,
    /// Residual (measured − fitted, kJ) of every input segment, outliers included.
    pub residuals: Vec<f64>,
    /// Sum of weighted squared residuals over the used segments.
    pub sse: f64,
    /// The weight of every input segment (1 for uniform weighting).
    #[serde(default)]
    pub weights: Vec<f64>,
    /// Root-mean-square residual relative to the mean segment energy.
    pub relative_rms: f64,
}

/// Why no fit could be made.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FitError {
    #[error("{found} usable segments; a fit of λ and γ needs at least 3")]
    TooFew { found: usize },
    #[error(
        "the segments cannot separate λ from γ (every leg has the same turn per metre); fly legs with different turns, e.g. a calibration pattern"
    )]
    Collinear,
}

/// Whether a fit replaces the current model, and why (for the log and the API).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    pub adopt: bool,
    pub reason: String,
    /// The F statistic of the current model against the fit, and its 95 % critical value.
    pub f: f64,
    pub f_crit: f64,
}

/// Fits λ and γ to `obs` (observations with non-finite or non-positive
/// values are ignored and reported as outliers).
pub fn fit(obs: &[Observation], opts: &FitOptions) -> Result<Fit, FitError> {
    fit_with_noise(obs, &[], opts)
}

/// [`fit`] where leg `i` scatters `noise[i]` times as much as a leg of the
/// reference source (an energy source that is coarser or lagged: the
/// autopilot's battery monitor against the motor-current ADC), so its weight
/// is divided by `noise[i]²` and the intervals reflect the mix. Missing or
/// non-positive entries count as 1.
pub fn fit_with_noise(
    obs: &[Observation],
    noise: &[f64],
    opts: &FitOptions,
) -> Result<Fit, FitError> {
    let source_weight = |i: usize| {
        noise.get(i).copied().filter(|n| n.is_finite() && *n > 0.0).map_or(1.0, |n| 1.0 / (n * n))
    };
    let usable: Vec<usize> = (0..obs.len()).filter(|&i| usable(&obs[i])).collect();
    // λ and γ separate only when the legs turn: demand two real turns
    // (≥ MIN_TURN_CONTENT_DEG), so that rounding noise on straight legs can
    // never pass for turn content.
    if usable.iter().filter(|&&i| obs[i].turn_deg >= MIN_TURN_CONTENT_DEG).count() < 2 {
        return if usable.len() < 3 {
            Err(FitError::TooFew { found: usable.len() })
        } else {
            Err(FitError::Collinear)
        };
    }
    let uniform: Vec<f64> = (0..obs.len()).map(source_weight).collect();
    let weights_for = |lambda: f64, gamma: f64, rows: &[usize]| -> Vec<f64> {
        if opts.weighting == Weighting::Uniform {
            return uniform.clone();
        }
        let pred = |o: &Observation| lambda * o.distance_m + gamma * o.turn_deg;
        let mut ps: Vec<f64> = rows.iter().map(|&i| pred(&obs[i])).filter(|p| *p > 0.0).collect();
        ps.sort_by(f64::total_cmp);
        let floor = (0.1 * median(&ps)).max(1e-9);
        obs.iter().enumerate().map(|(i, o)| source_weight(i) / pred(o).max(floor).powi(2)).collect()
    };
    // Preliminary fit, then the weights it implies, refined once.
    let mut w = uniform.clone();
    let (mut lambda, mut gamma, _) = solve(obs, &usable, &w)?;
    for _ in 0..2 {
        w = weights_for(lambda, gamma, &usable);
        (lambda, gamma, _) = solve(obs, &usable, &w)?;
    }
    let kept = without_outliers(obs, &usable, &w, (lambda, gamma), opts.outlier_k);
    let (l2, g2, _) = solve(obs, &kept, &w)?;
    let w = weights_for(l2, g2, &kept);
    let (lambda, gamma, inv) = solve(obs, &kept, &w)?;
    Ok(summarise(obs, &kept, w, (lambda, gamma), inv))
}

/// A leg that can be fitted: finite, positive energy, some distance or turn.
fn usable(o: &Observation) -> bool {
    o.energy_kj.is_finite()
        && o.distance_m.is_finite()
        && o.turn_deg.is_finite()
        && o.energy_kj > 0.0
        && o.distance_m >= 0.0
        && o.turn_deg >= 0.0
        && (o.distance_m > 0.0 || o.turn_deg > 0.0)
}

/// The legs whose weighted residual is within `k` robust standard
/// deviations (1.4826 × the median absolute residual); all when that is 0.
fn without_outliers(
    obs: &[Observation],
    usable: &[usize],
    w: &[f64],
    (lambda, gamma): (f64, f64),
    k: f64,
) -> Vec<usize> {
    let res: Vec<f64> =
        usable.iter().map(|&i| residual(&obs[i], lambda, gamma) * w[i].sqrt()).collect();
    let mut abs: Vec<f64> = res.iter().map(|r| r.abs()).collect();
    abs.sort_by(f64::total_cmp);
    let sigma = 1.4826 * median(&abs);
    if sigma > 0.0 {
        usable.iter().zip(&res).filter(|(_, r)| r.abs() <= k * sigma).map(|(&i, _)| i).collect()
    } else {
        usable.to_vec()
    }
}

/// The fit's figures from the kept legs, their weights and the normal
/// equations' inverse: standard errors, 95 % intervals, residuals, spread.
fn summarise(
    obs: &[Observation],
    kept: &[usize],
    w: Vec<f64>,
    (lambda, gamma): (f64, f64),
    inv: [f64; 3],
) -> Fit {
    let n = kept.len();
    let sse: f64 = kept.iter().map(|&i| w[i] * residual(&obs[i], lambda, gamma).powi(2)).sum();
    let dof = (n - 2) as f64;
    let s2 = if dof > 0.0 { sse / dof } else { 0.0 };
    let (lambda_se, gamma_se) = ((s2 * inv[0]).max(0.0).sqrt(), (s2 * inv[2]).max(0.0).sqrt());
    let t = if n > 2 { distrs::StudentsT::ppf(0.975, dof) } else { f64::INFINITY };
    let mean_e = kept.iter().map(|&i| obs[i].energy_kj).sum::<f64>() / n as f64;
    let plain_sse: f64 = kept.iter().map(|&i| residual(&obs[i], lambda, gamma).powi(2)).sum();
    let outliers = (0..obs.len()).filter(|i| !kept.contains(i)).collect();
    Fit {
        lambda_kj_per_m: lambda,
        gamma_kj_per_deg: gamma,
        lambda_se,
        gamma_se,
        lambda_ci95: t * lambda_se,
        gamma_ci95: t * gamma_se,
        used: n,
        outliers,
        residuals: obs.iter().map(|o| residual(o, lambda, gamma)).collect(),
        sse,
        weights: w,
        relative_rms: if mean_e > 0.0 { (plain_sse / n as f64).sqrt() / mean_e } else { 0.0 },
    }
}

fn residual(o: &Observation, lambda: f64, gamma: f64) -> f64 {
    o.energy_kj - lambda * o.distance_m - gamma * o.turn_deg
}

fn median(sorted: &[f64]) -> f64 {
    match sorted.len() {
        0 => 0.0,
        n if n % 2 == 1 => sorted[n / 2],
        n => 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]),
    }
}

/// Normal equations of the two-column regression through the origin over
/// `rows`, row `i` weighted by `w[i]`; returns (λ, γ, the inverse of XᵀX as [a, b, d] of [[a, b], [b, d]]).
fn solve(obs: &[Observation], rows: &[usize], w: &[f64]) -> Result<(f64, f64, [f64; 3]), FitError> {
    if rows.len() < 3 {
        return Err(FitError::TooFew { found: rows.len() });
    }
    let (mut sdd, mut sdt, mut stt, mut sde, mut ste) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &i in rows {
        let (o, w) = (&obs[i], w[i]);
        sdd += w * o.distance_m * o.distance_m;
        sdt += w * o.distance_m * o.turn_deg;
        stt += w * o.turn_deg * o.turn_deg;
        sde += w * o.distance_m * o.energy_kj;
        ste += w * o.turn_deg * o.energy_kj;
    }
    let det = sdd * stt - sdt * sdt;
    // Scale-free collinearity test: 1 − cos² of the angle between the columns.
    if sdd <= 0.0 || stt <= 0.0 || det <= 1e-6 * sdd * stt {
        return Err(FitError::Collinear);
    }
    let lambda = (stt * sde - sdt * ste) / det;
    let gamma = (sdd * ste - sdt * sde) / det;
    Ok((lambda, gamma, [stt / det, -sdt / det, sdd / det]))
}

/// Sum of squared residuals of a given model over the segments a fit used,
/// weighted as the fit weighted them.
pub fn sse_of(obs: &[Observation], fit: &Fit, model: &EnergyModel) -> f64 {
    (0..obs.len())
        .filter(|i| !fit.outliers.contains(i))
        .map(|i| {
            let w = fit.weights.get(i).copied().unwrap_or(1.0);
            w * residual(&obs[i], model.lambda_kj_per_m, model.gamma_kj_per_deg).powi(2)
        })
        .sum()
}

/// The 95 % critical value of an F(2, ν) distribution (closed form:
/// P(F > x) = (1 + 2x/ν)^(−ν/2)).
pub fn f_crit_95(nu: f64) -> f64 {
    if nu <= 0.0 {
        return f64::INFINITY;
    }
    nu / 2.0 * (0.05f64.powf(-2.0 / nu) - 1.0)
}

/// Applies the adoption rule (see the module documentation).
pub fn judge(obs: &[Observation], fit: &Fit, current: &EnergyModel, opts: &FitOptions) -> Verdict {
    let n = fit.used;
    let nu = n.saturating_sub(2) as f64;
    let sse_cur = sse_of(obs, fit, current);
    let f = if fit.sse > 0.0 && nu > 0.0 {
        ((sse_cur - fit.sse) / 2.0) / (fit.sse / nu)
    } else if sse_cur > fit.sse {
        f64::INFINITY
    } else {
        0.0
    };
    let f_crit = f_crit_95(nu);
    let change = ((fit.lambda_kj_per_m - current.lambda_kj_per_m) / current.lambda_kj_per_m)
        .abs()
        .max(((fit.gamma_kj_per_deg - current.gamma_kj_per_deg) / current.gamma_kj_per_deg).abs());
    let no = |reason: String| Verdict { adopt: false, reason, f, f_crit };
    if n < opts.min_segments {
        return no(format!("{n} segments; at least {} are needed", opts.min_segments));
    }
    if !(fit.lambda_kj_per_m > 0.0 && fit.gamma_kj_per_deg > 0.0) {
        return no(format!(
            "λ = {:.4}, γ = {:.5} are not both positive",
            fit.lambda_kj_per_m, fit.gamma_kj_per_deg
        ));
    }
    if f <= f_crit {
        return no(format!(
            "not significantly better than the current model (F = {f:.2} ≤ {f_crit:.2})"
        ));
    }
    if change < opts.min_change {
        return no(format!(
            "significant but small: {:.1} % < {:.1} %",
            change * 100.0,
            opts.min_change * 100.0
        ));
    }
    Verdict {
        adopt: true,
        reason: format!(
            "significantly better (F = {f:.1} > {f_crit:.2}), change {:.1} %",
            change * 100.0
        ),
        f,
        f_crit,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn synthetic(n: usize, lambda: f64, gamma: f64, noise: f64, seed: u64) -> Vec<Observation> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|k| {
                let d = [10.0, 14.14, 20.0, 30.0, 50.0][k % 5];
                let th = [0.0, 45.0, 90.0, 135.0, 180.0][(k / 5 + k) % 5];
                let e = (lambda * d + gamma * th) * (1.0 + noise * rng.random_range(-1.7..1.7));
                Observation { energy_kj: e, distance_m: d, turn_deg: th }
            })
            .collect()
    }

    #[test]
    fn exact_data_give_the_model_back() {
        let obs = synthetic(20, 0.1, 0.02, 0.0, 1);
        let f = fit(&obs, &FitOptions::default()).unwrap();
        assert!((f.lambda_kj_per_m - 0.1).abs() < 1e-12);
        assert!((f.gamma_kj_per_deg - 0.02).abs() < 1e-12);
        assert!(f.sse < 1e-20 && f.outliers.is_empty());
    }

    #[test]
    fn noisy_data_land_inside_their_interval() {
        let mut inside = 0;
        for seed in 0..200 {
            let obs = synthetic(40, 0.1, 0.02, 0.03, seed);
            let f = fit(&obs, &FitOptions { outlier_k: 1e9, ..Default::default() }).unwrap();
            if (f.lambda_kj_per_m - 0.1).abs() <= f.lambda_ci95 {
                inside += 1;
            }
        }
        // A 95 % interval covers the truth about 95 % of the time (the noise
        // here is relative, not constant, so allow some slack).
        assert!((175..=200).contains(&inside), "covered {inside}/200");
    }

    /// Coverage-like legs: 10..140 m, nearly all 90° turns, scatter
    /// proportional to the leg.
    fn coverage_legs(seed: u64) -> Vec<Observation> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..26)
            .map(|k| {
                let d = [10.0, 20.0, 30.0, 40.0, 60.0, 140.0][k % 6];
                let th = if k == 7 { 180.0 } else { 90.0 };
                let e = 0.1 * d * (1.0 + 0.03 * rng.random_range(-1.7..1.7)) + 0.02 * th;
                Observation { energy_kj: e, distance_m: d, turn_deg: th }
            })
            .collect()
    }

    #[test]
    fn relative_weighting_pins_gamma_down_on_coverage_legs() {
        let uniform = FitOptions { weighting: Weighting::Uniform, ..Default::default() };
        let (mut worst_rel, mut worst_uni, mut covered) = (0.0f64, 0.0f64, 0);
        for seed in 0..100 {
            let obs = coverage_legs(seed);
            let r = fit(&obs, &FitOptions::default()).unwrap();
            let u = fit(&obs, &uniform).unwrap();
            worst_rel = worst_rel.max((r.gamma_kj_per_deg / 0.02 - 1.0).abs());
            worst_uni = worst_uni.max((u.gamma_kj_per_deg / 0.02 - 1.0).abs());
            if (r.gamma_kj_per_deg - 0.02).abs() <= r.gamma_ci95 {
                covered += 1;
            }
        }
        assert!(worst_rel < 0.05, "relative: worst γ error {:.1} %", worst_rel * 100.0);
        assert!(worst_uni > 1.5 * worst_rel, "uniform {worst_uni} vs relative {worst_rel}");
        assert!(covered >= 88, "γ interval covered the truth {covered}/100");
    }

    #[test]
    fn a_wild_segment_is_set_aside() {
        let mut obs = synthetic(30, 0.1, 0.02, 0.02, 3);
        obs[7].energy_kj *= 4.0;
        let f = fit(&obs, &FitOptions::default()).unwrap();
        assert_eq!(f.outliers, vec![7]);
        assert!((f.lambda_kj_per_m - 0.1).abs() / 0.1 < 0.03);
        assert!(f.residuals[7] > 1.0);
        let blind = fit(&obs, &FitOptions { outlier_k: 1e9, ..Default::default() }).unwrap();
        assert!((blind.lambda_kj_per_m - 0.1).abs() > (f.lambda_kj_per_m - 0.1).abs());
    }

    #[test]
    fn turnless_data_cannot_separate_gamma() {
        let obs: Vec<Observation> = (0..10)
            .map(|k| Observation {
                energy_kj: 1.0 + k as f64,
                distance_m: 10.0 * (1.0 + k as f64),
                turn_deg: 0.0,
            })
            .collect();
        assert_eq!(fit(&obs, &FitOptions::default()), Err(FitError::Collinear));
        assert_eq!(fit(&obs[..2], &FitOptions::default()), Err(FitError::TooFew { found: 2 }));
        // Straight legs whose turns are rounding noise are still turnless.
        let noisy: Vec<Observation> = obs
            .iter()
            .enumerate()
            .map(|(k, o)| Observation { turn_deg: 1e-4 * (k % 3) as f64, ..*o })
            .collect();
        assert_eq!(fit(&noisy, &FitOptions::default()), Err(FitError::Collinear));
    }

    #[test]
    fn f_critical_values_match_tables() {
        // F(0.95; 2, ν) from standard tables.
        for (nu, want) in [(5.0, 5.786), (10.0, 4.103), (30.0, 3.316), (120.0, 3.072)] {
            assert!((f_crit_95(nu) - want).abs() < 2e-3, "ν = {nu}: {}", f_crit_95(nu));
        }
        // And the t quantile behind the intervals: t(0.975; 10) = 2.228.
        assert!((distrs::StudentsT::ppf(0.975, 10.0) - 2.228).abs() < 1e-3);
    }

    #[test]
    fn adoption_needs_significance_size_and_count() {
        let opts = FitOptions::default();
        let obs = synthetic(30, 0.1, 0.02, 0.03, 5);
        let f = fit(&obs, &opts).unwrap();
        // The paper's model is far from this drone's: adopt.
        let v = judge(&obs, &f, &EnergyModel::PAPER, &opts);
        assert!(v.adopt, "{v:?}");
        // A model equal to the truth is not significantly worse: keep it.
        let truth = EnergyModel::new(0.1, 0.02).unwrap();
        let v = judge(&obs, &f, &truth, &opts);
        assert!(!v.adopt, "{v:?}");
        // Too few segments.
        let few = synthetic(6, 0.1, 0.02, 0.03, 5);
        let f6 = fit(&few, &opts).unwrap();
        assert!(!judge(&few, &f6, &EnergyModel::PAPER, &opts).adopt);
        // Significant but tiny: exact data 1 % off the current model.
        let exact = synthetic(30, 0.101, 0.0202, 0.0, 1);
        let fe = fit(&exact, &opts).unwrap();
        let v = judge(&exact, &fe, &truth, &opts);
        assert!(!v.adopt && v.reason.contains("small"), "{v:?}");
    }
}
