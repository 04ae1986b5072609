//! `air eval`: the mission over many seeded arenas, in lockstep.
//!
//! | module | what it holds |
//! |---|---|
//! | [`spec`] | the distribution arenas are drawn from (a TOML file with defaults) |
//! | [`arenas`] | seeded, checked arenas with their mission files (`air eval gen`) |
//! | [`run`] | one shard of a folder of cases, one JSON line per flight (`air eval run`) |
//! | [`report`] | rates with Wilson intervals, the paper's comparison, failures, plots (`air eval report`) |

pub mod arenas;
pub mod movers;
pub mod report;
pub mod run;
pub mod spec;

use std::path::Path;

use std::collections::BTreeMap;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use crate::eval::spec::Spec;

/// What `air eval gen` did: how many cases it wrote, how many are within the assumptions,
/// the seeds whose layout had no flyable placement, and the placements rejected.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Generation {
    pub seeds: Vec<u64>,
    pub written: usize,
    pub within_assumptions: usize,
    /// Seeds left out, each with why (its layout and the checks its placements failed).
    pub infeasible: Vec<String>,
    /// Placements tried over all cases, and those rejected, by the check that failed.
    pub placements_tried: u64,
    pub rejected: BTreeMap<String, u64>,
    /// Layouts drawn and cases written, by gate count and by cylinders on a leg: the
    /// distribution drawn from the spec beside the one flown.
    pub drawn_gates: BTreeMap<String, u64>,
    pub written_gates: BTreeMap<String, u64>,
    pub drawn_leg_cylinders: BTreeMap<String, u64>,
    pub written_leg_cylinders: BTreeMap<String, u64>,
}

/// The file beside the cases that says how they were drawn.
pub const GENERATION_FILE: &str = "generation.toml";

/// Writes the cases of seeds `seed..seed + count` into `out` (one folder each, with
/// arena.toml, mission.toml and case.toml) and `generation.toml` beside them. A seed whose
/// layout has no flyable placement is left out and named, never replaced by an easier draw.
pub fn generate_cases(spec: &Spec, count: u64, seed: u64, out: &Path) -> Result<Generation> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut record = Generation { seeds: vec![seed, seed + count], ..Generation::default() };
    let key = |n: usize| format!("{n:02}");
    for s in seed..seed + count {
        let g = match arenas::generate(spec, s) {
            Ok(g) => g,
            Err(e) => {
                *record.drawn_gates.entry(key(e.layout.gates)).or_default() += 1;
                for n in &e.layout.cylinders {
                    *record.drawn_leg_cylinders.entry(key(*n)).or_default() += 1;
                }
                for (why, n) in &e.rejected {
                    *record.rejected.entry((*why).to_string()).or_default() += u64::from(*n);
                }
                record.placements_tried += u64::from(arenas::ATTEMPTS);
                record.infeasible.push(e.to_string());
                continue;
            }
        };
        *record.drawn_gates.entry(key(g.case.gates)).or_default() += 1;
        *record.written_gates.entry(key(g.case.gates)).or_default() += 1;
        for n in &g.case.obstacles_per_leg {
            *record.drawn_leg_cylinders.entry(key(*n)).or_default() += 1;
            *record.written_leg_cylinders.entry(key(*n)).or_default() += 1;
        }
        for (why, n) in &g.rejected {
            *record.rejected.entry((*why).to_string()).or_default() += u64::from(*n);
        }
        record.placements_tried += u64::from(g.case.placements_tried);
        let dir = out.join(&g.case.name);
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let write = |name: &str, text: String| {
            std::fs::write(dir.join(name), text).with_context(|| format!("cannot write {}", dir.join(name).display()))
        };
        write("arena.toml", toml::to_string(&g.arena).context("arena as TOML")?)?;
        write("mission.toml", g.mission.to_toml())?;
        write("case.toml", toml::to_string(&g.case).context("case as TOML")?)?;
        record.written += 1;
        record.within_assumptions += usize::from(g.case.within_assumptions);
    }
    let path = out.join(GENERATION_FILE);
    let text = toml::to_string(&record).context("the generation record as TOML")?;
    std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(record)
}

/// The generation record of a cases folder, if it has one.
pub fn read_generation(dir: &Path) -> Result<Option<Generation>> {
    let path = dir.join(GENERATION_FILE);
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
    Ok(Some(toml::from_str(&text).with_context(|| format!("{}: not a generation record", path.display()))?))
}
