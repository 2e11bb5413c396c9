//! The plant-coverage estimate of a scenario (`docs/funnel-feedback.md` §5b): whether the
//! hypotheses of the non-minimum-phase theorem hold for the scenario's TRUE plant, and how far
//! each model parameter may move alone before they fail. Setup only.

use funnelrt_controller::funnel::bias_range::BiasRange;
use funnelrt_controller::funnel::certificate::SampledCriterion;
use funnelrt_controller::funnel::coverage::{
    CoverageError, DOMINANCE_MARGIN, NominalLaw, ParameterRange, PlantCoverage, ROW_STRIDE,
};
use funnelrt_controller::funnel::gain::TopLevelGain;
use funnelrt_controller::funnel::minimum_phase::MAX_DECOUPLING_CONDITION;
use funnelrt_controller::funnel::setup::{InternalModel, frozen_time_eigenvalue};
use funnelrt_controller::funnel::start::PLAN_FILL;
use funnelrt_controller::funnel::top_level::{lowest_rate_for_box, sampled_box};
use funnelrt_controller::internal::{ZeroDynamics, condition_number};
use funnelrt_shared::funnel::ExponentialFunnel;
use funnelrt_shared::mechanism::AttributeValue;
use funnelrt_shared::model::Dimensions;
use funnelrt_shared::model::car::{Car, CarParams};
use funnelrt_shared::model::dynamics::AffineDynamics;
use funnelrt_shared::model::fivebar::{FiveBar, FiveBarParams};
use funnelrt_shared::model::tree::TreeModel;
use funnelrt_shared::model::{Matrix, Vector};
use funnelrt_shared::scenario::{FeedbackLaw, Scenario};
use funnelrt_shared::signals::ControlStatus;
use funnelrt_shared::table::{FeedforwardTable, TableSample};
use funnelrt_shared::with_system;

use crate::record::Summary;
use funnelrt_controller::funnel::non_minimum_phase::TOP_LEVEL_RANGE;

/// The five-bar's parameters the range scan moves (scenario field names).
const FIVEBAR_PARAMETERS: [&str; 8] = ["mc", "md", "mt", "k", "d", "l1", "l2", "L"];

/// The car's parameters the range scan moves.
const CAR_PARAMETERS: [&str; 4] = ["m1", "m2", "k", "d"];

/// The coverage of the scenario's true plant; `None` for a minimum-phase law (its guarantee
/// needs no new output).
pub fn scenario_coverage(
    scenario: &Scenario,
    table: &FeedforwardTable,
) -> Result<Option<PlantCoverage>, CoverageError> {
    if scenario.control.law != FeedbackLaw::NonMinimumPhase {
        return Ok(None);
    }
    Ok(Some(with_system!(
        &scenario.system,
        Mdl,
        |model, plant, _| {
            NominalLaw::new::<{ Mdl::L }>(scenario, model, table)?
                .coverage::<{ Mdl::L }>(plant, ROW_STRIDE)
        }
    )))
}

/// For each model parameter alone, the covered relative range around the NOMINAL model, up
/// to ±`limit`; `None` for a minimum-phase law.
pub fn parameter_ranges(
    scenario: &Scenario,
    table: &FeedforwardTable,
    limit: f64,
) -> Result<Option<Vec<ParameterRange>>, CoverageError> {
    if scenario.control.law != FeedbackLaw::NonMinimumPhase {
        return Ok(None);
    }
    // A coarser row grid than the single check: the scan runs the check ~20 times per side.
    let stride = 4 * ROW_STRIDE;
    Ok(Some(with_system!(&scenario.system, Mdl, |model, _, _| {
        let names = model.scanned();
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        NominalLaw::new::<{ Mdl::L }>(scenario, model, table)?.parameter_ranges::<{ Mdl::L }>(
            &names,
            limit,
            stride,
            |name, f| model.scaled(name, f),
        )
    })))
}

/// The parameters of a model that the coverage scan ([`parameter_ranges`]) moves, one way per
/// model: a built-in model's scenario field names, a file model's `"ELEMENT.ATTRIBUTE"` keys
/// ([`Mechanism::scanned_keys`](funnelrt_shared::mechanism::Mechanism::scanned_keys)).
trait ScannedParameters: Sized {
    /// The parameters' names, in scan order.
    fn scanned(&self) -> Vec<String>;
    /// The model with parameter `name` multiplied by `factor` (a point: both coordinates),
    /// the others unchanged; `None` when that is not a valid model or no such parameter.
    fn scaled(&self, name: &str, factor: f64) -> Option<Self>;
}

impl ScannedParameters for Car {
    fn scanned(&self) -> Vec<String> {
        CAR_PARAMETERS.map(String::from).to_vec()
    }

    fn scaled(&self, name: &str, factor: f64) -> Option<Self> {
        let mut p: CarParams = self.params;
        let field = match name {
            "m1" => &mut p.m1,
            "m2" => &mut p.m2,
            "k" => &mut p.k,
            "d" => &mut p.d,
            _ => return None,
        };
        *field *= factor;
        Car::new(p).ok()
    }
}

