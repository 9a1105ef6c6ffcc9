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
    let (_sitl, _twin, link, sim_link) = sitl_and_twin(10).await;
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
    // The bundled example as the README plans it: three drones' missions.
    let out = dir.join("example");
    let r = eecpp()
        .args(["plan", "--area", "config/examples/field.kml", "--camera", "phantom4pro"])
        .args(["--alt", "60", "--front-overlap", "75", "--side-overlap", "65", "--drones", "3"])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "eecpp plan: {}", String::from_utf8_lossy(&r.stderr));
    for k in 1..=3 {
        let m =
            read_wpl(&std::fs::read_to_string(out.join(format!("drone-{k}.waypoints"))).unwrap())
                .unwrap();
        let items = items_for(&m, Autopilot::ArduPilot);
        assert!(count(&items, cmd::DO_SET_CAM_TRIGG_DIST) >= 2, "drone {k} triggers");
        let (real, ours) = tokio::join!(round_trip(&link, &items), round_trip(&sim_link, &items));
        assert_same(&format!("SITL example drone {k}"), &items, &real);
        assert_same(&format!("simulator example drone {k}"), &items, &ours);
    }
    link.shutdown();
    sim_link.shutdown();
    let _ = std::fs::remove_dir_all(&dir);
}

/// A parameter name as MAVLink's 16-byte id.
fn param_id(name: &str) -> [u8; 16] {
    let mut id = [0u8; 16];
    for (d, c) in id.iter_mut().zip(name.bytes()) {
        *d = c;
    }
    id
}

/// Sends `request` up to 5 times, 2 s apart, until the vehicle answers with
/// a PARAM_VALUE for `name` that `accept` takes; that value, or `None`.
async fn param_exchange(
    link: &Link,
    request: &eecpp::mav::dialect::MavMessage,
    name: &str,
    accept: impl Fn(f32) -> bool,
) -> Option<f32> {
    use eecpp::mav::dialect::MavMessage;
    let mut rx = link.subscribe();
    for _ in 0..5 {
        link.send(request).await.expect("parameter request sent");
        let answer = tokio::time::timeout(Duration::from_secs(2), async {
            loop {
                if let Ok(inc) = rx.recv().await
                    && let MavMessage::PARAM_VALUE(p) = inc.msg
                    && p.param_id.to_str().unwrap_or("").trim_end_matches('\0') == name
                {
                    return p.param_value;
                }
            }
        })
        .await;
        if let Ok(v) = answer
            && accept(v)
        {
            return Some(v);
        }
    }
    None
}

/// A parameter's value as the vehicle behind `link` reports it (PARAM_REQUEST_READ).
async fn param_value(link: &Link, name: &str) -> Option<f32> {
    use eecpp::mav::dialect::{self as apm, MavMessage};
    let read = MavMessage::PARAM_REQUEST_READ(apm::PARAM_REQUEST_READ_DATA {
        target_system: 1,
        target_component: 1,
        param_id: param_id(name).into(),
        param_index: -1,
    });
    param_exchange(link, &read, name, |_| true).await
}

/// Sets a parameter on the vehicle behind `link` and waits for its echo.
async fn set_param(link: &Link, name: &str, value: f32) {
    use eecpp::mav::dialect::{self as apm, MavMessage};
    let set = MavMessage::PARAM_SET(apm::PARAM_SET_DATA {
        target_system: 1,
        target_component: 1,
        param_id: param_id(name).into(),
        param_value: value,
        param_type: apm::MavParamType::MAV_PARAM_TYPE_REAL32,
    });
    if param_exchange(link, &set, name, |v| v == value).await.is_none() {
        panic!("{name} was not set to {value}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_survey_with_distance_triggers_takes_the_photos_planned_on_sitl() {
    use eecpp::mav::dialect::MavMessage;
    let mut sitl = Sitl::start(10);
    // A servo-triggered camera (CAM1_TYPE 1); ArduPilot creates it at boot.
    // The restart is a hard kill: a value not yet written to SITL's storage
    // is lost (seen once on a loaded machine: no camera, 0 images), so the
    // value is read back after the reboot and set again if it is missing.
    let mut camera = None;
    for _ in 0..3 {
        let link = Link::start(LinkConfig::new(sitl.address(0))).unwrap();
        assert!(link.wait_up(Duration::from_secs(30)).await.is_some(), "{}", sitl.log_tail());
        camera = param_value(&link, "CAM1_TYPE").await;
        if camera == Some(1.0) {
            link.shutdown();
            break;
        }
        set_param(&link, "CAM1_TYPE", 1.0).await;
        tokio::time::sleep(Duration::from_secs(2)).await;
        link.shutdown();
        sitl.restart();
    }
    assert_eq!(camera, Some(1.0), "CAM1_TYPE did not survive a reboot in 3 tries");
    let dir = std::env::temp_dir().join(format!("eecpp-sitl-photos-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let kml = field_kml(&dir);
    let out = dir.join("plan");
    let r = eecpp()
        .args(["plan", "--area"])
        .arg(&kml)
        .args(["--camera", "rededge-mx", "--alt", "25", "--side-overlap", "40", "--json", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "eecpp plan: {}", String::from_utf8_lossy(&r.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    let planned = summary["fleet"]["photos"].as_u64().unwrap();
    let fly = mav_fly(&sitl.address(0), &out.join("drone-1.plan"));
    // CAMERA_FEEDBACK, one per image taken, on a port of its own.
    let watcher = Link::start(LinkConfig::new(sitl.address(2))).unwrap();
    let mut rx = watcher.subscribe();
    let images = std::sync::Arc::new(std::sync::Mutex::new(std::collections::BTreeSet::new()));
    let seen = images.clone();
    let counting = tokio::spawn(async move {
        loop {
            match rx.recv().await {
                Ok(inc) => {
                    if let MavMessage::CAMERA_FEEDBACK(f) = inc.msg {
                        seen.lock().unwrap().insert(f.img_idx);
                    }
                }
                Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {}
                Err(_) => break,
            }
        }
    });
    let (ok, text, err) = join(fly, Duration::from_secs(300)).await;
    assert!(ok, "the flight failed:\n{text}\n{err}\n{}", sitl.log_tail());
    tokio::time::sleep(Duration::from_secs(2)).await;
    counting.abort();
    watcher.shutdown();
    // CAMERA_FEEDBACK is a deferred message (two images close together can
    // share one); its image index counts every image since boot.
    let (reports, taken) = {
        let seen = images.lock().unwrap();
        (seen.len(), seen.last().map_or(0, |&i| u64::from(i)))
    };
    println!("{reports} CAMERA_FEEDBACK messages, last image index {taken}");
    println!("photos: planned {planned}, ArduCopter took {taken}\n{text}");
    // The count follows ArduPilot's rule (one at each run's start, one per
    // trigger distance as the crow flies, runs reached 2 m early): exact on
    // this field's long runs (44 of 44 when measured); 5 % allowed for
    // where a run's end falls.
    assert!(taken > 0, "no image was taken");
    let allowed = (planned as f64 * 0.05).ceil() as u64;
    assert!(
        taken.abs_diff(planned) <= allowed,
        "planned {planned} photos, ArduCopter took {taken}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
