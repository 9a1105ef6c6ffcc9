//! Running a real ArduCopter SITL per test, through the start script it
//! ships with (loopback only), and watching what the vehicle reports: an
//! observer on SERIAL2 records the track, every STATUSTEXT, MISSION_CURRENT
//! and the arming state, independently of the program under test.

#![allow(dead_code)]

use eecpp::area::{LatLon, LocalFrame};
use eecpp::mav::dialect::MavMessage;
use eecpp::mav::{Link, LinkConfig};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Where SITL lives (`EECPP_SITL_DIR`: a folder with `arducopter`,
/// `copter.parm` and `start.sh`). A missing SITL fails the test: this suite
/// exists to run against it.
pub fn sitl_dir() -> PathBuf {
    let dir = std::env::var_os("EECPP_SITL_DIR").map(PathBuf::from).unwrap_or_else(|| {
        panic!(
            "EECPP_SITL_DIR is not set: point it at an ArduCopter SITL folder holding arducopter, copter.parm and start.sh (e.g. EECPP_SITL_DIR=../shared/sitl)"
        )
    });
    for f in ["arducopter", "copter.parm", "start.sh"] {
        assert!(
            dir.join(f).is_file(),
            "EECPP_SITL_DIR={}: {f} is missing (it must hold arducopter, copter.parm and start.sh)",
            dir.display()
        );
    }
    dir.canonicalize().unwrap_or(dir)
}

/// SITL's default home (start.sh's): the UB campus example.
pub const HOME: LatLon = LatLon { lat: 43.0008, lon: -78.7890 };

static NEXT_INSTANCE: AtomicU32 = AtomicU32::new(0);

/// One running ArduCopter SITL.
pub struct Sitl {
    pub instance: u32,
    pub speedup: u32,
    pub run: PathBuf,
    pid: Option<u32>,
}

impl Sitl {
    /// Starts a fresh SITL (factory parameters, its own run folder and
    /// instance number) at `speedup` × real time. It boots once a client
    /// connects to SERIAL0.
    pub fn start(speedup: u32) -> Sitl {
        // Instances from 20 up, apart from any SITL a developer runs by hand.
        let instance =
            20 + NEXT_INSTANCE.fetch_add(1, Ordering::SeqCst) + (std::process::id() % 7) * 10;
        let run =
            std::env::temp_dir().join(format!("eecpp-sitl-{}-{instance}", std::process::id()));
        let _ = std::fs::remove_dir_all(&run);
        std::fs::create_dir_all(&run).expect("the SITL run folder");
        let mut s = Sitl { instance, speedup, run, pid: None };
        s.launch();
        s
    }

    fn launch(&mut self) {
        let dir = sitl_dir();
        let out = Command::new(dir.join("start.sh"))
            .arg(&self.run)
            .arg(self.instance.to_string())
            .arg(self.speedup.to_string())
            .output()
            .expect("start.sh runs");
        assert!(out.status.success(), "start.sh failed: {}", String::from_utf8_lossy(&out.stderr));
        let pid: u32 = String::from_utf8_lossy(&out.stdout)
            .trim()
            .parse()
            .unwrap_or_else(|_| panic!("start.sh printed no pid: {:?}", out.stdout));
        self.pid = Some(pid);
    }

    /// TCP port of SERIAL0 (the ground station's; must connect first), 1 or 2.
    pub fn port(&self, serial: u32) -> u16 {
        let base = 5760 + 10 * self.instance;
        (match serial {
            0 => base,
            1 => base + 2,
            _ => base + 3,
        }) as u16
    }

    pub fn address(&self, serial: u32) -> String {
        format!("tcpout:127.0.0.1:{}", self.port(serial))
    }

    /// Kills SITL (as a crash or power loss of the autopilot would).
    pub fn kill(&mut self) {
        if let Some(pid) = self.pid.take() {
            let _ = std::process::Command::new("kill").args(["-KILL", &pid.to_string()]).status();
            // Wait until its ports are free again.
            let t0 = Instant::now();
            while t0.elapsed() < Duration::from_secs(5)
                && std::path::Path::new(&format!("/proc/{pid}")).exists()
            {
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    }

    /// Starts it again on the same run folder (parameters and mission kept):
    /// an autopilot that rebooted.
    pub fn restart(&mut self) {
        self.kill();
        self.launch();
    }

    /// SITL's own log, for failure messages.
    pub fn log_tail(&self) -> String {
        let text = std::fs::read_to_string(self.run.join("sitl.log")).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(20)..].join("\n")
    }
}

impl Drop for Sitl {
    fn drop(&mut self) {
        self.kill();
        let _ = std::fs::remove_dir_all(&self.run);
    }
}

/// Metres between two positions (local plane about `a`).
pub fn metres(a: LatLon, b: LatLon) -> f64 {
    let (e, n) = LocalFrame::new(a).to_local(b);
    e.hypot(n)
}

/// One recorded position.
#[derive(Clone, Copy, Debug)]
pub struct TrackPoint {
    pub at: Instant,
    pub pos: LatLon,
    pub rel_alt_m: f64,
    pub armed: bool,
}

/// What the vehicle reported to the observer.
#[derive(Default, Debug)]
pub struct Record {
    pub track: Vec<TrackPoint>,
    /// (severity, text) of every STATUSTEXT.
    pub texts: Vec<(u8, String)>,
    /// MISSION_CURRENT seq while armed, on change.
    pub current: Vec<u16>,
    pub reached: Vec<u16>,
    pub armed: bool,
}

impl Record {
    /// STATUSTEXTs of severity CRITICAL (2) or worse containing `what`.
    pub fn critical(&self, what: &str) -> usize {
        self.texts.iter().filter(|(s, t)| *s <= 2 && t.contains(what)).count()
    }
}

/// A third client on SERIAL2 that only watches.
pub struct Observer {
    pub link: Link,
    pub record: Arc<Mutex<Record>>,
    task: tokio::task::JoinHandle<()>,
}

impl Observer {
    pub async fn attach(address: String) -> Observer {
        let link = Link::start(LinkConfig {
            system_id: 254,
            component_id: 158,
            ..LinkConfig::new(address)
        })
        .expect("observer link");
        let record = Arc::new(Mutex::new(Record::default()));
        let mut rx = link.subscribe();
        let telemetry = link.telemetry();
        let r = record.clone();
        let task = tokio::spawn(async move {
            while let Ok(inc) = rx.recv().await {
                let t = telemetry.borrow().clone();
                let Ok(mut rec) = r.lock() else { break };
                rec.armed = t.armed;
                match &inc.msg {
                    MavMessage::GLOBAL_POSITION_INT(p) if p.lat != 0 || p.lon != 0 => {
                        rec.track.push(TrackPoint {
                            at: Instant::now(),
                            pos: LatLon {
                                lat: f64::from(p.lat) / 1e7,
                                lon: f64::from(p.lon) / 1e7,
                            },
                            rel_alt_m: f64::from(p.relative_alt) / 1000.0,
                            armed: t.armed,
                        });
                    }
                    MavMessage::STATUSTEXT(s) => {
                        let text = s.text.to_str().unwrap_or("").trim_end_matches('\0').to_string();
                        rec.texts.push((s.severity as u8, text));
                    }
                    MavMessage::MISSION_CURRENT(c)
                        if t.armed && rec.current.last() != Some(&c.seq) =>
                    {
                        rec.current.push(c.seq);
                    }
                    MavMessage::MISSION_ITEM_REACHED(m) if rec.reached.last() != Some(&m.seq) => {
                        rec.reached.push(m.seq);
                    }
                    _ => {}
                }
            }
        });
        Observer { link, record, task }
    }

    pub fn snapshot<T>(&self, f: impl FnOnce(&Record) -> T) -> T {
        let r = self.record.lock().unwrap_or_else(|e| e.into_inner());
        f(&r)
    }

    /// Waits until the observer's link sees the vehicle in the given state.
    pub async fn wait_armed(&self, armed: bool, limit: Duration) -> bool {
        let mut rx = self.link.telemetry();
        tokio::time::timeout(limit, rx.wait_for(|t| t.armed == armed)).await.is_ok()
    }
}

impl Drop for Observer {
    fn drop(&mut self) {
        self.task.abort();
        self.link.shutdown();
    }
}

/// A command running the built `eecpp`.
pub fn eecpp() -> Command {
    Command::new(env!("CARGO_BIN_EXE_eecpp"))
}

/// A survey planned with `eecpp plan` on an ASCII map whose launch cell
/// `S` is placed on SITL's home; returns the output folder.
pub fn plan_survey(dir: &Path, name: &str, map: &str, alt_m: f64) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let rows: Vec<&str> = map.lines().filter(|l| !l.trim().is_empty()).collect();
    let (r, c) = rows
        .iter()
        .enumerate()
        .find_map(|(r, l)| l.find('S').map(|c| (r, c)))
        .expect("the map has an S");
    let cell = 10.0;
    let origin = LocalFrame::new(HOME).to_geo(-(c as f64 + 0.5) * cell, (r as f64 + 0.5) * cell);
    let map_path = dir.join(format!("{name}.txt"));
    std::fs::write(&map_path, map).unwrap();
    let out = dir.join(name);
    let r = eecpp()
        .args(["plan", "--map"])
        .arg(&map_path)
        .arg("--origin")
        .arg(format!("{:.8},{:.8}", origin.lat, origin.lon))
        .args(["--alt", &alt_m.to_string(), "--speed", "5", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "eecpp plan: {}", String::from_utf8_lossy(&r.stderr));
    out
}

/// A running `eecpp daemon` (the binary) with its log.
pub struct DaemonProcess {
    pub child: Child,
    pub api: String,
    pub log: Arc<Mutex<Vec<String>>>,
    pub config: PathBuf,
}

/// Writes a daemon config for SITL: the autopilot's clock (SITL runs
/// faster than real time), the API on a free loopback port.
pub fn daemon_config(dir: &Path, link: &str, assignment: Option<&Path>, extra: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let store = dir.join("store");
    let assignment =
        assignment.map(|a| format!("assignment = \"{}\"\n", a.display())).unwrap_or_default();
    let text = format!(
        "[link]\naddress = \"{link}\"\nclock = \"autopilot\"\n\n[store]\ndir = \"{}\"\n\n[replan]\n{assignment}\n[api]\nbind = \"127.0.0.1:0\"\n\n{extra}\n",
        store.display()
    );
    let path = dir.join("eecpp.toml");
    std::fs::write(&path, text).unwrap();
    path
}

impl DaemonProcess {
    /// Starts `eecpp daemon --config` and waits until its API is up.
    pub fn start(config: &Path) -> DaemonProcess {
        let mut child = eecpp()
            .args(["daemon", "--config"])
            .arg(config)
            .env("EECPP_LOG", "info")
            .stderr(Stdio::piped())
            .stdout(Stdio::null())
            .spawn()
            .expect("eecpp daemon starts");
        let log = Arc::new(Mutex::new(Vec::new()));
        let (tx, rx) = std::sync::mpsc::channel();
        let stderr = child.stderr.take().expect("stderr");
        let l = log.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if let Some(i) = line.find("API on http://") {
                    let _ = tx.send(line[i + 7..].trim().to_string());
                }
                if let Ok(mut v) = l.lock() {
                    v.push(line);
                }
            }
        });
        let api = rx.recv_timeout(Duration::from_secs(20)).unwrap_or_else(|_| {
            panic!("the daemon did not start its API: {:?}", log.lock().map(|v| v.clone()))
        });
        DaemonProcess { child, api, log, config: config.to_path_buf() }
    }

    pub fn log_text(&self) -> String {
        self.log.lock().map(|v| v.join("\n")).unwrap_or_default()
    }

    pub fn log_count(&self, what: &str) -> usize {
        self.log.lock().map(|v| v.iter().filter(|l| l.contains(what)).count()).unwrap_or(0)
    }

    /// GET a JSON document from the API.
    pub fn get(&self, path: &str) -> serde_json::Value {
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .timeout_global(Some(Duration::from_secs(10)))
            .build()
            .into();
        let mut r = agent.get(&format!("{}{path}", self.api)).call().expect("the API answers");
        let text = r.body_mut().read_to_string().unwrap_or_default();
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}: {text}"))
    }

    /// POST to the API; returns (status, body).
    pub fn post(&self, path: &str, body: &str) -> (u16, String) {
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .timeout_global(Some(Duration::from_secs(30)))
            .build()
            .into();
        let mut r = agent
            .post(&format!("{}{path}", self.api))
            .header("Content-Type", "application/json")
            .send(body)
            .expect("the API answers");
        (r.status().as_u16(), r.body_mut().read_to_string().unwrap_or_default())
    }

    /// SIGTERM, then wait for it to exit.
    pub fn stop(&mut self) -> std::process::ExitStatus {
        let _ = std::process::Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        let t0 = Instant::now();
        loop {
            if let Ok(Some(s)) = self.child.try_wait() {
                return s;
            }
            if t0.elapsed() > Duration::from_secs(20) {
                let _ = self.child.kill();
                return self.child.wait().expect("daemon exits");
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for DaemonProcess {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.stop();
        }
    }
}

/// `eecpp mav --connect ADDRESS fly MISSION`, run to its end in a thread;
/// returns (exit success, stdout, stderr).
pub fn mav_fly(address: &str, mission: &Path) -> std::thread::JoinHandle<(bool, String, String)> {
    let address = address.to_string();
    let mission = mission.to_path_buf();
    std::thread::spawn(move || {
        let out = eecpp()
            .args(["mav", "--connect", &address, "fly"])
            .arg(&mission)
            .output()
            .expect("eecpp mav fly runs");
        (
            out.status.success(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    })
}

/// Waits for a thread's result, polling so the async runtime keeps going.
pub async fn join<T: Send + 'static>(h: std::thread::JoinHandle<T>, limit: Duration) -> T {
    let t0 = Instant::now();
    while !h.is_finished() {
        assert!(t0.elapsed() < limit, "did not finish within {limit:?}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    h.join().expect("the thread ran to its end")
}

/// Our own simulated autopilot (ArduCopter flavour) at SITL's home and
/// speed, with an observer on a second port: run beside SITL on the same
/// scenario so the two can be compared report by report.
pub struct Twin {
    pub sim: eecpp::sim::SimAutopilot,
    pub obs: Observer,
}

/// A fresh SITL and our simulator side by side, each with a link that is up.
pub async fn sitl_and_twin(speedup: u32) -> (Sitl, Twin, eecpp::mav::Link, eecpp::mav::Link) {
    use eecpp::mav::{Link, LinkConfig};
    let sitl = Sitl::start(speedup);
    let twin = Twin::start(speedup).await;
    let link = Link::start(LinkConfig::new(sitl.address(0))).unwrap();
    let sim_link = Link::start(LinkConfig::new(twin.sim.address())).unwrap();
    assert!(link.wait_up(Duration::from_secs(30)).await.is_some(), "{}", sitl.log_tail());
    assert!(sim_link.wait_up(Duration::from_secs(10)).await.is_some());
    (sitl, twin, link, sim_link)
}

impl Twin {
    pub async fn start(speedup: u32) -> Twin {
        let sim = eecpp::sim::SimAutopilot::start(eecpp::sim::SimConfig {
            home: HOME,
            time_scale: f64::from(speedup),
            ..eecpp::sim::SimConfig::default()
        })
        .await
        .expect("the simulated autopilot starts");
        let obs = Observer::attach(sim.add_port().await.expect("a second port")).await;
        Twin { sim, obs }
    }
}