impl ScannedParameters for FiveBar {
    fn scanned(&self) -> Vec<String> {
        FIVEBAR_PARAMETERS.map(String::from).to_vec()
    }

    fn scaled(&self, name: &str, factor: f64) -> Option<Self> {
        let mut p: FiveBarParams = self.params;
        let field = match name {
            "mc" => &mut p.mc,
            "md" => &mut p.md,
            "mt" => &mut p.mt,
            "k" => &mut p.k,
            "d" => &mut p.d,
            "l1" => &mut p.l1,
            "l2" => &mut p.l2,
            "L" => &mut p.tool_length,
            _ => return None,
        };
        *field *= factor;
        FiveBar::new(p, self.delta0).ok()
    }
}

impl<const N: usize, const L: usize, const M: usize> ScannedParameters for TreeModel<N, L, M> {
    fn scanned(&self) -> Vec<String> {
        self.mechanism().scanned_keys()
    }

    fn scaled(&self, name: &str, factor: f64) -> Option<Self> {
        let mut mechanism = self.mechanism().clone();
        let attribute = mechanism.attribute(name).ok()?;
        let value = match mechanism.value(attribute) {
            AttributeValue::Number(x) => AttributeValue::Number(factor * x),
            AttributeValue::Point(p) => AttributeValue::Point(factor * p),
        };
        mechanism.set(attribute, value, name).ok()?;
        TreeModel::new(&mechanism).ok()
    }
}

/// Puts `coverage` into the summary's certificate (key `plant`), creating the certificate
/// object when the law reported none.
pub fn attach(summary: &mut Summary, coverage: &PlantCoverage) {
    let value = serde_json::to_value(coverage).expect("plain data serializes");
    match summary.certificate.as_mut() {
        Some(serde_json::Value::Object(map)) => {
            map.insert("plant".into(), value);
        }
        _ => summary.certificate = Some(serde_json::json!({ "plant": value })),
    }
}

/// One line for the terminal: the verdict and, when not covered, what fails.
pub fn describe(coverage: &PlantCoverage) -> String {
    if coverage.covered {
        format!(
            "plant model covered: zeros of the new output <= {:+.2} 1/s (band {:.0} 1/s), gain ratio \
             >= {:.3}, top-level drift {:.3} of {:.3}, residual floor {:.3} of the funnel",
            coverage.worst_zero,
            coverage.band,
            coverage.gain_ratio,
            coverage.top_drift,
            coverage.drift_limit,
            coverage.residual_floor
        )
    } else {
        format!(
            "plant model NOT covered by the guarantee: {}",
            coverage.failed.join("; ")
        )
    }
}

/// Rounding allowed on the certified radius of y (it is 1 by construction of the sizing).
const RADIUS_TOLERANCE: f64 = 1e-9;

/// Share of the room 1 − ē_top above the sampled top level's range that three standard
/// deviations of the velocity noise's share of the top level may take (an estimate).
pub const NOISE_SHARE: f64 = 1.0;

/// How a claim of the certificate is established (`docs/funnel-feedback.md` §5b, the table).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Standing {
    /// Follows from a proof for every run that passes setup.
    Proven,
    /// Computed exactly (or on a grid with a margin) for this run at setup or the first sample.
    Checked,
    /// Estimated at setup (linearization at the reference, frozen time): not a proof.
    Estimated,
}

/// One hypothesis of the theorem for the run as configured.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Claim {
    /// The hypothesis, as labelled in `docs/funnel-feedback.md` §5b.
    pub hypothesis: &'static str,
    /// How it is established.
    pub standing: Standing,
    /// Whether it holds for this run.
    pub holds: bool,
    /// The figures, in words.
    pub detail: String,
}

/// Whether the guarantee covers the run as configured: the plant's hypotheses and those of
/// the run itself (rate, adaptive bias, noise, delay, input limit, initial state). `covered`
/// only when every claim holds.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RunVerdict {
    /// Every claim holds.
    pub covered: bool,
    /// The claims, in the order of the theorem's table.
    pub claims: Vec<Claim>,
    /// What the authority claim of a planned start needs from setup ([`Self::with_initial`]).
    #[serde(skip)]
    authority: Option<AuthorityBudget>,
}

/// Setup's side of a planned start's authority claim (`docs/funnel-feedback.md` §5d): the
/// plant's coverage (its (H3) drift row by row and the coupling), the prescribed funnel, the
/// sampled criterion at the run's rate and whether the feedforward runs.
#[derive(Clone, Debug, PartialEq)]
struct AuthorityBudget {
    plant: PlantCoverage,
    funnel: ExponentialFunnel,
    sampled: SampledCriterion,
    with_feedforward: bool,
}

