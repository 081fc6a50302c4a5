//! # Commands: COMMAND_LONG out, COMMAND_ACK back
//!
//! A command is answered by the COMMAND_ACK of the same command from the
//! autopilot's system, aimed at us. Through a router (MAVProxy) the link
//! also carries ACKs of the router's own commands (GET_HOME_POSITION,
//! SET_MESSAGE_INTERVAL): an ACK counts only when its command matches and
//! its `target_system`/`target_component` (MAVLink 2 extension fields) are
//! ours, or are both 0 (an autopilot that does not fill them).
//! MAV_RESULT_IN_PROGRESS is not final: the wait goes on.

use mavlink::MavHeader;
use mavlink::dialects::common::{COMMAND_ACK_DATA, MavCmd, MavResult};

/// What a COMMAND_ACK means for a command we wait on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AckVerdict {
    /// Not an answer to our command (another command, sender or target).
    NotOurs,
    /// Ours but not final (MAV_RESULT_IN_PROGRESS).
    InProgress,
    /// Ours and final: this result.
    Final(MavResult),
}

/// The verdict on `ack` (sent with `header`) for `command` sent by
/// `(our_system, our_component)` to the autopilot `autopilot_system`.
pub fn match_ack(
    header: &MavHeader,
    ack: &COMMAND_ACK_DATA,
    command: MavCmd,
    autopilot_system: u8,
    our_system: u8,
    our_component: u8,
) -> AckVerdict {
    if ack.command != command || header.system_id != u32::from(autopilot_system) {
        return AckVerdict::NotOurs;
    }
    let unfilled = ack.target_system == 0 && ack.target_component == 0;
    let ours = ack.target_system == our_system && (ack.target_component == our_component || ack.target_component == 0);
    if !(unfilled || ours) {
        return AckVerdict::NotOurs;
    }
    if ack.result == MavResult::MAV_RESULT_IN_PROGRESS { AckVerdict::InProgress } else { AckVerdict::Final(ack.result) }
}

/// The MAVLink name of a result, e.g. "MAV_RESULT_DENIED".
pub fn result_name(r: MavResult) -> String {
    format!("{r:?}")
}

/// The MAVLink name of a command, e.g. "MAV_CMD_DO_SET_MODE".
pub fn command_name(c: MavCmd) -> String {
    format!("{c:?}")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ack(command: MavCmd, result: MavResult, ts: u8, tc: u8) -> COMMAND_ACK_DATA {
        COMMAND_ACK_DATA { command, result, target_system: ts, target_component: tc, ..Default::default() }
    }
    fn from(sys: u32) -> MavHeader {
        MavHeader { system_id: sys, component_id: 1, sequence: 0 }
    }
    const ARM: MavCmd = MavCmd::MAV_CMD_COMPONENT_ARM_DISARM;
    const OK: MavResult = MavResult::MAV_RESULT_ACCEPTED;

    #[test]
    fn matches_command_sender_and_target() {
        assert_eq!(match_ack(&from(1), &ack(ARM, OK, 1, 191), ARM, 1, 1, 191), AckVerdict::Final(OK));
        // Another command.
        assert_eq!(
            match_ack(&from(1), &ack(MavCmd::MAV_CMD_DO_SET_MODE, OK, 1, 191), ARM, 1, 1, 191),
            AckVerdict::NotOurs
        );
        // Another sender (a second vehicle on the link).
        assert_eq!(match_ack(&from(2), &ack(ARM, OK, 1, 191), ARM, 1, 1, 191), AckVerdict::NotOurs);
        // The router's own command (MAVProxy is system 255).
        assert_eq!(match_ack(&from(1), &ack(ARM, OK, 255, 230), ARM, 1, 1, 191), AckVerdict::NotOurs);
        // Unfilled targets (MAVLink 1 or an old autopilot) count.
        assert_eq!(
            match_ack(&from(1), &ack(ARM, MavResult::MAV_RESULT_DENIED, 0, 0), ARM, 1, 1, 191),
            AckVerdict::Final(MavResult::MAV_RESULT_DENIED)
        );
        assert_eq!(
            match_ack(&from(1), &ack(ARM, MavResult::MAV_RESULT_IN_PROGRESS, 1, 191), ARM, 1, 1, 191),
            AckVerdict::InProgress
        );
    }

    #[test]
    fn names() {
        assert_eq!(result_name(MavResult::MAV_RESULT_TEMPORARILY_REJECTED), "MAV_RESULT_TEMPORARILY_REJECTED");
        assert_eq!(command_name(MavCmd::MAV_CMD_DO_SET_MODE), "MAV_CMD_DO_SET_MODE");
    }
}
