#!/usr/bin/env python3
"""A MAVLink vehicle emulator for skein-mavlink's integration tests (pymavlink 2.4.50).

It is not an autopilot: it is a point mass with a first-order velocity loop
(time constant --tau; acceleration feed-forward added) that speaks MAVLink 2
(common dialect) the way PX4 (offboard) or ArduPilot Copter (guided) does in
the parts skein-mavlink uses, and enforces their documented rules:

* PX4 (--autopilot px4): MAV_CMD_DO_SET_MODE param1=1, param2=6 (OFFBOARD) is
  refused with MAV_RESULT_TEMPORARILY_REJECTED unless SET_POSITION_TARGET_LOCAL_NED
  has streamed for more than 1 s with no gap over 0.5 s (> 2 Hz); in OFFBOARD,
  when setpoints stop for --of-loss-t seconds (PX4's COM_OF_LOSS_T) the vehicle
  drops to AUTO.LOITER (position hold), visible in HEARTBEAT custom_mode.
* ArduPilot Copter (--autopilot ardupilot): GUIDED is DO_SET_MODE param2=4;
  arming; MAV_CMD_NAV_TAKEOFF (param7 = altitude above home, m) climbs while
  setpoints are ignored; a velocity setpoint not renewed within 3 s is zeroed.

Streams HEARTBEAT (1 Hz), LOCAL_POSITION_NED, ATTITUDE, GLOBAL_POSITION_INT
(from --home lat,lon,alt, by the WGS-84 local radii of curvature), at 2 Hz
until MAV_CMD_SET_MESSAGE_INTERVAL asks otherwise.

Misbehaviour for tests: --reject CMD:RESULT, --no-ack CMD, --no-heartbeat,
--foreign-acks (a COMMAND_ACK for the same command aimed at another system,
sent before the real one), --garbage (random bytes and truncated frames),
--path VN,VE,VD (fly this constant NED velocity, ignoring setpoints).

--log FILE writes JSON lines: every command, setpoint, mode change, and the
state every 0.05 s. Stops when --duration runs out or on SIGTERM.
"""

import argparse
import json
import math
import os
import random
import signal
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink

PX4_OFFBOARD = 6 << 16
PX4_POSCTL = 3 << 16
PX4_LOITER = (4 << 16) | (3 << 24)
AP_STABILIZE = 0
AP_GUIDED = 4
AP_LOITER = 5

WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)


def ned_to_global(home, ned):
    """lat, lon (deg), alt (m) of a local NED offset from home (WGS-84 radii at home)."""
    lat0 = math.radians(home[0])
    s = math.sin(lat0)
    rn = WGS84_A / math.sqrt(1.0 - WGS84_E2 * s * s)  # prime vertical
    rm = rn * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * s * s)  # meridian
    h = home[2]
    lat = home[0] + math.degrees(ned[0] / (rm + h))
    lon = home[1] + math.degrees(ned[1] / ((rn + h) * math.cos(lat0)))
    return lat, lon, h - ned[2]


