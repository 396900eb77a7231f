#!/usr/bin/env bash
# Reading speed per layout: one hour of a 200 Hz walk (720,000 samples) in each text layout
# and as a Sensor Logger export's zip (two deflated files merged),
# read through the checks without the filter (examples/read_speed.rs). Prints samples/s from
# the best of three runs of each; asserts nothing (timings on a shared machine belong in a
# report, not a test). End to end with the filter: scripts/perf.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet --example read_speed
bin=target/release/examples/read_speed
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
"$bin" write "$dir"
for layout in csv xio pyshoe sensorconnect px4 movella xsens shimmer columns sensorlogger; do
  extra=""
  [ "$layout" = columns ] && extra=columns
  best=""
  for run in 1 2 3; do
    /usr/bin/time -f "%U %S" -o "$dir/time" "$bin" read "$dir/$layout.txt" $extra >"$dir/n"
    read -r user sys <"$dir/time"
    secs=$(awk "BEGIN{print $user + $sys}")
    if [ -z "$best" ] || awk "BEGIN{exit !($secs < $best)}"; then best=$secs; fi
  done
  n=$(cat "$dir/n")
  echo "$layout: $n samples, best ${best} s of CPU, $(awk "BEGIN{printf \"%.0f\", $n / $best}") samples/s"
done
