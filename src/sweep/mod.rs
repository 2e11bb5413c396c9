//! `funnelrt sweep`: Monte Carlo robustness sweeps (`docs/robustness.md`).
//!
//! Draws plant variants from a scenario's `[sweep]` ranges ([`draw`]), runs every draw ×
//! controller in process with the loop of `simulate` ([`crate::simulate::run_loop`]) against
//! laws set up ONCE for the nominal model (the feedforward table solved once and shared), in
//! parallel on a rayon pool, and collects the rows in draw order: the result depends on the seed
//! only, never on the thread count. [`report`] writes `sweep.csv`, `sweep.json` and the
//! `docs/robustness.md` block, [`plot`] `sweep.svg`.

pub mod draw;
pub mod plot;
pub mod report;
pub mod stats;

use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use funnelrt_controller::choice::{ControllerChoice, ControllerError, LawPrototype, law_prototype};
use funnelrt_controller::funnel::coverage::{NominalLaw, ROW_STRIDE};
use funnelrt_controller::funnel::setup::{InternalModel, RateFreeSetup};
use funnelrt_controller::run_table::{FeedforwardOptions, FeedforwardSetupError, table_for_run};
use funnelrt_plant::initial::{InitialStateOf, car_initial};
use funnelrt_plant::{PlantConfig, PlantState, SimulatedPlant};
use funnelrt_shared::model::car::{self, Car};
use funnelrt_shared::model::fivebar::{self, FiveBar};
use funnelrt_shared::model::tree::TreeModel;
use funnelrt_shared::model::{Dimensions, Model, Vector};
use funnelrt_shared::reference::Reference;
use funnelrt_shared::scenario::{
    FeedbackLaw, InitialState, PlantSpec, Scenario, System, rest_output,
};
use funnelrt_shared::sweep::{RangeSet, SweepRanges, SweepSpec, WithParams};
use funnelrt_shared::table::FeedforwardTable;
use funnelrt_shared::timing::Timing;
use funnelrt_shared::with_system;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;

use crate::coverage::{INITIAL_CLAIM, refused_at_the_start, run_verdict_of};
use crate::simulate::run_loop;
use draw::Draw;
use stats::{DrawStats, Outcome};

/// What a sweep runs.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepSettings {
    /// Number of draws (1 to [`MAX_DRAWS`]).
    pub draws: usize,
    /// Seed of the draws.
    pub seed: u64,
    /// Controllers run on every draw, in this order.
    pub controllers: Vec<ControllerChoice>,
    /// Which `[sweep]` range set.
    pub ranges: RangeSet,
    /// Worker threads; 0: one per core.
    pub threads: usize,
    /// Show a progress bar on stderr (only drawn when stderr is a terminal).
    pub progress: bool,
    /// Falsification sweep: every draw also draws its initial offset inside 0.9 ε0, a velocity
    /// noise level and a control rate ([`draw::falsified`]), and each funnel controller's row
    /// carries the run certificate's verdict for the draw as run.
    pub falsify: bool,
}

/// The largest `--draws`.
pub const MAX_DRAWS: usize = 1_000_000;

/// The largest `--threads`.
pub const MAX_THREADS: usize = 1024;

