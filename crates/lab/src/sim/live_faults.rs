//! Faults in the real-time simulation (`air sim --fault KIND@T[+D]` without `--lockstep`):
//! the same kinds and the same timing as in lockstep, injected where the real thing would
//! fail. The simulated PX4's thread loses datagrams at its UDP endpoint (`px4-link`,
//! `px4-heartbeat`), drains its battery, takes over as a pilot would, or blows a gust; the
//! simulated camera stalls, drops, blacks out frames or leaves a tag unprinted; the depth
//! engine stalls or returns garbage; the ground link goes silent. Time is counted from
//! takeoff, which the simulated PX4 marks when the armed vehicle leaves the ground.

use std::sync::{Arc, Mutex};

use common::rng::{SplitMix64, Stream};
use sim::faults::{FaultKind, FaultPlan};
use vision::camera::Frame;
use vision::depth::DepthMap;

use flight::clock::Clock;
use flight::depth::DepthEngine;
use flight::runtime::lock;

/// The faults of one real-time flight, shared by the threads that inject them.
pub struct LiveFaults {
    plan: FaultPlan,
    clock: Arc<dyn Clock>,
    takeoff_s: Mutex<Option<f64>>,
    /// Which faults of the plan were active when last looked at, for the run folder.
    on: Mutex<Vec<bool>>,
    events: Mutex<Vec<(f64, String)>>,
    rng: Mutex<SplitMix64>,
}

impl std::fmt::Debug for LiveFaults {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveFaults").field("plan", &self.plan).field("takeoff_s", &*lock(&self.takeoff_s)).finish()
    }
}

impl LiveFaults {
    pub fn new(plan: FaultPlan, clock: Arc<dyn Clock>, seed: u64) -> Arc<LiveFaults> {
        let n = plan.faults.len();
        let events = plan.faults.iter().map(|f| (0.0, format!("fault planned: {f} (seconds after takeoff)"))).collect();
        Arc::new(LiveFaults {
            plan,
            clock,
            takeoff_s: Mutex::new(None),
            on: Mutex::new(vec![false; n]),
            events: Mutex::new(events),
            rng: Mutex::new(SplitMix64::new(Stream::Faults.seed(seed))),
        })
    }

    pub fn is_empty(&self) -> bool {
        self.plan.is_empty()
    }

    /// The planned faults.
    pub fn faults(&self) -> &[sim::faults::Fault] {
        &self.plan.faults
    }

    /// Seconds since takeoff (`None` before it).
    pub fn since_takeoff(&self) -> Option<f64> {
        lock(&self.takeoff_s).map(|t| self.clock.now_s() - t)
    }

    /// The vehicle left the ground: the faults' clock starts (once).
    pub fn mark_takeoff(&self) {
        let mut t = lock(&self.takeoff_s);
        if t.is_none() {
            *t = Some(self.clock.now_s());
        }
    }

    /// Whether a fault of exactly `kind` is active now.
    pub fn is(&self, kind: FaultKind) -> bool {
        self.plan.is(self.since_takeoff(), kind)
    }

    /// The active fault that `matches`, if any.
    pub fn active(&self, matches: impl Fn(&FaultKind) -> bool) -> Option<FaultKind> {
        self.plan.active(self.since_takeoff(), matches)
    }

    /// Whether this frame is dropped by an active `frame-drop=P` (seeded draws).
    pub fn drops_frame(&self) -> bool {
        match self.active(|k| matches!(k, FaultKind::FrameDrop { .. })) {
            Some(FaultKind::FrameDrop { probability }) => lock(&self.rng).next_f64() < probability,
            _ => false,
        }
    }

    /// Notes each fault's start and end (called often, from the simulated PX4's thread).
    pub fn poll(&self) {
        let since = self.since_takeoff();
        let mut on = lock(&self.on);
        for (k, fault) in self.plan.faults.iter().enumerate() {
            let now_on = fault.active(since);
            if now_on != on[k] {
                on[k] = now_on;
                let what = if now_on { "begins" } else { "ends" };
                lock(&self.events).push((self.clock.now_s(), format!("fault {what}: {fault}")));
            }
        }
    }

    /// The fault events since the last call, stamped on the runtime's clock.
    pub fn take_events(&self) -> Vec<(f64, String)> {
        std::mem::take(&mut *lock(&self.events))
    }
}

/// A depth engine under `depth-stall` (no result) and `depth-garbage` (NaN and infinite
/// values in the map, which the obstacle detector refuses and counts).
pub struct FaultyDepth {
    pub inner: Box<dyn DepthEngine>,
    pub faults: Arc<LiveFaults>,
}

impl DepthEngine for FaultyDepth {
    fn describe(&self) -> String {
        format!("{} (with faults)", self.inner.describe())
    }

    fn infer(&mut self, frame: &Frame) -> Result<Option<DepthMap>, flight::depth::DepthError> {
        if self.faults.is(FaultKind::DepthStall) {
            // The network hangs: this frame's result never comes.
            std::thread::sleep(std::time::Duration::from_millis(100));
            return Ok(None);
        }
        let mut map = self.inner.infer(frame)?;
        if self.faults.is(FaultKind::DepthGarbage)
            && let Some(m) = map.as_mut()
        {
            crate::sim::lockstep::spoil(&mut m.data);
        }
        Ok(map)
    }
}
