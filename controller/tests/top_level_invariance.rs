//! The top levels of the implemented law (`docs/funnel-feedback.md` §10), checked against
//! simulations of their own equations, independent of the closed form the certificate uses:
//! - the coupled continuous-time top levels de/dτ = −k M Â(e) + g: the issue-23 coupling
//!   M = [[1, 3], [−3, 1]] (symmetric part I, so (H2) alone passes it) is refused by the row
//!   dominance and leaves the box; row-dominant couplings keep the box against adversarial
//!   drifts, with V = max_i |e_i| non-increasing outside the continuous box;
//! - the sampled top level e ← e − c M Â(e) + c g (input held over a period): from every start
//!   in the box, the worst drift keeps it in the derived box, and below the derived lowest rate
//!   for a box of 0.6 some start inside 0.6 leaves it.

use funnelrt_controller::funnel::gain::{TopLevelGain, chain_gain, chain_gain_slope_inverse};
use funnelrt_controller::funnel::non_minimum_phase::CONTRACTION_LIMIT;
use funnelrt_controller::funnel::top_level::{
    Coupling, continuous_box, lowest_rate_for_box, sampled_box,
};
use funnelrt_shared::signals::ControlStatus;
use nalgebra::{Matrix2, Vector2};

/// Â(e) of the implemented top-level gain.
fn gain(top: &TopLevelGain, e: f64) -> f64 {
    let mut st = ControlStatus::OK;
    top.scaled(e, &mut st)
}

/// The top-level gain the law takes at `rate` for ω k = `omega_gain`.
fn top_at(omega_gain: f64, rate: f64) -> TopLevelGain {
    TopLevelGain::new(chain_gain_slope_inverse(
        CONTRACTION_LIMIT / (omega_gain / rate),
    ))
}

/// An adversarial drift g(e, τ) of the top levels.
type Drift<'a> = dyn Fn(&Vector2<f64>, f64) -> Vector2<f64> + 'a;

/// One RK4 step of de/dτ = −k M Â(e) + g(e) (g frozen over the step, chosen from the state).
fn rk4(e: Vector2<f64>, h: f64, rate: &impl Fn(&Vector2<f64>) -> Vector2<f64>) -> Vector2<f64> {
    let k1 = rate(&e);
    let k2 = rate(&(e + 0.5 * h * k1));
    let k3 = rate(&(e + 0.5 * h * k2));
    let k4 = rate(&(e + h * k3));
    e + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
}