/// Why a sweep could not run.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The scenario has no `[sweep]` section or not the requested range set.
    #[error("{}: no [sweep.{}] section (scenarios/README.md, \"[sweep]\")", file.display(), set.name())]
    NoRanges {
        /// The scenario file.
        file: PathBuf,
        /// The range set asked for.
        set: RangeSet,
    },
    /// A setting is outside its range.
    #[error("{0}")]
    Setting(String),
    /// The feedforward table could not be set up.
    #[error(transparent)]
    Feedforward(#[from] FeedforwardSetupError),
    /// A controller refused the nominal setup.
    #[error("controller {choice}: {source}")]
    Controller {
        /// The controller.
        choice: ControllerChoice,
        /// Why.
        source: ControllerError,
    },
    /// The thread pool could not be built.
    #[error("thread pool: {0}")]
    Pool(#[from] rayon::ThreadPoolBuildError),
    /// An output file could not be written.
    #[error("cannot write {}: {source}", path.display())]
    Output {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
}

/// One row of a sweep: a draw run with a controller.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// Index into [`SweepResult::draws`].
    pub draw: usize,
    /// The controller.
    pub controller: ControllerChoice,
    /// How it went.
    pub outcome: Outcome,
}

/// The result of a sweep: the draws and one row per draw × controller, draw-major.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepResult {
    /// Scenario name.
    pub scenario: String,
    /// The scenario file.
    pub file: PathBuf,
    /// The range set drawn from.
    pub set: RangeSet,
    /// Its ranges.
    pub ranges: SweepRanges,
    /// The initial offset is a tip displacement in the plane (five-bar), not a car position.
    pub planar: bool,
    /// The seed.
    pub seed: u64,
    /// A falsification sweep (`--falsify`).
    pub falsify: bool,
    /// The controllers, in row order.
    pub controllers: Vec<ControllerChoice>,
    /// The draws.
    pub draws: Vec<Draw>,
    /// Rows: for each draw, one per controller.
    pub rows: Vec<Row>,
}

/// The default output directory `out/<scenario name>-sweep`.
pub fn default_out_dir(scenario: &Scenario) -> PathBuf {
    PathBuf::from("out").join(format!("{}-sweep", scenario.name))
}

/// Runs the sweep of `scenario` with `settings`.
pub fn run_sweep(scenario: &Scenario, settings: &SweepSettings) -> Result<SweepResult, SweepError> {
    PreparedSweep::new(scenario, settings)?.run(settings.threads)
}

/// A sweep with its settings checked, its draws made and its feedforward table solved: what
/// every run of the sweep shares, ready to run (once or, in the benchmark, with several thread
/// counts).
pub struct PreparedSweep<'a> {
    scenario: &'a Scenario,
    settings: &'a SweepSettings,
    ranges: SweepRanges,
    draws: Vec<Draw>,
    table: Arc<FeedforwardTable>,
}

impl<'a> PreparedSweep<'a> {
    /// Checks `settings` against the scenario, makes the draws and solves (or reads) the
    /// feedforward table of the nominal model.
    pub fn new(scenario: &'a Scenario, settings: &'a SweepSettings) -> Result<Self, SweepError> {
        if !(1..=MAX_DRAWS).contains(&settings.draws) {
            return Err(SweepError::Setting(format!(
                "--draws {}: allowed 1 to {MAX_DRAWS}",
                settings.draws
            )));
        }
        if settings.threads > MAX_THREADS {
            return Err(SweepError::Setting(format!(
                "--threads {}: allowed 0 (one per core) to {MAX_THREADS}",
                settings.threads
            )));
        }
        if settings.controllers.is_empty() {
            return Err(SweepError::Setting(
                "--controllers: name at least one controller".into(),
            ));
        }
        let ranges = scenario
            .sweep
            .as_ref()
            .and_then(|s| s.ranges(settings.ranges))
            .ok_or_else(|| SweepError::NoRanges {
                file: scenario.path.clone(),
                set: settings.ranges,
            })?
            .clone();
        let planar = planar(&scenario.system);
        let eps0 = scenario.funnel.eps0;
        let draws = (0..settings.draws)
            .map(|i| {
                let plain = draw::draw(&ranges, settings.seed, i, planar);
                if settings.falsify {
                    draw::falsified(
                        plain,
                        settings.seed,
                        eps0,
                        planar,
                        ranges.falsify_disturbance.as_ref(),
                    )
                } else {
                    plain
                }
            })
            .collect();
        let table = table_for_run(scenario, &FeedforwardOptions::default())?;
        Ok(Self {
            scenario,
            settings,
            ranges,
            draws,
            table,
        })
    }