/// The run's own estimates that [`RunVerdict::of`] judges besides the plant's coverage.
pub struct RunEstimates<'a> {
    /// The sampled criterion for the controller that runs.
    pub sampled: &'a SampledCriterion,
    /// The estimated three-sigma share of the top level the velocity noise takes, `None` where
    /// not estimated.
    pub noise_level: Option<f64>,
    /// (H5)'s jump of the top level.
    pub jump_level: f64,
    /// The lemma's worst case of the lower levels' drift on the top levels relative to the
    /// gain, [χ, c].
    pub lower_level_drift: [f64; 2],
    /// ff+fb, else fb, whose top levels carry the whole input.
    pub with_feedforward: bool,
    /// With the adaptive bias: the bounds over its range and the radius of y certified for
    /// every bias of it ([`NominalLaw::bias_certificate`]).
    pub bias: Option<(BiasRange, f64)>,
}

/// The hypothesis of claim (I), the first sample's levels inside their funnels. It comes third
/// in [`RunVerdict::claims`], after (F) and (C), which always hold: where it fails, it is the
/// first failing claim whatever the plant.
pub const INITIAL_CLAIM: &str = "(I) initial levels";

/// The part of claim (I) that the first sample's check in a law's certificate (`initial`)
/// decides alone: the levels fit (`holds`) without a widening (`factor` ≤ 1). Widened level
/// funnels bound the output error by the widened radius ρ̃ = factor ρ_y at t0, not by ρ_y: the
/// prescribed funnel is covered only by a start that fits the unwidened funnels
/// (docs/funnel-feedback.md §5c). A planned start (factor F′ < 1) must also meet its plan's
/// conditions ([`RunVerdict::with_initial`]).
pub fn start_fits(initial: &serde_json::Value) -> bool {
    initial["holds"].as_bool() == Some(true)
        && initial["factor"].as_f64().unwrap_or(f64::NAN) <= 1.0
}

/// Whether a run whose law left `certificate` is refused by claim (I) whatever the plant: its
/// first sample was widened or did not fit ([`start_fits`] false). [`RunVerdict::with_initial`]
/// then sets (I) false, and (I) is the first claim that can fail ([`INITIAL_CLAIM`]), so the
/// verdict is "not covered, refused by (I)" without the plant's coverage; the falsification
/// sweep skips that estimate for such draws (`docs/robustness.md` §6, "Throughput").
pub fn refused_at_the_start(certificate: Option<&serde_json::Value>) -> bool {
    certificate
        .and_then(|c| c.get("initial"))
        .is_some_and(|i| !start_fits(i))
}

