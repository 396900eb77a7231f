#!/usr/bin/env bash
# Issue 4's load figure: DEVICES (default "50 100 200 300") devices streaming at once to the
# real server on loopback, each at 200 Hz in batches of 20, in real time for SECONDS (default
# 30): how many batches are acknowledged, the time from sending a batch to its ack (p50, p99,
# max) and to each position it gave, the server's own ack and commit times from /metrics, and
# its CPU use and memory over the run (and the load generator's CPU, which shares the cores),
# the load average, and the WAL's size each second during the run and 5 s after it. FLOOR=1 adds the same load against null endpoints (below).
# LIVE_LOAD_DUMP=FILE keeps every batch's figures; BINARY=1 sends binary frames, not JSON; SERVE_LOG=FILE keeps
# the server's log. Prints figures; asserts nothing.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet --bin pednav --example live_load
# PEDNAV_BIN: another server binary to load (to compare two builds in one sitting).
# SERVE_ARGS: more flags for `serve` (e.g. `--live-lease-s 3`, to renew leases five times as
# often).
# Where cargo put the build (CARGO_TARGET_DIR, if set, else ./target).
target=$(realpath "${CARGO_TARGET_DIR:-target}")
bin=${PEDNAV_BIN:-$target/release/pednav}
load=$target/release/examples/live_load
dir=$(mktemp -d)
port=${PORT:-18183}
# A simulated 200 Hz walk, long enough for the run.
"$bin" simulate --out "$dir/walk" --rounds 10 --scheme 2 >/dev/null
# One key streams every device, and 1,000 devices are more sockets than the defaults take
# (256 a key, 960 connections): the limits are raised to the largest N, with room to spare.
most=$(printf '%s\n' ${DEVICES:-50 100 200 300} | sort -n | tail -n 1)
ulimit -n "$(ulimit -Hn)"
"$bin" serve --db "$dir/p.db" --listen "127.0.0.1:$port" --workers 2 \
  --max-sockets-per-key $((most + 64)) --max-connections $((most + 128)) ${SERVE_ARGS:-} \
  >"${SERVE_LOG:-$dir/serve.log}" 2>&1 &
server=$!
trap 'kill $server 2>/dev/null; wait $server 2>/dev/null; rm -rf "$dir"' EXIT
for _ in $(seq 100); do curl -sf "http://127.0.0.1:$port/healthz" >/dev/null && break; sleep 0.1; done
key=$("$bin" keys create --db "$dir/p.db" --name load | tail -n 1)
ticks=$(getconf CLK_TCK)
# The disk under the database: an ack waits for a sync, so its tail bounds the ack's. The
# probe syncs as the batch writer does (a write and an fdatasync, at most one per 1 ms, on
# its own, with nothing else running) and reports both each sync's time and the arrival view:
# for a batch arriving at a random moment, how long until a sync that started after it has
# finished. That second figure is the floor under any ack p99 on this disk.
python3 - "$dir" <<'PY'
import bisect, os, random, sys, time
fd = os.open(os.path.join(sys.argv[1], "fsync-probe"), os.O_WRONLY | os.O_CREAT)
syncs, end, off = [], time.time() + 10, 0
while time.time() < end:
    os.pwrite(fd, b"x" * 4096, off)
    off = (off + 4096) % (1 << 20)
    t0 = time.perf_counter(); os.fdatasync(fd); syncs.append((t0, time.perf_counter()))
    time.sleep(0.001)
lat = sorted(b - a for a, b in syncs)
q = lambda xs, p: xs[min(int(len(xs) * p), len(xs) - 1)] * 1e3
starts = [a for a, _ in syncs]
rng = random.Random(1)
arrive = sorted(
    syncs[bisect.bisect_left(starts, t)][1] - t
    for t in (rng.uniform(starts[0], starts[-2]) for _ in range(100_000))
)
print(f"disk: {len(lat)} syncs in 10 s, p50 {q(lat, 0.5):.2f} ms, p99.9 {q(lat, 0.999):.1f} ms, "
      f"max {lat[-1] * 1e3:.1f} ms, {sum(x > 0.02 for x in lat)} over 20 ms; "
      f"a batch arriving at random is on disk after p50 {q(arrive, 0.5):.1f} ms, "
      f"p99 {q(arrive, 0.99):.1f} ms")
