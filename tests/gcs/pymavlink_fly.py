#!/usr/bin/env python3
"""A pymavlink client that behaves like Mission Planner / DroneKit: telemetry
asked for with REQUEST_DATA_STREAM, every parameter fetched, a `.waypoints`
mission uploaded with the legacy MISSION_ITEM, then armed, flown and watched
to touchdown. Every step is checked; any failure exits non-zero.

    pymavlink_fly.py tcp:127.0.0.1:5760 drone-1.waypoints
"""

import sys
import time

from pymavlink import mavutil, mavwp

DEADLINE_S = 240.0
started = time.monotonic()


def step(text):
    print(f"[pymavlink {time.monotonic() - started:6.1f}s] {text}", flush=True)


def fail(text):
    step(f"FAILED: {text}")
    sys.exit(1)


def wait(m, types, cond=lambda _msg: True, timeout=20.0, what=None):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        msg = m.recv_match(type=types, blocking=True, timeout=0.5)
        if msg is not None and cond(msg):
            return msg
    fail(f"no {what or types} within {timeout:.0f} s")


def command(m, cmd, *params, timeout=5.0):
    """COMMAND_LONG, and the result of its COMMAND_ACK."""
    p = list(params) + [0.0] * (7 - len(params))
    m.mav.command_long_send(m.target_system, m.target_component, cmd, 0, *p)
    ack = wait(m, "COMMAND_ACK", lambda a: a.command == cmd, timeout, f"COMMAND_ACK for {cmd}")
    return ack.result