impl RunVerdict {
    /// The verdict from the plant's coverage and the run's own hypotheses (`estimates`).
    pub fn of(scenario: &Scenario, plant: &PlantCoverage, estimates: RunEstimates<'_>) -> Self {
        let RunEstimates {
            sampled,
            noise_level,
            jump_level,
            lower_level_drift,
            with_feedforward,
            bias,
        } = estimates;
        let c = &scenario.control;
        let p = &scenario.plant;
        let mut claims = vec![
            Claim {
                hypothesis: "(F) exponential funnel",
                standing: Standing::Proven,
                holds: true,
                detail: "checked by scenario validation".into(),
            },
            Claim {
                hypothesis: "(C) level lemma C0-C2",
                standing: Standing::Checked,
                holds: true,
                detail: "setup refuses otherwise; C2 on a grid with margin 0.05 w".into(),
            },
            Claim {
                hypothesis: INITIAL_CLAIM,
                standing: Standing::Checked,
                holds: true,
                detail: "made true at the first sample by the start widening \
                         (certificate.initial)"
                    .into(),
            },
        ];
        let plant_claim = |h: &'static str, holds: bool, detail: String| Claim {
            hypothesis: h,
            standing: Standing::Estimated,
            holds,
            detail,
        };
        claims.push(plant_claim(
            "(H1) zero dynamics",
            plant.worst_zero <= -plant.stable_margin,
            format!(
                "largest real part {:+.2} 1/s of the zeros inside the band {:.0} 1/s (needs <= \
                 -{:.2}); zeros beyond the band are not judged",
                plant.worst_zero, plant.band, plant.stable_margin
            ),
        ));
        claims.push(plant_claim(
            "(H2) high-frequency gain",
            plant.gain_ratio >= funnelrt_controller::funnel::coverage::GAIN_RATIO_MARGIN,
            format!("ratio {:.3}", plant.gain_ratio),
        ));
        claims.push(plant_claim(
            "(H2') coupling of the top levels",
            plant.coupling.dominance >= DOMINANCE_MARGIN,
            format!(
                "row dominance {:.3} of D G_true G^-1 D^-1 (needs >= {DOMINANCE_MARGIN}; diagonal \
                 {:.3} ... {:.3}, off-diagonal row sum <= {:.3}): the box of the top levels is \
                 invariant only for a row-dominant coupling",
                plant.coupling.dominance,
                plant.coupling.diagonal[0],
                plant.coupling.diagonal[1],
                plant.coupling.off_diagonal
            ),
        ));
        claims.push(plant_claim(
            "(H3) top-level drift",
            plant.top_drift <= plant.drift_limit,
            format!(
                "{:.3} of {:.3} at the reference state",
                plant.top_drift, plant.drift_limit
            ),
        ));
        claims.push(plant_claim(
            "(H4) residual floor",
            plant.residual_floor <= funnelrt_controller::funnel::coverage::FLOOR_SHARE,
            format!(
                "{:.3} of the funnel at the reference state, disturbances on every coordinate \
                 included",
                plant.residual_floor
            ),
        ));
        claims.push(plant_claim(
            "(H5) disturbance steps",
            jump_level <= 1.0 - TOP_LEVEL_RANGE,
            format!(
                "jump of the top level before the observer follows {jump_level:.3} (needs <= \
                 {:.2}); steps on actuated coordinates do not enter the momentum",
                1.0 - TOP_LEVEL_RANGE
            ),
        ));
        claims.push(Claim {
            hypothesis: "(S) control rate",
            standing: Standing::Checked,
            holds: sampled.covered(),
            detail: format!(
                "rate {} Hz, lowest admissible {:.1} Hz",
                sampled.rate_hz, sampled.lowest_admissible_rate_hz
            ),
        });
        claims.push(sampled_top_level_claim(
            plant,
            sampled,
            lower_level_drift,
            with_feedforward,
        ));
        let biases = plant
            .biases
            .iter()
            .map(|b| format!("{b}"))
            .collect::<Vec<_>>()
            .join(", ");
        claims.push(Claim {
            hypothesis: "(B) adaptive bias",
            standing: Standing::Checked,
            holds: match (&c.adaptive_bias, bias) {
                (None, _) => true,
                (Some(_), Some((_, radius))) => radius <= 1.0 + RADIUS_TOLERANCE,
                (Some(_), None) => false,
            },
            detail: match (&c.adaptive_bias, bias) {
                (None, _) => "off".into(),
                (Some(_), Some((range, radius))) => format!(
                    "on: funnels sized for every b in [0, {}] with |b'| <= {:.4} 1/s (interval \
                     bounds |p| >= {:.1}, R <= {:.3}; unbiased {:.1}, {:.3}): certified radius \
                     of y {radius:.4} (needs <= 1); (H1)-(H4) and (S) at b = {biases} in their \
                     claims; the rates b'' and b''' in the top level's rate are not bounded \
                     (docs/funnel-feedback.md 3b)",
                    range.max,
                    range.rate,
                    range.p_min,
                    range.recovery,
                    range.unbiased[0],
                    range.unbiased[1]
                ),
                (Some(_), None) => "on, but the law was sized without its range".into(),
            },
        });
        claims.push(Claim {
            hypothesis: "(N) velocity noise",
            standing: Standing::Estimated,
            holds: noise_level.is_some_and(|l| l <= NOISE_SHARE * (1.0 - TOP_LEVEL_RANGE)),
            detail: match noise_level {
                Some(l) => format!(
                    "v_std = {:e}: three sigma on the top level {l:.3} (needs <= {:.2})",
                    p.noise.v_std,
                    NOISE_SHARE * (1.0 - TOP_LEVEL_RANGE)
                ),
                None => format!(
                    "v_std = {:e} without the observer's third stage: not estimated",
                    p.noise.v_std
                ),
            },
        });
        claims.push(Claim {
            hypothesis: "(D) no input delay, no input limit",
            standing: Standing::Checked,
            holds: p.delay_samples == 0 && p.input_limit.is_none(),
            detail: format!(
                "delay_samples = {}, input_limit = {:?} (the theorem has neither)",
                p.delay_samples, p.input_limit
            ),
        });
        Self {
            covered: plant.covered && claims.iter().all(|c| c.holds),
            claims,
            authority: Some(AuthorityBudget {
                plant: plant.clone(),
                funnel: scenario.funnel,
                sampled: sampled.clone(),
                with_feedforward,
            }),
        }
    }

    /// The verdict with the first sample's check of (I) from a run's certificate (its
    /// `initial`): covered only where the start fits the unwidened level funnels (factor 1);
    /// a widened start keeps every level but bounds the output error by the widened radius
    /// only, and a start the widening could not fit is not covered either.
    pub fn with_initial(mut self, certificate: Option<&serde_json::Value>) -> Self {
        let initial = certificate.and_then(|c| c.get("initial"));
        let mut authority = None;
        let budget = &self.authority;
        if let Some(claim) = self
            .claims
            .iter_mut()
            .find(|c| c.hypothesis.starts_with("(I)"))
        {
            match initial {
                Some(i) => {
                    let factor = i["factor"].as_f64().unwrap_or(f64::NAN);
                    let share = i["worst_share"].as_f64().unwrap_or(f64::NAN);
                    let fits = i["holds"].as_bool() == Some(true);
                    claim.holds = start_fits(i);
                    let plan = &i["plan"];
                    claim.detail = if plan.is_object() {
                        // A planned start (§5d): the chains on F′ ρ_y, the plan's offset within
                        // PLAN_FILL of the rest, its drift on the top levels in claim (A).
                        let envelope = plan["envelope_share"].as_f64().unwrap_or(f64::NAN);
                        let input = plan["demanded_input"].as_f64().unwrap_or(f64::NAN);
                        let growth = plan["growth_share"].as_f64().unwrap_or(f64::NAN);
                        // The chains run on F′ ρ_y: a drift in level units is 1/F′ larger,
                        // so the sampled criterion's drift term asks a rate 1/F′ higher
                        // (docs/funnel-feedback.md §5d, "the rate of a planned start";
                        // estimated: found by the falsification, two ff+fb draws at 125 and
                        // 160 Hz covered and failed without it).
                        let sampled = certificate.map(|c| &c["sampled"]);
                        let rate = sampled.and_then(|s| s["rate_hz"].as_f64());
                        let lowest = sampled.and_then(|s| s["lowest_admissible_rate_hz"].as_f64());
                        let needed_rate = lowest.unwrap_or(f64::NAN) / factor;
                        let fast_enough = rate.unwrap_or(f64::NAN) >= needed_rate;
                        // The plan's input is reported only: claim (A) bounds its effect.
                        let feasible = envelope <= PLAN_FILL && growth <= 1.0;
                        claim.holds = claim.holds && feasible && fast_enough;
                        authority = Some(authority_claim(budget.as_ref(), i, plan));
                        format!(
                            "first sample: planned start, law's share F' {factor:.2} of the \
                             prescribed funnel, plan {:.3} s filling {envelope:.3} of the rest \
                             (needs <= {PLAN_FILL}), input {input:.3} (bounded through claim (A)), \
                             growth {growth:.3} of c (needs <= 1), largest level share {share:.3}, \
                             rate {:.1} Hz (needs >= the lowest admissible / F' = {needed_rate:.1} Hz)",
                            plan["duration"].as_f64().unwrap_or(f64::NAN),
                            rate.unwrap_or(f64::NAN)
                        )
                    } else if fits && factor > 1.0 {
                        format!(
                            "first sample: the levels fit only with the widening {factor:.3}, \
                             which bounds the output error by {factor:.3} rho_y at t0, not by \
                             the prescribed funnel (largest level share {share:.3})"
                        )
                    } else {
                        format!(
                            "first sample: widening {factor:.3}, largest level share {share:.3}"
                        )
                    };
                }
                None => claim.detail = "checked by the law at its first sample".into(),
            }
        }
        self.claims.extend(authority);
        self.covered = self.covered && self.claims.iter().all(|c| c.holds);
        self
    }

    /// One line for the terminal.
    pub fn describe(&self) -> String {
        let failing: Vec<String> = self
            .claims
            .iter()
            .filter(|c| !c.holds)
            .map(|c| format!("{} {}", c.hypothesis, c.detail))
            .collect();
        if self.covered {
            "run covered by the guarantee (every claim of certificate.run holds)".into()
        } else {
            format!("run NOT covered by the guarantee: {}", failing.join("; "))
        }
    }
}

