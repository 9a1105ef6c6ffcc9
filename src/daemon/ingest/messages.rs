//! What the ingest thread is told (`ToIngest`), what it tells the policy
//! (`FromIngest`), and the live energy picture it publishes.

use super::*;

/// What the async side tells the ingest thread (times on the daemon clock).
#[derive(Debug)]
pub enum ToIngest {
    Armed {
        t: Duration,
        model: EnergyModel,
        note: String,
    },
    Disarmed {
        t: Duration,
        /// How the flight ended (e.g. "disarmed", "autopilot rebooted").
        ended: String,
    },
    /// A sample of the autopilot's battery monitor: pack current and voltage.
    Battery {
        t: Duration,
        amps: f64,
        volts: f64,
    },
    Position {
        t: Duration,
        pos: (f64, f64),
        /// Height above home, m.
        alt_m: f64,
    },
    Reached {
        t: Duration,
        seq: u16,
        pos: (f64, f64),
        takeoff: bool,
    },
    /// The vehicle left the mission (not AUTO): legs start again at the next waypoint.
    LeftMission,
    /// The mission's RTL or LAND was passed: the legs end, the landing begins.
    MissionEnd {
        t: Duration,
    },
    MissionChanged {
        t: Duration,
    },
    /// Label the legs that follow (calibration patterns); `None` clears it.
    Tag(Option<String>),
    /// Tags of particular legs by (from seq, to seq); `None` clears them.
    LegTags(Option<Arc<std::collections::HashMap<(u16, u16), String>>>),
    /// Carry on with flight `id`, left open by the daemon before this one;
    /// `gap_us` of flight time passed without samples.
    Resume {
        id: u64,
        gap_us: u64,
    },
    /// Close flight `id`, left open, from its samples: it will not be carried on.
    CloseInterrupted {
        id: u64,
        why: String,
    },
    /// Stop; with `keep_open` the open flight is flushed but left open for
    /// the next daemon to carry on (the vehicle is flying).
    Shutdown {
        reply: std::sync::mpsc::Sender<Option<FlightMeta>>,
        keep_open: bool,
    },
}

/// What the ingest thread reports.
#[derive(Debug, Clone)]
pub enum FromIngest {
    /// A flight opened at arming, or (`resumed`) carried on after a restart.
    FlightOpened {
        id: u64,
        resumed: bool,
    },
    Segment {
        flight: u64,
        segment: SegmentRecord,
    },
    FlightClosed {
        meta: Box<FlightMeta>,
    },
}

/// How the ADC is doing.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum AdcState {
    /// Not used (`source = "autopilot"`).
    #[default]
    Off,
    /// Delivering.
    Ok,
    /// Never delivered since the daemon started.
    Missing,
    /// Delivered, then stopped.
    Failed,
}

/// The ADC's health as shown by the status, the API and the ground station.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct AdcHealth {
    pub state: AdcState,
    /// Daemon-clock seconds when this state began.
    pub since_s: f64,
    /// The sampler's last fault, when not delivering.
    pub reason: Option<String>,
    /// Times the source in use changed.
    pub switches: u64,
}

/// The live energy picture.
#[derive(Clone, Debug, Default, Serialize)]
pub struct EnergyStatus {
    /// The source the flight's energy is integrated from now.
    pub source: Option<EnergySource>,
    pub adc: AdcHealth,
    /// The autopilot battery monitor's energy over the open flight, kJ.
    pub autopilot_flight_kj: Option<f64>,
    /// Autopilot battery samples received.
    pub autopilot_samples: u64,
    pub flight: Option<u64>,
    /// Energy of the open flight so far, kJ.
    pub flight_kj: f64,
    pub power_w: f64,
    pub current_a: f64,
    pub battery_v: f64,
    pub samples: u64,
    /// Clock time of the newest sample, µs.
    pub last_sample_us: u64,
    pub segments: u64,
    pub zero: Option<ZeroOffsets>,
    pub zero_error: Option<String>,
    pub store_errors: u64,
    pub last_store_error: Option<String>,
    pub dropped_samples: u64,
}
