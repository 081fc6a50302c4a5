//! # Setpoints: type_mask, limits, geofence
//!
//! A command `u` (m/s², ENU) becomes a SET_POSITION_TARGET_LOCAL_NED in
//! MAV_FRAME_LOCAL_NED. The velocity setpoint integrates `u` from the
//! vehicle's measured velocity at the instant of the command,
//! `v_sp(t) = v_meas(t_c) + u (t − t_c)`, and `u` itself goes as the
//! acceleration feed-forward. **\[choice\]** Integrating rather than
//! `v_meas(t) + u T` (T the setpoint period): with a velocity loop
//! `v' = (v_sp − v)/τ + a_ff`, the latter asks for `u (1 + T/τ)` (17 % too
//! much at T = 50 ms, τ = 0.3 s) and feeds measurement noise and latency
//! straight into the setpoint; the former gives `v' = u` when the vehicle
//! follows, and re-anchoring on the measured velocity at every control tick
//! keeps the setpoint from winding up when it does not.
//!
//! POSITION_TARGET_TYPEMASK bits (1 = ignore the field): 1, 2, 4 position
//! x, y, z; 8, 16, 32 velocity; 64, 128, 256 acceleration; 512 force (the
//! acceleration fields are a force); 1024 yaw; 2048 yaw rate.

use crate::frame::enu_to_ned;

/// 1031 = 1 + 2 + 4 + 1024: ignore position and yaw; velocity, acceleration
/// (not force) and yaw rate (sent as 0: hold the heading) are used.
pub const TYPE_MASK_VELOCITY_ACCEL: u16 = 1031;
/// 1024: ignore yaw only; position, velocity, acceleration and yaw rate (0) are used.
pub const TYPE_MASK_POSITION_VELOCITY_ACCEL: u16 = 1024;
/// 1472 = 64 + 128 + 256 + 1024: a position hold, position and (zero)
/// velocity used, acceleration and yaw ignored, yaw rate 0.
pub const TYPE_MASK_POSITION_HOLD: u16 = 1472;

/// Bounds on what is sent. Defaults: 5 m/s, 3 m/s² (a cautious multicopter).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// The largest speed of a velocity setpoint (m/s, the Euclidean norm).
    pub max_speed: f64,
    /// The largest acceleration feed-forward (m/s², the Euclidean norm).
    pub max_accel: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits { max_speed: 5.0, max_accel: 3.0 }
    }
}

/// `v` scaled down to norm `max` if longer, direction kept.
pub fn clamp_norm(v: [f64; 3], max: f64) -> [f64; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if n > max && n > 0.0 { [v[0] * max / n, v[1] * max / n, v[2] * max / n] } else { v }
}

/// An axis-aligned box of the swarm frame (ENU, m) the vehicle must stay in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geofence {
    /// The lowest corner.
    pub min: [f64; 3],
    /// The highest corner.
    pub max: [f64; 3],
}

impl Geofence {
    /// Whether `p` is inside the box (its faces included).
    pub fn contains(&self, p: [f64; 3]) -> bool {
        (0..3).all(|k| p[k] >= self.min[k] && p[k] <= self.max[k])
    }
}

/// One SET_POSITION_TARGET_LOCAL_NED's fields, in the vehicle's local NED frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoint {
    /// POSITION_TARGET_TYPEMASK bits.
    pub type_mask: u16,
    /// Position (m, local NED); ignored under [`TYPE_MASK_VELOCITY_ACCEL`].
    pub position: [f64; 3],
    /// Velocity (m/s, NED).
    pub velocity: [f64; 3],
    /// Acceleration feed-forward (m/s², NED).
    pub accel: [f64; 3],
}

/// The setpoint of a command `u` (ENU) issued `dt` seconds ago, when the
/// vehicle was at `p0` (its local frame, ENU axes) with velocity `v0`:
/// `u_c = clamp(u, max_accel)`, `v = clamp(v0 + u_c dt, max_speed)` and,
/// with `with_position`, `p = p0 + v0 dt + u_c dt²/2`. When the speed limit
/// bites, the feed-forward is dropped (it would push past the limit).
pub fn accel_setpoint(
    limits: &Limits,
    with_position: bool,
    p0: [f64; 3],
    v0: [f64; 3],
    u: [f64; 3],
    dt: f64,
) -> Setpoint {
    let uc = clamp_norm(u, limits.max_accel);
    let raw = [v0[0] + uc[0] * dt, v0[1] + uc[1] * dt, v0[2] + uc[2] * dt];
    let v = clamp_norm(raw, limits.max_speed);
    let accel = if v == raw { uc } else { [0.0; 3] };
    let p = [
        p0[0] + v0[0] * dt + 0.5 * uc[0] * dt * dt,
        p0[1] + v0[1] * dt + 0.5 * uc[1] * dt * dt,
        p0[2] + v0[2] * dt + 0.5 * uc[2] * dt * dt,
    ];
    Setpoint {
        type_mask: if with_position { TYPE_MASK_POSITION_VELOCITY_ACCEL } else { TYPE_MASK_VELOCITY_ACCEL },
        position: if with_position { enu_to_ned(p) } else { [0.0; 3] },
        velocity: enu_to_ned(v),
        accel: enu_to_ned(accel),
    }
}

