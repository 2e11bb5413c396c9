//! Scenario files (`scenarios/*.toml`): which model, its nominal parameters (what the controller
//! and the feedforward believe), the plant's deviations from them, the reference, the funnel and
//! the control rate.
//!
//! Loading validates everything once, at setup; an error names the file, the field and what is
//! allowed. See `scenarios/README.md` for the format.

use std::path::{Path, PathBuf};

use glam::DVec2;
use serde::Deserialize;

use crate::funnel::ExponentialFunnel;
use crate::model::car::{Car, CarParams};
use crate::model::fivebar::{self, FiveBar, FiveBarParams};
pub use crate::model::system::System;
use crate::model::{Dimensions, Model, Vector};
use crate::param::{ParamError, check_nonnegative, check_positive};
pub use crate::plant_spec::{Disturbance, InitialState, MAX_DELAY_SAMPLES, NoiseSpec, PlantSpec};
use crate::reference::Reference;
pub use crate::scenario_error::ScenarioError;

/// The models a scenario can name in its `model` field.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ModelKind {
    /// Benchmark A, the mass on a car.
    Car,
    /// Benchmark B, the five-bar carrying an elastic tool.
    Fivebar,
    /// A mechanism file (MJCF), the path as written (relative to the scenario file).
    File(String),
}

/// From a string only, so that a table or a number in `model` is reported as "expected a
/// string, one of `car`, `fivebar` or a mechanism file `PATH.xml`" (serde's derived enum
/// accepts a one-key table and then says "wanted exactly 1 element, more than 1 element").
impl<'de> Deserialize<'de> for ModelKind {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Name;
        impl serde::de::Visitor<'_> for Name {
            type Value = ModelKind;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str(
                    "a string, one of `car`, `fivebar` or a mechanism file `PATH.xml` (relative \
                     to the scenario file)",
                )
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<ModelKind, E> {
                match v {
                    "car" => Ok(ModelKind::Car),
                    "fivebar" => Ok(ModelKind::Fivebar),
                    path if path.ends_with(".xml") => Ok(ModelKind::File(path.to_string())),
                    other => Err(E::invalid_value(serde::de::Unexpected::Str(other), &self)),
                }
            }
        }
        d.deserialize_str(Name)
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: String,
    #[serde(default)]
    description: String,
    model: ModelKind,
    horizon: [f64; 2],
    #[serde(default)]
    params: toml::Table,
    rest: Option<RawRest>,
    reference: RawReference,
    funnel: ExponentialFunnel,
    #[serde(default)]
    control: ControlSpec,
    #[serde(default)]
    plant: RawPlant,
    sweep: Option<crate::sweep::RawSweep>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRest {
    /// The five-bar's rest end point P0 (m).
    end_point: Option<[f64; 2]>,
    /// The five-bar's rest tool angle (rad).
    tool_angle: Option<f64>,
    /// A mechanism file's rest configuration, one coordinate per joint (rad or m).
    q: Option<Vec<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "kebab-case")]
enum RawReference {
    Cosine {
        amplitude: Vec<f64>,
        omega: f64,
        offset: Option<Vec<f64>>,
    },
    RestToRest {
        displacement: Vec<f64>,
        t_start: f64,
        t_end: f64,
    },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPlant {
    #[serde(default)]
    params: toml::Table,
    #[serde(default)]
    initial: InitialState,
    #[serde(default)]
    disturbance: Vec<Disturbance>,
    #[serde(default)]
    noise: NoiseSpec,
    #[serde(default = "default_substeps")]
    substeps: u32,
    #[serde(default)]
    delay_samples: u32,
    input_limit: Option<f64>,
}

fn default_substeps() -> u32 {
    1
}

/// A file without `[plant]`: the plant is the nominal model, from rest, with the defaults of
/// every field (a derived `Default` would give 0 substeps, which the checks refuse).
impl Default for RawPlant {
    fn default() -> Self {
        Self {
            params: toml::Table::new(),
            initial: InitialState::default(),
            disturbance: Vec::new(),
            noise: NoiseSpec::default(),
            substeps: default_substeps(),
            delay_samples: 0,
            input_limit: None,
        }
    }
}

/// Which funnel law the `fb` and `ff+fb` controllers run (`docs/funnel-feedback.md`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FeedbackLaw {
    /// The relative-degree-2 funnel law on y itself (`docs/method.md` §5, funnel feedback);
    /// needs stable internal dynamics (A1).
    #[default]
    MinimumPhase,
    /// The law on the new output built from the unstable internal coordinate (A2, B).
    NonMinimumPhase,
}