PY
cpu() { awk '{print $14 + $15}' "/proc/$server/stat"; }
# The server's own view, from /metrics: the histograms of ack times (batch read to ack
# written) and group commits, as the bucket that holds the 50th and 99th percentile.
scrape() { curl -sf "http://127.0.0.1:$port/metrics" | grep -E '^pednav_live_(ack|commit)_seconds_bucket'; }
server_view() {
  python3 - "$1" "$2" <<'PY'
import re, sys
def read(path):
    out = {}
    for line in open(path):
        m = re.match(r'pednav_live_(\w+)_seconds_bucket\{le="([^"]+)"\} (\d+)', line)
        if m:
            out.setdefault(m[1], []).append((float(m[2]), int(m[3])))
    return out
before, after = read(sys.argv[1]), read(sys.argv[2])
for name in ("ack", "commit"):
    rows = [(le, n - dict(before.get(name, [])).get(le, 0)) for le, n in after.get(name, [])]
    total = rows[-1][1] if rows else 0
    def q(p):
        for le, n in rows:
            if n >= p * total:
                return "over 3.3 s" if le == float("inf") else f"<= {le * 1e3:.1f} ms"
    print(f"  server {name}s: {total}; p50 {q(0.5)}, p99 {q(0.99)}")
PY
}
echo "$(nproc) cores; each device 200 Hz in batches of 20 for ${SECONDS_PER_RUN:-30} s"
# FLOOR=1: before each run, the same load against the generator's null endpoints, so that
# what the machine sets and what the service adds are measured side by side, in the same
# sitting: one acks at once, the other once an fdatasync on the database's disk has covered
# the batch (group commit, one thread); neither runs a filter or SQLite.
if [ "${FLOOR:-0}" = 1 ]; then
  "$load" --null-server "127.0.0.1:$((port + 1))" &
  null=$!
  "$load" --null-server "127.0.0.1:$((port + 2))" "$dir/null-sync.log" &
  null_sync=$!
  trap 'kill $server $null $null_sync 2>/dev/null; wait $server 2>/dev/null; rm -rf "$dir"' EXIT
fi
for n in ${DEVICES:-50 100 200 300}; do
  if [ "${FLOOR:-0}" = 1 ]; then
    printf 'null endpoint, '
    "$load" "ws://127.0.0.1:$((port + 1))" none "$dir/walk/imu.csv" "$n" "${SECONDS_PER_RUN:-30}" | sed -n 1p
    printf 'null endpoint with fdatasync, '
    "$load" "ws://127.0.0.1:$((port + 2))" none "$dir/walk/imu.csv" "$n" "${SECONDS_PER_RUN:-30}" | sed -n 1p
  fi
  scrape >"$dir/m0"; c0=$(cpu); t0=$(date +%s.%N)
  # The WAL's size each second, during the run and for 5 s after it; the server's resident
  # memory (kB) each second during the run, against what it held just before.
  rss() { awk '/^VmRSS/ {print $2}' "/proc/$server/status"; }
  rss0=$(rss)
  ( while :; do stat -c %s "$dir/p.db-wal" 2>/dev/null || echo 0; sleep 1; done ) >"$dir/wal" &
  wal=$!
  ( while :; do rss; sleep 1; done ) >"$dir/rss" &
  mem=$!
  CLK_TCK=$ticks "$load" "ws://127.0.0.1:$port" "$key" "$dir/walk/imu.csv" "$n" "${SECONDS_PER_RUN:-30}"
  kill $mem; wait $mem 2>/dev/null || true
  c1=$(cpu); t1=$(date +%s.%N); scrape >"$dir/m1"; server_view "$dir/m0" "$dir/m1"
  during=$(wc -l <"$dir/wal"); sleep 5; kill $wal; wait $wal 2>/dev/null || true
  python3 - "$dir/wal" "$during" <<'PY'
import sys
mb = [int(x) / 1e6 for x in open(sys.argv[1]).read().split()]
n = int(sys.argv[2])
print(f"  WAL each second (MB): {' '.join(f'{x:.0f}' for x in mb[:n])}; peak {max(mb[:n] or [0]):.1f}; "
      f"5 s after: {mb[-1]:.1f}")
PY
  python3 -c "print(f'  server CPU: {($c1 - $c0) / $ticks / ($t1 - $t0) * 100:.0f} % of one core over {$t1 - $t0:.1f} s, {($c1 - $c0) / $ticks / ($t1 - $t0) * 1e3 / $n:.2f} ms of CPU a second per device')"
  python3 - "$dir/rss" "$rss0" "$n" <<'PY'
import sys
kb = [int(x) for x in open(sys.argv[1]).read().split()]
before, n = int(sys.argv[2]), int(sys.argv[3])
peak = max(kb or [before])
print(f"  server memory: {before / 1024:.0f} MiB before, peak {peak / 1024:.0f} MiB during the run: "
      f"{(peak - before) / n:.0f} kB per device")
PY
  echo "  load average: $(cut -d' ' -f1-3 /proc/loadavg)"
done
