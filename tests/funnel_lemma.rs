//! The lemma of `docs/funnel-feedback.md` §5a, checked independently of the closed loop: the
//! χ chain's lower levels (e0, e1) driven by a worst-case admissible top level (|e2| < 1, pinned
//! near its boundary, switching sign with the level it pushes or as a square wave of any period)
//! and the fastest admissible funnel growth μ stay inside the a-priori bounds the setup
//! certificate computes; and the adversary is strong enough to reach the zero-slack bound of C0,
//! so a bound smaller than the lemma's would be seen violated.

use funnelrt_controller::funnel::certificate::{LevelBounds, ModeRate, level0_slack};
use funnelrt_controller::funnel::gain::{chain_gain, chain_gain_slope};
use funnelrt_shared::funnel::ExponentialFunnel;

/// The lower levels' rates in scaled time τ = ω t (e0' = μ e0 + e1 − A(e0), e1' = d/dτ of
/// x1 + A(e0) with x1 = e1 − A(e0), x2 = e2 − A(e1)).
fn rates(e: [f64; 2], e2: f64, mu: f64) -> [f64; 2] {
    let [e0, e1] = e;
    let d0 = mu * e0 + e1 - chain_gain(e0);
    let d1 = mu * (e1 - chain_gain(e0)) + e2 - chain_gain(e1) + chain_gain_slope(e0) * d0;
    [d0, d1]
}

