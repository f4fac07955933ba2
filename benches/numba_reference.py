"""The speed reference of issue 14: the rotor (shared/MODEL.md, the same right-hand side as
src/model.rs, signs included) integrated by a plain f64 RK4 in numba, @njit(parallel=True)
over the points, fresh starts from xJ = 0.01, N = ceil(T / max_step) steps per forcing period,
then classified like src/classify.rs. What a competent Python user would write.

    pip install numba numpy
    python3 benches/numba_reference.py k-sweep      # the seed's fresh K sweep, 501 points
    python3 benches/numba_reference.py map48        # 48 x 48 Omega x K map, default transient

Prints one JSON line: plan, points, wall seconds (after a compile run), lane-steps/s and the
period code of every point (p, 0 non-synchronous, -1 diverged), which results/bench/run.sh
compares with rotorsweep's summary.csv of the same plan.
"""

import json
import math
import sys
import time

import numpy as np
from numba import njit, prange

SEED = dict(omega=0.75, mu=0.2, k=2.5, u=0.05, w=0.0, gamma=0.2, alpha=0.24, zeta=0.001,
            freq_ratio=1.5, p=1.1, d=0.03, clearance=0.5)


@njit(inline="always")
def magnet_pair(c_mag, p, d, x, v):
    ctrl = p * x + d * v
    qp = (1.0 - ctrl) / (1.0 - x)
    qm = (1.0 + ctrl) / (1.0 + x)
    return c_mag * qp * qp, c_mag * qm * qm


@njit(inline="always")
def rhs(cf, cph, sph, s, out):
    two_zeta_r, r2, r2_over_gamma, r2_w, u_omega2, c_mag, p, d, alpha, k, mu_k, clr = cf
    xd, yd, xj, yj, vxd, vyd, vxj, vyj = s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7]
    fxp, fxm = magnet_pair(c_mag, p, d, xj, vxj)
    fyp, fym = magnet_pair(c_mag, p, d, yj, vyj)
    fx = fxp - fxm + alpha * xj * (fyp + fym)
    fy = fyp - fym + alpha * yj * (fxp + fxm)
    rho = math.sqrt(xj * xj + yj * yj)
    fax = 0.0
    fay = 0.0
    if rho > clr:
        pen = rho - clr
        cpsi = xj / rho
        spsi = yj / rho
        fax = -k * pen * cpsi + mu_k * pen * spsi
        fay = -k * pen * spsi - mu_k * pen * cpsi
    dx = xd - xj
    dy = yd - yj
    out[0] = vxd
    out[1] = vyd
    out[2] = vxj
    out[3] = vyj
    out[4] = -two_zeta_r * vxd - r2 * dx + u_omega2 * cph
    out[5] = -two_zeta_r * vyd - r2 * dy - r2_w + u_omega2 * sph
    out[6] = fx + fax + r2_over_gamma * dx
    out[7] = fy + fay + r2_over_gamma * dy - r2_w


@njit
def run_point(cf, omega, n, transient, record, hits):
    s = np.zeros(8)
    s[2] = 0.01
    k1 = np.empty(8)
    k2 = np.empty(8)
    k3 = np.empty(8)
    k4 = np.empty(8)
    t = np.empty(8)
    period = 2.0 * math.pi / omega
    h = period / n
    for per in range(transient + record):
        for j in range(n):
            ph0 = omega * h * j
            c0, s0 = math.cos(ph0), math.sin(ph0)
            cm, sm = math.cos(ph0 + omega * h / 2), math.sin(ph0 + omega * h / 2)
            c1, s1 = math.cos(ph0 + omega * h), math.sin(ph0 + omega * h)
            rhs(cf, c0, s0, s, k1)
            for i in range(8):
                t[i] = s[i] + h / 2 * k1[i]
            rhs(cf, cm, sm, t, k2)
            for i in range(8):
                t[i] = s[i] + h / 2 * k2[i]
            rhs(cf, cm, sm, t, k3)
            for i in range(8):
                t[i] = s[i] + h * k3[i]
            rhs(cf, c1, s1, t, k4)
            for i in range(8):
                s[i] += h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i])
            if not (abs(s[2]) < 1.0 and abs(s[3]) < 1.0):
                return -1
        if per >= transient:
            for i in range(4):
                hits[per - transient, i] = s[i]
    return 0


@njit
def classify(hits, tol, max_period):
    n = hits.shape[0]
    for p in range(1, min(max_period, n - 1) + 1):
        ok = True
        for i in range(n - p):
            for c in range(4):
                if abs(hits[i + p, c] - hits[i, c]) > tol:
                    ok = False
                    break
            if not ok:
                break
        if ok:
            return p
    return 0


@njit(parallel=True)
def run_all(coeffs, omegas, ns, transient, record, tol, max_period):
    m = omegas.shape[0]
    codes = np.zeros(m, dtype=np.int64)
    for i in prange(m):
        hits = np.zeros((record, 4))
        r = run_point(coeffs[i], omegas[i], ns[i], transient, record, hits)
        codes[i] = -1 if r < 0 else classify(hits, tol, max_period)
    return codes


def coeffs(p):
    r = 1.0 / p["freq_ratio"]
    r2 = r * r
    return (2 * p["zeta"] * r, r2, r2 / p["gamma"], r2 * p["w"], p["u"] * p["omega"] ** 2,
            1.0 / (4 * (p["p"] - 1)), p["p"], p["d"], p["alpha"], p["k"], p["mu"] * p["k"],
            p["clearance"])


def linspace(a, b, n):
    return [a if n == 1 else (b if i == n - 1 else (a * (n - 1 - i) + b * i) / (n - 1))
            for i in range(n)]


PLANS = {
    "k-sweep": (dict(k=linspace(0, 5, 501)), dict(omega=0.75, mu=0.2), 300),
    "map48": (dict(omega=linspace(0.05, 5, 48), k=linspace(0, 5, 48)), dict(mu=0.2), 1000),
}


def main(name):
    axes, fixed, transient = PLANS[name]
    record, max_step, tol, max_period = 128, 0.02, 1e-4, 32
    order = list(axes)
    pts = []
    total = 1
    for a in order:
        total *= len(axes[a])
    for flat in range(total):
        rest, p = flat, dict(SEED, **fixed)
        for a in order:
            p[a] = axes[a][rest % len(axes[a])]
            rest //= len(axes[a])
        pts.append(p)
    cf = np.array([coeffs(p) for p in pts])
    om = np.array([p["omega"] for p in pts])
    ns = np.array([max(1, math.ceil(2 * math.pi / w / max_step * (1 - 1e-12))) for w in om])
    run_all(cf[:2], om[:2], ns[:2], 1, 2, tol, 1)  # compile
    t0 = time.perf_counter()
    codes = run_all(cf, om, ns, transient, record, tol, max_period)
    wall = time.perf_counter() - t0
    steps = int(sum(int(n) * (transient + record) for n in ns))
    print(json.dumps(dict(plan=name, points=len(pts), transient=transient, wall_s=wall,
                          lane_steps=steps, lane_steps_per_s=steps / wall,
                          codes=[int(c) for c in codes])))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "k-sweep")