impl FeedbackLaw {
    /// The name a scenario file gives the law (`[control] law`).
    pub fn name(self) -> &'static str {
        match self {
            Self::MinimumPhase => "minimum-phase",
            Self::NonMinimumPhase => "non-minimum-phase",
        }
    }
}

/// Control settings shared by every controller.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlSpec {
    /// Sampling rate of the controller (Hz), the input is held between samples. Default 1000.
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// Gain k (dimensionless) of the top level of the funnel law: u_fb = −k α(‖w‖²) w for the
    /// minimum-phase law, the scaled gain of `docs/funnel-feedback.md` §4 for the
    /// non-minimum-phase law. Default 1.
    #[serde(default = "default_gain")]
    pub gain: f64,
    /// Which funnel law `fb` and `ff+fb` run. Default `minimum-phase`.
    #[serde(default)]
    pub law: FeedbackLaw,
    /// Whether the minimum-phase law decouples its input through the nominal high-frequency
    /// gain S(q) = h'(q) W(q): u_fb = −k α(‖w‖²) S(q)⁻¹ w, for MIMO outputs whose S has no
    /// positive definite symmetric part (`docs/funnel-feedback.md` §2). Default false.
    #[serde(default)]
    pub decouple: bool,
    /// Time scale ω of the non-minimum-phase chain (1/s): the derivative of order j of the new
    /// output enters its funnel variable divided by ωʲ. Default 1.
    #[serde(default = "default_time_scale")]
    pub time_scale: f64,
    /// Saturation of the funnel gain α(s) = 1/(1 − s) (dimensionless, > 1): at or beyond the
    /// funnel boundary the law uses this value and reports `GAIN_SATURATED`. Default 1000.
    #[serde(default = "default_alpha_max")]
    pub alpha_max: f64,
    /// Bound ē0 in (0, 1) on the level-0 variables of the non-minimum-phase chains: the new
    /// outputs' funnels are sized so that y stays in its funnel while |e0| ≤ ē0, and setup
    /// proves |e0| ≤ ē0 by the level lemma (`docs/funnel-feedback.md` §5a), refusing a value
    /// whose condition C0 fails. Default: the smallest bound the lemma gives for the funnel
    /// and `time_scale`.
    #[serde(default)]
    pub level0_bound: Option<f64>,
    /// Share σ in (0, 1] of the original output's funnel radius given to the new output χ
    /// (the other M − 1 new outputs share √(1 − σ²)); ignored when M = 1, where χ is the only
    /// new output. Default 1/√M (equal shares).
    #[serde(default)]
    pub chi_share: Option<f64>,
    /// Time constant of the rate observer of the output's velocity (its acceleration) and of the
    /// momentum observer's first stage in the non-minimum-phase law (s). Default 0.003.
    #[serde(default = "default_rate_time_constant")]
    pub rate_time_constant: f64,
    /// Time constant of the low-pass stage that extracts the momentum residual, the part of the
    /// unactuated momentum's rate the nominal model does not explain (s). Default 0.05.
    #[serde(default = "default_residual_time_constant")]
    pub residual_time_constant: f64,
    /// Time constant of the momentum observer's third stage, a low-pass after the residual's
    /// (s, ≥ 0): level 2 of the law then reads the rate of that stage, through which the
    /// measured momentum's noise (velocity noise) reaches the top level low-passed twice
    /// instead of once (`docs/funnel-feedback.md` §4). 0 = no third stage. Default 0.
    #[serde(default)]
    pub smoothing_time_constant: f64,
    /// Whether level 2 of the non-minimum-phase law takes the momentum residual into the
    /// accelerations it differentiates along: the direction the rate observer does not see
    /// (the unactuated momentum's) gets the estimate r̂ instead of the nominal model's zero, so
    /// that level 2 is the rate of level 1 on the true plant too, up to the observer's lag
    /// (`docs/funnel-feedback.md` §4). Default false (the nominal model's accelerations).
    #[serde(default)]
    pub residual_acceleration: bool,
    /// Time constant of the complementary filter of the tip sensor in the non-minimum-phase
    /// law: the sensor's noise is low-passed with it, the motion the nominal kinematics h'(q) v
    /// explain passes without lag (s). Default 0.02.
    #[serde(default = "default_sensor_time_constant")]
    pub sensor_time_constant: f64,
    /// Exponent β in [0, 1] by which the non-minimum-phase law's top-level gain follows the
    /// funnel: k(t) = k (ε∞/ρ(t))^β, so that while the funnel is still wide the chains correct
    /// an error gently instead of at the full gain k (`docs/funnel-feedback.md` §4, item 5).
    /// β = 1 is the classical funnel gain ∝ ϕ; 0 (the default) keeps k at every time.
    #[serde(default)]
    pub funnel_gain_exponent: f64,
    /// Bias b of the non-minimum-phase law's new output (dimensionless, 0 ≤ b < 1): the δy
    /// weight k gets b (pᵀd̂) d̂ along the direction d̂ the zero dynamics leave free, which moves
    /// the fast zero that a model error puts into the new output to the left half plane over a
    /// range of true plants, at the price of a smaller p (`docs/funnel-feedback.md` §3b, with
    /// the measured trade-off on B). Setup refuses b λ ≥ 1 (λ the rate of the unstable mode).
    /// Default 0: the design of §3.
    #[serde(default)]
    pub new_output_bias: f64,
    /// The bias that follows the plant (`[control.adaptive_bias]`, `docs/funnel-feedback.md`
    /// §3b): an online estimate of the δy′ coefficient a model error puts into the new
    /// output's rate, and a bias of the new output by it. Absent (the default): off.
    #[serde(default)]
    pub adaptive_bias: Option<AdaptiveBiasSpec>,
    /// Weights of the `ff+lqr` baseline (`[control.lqr]`, `docs/lqr.md`).
    #[serde(default)]
    pub lqr: LqrWeights,
    /// Whether the law is told the actuator limit `[plant] input_limit`: it then clamps its
    /// command to it, reports `INPUT_SATURATED` and (`ff+lqr`) does not advance its integrator
    /// in a clamped step (`docs/robustness.md` §2). Without a limit it has no effect.
    /// Default true; false leaves the clamping to the plant alone.
    #[serde(default = "default_knows_input_limit")]
    pub knows_input_limit: bool,
}

