#!/usr/bin/env bash
# Issue 17's queue figure: `serve` given a queue of N ten-minute 200 Hz uploads (N=200 unless
# set; about 120,000 samples each) by CLIENTS concurrent uploaders as fast as it takes them.
# Prints uploads per second (202s), jobs done per second, the time from the first 202 to the
# last done, the server's CPU (cores busy on average) and peak memory meanwhile, and the
# uploaders' and the whole machine's CPU (everything else running shows there too).
# Asserts nothing: timings on a shared machine belong in a report. Stops by itself.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
# PEDNAV_BIN: another server binary to load (to compare two builds in one sitting).
bin=${PEDNAV_BIN:-$(realpath "${CARGO_TARGET_DIR:-target}")/release/pednav}
dir=$(mktemp -d)
port=${PORT:-18183}
n=${N:-200}
clients=${CLIENTS:-4}
"$bin" simulate --out "$dir/walk" --rounds 21 --scheme 2 --seed 1 >/dev/null
"$bin" serve --db "$dir/q.db" --listen "127.0.0.1:$port" ${WORKERS:+--workers $WORKERS} \
    >"$dir/serve.log" 2>&1 &
server=$!
trap 'kill $server 2>/dev/null; wait $server 2>/dev/null; rm -rf "$dir"' EXIT
for _ in $(seq 100); do curl -sf "http://127.0.0.1:$port/healthz" >/dev/null && break; sleep 0.1; done
key=$("$bin" keys create --db "$dir/q.db" --name queue | tail -n 1)
python3 - "$key" "$port" "$dir/walk/imu.csv" "$server" "$n" "$clients" <<'PY'
import json, os, sys, threading, time, urllib.request
key, port, path, pid, n, clients = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5]), int(sys.argv[6])
body = open(path, "rb").read()
auth = {"Authorization": "Bearer " + key}
base = f"http://127.0.0.1:{port}/v1/sessions"
tick = os.sysconf("SC_CLK_TCK")

def cpu_s():
    # utime + stime of the server, fields 14 and 15 of /proc/PID/stat.
    f = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / tick

def hwm_mib():
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024

def machine_busy_s():
    # Every core's busy time (user, nice, system, irq, softirq, steal) from /proc/stat: what
    # the server, the uploaders and anything else running took together.
    f = [int(x) for x in open("/proc/stat").readline().split()[1:9]]
    return (f[0] + f[1] + f[2] + f[5] + f[6] + f[7]) / tick

def own_cpu_s():
    t = os.times()
    return t.user + t.system

accepted, failed_uploads = [], []
lock = threading.Lock()
todo = iter(range(n))

def uploader():
    while True:
        with lock:
            i = next(todo, None)
        if i is None:
            return
        req = urllib.request.Request(base + "?latitude_deg=52.94&height_m=50", data=body,
                                     method="POST", headers={**auth, "Content-Type": "text/csv"})
        try:
            urllib.request.urlopen(req, timeout=120).read()
            with lock:
                accepted.append(time.perf_counter())
        except Exception as e:
            with lock:
                failed_uploads.append(repr(e))

def count(status):
    total, cursor = 0, None
    while True:
        url = f"{base}?status={status}&limit=200" + (f"&cursor={cursor}" if cursor else "")
        page = json.load(urllib.request.urlopen(urllib.request.Request(url, headers=auth)))
        total += len(page["sessions"])
        cursor = page.get("next_cursor")
        if not cursor:
            return total

cpu0, busy0, own0, t0 = cpu_s(), machine_busy_s(), own_cpu_s(), time.perf_counter()
threads = [threading.Thread(target=uploader) for _ in range(clients)]
for t in threads:
    t.start()
for t in threads:
    t.join()
last_202 = time.perf_counter()
while True:
    done, failed = count("done"), count("failed")
    if done + failed >= len(accepted):
        break
    time.sleep(0.05)
end = time.perf_counter()
cpu = cpu_s() - cpu0
busy, own = machine_busy_s() - busy0, own_cpu_s() - own0
first = min(accepted) if accepted else t0
print(f"{len(accepted)} of {n} uploads accepted ({len(failed_uploads)} refused), {clients} clients, "
      f"{len(body) / 1e6:.1f} MB each")
print(f"uploads: {len(accepted) / (last_202 - t0):.2f} per second (first request to last 202 {last_202 - t0:.1f} s)")
print(f"jobs: {done} done, {failed} failed; first 202 to last done {end - first:.1f} s, "
      f"{done / (end - first):.2f} done per second")
print(f"server: {cpu:.1f} s of CPU in {end - t0:.1f} s wall = {cpu / (end - t0):.2f} cores busy on average; "
      f"peak memory {hwm_mib():.0f} MiB")
print(f"uploaders (this script, on the same cores): {own / (end - t0):.2f} cores; the machine: "
      f"{busy / (end - t0):.2f} of {os.cpu_count()} cores busy, load average "
      f"{open('/proc/loadavg').read().split()[0]} at the end")
if failed_uploads:
    print("first refusal:", failed_uploads[0])
PY
