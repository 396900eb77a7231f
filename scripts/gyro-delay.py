#!/usr/bin/env python3
"""Copy the development set with every gyro sample re-read DELAY_MS later than its time stamp.

    scripts/gyro-delay.py DELAY_MS OUT [DATA]      (DATA defaults to ../shared/data)

Each walk's gyro columns are replaced by the gyro linearly interpolated at t + DELAY_MS (the
accelerometer and every other column are left as they were; a positive delay reads the gyro
ahead, undoing a gyro that lags the accelerometer; a negative one delays it). Control points
are copied. `pednav evaluate OUT` then scores the walks as if the sensor's gyro and
accelerometer had been that far apart. A delay that is not a whole number of samples also
low-passes the gyro (linear interpolation averages neighbours): compare whole samples
(4 ms at OpenShoe's 250 Hz, 5 ms at 200 Hz) for the cleanest reading. Standard library only.
"""

import bisect
import os
import shutil
import sys

# Gyro column names of the layouts in ../shared/data (SensorConnect's carry a node prefix).
GYRO_SUFFIXES = (
    "scaledGyroX", "scaledGyroY", "scaledGyroZ",
    "estAngularRateX", "estAngularRateY", "estAngularRateZ",
)


def layout(source, header):
    """(time column, gyro columns) of a comma-separated walk."""
    if source == "xio":
        return 0, [1, 2, 3]
    if source == "pyshoe-vicon":
        return 0, [4, 5, 6]
    cols = [i for i, h in enumerate(header) if h.endswith(GYRO_SUFFIXES)]
    if len(cols) != 3:
        sys.exit(f"{source}: no three gyro columns in the header")
    return 0, cols


def shifted(times, gyro, delay):
    """The gyro at each time + delay, linear between samples (repeated times read once)."""
    tu, gu = [], []
    for t, g in zip(times, gyro):
        if not tu or t > tu[-1]:
            tu.append(t)
            gu.append(g)
    out = []
    for t in times:
        x = t + delay
        j = bisect.bisect_right(tu, x)
        if j <= 0:
            out.append(gu[0])
        elif j >= len(tu):
            out.append(gu[-1])
        else:
            w = (x - tu[j - 1]) / (tu[j] - tu[j - 1])
            out.append([gu[j - 1][k] * (1 - w) + gu[j][k] * w for k in range(3)])
    return out


def main():
    if len(sys.argv) not in (3, 4):
        sys.exit(__doc__)
    delay = float(sys.argv[1]) / 1000.0
    out = sys.argv[2]
    data = sys.argv[3] if len(sys.argv) == 4 else "../shared/data"
    for source in sorted(os.listdir(data)):
        src = os.path.join(data, source)
        if not os.path.isdir(src):
            continue
        os.makedirs(os.path.join(out, source), exist_ok=True)
        for name in sorted(os.listdir(src)):
            p, q = os.path.join(src, name), os.path.join(out, source, name)
            if name.endswith(".gcp.csv") or name.endswith("_vicon.csv"):
                shutil.copy(p, q)
                continue
            with open(p, newline="") as f:
                lines = f.read().split("\n")
            if source == "openshoe":
                # Whitespace fields of MicroStrain's 0xCB record: gyro 4..6, filtered time 10.
                rows = [(i, l.split()) for i, l in enumerate(lines) if l.strip().startswith("0xcb")]
                ti, gi = 10, [4, 5, 6]
            else:
                header = lines[0].rstrip("\r").split(",")
                ti, gi = layout(source, header)
                rows = [(i, l.rstrip("\r").split(",")) for i, l in enumerate(lines[1:], 1) if l.strip()]
            times = [float(r[ti]) for _, r in rows]
            gyro = [[float(r[k]) for k in gi] for _, r in rows]
            for (i, r), g in zip(rows, shifted(times, gyro, delay)):
                for k, v in zip(gi, g):
                    r[k] = f"{v:+.10f}" if source == "openshoe" else repr(v)
                cr = "\r" if lines[i].endswith("\r") else ""
                lines[i] = ("   " + "   ".join(r) + " " if source == "openshoe" else ",".join(r)) + cr
            with open(q, "w", newline="") as f:
                f.write("\n".join(lines))


if __name__ == "__main__":
    main()
