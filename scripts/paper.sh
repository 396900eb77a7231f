#!/usr/bin/env bash
# The paper's comparison on simulated walks: the ten-round office walk (GX3-25 errors, z-gyro
# bias 0.15 °/s) with the IMU turned back and forth over 360° at 6 °/s (scheme 2), and the
# same walk with a fixed IMU, whose gyro bias starts either at the standstill mean (the
# default, and the paper's choice) or at zero (no information about it). The walker stands still for
# STANDSTILL_S seconds first (default 1 s, the paper's alignment, §3.1). Then the paper's
# Figs. 4-5: the z-bias time to converge at rest for each rate and scheme. Prints the figures.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
# Where cargo put the build (CARGO_TARGET_DIR, if set, else ./target).
bin=${CARGO_TARGET_DIR:-target}/release/pednav
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
# The simulator's site (Nottingham), so gravity and Earth rate agree.
site=(--latitude-deg 52.94 --height-m 50)
standstill=${STANDSTILL_S:-1}
field() { python3 -c "import json,sys; d=json.load(open('$1')); print($2)"; }

echo "standstill before the walk: $standstill s"
printf '%-5s %-30s %9s %9s %10s %12s\n' seed case rpe_m rpe_% z_bias z_true
for seed in 1 2 3; do
  for scheme in 2 0; do
    "$bin" simulate --out "$dir/s$scheme" --rounds 10 --scheme "$scheme" --rate-deg-s 6 \
      --seed "$seed" --gyro-bias-deg-s 0.1,-0.12,0.15 --standstill-s "$standstill" >/dev/null
  done
  z_true=$(field "$dir/s2/meta.json" "d['gyro_bias_deg_s'][2]")
  "$bin" process "$dir/s2/imu.csv" "${site[@]}" --json >"$dir/r.json"
  printf '%-5s %-30s %9.3f %9.3f %10.4f %12.4f\n' "$seed" "scheme 2, 6 °/s (auto)" \
    "$(field "$dir/r.json" "d['rpe_m']")" "$(field "$dir/r.json" "d['rpe_percent']")" \
    "$(field "$dir/r.json" "d['gyro_bias_deg_s'][2]")" "$z_true"
  rot=$(field "$dir/r.json" "d['rpe_percent']")
  for start in standstill zero; do
    "$bin" process "$dir/s0/imu.csv" "${site[@]}" --gyro-bias-start "$start" --json >"$dir/f.json"
    fixed=$(field "$dir/f.json" "d['rpe_percent']")
    printf '%-5s %-30s %9.3f %9.3f %10.4f %12.4f   ratio %.1f\n' "$seed" "fixed, bias start $start" \
      "$(field "$dir/f.json" "d['rpe_m']")" "$fixed" \
      "$(field "$dir/f.json" "d['gyro_bias_deg_s'][2]")" "$z_true" \
      "$(python3 -c "print($fixed / $rot)")"
  done
done
echo "z_true is the turn-on bias; the simulator's bias random walk moves it by ~0.002 °/s over the walk."

# Figs. 4 and 5: standing still with the platform turning, the z-bias estimate started at zero
# (with the GX3-25's ±0.2 °/s as its spread): seconds until it stays within 0.1 and 0.01 °/s
# of the true 0.15 °/s.
echo
echo "time to converge at rest, z bias 0.15 °/s started at zero (paper Figs. 4-5):"
printf '%-24s %12s %12s %14s\n' case "TTC 0.1 °/s" "TTC 0.01 °/s" "final z bias"
for case in "1 0.6" "1 1" "1 6" "2 6" "3 6" "4 6" "5 6" "0 6"; do
  set -- $case
  "$bin" simulate --out "$dir/ttc" --rounds 0 --standstill-s 1500 --scheme "$1" --rate-deg-s "$2" \
    --seed 1 --gyro-bias-deg-s 0.1,-0.1,0.15 >/dev/null
  "$bin" process "$dir/ttc/imu.csv" "${site[@]}" --gyro-bias-start zero --gyro-bias-sigma-deg-s 0.2 \
    --no-smoothing --out "$dir/ttc/out" --json >"$dir/ttc.json"
  python3 - "$dir/ttc/out/biases.csv" "$1" "$2" <<'PY'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
t = [float(r["t"]) for r in rows]
z = [float(r["bg_z_deg_s"]) for r in rows]
def ttc(tol):
    # the last time the estimate was farther than tol from the truth
    last = None
    for ti, zi in zip(t, z):
        if abs(zi - 0.15) > tol:
            last = ti
    return "never" if last is not None and last >= t[-1] - 1 else f"{(last or t[0]) - t[0]:.0f} s"
name = "fixed" if sys.argv[2] == "0" else f"scheme {sys.argv[2]}, {sys.argv[3]} °/s"
print(f"{name:<24} {ttc(0.1):>12} {ttc(0.01):>12} {z[-1]:>14.4f}")
PY
done
