//! # Options and link URLs
//!
//! [`MavlinkConfig`] holds every option with its default; [`MavlinkConfig::validate`]
//! refuses impossible values with the value in the message.
//! URLs: `udpin:HOST:PORT` (listen; the back end can send only after it
//! has heard its peer), `udpout:HOST:PORT` (send to), `tcpout:HOST:PORT`
//! (connect to). `serial:` is refused: the mavlink crate is built without
//! its serial transport here (it would link libudev); put a router
//! (MAVProxy, mavlink-router) between a serial port and the node.

use std::time::Duration;

use crate::error::MavlinkError;
use crate::frame::{GeoReference, Origin, finite3};
use crate::setpoint::{Geofence, Limits};

/// Which autopilot, for its mode numbers and its arming sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Autopilot {
    /// PX4: OFFBOARD (custom main mode 6) after setpoints stream, then arm.
    Px4,
    /// ArduPilot Copter: GUIDED (custom mode 4), arm, NAV_TAKEOFF, then setpoints.
    ArduPilot,
}

impl std::str::FromStr for Autopilot {
    type Err = MavlinkError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "px4" => Ok(Autopilot::Px4),
            "ardupilot" | "arducopter" => Ok(Autopilot::ArduPilot),
            _ => Err(MavlinkError::BadOption { name: "autopilot", value: s.to_string(), reason: "px4 or ardupilot" }),
        }
    }
}

/// What a command is sent as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetpointKind {
    /// Velocity + acceleration feed-forward, type_mask 1031 (the default).
    VelocityAccel,
    /// Position + velocity + acceleration, type_mask 1024 (the position
    /// extrapolated from the command's instant).
    PositionVelocityAccel,
}

/// A parsed link URL.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkUrl {
    /// Listen for UDP on this address.
    UdpIn(String),
    /// Send UDP to this address.
    UdpOut(String),
    /// Connect by TCP to this address.
    TcpOut(String),
}

impl LinkUrl {
    /// The URL parsed: `udpin:`, `udpout:` or `tcpout:` and a `HOST:PORT` whose port is 1 to 65535.
    pub fn parse(url: &str) -> Result<LinkUrl, MavlinkError> {
        let bad = |reason: &str| MavlinkError::BadUrl { url: url.to_string(), reason: reason.to_string() };
        let (scheme, addr) =
            url.split_once(':').ok_or_else(|| bad("expected udpin:HOST:PORT, udpout:HOST:PORT or tcpout:HOST:PORT"))?;
        let (host, port) = addr.rsplit_once(':').ok_or_else(|| bad("expected HOST:PORT after the scheme"))?;
        if host.is_empty() {
            return Err(bad("empty host"));
        }
        match port.parse::<u16>() {
            Ok(p) if p > 0 => {}
            _ => return Err(bad("the port must be a number from 1 to 65535")),
        }
        match scheme {
            "udpin" => Ok(LinkUrl::UdpIn(addr.to_string())),
            "udpout" | "udp" => Ok(LinkUrl::UdpOut(addr.to_string())),
            "tcpout" | "tcp" => Ok(LinkUrl::TcpOut(addr.to_string())),
            "serial" => Err(bad(
                "serial links are not built in (mavlink's transport-direct-serial is off); route the serial port to UDP with MAVProxy or mavlink-router",
            )),
            "tcpin" => {
                Err(bad("tcpin (waiting for a TCP client) is not supported; use tcpout: to the autopilot or a router"))
            }
            _ => Err(bad("unknown scheme; expected udpin, udpout or tcpout")),
        }
    }

    /// The mavlink crate's address for this URL; UDP reads time out after `read_timeout`
    /// (TCP's after 100 ms, the crate's own) so the reader thread can stop.
    pub(crate) fn address(&self, read_timeout: Duration) -> mavlink::ConnectionAddress {
        use mavlink::{TcpConfig, TcpMode, UdpConfig, UdpMode};
        match self {
            LinkUrl::UdpIn(a) => UdpConfig::new(a.clone(), UdpMode::Udpin).read_timeout(read_timeout).into(),
            LinkUrl::UdpOut(a) => UdpConfig::new(a.clone(), UdpMode::Udpout).read_timeout(read_timeout).into(),
            LinkUrl::TcpOut(a) => TcpConfig::new(a.clone(), TcpMode::TcpOut).into(),
        }
    }
}

