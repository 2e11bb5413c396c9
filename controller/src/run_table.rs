//! The feedforward table of a run: read from a file (checked against the scenario's model,
//! reference and horizon) or, without one, generated in memory at setup. Used by `simulate`,
//! by the launcher of `funnelrt run` (which solves it once and hands the file to both
//! processes) and by the controller process started alone.

use std::path::PathBuf;
use std::sync::Arc;

use funnelrt_shared::scenario::Scenario;
use funnelrt_shared::table::{FeedforwardTable, Interpolation, TableError};

use crate::feedforward::{FeedforwardError, GeneratorOptions, generate};
use crate::feedforward_law::LookupPoint;

/// How a run gets and reads its feedforward table.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FeedforwardOptions {
    /// Table file to use; `None`: generate it in memory with the default generator options.
    pub table: Option<PathBuf>,
    /// Where in the hold interval u_ff is read (default: the middle).
    pub lookup: LookupPoint,
    /// Interpolation between table rows (default: linear).
    pub interpolation: Interpolation,
}

/// Why a run's feedforward could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum FeedforwardSetupError {
    /// The table file was refused.
    #[error(transparent)]
    Table(#[from] TableError),
    /// The table could not be generated.
    #[error("generating the feedforward: {0}")]
    Generate(#[from] FeedforwardError),
}

/// The table of a run: read from `opts.table` (refused if built for another model, reference or
/// horizon) or generated now.
pub fn table_for_run(
    scenario: &Scenario,
    opts: &FeedforwardOptions,
) -> Result<Arc<FeedforwardTable>, FeedforwardSetupError> {
    let table = match &opts.table {
        Some(path) => FeedforwardTable::read_for_scenario(path, scenario)?,
        None => {
            let table = generate(scenario, &GeneratorOptions::default(), &mut |_| {})?.table;
            table.check_scenario_dimensions(scenario)?;
            table
        }
    };
    Ok(Arc::new(table))
}
