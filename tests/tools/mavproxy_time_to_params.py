"""Time from MAVProxy's start to its "Received N parameters" against a plumb-sitl binary.

    MAVPROXY=path/to/mavproxy.py python tests/tools/mavproxy_time_to_params.py target/release/plumb-sitl 8

MAVProxy 1.8.75 first asks for the parameters over MAVLink FTP; without an answer it waits
~12 s for the FTP timeout before falling back to PARAM_REQUEST_LIST.
"""
import os
import select
import signal
import subprocess
import sys
import tempfile
import time

workdir = tempfile.mkdtemp(prefix="plumb-mavproxy-")
binary, inst = sys.argv[1], int(sys.argv[2])
api = 14540 + inst
v = subprocess.Popen([binary, "--instance", str(inst)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
time.sleep(1.0)
t0 = time.monotonic()
mp = subprocess.Popen([os.environ.get("MAVPROXY", "mavproxy.py"), f"--master=udpin:127.0.0.1:{api}", "--non-interactive",
                       "--source-system=250", f"--state-basedir={workdir}/state"], cwd=workdir,
                      stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1)
result = None
lines = []
end = t0 + 60
while time.monotonic() < end:
    r, _, _ = select.select([mp.stdout], [], [], 0.5)
    if not r:
        continue
    line = mp.stdout.readline()
    if not line:
        break
    lines.append(f"{time.monotonic()-t0:6.2f} {line.rstrip()}")
    if "Received" in line and "parameters" in line:
        result = time.monotonic() - t0
        break
mp.send_signal(signal.SIGINT); v.send_signal(signal.SIGINT)
for p in (mp, v):
    try: p.wait(timeout=5)
    except subprocess.TimeoutExpired: p.kill()
print("\n".join(lines[-12:]))
print(f"time to parameters: {result if result is None else round(result, 2)} s")
