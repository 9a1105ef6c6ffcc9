//! Missions written for a drone read back to the same waypoints, in both
//! formats, and match the QGroundControl file schema.

use eecpp::area::{self, LatLon, LoadOptions, Neighbourhood, parse_ascii};
use eecpp::energy::EnergyModel;
use eecpp::mission::{
    MissionEnd, MissionSettings, cmd, frame, mission_for_path, read_qgc_plan, read_wpl,
    turn_points, write_qgc_plan, write_wpl,
};
use eecpp::plan::{Problem, SolveOptions, solve};

fn field_mission(end: MissionEnd) -> (eecpp::mission::Mission, Vec<u32>, area::Area) {
    let a =
        area::load(std::path::Path::new("config/examples/field.geojson"), &LoadOptions::default())
            .unwrap();
    let p = Problem::closed_tour(&a.grid, a.starts[0], EnergyModel::PAPER).unwrap();
    let sol = solve(&p, &SolveOptions::default()).unwrap();
    let frame = *a.grid.frame().unwrap();
    let m = mission_for_path(
        &a.grid,
        &frame,
        &sol.path,
        &MissionSettings { alt_m: 25.0, speed_m_s: 6.0, end },
    );
    (m, sol.path, a)
}

#[test]
fn plan_round_trip_and_schema() {
    let (m, path, a) = field_mission(MissionEnd::Rtl);
    let doc = write_qgc_plan(&m);
    // Schema: what QGC checks when it opens a plan.
    assert_eq!(doc["fileType"], "Plan");
    assert_eq!(doc["version"], 1);
    assert_eq!(doc["mission"]["version"], 2);
    assert_eq!(doc["geoFence"]["version"], 2);
    assert_eq!(doc["rallyPoints"]["version"], 2);
    // ArduPilot's MAV_AUTOPILOT (QGC warns on 0, a generic firmware), a quadrotor.
    assert_eq!(doc["mission"]["firmwareType"], 3);
    assert_eq!(doc["mission"]["vehicleType"], 2);
    assert_eq!(
        eecpp::mission::write_qgc_plan_for(&m, eecpp::mission::FIRMWARE_PX4)["mission"]["firmwareType"],
        12
    );
    let home = doc["mission"]["plannedHomePosition"].as_array().unwrap();
    assert_eq!(home.len(), 3);
    let items = doc["mission"]["items"].as_array().unwrap();
    for (k, it) in items.iter().enumerate() {
        assert_eq!(it["type"], "SimpleItem");
        assert_eq!(it["doJumpId"], k + 1);
        assert_eq!(it["params"].as_array().unwrap().len(), 7);
        assert!(it["command"].is_u64() && it["frame"].is_u64() && it["autoContinue"].is_boolean());
    }
    assert_eq!(items[0]["command"], cmd::NAV_TAKEOFF);
    assert_eq!(items.last().unwrap()["command"], cmd::NAV_RETURN_TO_LAUNCH);
    let wp = items.iter().find(|i| i["command"] == cmd::NAV_WAYPOINT).unwrap();
    assert_eq!(wp["frame"], frame::GLOBAL_RELATIVE_ALT);
    assert_eq!(wp["params"][6], 25.0);
    // Round trip through text.
    let text = serde_json::to_string_pretty(&doc).unwrap();
    let back = read_qgc_plan(&text).unwrap();
    assert_eq!(back.home, m.home);
    assert_eq!(back.waypoints(), m.waypoints());
    assert_eq!(back.items.len(), m.items.len());
    // An unset parameter (a waypoint's yaw) comes back as ArduPilot stores
    // it, 0; from a PX4 plan as unset (null, NaN).
    let px4 = read_qgc_plan(
        &serde_json::to_string(&eecpp::mission::write_qgc_plan_for(
            &m,
            eecpp::mission::FIRMWARE_PX4,
        ))
        .unwrap(),
    )
    .unwrap();
    for ((x, y), z) in back.items.iter().zip(&m.items).zip(&px4.items) {
        assert_eq!((x.command, x.frame, x.alt), (y.command, y.frame, y.alt));
        for ((p, q), r) in x.params.iter().zip(&y.params).zip(&z.params) {
            assert!(p == q || (q.is_nan() && *p == 0.0), "{p} for {q}");
            assert!(r == q || (r.is_nan() && q.is_nan()), "{r} for {q} in the PX4 plan");
        }
    }
    // The .plan and .waypoints of one mission carry the same items, yaw included.
    let wpl = read_wpl(&write_wpl(&m)).unwrap();
    assert_eq!(wpl.items.len(), back.items.len());
    for (x, y) in wpl.items.iter().zip(&back.items) {
        assert_eq!((x.command, x.frame, x.params), (y.command, y.frame, y.params));
    }
    // One waypoint per turn point of the flown path, home (first and last)
    // included: RTL flies to where the copter armed, so the home cell is a
    // waypoint of its own at both ends.
    let tp = turn_points(&a.grid, &path);
    assert_eq!(m.waypoints().len(), tp.len());
    assert_eq!(m.waypoints().first(), m.waypoints().last());
}

