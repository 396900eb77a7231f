#!/usr/bin/env bash
# Issue 14's severe cases, end to end against the real binary on loopback, with the figures
# they are judged by: /metrics series after many requests with invented methods; connections
# slow clients still hold after the header timeout; time from `pednav keys revoke` to the
# device socket's close (4401); the WAL during and after a 200-device live run (through
# scripts/live-load.sh); the server's peak memory for one 200 MB upload and for 24 concurrent
# GET /raw of it, with /healthz latency meanwhile. Prints figures; asserts nothing.
# QUICK=1: a shorter run (5,000 methods, a 50 MB upload, 50 devices for 5 s).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet --bin pednav
target=$(realpath "${CARGO_TARGET_DIR:-target}")
bin=${PEDNAV_BIN:-$target/release/pednav}
dir=$(mktemp -d)
port=${PORT:-18191}
url="http://127.0.0.1:$port"
quick=${QUICK:-0}
methods=20000 upload_mb=200 devices=200 live_s=10
if [ "$quick" = 1 ]; then methods=5000 upload_mb=50 devices=50 live_s=5; fi
server=
stop() { [ -n "$server" ] && kill "$server" 2>/dev/null && wait "$server" 2>/dev/null; server=; }
trap 'stop; rm -rf "$dir"' EXIT
start() {
  "$bin" serve --db "$dir/p.db" --listen "127.0.0.1:$port" --header-timeout-s 2 "$@" \
    >>"$dir/serve.log" 2>&1 &
  server=$!
  for _ in $(seq 100); do curl -sf "$url/healthz" >/dev/null && return; sleep 0.1; done
  echo "the server did not start" >&2; cat "$dir/serve.log" >&2; exit 1
}
start
key=$("$bin" keys create --db "$dir/p.db" --name abuse | tail -n 1)

# 1. Invented methods: each is answered 405; the series must stay a closed set.
python3 - "$port" "$methods" <<'PY'
import http.client, sys, time
port, n = int(sys.argv[1]), int(sys.argv[2])
def series():
    c = http.client.HTTPConnection("127.0.0.1", port); c.request("GET", "/metrics")
    body = c.getresponse().read().decode(); c.close()
    return sum(1 for l in body.splitlines() if l and not l.startswith("#")), len(body)
before = series()
t0 = time.time(); c = http.client.HTTPConnection("127.0.0.1", port)
for i in range(n):
    try:
        c.request(f"X{i}", "/healthz"); c.getresponse().read()
    except (http.client.HTTPException, OSError):
        c.close(); c = http.client.HTTPConnection("127.0.0.1", port)
after = series()
print(f"metrics: {before[0]} series ({before[1]} bytes) before, {after[0]} series "
      f"({after[1]} bytes) after {n} requests with invented methods ({time.time() - t0:.1f} s)")
PY

# 2. Slow clients: half a request's headers, then nothing; the header timeout is 2 s here.
python3 - "$port" <<'PY'
import socket, sys, time
port, n = int(sys.argv[1]), 100
socks = []
for _ in range(n):
    s = socket.create_connection(("127.0.0.1", port)); s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")
    socks.append(s)
time.sleep(3.5)
held = 0
for s in socks:
    s.setblocking(False)
    try:
        s.recv(65536)  # an answer or the end: the server let it go
    except BlockingIOError:
        held += 1  # nothing: still open
    except OSError:
        pass
t0 = time.perf_counter(); c = socket.create_connection(("127.0.0.1", port))
c.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"); c.recv(100)
print(f"slow clients: {held} of {n} half-header connections still held 1.5 s after the 2 s "
      f"header timeout; /healthz meanwhile {1e3 * (time.perf_counter() - t0):.1f} ms")
PY

# 3. Revocation: a device socket open, then `pednav keys revoke`; time until its close frame.
victim=$("$bin" keys create --db "$dir/p.db" --name victim | tail -n 1)
victim_id=$("$bin" keys list --db "$dir/p.db" | awk '/victim/ {print $1; exit}')
python3 - "$port" "$victim" "$bin" "$dir/p.db" "$victim_id" <<'PY'
import base64, os, socket, subprocess, sys, time
port, key, binary, db, kid = sys.argv[1:]
s = socket.create_connection(("127.0.0.1", int(port)))
s.sendall((f"GET /v1/live HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
           f"Sec-WebSocket-Key: {base64.b64encode(os.urandom(16)).decode()}\r\n"
           f"Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: pednav.v1\r\n"
           f"Authorization: Bearer {key}\r\n\r\n").encode())
head = b""
while b"\r\n\r\n" not in head:
    head += s.recv(4096)
