"""Load a rotorsweep scan's hits.mcap into numpy.

    pip install mcap mcap-ros2-support numpy

    from load_hits import load_hits
    point, period, state = load_hits("out/scan/hits.mcap")
    # one row per section hit: point index, forcing period, 8 state numbers
    # (xd, yd, xj, yj, vxd, vyd, vxj, vyj); the plan (parameters of each point) is in the
    # file's "rotorsweep.plan" metadata record and in scan.json.

Run as a script, `python3 load_hits.py DIR` loads DIR/hits.mcap and checks it against
DIR/summary.csv (hit counts, and each point's last hit against the summary's xd, yd, xj, yj);
the test suite does this on a file it writes.
"""

import csv
import json
import sys

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def load_hits(path):
    """Return (point, period, state) arrays with one row per recorded section hit."""
    points, periods, states = [], [], []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, _channel, _message, msg in reader.iter_decoded_messages(topics=["/hits"]):
            idx = np.setdiff1d(np.arange(msg.count), np.asarray(msg.missing, dtype=np.int64))
            points.append(idx + msg.first_point)
            periods.append(np.full(len(idx), msg.period))
            states.append(np.asarray(msg.states, dtype=np.float64).reshape(-1, 8))
    return np.concatenate(points), np.concatenate(periods), np.concatenate(states)


def load_plan(path):
    """The resolved plan stored in the file (same content as scan.json's "plan")."""
    with open(path, "rb") as f:
        for record in make_reader(f).iter_metadata():
            if record.name == "rotorsweep.plan":
                return json.loads(record.metadata["plan"])
    raise ValueError(f"{path}: no rotorsweep.plan metadata")


def check(directory):
    point, period, state = load_hits(f"{directory}/hits.mcap")
    plan = load_plan(f"{directory}/hits.mcap")
    record, transient = plan["numerics"]["record"], plan["numerics"]["transient"]
    rows = list(csv.DictReader(open(f"{directory}/summary.csv")))
    assert len(rows) > 0
    order = np.lexsort((period, point))
    point, period, state = point[order], period[order], state[order]
    expected = 0
    for row in rows:
        i = int(row["point"])
        sel = point == i
        n = int(sel.sum())
        if row["status"] == "diverged":
            assert n < record, (i, n)
            continue
        assert n == record, (i, n, record)
        assert period[sel][0] == transient and period[sel][-1] == transient + record - 1
        last = state[sel][-1][:4]
        want = np.array([float(row[c]) for c in ("xd", "yd", "xj", "yj")])
        assert np.array_equal(last, want), (i, last, want)
        expected += n
    print(f"ok: {len(point)} hits of {len(rows)} points; last hits equal summary.csv")


if __name__ == "__main__":
    check(sys.argv[1])
