//! Which plant `funnelrt run` starts behind the controller (`--plant`), and how: our plant
//! process with one of its variants, a recorded run replayed by it, or a plant in Python
//! (`python/plant_mujoco.py`: benchmark B or the scenario's mechanism file in MuJoCo;
//! `python/plant_a1.py`: benchmark A). Every one speaks docs/protocol.md; the controller is not told which it faces.

use std::path::PathBuf;
use std::process::{Child, Command};

use funnelrt_plant::initial::InitialStateOf;
use funnelrt_plant_process::replay::ReplayPlant;
use funnelrt_shared::model::car::Car;
use funnelrt_shared::model::fivebar::FiveBar;
use funnelrt_shared::model::tree::TreeModel;
use funnelrt_shared::model::{Dimensions, Vector};
use funnelrt_shared::scenario::{InitialState, Scenario, System};
use funnelrt_shared::table::FeedforwardTable;
use funnelrt_shared::with_system;

use funnelrt_plant_process::cli::PlantChoice;

/// The Python package versions the Python plants need (the iceoryx2 of the Rust crate).
pub const PYTHON_INSTALL: &str = "python3 -m pip install mujoco iceoryx2==0.9.3";

/// The plant of a run (`funnelrt run --plant`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum PlantSelection {
    /// Our plant process (`funnelrt plant --plant CHOICE`).
    Ours(PlantChoice),
    /// MuJoCo (`python/plant_mujoco.py`): benchmark B or the scenario's mechanism file, the scenario's plant.
    Mujoco,
    /// Benchmark A in Python (`python/plant_a1.py`).
    Python,
    /// Our plant process publishing the states of a recorded `controller.csv` or `plant.csv`
    /// (`--replay`).
    Replay(PathBuf),
}

impl std::str::FromStr for PlantSelection {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        use clap::ValueEnum;
        if let Some(path) = text.strip_prefix("replay:") {
            if path.is_empty() {
                return Err("replay: needs a path, e.g. replay:out/b-run/plant.csv".into());
            }
            return Ok(Self::Replay(PathBuf::from(path)));
        }
        match text {
            "mujoco" => Ok(Self::Mujoco),
            "python" => Ok(Self::Python),
            _ => PlantChoice::from_str(text, false)
                .map(Self::Ours)
                .map_err(|_| {
                    format!(
                        "`{text}`: allowed are scenario, nominal, perturbed, disturbed, noisy, \
                     mujoco, python, replay:<controller.csv or plant.csv>"
                    )
                }),
        }
    }
}

impl PlantSelection {
    /// The name as written on the command line.
    pub fn name(&self) -> String {
        match self {
            Self::Ours(choice) => choice_name(*choice).to_owned(),
            Self::Mujoco => "mujoco".into(),
            Self::Python => "python".into(),
            Self::Replay(path) => format!("replay:{}", path.display()),
        }
    }
}

fn choice_name(choice: PlantChoice) -> &'static str {
    match choice {
        PlantChoice::Scenario => "scenario",
        PlantChoice::Nominal => "nominal",
        PlantChoice::Perturbed => "perturbed",
        PlantChoice::Disturbed => "disturbed",
        PlantChoice::Noisy => "noisy",
    }
}

/// What a plant command needs from the launcher.
pub struct PlantLaunch<'a> {
    /// The scenario file.
    pub scenario_path: &'a std::path::Path,
    /// The loaded scenario.
    pub scenario: &'a Scenario,
    /// Service prefix.
    pub prefix: &'a str,
    /// Output directory.
    pub out: &'a std::path::Path,
    /// Core of the plant.
    pub core: usize,
    /// Keep the plant SCHED_OTHER (`--no-rt`).
    pub no_rt: bool,
    /// The run's feedforward table file, solved once by the launcher (a plant that starts on the
    /// table's initial state takes it from there).
    pub table: Option<&'a std::path::Path>,
}

