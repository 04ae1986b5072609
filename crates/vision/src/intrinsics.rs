//! Camera intrinsics files: OpenCV FileStorage YAML or ROS camera_info YAML (the parsing
//! and the model are `common::camera`'s; this reads the file and names it in errors).

use std::path::Path;

use common::camera::CameraIntrinsics;

use crate::error::{Error, Result};

/// Loads intrinsics from a YAML file; the error names the file and the field.
pub fn load_intrinsics(path: &Path) -> Result<CameraIntrinsics> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io("read intrinsics", path, e))?;
    CameraIntrinsics::from_yaml_str(&text).map_err(|source| Error::Intrinsics { path: path.to_path_buf(), source })
}
