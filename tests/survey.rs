//! Camera-driven planning: the footprint arithmetic against the makers'
//! data sheets, and `eecpp plan` with a camera — cells from the line
//! spacing, triggers in the missions (their photo count recomputed from the
//! mission's own geometry), time and battery estimates, AMSL altitudes,
//! KML areas, the briefing picture's numbers, and every bad option refused
//! by name.

#[path = "common/test_dir.rs"]
mod test_dir;

use eecpp::area::{self, LatLon, LoadOptions, LocalFrame};
use eecpp::mission::{cmd, frame, read_qgc_plan, read_wpl};
use eecpp::survey::{Camera, Footprint};
use serde_json::Value;
use std::path::Path;
use std::process::Command;

fn eecpp() -> Command {
    Command::new(env!("CARGO_BIN_EXE_eecpp"))
}

fn out_dir(name: &str) -> test_dir::TestDir {
    test_dir::TestDir::absent(&format!("survey-{name}"))
}

/// Runs `eecpp plan` on the field KML with `args`; (summary, out dir).
fn plan(name: &str, args: &[&str]) -> (Value, test_dir::TestDir) {
    let out = out_dir(name);
    let r = eecpp()
        .args(["plan", "--area", "config/examples/field.kml", "--json", "--out"])
        .arg(&out)
        .args(args)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    (serde_json::from_slice(&r.stdout).unwrap(), out)
}

fn refused(args: &[&str]) -> String {
    let r =
        eecpp().args(["plan", "--area", "config/examples/field.kml"]).args(args).output().unwrap();
    assert!(!r.status.success(), "{args:?} was accepted");
    String::from_utf8_lossy(&r.stderr).into_owned()
}

#[test]
fn footprints_match_the_data_sheets() {
    // DJI Phantom 4 RTK: 1" sensor 13.2 × 8.8 mm, 8.8 mm lens, 5472 × 3648;
    // its data sheet gives GSD = H / 36.5 cm, i.e. 2.74 cm/px at 100 m.
    let p4 = Camera::builtin("phantom4rtk").unwrap();
    assert!(
        (p4.gsd_cm(100.0) - 100.0 / 36.5).abs() / (100.0 / 36.5) < 0.002,
        "{}",
        p4.gsd_cm(100.0)
    );
    // At 100 m one image covers 150 × 100 m (13.2 mm × 100 m / 8.8 mm).
    let (across, along) = p4.footprint_m(100.0);
    assert!((across - 150.0).abs() < 1e-9 && (along - 100.0).abs() < 1e-9);
    // MicaSense RedEdge-MX: "8 cm/pixel per band at 120 m AGL" (4.8 × 3.6 mm,
    // 5.4 mm, 1280 × 960): 8.3 cm, which the sheet rounds to 8.
    let mx = Camera::builtin("rededge-mx").unwrap();
    assert!((mx.gsd_cm(120.0) - 8.0).abs() < 0.5, "{}", mx.gsd_cm(120.0));
    // Overlaps: 60 m, 75 % front, 65 % side on the Phantom 4 Pro → lines
    // 90 m × 0.35 = 31.5 m apart, an image every 60 m × 0.25 = 15 m.
    let f = Footprint::new(Camera::builtin("phantom4pro").unwrap(), 60.0, 0.75, 0.65).unwrap();
    assert!((f.line_spacing_m - 31.5).abs() < 1e-9 && (f.trigger_m - 15.0).abs() < 1e-9);
    assert_eq!(f.cell_m(false), 31.5);
    assert_eq!(f.cell_m(true), 15.0);
    // --gsd 2 picks 2 cm/px × 8.8 mm × 5472 / 13.2 mm = 72.96 m.
    assert!((f.camera.alt_for_gsd(2.0) - 72.96).abs() < 1e-9);
}

