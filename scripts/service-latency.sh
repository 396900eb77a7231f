#!/usr/bin/env bash
# Issue 3's latency figure: a 10-minute 200 Hz walk (about 120,000 samples) uploaded to the
# real server on loopback, and the time from the end of the upload to `status: done`.
# Prints figures; asserts nothing (timings on a shared machine belong in a report).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
# Where cargo put the build (CARGO_TARGET_DIR, if set, else ./target).
bin=$(realpath "${CARGO_TARGET_DIR:-target}")/release/pednav
dir=$(mktemp -d)
port=${PORT:-18181}
"$bin" simulate --out "$dir/walk" --rounds 21 --scheme 2 >/dev/null
"$bin" serve --db "$dir/p.db" --listen "127.0.0.1:$port" >"$dir/serve.log" 2>&1 &
server=$!
trap 'kill $server 2>/dev/null; rm -rf "$dir"' EXIT
for _ in $(seq 50); do curl -sf "http://127.0.0.1:$port/healthz" >/dev/null && break; sleep 0.1; done
key=$("$bin" keys create --db "$dir/p.db" --name latency | tail -n 1)
python3 - "$key" "$port" "$dir/walk/imu.csv" <<'PY'
import json, sys, time, urllib.request
key, port, path = sys.argv[1], sys.argv[2], sys.argv[3]
body = open(path, "rb").read()
auth = {"Authorization": "Bearer " + key}
base = f"http://127.0.0.1:{port}/v1/sessions"
for run in range(5):
    req = urllib.request.Request(base + "?latitude_deg=52.94&height_m=50", data=body, method="POST",
                                 headers={**auth, "Content-Type": "text/csv"})
    t0 = time.perf_counter()
    sid = json.load(urllib.request.urlopen(req))["id"]
    uploaded = time.perf_counter()
    while True:
        s = json.load(urllib.request.urlopen(urllib.request.Request(f"{base}/{sid}", headers=auth)))
        if s["status"] in ("done", "failed"):
            break
        time.sleep(0.005)
    done = time.perf_counter()
    print(f"run {run}: {s['metrics']['samples'] if s['metrics'] else '-'} samples, upload {uploaded - t0:.3f} s, "
          f"{s['status']} {done - uploaded:.3f} s after the upload finished (polled every 5 ms)")
PY
