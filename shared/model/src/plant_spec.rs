//! What the plant does that the controller's model does not know: its initial state, the
//! disturbance forces acting inside it and the noise of its sensors.
//!
//! The validated form the plant floor reads; the scenario reader (`funnelrt-shared`) fills it
//! from a file and enables the `serde` feature for the parts read directly.

/// The state the plant starts from.
#[derive(Clone, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Deserialize))]
#[cfg_attr(
    feature = "serde",
    serde(deny_unknown_fields, tag = "kind", rename_all = "kebab-case")
)]
pub enum InitialState {
    /// The nominal rest configuration of the scenario (car: q = 0; five-bar: `[rest]`).
    #[default]
    Rest,
    /// The first state of the feedforward table (pre-actuated, consistent with the model).
    Feedforward,
    /// Five-bar only: at rest with the tool at its spring rest angle and the tip displaced by
    /// `tip_offset` (m) from the nominal rest tip, assembled in the plant's own geometry.
    TipOffset {
        /// Displacement of the tip from the nominal rest tip (m).
        tip_offset: [f64; 2],
    },
    /// Car only: at rest (v = 0) with the car displaced by `car_offset` (m) from q = 0; the
    /// output y = x + κ s starts `car_offset` off the rest output.
    CarOffset {
        /// Displacement of the car position x (m).
        car_offset: f64,
    },
}

/// A constant generalized force switched on at `t_start`, acting inside the plant (it is not part
/// of the recorded input).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct Disturbance {
    /// Index of the generalized coordinate it acts on (0-based).
    pub coordinate: usize,
    /// Generalized force (N or N·m).
    pub value: f64,
    /// Switch-on time (s).
    pub t_start: f64,
}

/// White measurement noise of the plant's sensors (standard deviations; 0 = exact).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct NoiseSpec {
    /// Seed of the noise generator: equal seeds give bitwise equal runs.
    #[cfg_attr(feature = "serde", serde(default))]
    pub seed: u64,
    /// On every measured coordinate q (rad or m).
    #[cfg_attr(feature = "serde", serde(default))]
    pub q_std: f64,
    /// On every measured output coordinate y (m).
    #[cfg_attr(feature = "serde", serde(default))]
    pub y_std: f64,
    /// On every measured velocity v (rad/s or m/s); 0 (the default) measures v exactly, as
    /// `docs/benchmark-systems.md` assumes.
    #[cfg_attr(feature = "serde", serde(default))]
    pub v_std: f64,
}

/// What the plant does that the controller's model does not know.
#[derive(Clone, Debug, PartialEq)]
pub struct PlantSpec {
    /// Initial state.
    pub initial: InitialState,
    /// Disturbance forces.
    pub disturbances: Vec<Disturbance>,
    /// Measurement noise.
    pub noise: NoiseSpec,
    /// Integrator steps per control period (≥ 1).
    pub substeps: u32,
    /// Measurement delay d in control samples (0 to [`MAX_DELAY_SAMPLES`]): the sensors report
    /// the q, v and y of d samples earlier, stamped with the current time. Default 0.
    pub delay_samples: u32,
    /// Actuator limit u_max (N·m or N, > 0): the plant applies each input clamped to
    /// [−u_max, u_max]. Default none.
    pub input_limit: Option<f64>,
}

/// The largest measurement delay a scenario may ask for (samples).
pub const MAX_DELAY_SAMPLES: u32 = 100;
