//! The `[sweep]` section of a scenario: the ranges `funnelrt sweep` draws plant variants from
//! (`docs/robustness.md`, `scenarios/README.md`).
//!
//! Two range sets, `[sweep.moderate]` (the default of `--ranges`) and `[sweep.wide]`, each with
//! - `params`: relative half-widths r per parameter of `[params]` (a mechanism file: per
//!   numeric attribute `"ELEMENT.ATTRIBUTE"` of the file, its nominal value the file's); a draw
//!   sets the plant's parameter to nominal·(1 + r·(2U − 1)), U uniform, and keeps the other
//!   `[plant.params]`;
//! - `disturbance` (optional): a constant generalized force on one of `coordinates` (drawn
//!   uniformly), of a value uniform in [−amplitude, amplitude], switched on at a time uniform
//!   in `t_start`; it replaces the scenario's `[[plant.disturbance]]`;
//! - `initial_offset`: five-bar or mechanism file (an output point in the plane): the tip
//!   starts displaced by up to this distance (m) in any direction (uniform on the disk) from
//!   the nominal rest tip, at rest, the internal joint at its spring rest angle, assembled in
//!   the drawn plant's geometry; car: the car position starts displaced by
//!   a value uniform in [−initial_offset, initial_offset] (m) from the scenario's initial state.
//!
//! - `falsify_disturbance` (optional, read by `funnelrt sweep --falsify` only): amplitudes per
//!   coordinate, actuated or not, a switch-on interval and a pulse-width interval; a
//!   falsification draw adds a step or a pulse on one of those coordinates
//!   ([`FalsifyDisturbanceRange`]).
//!
//! Every draw also gets a fresh noise seed. Validated once, at load, like the rest of the
//! scenario: an error names the file, the field and the allowed range.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;

use crate::model::Dimensions;
use crate::model::car::{Car, CarParams};
use crate::model::fivebar::{FiveBar, FiveBarParams};
use crate::model::system::{System, SystemModel};
use crate::param::{ParamError, check_nonnegative};
use crate::scenario_error::ScenarioError;
use crate::with_system;

/// Which range set of `[sweep]` a sweep draws from (`--ranges`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, clap::ValueEnum)]
pub enum RangeSet {
    /// `[sweep.moderate]`.
    #[default]
    Moderate,
    /// `[sweep.wide]`.
    Wide,
}

impl RangeSet {
    /// The name as written in the file and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Moderate => "moderate",
            Self::Wide => "wide",
        }
    }
}

/// `[sweep]` as written (private to the scenario reader).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawSweep {
    moderate: Option<RawRanges>,
    wide: Option<RawRanges>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRanges {
    #[serde(default)]
    params: BTreeMap<String, f64>,
    disturbance: Option<DisturbanceRange>,
    #[serde(default)]
    initial_offset: f64,
    falsify_disturbance: Option<FalsifyDisturbanceRange>,
}

/// The disturbance a falsification draw (`funnelrt sweep --falsify`) adds to the range set's:
/// on one coordinate of the model, actuated or not (drawn uniformly among those with a
/// non-zero amplitude), a step or a pulse (each with probability ½) of a value uniform in
/// [−amplitude, amplitude], switched on at a time uniform in `t_start`; a pulse is switched off
/// again after a width uniform in `pulse_width`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FalsifyDisturbanceRange {
    /// Largest |value| per generalized coordinate (N or N·m), one per coordinate of the model;
    /// 0 never draws that coordinate; at least one positive.
    pub amplitudes: Vec<f64>,
    /// Interval of the switch-on time (s).
    pub t_start: [f64; 2],
    /// Interval of a pulse's width (s), 0 < width.
    pub pulse_width: [f64; 2],
}

/// The relative range of one plant parameter.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamRange {
    /// The key in `[params]`, e.g. `mt`.
    pub key: String,
    /// Its nominal value (the controller's, from `[params]`).
    pub nominal: f64,
    /// Relative half-width r in [0, 1]: drawn from nominal·[1 − r, 1 + r].
    pub relative: f64,
}

/// The drawn constant disturbance force.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceRange {
    /// Coordinates it may act on (0-based indices, one drawn per draw).
    pub coordinates: Vec<usize>,
    /// Largest |value| (N or N·m), ≥ 0.
    pub amplitude: f64,
    /// Interval of its switch-on time (s); a time after the horizon never switches it on.
    pub t_start: [f64; 2],
}