/// The hold setpoint at a local NED position: that position, zero velocity.
pub fn hold_setpoint(position_ned: [f64; 3]) -> Setpoint {
    Setpoint { type_mask: TYPE_MASK_POSITION_HOLD, position: position_ned, velocity: [0.0; 3], accel: [0.0; 3] }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::PositionTargetTypemask as M;

    #[test]
    fn type_masks_are_the_documented_bits() {
        let va = M::POSITION_TARGET_TYPEMASK_X_IGNORE
            | M::POSITION_TARGET_TYPEMASK_Y_IGNORE
            | M::POSITION_TARGET_TYPEMASK_Z_IGNORE
            | M::POSITION_TARGET_TYPEMASK_YAW_IGNORE;
        assert_eq!(va.bits(), TYPE_MASK_VELOCITY_ACCEL);
        assert_eq!(M::POSITION_TARGET_TYPEMASK_YAW_IGNORE.bits(), TYPE_MASK_POSITION_VELOCITY_ACCEL);
        let hold = M::POSITION_TARGET_TYPEMASK_AX_IGNORE
            | M::POSITION_TARGET_TYPEMASK_AY_IGNORE
            | M::POSITION_TARGET_TYPEMASK_AZ_IGNORE
            | M::POSITION_TARGET_TYPEMASK_YAW_IGNORE;
        assert_eq!(hold.bits(), TYPE_MASK_POSITION_HOLD);
        // None of them sets FORCE: the acceleration fields are accelerations.
        for m in [TYPE_MASK_VELOCITY_ACCEL, TYPE_MASK_POSITION_VELOCITY_ACCEL, TYPE_MASK_POSITION_HOLD] {
            assert_eq!(m & M::POSITION_TARGET_TYPEMASK_FORCE_SET.bits(), 0);
        }
    }

    #[test]
    fn clamping_keeps_direction() {
        assert_eq!(clamp_norm([3.0, 4.0, 0.0], 10.0), [3.0, 4.0, 0.0]);
        let c = clamp_norm([3.0, 4.0, 0.0], 1.0);
        assert!((c[0] - 0.6).abs() < 1e-12 && (c[1] - 0.8).abs() < 1e-12);
        assert_eq!(clamp_norm([0.0; 3], 0.0), [0.0; 3]);
    }

    #[test]
    fn accel_setpoint_integrates_from_the_measured_velocity() {
        let l = Limits { max_speed: 5.0, max_accel: 2.0 };
        // 1 m/s east, u = 1 m/s² north, 0.5 s on: v = (1, 0.5, 0) ENU = (0.5, 1, 0) NED.
        let s = accel_setpoint(&l, false, [0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], 0.5);
        assert_eq!(s.type_mask, 1031);
        assert_eq!(s.velocity, [0.5, 1.0, -0.0]);
        assert_eq!(s.accel, [1.0, 0.0, -0.0]);
        // Too large an acceleration is clamped to 2 m/s².
        let s = accel_setpoint(&l, false, [0.0; 3], [0.0; 3], [0.0, 0.0, 10.0], 0.1);
        assert!((s.accel[2] + 2.0).abs() < 1e-12 && (s.velocity[2] + 0.2).abs() < 1e-12, "{s:?}");
        // At the speed limit the velocity is clamped and the feed-forward dropped.
        let s = accel_setpoint(&l, false, [0.0; 3], [4.9, 0.0, 0.0], [2.0, 0.0, 0.0], 1.0);
        assert!((s.velocity[1] - 5.0).abs() < 1e-12 && s.accel == [0.0; 3], "{s:?}");
    }

    #[test]
    fn position_velocity_accel_extrapolates() {
        let s = accel_setpoint(&Limits::default(), true, [1.0, 2.0, 3.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0], 1.0);
        assert_eq!(s.type_mask, 1024);
        // p = (1 + 1, 2 + 1, 3) ENU = (3, 2, -3) NED.
        assert_eq!(s.position, [3.0, 2.0, -3.0]);
    }

    #[test]
    fn geofence_box() {
        let g = Geofence { min: [-10.0, -10.0, 0.0], max: [10.0, 10.0, 20.0] };
        assert!(g.contains([0.0, 0.0, 5.0]));
        assert!(g.contains([10.0, -10.0, 0.0]));
        assert!(!g.contains([10.1, 0.0, 5.0]));
        assert!(!g.contains([0.0, 0.0, -0.1]));
        assert!(!g.contains([f64::NAN, 0.0, 1.0]));
    }

    #[test]
    fn hold_is_zero_velocity_at_a_position() {
        let h = hold_setpoint([1.0, 2.0, -3.0]);
        assert_eq!(h.type_mask, 1472);
        assert_eq!(h.velocity, [0.0; 3]);
        assert_eq!(h.position, [1.0, 2.0, -3.0]);
    }
}