#[test]
fn wpl_round_trip() {
    let (m, _, _) = field_mission(MissionEnd::Land);
    let text = write_wpl(&m);
    assert!(text.starts_with("QGC WPL 110\n0\t1\t0\t16\t"));
    let back = read_wpl(&text).unwrap();
    assert!((back.home.lat - m.home.lat).abs() < 1e-8 && (back.home.lon - m.home.lon).abs() < 1e-8);
    let (a, b) = (back.waypoints(), m.waypoints());
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert!((x.lat - y.lat).abs() < 1e-8 && (x.lon - y.lon).abs() < 1e-8);
    }
    assert_eq!(back.items.last().unwrap().command, cmd::NAV_LAND);
    assert_eq!(back.speed_m_s, 6.0);
}

#[test]
fn every_cell_centre_stays_on_the_mission_legs() {
    // Merged waypoints must not cut corners: each flown cell centre lies on a leg.
    let a = parse_ascii("t", "S......\n.##....\n.......\n", 10.0, Neighbourhood::Eight).unwrap();
    let p = Problem::closed_tour(&a.grid, a.starts[0], EnergyModel::PAPER).unwrap();
    let sol = solve(&p, &SolveOptions::default()).unwrap();
    let frame = eecpp::area::LocalFrame::new(LatLon { lat: 10.0, lon: 10.0 });
    let g = a.grid.clone().georeferenced(0.0, 0.0, Some(frame));
    let m = mission_for_path(&g, &frame, &sol.path, &MissionSettings::default());
    let mut pts = vec![frame.to_local(m.home)];
    pts.extend(m.waypoints().iter().map(|&w| frame.to_local(w)));
    pts.push(frame.to_local(m.home));
    for &c in &sol.path {
        let q = g.centre_m(c);
        let on_leg = pts.windows(2).any(|w| {
            let (a, b) = (w[0], w[1]);
            let cross = (b.0 - a.0) * (q.1 - a.1) - (b.1 - a.1) * (q.0 - a.0);
            let dot = (q.0 - a.0) * (b.0 - a.0) + (q.1 - a.1) * (b.1 - a.1);
            let len2 = (b.0 - a.0).powi(2) + (b.1 - a.1).powi(2);
            cross.abs() < 1e-3 * len2.sqrt().max(1.0) && dot >= -1e-6 && dot <= len2 + 1e-6
        });
        assert!(on_leg, "cell {} is off every leg", g.cell(c));
    }
}

#[test]
fn bad_mission_files_are_clear_errors() {
    assert!(read_qgc_plan("{").unwrap_err().message.contains("JSON"));
    assert!(read_qgc_plan(r#"{"fileType":"Plan"}"#).unwrap_err().message.contains("mission"));
    let complex = r#"{"fileType":"Plan","mission":{"plannedHomePosition":[1,2,3],"items":[{"type":"ComplexItem"}]}}"#;
    assert!(read_qgc_plan(complex).unwrap_err().message.contains("not supported"));
    assert!(read_wpl("hello\n").unwrap_err().message.contains("QGC WPL"));
    assert!(
        read_wpl("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\n")
            .unwrap_err()
            .message
            .contains("line 2: 10 fields")
    );
    assert!(
        read_wpl("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\tx\t2\t0\t1\n")
            .unwrap_err()
            .message
            .contains("latitude 'x'")
    );
}
