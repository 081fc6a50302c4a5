//! # Errors of the MAVLink back end
//!
//! Every variant carries the offending value or the command and result, so
//! a message alone says what went wrong.

/// What the MAVLink back end could not do.
#[derive(Debug, thiserror::Error)]
pub enum MavlinkError {
    /// A connection URL that the back end does not understand.
    #[error("bad MAVLink URL {url:?}: {reason}")]
    BadUrl {
        /// The URL as given.
        url: String,
        /// Why it was refused.
        reason: String,
    },
    /// An option out of its range.
    #[error("bad option {name} = {value}: {reason}")]
    BadOption {
        /// The option's name.
        name: &'static str,
        /// Its value, printed.
        value: String,
        /// What it must be.
        reason: &'static str,
    },
    /// The link could not be opened.
    #[error("cannot open MAVLink link {url}: {source}")]
    Connect {
        /// The URL.
        url: String,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// No HEARTBEAT from an autopilot (type not GCS, autopilot not INVALID) in time.
    #[error("no autopilot HEARTBEAT within {seconds} s on {url}")]
    NoHeartbeat {
        /// The URL.
        url: String,
        /// How long it waited.
        seconds: f64,
    },
    /// A message the autopilot never sent in time.
    #[error("no {what} from the autopilot within {seconds} s")]
    NoTelemetry {
        /// The message's name.
        what: &'static str,
        /// How long it waited.
        seconds: f64,
    },
    /// A command answered with a COMMAND_ACK whose result is not MAV_RESULT_ACCEPTED.
    #[error("{command} refused by the autopilot: {result}")]
    CommandRejected {
        /// The command's name (MAV_CMD_...).
        command: String,
        /// The result's name (MAV_RESULT_...).
        result: String,
    },
    /// A command that no matching COMMAND_ACK answered.
    #[error("{command}: no COMMAND_ACK within {seconds} s ({attempts} attempts)")]
    NoAck {
        /// The command's name (MAV_CMD_...).
        command: String,
        /// The wait per attempt (s).
        seconds: f64,
        /// How many times it was sent.
        attempts: u32,
    },
    /// The autopilot's heartbeat stopped: the back end holds.
    #[error("autopilot heartbeat lost: none for {age:.2} s (timeout {timeout} s); holding")]
    HeartbeatLost {
        /// Seconds since the last one.
        age: f64,
        /// The configured timeout (s).
        timeout: f64,
    },
    /// The latest position is older than the heartbeat timeout.
    #[error("stale {what}: the latest is {age:.2} s old")]
    StaleState {
        /// The message's name.
        what: &'static str,
        /// Its age (s).
        age: f64,
    },
    /// A NaN or infinite number in an input.
    #[error("non-finite {what}: {value:?}")]
    NonFinite {
        /// What it was.
        what: &'static str,
        /// The value.
        value: [f64; 3],
    },
    /// The takeoff did not reach its altitude in time.
    #[error("takeoff to {altitude} m not reached within {seconds} s (at {reached:.2} m)")]
    TakeoffTimeout {
        /// The altitude asked for (m above the local origin).
        altitude: f64,
        /// How long it waited (s).
        seconds: f64,
        /// The altitude reached (m).
        reached: f64,
    },
    /// `command` before `start`.
    #[error("the vehicle is not started: call start() before command()")]
    NotStarted,
    /// The back end was stopped.
    #[error("the MAVLink back end is stopped")]
    Stopped,
    /// Writing to the link failed.
    #[error("sending {what} failed: {reason}")]
    Send {
        /// The message.
        what: &'static str,
        /// The error.
        reason: String,
    },
}