    /// Sets the controllers up and runs every draw × controller on `threads` worker threads
    /// (0: one per core); the result does not depend on `threads`.
    pub fn run(&self, threads: usize) -> Result<SweepResult, SweepError> {
        let (scenario, settings, draws, table) =
            (self.scenario, self.settings, &self.draws, &self.table);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()?;
        let bar = progress_bar(settings, draws.len() * settings.controllers.len());
        let context = Context {
            scenario,
            ranges: &self.ranges,
            table,
            settings,
            bar: &bar,
        };
        let planar = planar(&scenario.system);
        let rows = with_system!(&scenario.system, Mdl, |model, _, rest| pool.install(|| {
            context.run::<Mdl, { Mdl::N }, { Mdl::L }, { Mdl::M }>(model, rest, draws)
        }))?;
        bar.finish_and_clear();
        Ok(SweepResult {
            scenario: scenario.name.clone(),
            file: scenario.path.clone(),
            set: settings.ranges,
            ranges: self.ranges.clone(),
            planar,
            seed: settings.seed,
            falsify: settings.falsify,
            controllers: settings.controllers.clone(),
            draws: draws.clone(),
            rows,
        })
    }
}

fn progress_bar(settings: &SweepSettings, jobs: usize) -> ProgressBar {
    if !(settings.progress && std::io::stderr().is_terminal()) {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::with_draw_target(Some(jobs as u64), ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} runs [{elapsed_precise}, ETA {eta}]")
            .expect("valid template"),
    );
    bar
}

/// What every run of a sweep shares.
struct Context<'a> {
    scenario: &'a Scenario,
    ranges: &'a SweepRanges,
    table: &'a Arc<FeedforwardTable>,
    settings: &'a SweepSettings,
    bar: &'a ProgressBar,
}

/// The set-up of a falsification sweep at one rate of [`draw::RATE_GRID_HZ`]: what does not
/// depend on the draw's plant, disturbances, offset or noise, built once and shared by every
/// draw at that rate.
struct RateDesign<'m, Mo, const N: usize, const M: usize> {
    /// The scenario at this rate (its `[plant]` is replaced per draw).
    scenario: Scenario,
    /// Each controller's law, in the sweep's order; `None` where its setup refuses the rate.
    laws: Vec<Option<Box<dyn LawPrototype<N, M>>>>,
    /// The nominal side of the run certificate at this rate; `None` for a minimum-phase law or
    /// when the estimate cannot be set up (the draw is then not covered).
    nominal: Option<NominalLaw<'m, Mo, N, M>>,
}

/// A draw's plant model and initial state (q, v), or why it cannot be formed.
type DrawnPlant<Mo, const N: usize> = Result<(Mo, (Vector<N>, Vector<N>)), String>;