/// The authority claim (A) of a planned start (`docs/funnel-feedback.md` §5d): the sampled
/// top levels' box of (S′) (§10, T3) on the law's radius ρ̃, with the drift of (S′) rescaled
/// onto ρ̃ (drift(t) ρ_y/ρ̃ at each reference row) plus the plan's own drift (`plan.top_drift`,
/// computed by the law at the plan's check points); it holds when the box stays within the
/// linear point e*, as (S′) requires. Estimated, as (S′) is (its drift is (H3)'s estimate at the
/// reference state). `budget`: setup's side; `initial` and `plan`: the certificate's `initial`
/// and its `plan`.
fn authority_claim(
    budget: Option<&AuthorityBudget>,
    initial: &serde_json::Value,
    plan: &serde_json::Value,
) -> Claim {
    let get = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    let (t0, extra, decay) = (
        get(initial, "t0"),
        get(initial, "extra"),
        get(initial, "decay"),
    );
    let (own, end) = (get(plan, "top_drift"), t0 + get(plan, "duration"));
    let (holds, figures) = match budget {
        Some(b) => {
            // ρ̃ = ρ_y + extra e^{−c (t − t0)} with extra = −(1 − F′) ρ_y(t0) < 0.
            let ratio = |t: f64| {
                let t = t.max(t0);
                let rho = b.funnel.radius(t);
                rho / (rho + extra * (-decay * (t - t0)).exp())
            };
            let drift = b
                .plant
                .planned_start_drift(b.with_feedforward, ratio, own, end);
            let top = TopLevelGain::new(b.sampled.linear_point);
            let boxed = sampled_box(
                b.sampled.product,
                b.sampled.least_gain_share,
                &b.plant.coupling,
                drift,
                &top,
            );
            match boxed {
                Some(x) => (
                    x.level <= b.sampled.linear_point,
                    format!(
                        "|e_top| <= {:.4} on the law's radius (needs <= e* = {:.3}), from the \
                         drift {drift:.3} k: the plan's own {own:.3} k plus (S')'s drift \
                         rescaled onto the law's radius",
                        x.level, b.sampled.linear_point
                    ),
                ),
                None => (
                    false,
                    format!(
                        "no box below 1 for the drift {drift:.3} k (the plan's own {own:.3} k \
                         plus (S')'s drift rescaled onto the law's radius)"
                    ),
                ),
            }
        }
        None => (false, "no setup estimate".into()),
    };
    Claim {
        hypothesis: "(A) authority of the planned start",
        standing: Standing::Estimated,
        holds,
        detail: figures,
    }
}

