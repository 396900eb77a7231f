#!/usr/bin/env bash
# Issue 16's figures, on SQLite and on Postgres in one run: upload→done for a 10-minute walk,
# GETs per second of a session and of a stored trajectory, the live ack p99 with DEVICES
# devices streaming at once (examples/live_load, as scripts/live-load.sh), and jobs per second
# for a queue of QUEUE uploads on one node and (Postgres) on two nodes sharing the database.
# The real server on loopback (release build); Postgres is a throwaway cluster
# (.ci/postgres.sh). Prints figures (medians of RUNS runs where a figure is timed per run);
# asserts nothing.
# RUNS (default 5), GET_SECONDS (default 5), GET_CLIENTS (default 8), QUEUE (default 200),
# DEVICES (default 200), LIVE_SECONDS (default 20).
set -euo pipefail
cd "$(dirname "$0")/.."
# The build the test suite makes (the binary and examples/live_load with the suite's features),
# so that running this after the tests rebuilds nothing.
cargo test --workspace --release --locked --no-run --quiet
target=$(realpath "${CARGO_TARGET_DIR:-target}")
bin=$target/release/pednav
load=$target/release/examples/live_load
dir=$(mktemp -d)
# The cluster's own directory (not under $dir, which only root may enter when root runs
# this: the cluster runs as the postgres user then).
pg_dir=$(mktemp -d)
pg_port=${PG_PORT:-54339}
servers=()
cleanup() {
  for s in "${servers[@]}"; do kill "$s" 2>/dev/null || true; wait "$s" 2>/dev/null || true; done
  .ci/postgres.sh stop "$pg_dir" 2>/dev/null || true
  rm -rf "$dir" "$pg_dir"
}
trap cleanup EXIT
pg=$(.ci/postgres.sh start "$pg_dir" "$pg_port")
"$bin" simulate --out "$dir/walk" --rounds 21 --scheme 2 >/dev/null
echo "$(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg); 10-minute walk: $(($(wc -l <"$dir/walk/imu.csv") - 1)) samples"

# start_node DB PORT: a node on DB, listening on PORT.
start_node() {
  "$bin" serve --db "$1" --listen "127.0.0.1:$2" --workers 2 >>"$dir/serve-$2.log" 2>&1 &
  servers+=($!)
  for _ in $(seq 100); do curl -sf "http://127.0.0.1:$2/healthz" >/dev/null && return; sleep 0.1; done
  echo "node on port $2 did not start"; cat "$dir/serve-$2.log"; exit 1
}
stop_nodes() {
  for s in "${servers[@]}"; do kill "$s" 2>/dev/null || true; wait "$s" 2>/dev/null || true; done
  servers=()
}

figures() { # figures LABEL DB PORTS...
  local label=$1 db=$2
  shift 2
  for p in "$@"; do start_node "$db" "$p"; done
  local key
  key=$("$bin" keys create --db "$db" --name figures | tail -n 1)
  python3 - "$label" "$key" "$dir/walk/imu.csv" tests/data/xio/short_walk.csv "$@" <<'PY'
import http.client, json, os, statistics, sys, threading, time
label, key, walk, short, ports = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5:]
runs = int(os.environ.get("RUNS", "5"))
get_s = float(os.environ.get("GET_SECONDS", "5"))
clients = int(os.environ.get("GET_CLIENTS", "8"))
queue = int(os.environ.get("QUEUE", "200"))
auth = {"Authorization": "Bearer " + key}

def conn(port):
    return http.client.HTTPConnection("127.0.0.1", int(port), timeout=120)

def post(c, body, query="?latitude_deg=52.94&height_m=50"):
    c.request("POST", "/v1/sessions" + query, body=body, headers={**auth, "Content-Type": "text/csv"})
    r = c.getresponse()
    data = r.read()
    assert r.status == 202, (r.status, data)
    return json.loads(data)["id"]

def status(c, sid):
    c.request("GET", f"/v1/sessions/{sid}", headers=auth)
    r = c.getresponse()
    return json.loads(r.read())["status"]

def wait_done(c, sid):
    while True:
        try:
            s = status(c, sid)
        except (http.client.RemoteDisconnected, ConnectionError):
            # The server closes a keep-alive connection left idle (while the uploads ran).
            c.close()
            continue
        if s in ("done", "failed"):
            return s
        time.sleep(0.005)

c = conn(ports[0])
ten = open(walk, "rb").read()
lat = []
sid = None
if len(ports) == 1:
    for _ in range(runs):
        sid = post(c, ten)
        t = time.perf_counter()
        assert wait_done(c, sid) == "done"
        lat.append(time.perf_counter() - t)
    print(f"{label}: upload→done, 10-minute walk: median {statistics.median(lat):.3f} s "
          f"(min {min(lat):.3f}, max {max(lat):.3f}; {runs} runs, polled every 5 ms)")

    def rate(path):
        stop = time.perf_counter() + get_s
        counts = [0] * clients
        def worker(i):
            k = conn(ports[0])
            while time.perf_counter() < stop:
                k.request("GET", path, headers=auth)
                r = k.getresponse()
                r.read()
                assert r.status == 200, r.status
                counts[i] += 1
        ts = [threading.Thread(target=worker, args=(i,)) for i in range(clients)]
        t0 = time.perf_counter()
        for t in ts: t.start()
        for t in ts: t.join()
        return sum(counts) / (time.perf_counter() - t0)
    for path in (f"/v1/sessions/{sid}", f"/v1/sessions/{sid}/trajectory?every=10"):
        r = [rate(path) for _ in range(3)]
        print(f"{label}: GET {path.replace(sid, '{id}')}: median {statistics.median(r):.0f}/s "
              f"(3 runs of {get_s:.0f} s, {clients} Python keep-alive clients)")

# The queue: QUEUE uploads of the x-io walk, spread over the nodes by 8 uploaders, timed from
# the first upload to the last job done.
body = open(short, "rb").read()
ids, lock = [], threading.Lock()
def uploader(i):
    k = conn(ports[i % len(ports)])
    for n in range(i, queue, 8):
        sid = post(k, body, "?latitude_deg=51.5")
        with lock:
            ids.append(sid)
t0 = time.perf_counter()
ts = [threading.Thread(target=uploader, args=(i,)) for i in range(8)]
for t in ts: t.start()
for t in ts: t.join()
uploaded = time.perf_counter() - t0
for sid in ids:
    assert wait_done(c, sid) == "done", sid
took = time.perf_counter() - t0
print(f"{label}: queue of {queue} x-io uploads on {len(ports)} node(s) of 2 workers: "
      f"{queue / took:.1f} jobs/s ({took:.1f} s from the first upload to the last done; "
      f"uploads took {uploaded:.1f} s)")
PY
  # Last, so that the jobs of the walks it ends delay none of the figures above.
  if [ $# = 1 ]; then
    printf '%s: live, ' "$label"
    "$load" "ws://127.0.0.1:$1" "$key" "$dir/walk/imu.csv" "${DEVICES:-200}" "${LIVE_SECONDS:-20}" | sed -n 1p
  fi
  stop_nodes
}

figures "sqlite" "sqlite:$dir/figures.db" 18401
psql -q "$pg" -c "CREATE DATABASE figures_one" -c "CREATE DATABASE figures_two"
figures "postgres" "${pg%/postgres}/figures_one" 18402
figures "postgres, two nodes" "${pg%/postgres}/figures_two" 18403 18404
