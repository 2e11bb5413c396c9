//! A scenario's `model = "PATH.xml"`: the mechanism file read once at setup (path relative to
//! the scenario file), its dimensions mapped to a [`System`] variant the model layer is built
//! for, the true plant's attributes changed by `[plant.params] "ELEMENT.ATTRIBUTE" = value`
//! and the rest configuration `[rest] q` checked (`docs/mechanisms.md`, "The scenario").

use std::path::{Path, PathBuf};

use glam::DVec2;

use crate::mechanism::AttributeValue;
use crate::model::Vector;
use crate::model::system::{System, TREE_DIMENSIONS};
use crate::model::tree::{TreeDimensionError, TreeModel};
use crate::param::ParamError;
use crate::scenario_error::ScenarioError;

/// Largest loop-closure residual accepted at the rest configuration (m).
const MAX_REST_CLOSURE: f64 = 1e-9;

/// The file a scenario's `model` names, if it names one (a value ending in `.xml`), resolved
/// against the scenario's directory.
pub fn mechanism_path(scenario: &Path, model: &str) -> Option<PathBuf> {
    model
        .ends_with(".xml")
        .then(|| scenario.parent().unwrap_or(Path::new("")).join(model))
}

/// The [`System`] of the mechanism file `model` (as written in the scenario `scenario`): the
/// nominal model as the file holds it, the plant with the attributes of `plant` changed, the
/// rest configuration `rest` (default the drawn pose, every coordinate 0).
pub fn mechanism_system(
    scenario: &Path,
    model: &str,
    plant: &toml::Table,
    rest: Option<&[f64]>,
) -> Result<System, ScenarioError> {
    let parse = |message: String| ScenarioError::Parse {
        file: scenario.to_owned(),
        message,
    };
    let range = |param: ParamError| ScenarioError::Range {
        file: scenario.to_owned(),
        param,
    };
    let path = mechanism_path(scenario, model).expect("called for a .xml model");
    let nominal =
        crate::mjcf::read(&path).map_err(|e| parse(format!("model = \"{model}\": {e}")))?;
    let dims = (
        nominal.coordinates(),
        nominal.constraints(),
        nominal.motors.len(),
    );
    let free = nominal.free_joints();
    if free.len() != 1 {
        let names: Vec<&str> = free
            .iter()
            .map(|&j| nominal.joints[j].name.as_str())
            .collect();
        return Err(parse(format!(
            "model = \"{model}\": the mechanism needs exactly one joint that no motor drives and \
             no loop holds (the internal coordinate of its zero dynamics); it has {} ({})",
            free.len(),
            names.join(", ")
        )));
    }
    let mut true_plant = nominal.clone();
    for (key, value) in plant {
        let field = format!("plant.params.\"{key}\"");
        let attribute = true_plant
            .attribute(key)
            .map_err(|e| parse(format!("plant.params: {e}")))?;
        let value = attribute_value(value)
            .ok_or_else(|| range(ParamError::new(&field, f64::NAN, VALUE_KINDS)))?;
        true_plant.set(attribute, value, &field).map_err(&range)?;
    }
    let rest_of = |n: usize| -> Result<Vec<f64>, ScenarioError> {
        let q = rest.map_or_else(|| vec![0.0; n], <[f64]>::to_vec);
        if q.len() != n {
            return Err(range(ParamError::new(
                "rest.q",
                q.len() as f64,
                "one entry per joint of the file (rad or m)",
            )));
        }
        if let Some(&bad) = q.iter().find(|x| !x.is_finite()) {
            return Err(range(ParamError::new("rest.q", bad, "finite numbers")));
        }
        let residual = nominal
            .closure(&q)
            .iter()
            .map(|d| d.length())
            .fold(0.0, f64::max);
        if residual > MAX_REST_CLOSURE {
            return Err(range(ParamError::new(
                "rest.q",
                residual,
                "a configuration where every loop closes (closure residual <= 1e-9 m)",
            )));
        }
        Ok(q)
    };
    let refused = || {
        parse(format!(
            "model = \"{model}\": the mechanism has (N, L, M) = {dims:?} ({} joints, {} \
             connects, {} motors); the model layer is built for (N, L, M) in {:?}",
            dims.0,
            dims.1 / 2,
            dims.2,
            TREE_DIMENSIONS
        ))
    };
    // Dimensions that fit a variant but a model that cannot be built (too many bodies): the
    // model's own message.
    let unbuilt = |e: TreeDimensionError| {
        if e.at_most {
            parse(format!("model = \"{model}\": {e}"))
        } else {
            refused()
        }
    };
    Ok(match dims {
        (5, 2, 2) => System::Tree5 {
            model: TreeModel::new(&nominal).map_err(unbuilt)?,
            plant: TreeModel::new(&true_plant).map_err(unbuilt)?,
            rest: Vector::<5>::from_vec(rest_of(5)?),
        },
        (3, 0, 2) => System::Tree3 {
            model: TreeModel::new(&nominal).map_err(unbuilt)?,
            plant: TreeModel::new(&true_plant).map_err(unbuilt)?,
            rest: Vector::<3>::from_vec(rest_of(3)?),
        },
        _ => return Err(refused()),
    })
}

/// The value kinds an attribute takes, for messages.
pub(crate) const VALUE_KINDS: &str = "a number, or a point [x, y] or [x, y, 0] (m)";

/// A TOML number or a point of two (or three, the third 0) numbers.
pub(crate) fn attribute_value(value: &toml::Value) -> Option<AttributeValue> {
    let number = |v: &toml::Value| v.as_float().or_else(|| v.as_integer().map(|i| i as f64));
    match value {
        toml::Value::Array(items) => {
            let xs: Vec<f64> = items.iter().map(number).collect::<Option<_>>()?;
            match xs[..] {
                [x, y] | [x, y, 0.0] => Some(AttributeValue::Point(DVec2::new(x, y))),
                _ => None,
            }
        }
        v => number(v).map(AttributeValue::Number),
    }
}
