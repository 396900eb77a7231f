#!/usr/bin/env bash
# Issue 3's throughput figure: GET of a stored trajectory under load, with wrk on loopback
# against the real server (release build). The session is the x-io walk (16,334 samples).
# Prints wrk's figures for the whole trajectory as JSON, thinned to every 10th sample, and as
# GeoJSON, each plain and gzip-compressed (as a browser asks), then the session itself;
# asserts nothing (a shared machine's timings belong in a report, not a test).
# DURATION (s, default 10), CONNECTIONS (default 32), THREADS (wrk threads, default 1).
set -euo pipefail
cd "$(dirname "$0")/.."
command -v wrk >/dev/null || { echo "needs wrk (apt-get install wrk)"; exit 1; }
cargo build --release --quiet
# Where cargo put the build (CARGO_TARGET_DIR, if set, else ./target).
bin=$(realpath "${CARGO_TARGET_DIR:-target}")/release/pednav
dir=$(mktemp -d)
port=${PORT:-18182}
"$bin" serve --db "$dir/p.db" --listen "127.0.0.1:$port" >"$dir/serve.log" 2>&1 &
server=$!
trap 'kill $server 2>/dev/null; wait $server 2>/dev/null; rm -rf "$dir"' EXIT
base="http://127.0.0.1:$port"
for _ in $(seq 100); do curl -sf "$base/healthz" >/dev/null && break; sleep 0.1; done
key=$("$bin" keys create --db "$dir/p.db" --name load | tail -n 1)
id=$(curl -sf -H "Authorization: Bearer $key" -H 'Content-Type: text/csv' \
  --data-binary @tests/data/xio/short_walk.csv "$base/v1/sessions?latitude_deg=51.5" |
  python3 -c 'import json,sys; print(json.load(sys.stdin)["id"])')
for _ in $(seq 200); do
  s=$(curl -sf -H "Authorization: Bearer $key" "$base/v1/sessions/$id" |
    python3 -c 'import json,sys; print(json.load(sys.stdin)["status"])')
  [ "$s" = done ] && break
  sleep 0.05
done
echo "session $id: $s; $(nproc) cores; wrk -t${THREADS:-1} -c${CONNECTIONS:-32} -d${DURATION:-10}s"
run() { # run ENCODING PATH
  local url="$base/v1/sessions/$id${2:+/$2}"
  local bytes
  bytes=$(curl -sf -H "Authorization: Bearer $key" -H "Accept-Encoding: $1" "$url" | wc -c)
  echo "== GET /v1/sessions/{id}${2:+/$2}, Accept-Encoding: ${1:-none} ($bytes bytes sent)"
  wrk -t"${THREADS:-1}" -c"${CONNECTIONS:-32}" -d"${DURATION:-10}s" --latency \
    -H "Authorization: Bearer $key" -H "Accept-Encoding: $1" "$url" |
    grep -E "Requests/sec|Transfer/sec|50%|99%|Non-2xx|Socket errors"
}
for path in "trajectory" "trajectory?every=10" "trajectory.geojson"; do
  run "" "$path"
  run gzip "$path"
done
run "" ""