/// Claim (S′): the box the sampled top levels keep per sample (`docs/funnel-feedback.md` §10,
/// step T3), derived from (H3)'s drift (fb: the drift without the feedforward) and (H2′)'s
/// coupling at the run's rate and linear point e*; it holds when the box is within e* (the
/// top levels stay where the implemented gain is the barrier's A, the premise of the sampled
/// criterion of §6; the box is below 1 between samples too, the lemma's premise).
/// Estimated: the drift is (H3)'s estimate at the reference state, and the lemma's worst case of
/// the lower levels' share (in the detail) is not within the authority, so it does not bound it.
fn sampled_top_level_claim(
    plant: &PlantCoverage,
    sampled: &SampledCriterion,
    lower_level_drift: [f64; 2],
    with_feedforward: bool,
) -> Claim {
    let drift = if with_feedforward {
        plant.relative_drift
    } else {
        plant.relative_feedback_drift
    };
    let top = TopLevelGain::new(sampled.linear_point);
    let boxed = sampled_box(
        sampled.product,
        sampled.least_gain_share,
        &plant.coupling,
        drift,
        &top,
    );
    let lowest = lowest_rate_for_box(
        sampled.product * sampled.rate_hz,
        sampled.least_gain_share,
        &plant.coupling,
        drift,
        None,
        sampled.contraction_limit,
    );
    let mut unit = ControlStatus::OK;
    let authority = plant.coupling.dominance * top.scaled(1.0, &mut unit);
    let lemma = format!(
        "the lemma's worst case of the lower levels' drift {:.3e} (chi) / {:.3} (c) of the \
         authority delta A_top(1) = {authority:.2} is not used: the drift is (H3)'s estimate",
        lower_level_drift[0], lower_level_drift[1]
    );
    let rate = match lowest {
        Some(r) => format!("lowest rate for a box within e*: {r:.1} Hz"),
        None => "no rate keeps a box within e*".into(),
    };
    let (holds, figures) = match boxed {
        Some(b) => (
            b.level <= sampled.linear_point,
            format!(
                "|e_top| <= {:.4} at and between samples (the derived e_top; needs <= e* = {:.3}; \
                 (S) assumes {:.3}), from the drift {drift:.3} k",
                b.level, sampled.linear_point, sampled.needed_level
            ),
        ),
        None => (
            false,
            format!("no box below 1 for the drift {drift:.3} k and this coupling"),
        ),
    };
    Claim {
        hypothesis: "(S') sampled top level stays within e_top",
        standing: Standing::Estimated,
        holds,
        detail: format!("{figures}; {rate}; {lemma}"),
    }
}

/// The verdict for the run of `scenario` with or without the feedforward: the plant's coverage
/// and the run's own hypotheses; `None` for a minimum-phase law.
pub fn run_verdict(
    scenario: &Scenario,
    table: &FeedforwardTable,
    plant: &PlantCoverage,
    with_feedforward: bool,
) -> Result<RunVerdict, CoverageError> {
    Ok(with_system!(&scenario.system, Mdl, |model, _, _| {
        run_verdict_of::<_, { Mdl::N }, { Mdl::L }, { Mdl::M }>(
            &NominalLaw::new::<{ Mdl::L }>(scenario, model, table)?,
            scenario,
            plant,
            with_feedforward,
        )
    }))
}

/// [`run_verdict`] with the nominal side `law` already built for `scenario`'s model, funnel,
/// control settings and rate (only the plant section of `scenario` may differ from the one
/// `law` was built for: its disturbances, noise and limits are read here). `funnelrt sweep
/// --falsify` builds `law` once per rate and calls this per draw.
pub fn run_verdict_of<Mo, const N: usize, const L: usize, const M: usize>(
    law: &NominalLaw<'_, Mo, N, M>,
    scenario: &Scenario,
    plant: &PlantCoverage,
    with_feedforward: bool,
) -> RunVerdict
where
    Mo: funnelrt_shared::model::Model<N, L, M>,
{
    let rate = scenario.control.rate_hz;
    let sampled = law.sampled(rate, with_feedforward);
    let lower = law.lower_level_drift(sampled.needed_level);
    RunVerdict::of(
        scenario,
        plant,
        RunEstimates {
            sampled: &sampled,
            noise_level: law
                .velocity_noise_level::<L>(scenario.plant.noise.v_std, rate)
                .map(|l| 3.0 * l),
            jump_level: law.disturbance_jump_level_under(&scenario.plant.disturbances),
            lower_level_drift: lower,
            with_feedforward,
            bias: law.bias_certificate(),
        },
    )
}

/// Puts `verdict` into the summary's certificate (key `run`).
pub fn attach_verdict(summary: &mut Summary, verdict: &RunVerdict) {
    let value = serde_json::to_value(verdict).expect("plain data serializes");
    match summary.certificate.as_mut() {
        Some(serde_json::Value::Object(map)) => {
            map.insert("run".into(), value);
            map.insert("covered".into(), serde_json::Value::Bool(verdict.covered));
        }
        _ => summary.certificate = Some(serde_json::json!({ "run": value })),
    }
}

