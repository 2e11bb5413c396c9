//! Scenario B-nominal set up once the way a funnelrt run sets it up: the scenario file, its
//! feedforward table (generated in memory, as `funnelrt run` does without `--table`), the best
//! law this build has for it, the plant at the scenario's initial state. Every row that does
//! control work (the funnelrt round trips, the compute rows) runs this.

use std::sync::Arc;

use funnelrt_controller::ControlLaw;
use funnelrt_controller::choice::{ControllerChoice, control_law};
use funnelrt_controller::run_table::{FeedforwardOptions, table_for_run};
use funnelrt_plant::initial::fivebar_initial;
use funnelrt_plant::{PlantConfig, PlantState, SimulatedPlant};
use funnelrt_shared::model::Vector;
use funnelrt_shared::model::fivebar::FiveBar;
use funnelrt_shared::scenario::{Scenario, System, rest_output};
use funnelrt_shared::table::FeedforwardTable;
use funnelrt_shared::time::Nanos;

/// The scenario file, relative to the workspace root.
pub const SCENARIO: &str = "scenarios/b-nominal.toml";

/// Coordinates, inputs/outputs of the five-bar.
pub const N: usize = 5;
/// Inputs and outputs of the five-bar.
pub const M: usize = 2;

/// The simulated plant of B.
pub type BPlant = SimulatedPlant<FiveBar, N, 2, M>;

/// Scenario B with its table and law choice.
pub struct B {
    /// The scenario.
    pub sc: Scenario,
    /// Its feedforward table.
    pub table: Arc<FeedforwardTable>,
    /// The law the rows run: the best this build has (ff+fb when it has it).
    pub choice: ControllerChoice,
}

impl B {
    /// Loads the scenario and generates its table.
    pub fn load() -> Result<Self, String> {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(SCENARIO);
        let sc = Scenario::load(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let table = table_for_run(&sc, &FeedforwardOptions::default())
            .map_err(|e| format!("{SCENARIO}: {e}"))?;
        let choice = ControllerChoice::FfFb;
        Ok(Self { sc, table, choice })
    }

    /// The controller's model, its rest configuration and the plant's model.
    pub fn fivebar(&self) -> Result<(&FiveBar, &Vector<N>, &FiveBar), String> {
        match &self.sc.system {
            System::FiveBar { model, plant, rest } => Ok((model, rest, plant)),
            _ => Err(format!("{SCENARIO} is not a five-bar scenario")),
        }
    }

    /// The control period.
    pub fn period(&self) -> Nanos {
        Nanos::from_secs_f64(self.sc.control_period())
    }

    /// A fresh instance of the law [`Self::choice`], built against the nominal model.
    pub fn law(&self) -> Result<Box<dyn ControlLaw<N, M>>, String> {
        let (model, rest, _) = self.fivebar()?;
        let reference = self.sc.reference(rest_output(model, rest));
        let opts = FeedforwardOptions::default();
        control_law(
            self.choice,
            &self.sc,
            model,
            &reference,
            Some(&self.table),
            &opts,
        )
        .map_err(|e| e.to_string())
    }

    /// The plant's initial state (the table's first row for `kind = "feedforward"`).
    pub fn initial(&self) -> Result<PlantState<N>, String> {
        let (model, rest, plant) = self.fivebar()?;
        let ff = Some(self.table.initial_state::<N>());
        let (q, v) = fivebar_initial(model, plant, rest, &self.sc.plant.initial, ff)
            .map_err(|e| e.to_string())?;
        Ok(PlantState {
            t: Nanos::from_secs_f64(self.sc.horizon[0]),
            q,
            v,
        })
    }

    /// The simulated plant at [`Self::initial`].
    pub fn plant(&self) -> Result<BPlant, String> {
        let (_, _, plant) = self.fivebar()?;
        SimulatedPlant::new(
            *plant,
            &PlantConfig::from_spec(&self.sc.plant),
            self.initial()?,
        )
        .map_err(|e| e.to_string())
    }
}