impl Context<'_> {
    /// Sets every controller up once against the nominal `model` (a falsification sweep: once
    /// per drawn rate) and runs every draw with each of them in parallel, each on its drawn
    /// plant ([`Self::drawn_plant`]).
    fn run<Mo, const N: usize, const L: usize, const M: usize>(
        &self,
        model: &Mo,
        rest: &Vector<N>,
        draws: &[Draw],
    ) -> Result<Vec<Row>, SweepError>
    where
        Mo: SweptModel<N, L, M>,
    {
        let plant_of = |draw: &Draw| self.drawn_plant(model, rest, draw);
        let reference = self.scenario.reference(rest_output(model, rest));
        if self.settings.falsify {
            return Ok(self.run_falsify::<Mo, N, L, M>(model, &reference, draws, plant_of));
        }
        let laws = self
            .laws_for(self.scenario, model, &reference, None)
            .into_iter()
            .zip(&self.settings.controllers)
            .map(|(law, &choice)| law.map_err(|source| SweepError::Controller { choice, source }))
            .collect::<Result<Vec<_>, _>>()?;
        let per_draw = laws.len();
        Ok((0..draws.len() * per_draw)
            .into_par_iter()
            .map(|job| {
                let (d, c) = (job / per_draw, job % per_draw);
                let draw = &draws[d];
                let spec = plant_spec(self.scenario, draw);
                let plant = plant_of(draw);
                let (outcome, _) =
                    self.run_one(self.scenario, &spec, plant, laws[c].as_ref(), &reference);
                self.bar.inc(1);
                Row {
                    draw: d,
                    controller: self.settings.controllers[c],
                    outcome,
                }
            })
            .collect())
    }

    /// A draw's plant: the nominal `model` with the draw's parameters
    /// ([`SweepSpec::plant_model`]) and its initial state ([`DrawnStart`]), or why it cannot be
    /// formed (the draw then fails).
    fn drawn_plant<Mo, const N: usize, const L: usize, const M: usize>(
        &self,
        model: &Mo,
        rest: &Vector<N>,
        draw: &Draw,
    ) -> DrawnPlant<Mo, N>
    where
        Mo: SweptModel<N, L, M>,
    {
        let plant = sweep_spec(self.scenario)?
            .plant_model(model, &drawn_values(self.ranges, draw))
            .map_err(|e| e.to_string())?;
        let state = Mo::drawn_start(
            model,
            &plant,
            rest,
            &self.scenario.plant.initial,
            self.table.initial_state(),
            draw.offset,
        )?;
        Ok((plant, state))
    }

    /// The falsification sweep: the laws and the certificate's nominal side set up once per
    /// rate the draws use, then every draw in parallel, its controllers in turn sharing the
    /// draw's plant coverage.
    fn run_falsify<Mo, const N: usize, const L: usize, const M: usize>(
        &self,
        model: &Mo,
        reference: &Reference<M>,
        draws: &[Draw],
        plant_of: impl Fn(&Draw) -> DrawnPlant<Mo, N> + Sync,
    ) -> Vec<Row>
    where
        Mo: SweptModel<N, L, M>,
    {
        let used = |rate: f64| {
            draws
                .iter()
                .any(|d| d.falsified.is_some_and(|f| f.rate_hz == rate))
        };
        // The schedule and the lemma's bounds do not depend on the rate: computed once (where
        // they cannot be, each rate's setup fails on its own as before).
        let rate_free = (self.scenario.control.law == FeedbackLaw::NonMinimumPhase)
            .then(|| RateFreeSetup::new::<Mo, L>(self.scenario, model, self.table).ok())
            .flatten();
        let designs: Vec<Option<RateDesign<'_, Mo, N, M>>> = draw::RATE_GRID_HZ
            .par_iter()
            .map(|&rate| {
                used(rate).then(|| {
                    self.rate_design::<Mo, N, L, M>(rate, model, reference, rate_free.as_ref())
                })
            })
            .collect();
        let per_draw: Vec<Vec<Row>> = draws
            .par_iter()
            .enumerate()
            .map(|(d, draw)| {
                let outcomes =
                    self.run_falsified::<Mo, N, L, M>(draw, &designs, reference, || plant_of(draw));
                self.bar.inc(outcomes.len() as u64);
                outcomes
                    .into_iter()
                    .zip(&self.settings.controllers)
                    .map(|(outcome, &controller)| Row {
                        draw: d,
                        controller,
                        outcome,
                    })
                    .collect()
            })
            .collect();
        per_draw.into_iter().flatten().collect()
    }

    /// Each controller's law set up for `scenario` (the sweep's, or at a falsification rate)
    /// against the nominal `model`, in the sweep's order.
    fn laws_for<Mo, const N: usize, const L: usize, const M: usize>(
        &self,
        scenario: &Scenario,
        model: &Mo,
        reference: &Reference<M>,
        rate_free: Option<&RateFreeSetup<N, M>>,
    ) -> Vec<Result<Box<dyn LawPrototype<N, M>>, ControllerError>>
    where
        Mo: Model<N, L, M> + InternalModel<N> + Clone + Send + Sync + 'static,
    {
        let options = FeedforwardOptions::default();
        self.settings
            .controllers
            .iter()
            .map(|&choice| {
                law_prototype(
                    choice,
                    scenario,
                    model,
                    reference,
                    Some(self.table),
                    &options,
                    rate_free,
                )
            })
            .collect()
    }

    /// The scenario at `rate` (Hz), each controller's law for it and the certificate's nominal
    /// side for it, on the rate-free part of the law's setup `rate_free` where it is given.
    fn rate_design<'m, Mo, const N: usize, const L: usize, const M: usize>(
        &self,
        rate: f64,
        model: &'m Mo,
        reference: &Reference<M>,
        rate_free: Option<&RateFreeSetup<N, M>>,
    ) -> RateDesign<'m, Mo, N, M>
    where
        Mo: Model<N, L, M> + InternalModel<N> + Clone + Send + Sync + 'static,
    {
        let mut scenario = self.scenario.clone();
        scenario.control.rate_hz = rate;
        let laws = self
            .laws_for(&scenario, model, reference, rate_free)
            .into_iter()
            .map(Result::ok)
            .collect();
        let nominal = (scenario.control.law == FeedbackLaw::NonMinimumPhase)
            .then(|| match rate_free {
                Some(setup) => NominalLaw::on_setup(&scenario, model, setup).ok(),
                None => NominalLaw::new::<L>(&scenario, model, self.table).ok(),
            })
            .flatten();
        RateDesign {
            scenario,
            laws,
            nominal,
        }
    }

    /// One draw of a falsification sweep with every controller, in the sweep's order: the
    /// scenario made the draw's (drawn plant, disturbances, noise level, rate), each law as set
    /// up for that rate, the run, and for a funnel controller the run certificate's verdict as
    /// `funnelrt simulate` gives it (plant coverage, the run's claims, the first sample's
    /// initial check), the plant coverage computed once for the draw.
    fn run_falsified<Mo, const N: usize, const L: usize, const M: usize>(
        &self,
        draw: &Draw,
        designs: &[Option<RateDesign<'_, Mo, N, M>>],
        reference: &Reference<M>,
        plant_of: impl Fn() -> DrawnPlant<Mo, N>,
    ) -> Vec<Outcome>
    where
        Mo: Model<N, L, M> + InternalModel<N> + Clone + Send + Sync + 'static,
    {
        let falsified = draw
            .falsified
            .expect("a falsify sweep makes falsified draws");
        let design = draw::RATE_GRID_HZ
            .iter()
            .position(|&r| r == falsified.rate_hz)
            .and_then(|i| designs[i].as_ref())
            .expect("a design for every drawn rate");
        let t0 = Timing::of(&design.scenario).t0.as_secs_f64();
        let failed = || Outcome::new(DrawStats::default(), Some(t0));
        let controllers = &self.settings.controllers;
        let Ok(scenario) = falsified_scenario(&design.scenario, self.ranges, draw) else {
            return vec![failed(); controllers.len()];
        };
        let plant = plant_of();
        let mut coverage = None;
        controllers
            .iter()
            .zip(&design.laws)
            .map(|(&choice, law)| {
                let Some(law) = law else {
                    // A law that refuses the draw's setup runs nothing and covers nothing.
                    let mut outcome = failed();
                    outcome.covered = Some(false);
                    outcome.refused_by = Some("setup");
                    return outcome;
                };
                let (mut outcome, certificate) = self.run_one(
                    &scenario,
                    &scenario.plant,
                    plant.clone(),
                    law.as_ref(),
                    reference,
                );
                if matches!(choice, ControllerChoice::Fb | ControllerChoice::FfFb) {
                    let with_ff = choice == ControllerChoice::FfFb;
                    let judged = design.nominal.as_ref().zip(plant.as_ref().ok());
                    if judged.is_some() && refused_at_the_start(certificate.as_ref()) {
                        // Claim (I) refuses a widened start first whatever the plant: the
                        // verdict needs no plant coverage, the costly part of a draw.
                        outcome.covered = Some(false);
                        outcome.refused_by = Some(claim_label(INITIAL_CLAIM));
                        return outcome;
                    }
                    // The true plant's coverage, once per draw (it does not depend on the
                    // controller).
                    let verdict = judged.map(|(nominal, (truth, _))| {
                        let covers = coverage.get_or_insert_with(|| {
                            nominal.coverage_under::<L>(
                                truth,
                                &scenario.plant.disturbances,
                                ROW_STRIDE,
                            )
                        });
                        run_verdict_of::<Mo, N, L, M>(nominal, &scenario, covers, with_ff)
                            .with_initial(certificate.as_ref())
                    });
                    // No verdict (a minimum-phase law or an estimate that failed): not covered.
                    outcome.covered = Some(verdict.as_ref().is_some_and(|v| v.covered));
                    outcome.refused_by = match &verdict {
                        Some(v) if v.covered => None,
                        Some(v) => Some(
                            v.claims
                                .iter()
                                .find(|c| !c.holds)
                                .map_or("plant", |c| claim_label(c.hypothesis)),
                        ),
                        None => Some("no verdict"),
                    };
                }
                outcome
            })
            .collect()
    }

    /// One run of `law` on `scenario` (the sweep's own, or a falsification draw's) with the
    /// plant spec `spec` and the drawn plant `plant`: the outcome and the law's certificate at
    /// the end of the run.
    fn run_one<Mo, const N: usize, const L: usize, const M: usize>(
        &self,
        scenario: &Scenario,
        spec: &PlantSpec,
        plant: DrawnPlant<Mo, N>,
        law: &dyn LawPrototype<N, M>,
        reference: &Reference<M>,
    ) -> (Outcome, Option<serde_json::Value>)
    where
        Mo: Model<N, L, M>,
    {
        let timing = Timing::of(scenario);
        let t0 = timing.t0.as_secs_f64();
        let setup = plant.and_then(|(plant, (q, v))| {
            SimulatedPlant::<Mo, N, L, M>::new(
                plant,
                &PlantConfig::from_spec(spec),
                PlantState { t: timing.t0, q, v },
            )
            .map_err(|e| e.to_string())
        });
        let mut plant = match setup {
            Ok(plant) => plant,
            Err(_) => return (Outcome::new(DrawStats::default(), Some(t0)), None),
        };
        let mut law = law.instance();
        let mut stats = DrawStats::default();
        let result = run_loop(
            &mut plant,
            law.as_mut(),
            reference,
            &scenario.funnel,
            &timing,
            &mut stats,
        );
        (
            Outcome::new(stats, result.err().map(|(t, _)| t)),
            law.certificate(),
        )
    }
}