/// The non-minimum-phase law's bias that follows the plant (`[control.adaptive_bias]`,
/// `docs/funnel-feedback.md` §3b): while the reference is at rest the law estimates w̃, the
/// δy′ coefficient of χ′ on the true plant along the free direction per unit of p, by a
/// normalized gradient on the momentum observer's residual, projected onto
/// [−estimate_bound, estimate_bound]; the bias b = clamp(target − w̃, 0, max) reaches the new
/// output through a critically damped second-order filter of bandwidth `bandwidth`.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveBiasSpec {
    /// Largest bias b_max (dimensionless, 0 < b_max < 1; setup refuses b_max λ ≥ 1).
    /// Default 0.04.
    #[serde(default = "default_bias_max")]
    pub max: f64,
    /// The w̃ the bias keeps at least (s, ≥ 0): the fast zero stays left of about −1/target.
    /// Default 0.01.
    #[serde(default = "default_bias_target")]
    pub target: f64,
    /// Adaptation gain of the normalized gradient (1/s, > 0). Default 20.
    #[serde(default = "default_bias_gain")]
    pub gain: f64,
    /// Time constant of the high-pass that removes slow parts of the residual (s, > 0).
    /// Default 0.1.
    #[serde(default = "default_bias_high_pass")]
    pub high_pass: f64,
    /// Bandwidth of the bias filter (1/s, > 0): |b′| ≤ bandwidth · max / e. Default 10.
    #[serde(default = "default_bias_bandwidth")]
    pub bandwidth: f64,
    /// Normalization of the gradient (squared unit of the regressor, > 0). Default 1.
    #[serde(default = "default_bias_normalization")]
    pub normalization: f64,
    /// The box of the estimate, [−bound, bound] (s, > 0). Default 0.1.
    #[serde(default = "default_bias_estimate_bound")]
    pub estimate_bound: f64,
    /// The reference counts as at rest (the estimate adapts) while |z_ref′| is below this
    /// (unit of the internal coordinate per s, > 0) and y_ref′ = 0. Default 1e-4.
    #[serde(default = "default_bias_rest_tolerance")]
    pub rest_tolerance: f64,
    /// Whether the funnels of the new outputs are sized for the bias's whole range
    /// (`docs/funnel-feedback.md` §3b): (5.1) with the smallest |p| and the largest recovery
    /// factor over b ∈ [0, max] and |b′| ≤ bandwidth · max / e, so that the certificate's (B)
    /// holds; narrower χ funnels. Default false: sized at b = 0, and (B) reports the radius of
    /// y the funnels certify over the range (not covered while it exceeds the funnel).
    #[serde(default)]
    pub size_for_range: bool,
}

