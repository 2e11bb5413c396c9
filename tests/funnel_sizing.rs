//! The sizing (5.1) of `docs/funnel-feedback.md` §5, checked without the norm bounds it is derived
//! with: at every reference row of B-mismatch and A2-mismatch, every combination of the lower
//! levels the lemma allows at its extremes (each level 0 at ±ē0, the χ chain's level 1 at ±1) is
//! mapped back to δy by solving [c_jᵀ; pᵀ] δy = (c_jᵀδy, pᵀδy) with pᵀδy = χ1 − λχ, and ‖δy‖ stays
//! within the prescribed radius ρ_y, and above 0.9 ρ_y (the sizing does not waste the funnel:
//! 0.949 on B, 1.000 on A2). The earlier sizing (the design value ē0 = 0.1 in place of the
//! lemma's, the Frobenius recovery factor, the c chains' level 0 bounded by 1) is seen to leave it
//! (1.33 ρ_y on B, 2.26 ρ_y on A2 at the scenarios' gains).

use std::path::PathBuf;

use funnelrt_controller::feedforward::{GeneratorOptions, generate};
use funnelrt_controller::funnel::certificate::LevelBounds;
use funnelrt_controller::funnel::gain::chain_gain;
use funnelrt_controller::funnel::non_minimum_phase::ChainDesign;
use funnelrt_controller::funnel::schedule::NewOutputSchedule;
use funnelrt_controller::internal::ZeroDynamics;
use funnelrt_shared::model::{Matrix, Vector};
use funnelrt_shared::scenario::{Scenario, System};
use funnelrt_shared::table::TableSample;

/// The largest ‖δy‖ per unit ρ_y over the rows and the extreme level combinations, for funnel
/// radii `scale_chi`, `scale_other` per unit ρ_y and level-0 bounds `bound_chi`, `bound_other`.
fn worst_radius<const M: usize>(
    schedule: &NewOutputSchedule<M>,
    omega: f64,
    [scale_chi, scale_other]: [f64; 2],
    [bound_chi, bound_other]: [f64; 2],
) -> f64 {
    let mut worst = 0.0f64;
    for s in schedule.samples() {
        let mut a = schedule.directions;
        a.set_row(M - 1, &s.p.transpose());
        let a_inv: Matrix<M, M> = a.try_inverse().expect("A = [c; p^T] invertible");
        for corner in 0..1usize << (M + 1) {
            let sign = |bit: usize| if corner >> bit & 1 == 1 { 1.0 } else { -1.0 };
            let (e0, e1) = (sign(0) * bound_chi, sign(1));
            // χ = e0 ρχ, χ1 = ω (e1 − A(e0)) ρχ (per unit ρ_y).
            let chi = e0 * scale_chi;
            let chi1 = omega * (e1 - chain_gain(e0)) * scale_chi;
            let mut rhs = Vector::<M>::zeros();
            for j in 0..M - 1 {
                rhs[j] = sign(2 + j) * bound_other * scale_other;
            }
            rhs[M - 1] = chi1 - s.lambda * chi;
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
    let levels = LevelBounds::evaluate(c.level0_bound, &scenario.funnel, c.time_scale);
    let design = ChainDesign::new(&schedule, c, scenario.control_period(), levels.level0).unwrap();
    let e0 = levels.level0;
    let worst = worst_radius(
        &schedule,
        c.time_scale,
        [design.scale_chi, design.scale_other],
        [e0, e0],
    );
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
    // The earlier sizing: per-component radius 1/(R_F sqrt M), chi sized with e0 = 0.1.
    let per = 1.0 / (schedule.recovery * (M as f64).sqrt());
    let old = [
        per * ChainDesign::chi_bound_factor(&schedule, c.time_scale, 0.1),
        per,
    ];
    let old_worst = worst_radius(&schedule, c.time_scale, old, [e0, 1.0]);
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
