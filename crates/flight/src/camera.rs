//! The camera worker: runs a [`CameraSource`] on a named thread, keeps its newest frame
//! in a latest-value slot, reports what happens to the source and reopens one that failed.
//! A stall is the supervisor's failsafe row (`runtime.camera_stall_s`), judged on the
//! frames' capture times; the worker keeps no rule of its own.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::Result;

pub use vision::camera::{CameraSource, Frame, RawImage};

use crate::clock::Clock;
use crate::slot::LatestSlot;

/// What the camera worker reports.
#[derive(Debug, Clone, PartialEq)]
pub enum CameraEvent {
    Opened { source: String },
    Failed { source: String, error: String },
    EndOfStream,
}

/// Runs a source on a named thread and keeps its newest frame in a slot.
pub struct CameraWorker {
    pub frames: Arc<LatestSlot<Frame>>,
    events: std::sync::mpsc::Receiver<CameraEvent>,
    stop: Arc<AtomicBool>,
    thread: Option<crate::workers::Worker>,
}

impl CameraWorker {
    /// Starts the worker. A failed source is reopened after `reopen_backoff`.
    pub fn spawn(
        mut source: Box<dyn CameraSource>,
        clock: Arc<dyn Clock>,
        reopen_backoff: Duration,
    ) -> Result<CameraWorker> {
        let frames = LatestSlot::new();
        let (tx, events) = std::sync::mpsc::sync_channel(64);
        let stop = Arc::new(AtomicBool::new(false));
        let (f, s) = (Arc::clone(&frames), Arc::clone(&stop));
        let thread = crate::workers::Worker::spawn("camera", move || {
            let mut sequence = 0u64;
            let mut open = false;
            while !s.load(Ordering::Relaxed) {
                if !open {
                    match source.open() {
                        Ok(()) => {
                            open = true;
                            let _ = tx.try_send(CameraEvent::Opened { source: source.describe() });
                        }
                        Err(e) => {
                            let _ = tx.try_send(CameraEvent::Failed { source: source.describe(), error: e.report() });
                            std::thread::sleep(reopen_backoff);
                            continue;
                        }
                    }
                }
                match source.grab() {
                    Ok(Some(img)) => {
                        let time_s = img.time_s.unwrap_or_else(|| clock.now_s());
                        f.publish(Frame {
                            sequence,
                            time_s,
                            width: img.width,
                            height: img.height,
                            rgb: img.rgb,
                            luma: img.luma,
                            depth_m: img.depth_m,
                        });
                        sequence += 1;
                    }
                    Ok(None) => {
                        let _ = tx.try_send(CameraEvent::EndOfStream);
                        break;
                    }
                    Err(e) => {
                        open = false;
                        let _ = tx.try_send(CameraEvent::Failed { source: source.describe(), error: e.report() });
                        std::thread::sleep(reopen_backoff);
                    }
                }
            }
            f.close();
        })?;
        Ok(CameraWorker { frames, events, stop, thread: Some(thread) })
    }

    /// Events since the last call.
    pub fn events(&self) -> Vec<CameraEvent> {
        self.events.try_iter().collect()
    }

    /// If the camera thread has died of a panic, its report (once).
    pub fn failure(&mut self) -> Option<String> {
        self.thread.as_mut().and_then(crate::workers::Worker::failure)
    }

    /// Stops the thread (it may finish its current grab first); its panic report, if any.
    pub fn stop(&mut self) -> Option<String> {
        self.stop.store(true, Ordering::Relaxed);
        self.frames.close();
        self.thread.take().and_then(crate::workers::Worker::join)
    }
}

impl Drop for CameraWorker {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicU64;
    use std::sync::mpsc::{Receiver, SyncSender, sync_channel};

    /// A clock the test sets by hand.
    struct ManualClock(AtomicU64);

    impl Clock for ManualClock {
        fn now_s(&self) -> f64 {
            self.0.load(Ordering::Relaxed) as f64 / 1000.0
        }
    }

    enum Feed {
        Frame,
        Fail,
    }

    /// The test's end of a camera: frames and failures arrive on a channel.
    struct FakeCamera {
        feed: Receiver<Feed>,
        opens: Arc<AtomicU64>,
    }

    impl CameraSource for FakeCamera {
        fn describe(&self) -> String {
            "fake".into()
        }
        fn open(&mut self) -> vision::Result<()> {
            self.opens.fetch_add(1, Ordering::Relaxed);
            Ok(())
        }
        fn grab(&mut self) -> vision::Result<Option<RawImage>> {
            match self.feed.recv() {
                Ok(Feed::Frame) => {
                    Ok(Some(RawImage { width: 2, height: 1, rgb: vec![0; 6], time_s: None, luma: None, depth_m: None }))
                }
                Ok(Feed::Fail) => {
                    Err(vision::Error::Camera { camera: "fake".into(), reason: "device unplugged".into() })
                }
                Err(_) => Ok(None),
            }
        }
    }

    fn start() -> (CameraWorker, SyncSender<Feed>, Arc<ManualClock>, Arc<AtomicU64>) {
        let (tx, rx) = sync_channel(8);
        let clock = Arc::new(ManualClock(AtomicU64::new(1000)));
        let opens = Arc::new(AtomicU64::new(0));
        let src = FakeCamera { feed: rx, opens: Arc::clone(&opens) };
        let w = CameraWorker::spawn(Box::new(src), clock.clone(), Duration::from_millis(1)).expect("spawn");
        (w, tx, clock, opens)
    }

    #[test]
    fn frames_are_stamped() {
        let (mut w, tx, clock, _) = start();
        tx.send(Feed::Frame).expect("feed");
        let (v, f) = w.frames.wait_newer(0, Duration::from_secs(5)).expect("a frame");
        assert_eq!((f.sequence, f.time_s), (0, 1.0));
        clock.0.store(1100, Ordering::Relaxed);
        tx.send(Feed::Frame).expect("feed");
        let (_, f) = w.frames.wait_newer(v, Duration::from_secs(5)).expect("a frame");
        assert_eq!((f.sequence, f.time_s), (1, 1.1));
        drop(tx);
        // The worker closes the slot when the source ends; wait for that (bounded).
        let _ = w.frames.wait_newer(u64::MAX, Duration::from_secs(5));
        assert!(w.frames.is_closed());
        assert_eq!(w.stop(), None);
        assert!(w.events().contains(&CameraEvent::EndOfStream));
    }

    #[test]
    fn a_failed_source_is_reported_and_reopened() {
        let (mut w, tx, _, opens) = start();
        tx.send(Feed::Fail).expect("feed");
        tx.send(Feed::Frame).expect("feed");
        let (_, f) = w.frames.wait_newer(0, Duration::from_secs(5)).expect("a frame after reopening");
        assert_eq!(f.sequence, 0);
        assert_eq!(opens.load(Ordering::Relaxed), 2, "opened, failed, reopened");
        let ev = w.events();
        assert!(
            ev.iter().any(|e| matches!(e, CameraEvent::Failed { error, .. } if error.contains("unplugged"))),
            "{ev:?}"
        );
        drop(tx);
        w.stop();
    }
}
