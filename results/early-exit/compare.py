"""Compare the classes of two summary.csv files of the same plan (early exit on vs off).

Usage: python3 compare.py OFF/summary.csv ON/summary.csv LABEL
Prints one Markdown table row (study/engine, points, same class, agreement) and then every
point whose class changed, with its parameters and both classes.
"""
import csv
import sys

PARAMS = ["u", "zeta_r", "r", "gamma", "w", "c_mag", "p", "d", "delta", "mu", "k", "omega"]


def cls(row):
    return row["status"] + ("" if row["status"] != "periodic" else " P" + row["period"])


def main():
    off = list(csv.DictReader(open(sys.argv[1])))
    on = list(csv.DictReader(open(sys.argv[2])))
    label = sys.argv[3]
    assert len(off) == len(on), "different point counts"
    axes = [c for c in off[0] if c in PARAMS]
    changed = []
    for a, b in zip(off, on):
        assert a["point"] == b["point"]
        if cls(a) != cls(b):
            where = ", ".join(f"{c}={a[c]}" for c in axes)
            changed.append(f"  - point {a['point']} ({where}): off {cls(a)}, on {cls(b)}")
    n = len(off)
    same = n - len(changed)
    print(f"| {label} | {n} | {same} | {100.0 * same / n:.3f} % |")
    for line in changed:
        print(line)


main()
