#!/usr/bin/env python3
"""A MAVSDK client (the `mavsdk` package from PyPI, MAVSDK's native binding):
connects as a ground station, waits for the health checks its own examples
wait for, reads position, battery, GPS and home, imports one of our `.plan`
files, uploads it (MISSION_ITEM_INT), arms, starts it and waits for the
mission to finish and the vehicle to land. Every step is checked; any
failure exits non-zero.

    mavsdk_fly.py tcpout://127.0.0.1:5760 drone-1.plan
"""

import sys
import time

from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.mission_raw import MissionRaw
from mavsdk.plugins.telemetry import LandedState, Telemetry

DEADLINE_S = 240.0
started = time.monotonic()


def step(text):
    print(f"[mavsdk    {time.monotonic() - started:6.1f}s] {text}", flush=True)


def fail(text):
    step(f"FAILED: {text}")
    sys.exit(1)


def until(what, cond, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = cond()
        if value:
            return value
        time.sleep(0.2)
    fail(f"{what} not within {timeout:.0f} s")


def main():
    if len(sys.argv) != 3:
        fail("usage: mavsdk_fly.py CONNECTION_URL MISSION.plan")
    url, plan = sys.argv[1], sys.argv[2]
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    step(f"MAVSDK {sdk.version()}")
    result = sdk.add_any_connection(url)
    if result != ConnectionResult.SUCCESS:
        fail(f"add_any_connection({url}): {result}")
    system = sdk.first_autopilot(20.0)
    if system is None:
        fail("no autopilot discovered")
    step(f"autopilot system {system.get_system_id()}: {system.autopilot_type()}")
    telemetry, action, mission = Telemetry(system), Action(system), MissionRaw(system)
    # ArduPilot streams nothing until asked (ArduCopter SITL the same): MAVSDK
    # asks with SET_MESSAGE_INTERVAL, one message per rate.
    for name in ("position", "home", "in_air", "landed_state", "gps_info", "battery", "health"):
        getattr(telemetry, f"set_rate_{name}")(2.0)
    step("rates set (SET_MESSAGE_INTERVAL)")

    # What MAVSDK's examples wait for before they take off.
    health = until("health_all_ok", lambda: telemetry.health_all_ok() and telemetry.health(), 90)
    step(f"healthy: global position {health.is_global_position_ok}, home "
         f"{health.is_home_position_ok}, armable {health.is_armable}")
    pos = until("a position", lambda: (p := telemetry.position()).latitude_deg != 0 and p, 10)
    step(f"position {pos.latitude_deg:.7f},{pos.longitude_deg:.7f}, "
         f"{pos.absolute_altitude_m:.1f} m AMSL")
    home = until("home", lambda: (h := telemetry.home()).latitude_deg != 0 and h, 10)
    step(f"home {home.latitude_deg:.7f},{home.longitude_deg:.7f}, "
         f"{home.absolute_altitude_m:.1f} m AMSL")
    batt = until("battery voltage", lambda: (b := telemetry.battery()).voltage_v > 0 and b, 10)
    step(f"battery {batt.voltage_v:.2f} V, {batt.remaining_percent:.0f} %")
    gps = until("a 3D fix", lambda: (g := telemetry.gps_info()).num_satellites > 0 and g, 10)
    step(f"GPS {gps.fix_type}, {gps.num_satellites} satellites")
    until("landed state", lambda: telemetry.landed_state() == LandedState.ON_GROUND, 10)
    step(f"landed state {telemetry.landed_state()}, flight mode {telemetry.flight_mode()}")

    imported = mission.import_qgroundcontrol_mission(plan)
    items = imported.mission_items
    step(f"{len(items)} items imported from {plan}")
    mission.upload_mission(items)
    downloaded = mission.download_mission()
    if len(downloaded) != len(items):
        fail(f"downloaded {len(downloaded)} items, uploaded {len(items)}")
    step(f"uploaded; {len(downloaded)} items downloaded back")

    for attempt in range(1, 30):
        try:
            action.arm()
            break
        except Exception as e:  # the autopilot refused; say why and retry
            step(f"arm refused ({e}); retrying")
            time.sleep(1)
    else:
        fail("never armed")
    step(f"armed (attempt {attempt})")
    mission.start_mission()
    step("mission started")

    until("in the air", telemetry.in_air, 30)
    step(f"in the air, flight mode {telemetry.flight_mode()}")
    last = None
    while time.monotonic() - started < DEADLINE_S:
        progress = mission.mission_progress()
        if (progress.current, progress.total) != last:
            last = (progress.current, progress.total)
            step(f"mission progress {progress.current}/{progress.total}")
        if mission.is_mission_finished() and not telemetry.armed():
            break
        time.sleep(0.2)
    else:
        fail(f"not finished within {DEADLINE_S:.0f} s (progress {last})")
    until("on the ground", lambda: telemetry.landed_state() == LandedState.ON_GROUND, 20)
    step(f"mission finished ({last[0]}/{last[1]}), landed, disarmed")
    step("OK")
    sdk.destroy()


main()
