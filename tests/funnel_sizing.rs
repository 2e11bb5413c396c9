//! The sizing (5.1) of `docs/funnel-feedback.md` §5, checked without the norm bounds it is derived
//! with: at every reference row of B-mismatch and A2-mismatch, every combination of the bounds the
//! lemma gives at their extremes (each c chain's level 0 at ±ē0, S = ϕχ(χ1 − λχ) at ±Q̄) is mapped
//! back to δy by solving [c_jᵀ; pᵀ] δy = (c_jᵀδy, pᵀδy) with pᵀδy = χ1 − λχ, and ‖δy‖ stays within
//! the prescribed radius ρ_y, and above 0.9 ρ_y (the sizing does not waste the funnel). The same
//! funnels with the box bound of S instead of C2's, and the earlier sizing (the design value
//! ē0 = 0.1, the Frobenius recovery factor, the c chains' level 0 bounded by 1), are seen to leave
//! it.

use std::path::PathBuf;

use funnelrt_controller::feedforward::{GeneratorOptions, generate};
use funnelrt_controller::funnel::certificate::{LevelBounds, ModeRate};
use funnelrt_controller::funnel::gain::chain_gain;
use funnelrt_controller::funnel::non_minimum_phase::ChainDesign;
use funnelrt_controller::funnel::schedule::{NewOutputSchedule, ScheduleSample};
use funnelrt_controller::internal::ZeroDynamics;
use funnelrt_shared::model::{Matrix, Vector};
use funnelrt_shared::scenario::{Scenario, System};
use funnelrt_shared::table::TableSample;

/// The largest ‖δy‖ per unit ρ_y over the rows and the extreme combinations of the bounds: each
/// c chain's level 0 at ±`bound_other` (funnel radius `scale_other` per unit ρ_y) and
/// S = ϕχ |χ1 − λχ| at ±`reach(row)` (χ funnel radius `scale_chi`), pᵀδy = χ1 − λχ.
fn worst_radius<const M: usize>(
    schedule: &NewOutputSchedule<M>,
    [scale_chi, scale_other]: [f64; 2],
    bound_other: f64,
    reach: impl Fn(&ScheduleSample<M>) -> f64,
) -> f64 {
    let mut worst = 0.0f64;
    for s in schedule.samples() {
        let mut a = schedule.directions;
        a.set_row(M - 1, &s.p.transpose());
        let a_inv: Matrix<M, M> = a.try_inverse().expect("A = [c; p^T] invertible");
        for corner in 0..1usize << M {
            let sign = |bit: usize| if corner >> bit & 1 == 1 { 1.0 } else { -1.0 };
            let mut rhs = Vector::<M>::zeros();
            for j in 0..M - 1 {
                rhs[j] = sign(1 + j) * bound_other * scale_other;
            }
            rhs[M - 1] = sign(0) * reach(s) * scale_chi;
            worst = worst.max((a_inv * rhs).norm());
        }
    }
    worst
}

fn check<const N: usize, const L: usize, const M: usize, Mo>(scenario: &Scenario, model: &Mo)
where
    Mo: funnelrt_shared::model::Model<N, L, M>
        + funnelrt_controller::funnel::setup::InternalModel<N>,
{
    let table = generate(scenario, &GeneratorOptions::default(), &mut |_| {})
        .unwrap()
        .table;
    let rows: Vec<TableSample<N, M, 2>> = (0..table.len()).map(|i| table.sample(i)).collect();
    let schedule = NewOutputSchedule::build(
        &ZeroDynamics::new(model, model.internal_coordinates()),
        &rows,
        table.sample_period(),
    )
    .unwrap();
    let c = &scenario.control;
    let levels = LevelBounds::evaluate(
        c.level0_bound,
        &scenario.funnel,
        c.time_scale,
        ModeRate::of(&schedule),
    );
    let e0 = levels.level0;
    let design =
        ChainDesign::new(&schedule, c, scenario.control_period(), [e0, levels.reach]).unwrap();
    let scales = [design.scale_chi, design.scale_other];
    let worst = worst_radius(&schedule, scales, e0, |_| levels.reach);
    assert!(
        worst <= 1.0 + 1e-9 && worst > 0.9,
        "{}: |dy| reaches {worst} rho_y",
        scenario.name
    );
    // The certificate's figure bounds the exact worst case from above.
    let certified = design.certified_radius(&schedule);
    assert!(
        worst <= certified + 1e-9 && certified <= 1.0 + 1e-12,
        "{}: worst {worst}, certified {certified}",
        scenario.name
    );
    // The same funnels with the box bound of S (level 0 at ±e0, level 1 at ±1) leave it: C2
    // is what lets the chi funnel be this wide.
    let boxed = |s: &ScheduleSample<M>| c.time_scale * (1.0 + chain_gain(e0)) + s.lambda.abs() * e0;
    let box_worst = worst_radius(&schedule, scales, e0, boxed);
    assert!(
        box_worst > 1.2,
        "{}: the box bound reaches only {box_worst} rho_y",
        scenario.name
    );
    // The earlier sizing: per-component radius 1/(R_F sqrt M), chi sized with the box at the
    // design value e0 = 0.1, the c chains' level 0 bounded by 1.
    let per = 1.0 / (schedule.recovery * (M as f64).sqrt());
    let design_reach =
        |s: &ScheduleSample<M>| c.time_scale * (1.0 + chain_gain(0.1)) + s.lambda.max(0.0) * 0.1;
    let chi_old = per
        * schedule
            .samples()
            .iter()
            .map(|s| s.p.norm() / design_reach(s))
            .fold(f64::INFINITY, f64::min);
    let old_worst = worst_radius(&schedule, [chi_old, per], 1.0, boxed);
    assert!(
        old_worst > 1.2,
        "{}: the earlier sizing reaches only {old_worst} rho_y",
        scenario.name
    );
}

fn scenario(name: &str) -> Scenario {
    Scenario::load(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("scenarios/{name}")))
        .unwrap()
}

#[test]
fn the_lemma_sized_funnels_keep_every_extreme_level_combination_inside_the_y_funnel_on_b() {
    let s = scenario("b-mismatch.toml");
    let System::FiveBar { model, .. } = &s.system else {
        panic!("five-bar")
    };
    check::<5, 2, 2, _>(&s, model);
}

#[test]
fn the_lemma_sized_funnel_keeps_every_extreme_level_combination_inside_the_y_funnel_on_a2() {
    let s = scenario("a2-mismatch.toml");
    let System::Car { model, .. } = &s.system else {
        panic!("car")
    };
    check::<2, 0, 1, _>(&s, model);
}