/// Every option of the back end.
#[derive(Debug, Clone, PartialEq)]
pub struct MavlinkConfig {
    /// The link (see [`LinkUrl::parse`]).
    pub url: String,
    /// PX4 or ArduPilot.
    pub autopilot: Autopilot,
    /// How the vehicle's frame sits in the swarm frame. Default: mode (a), offset 0.
    pub origin: Origin,
    /// Velocity + acceleration (default) or position + velocity + acceleration.
    pub setpoint_kind: SetpointKind,
    /// SET_POSITION_TARGET_LOCAL_NED rate (Hz). Default 20; more than 2 (PX4's minimum).
    pub setpoint_rate_hz: f64,
    /// Rate asked for LOCAL_POSITION_NED, ATTITUDE (and GLOBAL_POSITION_INT in mode (b)) (Hz). Default 30.
    pub telemetry_rate_hz: f64,
    /// Silence of the autopilot's heartbeat after which it is lost and the back end holds (s). Default 1.5.
    pub heartbeat_timeout_s: f64,
    /// Wait for the first autopilot heartbeat and positions (s). Default 10.
    pub connect_timeout_s: f64,
    /// Wait for one COMMAND_ACK (s). Default 1.5.
    pub ack_timeout_s: f64,
    /// Resends of a command without an ACK. Default 2 (3 attempts).
    pub ack_retries: u32,
    /// With no `command()` for this long, the back end holds (s). Default 1.0.
    pub command_timeout_s: f64,
    /// PX4: how long setpoints stream before OFFBOARD is asked (s). Default 1.5; more than 1.
    pub prestream_s: f64,
    /// Wait for the takeoff altitude (s). Default 30.
    pub takeoff_timeout_s: f64,
    /// On `stop()` / drop: how long the hold setpoint streams before the threads end (s). Default 0.5.
    pub stop_hold_s: f64,
    /// Speed and acceleration limits.
    pub limits: Limits,
    /// The box the vehicle must stay in (swarm frame). Default none.
    pub geofence: Option<Geofence>,
    /// Our system id. Default 1 (a companion computer shares its vehicle's).
    pub system_id: u8,
    /// Our component id. Default 191 (MAV_COMP_ID_ONBOARD_COMPUTER).
    pub component_id: u8,
    /// Accept only this autopilot system id. Default: the first autopilot heard.
    pub target_system: Option<u8>,
}

impl MavlinkConfig {
    /// The defaults above for a link and an autopilot.
    pub fn new(url: impl Into<String>, autopilot: Autopilot) -> Self {
        MavlinkConfig {
            url: url.into(),
            autopilot,
            origin: Origin::LocalOffset([0.0; 3]),
            setpoint_kind: SetpointKind::VelocityAccel,
            setpoint_rate_hz: 20.0,
            telemetry_rate_hz: 30.0,
            heartbeat_timeout_s: 1.5,
            connect_timeout_s: 10.0,
            ack_timeout_s: 1.5,
            ack_retries: 2,
            command_timeout_s: 1.0,
            prestream_s: 1.5,
            takeoff_timeout_s: 30.0,
            stop_hold_s: 0.5,
            limits: Limits::default(),
            geofence: None,
            system_id: 1,
            component_id: 191,
            target_system: None,
        }
    }

