//! System identification: fit the uncertain coefficients of a boat file to a log of the boat
//! sailing. Grey box: the 4-DOF model of `model` stays as it is, and a documented set of scale
//! factors on its coefficient groups (`Coefficient`) is fitted by Levenberg-Marquardt on the
//! multi-step prediction error of heading, heel, speeds and rates. The log comes from the
//! project's CSV, a `.tlog` or the flight controller's DataFlash `.BIN` (read at the edge), and is checked first: a log that cannot
//! identify the boat is refused with what it lacks. Everything here is pure; files are read
//! and written by the command line.

mod bin_log;
mod coefficients;
mod csv_log;
mod dataflash;
mod fit;
mod log;
mod manoeuvre;
mod missions;
mod pipeline;
mod predict;
mod report;
mod reported_inputs;
mod servo_outputs;
mod sim_log;
mod tlog;
mod uncertainty;

pub use bin_log::{parse_bin, BinLog, BinLogError, Lacking, Needed, MAX_SKIPPED_SHARE, NEEDED};
pub use coefficients::{BaseBoat, Coefficient, ScaleError, Scales};
pub use csv_log::{parse_csv_log, CsvLogError};
pub use dataflash::{looks_like_dataflash, DataFlash, Format, Integrity, Record, Truncated, Value};
pub use fit::{fit, FitConfig, FitError, FitResult};
pub use log::{FitLog, LogProblem, LogRequirements, LogSample};
pub use manoeuvre::{Manoeuvre, ManoeuvreConfig};
pub use missions::{four_point_starts, run_with_model, score, MissionScore, START_SPREAD_M};
pub use pipeline::{identify, needs, Held, Identification, IdentifyError};
pub use predict::{predict, PredictionConfig, CHANNELS};
pub use report::{fit_figure_svg, identified_boat_toml, report_markdown};
pub use servo_outputs::{
    NoServoFunction, ServoChannels, FUNCTION_GROUND_STEERING, FUNCTION_MAINSAIL,
};
pub use sim_log::{add_noise, from_series, manoeuvre_wind, sail_manoeuvre, SensorNoise};
pub use tlog::{parse_tlog, TlogError, MAX_SERVO_INTERVAL_MS, SAMPLE_INTERVAL_MS};
pub use uncertainty::{
    robust_covariance, uncertainty, Estimate, Uncertainty, BLOCK_WINDOWS, CORRELATION_FLAG,
    IDENTIFIED_HALF_WIDTH,
};