fn default_bias_max() -> f64 {
    0.04
}
fn default_bias_target() -> f64 {
    0.01
}
fn default_bias_gain() -> f64 {
    20.0
}
fn default_bias_high_pass() -> f64 {
    0.1
}
fn default_bias_bandwidth() -> f64 {
    10.0
}
fn default_bias_normalization() -> f64 {
    1.0
}
fn default_bias_estimate_bound() -> f64 {
    0.1
}
fn default_bias_rest_tolerance() -> f64 {
    1e-4
}

impl AdaptiveBiasSpec {
    /// Checks every field; errors name the field relative to `[control.adaptive_bias]`.
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(self.max > 0.0 && self.max < 1.0) {
            return Err(ParamError::new("max", self.max, "0 < max < 1"));
        }
        check_nonnegative("target", self.target)?;
        check_positive("gain", self.gain)?;
        check_positive("high_pass", self.high_pass)?;
        check_positive("bandwidth", self.bandwidth)?;
        check_positive("normalization", self.normalization)?;
        check_positive("estimate_bound", self.estimate_bound)?;
        check_positive("rest_tolerance", self.rest_tolerance)
    }
}

/// Weights of the time-varying LQR of the `ff+lqr` baseline (`[control.lqr]`): the stage cost
/// is `w_y ‖h'(q_ref) δq‖² + w_q ‖δq‖² + w_v ‖δv‖² + w_i ‖ξ‖² + w_u ‖u_fb‖²` per control
/// period, δ the state error from the table's (q_ref, v_ref) in coordinates consistent with the
/// loop closure, ξ the integral of the measured output error (`docs/lqr.md`).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LqrWeights {
    /// w_y on the output error h'(q_ref) δq (1/m²), ≥ 0. Default 1e5 (the defaults were chosen
    /// on B-mismatch, `docs/lqr.md`).
    #[serde(default = "default_lqr_output")]
    pub output_weight: f64,
    /// w_q on every coordinate error (1/rad² or 1/m²), ≥ 0. Default 1.
    #[serde(default = "default_lqr_position")]
    pub position_weight: f64,
    /// w_v on every velocity error (1/(rad/s)² or 1/(m/s)²), ≥ 0. Default 0.01.
    #[serde(default = "default_lqr_velocity")]
    pub velocity_weight: f64,
    /// w_i on the integral of the output error ξ = ∫(y − y_ref) (1/(m·s)²), ≥ 0. Default 1e9.
    #[serde(default = "default_lqr_integral")]
    pub integral_weight: f64,
    /// w_u on the feedback input (1/(N·m)² or 1/N²), > 0. Default 1.
    #[serde(default = "default_lqr_input")]
    pub input_weight: f64,
}

fn default_lqr_output() -> f64 {
    1e5
}
fn default_lqr_position() -> f64 {
    1.0
}
fn default_lqr_velocity() -> f64 {
    0.01
}
fn default_lqr_integral() -> f64 {
    1e9
}
fn default_lqr_input() -> f64 {
    1.0
}

impl Default for LqrWeights {
    fn default() -> Self {
        Self {
            output_weight: default_lqr_output(),
            position_weight: default_lqr_position(),
            velocity_weight: default_lqr_velocity(),
            integral_weight: default_lqr_integral(),
            input_weight: default_lqr_input(),
        }
    }
}

impl LqrWeights {
    /// Checks every weight; errors name the field relative to `[control.lqr]`.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_nonnegative("output_weight", self.output_weight)?;
        check_nonnegative("position_weight", self.position_weight)?;
        check_nonnegative("velocity_weight", self.velocity_weight)?;
        check_nonnegative("integral_weight", self.integral_weight)?;
        check_positive("input_weight", self.input_weight)
    }
}

fn default_rate() -> f64 {
    1000.0
}
fn default_gain() -> f64 {
    1.0
}
fn default_time_scale() -> f64 {
    1.0
}
fn default_alpha_max() -> f64 {
    1000.0
}
fn default_rate_time_constant() -> f64 {
    0.003
}
fn default_residual_time_constant() -> f64 {
    0.05
}
fn default_sensor_time_constant() -> f64 {
    0.02
}
fn default_knows_input_limit() -> bool {
    true
}