/// One validated range set.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepRanges {
    /// Parameter ranges, in key order.
    pub params: Vec<ParamRange>,
    /// The disturbance, if drawn.
    pub disturbance: Option<DisturbanceRange>,
    /// Largest initial offset (m): tip distance (five-bar) or car position (car).
    pub initial_offset: f64,
    /// The disturbance a falsification draw adds, if the range set has one.
    pub falsify_disturbance: Option<FalsifyDisturbanceRange>,
}

/// A validated `[sweep]` section.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepSpec {
    moderate: Option<SweepRanges>,
    wide: Option<SweepRanges>,
    /// The plant's parameter table (`[params]` with `[plant.params]` applied), which a draw
    /// changes in its swept keys.
    plant_params: toml::Table,
}

/// The number n of generalized coordinates of the system's model.
fn coordinate_count(system: &System) -> usize {
    with_system!(system, Mdl, |_, _, _| Mdl::N)
}

/// The disturbance range of section `section`: coordinates of the model, a non-negative
/// amplitude, an ordered start interval.
fn check_disturbance(
    d: &DisturbanceRange,
    system: &System,
    section: &str,
) -> Result<(), ParamError> {
    let n = coordinate_count(system);
    if d.coordinates.is_empty() {
        return Err(ParamError::new(
            format!("{section}.coordinates"),
            0.0,
            "at least one coordinate index",
        ));
    }
    if let Some(&bad) = d.coordinates.iter().find(|&&c| c >= n) {
        return Err(ParamError::new(
            format!("{section}.coordinates"),
            bad as f64,
            "coordinate indices 0..n-1 of the model",
        ));
    }
    check_nonnegative("amplitude", d.amplitude).map_err(|e| e.in_section(section))?;
    let [a, b] = d.t_start;
    if !(a.is_finite() && b.is_finite() && a <= b) {
        return Err(ParamError::new(
            format!("{section}.t_start[1]"),
            b,
            "finite, t_start[0] <= t_start[1] (s)",
        ));
    }
    Ok(())
}

/// The falsification disturbance of section `section`: one non-negative amplitude per
/// coordinate of the model, at least one positive; ordered finite intervals, positive widths.
fn check_falsify_disturbance(
    d: &FalsifyDisturbanceRange,
    system: &System,
    section: &str,
) -> Result<(), ParamError> {
    let n = coordinate_count(system);
    if d.amplitudes.len() != n {
        return Err(ParamError::new(
            format!("{section}.amplitudes"),
            d.amplitudes.len() as f64,
            "one amplitude per generalized coordinate of the model (its length n)",
        ));
    }
    if let Some((i, &a)) = d
        .amplitudes
        .iter()
        .enumerate()
        .find(|(_, a)| !(a.is_finite() && **a >= 0.0))
    {
        return Err(ParamError::new(
            format!("{section}.amplitudes[{i}]"),
            a,
            ">= 0 (N or N m)",
        ));
    }
    if !d.amplitudes.iter().any(|&a| a > 0.0) {
        return Err(ParamError::new(
            format!("{section}.amplitudes"),
            0.0,
            "at least one positive amplitude (N or N m)",
        ));
    }
    for (field, [a, b], low) in [
        ("t_start", d.t_start, f64::NEG_INFINITY),
        ("pulse_width", d.pulse_width, 0.0),
    ] {
        if !(a.is_finite() && b.is_finite() && a > low && a <= b) {
            return Err(ParamError::new(
                format!("{section}.{field}[1]"),
                b,
                "finite, [0] <= [1] (s); a width above 0",
            ));
        }
    }
    Ok(())
}

/// A plant parameter as a number (the model decoders accept integers for floats too).
fn number(value: &toml::Value) -> Option<f64> {
    value
        .as_float()
        .or_else(|| value.as_integer().map(|i| i as f64))
}

