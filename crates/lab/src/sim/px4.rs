//! The simulated PX4 on its own `sim-px4` thread behind a real UDP socket on loopback (the
//! same endpoint `sim px4` serves), with the ground truth the runtime may ask for.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use anyhow::Result;
use mavlink::dialects::common::MavMessage;
use nalgebra::Vector3;

use common::link::LinkAddress;
use common::rng::Stream;
use sim::arena::Arena;

use crate::sim::live_faults::LiveFaults;
use flight::runtime::{TruthProbe, lock};
use flight::summary::Truth;
use flight::workers::Worker;
use sim::endpoint::Direction;
use sim::faults::FaultKind;
use sim::px4::EstimatorChoice;

/// Where the simulated vehicle truly is, for the simulated camera, and where the movers
/// are at the same instant.
#[derive(Debug, Clone, PartialEq)]
pub struct TruePose {
    pub position: Vector3<f64>,
    /// Roll, pitch, yaw, rad.
    pub rpy: [f64; 3],
    /// Body rates, rad/s.
    pub rates: Vector3<f64>,
    /// The movers (`None`: the camera keeps their state itself, see
    /// [`crate::sim::camera::SimCameraSource`]).
    pub movers: Option<Vec<sim::movers::MoverPose>>,
}

#[derive(Debug, Default)]
struct Shared {
    crashed: AtomicBool,
    pose: Mutex<Option<TruePose>>,
    /// The true pose and velocity as telemetry rows carry them ([`super::truth_of`]).
    state: Mutex<Option<([f64; 4], [f64; 4])>>,
    record: Mutex<Option<Truth>>,
}

/// The running simulated autopilot.
#[derive(Debug)]
pub struct SimPx4 {
    port: u16,
    faults: Option<Arc<LiveFaults>>,
    stop: Arc<AtomicBool>,
    shared: Arc<Shared>,
    worker: Mutex<Option<Worker>>,
}

impl SimPx4 {
    /// Starts the simulated PX4 on a free loopback port, flying on the arena's estimator
    /// (or on the truth, `estimator` false), with the faults of `faults` (its link, its
    /// heartbeat, its battery, a pilot, a gust) if given.
    pub fn spawn(arena: Arena, seed: u64, estimator: bool, faults: Option<Arc<LiveFaults>>) -> Result<Arc<SimPx4>> {
        let address = LinkAddress::UdpIn { host: "127.0.0.1".into(), port: 0 };
        SimPx4::spawn_on(&address, arena, seed, estimator, faults)
    }

