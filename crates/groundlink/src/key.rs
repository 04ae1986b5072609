//! The shared 32-byte MAVLink 2 signing key of the ground link, as 64 hex digits in a file
//! only its owner can read (mode 0600). `air keygen` writes it; `air` and `gcs-tui` read it.

use std::io::{Read, Write};
use std::os::unix::fs::{DirBuilderExt, OpenOptionsExt};
use std::path::Path;

use anyhow::{Context, Result, bail};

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
        bail!("{} exists; pass --force to replace it (both ends then need the new key)", path.display());
    }
    let mut key = [0u8; 32];
    std::fs::File::open("/dev/urandom").and_then(|mut f| f.read_exact(&mut key)).context("reading /dev/urandom")?;
    let hex: String = key.iter().map(|b| format!("{b:02x}")).collect();
    if force && path.exists() {
        std::fs::remove_file(path).with_context(|| format!("replacing {}", path.display()))?;
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty() && !d.exists()) {
        std::fs::DirBuilder::new()
            .recursive(true)
            .mode(0o700)
            .create(dir)
            .with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
        .with_context(|| format!("cannot create {}", path.display()))?;
    writeln!(f, "{hex}").with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Reads a key file written by [`write_key`]; the error names the file and the fix.
pub fn read_key(path: &Path) -> Result<[u8; 32]> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read key file {}", path.display()))?;
    let hex = text.trim();
    if hex.len() != 64 || !hex.bytes().all(|c| c.is_ascii_hexdigit()) {
        bail!(
            "{}: not a key (64 hex digits expected); make one with `air keygen --out {}`",
            path.display(),
            path.display()
        );
    }
    let mut key = [0u8; 32];
    for (i, k) in key.iter_mut().enumerate() {
        *k = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).context("hex digit")?;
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
}
