//! The shared 32-byte MAVLink 2 signing key of the ground link, as 64 hex digits in a file
//! only its owner can read (mode 0600). `air keygen` writes it; `air` and `gcs-tui` read it.

use std::io::{Read, Write};
use std::os::unix::fs::{DirBuilderExt, MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};

/// A key file that cannot be written or used. Each message names the file and the fix;
/// none ever contains the key.
#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    #[error("{0} exists; pass --force to replace it (both ends then need the new key)")]
    Exists(PathBuf),
    #[error("cannot {action} {path}")]
    Io {
        action: &'static str,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not a key (64 hex digits expected); make one with `air keygen --out {path}`")]
    NotAKey { path: PathBuf },
    #[error(
        "{path} is readable by others (mode {mode:04o}); anyone who can read it can command the vehicle: \
         run `chmod 600 {path}`"
    )]
    TooOpen { path: PathBuf, mode: u32 },
}

type Result<T> = std::result::Result<T, KeyError>;

fn io(action: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> KeyError {
    let path = path.to_path_buf();
    move |source| KeyError::Io { action, path, source }
}

/// Where both ends look for the key when none is named:
/// `$XDG_CONFIG_HOME/ibvs-drone/ground.key`, else `~/.config/ibvs-drone/ground.key`.
pub fn default_key_path() -> std::path::PathBuf {
    let base = std::env::var_os("XDG_CONFIG_HOME")
        .filter(|v| !v.is_empty())
        .map(std::path::PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| std::path::PathBuf::from(h).join(".config")))
        .unwrap_or_else(|| std::path::PathBuf::from("."));
    base.join("ibvs-drone").join("ground.key")
}

/// Writes a new key (and its folder, mode 0700 where it is created); refuses to replace an existing file unless `force`.
pub fn write_key(path: &Path, force: bool) -> Result<()> {
    if path.exists() && !force {
        return Err(KeyError::Exists(path.to_path_buf()));
    }
    let mut key = [0u8; 32];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut key))
        .map_err(io("read", Path::new("/dev/urandom")))?;
    let hex: String = key.iter().map(|b| format!("{b:02x}")).collect();
    if force && path.exists() {
        std::fs::remove_file(path).map_err(io("replace", path))?;
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty() && !d.exists()) {
        std::fs::DirBuilder::new().recursive(true).mode(0o700).create(dir).map_err(io("create", dir))?;
    }
    let mut f =
        std::fs::OpenOptions::new().write(true).create_new(true).mode(0o600).open(path).map_err(io("create", path))?;
    writeln!(f, "{hex}").map_err(io("write", path))?;
    Ok(())
}

/// Reads a key file written by [`write_key`]; the error names the file and the fix.
pub fn read_key(path: &Path) -> Result<[u8; 32]> {
    let mode = std::fs::metadata(path).map_err(io("read key file", path))?.mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(KeyError::TooOpen { path: path.to_path_buf(), mode });
    }
    let text = std::fs::read_to_string(path).map_err(io("read key file", path))?;
    let hex = text.trim();
    if hex.len() != 64 || !hex.bytes().all(|c| c.is_ascii_hexdigit()) {
        return Err(KeyError::NotAKey { path: path.to_path_buf() });
    }
    let mut key = [0u8; 32];
    for (i, k) in key.iter_mut().enumerate() {
        *k = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16)
            .map_err(|_| KeyError::NotAKey { path: path.to_path_buf() })?;
    }
    Ok(key)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    #[test]
    fn keys_are_private_random_and_round_trip() {
        let dir = std::env::temp_dir().join(format!("ibvs-keygen-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("tmp");
        let (a, b) = (dir.join("a.key"), dir.join("b.key"));
        write_key(&a, false).expect("write");
        write_key(&b, false).expect("write");
        let mode = std::fs::metadata(&a).expect("meta").permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
        assert_ne!(read_key(&a).expect("read"), read_key(&b).expect("read"));
        assert!(write_key(&a, false).expect_err("exists").to_string().contains("--force"));
        let before = read_key(&a).expect("read");
        write_key(&a, true).expect("forced");
        assert_ne!(before, read_key(&a).expect("read"));
        std::fs::write(&b, "not hex").expect("write");
        assert!(read_key(&b).expect_err("bad").to_string().contains("64 hex digits"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_key_others_can_read_is_refused_with_the_fix_and_without_the_key() {
        let dir = std::env::temp_dir().join(format!("ibvs-keymode-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("tmp");
        let k = dir.join("open.key");
        write_key(&k, false).expect("write");
        let hex = std::fs::read_to_string(&k).expect("read");
        std::fs::set_permissions(&k, std::fs::Permissions::from_mode(0o644)).expect("chmod");
        let e = read_key(&k).expect_err("group/world readable").to_string();
        assert!(e.contains("chmod 600"), "{e}");
        assert!(!e.contains(hex.trim()), "the message must not show the key");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