/// The scenario a falsification draw runs, as `funnelrt simulate` would run it apart from the
/// initial offset (which the sweep puts on the initial state): `scenario` at the draw's rate,
/// with the draw's plant parameters, disturbances, noise seed and velocity noise level.
pub fn falsified_scenario(
    scenario: &Scenario,
    ranges: &SweepRanges,
    draw: &Draw,
) -> Result<Scenario, String> {
    let falsified = draw
        .falsified
        .ok_or("not a falsification draw (sweep --falsify)")?;
    let mut drawn = scenario.clone();
    drawn.control.rate_hz = falsified.rate_hz;
    drawn.plant = plant_spec(scenario, draw);
    drawn.plant.noise.v_std = falsified.v_std;
    drawn.system = drawn_system(scenario, ranges, draw)?;
    Ok(drawn)
}

/// The draw's values of the swept parameters, (key, absolute value).
fn drawn_values<'r>(ranges: &'r SweepRanges, draw: &Draw) -> Vec<(&'r str, f64)> {
    ranges
        .params
        .iter()
        .zip(&draw.params)
        .map(|(p, &v)| (p.key.as_str(), v))
        .collect()
}

/// The scenario's system with the draw's parameters in the plant.
fn drawn_system(scenario: &Scenario, ranges: &SweepRanges, draw: &Draw) -> Result<System, String> {
    sweep_spec(scenario)?
        .plant_system(&scenario.system, &drawn_values(ranges, draw))
        .map_err(|e| e.to_string())
}

