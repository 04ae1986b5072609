//! Where a lockstep run's work goes: a thread pool, or the calling thread alone.

use anyhow::Result;

/// Where a run's work goes: the control step and the renderer's bands are tasks of a pool
/// of `threads` threads (0: one per core, at most four), so a thread done with one takes
/// the other's work and no third thread competes for the cores; with one thread, the
/// calling thread does it all (a pool of one would cost a hand-over and a wake-up for every
/// frame, and its work would be the same, in the same order).
pub(crate) enum Exec {
    Pool(rayon::ThreadPool),
    Inline,
}

impl Exec {
    pub(crate) fn new(threads: usize) -> Result<Exec> {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get()).min(4);
        let threads = if threads == 0 { cores } else { threads };
        if threads == 1 {
            return Ok(Exec::Inline);
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("lockstep-{i}"))
            .build()
            .map(Exec::Pool)
            .map_err(|e| anyhow::anyhow!("cannot start the lockstep threads: {e}"))
    }

    pub(crate) fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        match self {
            Exec::Pool(p) => p.install(f),
            Exec::Inline => f(),
        }
    }

    pub(crate) fn join<RA: Send, RB: Send>(
        &self,
        a: impl FnOnce() -> RA + Send,
        b: impl FnOnce() -> RB + Send,
    ) -> (RA, RB) {
        match self {
            Exec::Pool(p) => p.join(a, b),
            Exec::Inline => (a(), b()),
        }
    }

    /// Whether the renderer may split a frame into tasks.
    pub(crate) fn parallel(&self) -> bool {
        matches!(self, Exec::Pool(_))
    }
}