/// The certificate of the minimum-phase law (`docs/mechanisms.md`, "The minimum-phase law's
/// certificate"): its hypotheses along the feedforward table's reference states, each with how
/// it is established. `covered` only when every claim holds.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct MinimumPhaseVerdict {
    /// Every claim holds.
    pub covered: bool,
    /// The claims.
    pub claims: Vec<Claim>,
}

impl MinimumPhaseVerdict {
    /// One line for the terminal.
    pub fn describe(&self) -> String {
        let claims: Vec<String> = self
            .claims
            .iter()
            .map(|c| {
                let standing = match c.standing {
                    Standing::Proven => "proven",
                    Standing::Checked => "checked",
                    Standing::Estimated => "estimated",
                };
                let holds = if c.holds { "holds" } else { "FAILS" };
                format!("{} {holds} ({standing}): {}", c.hypothesis, c.detail)
            })
            .collect();
        let verdict = if self.covered {
            "covered"
        } else {
            "NOT covered"
        };
        format!(
            "minimum-phase certificate: run {verdict}; {}",
            claims.join("; ")
        )
    }
}

/// The minimum-phase law's certificate for `scenario` along `table`'s reference states;
/// `None` for the non-minimum-phase law (its certificate is [`run_verdict`]).
pub fn minimum_phase_verdict(
    scenario: &Scenario,
    table: &FeedforwardTable,
) -> Option<MinimumPhaseVerdict> {
    if scenario.control.law != FeedbackLaw::MinimumPhase {
        return None;
    }
    with_system!(&scenario.system, Mdl, |model, plant, _| {
        minimum_phase_verdict_of::<_, { Mdl::N }, { Mdl::L }, { Mdl::M }>(
            scenario, model, plant, table,
        )
    })
}

/// [`frozen_time_eigenvalue`] of `model` at each of `rows`, with its time.
fn frozen_eigenvalues<Mo, const N: usize, const L: usize, const M: usize>(
    model: &Mo,
    rows: &[TableSample<N, M, 2>],
) -> Vec<(f64, f64)>
where
    Mo: funnelrt_shared::model::Model<N, L, M> + InternalModel<N>,
{
    let zd = ZeroDynamics::new(model, model.internal_coordinates());
    rows.iter()
        .map(|s| (s.t, frozen_time_eigenvalue(model, &zd, s)))
        .collect()
}

