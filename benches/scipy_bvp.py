#!/usr/bin/env python3
"""The B inverse-model BVP solved with scipy.integrate.solve_bvp, for comparison with funnelrt's
own collocation solver (benches/bvp.rs runs this script after its own timing; run by hand,
not by CI: `pip install scipy`, then `cargo bench --bench bvp` or
`python3 benches/scipy_bvp.py [--tol 1e-8] [--compare table.csv]`).

Same problem as controller/src/feedforward (docs/feedforward.md): the internal dynamics of
the five-bar of benchmarks.md along the tip reference, in the chart z = (eta1, eta1'),
eta1 = psi - phi2 - delta0, with the stable-inversion boundary conditions on [0, 3] s, the same
initial mesh (10 ms spacing, z = 0) and the same tolerance (scipy's `tol` is the bound on every
interval's RMS scaled residual, which the Rust solver uses too). The model is written again
here, vectorized over the mesh with numpy, independently of the Rust code; the eigen-
decomposition of the linearization uses numpy's eig (the Rust side uses the matrix sign
function), so the comparison also cross-checks the boundary conditions.

Prints one line `scipy: status=.. nodes=.. max_rms_residual=.. seconds=..` and, with
--compare, the largest difference of eta1 and of u_ff from the Rust table's CSV.
"""

import argparse
import sys
import time

import numpy as np
from scipy.integrate import solve_bvp

# benchmarks.md, B: parameters (scenarios/b-nominal.toml)
a, l1, l2, L = 0.10, 0.20, 0.25, 0.15
mc, md, mt = 0.8, 0.6, 0.4
k_spring, d_spring, grav = 0.1, 0.005, 0.0
P0 = np.array([0.0, 0.33])
T_START, T_END, DISP = 1.0, 2.0, np.array([0.06, -0.04])
HORIZON = (0.0, 3.0)
TH1, TH2, PH1, PH2, PSI = range(5)


def linkage_ik(p):
    """(theta1, theta2, phi1, phi2) with the end point at p, both elbows outward."""
    out = np.zeros(4)
    for i, base in enumerate((np.array([-a, 0.0]), np.array([a, 0.0]))):
        to_p = p - base
        dist = np.linalg.norm(to_p)
        beta = np.arccos(np.clip((l1 * l1 + dist * dist - l2 * l2) / (2 * l1 * dist), -1, 1))
        direction = np.arctan2(to_p[1], to_p[0])
        theta = direction + beta if i == 0 else direction - beta
        b = base + l1 * np.array([np.cos(theta), np.sin(theta)])
        out[i] = theta
        out[2 + i] = np.arctan2(p[1] - b[1], p[0] - b[0])
    return out


Q0 = np.append(linkage_ik(P0), np.pi / 2)
DELTA0 = np.pi / 2 - Q0[PH2]

# Points p(q) = base + sum_i c_i e(q_i): (base, coefficients) per chain.
def chain(base, **coef):
    c = np.zeros(5)
    for name, value in coef.items():
        c[{"th1": TH1, "th2": TH2, "ph1": PH1, "ph2": PH2, "psi": PSI}[name]] = value
    return np.array(base, float), c


BODIES = [  # (chain of the centre of mass, mass, inertia, angle index)
    (chain([-a, 0], th1=l1 / 2), mc, mc * l1 * l1 / 12, TH1),
    (chain([a, 0], th2=l1 / 2), mc, mc * l1 * l1 / 12, TH2),
    (chain([-a, 0], th1=l1, ph1=l2 / 2), md, md * l2 * l2 / 12, PH1),
    (chain([a, 0], th2=l1, ph2=l2 / 2), md, md * l2 * l2 / 12, PH2),
    (chain([a, 0], th2=l1, ph2=l2, psi=L / 2), mt, mt * L * L / 12, PSI),
]
CLOSURE = chain([-2 * a, 0], th1=l1, ph1=l2, th2=-l1, ph2=-l2)
TIP = chain([a, 0], th2=l1, ph2=l2, psi=L)
C_ROW = np.zeros(5)
C_ROW[PSI], C_ROW[PH2] = 1.0, -1.0


