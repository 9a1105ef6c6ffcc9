//! The grid angle of a geo area: `eecpp plan --angle auto` against the
//! east/north grid (0°) on the bundled field, for one and three drones,
//! run as a user runs it (the binary, `--json`). `cargo bench --bench grid_angle`.

use std::process::Command;

fn main() {
    let exe = env!("CARGO_BIN_EXE_eecpp");
    let field = format!("{}/config/examples/field.geojson", env!("CARGO_MANIFEST_DIR"));
    let starts = [
        "--start",
        "42.9998,-78.7900",
        "--start",
        "43.0008,-78.7900",
        "--start",
        "43.0002,-78.7880",
    ];
    println!(
        "{:<10} {:>9} {:>14} {:>12} {:>8} {:>7} {:>8}",
        "drones", "angle", "dearest kJ", "at 0° kJ", "change", "tried", "time s"
    );
    for drones in [1usize, 3] {
        let mut args = vec!["plan", "--area", field.as_str(), "--angle", "auto", "--json"];
        args.extend(&starts[..2 * drones]);
        let out = Command::new(exe).args(&args).output().expect("runs eecpp");
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let doc: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
        let a = &doc["grid_angle_auto"];
        let (best, zero) =
            (a["max_kj"].as_f64().unwrap_or(0.0), a["at_zero_kj"].as_f64().unwrap_or(1.0));
        println!(
            "{drones:<10} {:>8.1}° {best:>14.2} {zero:>12.2} {:>+7.2}% {:>7} {:>8.1}",
            a["chosen_deg"].as_f64().unwrap_or(0.0),
            (best / zero - 1.0) * 100.0,
            a["tried"].as_array().map_or(0, Vec::len),
            a["seconds"].as_f64().unwrap_or(0.0)
        );
    }
}
