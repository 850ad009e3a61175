#!/usr/bin/python3
"""Per level of one or two .svo files of the same mesh and grid: how many parent normals point
sideways (more than --sideways degrees from every real child's normal: a normal no child has),
and, given two files, how many nodes' normals differ by more than --changed degrees.

Reads the levels through `svo-inspect FILE --level L --dump` (CSV). Used for the figures of
docs/BAKE.md, "Levels" (the parent-normal rule): bake the same mesh with two builds, then

    scripts/normal-compare.py --inspect build/cli/svo-inspect OLD.svo NEW.svo

Prints a Markdown table. Exit 0, or 1 with a message when a file cannot be read or the two
files differ in structure (another mesh or grid).
"""
import argparse
import csv
import io
import math
import subprocess
import sys


def levels(inspect, path):
    """[(coords, normals)] per level, root first: coords (x, y, z) tuples, normals unit 3-tuples."""
    out = []
    level = 0
    while True:
        r = subprocess.run([inspect, path, "--level", str(level), "--dump"], capture_output=True, text=True)
        if r.returncode != 0:
            if level == 0:
                raise RuntimeError(f"{path}: svo-inspect failed: {r.stderr.strip()}")
            return out
        rows = list(csv.DictReader(io.StringIO(r.stdout)))
        out.append(([(int(w["x"]), int(w["y"]), int(w["z"])) for w in rows],
                    [(float(w["nx"]), float(w["ny"]), float(w["nz"])) for w in rows]))
        level += 1


def angle(a, b):
    d = sum(x * y for x, y in zip(a, b))
    la = math.sqrt(sum(x * x for x in a)) or 1.0
    lb = math.sqrt(sum(x * x for x in b)) or 1.0
    return math.degrees(math.acos(max(-1.0, min(1.0, d / (la * lb)))))


def sideways(lv, limit):
    """Per non-leaf level: parents whose normal is more than `limit` degrees from every child's."""
    counts = []
    for l in range(len(lv) - 1):
        coords, normals = lv[l]
        index = {c: i for i, c in enumerate(coords)}
        best = [180.0] * len(coords)
        for c, n in zip(*lv[l + 1]):
            p = index[(c[0] >> 1, c[1] >> 1, c[2] >> 1)]
            best[p] = min(best[p], angle(normals[p], n))
        counts.append(sum(1 for b in best if b > limit))
    return counts


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("files", nargs="+", help="one or two .svo files (OLD NEW)")
    ap.add_argument("--inspect", default="build/cli/svo-inspect", help="svo-inspect binary")
    ap.add_argument("--sideways", type=float, default=60.0, help="degrees (default 60)")
    ap.add_argument("--changed", type=float, default=1.0, help="degrees (default 1)")
    a = ap.parse_args()
    if len(a.files) > 2:
        ap.error("at most two files")
    try:
        lvs = [levels(a.inspect, f) for f in a.files]
    except (RuntimeError, OSError) as e:
        print(f"normal-compare: {e}", file=sys.stderr)
        return 1
    if len(lvs) == 2 and [c for c, _ in lvs[0]] != [c for c, _ in lvs[1]]:
        print("normal-compare: the two files have different nodes (another mesh or grid)", file=sys.stderr)
        return 1
    side = [sideways(lv, a.sideways) for lv in lvs]
    head = "| level | nodes | " + " | ".join(f"sideways ({f.split('/')[-1]})" for f in a.files)
    head += " | changed |" if len(lvs) == 2 else " |"
    print(head)
    print("|" + "---:|" * (head.count("|") - 1))
    for l in range(len(lvs[0]) - 1):
        row = [str(l), str(len(lvs[0][l][0]))] + [str(s[l]) for s in side]
        if len(lvs) == 2:
            row.append(str(sum(1 for x, y in zip(lvs[0][l][1], lvs[1][l][1]) if angle(x, y) > a.changed)))
        print("| " + " | ".join(row) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
