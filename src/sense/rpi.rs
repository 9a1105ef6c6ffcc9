//! The Raspberry Pi's I²C bus through rppal (feature `rpi`).

/// Opens an I²C bus by device path (`/dev/i2c-1`). Uses `I2c::with_bus`,
/// which needs no access to /proc/cpuinfo (hidden by the hardened unit).
pub fn open_bus(path: &str) -> Result<rppal::i2c::I2c, String> {
    let bus: u8 = path
        .strip_prefix("/dev/i2c-")
        .and_then(|n| n.parse().ok())
        .ok_or_else(|| format!("'{path}' is not an I²C device path like /dev/i2c-1"))?;
    rppal::i2c::I2c::with_bus(bus).map_err(|e| format!("{path}: {e}"))
}