/// Checks, before any setup work (the feedforward solve), that `selection` can run behind
/// `scenario` (loaded from `scenario_path`): the Python plant is benchmark A (a car), MuJoCo's
/// is benchmark B (a five-bar), and a replay file exists and is a `controller.csv` or
/// `plant.csv` of the scenario's model (its columns). Refusals in words, naming the file.
pub fn check_selection(
    selection: &PlantSelection,
    scenario: &Scenario,
    scenario_path: &std::path::Path,
) -> anyhow::Result<()> {
    let car = python_plant_of(&scenario.system) == PythonPlant::A1;
    match selection {
        PlantSelection::Ours(_) => Ok(()),
        PlantSelection::Python if !car => anyhow::bail!(
            "--plant python is benchmark A (python/plant_a1.py): {} is not a car scenario \
             (for a five-bar scenario: --plant mujoco)",
            scenario_path.display()
        ),
        PlantSelection::Mujoco if car => anyhow::bail!(
            "--plant mujoco is benchmark B or a mechanism file (python/plant_mujoco.py): {} is \
             a car scenario (for a car scenario: --plant python)",
            scenario_path.display()
        ),
        PlantSelection::Python | PlantSelection::Mujoco => Ok(()),
        PlantSelection::Replay(path) => {
            let file = std::fs::File::open(path).map_err(|e| {
                anyhow::anyhow!("--plant replay:{}: cannot be read ({e})", path.display())
            })?;
            let input = std::io::BufReader::new(file);
            let read = with_system!(&scenario.system, Mdl, |_, _, _| {
                ReplayPlant::<{ Mdl::N }, { Mdl::M }>::read_csv(input).map(|_| ())
            });
            read.map_err(|e| {
                anyhow::anyhow!(
                    "--plant replay:{}: not a recording of {}'s model ({e}); give the \
                     controller.csv or plant.csv of a run of a scenario of the same system",
                    path.display(),
                    scenario_path.display()
                )
            })
        }
    }
}

/// The command that starts an external plant for `scenario` on `prefix`, as the launcher
/// suggests it with `--external-plant`: benchmark A's Python plant for a car, MuJoCo's for a
/// five-bar.
pub fn external_plant_hint(
    scenario: &Scenario,
    scenario_path: &std::path::Path,
    prefix: &str,
) -> String {
    match python_plant_of(&scenario.system) {
        PythonPlant::A1 => format!(
            "python3 python/plant_a1.py {} --services {prefix}",
            scenario_path.display()
        ),
        PythonPlant::Mujoco => format!(
            "python3 python/plant_mujoco.py {} --services {prefix} --q0=.. --v0=.. \
             (docs/protocol.md)",
            scenario_path.display()
        ),
    }
}

/// The Python plant that simulates a model: benchmark A's own (`python/plant_a1.py`) for the
/// car, MuJoCo (`python/plant_mujoco.py`) for the five-bar and every mechanism file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum PythonPlant {
    /// `python/plant_a1.py` (`--plant python`).
    A1,
    /// `python/plant_mujoco.py` (`--plant mujoco`).
    Mujoco,
}

/// The Python plant of each model kind, one way per model.
trait PythonPlantOf {
    /// The script that simulates this model.
    const PYTHON: PythonPlant;
}

impl PythonPlantOf for Car {
    const PYTHON: PythonPlant = PythonPlant::A1;
}

impl PythonPlantOf for FiveBar {
    const PYTHON: PythonPlant = PythonPlant::Mujoco;
}

impl<const N: usize, const L: usize, const M: usize> PythonPlantOf for TreeModel<N, L, M> {
    const PYTHON: PythonPlant = PythonPlant::Mujoco;
}

/// The Python plant of the scenario's model.
fn python_plant_of(system: &System) -> PythonPlant {
    with_system!(system, Mdl, |_, _, _| <Mdl as PythonPlantOf>::PYTHON)
}

/// The command that starts `selection`. `ours` is our plant process's command with the
/// arguments it shares with the controller (scenario, services, out, core, wait).
pub fn plant_command(
    selection: &PlantSelection,
    launch: &PlantLaunch,
    mut ours: Command,
) -> anyhow::Result<Command> {
    match selection {
        PlantSelection::Ours(choice) => {
            ours.args(["--plant", choice_name(*choice)]);
            Ok(ours)
        }
        PlantSelection::Replay(path) => {
            ours.arg("--replay").arg(path);
            Ok(ours)
        }
        PlantSelection::Python => {
            if python_plant_of(&launch.scenario.system) != PythonPlant::A1 {
                anyhow::bail!(
                    "--plant python is benchmark A (python/plant_a1.py): {} is not a car scenario",
                    launch.scenario_path.display()
                );
            }
            python_plant(launch, "plant_a1.py", "iceoryx2")
        }
        PlantSelection::Mujoco => {
            let (q0, v0) = mujoco_initial_state(launch)?;
            let mut cmd = python_plant(launch, "plant_mujoco.py", "iceoryx2, mujoco")?;
            // `--opt=value`: a value that starts with a minus sign is not taken for an option.
            cmd.arg(format!("--q0={q0}")).arg(format!("--v0={v0}"));
            Ok(cmd)
        }
    }
}