impl SweepSpec {
    /// Validates `raw` against the scenario's nominal `params`, the plant's `plant_params`, the
    /// model (`system`); errors name `file`.
    pub(crate) fn parse(
        raw: RawSweep,
        params: &toml::Table,
        plant_params: &toml::Table,
        system: &System,
        file: &Path,
    ) -> Result<Self, ScenarioError> {
        if raw.moderate.is_none() && raw.wide.is_none() {
            return Err(ScenarioError::Parse {
                file: file.to_owned(),
                message: "[sweep]: needs [sweep.moderate] or [sweep.wide] (or both)".into(),
            });
        }
        let mut spec = Self {
            moderate: None,
            wide: None,
            plant_params: plant_params.clone(),
        };
        for (set, raw) in [
            (RangeSet::Moderate, raw.moderate),
            (RangeSet::Wide, raw.wide),
        ] {
            let Some(raw) = raw else { continue };
            let validated = spec.parse_ranges(set, raw, params, system, file)?;
            match set {
                RangeSet::Moderate => spec.moderate = Some(validated),
                RangeSet::Wide => spec.wide = Some(validated),
            }
        }
        Ok(spec)
    }

    /// One range set `[sweep.<set>]`: every parameter a parameter of `[params]` with a
    /// half-width in [0, 1] whose both ends give a valid plant, the disturbance and the initial
    /// offset in range.
    fn parse_ranges(
        &self,
        set: RangeSet,
        raw: RawRanges,
        params: &toml::Table,
        system: &System,
        file: &Path,
    ) -> Result<SweepRanges, ScenarioError> {
        let range_err = |param: ParamError| ScenarioError::Range {
            file: file.to_owned(),
            param,
        };
        let section = format!("sweep.{}", set.name());
        let mut ranges = Vec::new();
        for (key, &relative) in &raw.params {
            let nominal = with_system!(system, |model, _, _| model.nominal_value(params, key))
                .ok_or_else(|| ScenarioError::Parse {
                    file: file.to_owned(),
                    message: format!(
                        "{section}.params.{key}: not a parameter of {} (allowed: {})",
                        with_system!(system, Mdl, |_, _, _| Mdl::PARAMETERS),
                        with_system!(system, |model, _, _| model.parameter_keys(params)).join(", ")
                    ),
                })?;
            if !(0.0..=1.0).contains(&relative) {
                return Err(range_err(ParamError::new(
                    format!("{section}.params.{key}"),
                    relative,
                    "0 to 1 (relative half-width r: drawn from nominal*[1 - r, 1 + r])",
                )));
            }
            ranges.push(ParamRange {
                key: key.clone(),
                nominal,
                relative,
            });
        }
        // Each end of each range must give a valid model (others at the plant's values).
        for range in &ranges {
            for sign in [-1.0, 1.0] {
                let value = range.nominal * (1.0 + sign * range.relative);
                self.plant_system(system, &[(range.key.as_str(), value)])
                    .map_err(|e| {
                        range_err(ParamError {
                            field: format!("{section}.params.{}", range.key),
                            value: range.relative,
                            allowed: e.allowed,
                        })
                    })?;
            }
        }
        if let Some(d) = &raw.disturbance {
            check_disturbance(d, system, &format!("{section}.disturbance")).map_err(range_err)?;
        }
        check_nonnegative("initial_offset", raw.initial_offset)
            .map_err(|e| range_err(e.in_section(&section)))?;
        if let Some(d) = &raw.falsify_disturbance {
            check_falsify_disturbance(d, system, &format!("{section}.falsify_disturbance"))
                .map_err(range_err)?;
        }
        Ok(SweepRanges {
            params: ranges,
            disturbance: raw.disturbance,
            initial_offset: raw.initial_offset,
            falsify_disturbance: raw.falsify_disturbance,
        })
    }

    /// The range set `set`, if the section has it.
    pub fn ranges(&self, set: RangeSet) -> Option<&SweepRanges> {
        match set {
            RangeSet::Moderate => self.moderate.as_ref(),
            RangeSet::Wide => self.wide.as_ref(),
        }
    }

    /// The plant model of a draw: the nominal `model` rebuilt from the plant's parameters with
    /// `values` (key, absolute value) replaced, as [`Self::plant_system`] makes its plant, for
    /// code that is generic over the model (inside [`with_system!`]).
    pub fn plant_model<Mdl: WithParams>(
        &self,
        model: &Mdl,
        values: &[(&str, f64)],
    ) -> Result<Mdl, ParamError> {
        model.with_params(self.table_with(values))
    }

    fn table_with(&self, values: &[(&str, f64)]) -> toml::Table {
        let mut table = self.plant_params.clone();
        for &(key, value) in values {
            table.insert(key.to_owned(), toml::Value::Float(value));
        }
        table
    }

