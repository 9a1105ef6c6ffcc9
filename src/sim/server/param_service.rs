//! The parameter protocol over `sim::params`, and MAVFTP refused at once.

use super::*;

#[allow(deprecated)]
impl Session {
    pub(super) fn param_value(&self, name: &str, value: f32, index: u16) {
        let mut id = [0u8; 16];
        for (d, c) in id.iter_mut().zip(name.bytes()) {
            *d = c;
        }
        self.send(MavMessage::PARAM_VALUE(apm::PARAM_VALUE_DATA {
            param_value: value,
            param_count: crate::sim::params::count(),
            param_index: index,
            param_id: id.into(),
            param_type: apm::MavParamType::MAV_PARAM_TYPE_REAL32,
        }));
    }

    /// A MAVFTP NAK "UnknownCommand" (error code 7) for any request, echoing
    /// its sequence number and opcode.
    pub(super) fn ftp_nak(&self, f: &apm::FILE_TRANSFER_PROTOCOL_DATA) {
        let req = &f.payload;
        let mut payload = [0u8; 251];
        let seq = u16::from_le_bytes([req[0], req[1]]).wrapping_add(1);
        payload[0..2].copy_from_slice(&seq.to_le_bytes());
        payload[2] = req[2]; // session
        payload[3] = 129; // NAK
        payload[4] = 1; // one data byte: the error
        payload[5] = req[3]; // the opcode refused
        payload[12] = 7; // UnknownCommand
        self.send(MavMessage::FILE_TRANSFER_PROTOCOL(apm::FILE_TRANSFER_PROTOCOL_DATA {
            target_network: 0,
            target_system: self.client.0,
            target_component: self.client.1,
            payload,
        }));
    }

    /// PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET.
    pub(super) fn handle_param(&mut self, msg: &MavMessage) {
        match msg {
            MavMessage::PARAM_REQUEST_LIST(_) => {
                for i in 0..crate::sim::params::count() {
                    let p = self.shared.vehicle.lock().ok().and_then(|v| {
                        crate::sim::params::by_index(&v, self.shared.cfg.system_id, i)
                    });
                    if let Some((name, value)) = p {
                        self.param_value(name, value, i);
                    }
                }
            }
            MavMessage::PARAM_REQUEST_READ(r) => {
                let sys = self.shared.cfg.system_id;
                let name = param_name(&r.param_id);
                let found = self.shared.vehicle.lock().ok().and_then(|v| {
                    if r.param_index >= 0 {
                        crate::sim::params::by_index(&v, sys, r.param_index as u16)
                            .map(|(n, x)| (n.to_string(), x, r.param_index as u16))
                    } else {
                        crate::sim::params::by_name(&v, sys, &name)
                            .map(|(i, x)| (name.clone(), x, i))
                    }
                });
                // An unknown name gets no answer, as on ArduPilot.
                if let Some((n, x, i)) = found {
                    self.param_value(&n, x, i);
                }
            }
            MavMessage::PARAM_SET(p) => {
                let sys = self.shared.cfg.system_id;
                let name = param_name(&p.param_id);
                let now =
                    self.shared.vehicle.lock().ok().and_then(|mut v| {
                        crate::sim::params::set(&mut v, sys, &name, p.param_value)
                    });
                if let Some((i, x)) = now {
                    self.param_value(&name, x, i);
                }
            }
            _ => {}
        }
    }
}

/// A parameter name from its 16-byte, NUL-padded field.
pub(super) fn param_name(id: &mavlink::types::CharArray<16>) -> String {
    id.to_str().unwrap_or("").trim_end_matches('\0').to_string()
}
