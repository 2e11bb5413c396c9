//! What a scenario asks of its feedforward table: the identity (model, reference, horizon) and
//! the dimensions its model calls for, and reading a table file for a run of it. Kept apart from
//! [`crate::table`], which knows the file format and no model or scenario.

use std::path::Path;

use crate::model::Dimensions;
use crate::model::car::Car;
use crate::model::fivebar::FiveBar;
use crate::scenario::{Scenario, rest_output};
use crate::table::{FeedforwardTable, Fnv64, TableError, TableIdentity, hash_reference, hex};
use crate::with_system;

/// What a model adds to a table's identity: a hash of its parameters (FNV-1a over the name and
/// every parameter), so that a table made for other parameters is refused.
trait ParameterHash {
    /// The hash of the model's name and parameters.
    fn parameter_hash(&self) -> u64;
}

impl ParameterHash for Car {
    fn parameter_hash(&self) -> u64 {
        let p = &self.params;
        [p.m1, p.m2, p.k, p.d, p.alpha, p.kappa]
            .iter()
            .fold(Fnv64::default().str(Car::NAME), |h, &x| h.f64(x))
            .finish()
    }
}

impl ParameterHash for FiveBar {
    fn parameter_hash(&self) -> u64 {
        let p = &self.params;
        [
            p.a,
            p.l1,
            p.l2,
            p.tool_length,
            p.mc,
            p.md,
            p.mt,
            p.k,
            p.d,
            p.g,
            self.delta0,
        ]
        .iter()
        .fold(Fnv64::default().str(FiveBar::NAME), |h, &x| h.f64(x))
        .finish()
    }
}

/// A file model: the hash of every number of its mechanism (bodies, joints, connections,
/// site, motors, gravity), so that a table made for another file or another plant is refused.
impl<const N: usize, const L: usize, const M: usize> ParameterHash
    for crate::model::tree::TreeModel<N, L, M>
{
    fn parameter_hash(&self) -> u64 {
        use crate::mechanism::JointKind;
        let m = self.mechanism();
        let mut h = Fnv64::default().str(Self::NAME).str(&m.name);
        let point = |h: Fnv64, p: glam::DVec2| h.f64(p.x).f64(p.y);
        for b in &m.bodies {
            h = point(h, b.placement.origin).f64(b.placement.angle);
            h = point(h, b.com).f64(b.mass).f64(b.inertia);
        }
        for j in &m.joints {
            h = match j.kind {
                JointKind::Hinge { pivot, sign } => point(h, pivot).f64(sign),
                JointKind::Slide { axis } => point(h, axis),
            };
            h = h.f64(j.stiffness).f64(j.springref).f64(j.damping);
        }
        for c in &m.connects {
            h = point(point(h, c.anchor1), c.anchor2);
        }
        h = point(h, m.site.pos);
        for motor in &m.motors {
            h = h.f64(motor.joint as f64).f64(motor.gear);
        }
        point(h, m.gravity).finish()
    }
}

impl TableIdentity {
    /// The identity of the table that the scenario's nominal model and reference call for.
    pub fn of_scenario(scenario: &Scenario) -> Self {
        let (model, model_hash, reference_hash) =
            with_system!(&scenario.system, Mdl, |model, _, rest| {
                let y0 = rest_output(model, rest);
                (
                    Mdl::NAME,
                    model.parameter_hash(),
                    hash_reference(&scenario.reference::<{ Mdl::M }>(y0)),
                )
            });
        Self {
            model: model.into(),
            model_hash: hex(model_hash),
            reference_hash: hex(reference_hash),
            horizon: scenario.horizon,
        }
    }
}

impl FeedforwardTable {
    /// Reads the table file of a run of `scenario`: refused if it was built for another model,
    /// reference or horizon, or has other dimensions than the scenario's model.
    pub fn read_for_scenario(path: &Path, scenario: &Scenario) -> Result<Self, TableError> {
        let table = Self::read(path, &TableIdentity::of_scenario(scenario))?;
        table.check_scenario_dimensions(scenario)?;
        Ok(table)
    }

    /// Checks that the table has the dimensions of the scenario's model.
    pub fn check_scenario_dimensions(&self, scenario: &Scenario) -> Result<(), TableError> {
        with_system!(&scenario.system, Mdl, |_, _, _| {
            self.check_dimensions::<{ Mdl::N }, { Mdl::M }, { 2 * Mdl::K }>()
        })
    }
}