/// The photos ArduPilot takes flying a mission: one when triggering starts,
/// then one per trigger distance flown while it is on — counted on the
/// mission's own legs, each run ending 2 m early (ArduCopter's WPNAV_RADIUS)
/// unless it ends at the last waypoint, where the vehicle stops.
fn photos_flown(items: &[eecpp::mission::MissionItem], frame: &LocalFrame) -> usize {
    let last_wp = items.iter().rposition(|i| i.command == cmd::NAV_WAYPOINT);
    let (mut on, mut photos, mut run_m, mut spacing) = (false, 0, 0.0, 0.0);
    let (mut last, mut at_last): (Option<(f64, f64)>, bool) = (None, false);
    let count = |run: f64, spacing: f64| (run.max(0.0) / spacing + 1e-9).floor() as usize;
    for (k, it) in items.iter().enumerate() {
        match it.command {
            cmd::NAV_WAYPOINT => {
                let p = frame.to_local(LatLon { lat: it.lat, lon: it.lon });
                if let (Some(q), true) = (last, on) {
                    run_m += (p.0 - q.0).hypot(p.1 - q.1);
                }
                last = Some(p);
                at_last = Some(k) == last_wp;
            }
            cmd::DO_SET_CAM_TRIGG_DIST => {
                if on {
                    photos += count(run_m - if at_last { 0.0 } else { 2.0 }, spacing);
                }
                on = it.params[0] > 0.0;
                spacing = it.params[0];
                run_m = 0.0;
                photos += usize::from(on && it.params[2] == 1.0);
            }
            _ => {}
        }
    }
    photos
}

