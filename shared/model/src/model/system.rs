//! The model a scenario chose: an enum with one variant per mechanism, holding the controller's
//! nominal model, the plant's true one and the rest configuration, and
//! [`with_system!`](crate::with_system), the one match on it. Apart from the scenario reader so
//! that what reads a part of a scenario (the sweep ranges) can name the models without reading
//! the reader.

use super::Vector;
use super::car::{self, Car};
use super::fivebar::{self, FiveBar};
use super::tree::TreeModel;

/// A five-coordinate file model with one loop and two motors (benchmark B's shape).
pub type Tree5 = TreeModel<5, 2, 2>;
/// A three-coordinate file model without loops and with two motors (benchmark C's shape).
pub type Tree3 = TreeModel<3, 0, 2>;

/// The (N, L, M) of the file models the model layer is built for: a file's dimensions are
/// mapped to one of these, others refused by name.
pub const TREE_DIMENSIONS: [(usize, usize, usize); 2] = [(5, 2, 2), (3, 0, 2)];

/// The model of a scenario: the controller's nominal one and the plant's true one.
// Built once at setup and matched on to pick the generic code path; its size does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum System {
    /// Benchmark A.
    Car {
        /// The controller's and feedforward's model.
        model: Car,
        /// The plant's true model.
        plant: Car,
        /// Rest configuration q0 ([`Car::rest`]).
        rest: Vector<{ car::N }>,
    },
    /// Benchmark B.
    FiveBar {
        /// The controller's and feedforward's model.
        model: FiveBar,
        /// The plant's true model (δ0 is the nominal one: a property of the joint).
        plant: FiveBar,
        /// Nominal rest configuration q0 (the `[rest]` section, assembled in the nominal model).
        rest: Vector<{ fivebar::N }>,
    },
    /// A mechanism file with (N, L, M) = (5, 2, 2).
    Tree5 {
        /// The controller's and feedforward's model (the file as written).
        model: Tree5,
        /// The plant's true model (the file with `[plant.params]` changed).
        plant: Tree5,
        /// Rest configuration q0 in the file's coordinates (`[rest] q`, default the drawn pose).
        rest: Vector<5>,
    },
    /// A mechanism file with (N, L, M) = (3, 0, 2).
    Tree3 {
        /// The controller's and feedforward's model (the file as written).
        model: Tree3,
        /// The plant's true model (the file with `[plant.params]` changed).
        plant: Tree3,
        /// Rest configuration q0 in the file's coordinates (`[rest] q`, default the drawn pose).
        rest: Vector<3>,
    },
}

/// Runs `$body` with the scenario's models bound by the three patterns (`&model`, `&plant`,
/// `&rest`, each of the model's own type): the one match on the model kind for code that is
/// generic over the model. Each arm is monomorphized for its model.
///
/// ```
/// # use funnelrt_model::{model::{system::System, Model}, with_system};
/// # fn rest_energy(system: &System) -> f64 {
/// with_system!(system, |model, _, rest| model.energy(rest, &rest.map(|_| 0.0)))
/// # }
/// ```
///
/// With a type name before the patterns, `$body` also sees the model's type under that name,
/// so that it can pass the model's [`Dimensions`](super::Dimensions) as const generic
/// arguments:
///
/// ```
/// # use funnelrt_model::{model::{system::System, Dimensions}, with_system};
/// # fn outputs(system: &System) -> usize {
/// with_system!(system, Mdl, |_, _, _| [0.0; Mdl::M].len())
/// # }
/// ```
#[macro_export]
macro_rules! with_system {
    ($system:expr, |$model:pat_param, $plant:pat_param, $rest:pat_param| $body:expr) => {
        match $system {
            $crate::model::system::System::Car {
                model: $model,
                plant: $plant,
                rest: $rest,
            } => $body,
            $crate::model::system::System::FiveBar {
                model: $model,
                plant: $plant,
                rest: $rest,
            } => $body,
            $crate::model::system::System::Tree5 {
                model: $model,
                plant: $plant,
                rest: $rest,
            } => $body,
            $crate::model::system::System::Tree3 {
                model: $model,
                plant: $plant,
                rest: $rest,
            } => $body,
        }
    };
    ($system:expr, $ty:ident, |$model:pat_param, $plant:pat_param, $rest:pat_param| $body:expr) => {
        match $system {
            $crate::model::system::System::Car {
                model: $model,
                plant: $plant,
                rest: $rest,
            } => {
                #[allow(dead_code)]
                type $ty = $crate::model::car::Car;
                $body
            }
            $crate::model::system::System::FiveBar {
                model: $model,
                plant: $plant,
                rest: $rest,
            } => {
                #[allow(dead_code)]
                type $ty = $crate::model::fivebar::FiveBar;
                $body
            }
            $crate::model::system::System::Tree5 {
                model: $model,
                plant: $plant,
                rest: $rest,
            } => {
                #[allow(dead_code)]
                type $ty = $crate::model::system::Tree5;
                $body
            }
            $crate::model::system::System::Tree3 {
                model: $model,
                plant: $plant,
                rest: $rest,
            } => {
                #[allow(dead_code)]
                type $ty = $crate::model::system::Tree3;
                $body
            }
        }
    };
}

/// A model that one variant of [`System`] holds: the way back from generic code to the enum, so
/// that code run inside [`with_system!`](crate::with_system) can build a new [`System`] of the
/// same kind.
pub trait SystemModel: Sized {
    /// The rest configuration's type (the model's coordinate vector).
    type Rest;
    /// The [`System`] of this kind with these parts.
    fn system(model: Self, plant: Self, rest: Self::Rest) -> System;
}

impl SystemModel for Car {
    type Rest = Vector<{ car::N }>;
    fn system(model: Self, plant: Self, rest: Self::Rest) -> System {
        System::Car { model, plant, rest }
    }
}

impl SystemModel for FiveBar {
    type Rest = Vector<{ fivebar::N }>;
    fn system(model: Self, plant: Self, rest: Self::Rest) -> System {
        System::FiveBar { model, plant, rest }
    }
}

impl SystemModel for Tree5 {
    type Rest = Vector<5>;
    fn system(model: Self, plant: Self, rest: Self::Rest) -> System {
        System::Tree5 { model, plant, rest }
    }
}

impl SystemModel for Tree3 {
    type Rest = Vector<3>;
    fn system(model: Self, plant: Self, rest: Self::Rest) -> System {
        System::Tree3 { model, plant, rest }
    }
}