class Emulator:
    def __init__(self, a):
        self.a = a
        self.px4 = a.autopilot == "px4"
        self.conn = mavutil.mavlink_connection(a.url, source_system=a.sysid, source_component=a.compid)
        self.conn.mav.robust_parsing = True
        self.logf = open(a.log, "a", buffering=1) if a.log else None
        self.t0 = time.monotonic()
        self.p = list(a.start)
        self.v = [0.0, 0.0, 0.0]
        self.armed = False
        self.mode = PX4_POSCTL if self.px4 else AP_STABILIZE
        self.hold_p = list(self.p)
        self.sp = None  # (type_mask, pos, vel, acc, time)
        self.sp_times = []
        self.stream_start = None
        self.takeoff_alt = None
        self.intervals = {0: 1.0, 32: 0.5, 30: 0.5, 33: 0.5}
        self.last_sent = {k: 0.0 for k in self.intervals}
        self.rejects = {}
        for r in a.reject:
            c, res = r.split(":")
            self.rejects[int(c)] = int(res)
        self.no_ack = set(int(c) for c in a.no_ack)
        self.running = True

    def now(self):
        return time.monotonic() - self.t0

    def log(self, kind, **kw):
        if self.logf:
            kw["t"] = round(self.now(), 4)
            kw["kind"] = kind
            self.logf.write(json.dumps(kw) + "\n")

    def set_mode(self, mode, why):
        if mode != self.mode:
            self.mode = mode
            self.log("mode", mode=mode, why=why)

    def ack(self, cmd, result, target):
        if self.a.foreign_acks:
            self.conn.mav.command_ack_send(cmd, mavlink.MAV_RESULT_DENIED, 0, 0, 99, 0)
        self.conn.mav.command_ack_send(cmd, result, 0, 0, target[0], target[1])

    def stream_ok(self, t):
        """PX4's rule: setpoints for more than 1 s, no gap over 0.5 s (> 2 Hz), the last one fresh."""
        return self.stream_start is not None and t - self.stream_start > 1.0 and t - self.sp_times[-1] < 0.5

    def handle_command(self, m, t):
        cmd = m.command
        target = (m.get_srcSystem(), m.get_srcComponent())
        params = [m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7]
        self.log("command", command=cmd, params=params, src=list(target), confirmation=m.confirmation)
        if cmd in self.no_ack:
            return
        if cmd in self.rejects:
            self.ack(cmd, self.rejects[cmd], target)
            return
        result = mavlink.MAV_RESULT_ACCEPTED
        if cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            mid, us = int(m.param1), m.param2
            if us < 0:
                self.intervals[mid] = None
            elif us == 0:
                self.intervals[mid] = 0.5
            else:
                self.intervals[mid] = us / 1e6
            self.last_sent.setdefault(mid, 0.0)
            self.log("interval", msg=mid, interval_us=us)
        elif cmd == mavlink.MAV_CMD_DO_SET_MODE:
            custom = int(m.param2)
            if int(m.param1) & 1 == 0:
                result = mavlink.MAV_RESULT_UNSUPPORTED
            elif self.px4:
                if custom == 6:
                    if self.stream_ok(t):
                        self.set_mode(PX4_OFFBOARD, "command")
                    else:
                        result = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
                        self.log("offboard_rejected")
                else:
                    self.set_mode((custom << 16) | (int(m.param3) << 24), "command")
                    self.hold_p = list(self.p)
            else:
                self.set_mode(custom, "command")
                self.hold_p = list(self.p)
        elif cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            arm = m.param1 > 0.5
            if self.px4 and arm and self.mode == PX4_OFFBOARD and not self.stream_ok(t):
                result = mavlink.MAV_RESULT_DENIED
            else:
                if arm != self.armed:
                    self.armed = arm
                    self.log("armed", armed=arm)
                self.hold_p = list(self.p)
        elif cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            if self.px4 or self.mode != AP_GUIDED or not self.armed:
                result = mavlink.MAV_RESULT_FAILED
            else:
                self.takeoff_alt = m.param7
                self.log("takeoff", alt=m.param7)
        else:
            result = mavlink.MAV_RESULT_UNSUPPORTED
        self.ack(cmd, result, target)

    def handle_setpoint(self, m, t):
        if (m.target_system, m.target_component) not in ((self.a.sysid, self.a.compid), (self.a.sysid, 0), (0, 0)):
            return
        if m.coordinate_frame != mavlink.MAV_FRAME_LOCAL_NED:
            self.log("setpoint_bad_frame", frame=m.coordinate_frame)
            return
        tm = m.type_mask
        if self.sp_times and t - self.sp_times[-1] > 0.5:
            self.stream_start = None
        if self.stream_start is None:
            self.stream_start = t
        self.sp_times.append(t)
        del self.sp_times[:-50]
        self.sp = (tm, [m.x, m.y, m.z], [m.vx, m.vy, m.vz], [m.afx, m.afy, m.afz], t)
        self.log("setpoint", type_mask=tm, pos=self.sp[1], vel=self.sp[2], acc=self.sp[3])

    def receive(self, t):
        while True:
            try:
                m = self.conn.recv_match(blocking=False)
            except Exception as e:  # hostile bytes must not kill the fixture either
                self.log("recv_error", error=str(e))
                return
            if m is None:
                return
            ty = m.get_type()
            if ty == "COMMAND_LONG":
                if m.target_system in (self.a.sysid, 0):
                    self.handle_command(m, t)
            elif ty == "SET_POSITION_TARGET_LOCAL_NED":
                self.handle_setpoint(m, t)
            elif ty == "HEARTBEAT":
                if m.get_srcSystem() != self.a.sysid:
                    self.log_hb = getattr(self, "log_hb", 0) + 1
                    if self.log_hb <= 3:
                        self.log("peer_heartbeat", type=m.type, autopilot=m.autopilot, src=m.get_srcSystem())

    def controlled_velocity(self, t):
        """The velocity the vehicle's own loop asks for, and the acceleration feed-forward."""
        kp = 1.0
        hold = [kp * (h - p) for h, p in zip(self.hold_p, self.p)]
        if self.a.path:
            return list(self.a.path), [0.0, 0.0, 0.0], True
        if not self.armed:
            return [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], False
        if self.px4:
            if self.mode != PX4_OFFBOARD:
                return hold, [0.0, 0.0, 0.0], True
            if self.sp is None:
                return hold, [0.0, 0.0, 0.0], True
        else:
            if self.mode != AP_GUIDED:
                return hold, [0.0, 0.0, 0.0], True
            if self.takeoff_alt is not None:
                alt = -self.p[2]
                err = self.takeoff_alt - alt
                if abs(err) < 0.1:
                    self.takeoff_alt = None
                    self.hold_p = list(self.p)
                    self.log("takeoff_done", alt=alt)
                return [0.0, 0.0, -max(-2.5, min(2.5, 2.0 * err))], [0.0, 0.0, 0.0], True
            if self.sp is None:
                return hold, [0.0, 0.0, 0.0], True
            if t - self.sp[4] > 3.0:
                if not getattr(self, "guided_timed_out", False):
                    self.guided_timed_out = True
                    self.hold_p = list(self.p)
                    self.log("guided_timeout")
                return hold, [0.0, 0.0, 0.0], True
            self.guided_timed_out = False
        tm, sp_p, sp_v, sp_a, _ = self.sp
        vel = [0.0, 0.0, 0.0] if tm & 0b111000 == 0b111000 else list(sp_v)
        if tm & 0b111 != 0b111:
            vel = [v + kp * (sp - p) for v, sp, p in zip(vel, sp_p, self.p)]
        acc = [0.0, 0.0, 0.0] if tm & 0b111000000 == 0b111000000 else list(sp_a)
        return vel, acc, True

    def step(self, t, dt):
        if self.px4 and self.mode == PX4_OFFBOARD and self.sp_times and t - self.sp_times[-1] > self.a.of_loss_t:
            self.hold_p = list(self.p)
            self.set_mode(PX4_LOITER, "offboard_loss")
        vel, acc, flying = self.controlled_velocity(t)
        if not flying:
            self.v = [0.0, 0.0, 0.0]
            return
        if self.a.path:
            self.v = vel
        else:
            for i in range(3):
                self.v[i] += dt * ((vel[i] - self.v[i]) / self.a.tau + acc[i])
        for i in range(3):
            self.p[i] += dt * self.v[i]
        if self.p[2] > 0.0 and not self.a.path:  # the ground
            self.p[2] = 0.0
            self.v[2] = min(self.v[2], 0.0)

    def send_telemetry(self, t):
        boot_ms = int(t * 1000) & 0xFFFFFFFF
        due = [k for k, iv in self.intervals.items() if iv is not None and t - self.last_sent.get(k, 0.0) >= iv]
        for k in due:
            self.last_sent[k] = t
            if k == 0:
                if self.a.no_heartbeat:
                    continue
                base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
                ap = mavlink.MAV_AUTOPILOT_PX4 if self.px4 else mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
                self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, ap, base, self.mode, mavlink.MAV_STATE_ACTIVE)
            elif k == 32:
                self.conn.mav.local_position_ned_send(boot_ms, *self.p, *self.v)
            elif k == 30:
                self.conn.mav.attitude_send(boot_ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            elif k == 33:
                lat, lon, alt = ned_to_global(self.a.home, self.p)
                self.conn.mav.global_position_int_send(
                    boot_ms, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
                    int(round(-self.p[2] * 1000)), int(round(self.v[0] * 100)), int(round(self.v[1] * 100)),
                    int(round(self.v[2] * 100)), 65535)
        if self.a.garbage and random.random() < 0.05:
            self.conn.write(bytes(random.getrandbits(8) for _ in range(random.randint(1, 300))))
            self.conn.write(b"\xfd\x09\x00\x00\x00\x01\x01\x20")  # a truncated MAVLink 2 frame

    def run(self):
        dt = 0.01
        next_t = self.now()
        last_log = -1.0
        while self.running and (self.a.duration <= 0 or self.now() < self.a.duration):
            t = self.now()
            self.receive(t)
            self.step(t, dt)
            self.send_telemetry(t)
            if t - last_log >= 0.05:
                last_log = t
                self.log("state", p=self.p, v=self.v, mode=self.mode, armed=self.armed)
            next_t += dt
            time.sleep(max(0.0, next_t - self.now()))
            if self.now() - next_t > 0.2:
                next_t = self.now()
        self.log("exit")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--url", required=True, help="pymavlink URL, e.g. udpin:127.0.0.1:14560 or tcpin:127.0.0.1:5760")
    ap.add_argument("--autopilot", choices=["px4", "ardupilot"], default="px4")
    ap.add_argument("--sysid", type=int, default=1)
    ap.add_argument("--compid", type=int, default=1)
    ap.add_argument("--home", default="47.397742,8.545594,488.0", help="lat,lon (deg),alt (m AMSL) of the local origin")
    ap.add_argument("--start", default="0,0,0", help="start position, local NED (m)")
    ap.add_argument("--tau", type=float, default=0.3, help="velocity loop time constant (s)")
    ap.add_argument("--of-loss-t", type=float, default=0.5, help="PX4 COM_OF_LOSS_T (s)")
    ap.add_argument("--reject", action="append", default=[], help="CMD:RESULT, answer command CMD with RESULT")
    ap.add_argument("--no-ack", action="append", default=[], help="never ACK command CMD")
    ap.add_argument("--no-heartbeat", action="store_true")
    ap.add_argument("--foreign-acks", action="store_true")
    ap.add_argument("--garbage", action="store_true")
    ap.add_argument("--path", default=None, help="VN,VE,VD: fly this NED velocity regardless of setpoints")
    ap.add_argument("--duration", type=float, default=120.0)
    ap.add_argument("--log", default=None)
    a = ap.parse_args()
    a.home = [float(x) for x in a.home.split(",")]
    a.start = [float(x) for x in a.start.split(",")]
    a.path = [float(x) for x in a.path.split(",")] if a.path else None
    emu = Emulator(a)

    def stop(*_):
        emu.running = False

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    print("emulator ready", flush=True)
    emu.run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
