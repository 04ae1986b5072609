//! What a flight is set up with, read from files: the mission file, the camera intrinsics
//! it names, and a new run folder. Errors name the file and the field.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use common::camera::CameraIntrinsics;
use common::config::Config;

/// The mission file at `path`, parsed and range-checked; `None`: the built-in defaults.
pub fn load_config(path: Option<&Path>) -> Result<Config> {
    match path {
        None => Ok(Config::default()),
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
            Ok(Config::from_toml_str(&text, &p.display().to_string())?)
        }
    }
}

/// The intrinsics the mission file `file` names in `camera.intrinsics` (empty: the D435i's
/// colour camera at 640x480).
pub fn intrinsics_of(config: &Config, file: &Path) -> Result<CameraIntrinsics> {
    if config.camera.intrinsics.is_empty() {
        return Ok(CameraIntrinsics::d435i_640x480());
    }
    vision::intrinsics::load_intrinsics(Path::new(&config.camera.intrinsics))
        .with_context(|| format!("camera.intrinsics in {}", file.display()))
}

/// A new run folder under `runs/` that no earlier run used (`runs/PREFIX-<unix time>`).
pub fn new_run_dir(prefix: &str) -> PathBuf {
    let stamp = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let base = PathBuf::from(format!("runs/{prefix}-{stamp}"));
    (1..)
        .map(|k| if k == 1 { base.clone() } else { PathBuf::from(format!("{}-{k}", base.display())) })
        .find(|p| !p.exists())
        .unwrap_or(base)
}
