//! The `eecpp` binary end to end: the README's first command, JSON output,
//! and clear errors (exit code 2, a message naming the problem) for bad input.

mod common;

use std::process::Output;

fn eecpp(args: &[&str]) -> Output {
    common::eecpp()
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("runs the binary")
}

/// `text` as the file `name`, removed when the test passes.
fn tmp(name: &str, text: &str) -> common::TestFile {
    common::TestFile::new(&format!("cli-{name}"), name, text)
}

fn fails_with(args: &[&str], needle: &str) {
    let out = eecpp(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: expected exit 2, stderr: {err}");
    assert!(err.contains(needle), "{args:?}: stderr lacks {needle:?}: {err}");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
}

#[test]
fn readme_first_command_plans_the_example() {
    let out = eecpp(&["plan", "--map", "config/examples/area4.txt"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    for field in ["energy", "distance", "turns", "cells", "runtime"] {
        assert!(text.contains(field), "output lacks {field}: {text}");
    }
}

#[test]
fn json_has_the_numbers_and_the_tour() {
    let out = eecpp(&["plan", "--map", "config/examples/area1.txt", "--json", "--seed", "3"]);
    assert!(out.status.success());
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let d = &doc["drones"][0];
    let cells = d["cells"].as_u64().unwrap();
    assert_eq!(cells, doc["area"]["free_cells"].as_u64().unwrap());
    assert_eq!(d["tour"].as_array().unwrap().len() as u64, cells);
    assert_eq!(d["tour"][0], serde_json::json!([0, 14]));
    let wps = d["waypoints"].as_array().unwrap();
    assert!(wps.len() >= 4);
    assert_eq!(wps[0]["row"], 0);
    assert!(wps[0]["x_m"].as_f64().unwrap() > 0.0);
    let e = d["energy_kj"].as_f64().unwrap();
    let dist = d["distance_m"].as_f64().unwrap();
    let turns = d["turn_deg"].as_f64().unwrap();
    assert!((e - (0.1164 * dist + 0.0173 * turns)).abs() < 1e-9 * e);
    assert_eq!(d["seed"], 3);
}

#[test]
fn every_algorithm_runs_from_the_command_line() {
    for algo in ["lkhd", "lkh", "raster", "dls", "exact"] {
        let map = if algo == "exact" {
            "config/examples/rect2x4.txt"
        } else {
            "config/examples/area2.txt"
        };
        let out = eecpp(&["plan", "--map", map, "--algo", algo, "--json"]);
        assert!(out.status.success(), "{algo}: {}", String::from_utf8_lossy(&out.stderr));
    }
}

#[test]
fn geo_areas_plan_with_lat_lon_waypoints() {
    for f in ["config/examples/field.geojson", "config/examples/field.plan"] {
        let out = eecpp(&["plan", "--area", f, "--json"]);
        assert!(out.status.success(), "{f}: {}", String::from_utf8_lossy(&out.stderr));
        let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let wp = &doc["drones"][0]["waypoints"][0];
        let lat = wp["lat"].as_f64().unwrap();
        let lon = wp["lon"].as_f64().unwrap();
        assert!((lat - 43.0).abs() < 0.01 && (lon + 78.789).abs() < 0.01, "{lat},{lon}");
    }
}

#[test]
fn bad_input_is_a_clear_error() {
    let ragged = tmp("ragged.txt", "S...\n...\n");
    fails_with(&["plan", "--map", ragged.to_str().unwrap()], "ragged.txt:2: row has 3 cells");
    let unknown = tmp("unknown.txt", "S..\n.x.\n");
    fails_with(
        &["plan", "--map", unknown.to_str().unwrap()],
        "unknown.txt:2:2: unknown character 'x'",
    );
    let split = tmp("split.txt", "S.#..\n..#..\n");
    fails_with(&["plan", "--map", split.to_str().unwrap()], "2 separate regions");
    let none = tmp("nostart.txt", "...\n...\n");
    fails_with(&["plan", "--map", none.to_str().unwrap()], "no launch cell");
    fails_with(&["plan", "--map", none.to_str().unwrap(), "--start", "0,9"], "outside");
    let wall = tmp("wall.txt", "..#\n...\n");
    fails_with(&["plan", "--map", wall.to_str().unwrap(), "--start", "0,2"], "obstacle");
    fails_with(&["plan", "--map", "no/such/file.txt"], "cannot read the area file");
    fails_with(&["plan", "--map", "config/examples/area1.txt", "--lambda", "-1"], "lambda");
    fails_with(&["plan", "--map", "config/examples/area1.txt", "--cell-m", "0"], "--cell-m");
    fails_with(
        &["plan", "--map", "config/examples/area1.txt", "--algo", "exact"],
        "at most 18 cells",
    );
    let bad_geo = tmp("bad.geojson", r#"{"type":"Point","coordinates":[0,0]}"#);
    fails_with(&["plan", "--map", bad_geo.to_str().unwrap()], "no Polygon");
    // clap's own errors for malformed flags.
    let out = eecpp(&["plan", "--map", "config/examples/area1.txt", "--neighbourhood", "5"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("use 8 or 4"));
}

#[test]
fn shipped_campus_map_matches_its_generator() {
    let shipped = std::fs::read_to_string("config/examples/campus.txt").unwrap();
    assert_eq!(shipped, eecpp::area::campus_map(7, 62, 72));
    let free = shipped
        .lines()
        .filter(|l| !l.starts_with(';'))
        .flat_map(|l| l.chars())
        .filter(|&c| c != '#')
        .count();
    assert!(free >= 3000, "campus map has only {free} free cells");
}

#[test]
fn fleet_plan_writes_missions_picture_and_summary() {
    let dir = common::TestDir::absent("fleet");
    let out = eecpp(&[
        "plan",
        "--area",
        "config/examples/field.geojson",
        "--drones",
        "3",
        "--start",
        "42.9998,-78.7900",
        "--start",
        "43.0008,-78.7900",
        "--start",
        "43.0002,-78.7880",
        "--out",
        dir.to_str().unwrap(),
        "--alt",
        "40",
        "--home-amsl",
        "183.5",
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["fleet"]["drones"], 3);
    let ratio = summary["fleet"]["max_over_mean"].as_f64().unwrap();
    assert!((1.0..1.25).contains(&ratio), "{ratio}");
    let cells: u64 =
        summary["drones"].as_array().unwrap().iter().map(|d| d["cells"].as_u64().unwrap()).sum();
    assert_eq!(cells, summary["area"]["free_cells"].as_u64().unwrap());
    for k in 1..=3 {
        let plan = std::fs::read_to_string(dir.join(format!("drone-{k}.plan"))).unwrap();
        let m = eecpp::mission::read_qgc_plan(&plan).unwrap();
        assert!(m.waypoints().len() > 5);
        assert!(m.items.iter().all(|i| i.command != 16 || i.alt == 40.0));
        let wpl = std::fs::read_to_string(dir.join(format!("drone-{k}.waypoints"))).unwrap();
        let wpl = eecpp::mission::read_wpl(&wpl).unwrap();
        assert_eq!(wpl.waypoints().len(), m.waypoints().len());
        // The ground elevation given is home's AMSL altitude in both files.
        assert_eq!((m.home_alt_m, wpl.home_alt_m), (183.5, 183.5));
    }
    let svg = std::fs::read_to_string(dir.join("plan.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("Drone 3") && svg.contains("max/mean"));
    // The PNG copy is the same picture at twice the size, regions filled.
    let png = std::fs::read(dir.join("plan.png")).unwrap();
    let img = resvg::tiny_skia::Pixmap::decode_png(&png).unwrap();
    let attr = |name: &str| -> f64 {
        let at = svg.find(&format!("{name}=\"")).unwrap() + name.len() + 2;
        svg[at..].split('"').next().unwrap().parse().unwrap()
    };
    assert_eq!(img.width(), (2.0 * attr("width")).ceil() as u32);
    assert_eq!(img.height(), (2.0 * attr("height")).ceil() as u32);
    // Drone 1's region colour (#aec7e8) covers a good part of the picture.
    let region = img.pixels().iter().filter(|p| (p.red(), p.green(), p.blue()) == (174, 199, 232));
    assert!(region.count() > (img.width() * img.height() / 50) as usize);
    let saved: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(saved["fleet"], summary["fleet"]);
}

#[test]
fn ascii_fleet_with_origin_and_a_shared_launch_point() {
    let dir = common::TestDir::absent("ascii");
    let out = eecpp(&[
        "plan",
        "--map",
        "config/examples/area2.txt",
        "--drones",
        "2",
        "--origin",
        "43.0,-78.79",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("fleet: max"));
    let m =
        eecpp::mission::read_qgc_plan(&std::fs::read_to_string(dir.join("drone-2.plan")).unwrap())
            .unwrap();
    // Both drones launch from the S cell at the north-east corner.
    assert!(m.home.lat < 43.0 && m.home.lat > 42.999 && m.home.lon > -78.79);
}

#[test]
fn impossible_fleets_are_clear_errors() {
    fails_with(
        &["plan", "--map", "config/examples/rect2x4.txt", "--drones", "9"],
        "9 drones but only 8 free cells",
    );
    fails_with(
        &[
            "plan",
            "--map",
            "config/examples/rect2x4.txt",
            "--drones",
            "3",
            "--start",
            "0,0",
            "--start",
            "1,1",
        ],
        "2 launch points for 3 drones",
    );
    let wall = tmp("fleetwall.txt", "S.#\n...\n");
    fails_with(
        &["plan", "--map", wall.to_str().unwrap(), "--start", "0,0", "--start", "0,2"],
        "obstacle",
    );
    let split = tmp("fleetsplit.txt", "S.#..\n..#..\n");
    fails_with(&["plan", "--map", split.to_str().unwrap(), "--drones", "2"], "cannot be reached");
    fails_with(
        &["plan", "--map", "config/examples/area1.txt", "--out", "/proc/none/x"],
        "cannot create",
    );
    fails_with(
        &["plan", "--map", "config/examples/field.geojson", "--origin", "1,2"],
        "already geo-referenced",
    );
}

/// A daemon config on this machine (no I²C backend in a non-`rpi` build):
/// `source = "ads1115"` with `missing_adc` as given.
fn adc_only_config(name: &str, missing: &str) -> common::TestFile {
    let dir = common::TestDir::new(&format!("cli-{name}"));
    let text = format!(
        "[link]\naddress = \"tcpout:127.0.0.1:9\"\n[sense]\nsource = \"ads1115\"\nmissing_adc = \"{missing}\"\n[store]\ndir = \"{}\"\n[api]\nenabled = false\n",
        dir.join("store").display()
    );
    common::TestFile::in_dir(dir, "eecpp.toml", &text)
}

#[test]
fn a_daemon_told_to_use_the_adc_refuses_to_start_without_it_or_falls_back() {
    let refuse = adc_only_config("refuse", "refuse");
    let out = common::eecpp().args(["daemon", "--config"]).arg(&refuse).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("does not answer") && err.contains("missing_adc"), "{err}");
    // With missing_adc = "fallback" it starts, saying so, and keeps running.
    let fallback = adc_only_config("fallback", "fallback");
    let mut child = common::eecpp()
        .args(["daemon", "--config"])
        .arg(&fallback)
        .env("EECPP_LOG", "info")
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_secs(4));
    assert!(child.try_wait().unwrap().is_none(), "still running");
    // SIGTERM, as systemd stops it (kill(1): no unsafe code in the tests).
    let sent = std::process::Command::new("kill").args(["-TERM", &child.id().to_string()]).status();
    assert!(sent.is_ok_and(|s| s.success()), "SIGTERM sent");
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("using the autopilot's battery monitor"), "{err}");
    assert!(out.status.success(), "{err}");
}

#[test]
fn out_of_range_numbers_and_huge_inputs_are_refused_at_once() {
    let area = "config/examples/area4.txt";
    // λ, γ and the cell size outside what any drone flies: named with the range.
    fails_with(
        &["plan", "--map", area, "--lambda", "1e8", "--time-ms", "100"],
        "lambda (kJ/m) = 100000000",
    );
    fails_with(&["plan", "--map", area, "--lambda", "1e308"], "from 0.001 to 10");
    fails_with(&["plan", "--map", area, "--gamma", "1e308"], "gamma (kJ/deg)");
    fails_with(&["plan", "--map", area, "--cell-m", "1e9"], "use 0.1 to 1000 m");
    fails_with(&["plan", "--map", area, "--cell-m", "1e308"], "--cell-m");
    fails_with(&["plan", "--map", area, "--home-amsl", "12000"], "-500 to 9000 m");
    // Fleets larger than the area, before anything is allocated for them.
    fails_with(&["plan", "--map", area, "--drones", "18446744073709551615"], "drones but only");
    fails_with(&["plan", "--map", area, "--drones", "5000000000"], "drones but only");
    // A file that never ends.
    fails_with(&["plan", "--map", "/dev/zero"], "larger than");
    let cfg = tmp("lambda.toml", "[model]\nlambda_kj_per_m = 1e8\n");
    fails_with(
        &["daemon", "--config", cfg.to_str().unwrap(), "--check"],
        "model.lambda_kj_per_m = 100000000",
    );
    let cfg = tmp("token.toml", "[api]\ntoken_file = \"/nonexistent/eecpp-token\"\n");
    fails_with(&["daemon", "--config", cfg.to_str().unwrap(), "--check"], "api.token_file");
}

#[test]
fn southern_and_western_coordinates_need_no_equals_sign() {
    let out = eecpp(&[
        "plan",
        "--map",
        "config/examples/area4.txt",
        "--origin",
        "-33.8688,151.2093",
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = eecpp(&[
        "plan",
        "--map",
        "config/examples/area4.txt",
        "--origin",
        "-33.8688,151.2093",
        "--start",
        "-33.8690,151.2096",
        "--json",
    ]);
    assert!(out.status.success(), "--start LAT,-LON: {}", String::from_utf8_lossy(&out.stderr));
    let dir = common::TestDir::new("cli-south");
    let out = eecpp(&[
        "calibrate",
        "plan",
        "--home",
        "-33.8688,-70.2093",
        "--out",
        dir.join("calib.plan").to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn a_geojson_near_a_pole_is_questioned() {
    // [lat, lon] written where GeoJSON wants [lon, lat]: Buffalo lands in Antarctica.
    let swapped = tmp(
        "swapped.geojson",
        r#"{"type":"Polygon","coordinates":[[[43.000,-78.790],[43.005,-78.790],[43.005,-78.789],[43.000,-78.789],[43.000,-78.790]]]}"#,
    );
    let out = eecpp(&["plan", "--map", swapped.to_str().unwrap(), "--json"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("inside a polar circle") && err.contains("swapped"), "{err}");
}