fn join<const N: usize>(x: &Vector<N>) -> String {
    x.iter()
        .map(|v| format!("{v:?}"))
        .collect::<Vec<_>>()
        .join(",")
}

/// Where the Python plants are: `FUNNELRT_PYTHON_DIR`, else this source tree's `python/`.
fn python_dir() -> PathBuf {
    std::env::var_os("FUNNELRT_PYTHON_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/python")))
}

/// `python3 SCRIPT SCENARIO --services P --out DIR --core C [--no-rt]`, after checking that the
/// interpreter (`FUNNELRT_PYTHON`, else `python3`) starts and imports `modules`.
fn python_plant(launch: &PlantLaunch, script: &str, modules: &str) -> anyhow::Result<Command> {
    let python = std::env::var("FUNNELRT_PYTHON").unwrap_or_else(|_| "python3".into());
    let script = python_dir().join(script);
    if !script.exists() {
        anyhow::bail!(
            "{} not found (set FUNNELRT_PYTHON_DIR to the directory of the Python plants)",
            script.display()
        );
    }
    let probe = Command::new(&python)
        .args(["-c", &format!("import {modules}")])
        .output()
        .map_err(|e| {
            anyhow::anyhow!(
                "cannot start `{python}` ({e}): install Python 3.11+ or set FUNNELRT_PYTHON, \
                 then `{PYTHON_INSTALL}`"
            )
        })?;
    if !probe.status.success() {
        let why = String::from_utf8_lossy(&probe.stderr);
        anyhow::bail!(
            "`{python}` cannot import {modules} ({}): install them with `{PYTHON_INSTALL}`",
            why.lines().last().unwrap_or("import failed")
        );
    }
    let mut cmd = Command::new(python);
    cmd.arg(script)
        .arg(launch.scenario_path)
        .args(["--services", launch.prefix])
        .arg("--out")
        .arg(launch.out)
        .args(["--core", &launch.core.to_string()]);
    if launch.no_rt {
        cmd.arg("--no-rt");
    }
    Ok(cmd)
}

/// The initial state our plant process would start the scenario's plant from, as the
/// comma-separated `--q0` and `--v0` of `python/plant_mujoco.py` (benchmark B or a mechanism
/// file; a car is refused).
fn mujoco_initial_state(launch: &PlantLaunch) -> anyhow::Result<(String, String)> {
    let scenario = launch.scenario;
    if python_plant_of(&scenario.system) != PythonPlant::Mujoco {
        anyhow::bail!(
            "--plant mujoco is benchmark B or a mechanism file (python/plant_mujoco.py): {} is a car scenario",
            launch.scenario_path.display()
        );
    }
    let table = match (&scenario.plant.initial, launch.table) {
        (InitialState::Feedforward, Some(path)) => {
            Some(FeedforwardTable::read_for_scenario(path, scenario)?)
        }
        (InitialState::Feedforward, None) => {
            anyhow::bail!(
                "the plant starts on the feedforward's initial state and the run has no table"
            )
        }
        _ => None,
    };
    with_system!(&scenario.system, |model, plant, rest| {
        let (q0, v0) = InitialStateOf::initial_state(
            model,
            plant,
            rest,
            &scenario.plant.initial,
            table.as_ref().map(|t| t.initial_state()),
        )?;
        Ok((join(&q0), join(&v0)))
    })
}

/// Starts `cmd` as the plant.
pub fn start(mut cmd: Command) -> anyhow::Result<Child> {
    super::parent_death::die_with_launcher(&mut cmd);
    cmd.stdin(std::process::Stdio::null())
        .spawn()
        .map_err(|e| anyhow::anyhow!("cannot start the plant process: {e}"))
}