/// [`minimum_phase_verdict`] for one model: the nominal `model`'s internal dynamics and
/// high-frequency gain S = h' W on the table's reference states (checked), the true `plant`'s
/// there (estimated: the plant's own states differ from the nominal reference by the run's
/// error), the funnel (proven) and the run's delay and input limit (checked).
fn minimum_phase_verdict_of<Mo, const N: usize, const L: usize, const M: usize>(
    scenario: &Scenario,
    model: &Mo,
    plant: &Mo,
    table: &FeedforwardTable,
) -> Option<MinimumPhaseVerdict>
where
    Mo: funnelrt_shared::model::Model<N, L, M> + InternalModel<N>,
{
    table.check_dimensions::<N, M, 2>().ok()?;
    let rows: Vec<TableSample<N, M, 2>> = (0..table.len())
        .map(|i| table.sample::<N, M, 2>(i))
        .collect();
    let worst = |values: Vec<(f64, f64)>| {
        values.into_iter().fold(
            (f64::NAN, f64::NEG_INFINITY),
            |a, b| if b.1 > a.1 { b } else { a },
        )
    };
    let zero_claim = |h: &'static str, standing, (t, sigma): (f64, f64)| Claim {
        hypothesis: h,
        standing,
        holds: sigma < 0.0,
        detail: format!(
            "largest real part of the frozen-time eigenvalues of the internal dynamics along \
             the reference {sigma:+.3} 1/s (at t = {t:.3} s; needs < 0)"
        ),
    };
    let decoupled = scenario.control.decouple;
    // Per row: the nominal S's figure (decoupled: its condition number; else the smallest
    // eigenvalue of its symmetric part) and the true plant's gain as the law applies it
    // (decoupled: S_true S^-1, else S_true): the smallest eigenvalue of its symmetric part.
    let mut nominal_worst = (f64::NAN, if decoupled { 0.0 } else { f64::INFINITY });
    let mut true_worst = (f64::NAN, f64::INFINITY);
    for s in &rows {
        let zero = Vector::<N>::zeros();
        let (Ok(nom), Ok(tru)) = (
            AffineDynamics::evaluate(model, &s.q, &s.v, &zero),
            AffineDynamics::evaluate(plant, &s.q, &s.v, &zero),
        ) else {
            return None;
        };
        let least_sym = |g: &Matrix<M, M>| {
            let sym = (g + g.transpose()) * 0.5;
            nalgebra::DMatrix::from_fn(M, M, |r, c| sym[(r, c)])
                .symmetric_eigenvalues()
                .min()
        };
        let nominal = if decoupled {
            condition_number(&nom.gain)
        } else {
            least_sym(&nom.gain)
        };
        let worse = nominal.is_nan()
            || if decoupled {
                nominal > nominal_worst.1
            } else {
                nominal < nominal_worst.1
            };
        if worse {
            nominal_worst = (s.t, nominal);
        }
        let applied = if decoupled {
            funnelrt_shared::model::linalg::solve(&nom.gain.transpose(), &tru.gain.transpose())
                .map(|x| x.transpose())
                .unwrap_or(Matrix::<M, M>::from_element(f64::NAN))
        } else {
            tru.gain
        };
        let least = least_sym(&applied);
        if least.is_nan() || least < true_worst.1 {
            true_worst = (s.t, least);
        }
    }
    let gain_claim = if decoupled {
        Claim {
            hypothesis: "(S) decoupling matrix invertible",
            standing: Standing::Checked,
            holds: nominal_worst.1 < MAX_DECOUPLING_CONDITION,
            detail: format!(
                "largest condition number of the nominal S = h' W along the reference {:.3e} \
                 (at t = {:.3} s; needs < {MAX_DECOUPLING_CONDITION:.0e})",
                nominal_worst.1, nominal_worst.0
            ),
        }
    } else {
        Claim {
            hypothesis: "(S) high-frequency gain positive definite",
            standing: Standing::Checked,
            holds: nominal_worst.1 > 0.0,
            detail: format!(
                "smallest eigenvalue of (S + S^T)/2 along the reference {:.4e} (at t = {:.3} s; \
                 needs > 0)",
                nominal_worst.1, nominal_worst.0
            ),
        }
    };
    let applied = if decoupled { "S_true S^-1" } else { "S_true" };
    let p = &scenario.plant;
    let claims = vec![
        Claim {
            hypothesis: "(F) exponential funnel",
            standing: Standing::Proven,
            holds: true,
            detail: "checked by scenario validation".into(),
        },
        zero_claim(
            "(Z) stable internal dynamics, nominal",
            Standing::Checked,
            worst(frozen_eigenvalues(model, &rows)),
        ),
        zero_claim(
            "(Z') stable internal dynamics, true plant",
            Standing::Estimated,
            worst(frozen_eigenvalues(plant, &rows)),
        ),
        gain_claim,
        Claim {
            hypothesis: "(S') the true plant's gain as applied",
            standing: Standing::Estimated,
            holds: true_worst.1 > 0.0,
            detail: format!(
                "smallest eigenvalue of the symmetric part of {applied} along the reference \
                 {:.4} (at t = {:.3} s; needs > 0)",
                true_worst.1, true_worst.0
            ),
        },
        Claim {
            hypothesis: "(D) no input delay, no input limit",
            standing: Standing::Checked,
            holds: p.delay_samples == 0 && p.input_limit.is_none(),
            detail: format!(
                "delay_samples = {}, input_limit = {:?}",
                p.delay_samples, p.input_limit
            ),
        },
    ];
    Some(MinimumPhaseVerdict {
        covered: claims.iter().all(|c| c.holds),
        claims,
    })
}

/// The certificate of a funnel law's run, as `funnelrt simulate` and `funnelrt run` print it
/// (on stderr, after `prefix`) and record it in `summary`: the minimum-phase law's
/// `minimum_phase` verdict, or, with the plant `coverage` (non-minimum-phase law), the coverage
/// and the run verdict along `table` (with the first sample's check of (I) from the law's
/// certificate already in the summary).
pub fn certify(
    scenario: &Scenario,
    table: &FeedforwardTable,
    (coverage, minimum_phase): (Option<&PlantCoverage>, Option<&MinimumPhaseVerdict>),
    with_feedforward: bool,
    summary: &mut Summary,
    prefix: &str,
) {
    if let Some(verdict) = minimum_phase {
        eprintln!("{prefix}: {}", verdict.describe());
        attach_minimum_phase(summary, verdict);
    }
    if let Some(coverage) = coverage {
        attach(summary, coverage);
        match run_verdict(scenario, table, coverage, with_feedforward) {
            Ok(verdict) => {
                let verdict = verdict.with_initial(summary.certificate.as_ref());
                eprintln!("{prefix}: {}", verdict.describe());
                attach_verdict(summary, &verdict);
            }
            Err(e) => eprintln!("{prefix}: run coverage not estimated: {e}"),
        }
    }
}

/// Puts the minimum-phase certificate into the summary's certificate (key `minimum_phase`,
/// and its verdict as `covered`), creating the certificate object when the law reported none.
pub fn attach_minimum_phase(summary: &mut Summary, verdict: &MinimumPhaseVerdict) {
    let value = serde_json::to_value(verdict).expect("plain data serializes");
    let certificate = summary
        .certificate
        .get_or_insert_with(|| serde_json::json!({}));
    if let Some(map) = certificate.as_object_mut() {
        map.insert("minimum_phase".into(), value);
        map.insert("covered".into(), verdict.covered.into());
    }
}