fn sweep_spec(scenario: &Scenario) -> Result<&SweepSpec, String> {
    Ok(scenario
        .sweep
        .as_ref()
        .ok_or("the scenario has no [sweep] section")?)
}

/// Whether the model's outputs are a point in the plane (M = 2: the five-bar, a mechanism
/// file), so that a draw's initial offset is a tip displacement, not a car position.
fn planar(system: &System) -> bool {
    with_system!(system, Mdl, |_, _, _| Mdl::M == 2)
}

/// What a sweep needs of a model: the law's and the plant's model, its draws' plants
/// ([`WithParams`]) and their initial states ([`DrawnStart`]), shared by the worker threads.
trait SweptModel<const N: usize, const L: usize, const M: usize>:
    Model<N, L, M> + InternalModel<N> + WithParams + DrawnStart<N> + Clone + Send + Sync + 'static
{
}

impl<Mo, const N: usize, const L: usize, const M: usize> SweptModel<N, L, M> for Mo where
    Mo: Model<N, L, M>
        + InternalModel<N>
        + WithParams
        + DrawnStart<N>
        + Clone
        + Send
        + Sync
        + 'static
{
}

/// A draw's initial state per model (`[sweep] initial_offset`, `docs/robustness.md`).
trait DrawnStart<const N: usize>: InitialStateOf<N> {
    /// Initial (q, v) of the drawn `plant` with the draw's initial offset `offset`: a planar
    /// model's tip displaced by `offset` from the nominal rest tip, at rest, the internal joint
    /// at its spring rest, assembled in the plant's geometry (`tip-offset`); `initial` and the
    /// table's first state `feedforward` are the car's only.
    fn drawn_start(
        model: &Self,
        plant: &Self,
        rest: &Vector<N>,
        initial: &InitialState,
        feedforward: (Vector<N>, Vector<N>),
        offset: [f64; 2],
    ) -> Result<(Vector<N>, Vector<N>), String> {
        let _ = (initial, feedforward);
        let initial = InitialState::TipOffset { tip_offset: offset };
        Self::initial_state(model, plant, rest, &initial, None).map_err(|e| e.to_string())
    }
}