impl Default for ControlSpec {
    fn default() -> Self {
        Self {
            rate_hz: default_rate(),
            gain: default_gain(),
            law: FeedbackLaw::default(),
            decouple: false,
            time_scale: default_time_scale(),
            alpha_max: default_alpha_max(),
            level0_bound: None,
            chi_share: None,
            rate_time_constant: default_rate_time_constant(),
            residual_time_constant: default_residual_time_constant(),
            smoothing_time_constant: 0.0,
            residual_acceleration: false,
            sensor_time_constant: default_sensor_time_constant(),
            funnel_gain_exponent: 0.0,
            new_output_bias: 0.0,
            adaptive_bias: None,
            lqr: LqrWeights::default(),
            knows_input_limit: default_knows_input_limit(),
        }
    }
}

impl ControlSpec {
    /// Checks the gain fields; errors name the field relative to `[control]`.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_positive("gain", self.gain)?;
        check_positive("time_scale", self.time_scale)?;
        check_positive("rate_time_constant", self.rate_time_constant)?;
        check_positive("residual_time_constant", self.residual_time_constant)?;
        check_nonnegative("smoothing_time_constant", self.smoothing_time_constant)?;
        check_positive("sensor_time_constant", self.sensor_time_constant)?;
        self.lqr.validate().map_err(|e| e.in_section("lqr"))?;
        if let Some(a) = &self.adaptive_bias {
            a.validate().map_err(|e| e.in_section("adaptive_bias"))?;
        }
        if !(self.alpha_max.is_finite() && self.alpha_max > 1.0) {
            return Err(ParamError::new(
                "alpha_max",
                self.alpha_max,
                "> 1 and finite",
            ));
        }
        if !(self.new_output_bias >= 0.0 && self.new_output_bias < 1.0) {
            return Err(ParamError::new(
                "new_output_bias",
                self.new_output_bias,
                "0 <= new_output_bias < 1",
            ));
        }
        if let Some(b) = self.level0_bound.filter(|b| !(*b > 0.0 && *b < 1.0)) {
            return Err(ParamError::new("level0_bound", b, "0 < level0_bound < 1"));
        }
        if let Some(s) = self.chi_share.filter(|s| !(*s > 0.0 && *s <= 1.0)) {
            return Err(ParamError::new("chi_share", s, "0 < chi_share <= 1"));
        }
        if !(0.0..=1.0).contains(&self.funnel_gain_exponent) {
            return Err(ParamError::new(
                "funnel_gain_exponent",
                self.funnel_gain_exponent,
                "0 <= funnel_gain_exponent <= 1",
            ));
        }
        Ok(())
    }
}

/// A validated scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// The file it was read from.
    pub path: PathBuf,
    /// Short name, e.g. `B-mismatch`.
    pub name: String,
    /// One-line description.
    pub description: String,
    /// Simulated interval [t0, t1] (s).
    pub horizon: [f64; 2],
    /// Models.
    pub system: System,
    /// Reference specification: start at the nominal rest output.
    reference: RawReferenceSpec,
    /// The funnel on ‖e‖.
    pub funnel: ExponentialFunnel,
    /// Control rate and gains.
    pub control: ControlSpec,
    /// Plant deviations.
    pub plant: PlantSpec,
    /// The ranges of `funnelrt sweep` (`[sweep]`, [`crate::sweep`]), if the file has them.
    pub sweep: Option<crate::sweep::SweepSpec>,
}

#[derive(Clone, Debug, PartialEq)]
enum RawReferenceSpec {
    Cosine {
        amplitude: Vec<f64>,
        omega: f64,
        offset: Option<Vec<f64>>,
    },
    RestToRest {
        displacement: Vec<f64>,
        t_start: f64,
        t_end: f64,
    },
}

fn vector<const M: usize>(values: &[f64]) -> Vector<M> {
    Vector::<M>::from_iterator(values.iter().copied())
}

