//! The runtime's worker threads besides the camera: the PX4 link's wire loop and the
//! depth network on the newest frame.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{Context, Result};
use groundlink::transport::{self, Deframer};
use mavlink::MavHeader;

use common::avoidance::{ObstacleReport, Region};
use common::link::LinkAddress;
use vision::camera::Frame;
use vision::depth::DepthMap;
use vision::obstacles::ObstacleDetector;

use crate::clock::Clock;
use crate::depth::{DepthEngine, DepthError};
use crate::px4_link::{COMPANION_COMPONENT, Px4Link};
use crate::slot::LatestSlot;
use crate::workers::Worker;

/// Locks a mutex, taking over one that a panicking thread poisoned (its data is still
/// the last consistent value: every writer here replaces whole values).
pub fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The `px4-link` thread: the wire's I/O around the shared [`Px4Link`], on whatever
/// transport the address names (UDP, TCP or a serial port: `groundlink::transport`).
/// Each turn reads what has arrived (waiting at most a few milliseconds), hands every
/// whole frame to the link, and sends what the link asks for.
pub fn spawn_link(
    address: &LinkAddress,
    link: Arc<Mutex<Px4Link>>,
    clock: Arc<dyn Clock>,
    stop: Arc<AtomicBool>,
) -> Result<Worker> {
    let mut wire = transport::open(address).with_context(|| format!("cannot open the PX4 link {address}"))?;
    let system_id = u32::from(lock(&link).params.link.target_system);
    Worker::spawn("px4-link", move || {
        let mut frames = Deframer::default();
        let mut seq = 0u8;
        let mut last_error: Option<std::io::ErrorKind> = None;
        while !stop.load(Ordering::Relaxed) {
            match wire.read(frames.buffer()) {
                Ok(_) => last_error = None,
                Err(e) => {
                    // The wire went away (a USB adapter pulled out): the link's heartbeat
                    // watchdog reports the loss; this says why, once.
                    if last_error != Some(e.kind()) {
                        eprintln!("air: reading {}: {e}", wire.describe());
                        last_error = Some(e.kind());
                    }
                    std::thread::sleep(Duration::from_millis(100));
                }
            }
            let now = clock.now_s();
            {
                let mut l = lock(&link);
                while let Some((h, msg)) = frames.next_message() {
                    l.on_message(now, h.component_id, &msg);
                }
            }
            for m in lock(&link).poll(clock.now_s()) {
                let header = MavHeader { system_id, component_id: COMPANION_COMPONENT, sequence: seq };
                seq = seq.wrapping_add(1);
                if let Some(bytes) = transport::encode(header, &m) {
                    // No peer yet (udpin before PX4 spoke): nothing to do until it does.
                    let _ = wire.write(&bytes);
                }
            }
        }
    })
}

/// What the depth thread works on: a frame, and where the tag being flown to was last
/// seen (so only what stands short of its gate is an obstacle).
pub struct DepthJob {
    pub frame: Arc<Frame>,
    pub gate: Option<Region>,
    /// Where the floor is in the frame, for the map's floor calibration.
    pub floor: Option<common::avoidance::FloorView>,
}

/// What the depth thread gives back: the report, and the map with what it was cut with
/// (for the recording).
pub struct DepthResult {
    pub report: ObstacleReport,
    pub map: Arc<DepthMap>,
    pub gate: Option<Region>,
    pub frame_sequence: u64,
}

/// The `depth` thread: newest frame in, newest report out. Errors of single frames are
/// passed on through `errors` (bounded: the oldest are dropped).
pub fn spawn_depth(
    mut engine: Box<dyn DepthEngine>,
    mut obstacles: ObstacleDetector,
    input: Arc<LatestSlot<DepthJob>>,
    output: Arc<LatestSlot<DepthResult>>,
    errors: Arc<Mutex<Vec<DepthError>>>,
) -> Result<Worker> {
    Worker::spawn("depth", move || {
        let mut seen = 0;
        while !input.is_closed() {
            let Some((v, job)) = input.wait_newer(seen, Duration::from_millis(200)) else { continue };
            seen = v;
            let frame = &job.frame;
            let failed = match engine.infer(frame) {
                Ok(Some(mut map)) => {
                    match obstacles.report_calibrated(&mut map, frame.time_s, job.gate, job.floor.as_ref()) {
                        Ok(report) => {
                            let (map, gate, frame_sequence) = (Arc::new(map), job.gate, frame.sequence);
                            output.publish(DepthResult { report, map, gate, frame_sequence });
                            None
                        }
                        Err(rejected) => Some(DepthError::Rejected(rejected)),
                    }
                }
                Ok(None) => None,
                Err(e) => Some(e),
            };
            if let Some(e) = failed {
                let mut q = lock(&errors);
                if q.len() >= 16 {
                    q.remove(0);
                }
                q.push(e);
            }
        }
    })
}
