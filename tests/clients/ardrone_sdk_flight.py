"""Run by tests/test_ardrone_link.py: the unmodified ardrone-sdk (PyPI, not ours) flies the
AR.Drone emulator on loopback and prints what it saw as one JSON line.
usage: ardrone_sdk_flight.py NAVDATA_PORT VIDEO_PORT AT_PORT"""

import json
import sys
import time

import ardrone
import ardrone.constant
import numpy as np

# the library's ports are module constants read at use: point them at the emulator
ardrone.constant.NAVDATA_PORT, ardrone.constant.VIDEO_PORT, ardrone.constant.COMMAND_PORT = (
    int(p) for p in sys.argv[1:4])

out: dict = {}
drone = ardrone.ARDrone(host="127.0.0.1")
try:
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not drone.navdata.get("demo"):
        time.sleep(0.1)
    time.sleep(2.0)  # 60 frames' time for its video process
    out["navdata_before"] = drone.navdata.get("demo")
    out["state_fly_before"] = drone.navdata["state"]["fly"]
    out["image_size"] = list(drone.image.size)
    out["image_std"] = float(np.std(np.asarray(drone.image)))
    drone.takeoff()
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and drone.navdata["demo"]["ctrl_state"] >> 16 not in (3, 4):
        time.sleep(0.05)
    time.sleep(1.0)
    out["altitude_airborne_mm"] = drone.navdata["demo"]["altitude"]
    out["state_fly_airborne"] = drone.navdata["state"]["fly"]
    for _ in range(30):  # forward (fb negative) for ~1.5 s, repeated like the SDK's 30 ms
        drone.move(0.0, -0.4, 0.0, 0.0)
        time.sleep(0.05)
    out["vx_forward_mmps"] = drone.navdata["demo"]["vx"]
    drone.hover()
    time.sleep(0.5)
    drone.land()
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and drone.navdata["demo"]["ctrl_state"] >> 16 != 2:
        drone.land()
        time.sleep(0.1)
    out["ctrl_state_end"] = drone.navdata["demo"]["ctrl_state"] >> 16
finally:
    drone.halt()
print(json.dumps(out), flush=True)
