//! The fleet file `eecpp pull --fleet` reads: each drone's name, API
//! address, read token and certificate fingerprint.
//!
//! ```toml
//! [[drone]]
//! name = "d1"
//! api = "https://192.168.4.11:8787"
//! token_file = "tokens/d1"        # or token = "…"; relative to this file
//! fingerprint = "AB:CD:…"         # as `eecpp status` prints it on the drone
//! ```

use super::fleet_store::check_name;
use crate::http_client::{Endpoint, Scheme};
use crate::tls_pin::Fingerprint;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// One drone to pull from.
#[derive(Clone, Debug)]
pub struct Drone {
    pub name: String,
    pub endpoint: Endpoint,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FleetToml {
    #[serde(default)]
    drone: Vec<DroneToml>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DroneToml {
    name: String,
    api: String,
    token: Option<String>,
    token_file: Option<PathBuf>,
    fingerprint: Option<String>,
}

/// Reads a fleet file; errors name the file, the drone and the field.
pub fn load(path: &Path) -> Result<Vec<Drone>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    parse(&text, path)
}

/// Parses a fleet file's text (`path` names it in errors and anchors `token_file`).
pub fn parse(text: &str, path: &Path) -> Result<Vec<Drone>, String> {
    let f: FleetToml = toml::from_str(text).map_err(|e| format!("{}: {e}", path.display()))?;
    if f.drone.is_empty() {
        return Err(format!("{}: no [[drone]] in it (each needs name and api)", path.display()));
    }
    let base = path.parent().unwrap_or(Path::new("."));
    let mut out: Vec<Drone> = Vec::new();
    for (k, d) in f.drone.into_iter().enumerate() {
        let at = format!("{}: drone {} ('{}')", path.display(), k + 1, d.name);
        check_name(&d.name).map_err(|e| format!("{at}: name: {e}"))?;
        if out.iter().any(|o| o.name == d.name) {
            return Err(format!("{at}: name: '{}' is listed twice", d.name));
        }
        let mut endpoint = Endpoint::parse(&d.api).map_err(|e| format!("{at}: api: {e}"))?;
        endpoint.token = match (d.token, d.token_file) {
            (Some(t), _) => Some(t.trim().to_string()),
            (None, Some(file)) => {
                let file = if file.is_absolute() { file } else { base.join(file) };
                let t = std::fs::read_to_string(&file)
                    .map_err(|e| format!("{at}: token_file {}: {e}", file.display()))?;
                Some(t.lines().next().unwrap_or("").trim().to_string())
            }
            (None, None) => None,
        };
        endpoint.pin = match d.fingerprint {
            Some(f) => Some(Fingerprint::parse(&f).map_err(|e| format!("{at}: fingerprint: {e}"))?),
            None => None,
        };
        if endpoint.scheme == Scheme::Https && endpoint.pin.is_none() {
            return Err(format!(
                "{at}: fingerprint: needed for https (run `eecpp status` on the drone and copy its certificate's SHA-256)"
            ));
        }
        out.push(Drone { name: d.name, endpoint });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fleet_file_names_what_is_wrong_with_it() {
        let p = Path::new("/field/fleet.toml");
        let fp = Fingerprint::of(b"x").to_string();
        let ok = format!(
            "[[drone]]\nname = \"d1\"\napi = \"https://10.0.0.1:8787\"\ntoken = \"abc\"\nfingerprint = \"{fp}\"\n\n[[drone]]\nname = \"d2\"\napi = \"http://127.0.0.1:9000\"\n"
        );
        let d = parse(&ok, p).unwrap();
        assert_eq!(d.len(), 2);
        assert_eq!(d[0].endpoint.pin, Some(Fingerprint::of(b"x")));
        assert_eq!(d[1].endpoint.port, 9000);
        for (text, wants) in [
            ("", "no [[drone]]"),
            ("[[drone]]\nname = \"a/b\"\napi = \"http://h:1\"\n", "name"),
            ("[[drone]]\nname = \"d\"\napi = \"10.0.0.1\"\n", "api"),
            ("[[drone]]\nname = \"d\"\napi = \"https://10.0.0.1\"\n", "fingerprint: needed"),
            ("[[drone]]\nname = \"d\"\napi = \"http://h:1\"\ncolour = 1\n", "colour"),
            (
                "[[drone]]\nname = \"d\"\napi = \"http://h:1\"\n[[drone]]\nname = \"d\"\napi = \"http://h:2\"\n",
                "twice",
            ),
        ] {
            let e = parse(text, p).unwrap_err();
            assert!(e.contains("/field/fleet.toml") && e.contains(wants), "{text}: {e}");
        }
    }
}