assert head.startswith(b"HTTP/1.1 101"), head
buf = head.split(b"\r\n\r\n", 1)[1]
t0 = time.perf_counter()
subprocess.run([binary, "keys", "revoke", kid, "--db", db], check=True, capture_output=True)
revoked = time.perf_counter()
s.settimeout(10)
code = None
while code is None:
    while len(buf) < 2:
        buf += s.recv(4096)
    op, ln = buf[0] & 0x0F, buf[1] & 0x7F
    hl = 2 + (2 if ln == 126 else 8 if ln == 127 else 0)
    while len(buf) < hl:
        buf += s.recv(4096)
    if ln == 126: ln = int.from_bytes(buf[2:4], "big")
    elif ln == 127: ln = int.from_bytes(buf[2:10], "big")
    while len(buf) < hl + ln:
        buf += s.recv(4096)
    payload, buf = buf[hl:hl + ln], buf[hl + ln:]
    if op == 8:
        code = int.from_bytes(payload[:2], "big")
closed = time.perf_counter()
print(f"revoke: close {code} {1e3 * (closed - revoked):.0f} ms after `keys revoke` returned "
      f"({1e3 * (closed - t0):.0f} ms after it started)")
PY

# 4. Memory: one large upload, then 24 concurrent GET /raw of it on a fresh server (so the
# job that parsed the upload leaves nothing resident), /healthz polled meanwhile.
python3 - "$dir/big.csv" "$upload_mb" <<'PY'
import os, sys
with open(sys.argv[1], "wb") as f:
    f.write(open("tests/data/xio/short_walk.csv", "rb").read())
    for _ in range(int(sys.argv[2])):
        f.write(os.urandom(1 << 20))
PY
rss_watch() {  # PID OUT: sample VmRSS every 10 ms until OUT.stop exists; max in OUT [kB]
  python3 - "$1" "$2" <<'PY' &
import os, sys, time
pid, out = sys.argv[1], sys.argv[2]
peak = 0
while not os.path.exists(out + ".stop"):
    try:
        for l in open(f"/proc/{pid}/status"):
            if l.startswith("VmRSS:"): peak = max(peak, int(l.split()[1]))
    except OSError: break
    time.sleep(0.01)
open(out, "w").write(str(peak))
PY
}
rss_now() { awk '/^VmRSS:/ {print $2}' "/proc/$server/status"; }
base=$(rss_now)
rss_watch "$server" "$dir/up"
t0=$(date +%s.%N)
id=$(curl -sf -H "Authorization: Bearer $key" -H 'content-type: text/csv' --data-binary "@$dir/big.csv" \
  "$url/v1/sessions" | python3 -c 'import json, sys; print(json.load(sys.stdin)["id"])')
t1=$(date +%s.%N)
touch "$dir/up.stop"; sleep 0.1
up=$(cat "$dir/up")
# The job parses the upload whole: its peak is the worker's figure.
rss_watch "$server" "$dir/job"
for _ in $(seq 600); do
  st=$(curl -sf -H "Authorization: Bearer $key" "$url/v1/sessions/$id" | python3 -c 'import json, sys; print(json.load(sys.stdin)["status"])')
  [ "$st" = done ] || [ "$st" = failed ] && break; sleep 0.1
done
touch "$dir/job.stop"; sleep 0.1
echo "upload: ${upload_mb} MB + the short walk in $(python3 -c "print(f'{$t1 - $t0:.1f}')") s; server RSS $((base / 1024)) MB before, peak $(($up / 1024)) MB until the 202; the job that parses it (whole, in memory) peaked at $(($(cat "$dir/job") / 1024)) MB"
stop; start
base=$(rss_now)
rss_watch "$server" "$dir/raw"
python3 - "$port" "$dir/health" <<'PY' &
import http.client, os, sys, time
port, out = int(sys.argv[1]), sys.argv[2]
lat = []
while not os.path.exists(out + ".stop"):
    t0 = time.perf_counter(); c = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
    c.request("GET", "/healthz"); c.getresponse().read(); c.close()
    lat.append(time.perf_counter() - t0); time.sleep(0.02)
lat.sort()
open(out, "w").write(f"{len(lat)} /healthz requests meanwhile: p50 {lat[len(lat) // 2] * 1e3:.1f} ms, "
                     f"max {lat[-1] * 1e3:.1f} ms")
PY
sleep 0.3
t0=$(date +%s.%N)
pids=()
for _ in $(seq 24); do
  curl -sf -H "Authorization: Bearer $key" "$url/v1/sessions/$id/raw" -o /dev/null -w '%{size_download}\n' >>"$dir/sizes" &
  pids+=($!)
done
wait "${pids[@]}"
t1=$(date +%s.%N)
touch "$dir/raw.stop" "$dir/health.stop"; sleep 0.5
echo "raw: 24 concurrent GET /raw ($(sort -u "$dir/sizes" | tr '\n' ' ')bytes each) in $(python3 -c "print(f'{$t1 - $t0:.1f}')") s; server RSS $((base / 1024)) MB before, peak $(($(cat "$dir/raw") / 1024)) MB; $(cat "$dir/health")"
stop

# 5. The WAL under live load (scripts/live-load.sh prints it beside the ack latencies).
DEVICES=$devices SECONDS_PER_RUN=$live_s PORT=$((port + 10)) scripts/live-load.sh 2>&1 | grep -E "devices|WAL|ack" | head -n 8
