//! The runtime's clock. `Instant::now()` is read here and nowhere else in the stack; logic
//! takes `now` as an argument, and the lockstep simulator supplies its own time.

use std::sync::Arc;
use std::time::Instant;

/// Seconds since an arbitrary start.
pub trait Clock: Send + Sync {
    fn now_s(&self) -> f64;
}

/// Monotonic wall time since the clock was made.
#[derive(Debug, Clone)]
pub struct WallClock {
    start: Instant,
}

impl WallClock {
    pub fn new() -> Arc<WallClock> {
        Arc::new(WallClock { start: Instant::now() })
    }
}

impl Clock for WallClock {
    fn now_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }
}
