//! `air eval` (feature `sim`): the mission over many seeded arenas, in lockstep.
//!
//! | module | what it holds |
//! |---|---|
//! | [`spec`] | the distribution arenas are drawn from (a TOML file with defaults) |
//! | [`arenas`] | seeded, checked arenas with their mission files (`air eval gen`) |
//! | [`run`] | one shard of a folder of cases, one JSON line per flight (`air eval run`) |
//! | [`report`] | rates with Wilson intervals, the paper's comparison, failures, plots (`air eval report`) |

pub mod arenas;
pub mod report;
pub mod run;
pub mod spec;

use std::path::Path;

use anyhow::{Context, Result};

use crate::eval::spec::Spec;

/// Writes `count` cases from seeds `seed..seed + count` into `out` (one folder each, with
/// arena.toml, mission.toml and case.toml); returns how many arenas are within the
/// assumptions.
pub fn generate_cases(spec: &Spec, count: u64, seed: u64, out: &Path) -> Result<usize> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut within = 0;
    for s in seed..seed + count {
        let g = arenas::generate(spec, s).map_err(anyhow::Error::msg)?;
        let dir = out.join(&g.case.name);
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let write = |name: &str, text: String| {
            std::fs::write(dir.join(name), text).with_context(|| format!("cannot write {}", dir.join(name).display()))
        };
        write("arena.toml", toml::to_string(&g.arena).context("arena as TOML")?)?;
        write("mission.toml", g.mission.to_toml())?;
        write("case.toml", toml::to_string(&g.case).context("case as TOML")?)?;
        within += usize::from(g.case.within_assumptions);
    }
    Ok(within)
}
