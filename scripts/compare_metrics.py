"""Compares two `lbic reproduce` metrics.json files key by key (e.g. the same seed before
and after a change).

Every leaf of the two JSON trees is paired by its path (`policy/candidates/2/train_time_s`);
a leaf present in one file only is listed as missing in the other. Differences are split
into two groups:
- timings (a key ending in `wall_s`, `_time_s` of a training, `_ms_mean`, the stage wall
  times, or the real-time runner's jitter and rate figures): they move between runs of
  the same code on a loaded machine;
- results: everything else. Folder names are compared after replacing each file's own
  folder (the one holding that metrics.json) by `DIR`.
Exit status 0 when no result differs, 1 otherwise. Only the standard library.

    python3 scripts/compare_metrics.py BEFORE/metrics.json AFTER/metrics.json
"""

import json
import math
import os
import re
import sys

# A key (last path element) or a path part that marks a timing figure.
TIMING_KEY = re.compile(
    r"(wall_s|train_time_s|_ms_mean|_ms|jitter.*|rate_hz|achieved_hz|deadline_misses|misses|ticks|overruns.*)$"
)
TIMING_PATH = re.compile(r"(^|/)(stage_wall_s|per_component)(/|$)")


def leaves(v, path=""):
    if isinstance(v, dict):
        for k in sorted(v):
            yield from leaves(v[k], f"{path}/{k}" if path else k)
    elif isinstance(v, list):
        for i, x in enumerate(v):
            yield from leaves(x, f"{path}/{i}")
    else:
        yield path, v


def same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return a == b


def main() -> int:
    if len(sys.argv) != 3:
        print(__doc__)
        return 2
    trees = [json.load(open(p)) for p in sys.argv[1:3]]
    flat = []
    for p, t in zip(sys.argv[1:3], trees):
        out = os.path.dirname(os.path.abspath(p))
        d = {}
        for k, v in leaves(t):
            if isinstance(v, str) and out:
                v = v.replace(out, "DIR")
            d[k] = v
        flat.append(d)
    a, b = flat
    timing, result = [], []
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k, "<missing>"), b.get(k, "<missing>")
        if same(va, vb):
            continue
        last = k.rsplit("/", 1)[-1]
        is_timing = TIMING_KEY.search(last) or TIMING_PATH.search(k)
        (timing if is_timing else result).append((k, va, vb))
    print(f"{len(set(a) | set(b))} keys; {len(result)} results differ, {len(timing)} timings differ")
    for name, rows in (("results", result), ("timings", timing)):
        if rows:
            print(f"\n{name}:")
            for k, va, vb in rows:
                print(f"  {k}: {va} -> {vb}")
    return 1 if result else 0


if __name__ == "__main__":
    sys.exit(main())