    /// Ok, or the first impossible option: the URL, rates, timeouts, limits, geofence, origin.
    pub fn validate(&self) -> Result<LinkUrl, MavlinkError> {
        let url = LinkUrl::parse(&self.url)?;
        let pos = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(MavlinkError::BadOption { name, value: v.to_string(), reason: "must be finite and > 0" })
            }
        };
        pos("setpoint_rate_hz", self.setpoint_rate_hz)?;
        if self.setpoint_rate_hz <= 2.0 || self.setpoint_rate_hz > 1000.0 {
            return Err(MavlinkError::BadOption {
                name: "setpoint_rate_hz",
                value: self.setpoint_rate_hz.to_string(),
                reason: "must be above 2 Hz (PX4's offboard minimum) and at most 1000 Hz",
            });
        }
        pos("telemetry_rate_hz", self.telemetry_rate_hz)?;
        pos("heartbeat_timeout_s", self.heartbeat_timeout_s)?;
        pos("connect_timeout_s", self.connect_timeout_s)?;
        pos("ack_timeout_s", self.ack_timeout_s)?;
        pos("command_timeout_s", self.command_timeout_s)?;
        pos("takeoff_timeout_s", self.takeoff_timeout_s)?;
        pos("stop_hold_s", self.stop_hold_s)?;
        pos("limits.max_speed", self.limits.max_speed)?;
        pos("limits.max_accel", self.limits.max_accel)?;
        if !(self.prestream_s.is_finite() && self.prestream_s > 1.0) {
            return Err(MavlinkError::BadOption {
                name: "prestream_s",
                value: self.prestream_s.to_string(),
                reason: "must be more than 1 s (PX4 needs setpoints for over 1 s before OFFBOARD)",
            });
        }
        if let Some(g) = &self.geofence
            && (!finite3(g.min) || !finite3(g.max) || (0..3).any(|k| g.min[k] >= g.max[k]))
        {
            return Err(MavlinkError::BadOption {
                name: "geofence",
                value: format!("{g:?}"),
                reason: "corners must be finite with min < max on every axis",
            });
        }
        match self.origin {
            Origin::LocalOffset(o) if !finite3(o) => {
                return Err(MavlinkError::BadOption {
                    name: "origin",
                    value: format!("{o:?}"),
                    reason: "must be finite",
                });
            }
            Origin::Global(GeoReference { lat_deg, lon_deg, alt_m })
                if !(lat_deg.is_finite() && lon_deg.is_finite() && alt_m.is_finite() && lat_deg.abs() <= 90.0) =>
            {
                return Err(MavlinkError::BadOption {
                    name: "origin",
                    value: format!("{lat_deg}, {lon_deg}, {alt_m}"),
                    reason: "latitude in [-90, 90], all finite",
                });
            }
            _ => {}
        }
        Ok(url)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls() {
        assert_eq!(LinkUrl::parse("udpin:0.0.0.0:14540").unwrap(), LinkUrl::UdpIn("0.0.0.0:14540".into()));
        assert_eq!(LinkUrl::parse("udpout:127.0.0.1:14580").unwrap(), LinkUrl::UdpOut("127.0.0.1:14580".into()));
        assert_eq!(LinkUrl::parse("tcpout:localhost:5760").unwrap(), LinkUrl::TcpOut("localhost:5760".into()));
        for bad in ["", "udpin", "udpin:", "udpin:1.2.3.4", "udpin:1.2.3.4:0", "udpin:1.2.3.4:70000", "ftp:a:1", ":1"] {
            let e = LinkUrl::parse(bad).unwrap_err();
            assert!(matches!(e, MavlinkError::BadUrl { .. }), "{bad}: {e}");
        }
        let e = LinkUrl::parse("serial:/dev/ttyACM0:57600").unwrap_err().to_string();
        assert!(e.contains("serial"), "{e}");
    }

    #[test]
    fn impossible_options_are_refused() {
        let ok = MavlinkConfig::new("udpin:0.0.0.0:14540", Autopilot::Px4);
        assert!(ok.validate().is_ok());
        let mut c = ok.clone();
        c.setpoint_rate_hz = 0.0;
        assert!(c.validate().unwrap_err().to_string().contains("setpoint_rate_hz"));
        c.setpoint_rate_hz = 2.0;
        assert!(c.validate().unwrap_err().to_string().contains("2 Hz"));
        let mut c = ok.clone();
        c.telemetry_rate_hz = f64::NAN;
        assert!(c.validate().is_err());
        let mut c = ok.clone();
        c.prestream_s = 1.0;
        assert!(c.validate().is_err());
        let mut c = ok.clone();
        c.geofence = Some(Geofence { min: [0.0; 3], max: [1.0, 1.0, 0.0] });
        assert!(c.validate().unwrap_err().to_string().contains("geofence"));
        let mut c = ok.clone();
        c.origin = Origin::Global(GeoReference { lat_deg: 91.0, lon_deg: 0.0, alt_m: 0.0 });
        assert!(c.validate().is_err());
        let mut c = ok;
        c.limits.max_speed = -1.0;
        assert!(c.validate().is_err());
        assert!("px5".parse::<Autopilot>().is_err());
        assert_eq!("ardupilot".parse::<Autopilot>().unwrap(), Autopilot::ArduPilot);
    }
}