impl DrawnStart<{ fivebar::N }> for FiveBar {}

impl<const N: usize, const L: usize, const M: usize> DrawnStart<N> for TreeModel<N, L, M> {}

/// The car: the scenario's own initial state with the car position displaced by `offset[0]`.
impl DrawnStart<{ car::N }> for Car {
    fn drawn_start(
        _model: &Self,
        _plant: &Self,
        _rest: &Vector<{ car::N }>,
        initial: &InitialState,
        feedforward: (Vector<{ car::N }>, Vector<{ car::N }>),
        offset: [f64; 2],
    ) -> Result<(Vector<{ car::N }>, Vector<{ car::N }>), String> {
        let (mut q, v) = car_initial(initial, Some(feedforward)).map_err(|e| e.to_string())?;
        q[0] += offset[0];
        Ok((q, v))
    }
}

/// The scenario's `[plant]` with the draw's disturbances (a falsification draw's added step or
/// pulse after the range set's) and noise seed.
fn plant_spec(scenario: &Scenario, draw: &Draw) -> PlantSpec {
    let mut spec = scenario.plant.clone();
    if let Some(d) = draw.disturbance {
        spec.disturbances = vec![d];
    }
    if let Some(added) = draw.falsified.and_then(|f| f.added) {
        spec.disturbances.extend(added.steps());
    }
    spec.noise.seed = draw.noise_seed;
    spec
}

/// The label of a claim, `(H1)` of `(H1) zero dynamics`.
fn claim_label(hypothesis: &'static str) -> &'static str {
    hypothesis
        .split_once(' ')
        .map_or(hypothesis, |(label, _)| label)
}

/// Runs the sweep and writes `sweep.csv`, `sweep.json` and `sweep.svg` into `out`, and, with
/// `doc`, the sweep's block of that Markdown file (with the plot copied beside it).
pub fn sweep_to_files(
    scenario: &Scenario,
    settings: &SweepSettings,
    out: &Path,
    doc: Option<&Path>,
) -> Result<SweepResult, SweepError> {
    let result = run_sweep(scenario, settings)?;
    let output = |path: PathBuf| move |source| SweepError::Output { path, source };
    std::fs::create_dir_all(out).map_err(output(out.to_owned()))?;
    let csv = out.join("sweep.csv");
    std::fs::write(&csv, report::csv(&result)).map_err(output(csv.clone()))?;
    let json = out.join("sweep.json");
    std::fs::write(&json, report::json(&result)).map_err(output(json.clone()))?;
    let svg = out.join("sweep.svg");
    plot::write_svg(&result, &svg).map_err(output(svg.clone()))?;
    if let Some(doc) = doc {
        report::write_doc_block(&result, doc, &svg).map_err(output(doc.to_owned()))?;
    }
    Ok(result)
}
