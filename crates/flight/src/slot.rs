//! A latest-value slot: the newest item wins, older ones are dropped and counted.
//!
//! Between a producer that may be faster than its consumer (camera → depth network) a
//! queue would grow or add latency; a slot keeps only the newest frame, so the consumer
//! always works on the freshest data and the producer never blocks.

use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

#[derive(Debug)]
struct Inner<T> {
    value: Option<Arc<T>>,
    version: u64,
    dropped: u64,
    closed: bool,
}

/// Shared between one producer and any number of consumers.
#[derive(Debug)]
pub struct LatestSlot<T> {
    inner: Mutex<Inner<T>>,
    changed: Condvar,
}

impl<T> Default for LatestSlot<T> {
    fn default() -> Self {
        LatestSlot {
            inner: Mutex::new(Inner { value: None, version: 0, dropped: 0, closed: false }),
            changed: Condvar::new(),
        }
    }
}

impl<T> LatestSlot<T> {
    pub fn new() -> Arc<LatestSlot<T>> {
        Arc::new(LatestSlot::default())
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner<T>> {
        // A panicked holder cannot leave the slot inconsistent: every write is one store.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Replaces the value; a value nobody took counts as dropped.
    pub fn publish(&self, value: T) {
        let mut g = self.lock();
        if g.value.is_some() && g.version > 0 {
            g.dropped += 1;
        }
        g.value = Some(Arc::new(value));
        g.version += 1;
        drop(g);
        self.changed.notify_all();
    }

    /// The newest value and its version, if any.
    pub fn latest(&self) -> Option<(u64, Arc<T>)> {
        let g = self.lock();
        g.value.clone().map(|v| (g.version, v))
    }

    /// Takes the newest value if it is newer than `seen`, leaving the slot empty so that
    /// the next publish does not count it as dropped.
    pub fn take_newer(&self, seen: u64) -> Option<(u64, Arc<T>)> {
        let mut g = self.lock();
        if g.version > seen {
            let version = g.version;
            g.value.take().map(|v| (version, v))
        } else {
            None
        }
    }

    /// Waits up to `timeout` for a value newer than `seen`, and takes it.
    pub fn wait_newer(&self, seen: u64, timeout: Duration) -> Option<(u64, Arc<T>)> {
        let g = self.lock();
        let (mut g, _) = self
            .changed
            .wait_timeout_while(g, timeout, |i| !(i.closed || (i.version > seen && i.value.is_some())))
            .unwrap_or_else(|e| e.into_inner());
        if g.version > seen {
            let version = g.version;
            g.value.take().map(|v| (version, v))
        } else {
            None
        }
    }

    /// Values overwritten before anyone took them.
    pub fn dropped(&self) -> u64 {
        self.lock().dropped
    }

    /// Wakes every waiter for good (shutdown).
    pub fn close(&self) {
        self.lock().closed = true;
        self.changed.notify_all();
    }

    pub fn is_closed(&self) -> bool {
        self.lock().closed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn newest_wins_and_drops_are_counted() {
        let s = LatestSlot::new();
        s.publish(1);
        s.publish(2);
        s.publish(3);
        assert_eq!(s.dropped(), 2);
        let (v, x) = s.take_newer(0).expect("value");
        assert_eq!((v, *x), (3, 3));
        assert!(s.take_newer(v).is_none());
        s.publish(4);
        assert_eq!(s.dropped(), 2, "a taken value is not dropped");
    }

    #[test]
    fn wait_returns_on_publish_or_timeout() {
        let s = LatestSlot::new();
        let s2 = Arc::clone(&s);
        let t = std::thread::Builder::new()
            .name("producer".into())
            .spawn(move || {
                std::thread::sleep(Duration::from_millis(20));
                s2.publish(7);
            })
            .expect("spawn");
        let got = s.wait_newer(0, Duration::from_secs(5)).expect("published");
        assert_eq!(*got.1, 7);
        let _ = t.join();
        assert!(s.wait_newer(got.0, Duration::from_millis(10)).is_none());
        s.close();
        assert!(s.wait_newer(got.0, Duration::from_secs(5)).is_none(), "close wakes waiters");
    }
}
