#!/usr/bin/env bash
# The job at the end of an hour-long live walk (720,000 samples at 200 Hz in 36,000 batches
# of 20, stored in SQLite; examples/live_end.rs), two ways in paired runs: `csv`, as before
# (the batches written out as the walk's CSV, then parsed), and `direct`, as now (the stored
# rows straight into the reader and the filter). Each run is a process of its own: its wall
# time from reading the batches to the results, and its peak resident memory. Prints every
# run, the medians and their ratio; asserts nothing but that both ways give the same results
# (timings on a shared machine belong in a report, not a test).
set -euo pipefail
cd "$(dirname "$0")/.."
pairs=${PAIRS:-5}
cargo build --release --locked --quiet --example live_end
bin=target/release/examples/live_end
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
id=$("$bin" store "$dir/live.db")
for i in $(seq "$pairs"); do
  # Alternate which goes first, so that neither always runs on a warmer cache.
  if [ $((i % 2)) -eq 1 ]; then order="csv direct"; else order="direct csv"; fi
  for how in $order; do
    "$bin" job "$dir/live.db" "$id" "$how" | tee -a "$dir/runs"
  done
done
if [ "$(awk '{print $NF}' "$dir/runs" | sort -u | wc -l)" -ne 1 ]; then
  echo "the two ways gave different results" >&2
  exit 1
fi
median() { sort -g | awk '{a[NR]=$1} END{print (NR%2) ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2}'; }
for how in csv direct; do
  t=$(awk -v h="$how" '$1==h{print $2}' "$dir/runs" | median)
  m=$(awk -v h="$how" '$1==h{print $5}' "$dir/runs" | median)
  echo "$how: median $t s, median peak $m kB"
  eval "t_$how=$t m_$how=$m"
done
awk -v a="$t_csv" -v b="$t_direct" -v c="$m_csv" -v d="$m_direct" \
  'BEGIN{printf "direct/csv: time %.2f, peak memory %.2f\n", b/a, d/c}'