#[test]
fn the_issue_coupling_is_refused_and_leaves_the_box_that_dominant_couplings_keep() {
    let (k, top) = (4.0, TopLevelGain::new(0.87));
    let bad = Matrix2::new(1.0, 3.0, -3.0, 1.0);
    assert!(Coupling::of(&bad).dominance < 0.0);
    assert_eq!(continuous_box(&Coupling::of(&bad), 0.0, &top), None);
    // Without any drift, from the corner (0.58, 0.58) of the 0.6 box: e2 leaves it.
    let rate = |m: Matrix2<f64>| {
        move |e: &Vector2<f64>| -k * m * Vector2::new(gain(&top, e[0]), gain(&top, e[1]))
    };
    let mut e = Vector2::new(0.58, 0.58);
    let mut peak = 0.0f64;
    for _ in 0..2000 {
        e = rk4(e, 1e-3, &rate(bad));
        peak = peak.max(e.amax());
    }
    assert!(peak > 0.6, "the issue coupling stayed in the box: {peak}");

    // Row-dominant couplings (δ ≥ 0.2) with an adversarial drift of 0.9 of the authority at
    // the box 0.6: pushed outward along each level's sign, or turning with time.
    let couplings = [
        Matrix2::identity(),
        Matrix2::new(1.0, 0.7, -0.7, 1.0),
        Matrix2::new(0.5, -0.3, 0.9, 1.3),
        Matrix2::new(1.4, 1.1, 0.2, 0.4),
    ];
    for m in couplings {
        let c = Coupling::of(&m);
        assert!(c.dominance >= 0.2, "{m}");
        let edge = 0.6;
        let drift = 0.9 * c.dominance * gain(&top, edge);
        let inner = continuous_box(&c, drift, &top).unwrap();
        assert!(inner < edge);
        let adversaries: [&Drift<'_>; 3] = [
            &|e, _| drift * e.map(f64::signum),
            &|e, _| drift * Vector2::new(e[0].signum(), -e[1].signum()),
            &|_, t| drift * Vector2::new((3.0 * t).sin().signum(), (7.0 * t).cos().signum()),
        ];
        for g in adversaries {
            for start in [(edge, edge), (edge, -edge), (-edge, 0.3), (0.0, edge)] {
                let mut e = Vector2::new(start.0, start.1);
                let mut t = 0.0;
                for _ in 0..4000 {
                    let before = e.amax();
                    e = rk4(e, 1e-3, &|x: &Vector2<f64>| {
                        -k * m * Vector2::new(gain(&top, x[0]), gain(&top, x[1])) + k * g(x, t)
                    });
                    t += 1e-3;
                    assert!(e.amax() <= edge + 1e-9, "{m}: left the box at {e}");
                    if before > inner + 1e-3 {
                        assert!(
                            e.amax() <= before + 1e-9,
                            "{m}: V rose from {before} to {}",
                            e.amax()
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn with_the_barrier_gain_the_log_barrier_falls_even_for_the_issue_coupling() {
    // V = Σ −½ ln(1 − e_i²): dV/dτ = −k A(e)ᵀ M A(e) < 0 for sym(M) > 0, which the issue
    // coupling has (its symmetric part is I): the failure is of ½|e|², not of the barrier law.
    let m = Matrix2::new(1.0, 3.0, -3.0, 1.0);
    let v = |e: &Vector2<f64>| e.iter().map(|x| -0.5 * (1.0 - x * x).ln()).sum::<f64>();
    let a = |e: &Vector2<f64>| Vector2::new(chain_gain(e[0]), chain_gain(e[1]));
    let e0 = Vector2::new(0.99, 0.5);
    assert!(
        (e0.dot(&(m * a(&e0))) + 23.06).abs() < 0.01,
        "the issue's −23"
    );
    let mut e = e0;
    for _ in 0..20_000 {
        let before = v(&e);
        e = rk4(e, 1e-5, &|x: &Vector2<f64>| -4.0 * m * a(x));
        assert!(v(&e) < before, "V rose at {e}");
    }
}

/// The largest |e⁺| over starts on a grid of [−edge, edge]² and the drifts ±d per component
/// (the worst of the held-input map e⁺ = e − c M Â(e) + c g is at a vertex of the drift box).
fn worst_one_step(m: &Matrix2<f64>, c: f64, drift: f64, top: &TopLevelGain, edge: f64) -> f64 {
    let n = 240;
    let mut worst = 0.0f64;
    for i in 0..=n {
        for j in 0..=n {
            let e = Vector2::new(
                edge * (2.0 * i as f64 / n as f64 - 1.0),
                edge * (2.0 * j as f64 / n as f64 - 1.0),
            );
            let held = e - c * m * Vector2::new(gain(top, e[0]), gain(top, e[1]));
            for g in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                let next = held + c * drift * Vector2::new(g.0, g.1);
                worst = worst.max(next.amax());
            }
        }
    }
    worst
}

#[test]
fn the_worst_sampled_top_level_keeps_the_derived_box_and_leaves_it_below_the_derived_rate() {
    // B's time scale and gain, and the drift of B-mismatch's (H3) relative to the gain.
    let (omega_gain, drift) = (12.0 * 4.0, 0.42);
    for m in [Matrix2::identity(), Matrix2::new(1.1, 0.15, -0.1, 0.9)] {
        let coupling = Coupling::of(&m);
        let lowest = lowest_rate_for_box(
            omega_gain,
            1.0,
            &coupling,
            drift,
            Some(0.6),
            CONTRACTION_LIMIT,
        )
        .unwrap();
        // The box shrinks as the rate rises (the bisection's premise), and every derived box
        // holds against the worst drift from every start inside it.
        let mut last = f64::INFINITY;
        for factor in [8.0, 4.0, 2.0, 1.5, 1.2, 1.0001] {
            let rate = lowest * factor;
            let top = top_at(omega_gain, rate);
            let b = sampled_box(omega_gain / rate, 1.0, &coupling, drift, &top).unwrap();
            assert!(b.level <= 0.6 && b.level >= 0.0, "{rate} Hz: {b:?}");
            assert!(
                b.level >= last - 1e-12 || factor == 8.0,
                "box not monotone at {rate}"
            );
            last = b.level;
            let worst = worst_one_step(&m, omega_gain / rate, drift, &top, b.level);
            assert!(
                worst <= b.level + 1e-12,
                "{m} at {rate:.1} Hz: the derived box {} is left ({worst})",
                b.level
            );
        }
        // Below the derived rate the 0.6 box is left by some start inside it (for the
        // identity, where the derived condition has no worst-case combination of rows).
        if m != Matrix2::identity() {
            continue;
        }
        for factor in [0.9, 0.75] {
            let rate = lowest * factor;
            let top = top_at(omega_gain, rate);
            let worst = worst_one_step(&m, omega_gain / rate, drift, &top, 0.6);
            assert!(
                worst > 0.6,
                "{m} at {rate:.1} Hz (below the derived {lowest:.1} Hz): the box 0.6 is kept \
                 ({worst})"
            );
        }
    }
}