/// The sample grid of a run is made of the scenario's horizon and control period.
impl funnelrt_runtime::timing::GridSource for Scenario {
    fn horizon_s(&self) -> [f64; 2] {
        self.horizon
    }
    fn control_period_s(&self) -> f64 {
        self.control_period()
    }
}
impl Scenario {
    /// Reads and validates a scenario file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            file: path.to_owned(),
            error: source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses and validates scenario text; `path` is only used in messages. Each section is
    /// checked by its own function, in the order below (the first error is reported); a new
    /// section gets its own `check_*` function and one line here.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ScenarioError> {
        let err = FileErrors { file: path };
        let raw: RawScenario = toml::from_str(text).map_err(|e| err.parse(e.to_string()))?;
        check_horizon(&err, raw.horizon)?;
        check_control(&err, &raw.funnel, &raw.control)?;
        check_plant(&err, &raw.plant)?;
        let (system, plant_params) = match &raw.model {
            ModelKind::File(model) => {
                if !raw.params.is_empty() {
                    return Err(err.parse(
                        "[params]: a mechanism file holds its own parameters; change the true \
                         plant's with [plant.params] \"ELEMENT.ATTRIBUTE\" = value"
                            .into(),
                    ));
                }
                let rest = match &raw.rest {
                    None => None,
                    Some(RawRest {
                        end_point: None,
                        tool_angle: None,
                        q,
                    }) => q.as_deref(),
                    Some(_) => {
                        return Err(err.parse(
                            "[rest]: a mechanism file's rest is `q`, one coordinate per joint \
                             (end_point and tool_angle are the fivebar model's)"
                                .into(),
                        ));
                    }
                };
                let system = crate::scenario_mechanism::mechanism_system(
                    path,
                    model,
                    &raw.plant.params,
                    rest,
                )?;
                (system, raw.plant.params.clone())
            }
            builtin => {
                let plant_params = plant_params(&err, &raw.params, &raw.plant.params)?;
                let (params, plant_table) = (raw.params.clone(), plant_params.clone());
                let system = match builtin {
                    ModelKind::Car => car_system(&err, params, plant_table, raw.rest.is_some())?,
                    _ => fivebar_system(&err, params, plant_table, raw.rest)?,
                };
                (system, plant_params)
            }
        };
        let (n, m) = crate::with_system!(&system, Mdl, |_, _, _| (Mdl::N, Mdl::M));
        let reference = check_reference(&err, raw.reference, m)?;
        check_disturbances(&err, &raw.plant.disturbance, n)?;
        if let (InitialState::TipOffset { .. }, System::Car { .. }) = (&raw.plant.initial, &system)
        {
            return Err(err.parse(
                "plant.initial: kind = \"tip-offset\" is for the fivebar model and mechanism \
                 files only"
                    .into(),
            ));
        }
        if matches!(raw.plant.initial, InitialState::CarOffset { .. })
            && !matches!(system, System::Car { .. })
        {
            return Err(
                err.parse("plant.initial: kind = \"car-offset\" is for the car model only".into())
            );
        }
        let sweep = raw.sweep.map(|sweep| {
            crate::sweep::SweepSpec::parse(sweep, &raw.params, &plant_params, &system, path)
        });

        Ok(Self {
            path: path.to_owned(),
            name: raw.name,
            description: raw.description,
            horizon: raw.horizon,
            system,
            reference,
            funnel: raw.funnel,
            control: raw.control,
            plant: PlantSpec {
                initial: raw.plant.initial,
                disturbances: raw.plant.disturbance,
                noise: raw.plant.noise,
                substeps: raw.plant.substeps,
                delay_samples: raw.plant.delay_samples,
                input_limit: raw.plant.input_limit,
            },
            sweep: sweep.transpose()?,
        })
    }

    /// The control period T = 1/rate (s).
    pub fn control_period(&self) -> f64 {
        1.0 / self.control.rate_hz
    }

    /// The reference for an `M`-output model, starting (rest to rest) from `rest_output`, the
    /// nominal model's output at its rest configuration.
    ///
    /// # Panics
    /// If `M` differs from the scenario model's output count (a programming error: the caller
    /// dispatches on [`System`]).
    pub fn reference<const M: usize>(&self, rest_output: Vector<M>) -> Reference<M> {
        match &self.reference {
            RawReferenceSpec::Cosine {
                amplitude,
                omega,
                offset,
            } => {
                assert_eq!(amplitude.len(), M, "reference dimension");
                Reference::Cosine {
                    offset: offset.as_deref().map_or(rest_output, vector::<M>),
                    amplitude: vector::<M>(amplitude),
                    omega: *omega,
                }
            }
            RawReferenceSpec::RestToRest {
                displacement,
                t_start,
                t_end,
            } => {
                assert_eq!(displacement.len(), M, "reference dimension");
                Reference::RestToRest {
                    start: rest_output,
                    displacement: vector::<M>(displacement),
                    t_start: *t_start,
                    t_end: *t_end,
                }
            }
        }
    }
}

/// Makes the two kinds of [`ScenarioError`] for one scenario file.
struct FileErrors<'a> {
    file: &'a Path,
}

impl FileErrors<'_> {
    fn parse(&self, message: String) -> ScenarioError {
        ScenarioError::Parse {
            file: self.file.to_owned(),
            message,
        }
    }

    fn range(&self, param: ParamError) -> ScenarioError {
        ScenarioError::Range {
            file: self.file.to_owned(),
            param,
        }
    }
}

