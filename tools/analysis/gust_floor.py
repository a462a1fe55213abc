#!/usr/bin/env python3
"""What 8 m/s of wind with 1 m/s RMS gusts forces on the vehicle, whatever the controller does.

The ranges grid (sitl/grids/ranges.toml) limits the residual swing (3 deg) and the attitude
peak to peak (2 deg) over the last 2 s of every run, gusts included. Both have a floor set by the
gusts alone, computed here quasi-statically from the same gust model as the simulator
(sitl/src/wind.rs: a first-order Gauss-Markov process per axis, tau 2 s, vertical RMS half the
horizontal) and the same drag figures (c_DQ 0.2 on the vehicle, c_DL 0.05 on the payload,
quadratic in the air speed):

* swing floor: a payload that follows the gusts' drag equilibrium exactly (no swing at all)
  still moves by the equilibrium's own variation; the largest angle between the instantaneous
  equilibrium direction and its mean over a 2 s window is the smallest residual swing any
  controller can show while the vehicle holds its position;
* attitude floor: a vehicle that holds its position exactly must tilt against the total drag;
  the peak to peak over 2 s of that tilt (roll or pitch, whichever is larger).

Random windows of the stationary process, 400 per mass. Run: python3 tools/analysis/gust_floor.py

With a sweep's runs.csv (`python3 tools/analysis/gust_floor.py target/sweep-ranges/runs.csv`) it
also prints, per payload, the share of that sweep's windy and gusty payload-step runs over each
limit beside the floor's share (spraying is left out: its tank ends at the 1 kg residual; the
attitude floor is computed with the wind from 45 deg, the ranges also fly it from 250 deg).
"""
import csv
import math
import random
import sys

G = 9.80665
TAU_S, DT_S, WINDOW_S = 2.0, 0.01, 2.0
C_VEHICLE, C_PAYLOAD, VEHICLE_KG = 0.2, 0.05, 17.0


def gusts(rng, sigma):
    a = math.exp(-DT_S / TAU_S)
    b = math.sqrt(1 - a * a)
    g = [sigma * rng.gauss(0, 1), sigma * rng.gauss(0, 1), 0.5 * sigma * rng.gauss(0, 1)]
    for _ in range(int(WINDOW_S / DT_S)):
        g = [a * g[0] + sigma * b * rng.gauss(0, 1), a * g[1] + sigma * b * rng.gauss(0, 1),
             a * g[2] + 0.5 * sigma * b * rng.gauss(0, 1)]
        yield g


def quantiles(xs):
    xs = sorted(xs)
    return [xs[int(p * len(xs))] for p in (0.1, 0.5, 0.9)]


def swing_floor(payload_kg, wind=(8.0, 0.0), sigma=1.0, windows=400):
    out = []
    for s in range(windows):
        dirs = []
        for g in gusts(random.Random(s), sigma):
            v = (wind[0] + g[0], wind[1] + g[1], g[2])
            speed = math.sqrt(sum(x * x for x in v))
            d = (C_PAYLOAD * speed * v[0], C_PAYLOAD * speed * v[1], payload_kg * G + C_PAYLOAD * speed * v[2])
            n = math.sqrt(sum(x * x for x in d))
            dirs.append([x / n for x in d])
        mean = [sum(d[i] for d in dirs) for i in range(3)]
        n = math.sqrt(sum(x * x for x in mean))
        mean = [x / n for x in mean]
        out.append(max(math.degrees(math.acos(min(1.0, sum(p * q for p, q in zip(d, mean))))) for d in dirs))
    return out


def attitude_floor(payload_kg, wind=(5.657, 5.657), sigma=1.0, windows=400):
    out = []
    for s in range(windows):
        pitch, roll = [], []
        for g in gusts(random.Random(1000 + s), sigma):
            v = (wind[0] + g[0], wind[1] + g[1])
            speed = math.hypot(*v)
            c = C_VEHICLE + (C_PAYLOAD if payload_kg > 0 else 0.0)
            weight = (VEHICLE_KG + payload_kg) * G
            pitch.append(math.degrees(math.atan2(c * speed * v[0], weight)))
            roll.append(math.degrees(math.atan2(c * speed * v[1], weight)))
        out.append(max(max(pitch) - min(pitch), max(roll) - min(roll)))
    return out


def sweep_shares(path):
    """Per payload: (runs, share over the attitude limit, share over the swing limit) of the
    payload-step runs with 8 m/s of wind and 1 m/s RMS gusts in a sweep's runs.csv."""
    rows = [r for r in csv.DictReader(open(path))
            if r["scenario"].startswith("payload-step") and float(r["wind_m_s"]) == 8.0
            and float(r["gust_m_s"]) == 1.0]
    out = {}
    for kg in sorted({float(r["payload_kg"] or 0) for r in rows}):
        rs = [r for r in rows if float(r["payload_kg"] or 0) == kg]
        over = lambda name: sum(name in r["failures"] for r in rs) / len(rs)
        out[kg] = (len(rs), over("attitude_pp_deg_max"), over("residual_swing_deg_max"))
    return out


if __name__ == "__main__":
    if len(sys.argv) > 1:
        print(f"{sys.argv[1]}: payload steps in 8 m/s with 1 m/s RMS gusts, share over the limit")
        print("  payload   runs   attitude > 2 deg (floor)   swing > 3 deg (floor)")
        for kg, (n, att, sw) in sweep_shares(sys.argv[1]).items():
            share = lambda xs, limit: sum(x > limit for x in xs) / len(xs)
            fa = share(attitude_floor(kg), 2)
            # No payload, no swing: the floor is zero.
            fs = share(swing_floor(kg), 3) if kg > 0 else 0.0
            print(f"  {kg:5.1f} kg {n:6d}   {100 * att:5.0f} %  ({100 * fa:3.0f} %)"
                  f"            {100 * sw:5.0f} %  ({100 * fs:3.0f} %)")
        sys.exit(0)
    print("8 m/s wind, 1 m/s RMS gusts, 2 s windows (p10 / median / p90)")
    # 1 kg: where `spraying` ends with the 2 and 5 kg levels (the tank empties to its 1 kg residual).
    for kg in (1.0, 2.0, 5.0, 10.0, 15.0):
        xs = swing_floor(kg)
        q = quantiles(xs)
        print(f"  swing floor, {kg:4.1f} kg payload: {q[0]:.2f} / {q[1]:.2f} / {q[2]:.2f} deg; "
              f"over 3 deg in {100 * sum(x > 3 for x in xs) / len(xs):.0f} % of windows")
    for kg in (0.0, 1.0, 2.0, 5.0, 10.0, 15.0):
        xs = attitude_floor(kg)
        q = quantiles(xs)
        print(f"  attitude floor, {kg:4.1f} kg payload: {q[0]:.2f} / {q[1]:.2f} / {q[2]:.2f} deg p-p; "
              f"over 2 deg in {100 * sum(x > 2 for x in xs) / len(xs):.0f} % of windows")