    /// As [`SimPx4::spawn`], on the wire `address` names (a serial port, a TCP listener);
    /// [`SimPx4::port`] is 0 where the wire has no port.
    pub fn spawn_on(
        address: &LinkAddress,
        arena: Arena,
        seed: u64,
        estimator: bool,
        faults: Option<Arc<LiveFaults>>,
    ) -> Result<Arc<SimPx4>> {
        let mut endpoint = sim::endpoint::Endpoint::open(address)?;
        let port = endpoint.local_addr().map_or(0, |a| a.port());
        let stop = Arc::new(AtomicBool::new(false));
        let shared = Arc::new(Shared::default());
        let (s, sh) = (Arc::clone(&stop), Arc::clone(&shared));
        if let Some(f) = faults.clone() {
            endpoint.set_filter(Box::new(move |direction, msg| {
                let heartbeat = direction == Direction::Out && matches!(msg, MavMessage::HEARTBEAT(_));
                !(f.is(FaultKind::Px4Link) || (heartbeat && f.is(FaultKind::Px4Heartbeat)))
            }));
        }
        let live = faults.clone();
        let worker = Worker::spawn("sim-px4", move || {
            let params = sim::px4::Px4Params {
                estimator: if estimator { EstimatorChoice::Arena } else { EstimatorChoice::Off },
                estimator_seed: Stream::Estimator.seed(seed),
                ..Default::default()
            };
            let mut px4 = sim::px4::Px4Sim::new(arena, Default::default(), params);
            let wind_mean = Vector3::zeros();
            px4.vehicle.wind = sim::vehicle::Wind::new(wind_mean, 0.15, 2.0, Stream::Wind.seed(seed));
            let mut gust_direction = None;
            let on_turn = |p: &mut sim::px4::Px4Sim| {
                if let Some(f) = &live {
                    inject(p, f, wind_mean, &mut gust_direction);
                }
                let v = &p.vehicle;
                let (roll, pitch, yaw) = v.euler();
                let movers = (!v.movers.is_empty()).then(|| v.movers.poses(p.now_s()));
                *lock(&sh.pose) =
                    Some(TruePose { position: v.body.position, rpy: [roll, pitch, yaw], rates: v.body.rates, movers });
                *lock(&sh.state) = Some(super::truth_of(v));
                if v.crashed {
                    sh.crashed.store(true, Ordering::Relaxed);
                }
                s.load(Ordering::Relaxed)
            };
            endpoint.run(&mut px4, None, on_turn, |_| {});
            let v = &px4.vehicle;
            *lock(&sh.record) = Some(Truth {
                crossings: v.crossings.clone(),
                collisions: v.collisions.clone(),
                min_obstacle_clearance_m: v.min_obstacle_clearance_m,
                min_mover_clearance_m: v.min_mover_clearance_m,
                mover_in_view_s: v.mover_in_view_s,
                setpoint_gaps_s: px4.setpoint_gaps_s.clone(),
            });
        })?;
        Ok(Arc::new(SimPx4 { port, faults, stop, shared, worker: Mutex::new(Some(worker)) }))
    }

    /// The loopback UDP port it listens on.
    pub fn port(&self) -> u16 {
        self.port
    }

    /// The vehicle's true pose, once the simulation runs.
    pub fn pose(&self) -> Option<TruePose> {
        lock(&self.shared.pose).clone()
    }
}

/// The faults that act on the simulated autopilot and its world, each loop turn.
fn inject(p: &mut sim::px4::Px4Sim, f: &LiveFaults, wind_mean: Vector3<f64>, gust: &mut Option<Vector3<f64>>) {
    if p.armed && p.vehicle.body.position.z < -0.05 {
        f.mark_takeoff();
    }
    f.poll();
    if f.is(FaultKind::BatteryLow) {
        p.battery_critical();
    }
    if f.is(FaultKind::PilotTakeover) {
        p.pilot_takeover();
    }
    p.vehicle.wind.mean_m_s = match f.active(|k| matches!(k, FaultKind::Gust { .. })) {
        Some(FaultKind::Gust { speed_m_s }) => {
            // Across the heading at the gust's onset, from the left (as in lockstep).
            let yaw = p.vehicle.euler().2;
            wind_mean + *gust.get_or_insert(Vector3::new(-yaw.sin(), yaw.cos(), 0.0)) * speed_m_s
        }
        _ => {
            *gust = None;
            wind_mean
        }
    };
}

impl TruthProbe for SimPx4 {
    fn crashed(&self) -> bool {
        self.shared.crashed.load(Ordering::Relaxed)
    }

    fn state(&self) -> Option<([f64; 4], [f64; 4])> {
        *lock(&self.shared.state)
    }

    fn movers(&self) -> Vec<[f64; 4]> {
        lock(&self.shared.pose).as_ref().and_then(|p| p.movers.as_ref()).map_or(Vec::new(), |m| super::mover_sketch(m))
    }

    fn take_events(&self) -> Vec<(f64, String)> {
        self.faults.as_ref().map(|f| f.take_events()).unwrap_or_default()
    }

    fn finish(&self) -> Option<Truth> {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(w) = lock(&self.worker).take()
            && let Some(report) = w.join()
        {
            eprintln!("air: {report}");
        }
        lock(&self.shared.record).take()
    }
}
