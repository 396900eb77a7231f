#!/usr/bin/env bash
# Schemathesis against the real server with openapi.yaml: every check, on every operation,
# with a done session (the x-io walk, given a start point for GPX and KML) to reach the
# trajectory operations. Exits non-zero on any failure. Every check is on by default; none is
# named on the command line (`--checks all`), which would override the per-operation settings of
# the config files (schemathesis: CLI options take precedence over [[operations]]). One worker: with two, one stateful scenario can delete a session another has
# just created (ids come from the list), and one run here stopped on a CPython error inside
# hypothesis ("AST constructor recursion depth mismatch"). Usage: .ci/schemathesis.sh BINARY
set -euo pipefail
cd "$(dirname "$0")/.."
bin=$(realpath "${1:?usage: .ci/schemathesis.sh PEDNAV_BINARY}")
dir=$(mktemp -d)
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
"$bin" serve --db "$dir/st.db" --listen "127.0.0.1:$port" >"$dir/serve.log" 2>&1 &
server=$!
trap 'kill $server 2>/dev/null || true; wait $server 2>/dev/null || true; [ -n "${KEEP:-}" ] && cp "$dir/serve.log" "$KEEP"; rm -rf "$dir"' EXIT
base="http://127.0.0.1:$port"
for _ in $(seq 100); do curl -sf "$base/healthz" >/dev/null && break; sleep 0.1; done
key=$("$bin" keys create --db "$dir/st.db" --name schemathesis | tail -n 1)
session=$(curl -sf -H "Authorization: Bearer $key" -H 'Content-Type: text/csv' \
  --data-binary @tests/data/xio/short_walk.csv "$base/v1/sessions?latitude_deg=51.5&longitude_deg=-0.12" |
  python3 -c 'import json,sys; print(json.load(sys.stdin)["id"])')
for _ in $(seq 300); do
  status=$(curl -sf -H "Authorization: Bearer $key" "$base/v1/sessions/$session" |
    python3 -c 'import json,sys; print(json.load(sys.stdin)["status"])')
  [ "$status" = done ] && break
  sleep 0.1
done
[ "$status" = done ] || { echo "the seed session is $status"; exit 1; }
export PEDNAV_SESSION=$session
run() { # run CONFIG PHASES
  schemathesis --config-file "$1" run openapi.yaml --url "$base" \
    -H "Authorization: Bearer $key" --max-examples "${MAX_EXAMPLES:-100}" \
    --workers 1 --seed "${SEED:-1}" --phases "$2"
}
run .ci/schemathesis-seeded.toml examples,coverage,fuzzing
run .ci/schemathesis.toml stateful
