"""How many Gauss–Legendre nodes the exact held tick needs, and on which pieces.

Prints, for 3, 4 and 5 nodes, the worst error per metre travelled of one quadrature piece
against a 24-node long-double reference, for pieces within given bend (|α| h²/2) and turn
(|ω| h) limits: the table of docs/models.md, "Integration".

    .venv/bin/python scripts/quadrature_study.py
"""

import itertools
import math

import numba as nb
import numpy as np
from numpy.polynomial.legendre import leggauss

rng = np.random.default_rng(3)
X20, W20 = leggauss(24)


def ref(th0, v0, w0, acc, alpha, T, pieces=64):
    e = np.linspace(0, T, pieces + 1)
    tot = np.zeros(2, dtype=np.longdouble)
    Xl = X20.astype(np.longdouble)
    Wl = W20.astype(np.longdouble)
    for a, b in itertools.pairwise(e):
        a = np.longdouble(a)
        b = np.longdouble(b)
        u = a + (b - a) * (Xl + 1) / 2
        th = (
            np.longdouble(th0)
            + np.longdouble(w0) * u
            + np.longdouble(0.5) * np.longdouble(alpha) * u * u
        )
        vv = np.longdouble(v0) + np.longdouble(acc) * u
        tot[0] += np.sum(Wl * vv * np.cos(th)) * (b - a) / 2
        tot[1] += np.sum(Wl * vv * np.sin(th)) * (b - a) / 2
    return tot


@nb.njit
def gl(c0, s0, th0, v0, w0, acc, alpha, h, nodes, weights, m):
    hp = h / m
    dx = 0.0
    dy = 0.0
    for j in range(m):
        ua = j * hp
        d = ua * (w0 + 0.5 * alpha * ua)
        ca = math.cos(th0 + d)
        sa = math.sin(th0 + d)
        wu = w0 + alpha * ua
        vu = v0 + acc * ua
        px = 0.0
        py = 0.0
        for q in range(nodes.shape[0]):
            r = nodes[q] * hp
            dd = r * (wu + 0.5 * alpha * r)
            cd = math.cos(dd)
            sd = math.sin(dd)
            vw = weights[q] * (vu + acc * r)
            px += vw * (ca * cd - sa * sd)
            py += vw * (sa * cd + ca * sd)
        dx += hp * px
        dy += hp * py
    return dx, dy


cases = []
for T in [0.001, 0.01, 0.05, 0.1]:
    for _ in range(60):
        cases.append(
            (
                rng.uniform(-10, 10),
                rng.normal() * 2,
                rng.normal() * 3 * rng.choice([0.01, 1, 10]),
                rng.normal() * 5,
                rng.normal() * 30 * rng.choice([0.01, 1, 3]),
                T,
            )
        )
refs = [ref(*c[:5], c[5]) for c in cases]
for n in [3, 4, 5]:
    x, w = leggauss(n)
    nodes = (x + 1) / 2
    weights = w / 2
    # per-metre error as function of a=|alpha|h^2/2 and b=|w|h for a single piece
    rows = []
    for c, r in zip(cases, refs, strict=False):
        th0, v0, w0, acc, alpha, T = c
        dx, dy = gl(math.cos(th0), math.sin(th0), th0, v0, w0, acc, alpha, T, nodes, weights, 1)
        e = float(max(abs(dx - r[0]), abs(dy - r[1])))
        dist = abs(v0) * T + abs(acc) * T * T / 2
        rows.append((abs(alpha) * T * T / 2, abs(w0) * T, e / dist))
    rows = np.array(rows)
    # which pieces thresholds keep per-metre error below 2e-16 ?
    ok = rows[:, 2] <= 4e-16
    print(f"n={n}: per-metre error ≤4e-16 in {ok.mean():.0%}; ")
    for amax, bmax in [(1e-4, 0.02), (1e-3, 0.05), (3e-3, 0.05), (1e-2, 0.05), (3e-2, 0.05)]:
        sel = (rows[:, 0] <= amax) & (rows[:, 1] <= bmax)
        if sel.any():
            print(
                f"   a≤{amax:g}, ωh≤{bmax}: worst per metre {rows[sel, 2].max():.1e}"
                f" over {sel.sum()}"
            )
