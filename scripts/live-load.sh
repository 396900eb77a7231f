#!/usr/bin/env bash
# Issue 4's load figure: DEVICES (default "50 100 200 300") devices streaming at once to the
# real server on loopback, each at 200 Hz in batches of 20, in real time for SECONDS (default
# 30): how many batches are acknowledged, the time from sending a batch to its ack (p50, p99,
# max), and the server's CPU use over the run. Prints figures; asserts nothing.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet --bin pednav --example live_load
# PEDNAV_BIN: another server binary to load (to compare two builds in one sitting).
bin=${PEDNAV_BIN:-$PWD/target/release/pednav}
load=$PWD/target/release/examples/live_load
dir=$(mktemp -d)
port=${PORT:-18183}
# A simulated 200 Hz walk, long enough for the run.
"$bin" simulate --out "$dir/walk" --rounds 10 --scheme 2 >/dev/null
"$bin" serve --db "$dir/p.db" --listen "127.0.0.1:$port" --workers 2 >"$dir/serve.log" 2>&1 &
server=$!
trap 'kill $server 2>/dev/null; wait $server 2>/dev/null; rm -rf "$dir"' EXIT
for _ in $(seq 100); do curl -sf "http://127.0.0.1:$port/healthz" >/dev/null && break; sleep 0.1; done
key=$("$bin" keys create --db "$dir/p.db" --name load | tail -n 1)
ticks=$(getconf CLK_TCK)
# The disk under the database: an ack waits for a sync, so its tail bounds the ack's.
python3 - "$dir" <<'PY'
import os, sys, time
fd = os.open(os.path.join(sys.argv[1], "fsync-probe"), os.O_WRONLY | os.O_CREAT)
lat, end = [], time.time() + 10
while time.time() < end:
    os.write(fd, b"x" * 4096)
    t0 = time.perf_counter(); os.fsync(fd); lat.append(time.perf_counter() - t0)
    time.sleep(0.002)
lat.sort()
q = lambda p: lat[min(int(len(lat) * p), len(lat) - 1)] * 1e3
print(f"disk: {len(lat)} fsyncs in 10 s, p50 {q(0.5):.2f} ms, p99 {q(0.99):.2f} ms, "
      f"p99.9 {q(0.999):.1f} ms, max {lat[-1] * 1e3:.1f} ms, {sum(x > 0.02 for x in lat)} over 20 ms")
PY
cpu() { awk '{print $14 + $15}' "/proc/$server/stat"; }
echo "$(nproc) cores; each device 200 Hz in batches of 20 for ${SECONDS_PER_RUN:-30} s"
for n in ${DEVICES:-50 100 200 300}; do
  c0=$(cpu); t0=$(date +%s.%N)
  "$load" "ws://127.0.0.1:$port" "$key" "$dir/walk/imu.csv" "$n" "${SECONDS_PER_RUN:-30}"
  c1=$(cpu); t1=$(date +%s.%N)
  python3 -c "print(f'  server CPU: {($c1 - $c0) / $ticks / ($t1 - $t0) * 100:.0f} % of one core over {$t1 - $t0:.1f} s')"
done