#[test]
fn a_camera_plan_sets_the_cells_triggers_and_estimates() {
    let (s, out) = plan(
        "camera",
        &[
            "--camera",
            "phantom4pro",
            "--alt",
            "60",
            "--front-overlap",
            "75",
            "--side-overlap",
            "65",
            "--battery-wh",
            "89",
        ],
    );
    assert_eq!(s["area"]["cell_m"], 31.5);
    assert_eq!(s["survey"]["camera"]["camera"]["name"], "phantom4pro");
    assert!((s["survey"]["camera"]["gsd_cm"].as_f64().unwrap() - 1.645).abs() < 0.01);
    assert_eq!(s["survey"]["trigger"], "distance");
    assert_eq!(s["fleet"]["drones"], 3, "three launch Points in the KML");
    let frame = LocalFrame::new(
        area::load(Path::new("config/examples/field.kml"), &LoadOptions::default())
            .unwrap()
            .grid
            .frame()
            .unwrap()
            .origin,
    );
    let mut photos = 0;
    for (k, d) in s["drones"].as_array().unwrap().iter().enumerate() {
        let text = std::fs::read_to_string(out.join(format!("drone-{}.plan", k + 1))).unwrap();
        let m = read_qgc_plan(&text).unwrap();
        let on: Vec<_> =
            m.items.iter().filter(|i| i.command == cmd::DO_SET_CAM_TRIGG_DIST).collect();
        assert!(
            on.iter().any(|i| (i.params[0] - 15.0).abs() < 1e-6),
            "drone {}: an image every 15 m",
            k + 1
        );
        assert_eq!(on.last().unwrap().params[0], 0.0, "drone {}: the camera stops", k + 1);
        let flown = photos_flown(&m.items, &frame);
        let e = &d["estimate"];
        assert_eq!(e["photos"].as_u64().unwrap() as usize, flown, "drone {}", k + 1);
        photos += flown;
        // Time: climb 60 m at 2.5 m/s, the distance at 5 m/s, the turns, landing.
        let cruise = d["distance_m"].as_f64().unwrap() / 5.0;
        assert!((e["cruise_s"].as_f64().unwrap() - cruise).abs() < 1e-6);
        assert!((e["climb_s"].as_f64().unwrap() - 24.0).abs() < 1e-9);
        assert!((e["landing_s"].as_f64().unwrap() - (50.0 / 1.5 + 20.0)).abs() < 1e-9);
        let share = e["battery_share"].as_f64().unwrap();
        let kj = e["energy_kj"].as_f64().unwrap();
        assert!((share - kj / (89.0 * 3.6)).abs() < 1e-12);
        assert_eq!(e["more_than_one_battery"], false);
        // The waypoints' numbers are the mission's: item k+1 (home is 0).
        for w in d["waypoints"].as_array().unwrap() {
            let seq = w["seq"].as_u64().unwrap() as usize;
            assert_eq!(m.items[seq - 1].command, cmd::NAV_WAYPOINT);
        }
    }
    assert_eq!(s["fleet"]["photos"].as_u64().unwrap() as usize, photos);
    // The assignment keeps the triggering for onboard replans.
    let a: Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("drone-1.assignment.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(a["camera"]["mode"], "distance");
    assert!((a["camera"]["distance_m"].as_f64().unwrap() - 15.0).abs() < 1e-6);
    eecpp::plan::Assignment::parse("drone-1", &a.to_string()).unwrap();
    // The picture numbers every waypoint with its item number and draws the outline.
    let svg = std::fs::read_to_string(out.join("plan.svg")).unwrap();
    assert!(svg.contains("stroke-dasharray"), "the area's outline");
    let w = &s["drones"][0]["waypoints"][1];
    let tags: Vec<&str> = svg.lines().collect();
    let seq = w["seq"].to_string();
    let numbered = tags.iter().any(|l| l.split(',').any(|n| n == seq));
    assert!(numbered, "waypoint number {}", w["seq"]);
    assert!(svg.contains("% of a 89 Wh battery") && svg.contains("photos"));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn one_image_per_cell_shoots_every_cell_once() {
    let (s, out) = plan("cell", &["--camera", "phantom4pro", "--alt", "60", "--trigger", "cell"]);
    assert_eq!(s["area"]["cell_m"], 15.0, "the smaller of 31.5 m lines and 15 m images");
    for (k, d) in s["drones"].as_array().unwrap().iter().enumerate() {
        let m = read_wpl(
            &std::fs::read_to_string(out.join(format!("drone-{}.waypoints", k + 1))).unwrap(),
        )
        .unwrap();
        let mut shot = std::collections::HashSet::new();
        for w in m.items.windows(2) {
            if w[1].command == cmd::DO_DIGICAM_CONTROL {
                assert_eq!(w[0].command, cmd::NAV_WAYPOINT, "a shot follows a waypoint");
                assert_eq!(w[1].lat, 1.0, "param5: shoot");
                assert!(
                    shot.insert(((w[0].lat * 1e7) as i64, (w[0].lon * 1e7) as i64)),
                    "one shot per cell"
                );
            }
        }
        assert_eq!(shot.len() as u64, d["cells"].as_u64().unwrap());
        assert_eq!(d["estimate"]["photos"], d["cells"]);
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn amsl_missions_and_a_battery_too_small() {
    let (s, out) = plan(
        "amsl",
        &["--alt-mode", "amsl", "--home-amsl", "180", "--alt", "25", "--battery-wh", "10"],
    );
    let m = read_wpl(&std::fs::read_to_string(out.join("drone-1.waypoints")).unwrap()).unwrap();
    for it in
        m.items.iter().filter(|i| i.command == cmd::NAV_WAYPOINT || i.command == cmd::NAV_TAKEOFF)
    {
        assert_eq!(it.frame, frame::GLOBAL);
        assert_eq!(it.alt, 205.0);
    }
    let plan: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("drone-1.plan")).unwrap()).unwrap();
    assert_eq!(plan["mission"]["globalPlanAltitudeMode"], 2);
    let e = &s["drones"][0]["estimate"];
    assert!(e["batteries"].as_u64().unwrap() > 1);
    assert_eq!(e["more_than_one_battery"], true);
    let text = eecpp()
        .args(["plan", "--area", "config/examples/field.kml", "--battery-wh", "10"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(text.contains("more than one battery"), "{text}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_kml_field_is_the_geojson_field() {
    let o = LoadOptions::default();
    let kml = area::load(Path::new("config/examples/field.kml"), &o).unwrap();
    let geo = area::load(Path::new("config/examples/field.geojson"), &o).unwrap();
    assert_eq!(kml.grid.free_mask(), geo.grid.free_mask());
    assert_eq!(kml.starts.len(), 3);
    assert_eq!(kml.starts[0], geo.starts[0]);
    assert_eq!(kml.outline.area.len(), 1);
    assert_eq!(kml.outline.obstacles.len(), 2, "the pond and the mast");
}

#[test]
fn bad_survey_options_are_refused_by_name() {
    assert!(refused(&["--camera", "nikon"]).contains("--camera"));
    assert!(
        refused(&["--camera", "phantom4pro", "--gsd", "2", "--alt", "60"])
            .contains("--gsd or --alt")
    );
    assert!(refused(&["--gsd", "2"]).contains("needs a camera"));
    assert!(refused(&["--trigger", "distance"]).contains("needs a camera"));
    assert!(refused(&["--camera", "phantom4pro", "--cell-m", "5"]).contains("--cell-m"));
    assert!(
        refused(&["--camera", "phantom4pro", "--front-overlap", "99"]).contains("--front-overlap")
    );
    assert!(refused(&["--sensor", "13.2,8.8"]).contains("--focal"));
    assert!(
        refused(&["--sensor", "13.2", "--focal", "8.8", "--image", "5472,3648"])
            .contains("--sensor")
    );
    assert!(refused(&["--alt-mode", "amsl"]).contains("--home-amsl"));
    assert!(refused(&["--battery-wh", "-3"]).contains("--battery-wh"));
}
