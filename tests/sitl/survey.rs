//! Camera-driven surveys on a real ArduCopter: missions planned from a KML
//! area with a camera, with distance and per-cell triggers, upload to SITL
//! and to our simulator alike and come back from SITL as sent — the
//! trigger distance, the "shoot at once" flag and DO_DIGICAM_CONTROL's
//! shoot command (param5, sent unscaled in MISSION_ITEM_INT) included;
//! ArduPilot gives such commands back in frame 0 (GLOBAL) with param5 still
//! unscaled, and so does our simulator.

use crate::harness::*;
use eecpp::area::LocalFrame;
use eecpp::mav::mission::{TransferConfig, download, items_for, upload};
use eecpp::mav::{Autopilot, Link, LinkConfig};
use eecpp::mission::{MissionItem, cmd, frame, read_wpl};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A KML field around SITL's home: 80 × 50 m with a 12 m pond, launch at home.
fn field_kml(dir: &Path) -> PathBuf {
    let f = LocalFrame::new(HOME);
    let ring = |pts: &[(f64, f64)]| {
        pts.iter()
            .map(|&(e, n)| {
                let p = f.to_geo(e, n);
                format!("{:.8},{:.8},0", p.lon, p.lat)
            })
            .collect::<Vec<_>>()
            .join(" ")
    };
    let outer = ring(&[(-5.0, -5.0), (75.0, -5.0), (75.0, 45.0), (-5.0, 45.0), (-5.0, -5.0)]);
    let hole = ring(&[(30.0, 15.0), (42.0, 15.0), (42.0, 27.0), (30.0, 27.0), (30.0, 15.0)]);
    let text = format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<kml xmlns="http://www.opengis.net/kml/2.2"><Document>
<Placemark><name>field</name><Polygon>
<outerBoundaryIs><LinearRing><coordinates>{outer}</coordinates></LinearRing></outerBoundaryIs>
<innerBoundaryIs><LinearRing><coordinates>{hole}</coordinates></LinearRing></innerBoundaryIs>
</Polygon></Placemark>
<Placemark><name>launch</name><Point><coordinates>{:.8},{:.8}</coordinates></Point></Placemark>
</Document></kml>"#,
        HOME.lon, HOME.lat
    );
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join("field.kml");
    std::fs::write(&path, text).unwrap();
    path
}

/// `eecpp plan` with a camera; returns drone 1's mission items and the summary.
fn plan_with_camera(
    dir: &Path,
    kml: &Path,
    extra: &[&str],
) -> (Vec<MissionItem>, serde_json::Value) {
    let out = dir.join(extra.join("_").replace(['-', ' '], ""));
    let r = eecpp()
        .args(["plan", "--area"])
        .arg(kml)
        .args(["--camera", "rededge-mx", "--speed", "5", "--json", "--out"])
        .arg(&out)
        .args(extra)
        .output()
        .unwrap();
    assert!(r.status.success(), "eecpp plan: {}", String::from_utf8_lossy(&r.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    let m = read_wpl(&std::fs::read_to_string(out.join("drone-1.waypoints")).unwrap()).unwrap();
    (items_for(&m, Autopilot::ArduPilot), summary)
}

/// Uploads `items` and downloads them again.
async fn round_trip(link: &Link, items: &[MissionItem]) -> Vec<MissionItem> {
    let up = upload(link, items, &TransferConfig::default()).await.expect("upload");
    assert_eq!(up.items, items.len());
    let (back, _) = download(link, &TransferConfig::default()).await.expect("download");
    back
}

fn assert_same(what: &str, sent: &[MissionItem], back: &[MissionItem]) {
    assert_eq!(back.len(), sent.len(), "{what}: item count");
    for (k, (a, b)) in sent.iter().zip(back).enumerate().skip(1) {
        assert_eq!(a.command, b.command, "{what} item {k}");
        match a.command {
            cmd::DO_SET_CAM_TRIGG_DIST => {
                // ArduPilot keeps commands without a position in frame 0.
                assert_eq!(b.frame, frame::GLOBAL, "{what} item {k}");
                assert!((a.params[0] - b.params[0]).abs() < 1e-3, "{what} item {k}: {b:?}");
                assert_eq!(a.params[2], b.params[2], "{what} item {k}: trigger at once");
            }
            cmd::DO_DIGICAM_CONTROL => {
                assert_eq!(b.lat, 1.0, "{what} item {k}: shoot command (param5) {b:?}");
            }
            cmd::NAV_WAYPOINT => {
                let d = metres(
                    eecpp::area::LatLon { lat: a.lat, lon: a.lon },
                    eecpp::area::LatLon { lat: b.lat, lon: b.lon },
                );
                assert!(d < 0.01, "{what} item {k} moved {d} m");
            }
            _ => {}
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn camera_missions_from_a_kml_area_upload_to_sitl_and_the_simulator_alike() {
    let sitl = Sitl::start(10);
    let twin = Twin::start(10).await;
    let link = Link::start(LinkConfig::new(sitl.address(0))).unwrap();
    let sim_link = Link::start(LinkConfig::new(twin.sim.address())).unwrap();
    assert!(link.wait_up(Duration::from_secs(30)).await.is_some(), "{}", sitl.log_tail());
    assert!(sim_link.wait_up(Duration::from_secs(10)).await.is_some());
    let dir = std::env::temp_dir().join(format!("eecpp-sitl-survey-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let kml = field_kml(&dir);
    let (distance, s1) = plan_with_camera(&dir, &kml, &["--alt", "20"]);
    let (cell, s2) = plan_with_camera(
        &dir,
        &kml,
        &["--alt", "40", "--front-overlap", "50", "--trigger", "cell"],
    );
    let count = |items: &[MissionItem], c: u16| items.iter().filter(|i| i.command == c).count();
    println!(
        "distance: {} items, {} trigger items, {} photos planned; cell: {} items, {} shots",
        distance.len(),
        count(&distance, cmd::DO_SET_CAM_TRIGG_DIST),
        s1["fleet"]["photos"],
        cell.len(),
        count(&cell, cmd::DO_DIGICAM_CONTROL)
    );
    assert!(count(&distance, cmd::DO_SET_CAM_TRIGG_DIST) >= 2);
    assert_eq!(
        count(&cell, cmd::DO_DIGICAM_CONTROL) as u64,
        s2["fleet"]["photos"].as_u64().unwrap(),
        "one shot per cell, as the summary counts them"
    );
    assert_eq!(s2["drones"][0]["cells"], s2["fleet"]["photos"]);
    for (what, items) in [("distance", &distance), ("cell", &cell)] {
        let (real, ours) = tokio::join!(round_trip(&link, items), round_trip(&sim_link, items));
        assert_same(&format!("SITL {what}"), items, &real);
        assert_same(&format!("simulator {what}"), items, &ours);
    }
    link.shutdown();
    sim_link.shutdown();
    let _ = std::fs::remove_dir_all(&dir);
}
