#!/usr/bin/env python3
"""tensorhapd under a fake systemd: this test binds the notify socket (an abstract "@" name, as systemd's own),
runs the real daemon on the simulated rig (config/rigs/sim.toml, the bundled liver) with NOTIFY_SOCKET and
WATCHDOG_USEC set, and checks what it sends: READY=1 once, after the daemon printed that its loop runs; WATCHDOG=1
repeatedly while the loop runs, never more than one watchdog interval apart after READY; STATUS= lines with the
tick count; STOPPING=1 at the end, and no WATCHDOG=1 after it.

    notify_integration.py BUILD_DIR SOURCE_DIR
"""
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time

build, src = sys.argv[1], sys.argv[2]
WATCHDOG_USEC = 400_000  # pet every 200 ms
DURATION_S = 3.0
failures = []


def fail(msg):
    failures.append(msg)
    print("FAIL:", msg)


with tempfile.TemporaryDirectory() as tmp:
    bank = os.path.join(tmp, "liver.bank")
    subprocess.run([os.path.join(build, "offline", "tensorhap-build"), "build",
                    os.path.join(src, "config", "scenes", "liver.toml"), "-o", bank],
                   check=True, stdout=subprocess.DEVNULL)
    name = "tensorhap-notify-%d" % os.getpid()
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind("\0" + name)
    sock.settimeout(0.2)
    env = dict(os.environ, NOTIFY_SOCKET="@" + name, WATCHDOG_USEC=str(WATCHDOG_USEC))
    env.pop("WATCHDOG_PID", None)
    t0 = time.monotonic()
    # A private copy of sim.toml with its own telemetry segment, so that another tensorhapd test running at the
    # same time (ctest -j) does not collide with this one on /dev/shm/tensorhap.telemetry.
    rig = os.path.join(tmp, "sim.toml")
    with open(os.path.join(src, "config", "rigs", "sim.toml")) as f:
        text = f.read().replace('name = "/tensorhap.telemetry"', 'name = "/tensorhap.notify-test.%d"' % os.getpid())
    with open(rig, "w") as f:
        f.write(text)
    proc = subprocess.Popen([os.path.join(build, "apps", "tensorhapd"), "--config", rig, "--scene",
                             os.path.join(src, "config", "scenes", "liver.toml"), "--bank", bank, "--duration",
                             str(DURATION_S), "--out", os.path.join(tmp, "session")],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []  # (t, line)

    def read_stdout():
        for line in proc.stdout:
            lines.append((time.monotonic() - t0, line.rstrip("\n")))

    reader = threading.Thread(target=read_stdout)
    reader.start()
    msgs = []  # (t, text)
    while True:
        try:
            data = sock.recv(4096)
            msgs.append((time.monotonic() - t0, data.decode()))
        except socket.timeout:
            if proc.poll() is not None:
                break
    reader.join()
    rc = proc.wait()
    for t, line in lines:
        print("  %6.3f s  stdout: %s" % (t, line))
    for t, m in msgs:
        print("  %6.3f s  notify: %s" % (t, m.replace("\n", " | ")))
    if rc != 0:
        fail("tensorhapd exited with %d" % rc)

    running = [t for t, line in lines if line.startswith("tensorhapd: running:")]
    ready = [t for t, m in msgs if m.split("\n")[0] == "READY=1"]
    stopping = [t for t, m in msgs if m.split("\n")[0] == "STOPPING=1"]
    pets = [t for t, m in msgs if m == "WATCHDOG=1"]
    status = [m for t, m in msgs if "STATUS=running: tick " in m]
    if len(ready) != 1:
        fail("%d READY=1 messages, want 1" % len(ready))
    if not running:
        fail("no 'tensorhapd: running:' line")
    if ready and running and ready[0] < running[0] - 0.05:  # stdout is read by another thread: 50 ms of slack
        fail("READY=1 at %.3f s, before the loop ran (%.3f s)" % (ready[0], running[0]))
    if len(stopping) != 1:
        fail("%d STOPPING=1 messages, want 1" % len(stopping))
    elif msgs[-1][0] != stopping[0]:
        fail("STOPPING=1 is not the last message")
    if ready:
        after = [t for t in pets if t > ready[0]]
        want = int(0.5 * (DURATION_S - ready[0]) / (WATCHDOG_USEC * 1e-6 / 2))
        if len(after) < max(want, 3):
            fail("%d WATCHDOG=1 after READY in %.1f s, want >= %d" % (len(after), DURATION_S - ready[0], max(want, 3)))
        gaps = [b - a for a, b in zip([ready[0]] + after, after)]
        if gaps and max(gaps) >= WATCHDOG_USEC * 1e-6:
            fail("a gap of %.3f s between pets, >= WatchdogSec %.3f s" % (max(gaps), WATCHDOG_USEC * 1e-6))
        print("deploy notify: READY=1 at %.3f s, %d WATCHDOG=1 after it (largest gap %.3f s), %d STATUS lines"
              % (ready[0], len(after), max(gaps) if gaps else 0.0, len(status)))
    if not status:
        fail("no STATUS=running: tick ... line")
    # The trace's growth rate, for docs/operations.md (disk use of a long-running service).
    trace = os.path.join(tmp, "session", "trace.csv")
    if os.path.exists(trace):
        with open(trace) as f:
            rows = sum(1 for _ in f) - 1
        if rows > 0:
            per_row = os.path.getsize(trace) / rows
            print("deploy notify: trace.csv %d rows, %.0f bytes per tick (%.1f GB per day at 1 kHz)"
                  % (rows, per_row, per_row * 1000 * 86400 / 1e9))

sys.exit(1 if failures else 0)
