//! What `eecpp plan --out DIR` writes: each drone's mission (.plan,
//! .waypoints, with the survey's camera triggers) and assignment file, the
//! briefing picture (SVG and PNG).

use super::plan_cmd::Outcome;
use super::plan_survey::{DroneBrief, Survey};
use anyhow::{Result, anyhow};
use eecpp::area::{Area, LocalFrame};
use eecpp::energy::EnergyModel;
use eecpp::mission::{MissionSettings, write_qgc_plan, write_wpl};
use eecpp::picture::{DroneLayer, numbers_drawn, plan_svg};
use eecpp::plan::Assignment;
use eecpp::render;
use eecpp::survey::{CameraTrigger, Estimate, TriggerMode};
use std::path::Path;

fn write_file(path: &Path, text: &str) -> Result<String> {
    std::fs::write(path, text).map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default())
}

/// What the files are made from besides the plan.
pub(super) struct Outputs<'a> {
    pub(super) settings: &'a MissionSettings,
    pub(super) model: &'a EnergyModel,
    pub(super) survey: &'a Survey,
    pub(super) briefs: &'a [DroneBrief],
}

pub(super) fn write_outputs(
    dir: &Path,
    area: &Area,
    o: &Outcome,
    out: &Outputs,
    home_amsl: Option<f64>,
) -> Result<Vec<String>> {
    std::fs::create_dir_all(dir)
        .map_err(|e| anyhow!("cannot create the output directory {}: {e}", dir.display()))?;
    let mut written = match area.grid.frame() {
        Some(frame) => write_missions(dir, area, frame, o, out, home_amsl)?,
        None => {
            eprintln!(
                "note: missions not written: {} has no geographic position; give --origin LAT,LON (its north-west corner) to write .plan and .waypoints files",
                area.source
            );
            Vec::new()
        }
    };
    written.extend(write_pictures(dir, area, o, out)?);
    written.push("summary.json".to_string());
    Ok(written)
}

/// Each drone's mission (.plan and .waypoints) and assignment file.
fn write_missions(
    dir: &Path,
    area: &Area,
    frame: &LocalFrame,
    o: &Outcome,
    out: &Outputs,
    home_amsl: Option<f64>,
) -> Result<Vec<String>> {
    let (g, s, model) = (&area.grid, out.settings, out.model);
    let mut written = Vec::new();
    for (k, (d, b)) in o.drones.iter().zip(out.briefs).enumerate() {
        let mut m = b.steps.mission(g, frame, s);
        m.home_alt_m = home_amsl.unwrap_or(0.0);
        if let Some(ground) = out.survey.amsl_ground_m {
            m = m.to_amsl(ground);
        }
        let plan = serde_json::to_string_pretty(&write_qgc_plan(&m))?;
        written.push(write_file(&dir.join(format!("drone-{}.plan", k + 1)), &(plan + "\n"))?);
        written.push(write_file(&dir.join(format!("drone-{}.waypoints", k + 1)), &write_wpl(&m))?);
        if let Some(mut a) =
            Assignment::for_drone(g, &area.source, k + 1, d.home, &d.region, s, *model)
        {
            if out.survey.trigger != TriggerMode::None {
                a.camera = Some(CameraTrigger {
                    mode: out.survey.trigger,
                    distance_m: out.survey.trigger_m,
                });
            }
            let text = serde_json::to_string_pretty(&a)? + "\n";
            written.push(write_file(&dir.join(format!("drone-{}.assignment.json", k + 1)), &text)?);
        }
    }
    Ok(written)
}