def position(ch, q):  # q: (m, 5) -> (m, 2)
    base, c = ch
    return base + np.stack([(c * np.cos(q)).sum(1), (c * np.sin(q)).sum(1)], 1)


def jacobian(ch, q):  # (m, 2, 5)
    _, c = ch
    return np.stack([-c * np.sin(q), c * np.cos(q)], 1)


def curvature(ch, q, v):  # (m, 2)
    _, c = ch
    w = c * v * v
    return -np.stack([(w * np.cos(q)).sum(1), (w * np.sin(q)).sum(1)], 1)


def mass_and_forces(q, v):
    m = q.shape[0]
    mass = np.zeros((m, 5, 5))
    f = np.zeros((m, 5))
    for ch, mb, ib, ang in BODIES:
        j = jacobian(ch, q)
        mass += mb * np.einsum("mri,mrj->mij", j, j)
        mass[:, ang, ang] += ib
        acc = curvature(ch, q, v) + np.array([0.0, grav])
        f += np.einsum("mri,mr->mi", j, -mb * acc)
    tau = -k_spring * (q[:, PSI] - q[:, PH2] - DELTA0) - d_spring * (v[:, PSI] - v[:, PH2])
    f[:, PSI] += tau
    f[:, PH2] -= tau
    return mass, f


def smoothstep7(tau):
    t = np.clip(tau, 0.0, 1.0)
    inside = (tau > 0) & (tau < 1)
    s0 = t**4 * (35 - 84 * t + 70 * t**2 - 20 * t**3)
    s1 = np.where(inside, t**3 * (140 - 420 * t + 420 * t**2 - 140 * t**3), 0.0)
    s2 = np.where(inside, t**2 * (420 - 1680 * t + 2100 * t**2 - 840 * t**3), 0.0)
    return s0, s1, s2


def reference(t):
    dur = T_END - T_START
    s0, s1, s2 = smoothstep7((t - T_START) / dur)
    y0 = position(TIP, Q0[None, :])[0]
    return (y0 + np.outer(s0, DISP), np.outer(s1, DISP) / dur, np.outer(s2, DISP) / dur**2)


def servo(t, z, q_guess):
    """eta1'' and u_ff along y = y_ref for internal states z (2, m); q by batched Newton."""
    y, dy, ddy = reference(t)
    eta1, eta1d = z[0], z[1]
    q = q_guess.copy()
    for _ in range(30):
        res = np.concatenate(
            [position(CLOSURE, q), position(TIP, q) - y, (q @ C_ROW - DELTA0 - eta1)[:, None]], 1
        )
        jac = np.concatenate(
            [jacobian(CLOSURE, q), jacobian(TIP, q), np.broadcast_to(C_ROW, (len(t), 1, 5))], 1
        )
        q = q - np.linalg.solve(jac, res[..., None])[..., 0]
        if np.abs(res).max() < 1e-13:
            break
    jac = np.concatenate(
        [jacobian(CLOSURE, q), jacobian(TIP, q), np.broadcast_to(C_ROW, (len(t), 1, 5))], 1
    )
    rhs = np.concatenate([np.zeros((len(t), 2)), dy, eta1d[:, None]], 1)
    v = np.linalg.solve(jac, rhs[..., None])[..., 0]
    mass, f = mass_and_forces(q, v)
    g_jac, g_curv = jacobian(CLOSURE, q), curvature(CLOSURE, q, v)
    h_jac, h_curv = jacobian(TIP, q), curvature(TIP, q, v)
    b_mat = np.zeros((len(t), 5, 2))
    b_mat[:, TH1, 0] = b_mat[:, TH2, 1] = 1.0
    minv_f = np.linalg.solve(mass, f[..., None])[..., 0]
    minv_gt = np.linalg.solve(mass, np.transpose(g_jac, (0, 2, 1)))
    minv_b = np.linalg.solve(mass, b_mat)
    a_mat = g_jac @ minv_gt
    lam0 = np.linalg.solve(a_mat, (-g_curv - np.einsum("mij,mj->mi", g_jac, minv_f))[..., None])[..., 0]
    lam_gain = np.linalg.solve(a_mat, g_jac @ minv_b)
    a0 = minv_f + np.einsum("mij,mj->mi", minv_gt, lam0)
    w = minv_b - minv_gt @ lam_gain
    drift = np.einsum("mij,mj->mi", h_jac, a0) + h_curv
    u = np.linalg.solve(h_jac @ w, (ddy - drift)[..., None])[..., 0]
    dv = a0 + np.einsum("mij,mj->mi", w, u)
    return dv @ C_ROW, u, q


