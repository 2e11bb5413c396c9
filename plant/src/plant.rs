//! The plant interface (state in, input in, step, measure) and the simulated multibody plant
//! behind it.
//!
//! The controller only ever sees [`Measurement`]s; the plant's true parameters, disturbances and
//! noise stay on this side. The in-process simulator, the plant process and tests all drive a
//! `dyn Plant<N, M>` or a generic `P: Plant<N, M>`, so any plant can stand behind the same law.

use funnelrt_model::model::{Model, Vector};
use funnelrt_model::plant_spec::{Disturbance, NoiseSpec, PlantSpec};
use funnelrt_model::signals::Measurement;
use funnelrt_model::time::Nanos;

use crate::integrator::{ProjectedRk4, StepError, constraint_residuals};
use crate::noise::GaussianNoise;

/// The true state of a plant: time, coordinates and velocities.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantState<const N: usize> {
    /// Time of the state (plant clock).
    pub t: Nanos,
    /// Generalized coordinates (rad or m).
    pub q: Vector<N>,
    /// Generalized velocities (rad/s or m/s).
    pub v: Vector<N>,
}

/// Ground truth at the current state, for recordings (never shown to the controller).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Truth<const M: usize> {
    /// True output y = h_plant(q) (m).
    pub y: Vector<M>,
    /// Position constraint residual ‖g(q)‖₂ (m).
    pub g_norm: f64,
    /// Velocity constraint residual ‖G(q) v‖₂ (m/s).
    pub gv_norm: f64,
}

/// A plant with `N` coordinates and `M` inputs and outputs.
pub trait Plant<const N: usize, const M: usize> {
    /// The current true state.
    fn state(&self) -> &PlantState<N>;

    /// Replaces the state (state in). Implementations may make it consistent with their
    /// constraints (project it) and refuse a non-finite one.
    fn set_state(&mut self, state: PlantState<N>) -> Result<(), StepError>;

    /// Advances the plant from its time t to t + `hold` with `u` held constant (zero-order
    /// hold). On error the state is unchanged.
    ///
    /// # Allocation
    /// None in implementations of this crate.
    fn step(&mut self, u: &Vector<M>, hold: Nanos) -> Result<(), StepError>;

    /// Writes what the sensors report at the current state into `out` (t, q, v, y).
    ///
    /// # Allocation
    /// None in implementations of this crate.
    fn measure(&mut self, out: &mut Measurement<N, M>);

    /// True output and constraint residuals at the current state.
    fn truth(&self) -> Truth<M>;
}

/// A disturbance force converted for the step loop: switch-on time in ns.
#[derive(Clone, Copy, Debug, PartialEq)]
struct SwitchedForce {
    coordinate: usize,
    value: f64,
    t_start: Nanos,
}

/// Everything about a simulated plant that is fixed after setup.
#[derive(Clone, Debug, PartialEq)]
pub struct PlantConfig {
    /// Integrator settings.
    pub integrator: ProjectedRk4,
    /// Integrator steps per `step` call (≥ 1).
    pub substeps: u32,
    /// Disturbance forces acting inside the plant.
    pub disturbances: Vec<Disturbance>,
    /// Measurement noise.
    pub noise: NoiseSpec,
    /// Measurement delay in control samples (calls of `measure`).
    pub delay_samples: u32,
    /// Actuator limit: each input is clamped to [−limit, limit] (N·m or N).
    pub input_limit: Option<f64>,
}

impl PlantConfig {
    /// The configuration a scenario's `[plant]` section asks for, with the default integrator.
    pub fn from_spec(spec: &PlantSpec) -> Self {
        Self {
            integrator: ProjectedRk4::default(),
            substeps: spec.substeps,
            disturbances: spec.disturbances.clone(),
            noise: spec.noise,
            delay_samples: spec.delay_samples,
            input_limit: spec.input_limit,
        }
    }

    /// An exact, undisturbed plant integrated with `substeps` steps per hold interval.
    pub fn ideal(substeps: u32) -> Self {
        Self {
            integrator: ProjectedRk4::default(),
            substeps,
            disturbances: Vec::new(),
            noise: NoiseSpec::default(),
            delay_samples: 0,
            input_limit: None,
        }
    }
}

/// A multibody plant simulated by [`ProjectedRk4`]: the true model (nominal or perturbed),
/// disturbance forces switched on at their start times, and seeded Gaussian white noise on the
/// measured q and y (v is measured exactly, as `docs/benchmark-systems.md` says).
///
/// The disturbances are sampled at the start of each integrator step and held over it, like the
/// input: a switch-on time off the step grid takes effect at the next grid point.
#[derive(Clone, Debug)]
pub struct SimulatedPlant<Mo, const N: usize, const L: usize, const M: usize> {
    model: Mo,
    integrator: ProjectedRk4,
    substeps: u32,
    disturbances: Vec<SwitchedForce>,
    noise_spec: NoiseSpec,
    noise: GaussianNoise,
    input_limit: Option<f64>,
    /// The last d + 1 measurements (q, v, y); `delayed_next` is the slot the next one goes to.
    delayed: Vec<Measurement<N, M>>,
    delayed_next: usize,
    /// Measurements taken so far, capped at d + 1 (before that the oldest one is repeated).
    delayed_filled: usize,
    state: PlantState<N>,
}

