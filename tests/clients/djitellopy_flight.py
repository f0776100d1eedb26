"""Run by tests/test_tello_djitellopy.py: an unmodified djitellopy (PyPI, not ours) flies the
Tello emulator at 192.168.10.1 and prints what it saw as one JSON line."""

import json
import sys
import time

import numpy as np
from djitellopy import Tello

out: dict = {}
t = Tello()  # 192.168.10.1, ports 8889/8890/11111 bound on all addresses
t.connect()  # `command`, then waits for the state stream
out["battery"] = t.get_battery()
out["height_cm"] = t.get_height()
out["tof_cm"] = t.get_distance_tof()
out["state_keys"] = sorted(t.get_current_state())
t.streamon()
reader = t.get_frame_read()
deadline = time.monotonic() + 30
frame = reader.frame
while time.monotonic() < deadline and (frame is None or frame.shape[:2] != (720, 960)
                                       or float(np.std(frame)) < 5):
    time.sleep(0.1)
    frame = reader.frame
out["frame_shape"] = list(frame.shape)
out["frame_std"] = float(np.std(frame))
t.takeoff()
out["height_after_takeoff_cm"] = t.get_height()
for _ in range(20):  # 1 s of stick forward at 20 Hz
    t.send_rc_control(0, 40, 0, 0)
    time.sleep(0.05)
out["speed_x_dm_s"] = t.get_speed_x()
t.send_rc_control(0, 0, 0, 0)
time.sleep(0.5)
t.land()
out["height_after_land_cm"] = t.get_height()
t.streamoff()
reader.stop()
print(json.dumps(out), flush=True)
sys.exit(0)