def main():
    if len(sys.argv) != 3:
        fail("usage: pymavlink_fly.py ADDRESS MISSION.waypoints")
    address, mission_file = sys.argv[1], sys.argv[2]
    m = mavutil.mavlink_connection(address, source_system=255, source_component=190)
    hb = m.wait_heartbeat(timeout=20)
    if hb is None:
        fail("no heartbeat")
    step(f"heartbeat from system {m.target_system}: autopilot {hb.autopilot}, type {hb.type}, "
         f"mode {m.flightmode}")
    if hb.autopilot != mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        fail(f"autopilot {hb.autopilot} is not ArduPilot")

    # Telemetry the way Mission Planner asks for it.
    m.mav.request_data_stream_send(m.target_system, m.target_component,
                                   mavutil.mavlink.MAV_DATA_STREAM_ALL, 4, 1)
    pos = wait(m, "GLOBAL_POSITION_INT", lambda p: p.lat != 0, 90, "a position (GPS fix)")
    step(f"position {pos.lat / 1e7:.7f},{pos.lon / 1e7:.7f}, {pos.alt / 1000:.1f} m AMSL")
    sys_status = wait(m, "SYS_STATUS", lambda s: s.voltage_battery > 0, 10, "battery voltage")
    step(f"battery {sys_status.voltage_battery / 1000:.2f} V, {sys_status.battery_remaining} % "
         f"(SYS_STATUS health {sys_status.onboard_control_sensors_health:#010x})")
    batt = wait(m, "BATTERY_STATUS", timeout=10)
    step(f"BATTERY_STATUS cell[0] {batt.voltages[0] / 1000:.2f} V, faults {batt.fault_bitmask:#x}")
    if batt.fault_bitmask:
        fail(f"the battery reports faults {batt.fault_bitmask:#x}")
    gps_bit = mavutil.mavlink.MAV_SYS_STATUS_SENSOR_GPS
    if not sys_status.onboard_control_sensors_health & gps_bit:
        fail("SYS_STATUS does not call the GPS healthy after the fix")
    for name in ("ATTITUDE", "VFR_HUD", "GPS_RAW_INT", "EKF_STATUS_REPORT", "MISSION_CURRENT"):
        wait(m, name, timeout=10)
    step("ATTITUDE, VFR_HUD, GPS_RAW_INT, EKF_STATUS_REPORT, MISSION_CURRENT streaming")
    result = command(m, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE,
                     mavutil.mavlink.MAVLINK_MSG_ID_HOME_POSITION)
    if result != mavutil.mavlink.MAV_RESULT_ACCEPTED:
        fail(f"REQUEST_MESSAGE(HOME_POSITION) answered {result}")
    home = wait(m, "HOME_POSITION", timeout=5)
    step(f"home {home.latitude / 1e7:.7f},{home.longitude / 1e7:.7f}, "
         f"{home.altitude / 1000:.1f} m AMSL")

    # Every parameter, as a ground station fetches them on connecting.
    m.mav.param_request_list_send(m.target_system, m.target_component)
    params, total = {}, None
    end = time.monotonic() + 20
    while time.monotonic() < end and (total is None or len(params) < total):
        p = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=1)
        if p is not None:
            total = p.param_count
            params[p.param_index] = (p.param_id, p.param_value)
    if total is None or len(params) != total:
        fail(f"parameters: {len(params)} of {total}")
    names = {n: v for n, v in params.values()}
    step(f"{total} parameters, WPNAV_SPEED = {names.get('WPNAV_SPEED')} cm/s")

    # The mission, item by item as the legacy MISSION_ITEM.
    loader = mavwp.MAVWPLoader()
    n = loader.load(mission_file)
    m.mav.mission_count_send(m.target_system, m.target_component, n)
    sent = set()
    while True:
        msg = wait(m, ["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"], timeout=10,
                   what="MISSION_REQUEST or MISSION_ACK")
        if msg.get_type() == "MISSION_ACK":
            if msg.type != mavutil.mavlink.MAV_MISSION_ACCEPTED:
                fail(f"mission refused: MISSION_ACK {msg.type}")
            break
        item = loader.wp(msg.seq)
        item.target_system, item.target_component = m.target_system, m.target_component
        m.mav.send(item)
        sent.add(msg.seq)
    if len(sent) != n:
        fail(f"{len(sent)} of {n} items asked for")
    step(f"{n} items from {mission_file} uploaded with MISSION_ITEM, accepted")
    m.mav.mission_request_list_send(m.target_system, m.target_component)
    count = wait(m, "MISSION_COUNT", timeout=5)
    if count.count != n:
        fail(f"the autopilot holds {count.count} items, {n} were sent")
    m.mav.mission_ack_send(m.target_system, m.target_component, 0)

    # Arm in GUIDED (AUTO is not armable), then AUTO and MISSION_START.
    m.set_mode_apm("GUIDED")
    wait(m, "HEARTBEAT", lambda h: h.custom_mode == 4, 5, "GUIDED")
    for attempt in range(1, 30):
        if command(m, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0:
            break
        time.sleep(1)
    else:
        fail("never armed")
    step(f"armed in GUIDED (attempt {attempt})")
    m.set_mode_apm("AUTO")
    wait(m, "HEARTBEAT", lambda h: h.custom_mode == 3, 5, "AUTO")
    if command(m, mavutil.mavlink.MAV_CMD_MISSION_START) != 0:
        fail("MISSION_START refused")
    step("AUTO, mission started")

    reached, top = [], 0.0
    while time.monotonic() - started < DEADLINE_S:
        msg = m.recv_match(type=["MISSION_ITEM_REACHED", "HEARTBEAT", "GLOBAL_POSITION_INT"],
                           blocking=True, timeout=1)
        if msg is None:
            continue
        if msg.get_type() == "MISSION_ITEM_REACHED" and msg.seq not in reached:
            reached.append(msg.seq)
        elif msg.get_type() == "GLOBAL_POSITION_INT":
            top = max(top, msg.relative_alt / 1000)
        elif msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == m.target_system:
            armed = msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            if not armed and top > 5:
                break
    else:
        fail(f"still flying after {DEADLINE_S:.0f} s; reached {reached}")
    step(f"reached {reached}, highest {top:.1f} m, landed and disarmed")
    if not reached or reached[-1] != n - 1:
        fail(f"the last item ({n - 1}) was never reached")
    step("OK")


main()