class Rhs:
    """fun(x, y) of solve_bvp, counting its calls (each call is vectorized over points)."""

    def __init__(self):
        self.calls = 0

    def __call__(self, t, z):
        self.calls += 1
        eta1dd, _, _ = servo(t, z, np.broadcast_to(Q0, (len(t), 5)).copy())
        return np.vstack([z[1], eta1dd])


def linearization(t_rest):
    z = np.zeros((2, 1))
    h = 1e-6
    cols = []
    for j in range(2):
        zp, zm = z.copy(), z.copy()
        zp[j] += h
        zm[j] -= h
        fp = np.vstack([zp[1], servo(np.array([t_rest]), zp, Q0[None, :].copy())[0]])
        fm = np.vstack([zm[1], servo(np.array([t_rest]), zm, Q0[None, :].copy())[0]])
        cols.append(((fp - fm) / (2 * h))[:, 0])
    return np.array(cols).T


def left_eigenvector(a_mat, unstable):
    vals, vecs = np.linalg.eig(a_mat.T)
    i = np.argmax(vals.real) if unstable else np.argmin(vals.real)
    return vals.real, vecs[:, i].real


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tol", type=float, default=1e-8)
    ap.add_argument("--compare", help="CSV of the Rust table (funnelrt feedforward --csv)")
    ap.add_argument("--repeat", type=int, default=1, help="solve this many times, report the fastest")
    args = ap.parse_args()

    # The rest equilibria are eta1 = 0 (spring relaxed, g = 0); check, then linearize there.
    for t_rest in HORIZON:
        r = servo(np.array([t_rest]), np.zeros((2, 1)), Q0[None, :].copy())[0]
        assert abs(r[0]) < 1e-10, f"not an equilibrium at t = {t_rest}: {r}"
    a_start, a_end = linearization(HORIZON[0]), linearization(HORIZON[1])
    eig, w_stable = left_eigenvector(a_start, unstable=False)
    _, w_unstable = left_eigenvector(a_end, unstable=True)

    def bc(za, zb):
        # Start: no component along the stable eigenvector; end: none along the unstable one.
        return np.array([w_stable @ za, w_unstable @ zb])

    t = np.linspace(*HORIZON, 301)
    z = np.zeros((2, t.size))
    seconds = float("inf")
    for _ in range(max(1, args.repeat)):
        rhs = Rhs()
        start = time.perf_counter()
        sol = solve_bvp(rhs, bc, t, z, tol=args.tol, max_nodes=1_000_000)
        seconds = min(seconds, time.perf_counter() - start)
    print(
        f"scipy: status={sol.status} ({sol.message}) nodes={sol.x.size} "
        f"max_rms_residual={sol.rms_residuals.max():.3e} seconds={seconds:.3f} "
        f"fun_calls={rhs.calls} eigenvalues={np.sort(np.linalg.eigvals(a_start).real)[::-1]}"
    )
    if args.compare:
        data = np.genfromtxt(args.compare, delimiter=",", names=True)
        tt = data["t"]
        zz = sol.sol(tt)
        _, u, _ = servo(tt, zz, np.broadcast_to(Q0, (tt.size, 5)).copy())
        d_eta = np.abs(zz[0] - data["eta1"]).max()
        d_u = np.abs(u - np.stack([data["uff1"], data["uff2"]], 1)).max()
        print(f"scipy vs funnelrt table: max |d eta1| = {d_eta:.3e} rad, max |d u_ff| = {d_u:.3e} N m")
    return 0 if sol.status == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
