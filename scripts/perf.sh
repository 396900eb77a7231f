#!/usr/bin/env bash
# Speed and memory of `pednav process` on a one-hour 200 Hz walk (≥ 720,000 samples,
# canonical CSV), as the issue measures them. Prints figures; asserts nothing (timings on a
# shared machine belong in a report, not a test). The filter alone: `cargo bench -p nav`.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
# Where cargo put the build (CARGO_TARGET_DIR, if set, else ./target).
bin=${CARGO_TARGET_DIR:-target}/release/pednav
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT

# 126 rounds of the office loop with the paper's scheme 2 at 6 °/s: just over an hour.
"$bin" simulate --out "$dir" --rounds 126 --scheme 2 --rate-deg-s 6 --seed 1 >/dev/null
samples=$(($(wc -l <"$dir/imu.csv") - 1))
size=$(du -m "$dir/imu.csv" | cut -f1)
echo "walk: $samples samples, ${size} MB of CSV"

best=""
for run in 1 2 3; do
  /usr/bin/time -f "%e %M" -o "$dir/time" "$bin" process "$dir/imu.csv" --json >"$dir/out.json"
  read -r secs kb <"$dir/time"
  echo "run $run: ${secs} s wall, peak RSS $((kb / 1024)) MB"
  if [ -z "$best" ] || awk "BEGIN{exit !($secs < $best)}"; then best=$secs; fi
done
rate=$(awk "BEGIN{printf \"%.0f\", $samples / $best}")
echo "best: ${best} s for $samples samples = $rate samples/s end to end (parse + filter + metrics)"
echo "metrics: $(head -c 200 "$dir/out.json")…"
