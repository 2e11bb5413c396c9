#!/usr/bin/env python3
"""Necessary condition for a planned start along the non-minimum-phase direction
(docs/funnel-feedback.md §5d, "No plan of any shape"): an upper bound on the unstable mode's
bounded solution |chi_p(t0)| = |int_0^inf e^{-lambda s} p^T d(t0+s) ds| that ANY plan d can
reach when (a) it starts on the measurement at rest, |p^T d(t0)| = u0, (p^T d)'(t0) = 0,
(b) stays inside the envelope |p^T d(s)| <= |p| E e^{-c s}, E = fill (1 - F') rho(t0), and
(c) its acceleration's drift on the chi top level stays within the law's share of the
authority, |(p^T d)''(s)| <= D(s) = share * k * scale_chi * omega^3 * rho~(s),
rho~(s) = rho_y(t0+s) - (1 - F') rho(t0) e^{-c s}.
From (a) and (c), |p^T d(s)| <= u0 + int_0^s (s - r) D(r) dr; with (b) the pointwise minimum
bounds the integrand, so
    |chi_p(t0)| <= int_0^inf e^{-lambda s} min(|p| E e^{-c s}, u0 + int_0^s (s-r) D(r) dr) ds.
A measured |chi(t0)| above the bound: no plan of any shape meets (a)-(c) at that split.
Usage: undershoot_bound.py chi u0 lambda p_norm eps0 eps_inf tau omega k scale_chi share
(all from the law's certificate / first sample; u0 = |p^T delta y(t0)|)."""
import math
import sys


def bound(split, chi, u0, lam, p_norm, eps0, eps_inf, tau, omega, k, scale_chi, share,
          fill=0.9, t0=0.0, horizon=2.0, n=20000):
    c = (eps0 - eps_inf) / (tau * eps0)
    rho = lambda t: (eps0 - eps_inf) * math.exp(-t / tau) + eps_inf
    rho0 = rho(t0)
    e = fill * (1.0 - split) * rho0
    h = horizon / n
    # u(s) <= u0 + int_0^s (s - r) D(r) dr: integrate D twice (trapezoid).
    slope, value, total = 0.0, u0, 0.0
    prev_d = None
    for i in range(n + 1):
        s = i * h
        d = share * k * scale_chi * omega ** 3 * (rho(t0 + s) - (1.0 - split) * rho0 * math.exp(-c * s))
        if prev_d is not None:
            slope += 0.5 * (d + prev_d) * h
            value += slope * h
        prev_d = d
        u = min(p_norm * e * math.exp(-c * s), value)
        weight = 0.5 if i in (0, n) else 1.0
        total += weight * math.exp(-lam * s) * u * h
    ideal = p_norm * e / (lam + c)
    return total, ideal


def main():
    a = [float(x) for x in sys.argv[1:12]]
    chi = a[0]
    print("split  |chi| bound (any plan)  ideal |p|E/(lambda+c)  need = |chi|/bound")
    for split in [0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2, 0.15, 0.1, 0.05, 0.02]:
        b, ideal = bound(split, *a)
        print(f"{split:5.2f}  {b:10.4f}              {ideal:10.4f}             {abs(chi) / b:7.3f}")


if __name__ == "__main__":
    main()
