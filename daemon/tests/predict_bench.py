#!/usr/bin/env python3
# Measures `trajaird run` with 5-6 live aircraft: 7days1 test scene 24, frames 27240-27345
# (../shared/data/trajair), synthesised to Beast, replayed at real time through two ptys.
# Prints frame-to-served latency (/metrics histogram), CPU and peak RSS (/proc).
# Usage (after `cargo build --release`): python3 daemon/tests/predict_bench.py (the binary in
# $CARGO_TARGET_DIR/release, else target/release)
import os, pty, tty, threading, subprocess, time, urllib.request, sys, tempfile
ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
BIN = os.path.join(os.environ.get("CARGO_TARGET_DIR") or os.path.join(ROOT, "target"), "release", "trajaird")
WORK = tempfile.mkdtemp(prefix="trajaird-bench-")
os.chdir(WORK)
scene = os.path.join(ROOT, "..", "shared", "data", "trajair", "7days1", "test", "24.txt")
with open(scene) as src, open("five.txt", "w") as out:
    for line in src:
        if 27240 <= int(line.split()[0]) <= 27345:
            out.write(line)
subprocess.run([BIN, "synth", "--scene", "five.txt", "--format", "beast", "--out", "five.beast"], check=True, capture_output=True)
am, as_ = pty.openpty(); bm, bs = pty.openpty()
for fd in (as_, bs, am, bm): tty.setraw(fd)
a_path, b_path = os.ttyname(as_), os.ttyname(bs)
def copy():
    while True:
        try: d = os.read(am, 65536)
        except OSError: time.sleep(0.01); continue
        if d: os.write(bm, d)
threading.Thread(target=copy, daemon=True).start()
db = os.path.join(WORK, "db.sqlite")
for f in (db, db + "-wal", db + "-shm"):
    if os.path.exists(f): os.remove(f)
d = subprocess.Popen([BIN, "run", "--device", b_path, "--db", db, "--no-metar", "--no-window", "--no-clock-sync-wait",
                      "--status-file", os.path.join(WORK, "status.json"), "--http", "127.0.0.1:18080", "--beast-out", "127.0.0.1:18005"],
                     stderr=open(os.path.join(WORK, "daemon.log"), "w"))
time.sleep(2)
def cpu():
    f = open(f"/proc/{d.pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
c0, t0 = cpu(), time.time()
r = subprocess.run([BIN, "replay", "--capture", "five.beast", "--to", a_path, "--speed", "1"], capture_output=True)
time.sleep(1.5)
c1, t1 = cpu(), time.time()
m = urllib.request.urlopen("http://127.0.0.1:18080/metrics").read().decode()
snap = urllib.request.urlopen("http://127.0.0.1:18080/api/snapshot").read().decode()
status = open(f"/proc/{d.pid}/status").read()
d.terminate(); d.wait()
print("replay rc", r.returncode, "wall", round(t1 - t0, 1), "s")
print("cpu", round(c1 - c0, 2), "s =", round(100 * (c1 - c0) / (t1 - t0), 1), "% of one core")
for l in status.splitlines():
    if l.startswith(("VmHWM", "VmRSS")): print(l)
for l in m.splitlines():
    if l.startswith(("trajaird_frame_to_prediction_seconds", "trajaird_inference_seconds_sum", "trajaird_inference_seconds_count", "trajaird_predictions_total", "trajaird_frames_total", "trajaird_aircraft_predicted")):
        print(l)
import json
s = json.loads(snap); print("aircraft in snapshot", len(s["aircraft"]), "predicted", len(s["predictions"]))
