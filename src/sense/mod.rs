//! Current sensing: four ACS712 hall-effect sensors, one per motor lead, read
//! by an ADS1115 over I²C (the paper's Fig. 1). Everything is generic over
//! embedded-hal's `I2c`, so the same code runs on the Raspberry Pi (rppal,
//! feature `rpi`), on `embedded-hal-mock` and on [`SimAds1115`].
//!
//! Pipeline: [`Sampler`] (own thread) → [`RawScan`] batches → [`Converter`]
//! (amps, saturation, battery volts) → `store::SampleRecord`, whose energy
//! integral (`store::Totals`) is the flight's energy.

mod acs712;
mod adc;
mod config;
mod convert;
pub mod fault_log;
#[cfg(feature = "rpi")]
mod rpi;
mod sampler;
mod sim_adc;
mod zero;

pub use acs712::{Acs712, SensorModel};
pub use adc::{AdcError, CurrentAdc};
pub use config::{
    ConfigError, DATA_RATES, FULL_SCALES, MissingAdc, SenseConfig, SourceMode, SupplyAdcConfig,
    ZeroConfig,
};
pub use convert::Converter;
#[cfg(feature = "rpi")]
pub use rpi::open_bus;
pub use sampler::{RawScan, Sampler, SamplerReport, SamplerStats, stall_limit};
pub use sim_adc::{Signal, SimAds1115, SimBus, SimFaults, SimI2cError};
pub use zero::{ZeroCalibrator, ZeroError, ZeroOffsets};