/// `horizon = [t0, t1]`: finite, t1 > t0.
fn check_horizon(err: &FileErrors, [t0, t1]: [f64; 2]) -> Result<(), ScenarioError> {
    if !(t0.is_finite() && t1.is_finite() && t1 > t0) {
        return Err(err.range(ParamError::new(
            "horizon[1]",
            t1,
            "> horizon[0], both finite (s)",
        )));
    }
    Ok(())
}

/// `[funnel]` and `[control]`.
fn check_control(
    err: &FileErrors,
    funnel: &ExponentialFunnel,
    control: &ControlSpec,
) -> Result<(), ScenarioError> {
    funnel
        .validate()
        .map_err(|e| err.range(e.in_section("funnel")))?;
    if !(control.rate_hz.is_finite() && control.rate_hz >= 1.0 && control.rate_hz <= 1e6) {
        return Err(err.range(ParamError::new(
            "control.rate_hz",
            control.rate_hz,
            "1 to 1e6 (Hz)",
        )));
    }
    control
        .validate()
        .map_err(|e| err.range(e.in_section("control")))
}

/// `[plant]`: substeps, noise, delay and input limit (its parameters and disturbances are
/// checked against the model, in [`plant_params`] and [`check_disturbances`]).
fn check_plant(err: &FileErrors, plant: &RawPlant) -> Result<(), ScenarioError> {
    if plant.substeps == 0 || plant.substeps > 1000 {
        return Err(err.range(ParamError::new(
            "plant.substeps",
            plant.substeps as f64,
            "1 to 1000",
        )));
    }
    check_nonnegative("q_std", plant.noise.q_std)
        .map_err(|e| err.range(e.in_section("plant.noise")))?;
    check_nonnegative("y_std", plant.noise.y_std)
        .map_err(|e| err.range(e.in_section("plant.noise")))?;
    check_nonnegative("v_std", plant.noise.v_std)
        .map_err(|e| err.range(e.in_section("plant.noise")))?;
    if plant.delay_samples > MAX_DELAY_SAMPLES {
        return Err(err.range(ParamError::new(
            "plant.delay_samples",
            f64::from(plant.delay_samples),
            "0 to 100 (control samples)",
        )));
    }
    if let Some(limit) = plant.input_limit {
        check_positive("input_limit", limit).map_err(|e| err.range(e.in_section("plant")))?;
    }
    Ok(())
}

/// The plant's parameters: the nominal `[params]` with the `[plant.params]` entries replaced
/// (each of which must name a nominal parameter).
fn plant_params(
    err: &FileErrors,
    nominal: &toml::Table,
    replaced: &toml::Table,
) -> Result<toml::Table, ScenarioError> {
    let mut table = nominal.clone();
    for (key, value) in replaced {
        if !nominal.contains_key(key) {
            return Err(err.parse(format!(
                "plant.params.{key}: not a parameter of [params] (allowed: {})",
                nominal.keys().cloned().collect::<Vec<_>>().join(", ")
            )));
        }
        table.insert(key.clone(), value.clone());
    }
    Ok(table)
}

/// Benchmark A's models from `[params]` and the plant's table; it has no `[rest]` section.
fn car_system(
    err: &FileErrors,
    nominal: toml::Table,
    plant: toml::Table,
    has_rest: bool,
) -> Result<System, ScenarioError> {
    let decode = |table: toml::Table, section: &str| -> Result<Car, ScenarioError> {
        let params: CarParams = table
            .try_into()
            .map_err(|e: toml::de::Error| err.parse(format!("[{section}]: {e}")))?;
        Car::new(params).map_err(|e| err.range(e.in_section(section)))
    };
    if has_rest {
        return Err(err.parse("[rest]: only the fivebar model has a [rest] section".into()));
    }
    Ok(System::Car {
        model: decode(nominal, "params")?,
        plant: decode(plant, "plant.params")?,
        rest: Car::rest(),
    })
}

