"""Compares two `lbic sysid` output folders (e.g. on the robot and in process).

For each DoF, over 0.2-4 Hz: the largest gain (dB) and phase (deg) difference between
the two fitted models (DIR/model.json, evaluated on a 0.1 Hz grid with the FACTS
convention G = z^-(1+delay) B(z^-1) / A(z^-1), 100 Hz) and between the two measured FRFs
(DIR/frf.csv, the best linear approximation at each excited line); and each model's
structure. The DoFs are those of DIR/config.json's `sysid.dofs` (a run on a subset of the
DoFs lists only those in model.json). Only the standard library.

    python3 scripts/compare_sysid.py ROBOT_DIR INPROC_DIR
"""

import cmath
import csv
import json
import math
import sys

TS = 0.01


def response(m: dict, f: float) -> complex:
    z = cmath.exp(1j * 2 * math.pi * f * TS)
    num = sum(c * z ** (-(1 + m["delay"] + i)) for i, c in enumerate(m["num"]))
    den = sum(c * z ** (-i) for i, c in enumerate(m["den"]))
    return num / den


def worst(pairs: list[tuple[complex, complex]]) -> tuple[float, float]:
    dg = max(abs(20 * math.log10(abs(a) / abs(b))) for a, b in pairs)
    dp = max(abs(math.degrees(cmath.phase(a / b))) for a, b in pairs)
    return dg, dp


def main() -> None:
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    a, b = sys.argv[1], sys.argv[2]
    ma = json.load(open(f"{a}/model.json"))["dofs"]
    mb = json.load(open(f"{b}/model.json"))["dofs"]
    dofs = json.load(open(f"{a}/config.json")).get("sysid", {}).get("dofs", list(range(len(ma))))
    fs = [0.2 + 0.1 * i for i in range(39)]
    print("fitted models, 0.2-4 Hz: max gain / phase difference; structures (delay, orders nb/na)")
    for k, x, y in zip(dofs, ma, mb):
        dg, dp = worst([(response(x, f), response(y, f)) for f in fs])
        sx = f"{x['delay']}, {len(x['num']) - 1}/{len(x['den']) - 1}"
        sy = f"{y['delay']}, {len(y['num']) - 1}/{len(y['den']) - 1}"
        print(f"  DoF{k}: {dg:.2f} dB, {dp:.1f} deg   first ({sx}), second ({sy})")

    def frf(d: str) -> dict:
        out: dict = {}
        for r in csv.DictReader(open(f"{d}/frf.csv")):
            out[(int(r["dof"]), round(float(r["f_hz"]), 3))] = complex(
                float(r["bla_re"]), float(r["bla_im"]))
        return out

    fa, fb = frf(a), frf(b)
    print("measured FRFs, 0.2-4 Hz: max gain / phase difference")
    for k in dofs:
        keys = [key for key in fa if key[0] == k and 0.199 <= key[1] <= 4.001 and key in fb]
        dg, dp = worst([(fa[key], fb[key]) for key in keys])
        print(f"  DoF{k}: {dg:.2f} dB, {dp:.1f} deg over {len(keys)} lines")


if __name__ == "__main__":
    main()
