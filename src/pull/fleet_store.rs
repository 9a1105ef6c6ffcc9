//! The ground's fleet store: one directory holding what was pulled from
//! each drone, laid out as on the drone so every part is an ordinary store:
//!
//! ```text
//! DIR/fleet.json                 {"schema": 1}: marks a fleet store
//! DIR/<drone>/store/             an ordinary energy store (flights/, fits.log, index)
//! DIR/<drone>/calibration.json   the drone's applied calibration, if any
//! DIR/<drone>/incoming/          transfers not yet verified (<id>.log.part)
//! ```
//!
//! Flights keep the drone's ids, so they are keyed by drone and flight id
//! and several drones never collide.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Version of the fleet layout.
pub const SCHEMA: u32 = 1;

#[derive(Serialize, Deserialize)]
struct FleetFile {
    schema: u32,
}

/// Whether `dir` is a fleet store (it has `fleet.json`).
pub fn is_fleet_store(dir: &Path) -> bool {
    dir.join("fleet.json").is_file()
}

/// Checks a drone's name: it becomes a directory name.
pub fn check_name(name: &str) -> Result<(), String> {
    let ok = !name.is_empty()
        && name.len() <= 64
        && !name.starts_with('.')
        && name.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "drone name '{name}': use 1–64 letters, digits, '-', '_' or '.', not starting with '.'"
        ))
    }
}

/// Makes `dir` a fleet store (or checks that it is one of ours).
pub fn create(dir: &Path) -> Result<(), String> {
    let marker = dir.join("fleet.json");
    match std::fs::read_to_string(&marker) {
        Ok(text) => {
            let f: FleetFile = serde_json::from_str(&text)
                .map_err(|e| format!("{}: not a fleet store marker ({e})", marker.display()))?;
            if f.schema > SCHEMA {
                return Err(format!(
                    "{}: written by a newer eecpp (fleet schema {}; this build understands {SCHEMA})",
                    marker.display(),
                    f.schema
                ));
            }
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            if dir.join("store.json").exists() {
                return Err(format!(
                    "{} is a drone's energy store, not a fleet store: pull into another directory",
                    dir.display()
                ));
            }
            std::fs::create_dir_all(dir)
                .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
            crate::store::write_atomically(&marker, format!("{{\"schema\": {SCHEMA}}}\n"))
        }
        Err(e) => Err(format!("{}: {e}", marker.display())),
    }
}

/// A drone's part of the fleet store.
pub fn drone_dir(dir: &Path, name: &str) -> PathBuf {
    dir.join(name)
}

/// The ordinary store of a drone's flights.
pub fn drone_store(dir: &Path, name: &str) -> PathBuf {
    drone_dir(dir, name).join("store")
}

/// The drones in a fleet store, by name.
pub fn drones(dir: &Path) -> Result<Vec<String>, String> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))? {
        let entry = entry.map_err(|e| format!("{}: {e}", dir.display()))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if check_name(&name).is_ok() && entry.path().join("store").join("store.json").is_file() {
            out.push(name);
        }
    }
    out.sort();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_that_could_escape_the_directory_are_refused() {
        for good in ["d1", "drone-2", "north_field.3"] {
            assert!(check_name(good).is_ok(), "{good}");
        }
        for bad in ["", "..", ".hidden", "a/b", "a b", &"x".repeat(65)] {
            let e = check_name(bad).unwrap_err();
            assert!(e.contains("drone name"), "{e}");
        }
    }
}
