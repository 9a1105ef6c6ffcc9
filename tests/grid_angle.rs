//! `eecpp plan --angle`: a geo area's grid turned by an angle still gives
//! missions in true coordinates inside the area and clear of its obstacles,
//! and assignment files the daemon reads in the same turned frame; `auto`
//! never does worse than 0°; cell maps and bad angles are refused clearly.

mod common;

use eecpp::plan::Assignment;
use geo::{Contains, Coord, LineString, Point, Polygon};

const FIELD: &str = "config/examples/field.geojson";
const STARTS: [&str; 6] =
    ["--start", "42.9998,-78.7900", "--start", "43.0008,-78.7900", "--start", "43.0002,-78.7880"];

fn eecpp(args: &[&str]) -> std::process::Output {
    common::eecpp().args(args).current_dir(env!("CARGO_MANIFEST_DIR")).output().expect("runs")
}

fn ring(v: &serde_json::Value) -> LineString<f64> {
    let pts: Vec<Coord<f64>> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|p| Coord { x: p[0].as_f64().unwrap(), y: p[1].as_f64().unwrap() })
        .collect();
    LineString::new(pts)
}

/// The field (with its hole) and the obstacles, in longitude/latitude.
fn field() -> (Polygon<f64>, Vec<Polygon<f64>>) {
    let path = format!("{}/{FIELD}", env!("CARGO_MANIFEST_DIR"));
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let mut area = None;
    let mut obstacles = Vec::new();
    for f in doc["features"].as_array().unwrap() {
        let g = &f["geometry"];
        if g["type"] != "Polygon" {
            continue;
        }
        let rings = g["coordinates"].as_array().unwrap();
        let outer = ring(&rings[0]);
        match f["properties"]["role"].as_str() {
            Some("obstacle") => obstacles.push(Polygon::new(outer, vec![])),
            _ => area = Some(Polygon::new(outer, rings[1..].iter().map(ring).collect())),
        }
    }
    (area.unwrap(), obstacles)
}

#[test]
fn a_turned_grid_flies_inside_the_area_and_the_daemon_reads_it_alike() {
    let dir = std::env::temp_dir().join(format!("eecpp-angle-{}", std::process::id()));
    let out_dir = dir.to_string_lossy().into_owned();
    let mut args = vec!["plan", "--area", FIELD, "--drones", "3", "--angle", "30", "--out"];
    args.push(&out_dir);
    args.extend(STARTS);
    let out = eecpp(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (area, obstacles) = field();
    for k in 1..=3 {
        let plan: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join(format!("drone-{k}.plan"))).unwrap(),
        )
        .unwrap();
        let text = std::fs::read_to_string(dir.join(format!("drone-{k}.assignment.json"))).unwrap();
        let a = Assignment::parse("assignment", &text).unwrap();
        assert_eq!(a.file.rotation_deg, 30.0);
        let waypoints: Vec<(f64, f64)> = plan["mission"]["items"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|it| it["command"] == 16)
            .map(|it| (it["params"][4].as_f64().unwrap(), it["params"][5].as_f64().unwrap()))
            .collect();
        assert!(waypoints.len() > 10, "drone {k}: {} waypoints", waypoints.len());
        for &(lat, lon) in &waypoints {
            let p = Point::new(lon, lat);
            assert!(area.contains(&p), "drone {k}: {lat},{lon} outside the field");
            assert!(
                !obstacles.iter().any(|o| o.contains(&p)),
                "drone {k}: {lat},{lon} on the mast"
            );
            let (x, y) = a.local(eecpp::area::LatLon { lat, lon });
            let cell = a.grid.cell_at_m(x, y);
            assert!(
                cell.is_some_and(|c| a.grid.is_free(c)),
                "drone {k}: the daemon puts {lat},{lon} on {cell:?}, not a free cell"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn auto_tries_angles_and_keeps_one_no_worse_than_zero() {
    let mut args = vec!["plan", "--area", FIELD, "--drones", "3", "--angle", "auto", "--json"];
    args.extend(STARTS);
    let out = eecpp(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let auto = &doc["grid_angle_auto"];
    let (chosen, at_zero) =
        (auto["max_kj"].as_f64().unwrap(), auto["at_zero_kj"].as_f64().unwrap());
    assert!(chosen <= at_zero, "{auto}");
    assert!(auto["tried"].as_array().unwrap().len() >= 6, "{auto}");
    assert_eq!(doc["fleet"]["max_kj"].as_f64().unwrap(), chosen);
    assert_eq!(doc["grid_angle_deg"], auto["chosen_deg"]);
}

#[test]
fn cell_maps_and_bad_angles_are_refused() {
    for (args, needle) in [
        (vec!["plan", "--area", "config/examples/area1.txt", "--angle", "30"], "geo area"),
        (vec!["plan", "--area", FIELD, "--angle", "north"], "auto or degrees"),
    ] {
        let out = eecpp(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle) && !err.contains("panicked"), "{args:?}: {err}");
    }
}
