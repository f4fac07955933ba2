"""Load a rotorsweep scan's hits.mcap into numpy.

    pip install mcap mcap-ros2-support numpy

    from load_hits import load_hits
    point, period, state = load_hits("out/scan/hits.mcap")
    # one row per section hit: point index, forcing period, 8 state numbers
    # (xd, yd, xj, yj, vxd, vyd, vxj, vyj); the plan (parameters of each point) is in the
    # file's "rotorsweep.plan" metadata record and in scan.json.

Run as a script, `python3 load_hits.py DIR` loads DIR/hits.mcap and checks it against
DIR/summary.csv (hit counts, and each point's last hit against the summary's xd, yd, xj, yj)
and against the generic ROS 2 decoder; the test suite does this on a file it writes.
`python3 load_hits.py --time FILE` only times the fast loader.
"""

import csv
import json
import struct
import sys
import time

import numpy as np
from mcap.reader import make_reader


def load_hits(path):
    """Return (point, period, state) arrays with one row per recorded section hit.

    Reads each /hits message's CDR bytes straight into numpy (`numpy.frombuffer`), without
    one Python object per number: about 8M hits in a few seconds (see README, "Python").
    """
    points, periods, states = [], [], []
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, _channel, message in reader.iter_messages(topics=["/hits"]):
            point, period, state = _hit_batch(message.data, schema.name.endswith("64"))
            points.append(point)
            periods.append(period)
            states.append(state)
    return np.concatenate(points), np.concatenate(periods), np.concatenate(states)


def _hit_batch(data, f64):
    """Decode one HitBatch32/64 message (CDR, little endian, the schema in the file)."""
    # 4 bytes of encapsulation header; CDR aligns each field to its size from after it.
    first_point, count, period, _tile, n_missing = struct.unpack_from("<QIIII", data, 4)
    at = 4 + 24
    missing = np.frombuffer(data, dtype="<u4", count=n_missing, offset=at)
    at += 4 * n_missing
    (n_states,) = struct.unpack_from("<I", data, at)
    at += 4
    if f64 and (at - 4) % 8:
        at += 8 - (at - 4) % 8
    state = np.frombuffer(data, dtype="<f8" if f64 else "<f4", count=n_states, offset=at)
    idx = np.delete(np.arange(count, dtype=np.int64), missing.astype(np.int64))
    return idx + first_point, np.full(len(idx), period, dtype=np.uint32), state.reshape(-1, 8).astype(np.float64)


def load_hits_decoded(path):
    """The same arrays through the generic ROS 2 decoder (one Python object per message
    field): slower, kept as the cross-check of `load_hits`."""
    from mcap_ros2.decoder import DecoderFactory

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
    t0 = time.perf_counter()
    point, period, state = load_hits(f"{directory}/hits.mcap")
    seconds = time.perf_counter() - t0
    # The fast path equals the generic decoder's, number for number.
    t1 = time.perf_counter()
    ref = load_hits_decoded(f"{directory}/hits.mcap")
    assert all(np.array_equal(a, b) for a, b in zip((point, period, state), ref))
    decoded = time.perf_counter() - t1
    t2 = time.perf_counter()
    plan = load_plan(f"{directory}/hits.mcap")
    record, transient = plan["numerics"]["record"], plan["numerics"]["transient"]
    rows = list(csv.DictReader(open(f"{directory}/summary.csv")))
    assert len(rows) > 0
    # Sorted by point then period, each point's hits are one slice: linear in the hits.
    order = np.lexsort((period, point))
    point, period, state = point[order], period[order], state[order]
    ids = np.array([int(row["point"]) for row in rows])
    los, his = np.searchsorted(point, ids, "left"), np.searchsorted(point, ids, "right")
    for row, lo, hi in zip(rows, los, his):
        i, n = int(row["point"]), int(hi - lo)
        if row["status"] == "diverged":
            assert n < record, (i, n)
            continue
        assert n == record, (i, n, record)
        assert period[lo] == transient and period[hi - 1] == transient + record - 1
        last = state[hi - 1][:4]
        want = np.array([float(row[c]) for c in ("xd", "yd", "xj", "yj")])
        assert np.array_equal(last, want), (i, last, want)
    assert his.max(initial=0) <= len(point)
    checked = time.perf_counter() - t2
    print(
        f"ok: {len(point)} hits of {len(rows)} points loaded in {seconds:.2f} s; last hits "
        f"equal summary.csv (checked in {checked:.2f} s; the generic decoder's cross-check "
        f"{decoded:.2f} s)"
    )


if __name__ == "__main__":
    if sys.argv[1] == "--time":
        t0 = time.perf_counter()
        p, _, _ = load_hits(sys.argv[2])
        print(f"{len(p)} hits into numpy in {time.perf_counter() - t0:.2f} s")
    else:
        check(sys.argv[1])