/// RK4 with the top level and μ held over each step; returns max |e0|, max |e1| and max |S|
/// for S = `s_of(e)`.
fn drive(
    start: [f64; 2],
    mu: f64,
    top: impl Fn(f64, [f64; 2]) -> f64,
    s_of: impl Fn([f64; 2]) -> f64,
) -> [f64; 3] {
    let (h, steps) = (1e-3, 30_000);
    let mut e = start;
    let mut max = [e[0].abs(), e[1].abs(), s_of(e).abs()];
    for n in 0..steps {
        let e2 = top(n as f64 * h, e);
        assert!(e2.abs() < 1.0);
        let add = |a: [f64; 2], k: [f64; 2], s: f64| [a[0] + s * k[0], a[1] + s * k[1]];
        let k1 = rates(e, e2, mu);
        let k2 = rates(add(e, k1, 0.5 * h), e2, mu);
        let k3 = rates(add(e, k2, 0.5 * h), e2, mu);
        let k4 = rates(add(e, k3, h), e2, mu);
        for i in 0..2 {
            e[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            max[i] = max[i].max(e[i].abs());
        }
        max[2] = max[2].max(s_of(e).abs());
    }
    max
}

/// The worst-case top levels: pinned at ±(boundary), with the sign of e0, of e1, constant, or a
/// square wave of the given period (scaled time).
#[derive(Clone, Copy, Debug)]
enum Top {
    Sign0,
    Sign1,
    Constant,
    Square(f64),
}

impl Top {
    fn value(self, t: f64, e: [f64; 2]) -> f64 {
        match self {
            Self::Sign0 => e[0].signum(),
            Self::Sign1 => e[1].signum(),
            Self::Constant => 1.0,
            Self::Square(p) => {
                if (t / p).floor() as i64 % 2 == 0 {
                    1.0
                } else {
                    -1.0
                }
            }
        }
    }
}

fn zero_slack_root(mu: f64) -> f64 {
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if level0_slack(mid, mu) < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// The funnels of B (tau 0.2 s, 20 -> 2 mm, omega 12, lambda 12) and A2 (tau 1 s, 220 -> 20 mm,
/// omega 4, lambda = the car's unstable zero 3.714).
fn cases() -> [(ExponentialFunnel, f64, f64); 2] {
    [
        (
            ExponentialFunnel {
                eps0: 0.02,
                eps_inf: 0.002,
                tau: 0.2,
            },
            12.0,
            12.0,
        ),
        (
            ExponentialFunnel {
                eps0: 0.22,
                eps_inf: 0.02,
                tau: 1.0,
            },
            4.0,
            3.714,
        ),
    ]
}

/// A constant rate λ of the unstable mode.
fn frozen(lambda: f64) -> ModeRate {
    ModeRate {
        range: [lambda, lambda],
        max_rate: 0.0,
    }
}

#[test]
fn s_stays_within_the_bound_of_condition_c2_under_a_worst_case_top_level_and_reaches_most_of_it() {
    // S = omega (A(e0) - e1) + lambda e0 = -phi (chi1 - lambda chi), the quantity that sizes the
    // chi funnel; from every start inside the region (|S| <= Q, within the box) the adversary
    // keeps it within Q, and reaches more than 60 % of Q (so a much smaller Q would be seen; the
    // square waves reach 66 % on B: C2's bound is conservative, not tight).
    let pin = 0.9999;
    for (funnel, omega, lambda) in cases() {
        let b = LevelBounds::evaluate(None, &funnel, omega, frozen(lambda));
        let (e0b, e1b, q) = (b.level0, b.level1, b.reach);
        assert!(q < 0.9 * b.box_reach, "{q} vs box {}", b.box_reach);
        let s_of = |e: [f64; 2]| omega * (chain_gain(e[0]) - e[1]) + lambda * e[0];
        let mut tops = vec![Top::Sign0, Top::Sign1, Top::Constant];
        tops.extend([0.05, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0].map(Top::Square));
        let mut reached = 0.0f64;
        for top in &tops {
            for mu in [0.0, b.mu] {
                for start in [[0.0, 0.0], [e0b, e1b], [-e0b, -e1b]] {
                    assert!(s_of(start).abs() <= q, "start {start:?}");
                    let [_, _, ms] = drive(start, mu, |t, e| top.value(t, e) * pin, s_of);
                    assert!(
                        ms <= q + 1e-9,
                        "{top:?}, mu {mu}, start {start:?}: |S| {ms} (bound {q})"
                    );
                    reached = reached.max(ms);
                }
            }
        }
        assert!(reached > 0.6 * q, "|S| reaches {reached} of the bound {q}");
    }
}

#[test]
fn the_lower_levels_stay_inside_their_a_priori_bounds_under_a_worst_case_top_level() {
    let pin = 0.9999;
    for (funnel, omega, lambda) in cases() {
        let b = LevelBounds::evaluate(None, &funnel, omega, frozen(lambda));
        let (e0b, e1b) = (b.level0, b.level1);
        let mut tops = vec![Top::Sign0, Top::Sign1, Top::Constant];
        tops.extend([0.002, 0.05, 0.5, 2.0, 10.0].map(Top::Square));
        let mut reached = 0.0f64;
        for top in &tops {
            for mu in [0.0, b.mu] {
                for start in [
                    [0.0, 0.0],
                    [e0b, e1b],
                    [-e0b, e1b],
                    [e0b, -e1b],
                    [-e0b, -e1b],
                ] {
                    let [m0, m1, _] = drive(start, mu, |t, e| top.value(t, e) * pin, |_| 0.0);
                    assert!(
                        m0 <= e0b + 1e-9 && m1 <= e1b + 1e-9,
                        "{top:?}, mu {mu}, start {start:?}: |e0| {m0} (bound {e0b}), |e1| {m1} (bound {e1b})"
                    );
                    if start == [0.0, 0.0] {
                        reached = reached.max(m0);
                    }
                }
            }
        }
        // Level 0 alone, with level 1 itself the adversary pinned at the boundary (the premise
        // of C0): e0 settles at the zero-slack root of C0, just inside the lemma's bound, so a
        // bound below that root would be violated. Explicit Euler, h = 1e-4.
        let root = zero_slack_root(b.mu);
        let mut e0 = 0.0f64;
        for _ in 0..300_000 {
            e0 += 1e-4 * (b.mu * e0 + pin - chain_gain(e0));
        }
        assert!(
            (e0 - root).abs() < 1e-3 && root < e0b,
            "e0 settles at {e0}, zero-slack root {root}, bound {e0b}"
        );
        assert!(reached > 0.0);
    }
}
