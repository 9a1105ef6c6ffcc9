#!/usr/bin/env python3
"""MAVProxy as a pilot uses it: `mavproxy.py --master ADDRESS`, typed
commands on its console, its own printed answers waited for. It fetches the
parameters and asks for telemetry itself (REQUEST_DATA_STREAM); this script
loads a `.waypoints` mission with `wp load`, lists fence and rally points,
arms in GUIDED, switches to AUTO, starts the mission and waits for the last
item and the disarm. Any step not answered in time fails the run.

    mavproxy_fly.py MAVPROXY tcp:127.0.0.1:5760 drone-1.waypoints STATE_DIR
"""

import queue
import re
import subprocess
import sys
import threading
import time

started = time.monotonic()


def step(text):
    print(f"[mavproxy  {time.monotonic() - started:6.1f}s] {text}", flush=True)


class Console:
    """MAVProxy's console: what it prints, line by line, and what we type."""

    def __init__(self, argv):
        self.proc = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, bufsize=1)
        self.lines = queue.Queue()
        self.seen = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.put(line.rstrip("\n"))
        self.lines.put(None)

    def type(self, command):
        step(f"> {command}")
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def _line(self, until, waiting_for):
        """The next line MAVProxy prints before `until`, or None at the deadline."""
        while time.monotonic() < until:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                continue
            if line is None:
                self.fail(f"MAVProxy exited while waiting for {waiting_for}")
            self.seen.append(line)
            return line
        return None

    def expect(self, pattern, timeout=20.0):
        """The first line (from now on) matching `pattern`."""
        end = time.monotonic() + timeout
        rx = re.compile(pattern)
        while (line := self._line(end, f"/{pattern}/")) is not None:
            m = rx.search(line)
            if m:
                step(f"  {line.strip()}")
                return m
        self.fail(f"no /{pattern}/ within {timeout:.0f} s")

    def expect_all(self, patterns, timeout):
        """Every pattern, each on some line, in whatever order MAVProxy prints them."""
        end = time.monotonic() + timeout
        left = [re.compile(p) for p in patterns]
        while left and (line := self._line(end, "the connection")) is not None:
            for rx in left:
                if rx.search(line):
                    step(f"  {line.strip()}")
                    left.remove(rx)
                    break
        if left:
            self.fail(f"no {[rx.pattern for rx in left]} within {timeout:.0f} s")

    def poll(self, command, pattern, timeout):
        """Types `command` (lines) every two seconds until a line matches `pattern`."""
        end = time.monotonic() + timeout
        rx = re.compile(pattern)
        while time.monotonic() < end:
            self.proc.stdin.write(command + "\n")
            self.proc.stdin.flush()
            tick = min(end, time.monotonic() + 2)
            while (line := self._line(tick, f"/{pattern}/")) is not None:
                if rx.search(line):
                    step(f"> {command.replace(chr(10), '; ')}")
                    step(f"  {line.strip()[:150]}")
                    return
        self.fail(f"`{command}` never showed /{pattern}/ within {timeout:.0f} s")

    def fail(self, text):
        step(f"FAILED: {text}; MAVProxy's last lines:")
        for line in self.seen[-15:]:
            print("    " + line)
        self.stop()
        sys.exit(1)

    def stop(self):
        try:
            self.proc.stdin.close()
        except OSError:
            pass
        # MAVProxy's shutdown can hang in its worker processes: give it a
        # moment, then end it.
        try:
            self.proc.wait(timeout=3)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def main():
    if len(sys.argv) != 5:
        print("usage: mavproxy_fly.py MAVPROXY ADDRESS MISSION.waypoints STATE_DIR")
        sys.exit(2)
    mavproxy, address, mission, state = sys.argv[1:]
    with open(mission) as f:
        items = sum(1 for line in f) - 1
    c = Console([mavproxy, "--master", address, "--state-basedir", state, "--default-modules",
                 "link,log,wp,rally,fence,param,arm,mode,cmdlong,battery,misc"])
    c.expect(r"online system 1", 30)
    c.expect_all([r"Received \d+ parameters", r"Flight battery \d+ percent"], 120)
    # A 3D fix or better (SITL reports 6, RTK fixed; MAVProxy's "GPS lock"
    # message is only for 3), then a position.
    c.poll("status GPS_RAW_INT", r"GPS_RAW_INT.*fix_type : [3-8]\b", 120)
    c.poll("status GLOBAL_POSITION_INT", r"GLOBAL_POSITION_INT.*lat : [1-9]", 30)
    c.type("status BATTERY_STATUS")
    c.expect(r"BATTERY_STATUS.*voltages\D+[1-9]")
    # (MAVProxy does not print the ACK of REQUEST_MESSAGE; the message is the
    # answer.) ArduPilot has no home until its EKF has an origin, which can
    # come well after the fix on a loaded machine (seen: 20 s): ask again
    # until it answers, each `status` showing the previous request's answer.
    c.poll("long REQUEST_MESSAGE 242\nstatus HOME_POSITION", r"HOME_POSITION.*latitude\D+[1-9]", 120)

    c.type(f"wp load {mission}")
    c.expect(rf"Loaded {items} waypoints")
    c.expect(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED")
    c.type("wp list")
    c.expect(rf"Saved {items} waypoints")
    c.type("fence list")
    c.expect(r"Requesting 0 fence items")
    c.type("rally list")
    c.expect(r"Requesting 0 rally items")

    c.type("mode GUIDED")
    c.expect(r"^GUIDED>|Mode GUIDED")
    for _attempt in range(30):
        c.type("arm throttle")
        m = c.expect(r"ARMED|Got COMMAND_ACK: COMPONENT_ARM_DISARM: (FAILED|DENIED|TEMPORARILY)")
        if m.group(0) == "ARMED":
            break
        time.sleep(1)
    else:
        c.fail("never armed")
    # Straight on: ArduCopter disarms 10 s (DISARM_DELAY) after arming if it
    # does not take off, and these are simulated seconds.
    c.type("mode AUTO")
    c.expect(r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED")
    c.type("long MISSION_START")
    c.expect(r"Got COMMAND_ACK: MISSION_START: ACCEPTED")
    # MAVProxy says "waypoint N" as MISSION_CURRENT moves on; the last is the RTL.
    c.expect(rf"^(\S+> )*waypoint {items - 1}$", 240)
    c.expect(r"DISARMED", 60)
    step("OK")
    c.stop()


main()