/// Benchmark B's models from `[params]`, the plant's table and `[rest]` (the rest end point
/// and tool angle fix the tool's spring offset δ0 and the rest configuration q0).
fn fivebar_system(
    err: &FileErrors,
    nominal: toml::Table,
    plant: toml::Table,
    rest: Option<RawRest>,
) -> Result<System, ScenarioError> {
    let decode = |table: toml::Table, section: &str| -> Result<FiveBarParams, ScenarioError> {
        let params: FiveBarParams = table
            .try_into()
            .map_err(|e: toml::de::Error| err.parse(format!("[{section}]: {e}")))?;
        params
            .validate()
            .map_err(|e| err.range(e.in_section(section)))?;
        Ok(params)
    };
    let nominal = decode(nominal, "params")?;
    let plant = decode(plant, "plant.params")?;
    let missing = || err.parse("missing section [rest] (end_point, tool_angle)".into());
    let (end_point, tool_angle) = match rest.ok_or_else(missing)? {
        RawRest {
            end_point: Some(p),
            tool_angle: Some(a),
            q: None,
        } => (p, a),
        _ => {
            return Err(err.parse(
                "[rest]: the fivebar model's rest is end_point = [x, y] (m) and tool_angle (rad), \
                 both required (q is a mechanism file's)"
                    .into(),
            ));
        }
    };
    let p0 = DVec2::from_array(end_point);
    let geometry = FiveBar::new(nominal, 0.0).map_err(|e| err.range(e.in_section("params")))?;
    let linkage = geometry.linkage_ik(p0).ok_or_else(|| {
        err.range(ParamError::new(
            "rest.end_point[1]",
            p0.y,
            "a point both legs reach (|P - A_i| within [|l1 - l2|, l1 + l2])",
        ))
    })?;
    let delta0 = tool_angle - linkage[fivebar::idx::PHI2];
    let model = FiveBar::new(nominal, delta0).map_err(|e| err.range(e.in_section("params")))?;
    let plant = FiveBar::new(plant, delta0).map_err(|e| err.range(e.in_section("plant.params")))?;
    let q0 = model
        .assemble(p0, tool_angle)
        .expect("reachable: checked above");
    Ok(System::FiveBar {
        model,
        plant,
        rest: q0,
    })
}

/// `[reference]` for a model with `m` outputs: one finite entry per output, a valid time span.
fn check_reference(
    err: &FileErrors,
    reference: RawReference,
    m: usize,
) -> Result<RawReferenceSpec, ScenarioError> {
    let check_len = |field: &'static str, values: &[f64]| -> Result<(), ScenarioError> {
        if values.len() != m {
            return Err(err.range(ParamError::new(
                field,
                values.len() as f64,
                "one entry per output",
            )));
        }
        match values.iter().find(|x| !x.is_finite()) {
            Some(&bad) => Err(err.range(ParamError::new(field, bad, "finite numbers"))),
            None => Ok(()),
        }
    };
    match reference {
        RawReference::Cosine {
            amplitude,
            omega,
            offset,
        } => {
            check_len("reference.amplitude", &amplitude)?;
            if let Some(o) = &offset {
                check_len("reference.offset", o)?;
            }
            check_nonnegative("omega", omega).map_err(|e| err.range(e.in_section("reference")))?;
            Ok(RawReferenceSpec::Cosine {
                amplitude,
                omega,
                offset,
            })
        }
        RawReference::RestToRest {
            displacement,
            t_start,
            t_end,
        } => {
            check_len("reference.displacement", &displacement)?;
            if !(t_start.is_finite() && t_end.is_finite() && t_end > t_start) {
                return Err(err.range(ParamError::new(
                    "reference.t_end",
                    t_end,
                    "> reference.t_start (s)",
                )));
            }
            Ok(RawReferenceSpec::RestToRest {
                displacement,
                t_start,
                t_end,
            })
        }
    }
}

/// `[[plant.disturbance]]` for a model with `n` coordinates.
fn check_disturbances(
    err: &FileErrors,
    disturbances: &[Disturbance],
    n: usize,
) -> Result<(), ScenarioError> {
    for (i, d) in disturbances.iter().enumerate() {
        if d.coordinate >= n {
            return Err(err.range(ParamError::new(
                format!("plant.disturbance[{i}].coordinate"),
                d.coordinate as f64,
                "a coordinate index 0..n-1 of the model",
            )));
        }
        if !(d.value.is_finite() && d.t_start.is_finite()) {
            return Err(err.range(ParamError::new(
                format!("plant.disturbance[{i}].value"),
                d.value,
                "finite",
            )));
        }
    }
    Ok(())
}

/// The nominal rest output of a model at configuration `q`.
pub fn rest_output<const N: usize, const L: usize, const M: usize>(
    model: &impl Model<N, L, M>,
    q: &Vector<N>,
) -> Vector<M> {
    let mut y = Vector::<M>::zeros();
    model.output(q, &mut y);
    y
}