    /// The scenario's `system` with its plant model rebuilt from the plant's parameters with
    /// `values` (key, absolute value) replaced; the controller's model is unchanged. Fails with
    /// the model's own range error when the drawn parameters do not make a valid model.
    pub fn plant_system(
        &self,
        system: &System,
        values: &[(&str, f64)],
    ) -> Result<System, ParamError> {
        with_system!(system, Mdl, |model, _, rest| {
            #[allow(clippy::clone_on_copy)] // the built-in models are Copy, the file models not
            Ok(Mdl::system(
                model.clone(),
                self.plant_model(model, values)?,
                *rest,
            ))
        })
    }
}

/// A model rebuilt from a parameter table shaped as the scenario's `[params]` (a built-in
/// model) or `[plant.params]` (a mechanism file: `"ELEMENT.ATTRIBUTE"` keys): how a draw makes
/// its plant, one way per model.
pub trait WithParams: Sized {
    /// Where the model's parameters are written, for messages.
    const PARAMETERS: &'static str = "[params]";

    /// The model with the parameters of `table`; what the table does not hold (the five-bar's
    /// spring rest angle δ0, a property of the joint) is the nominal `self`'s.
    fn with_params(&self, table: toml::Table) -> Result<Self, ParamError>;

    /// The nominal value of the numeric parameter `key`, which a draw's relative change is
    /// taken of: a built-in model's from the scenario's `[params]`, a file model's from the
    /// file; `None` when the model has no such number.
    fn nominal_value(&self, params: &toml::Table, key: &str) -> Option<f64> {
        params.get(key).and_then(number)
    }

    /// The keys [`Self::nominal_value`] knows, for a message.
    fn parameter_keys(&self, params: &toml::Table) -> Vec<String> {
        params.keys().cloned().collect()
    }
}

/// The keys and types were checked when the scenario was read (only the values of a draw
/// change), so a table that does not decode is reported as a range error of `params`.
fn decode_error(_: toml::de::Error) -> ParamError {
    ParamError::new("params", f64::NAN, "parameters the model accepts")
}

impl WithParams for Car {
    fn with_params(&self, table: toml::Table) -> Result<Self, ParamError> {
        Car::new(table.try_into::<CarParams>().map_err(decode_error)?)
    }
}

impl WithParams for FiveBar {
    fn with_params(&self, table: toml::Table) -> Result<Self, ParamError> {
        let params: FiveBarParams = table.try_into().map_err(decode_error)?;
        FiveBar::new(params, self.delta0)
    }
}

/// A file model's draw: each key `"ELEMENT.ATTRIBUTE"` of the table set on the nominal
/// mechanism, as the scenario's `[plant.params]` are.
impl<const N: usize, const L: usize, const M: usize> WithParams
    for crate::model::tree::TreeModel<N, L, M>
{
    fn with_params(&self, table: toml::Table) -> Result<Self, ParamError> {
        let mut mechanism = self.mechanism().clone();
        for (key, value) in &table {
            let field = format!("params.\"{key}\"");
            let attribute = mechanism
                .attribute(key)
                .map_err(|_| ParamError::new(&field, f64::NAN, "an attribute of the file"))?;
            let value = crate::scenario_mechanism::attribute_value(value).ok_or_else(|| {
                ParamError::new(&field, f64::NAN, crate::scenario_mechanism::VALUE_KINDS)
            })?;
            mechanism.set(attribute, value, &field)?;
        }
        Self::new(&mechanism)
            .map_err(|e| ParamError::new("params", e.found as f64, "the file's dimensions"))
    }

    const PARAMETERS: &'static str = "the mechanism file's numbers";

    fn nominal_value(&self, _params: &toml::Table, key: &str) -> Option<f64> {
        let mechanism = self.mechanism();
        match mechanism.value(mechanism.attribute(key).ok()?) {
            crate::mechanism::AttributeValue::Number(x) => Some(x),
            crate::mechanism::AttributeValue::Point(_) => None,
        }
    }

    fn parameter_keys(&self, params: &toml::Table) -> Vec<String> {
        let mechanism = self.mechanism();
        mechanism
            .scanned_keys()
            .into_iter()
            .filter(|k| self.nominal_value(params, k).is_some())
            .collect()
    }
}