impl<Mo: Model<N, L, M>, const N: usize, const L: usize, const M: usize>
    SimulatedPlant<Mo, N, L, M>
{
    /// A plant with the true `model`, the configuration and the initial state (projected onto
    /// the constraints).
    ///
    /// # Panics
    /// If `config.substeps` is 0 or a disturbance names a coordinate ≥ N (the scenario loader
    /// refuses both, so this is a programming error).
    pub fn new(model: Mo, config: &PlantConfig, initial: PlantState<N>) -> Result<Self, StepError> {
        assert!(config.substeps >= 1, "substeps must be at least 1");
        let disturbances = config
            .disturbances
            .iter()
            .map(|d| {
                assert!(d.coordinate < N, "disturbance coordinate out of range");
                SwitchedForce {
                    coordinate: d.coordinate,
                    value: d.value,
                    t_start: Nanos::from_secs_f64(d.t_start),
                }
            })
            .collect();
        let mut plant = Self {
            model,
            integrator: config.integrator,
            substeps: config.substeps,
            disturbances,
            noise_spec: config.noise,
            noise: GaussianNoise::new(config.noise.seed),
            input_limit: config.input_limit,
            delayed: vec![Measurement::default(); config.delay_samples as usize + 1],
            delayed_next: 0,
            delayed_filled: 0,
            state: initial,
        };
        plant.set_state(initial)?;
        Ok(plant)
    }

    /// The plant's true model.
    pub fn model(&self) -> &Mo {
        &self.model
    }

    /// The sum of the disturbance forces active at time `t`.
    fn disturbance_force(&self, t: Nanos) -> Vector<N> {
        let mut f = Vector::<N>::zeros();
        for d in &self.disturbances {
            if t >= d.t_start {
                f[d.coordinate] += d.value;
            }
        }
        f
    }
}

impl<Mo: Model<N, L, M>, const N: usize, const L: usize, const M: usize> Plant<N, M>
    for SimulatedPlant<Mo, N, L, M>
{
    fn state(&self) -> &PlantState<N> {
        &self.state
    }

    fn set_state(&mut self, state: PlantState<N>) -> Result<(), StepError> {
        let (mut q, mut v) = (state.q, state.v);
        if !q.iter().chain(v.iter()).all(|x| x.is_finite()) {
            return Err(StepError::NonFiniteState);
        }
        self.integrator.project(&self.model, &mut q, &mut v)?;
        self.state = PlantState { t: state.t, q, v };
        Ok(())
    }

    /// With an actuator limit, each input is clamped to it (a NaN stays NaN and is refused).
    fn step(&mut self, u: &Vector<M>, hold: Nanos) -> Result<(), StepError> {
        let u = &match self.input_limit {
            Some(limit) => u.map(|x| {
                if x.is_nan() {
                    x
                } else {
                    x.clamp(-limit, limit)
                }
            }),
            None => *u,
        };
        let (mut q, mut v) = (self.state.q, self.state.v);
        let substeps = i64::from(self.substeps);
        let h = hold.as_secs_f64() / substeps as f64;
        for i in 0..substeps {
            let t = self.state.t + Nanos(hold.0 * i / substeps);
            let f_ext = self.disturbance_force(t);
            self.integrator
                .step(&self.model, &mut q, &mut v, u, &f_ext, h)?;
        }
        self.state = PlantState {
            t: self.state.t + hold,
            q,
            v,
        };
        Ok(())
    }

    /// A channel whose standard deviation is 0 is exact and draws no noise (the draws would
    /// cost more than the rest of the measurement), so its noise stream goes to the others.
    /// With a delay of d samples, q, v and y are those measured d calls earlier (the first
    /// measurement until d have been taken); t is always the current time.
    fn measure(&mut self, out: &mut Measurement<N, M>) {
        out.t = self.state.t;
        out.v = self.state.v;
        out.q = self.state.q;
        self.model.output(&self.state.q, &mut out.y);
        let (q_std, v_std, y_std) = (
            self.noise_spec.q_std,
            self.noise_spec.v_std,
            self.noise_spec.y_std,
        );
        if q_std > 0.0 {
            for q in out.q.iter_mut() {
                *q += q_std * self.noise.standard_normal();
            }
        }
        if y_std > 0.0 {
            for y in out.y.iter_mut() {
                *y += y_std * self.noise.standard_normal();
            }
        }
        if v_std > 0.0 {
            for v in out.v.iter_mut() {
                *v += v_std * self.noise.standard_normal();
            }
        }
        let ring = self.delayed.len();
        if ring > 1 {
            self.delayed[self.delayed_next] = *out;
            self.delayed_filled = (self.delayed_filled + 1).min(ring);
            let oldest = if self.delayed_filled < ring {
                0
            } else {
                (self.delayed_next + 1) % ring
            };
            self.delayed_next = (self.delayed_next + 1) % ring;
            let t = out.t;
            *out = self.delayed[oldest];
            out.t = t;
        }
    }

    fn truth(&self) -> Truth<M> {
        let mut y = Vector::<M>::zeros();
        self.model.output(&self.state.q, &mut y);
        let (g_norm, gv_norm) = constraint_residuals(&self.model, &self.state.q, &self.state.v);
        Truth { y, g_norm, gv_norm }
    }
}