/// The briefing picture, as SVG and (when fonts allow) PNG.
fn write_pictures(dir: &Path, area: &Area, o: &Outcome, out: &Outputs) -> Result<Vec<String>> {
    let g = &area.grid;
    let numbered: Vec<Vec<(u32, u16)>> =
        out.briefs.iter().map(|b| b.steps.numbered_waypoints()).collect();
    let layers: Vec<DroneLayer> = o
        .drones
        .iter()
        .zip(out.briefs)
        .zip(&numbered)
        .map(|((d, b), wps)| DroneLayer {
            region: &d.region,
            path: &d.solution.path,
            home: d.home,
            legend: vec![
                format!(
                    "{:.1} kJ · {} · {} cells · {:.2} km",
                    d.solution.stats.energy_kj,
                    b.estimate.time_text(),
                    d.region.len(),
                    d.solution.stats.distance_m / 1000.0,
                ),
                legend_extras(&b.estimate, out.survey),
            ]
            .into_iter()
            .filter(|l| !l.is_empty())
            .collect(),
            waypoints: wps,
        })
        .collect();
    let title = format!(
        "{} — {} drone{}, {} cells of {} m",
        area.source,
        o.drones.len(),
        if o.drones.len() == 1 { "" } else { "s" },
        g.free_count(),
        g.cell_m()
    );
    let footer = footer_lines(area, o, out);
    let svg = plan_svg(g, &area.outline, &title, &layers, &footer).to_string();
    let mut written = vec![write_file(&dir.join("plan.svg"), &svg)?];
    // The PNG is a convenience copy: without fonts it is skipped, loudly,
    // rather than failing a plan whose missions are already written.
    let png = dir.join("plan.png");
    match render::svg_to_png(&svg, 2.0) {
        Ok(bytes) => {
            std::fs::write(&png, bytes)
                .map_err(|e| anyhow!("cannot write {}: {e}", png.display()))?;
            written.push("plan.png".to_string());
        }
        Err(e) => eprintln!("note: {} not written: {e}", png.display()),
    }
    Ok(written)
}

/// The legend's battery and photo figures, when there are any.
fn legend_extras(e: &Estimate, survey: &Survey) -> String {
    let mut parts = Vec::new();
    if let (Some(share), Some(n), Some(wh)) =
        (e.battery_share, e.batteries, survey.profile.battery_wh)
    {
        parts.push(format!("{:.0} % of a {wh} Wh battery", share * 100.0));
        if n > 1 {
            parts.push(format!("needs {n} batteries"));
        }
    }
    if survey.footprint.is_some() {
        parts.push(format!("{} photos", e.photos));
    }
    parts.join(" · ")
}

/// The lines under the picture's legend: the fleet, the model, the key.
fn footer_lines(area: &Area, o: &Outcome, out: &Outputs) -> Vec<String> {
    let (g, s, model) = (&area.grid, out.settings, out.model);
    let e: Vec<f64> = o.drones.iter().map(|d| d.solution.stats.energy_kj).collect();
    let max = e.iter().copied().fold(0.0, f64::max);
    let mean = e.iter().sum::<f64>() / e.len().max(1) as f64;
    let mut footer = vec![
        format!(
            "fleet max {max:.1} kJ · mean {mean:.1} kJ · max/mean {:.3}",
            if mean > 0.0 { max / mean } else { 1.0 }
        ),
        format!(
            "λ = {} kJ/m · γ = {} kJ/deg · altitude {} m · {} m/s",
            model.lambda_kj_per_m, model.gamma_kj_per_deg, s.alt_m, s.speed_m_s
        ),
        if numbers_drawn(g) {
            "circled: launch points · tags: mission item numbers · arrows: direction of flight"
                .to_string()
        } else {
            "circled: launch points · arrows: direction of flight (item numbers: see the .plan files)".to_string()
        },
    ];
    if let Some(f) = &out.survey.footprint {
        footer.push(format!(
            "camera {} · GSD {:.2} cm/px · lines {:.1} m apart · image every {:.1} m",
            f.camera.name, f.gsd_cm, f.line_spacing_m, f.trigger_m
        ));
    }
    footer.push("a line flown twice: one pass each side, each right of its direction".to_string());
    if g.frame().is_some() {
        footer.push("dashed: the file's area outline (black) and obstacles (red)".to_string());
    }
    footer.push("time: climb, cruise, turn slow-downs, landing (ArduCopter defaults)".to_string());
    if let Some(f) = g.frame().filter(|f| f.rotation_deg != 0.0) {
        footer.push(format!(
            "grid turned {:.1}° anticlockwise from east/north; N points to true north",
            f.rotation_deg
        ));
    }
    footer
}
