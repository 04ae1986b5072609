//! The simulated PX4 on its own `sim-px4` thread behind a real UDP socket on loopback (the
//! same endpoint `sim px4` serves), with the ground truth the runtime may ask for.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use anyhow::Result;
use nalgebra::Vector3;

use common::link::LinkAddress;
use common::rng::Stream;
use sim::arena::Arena;

use crate::runtime::{TruthProbe, lock};
use crate::summary::Truth;
use crate::workers::Worker;

/// Where the simulated vehicle truly is, for the simulated camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruePose {
    pub position: Vector3<f64>,
    /// Roll, pitch, yaw, rad.
    pub rpy: [f64; 3],
    /// Body rates, rad/s.
    pub rates: Vector3<f64>,
}

#[derive(Debug, Default)]
struct Shared {
    crashed: AtomicBool,
    pose: Mutex<Option<TruePose>>,
    record: Mutex<Option<Truth>>,
}

/// The running simulated autopilot.
#[derive(Debug)]
pub struct SimPx4 {
    port: u16,
    stop: Arc<AtomicBool>,
    shared: Arc<Shared>,
    worker: Mutex<Option<Worker>>,
}

impl SimPx4 {
    /// Starts the simulated PX4 on a free loopback port.
    pub fn spawn(arena: Arena, seed: u64) -> Result<Arc<SimPx4>> {
        let address = LinkAddress::UdpIn { host: "127.0.0.1".into(), port: 0 };
        let mut endpoint = sim::endpoint::Endpoint::open(&address)?;
        let port = endpoint.local_addr()?.port();
        let stop = Arc::new(AtomicBool::new(false));
        let shared = Arc::new(Shared::default());
        let (s, sh) = (Arc::clone(&stop), Arc::clone(&shared));
        let worker = Worker::spawn("sim-px4", move || {
            let mut px4 = sim::px4::Px4Sim::new(arena, Default::default(), Default::default());
            px4.vehicle.wind = sim::vehicle::Wind::new(Vector3::zeros(), 0.15, 2.0, Stream::Wind.seed(seed));
            let on_turn = |p: &sim::px4::Px4Sim| {
                let v = &p.vehicle;
                let (roll, pitch, yaw) = v.euler();
                *lock(&sh.pose) =
                    Some(TruePose { position: v.body.position, rpy: [roll, pitch, yaw], rates: v.body.rates });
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
                setpoint_gaps_s: px4.setpoint_gaps_s.clone(),
            });
        })?;
        Ok(Arc::new(SimPx4 { port, stop, shared, worker: Mutex::new(Some(worker)) }))
    }

    /// The loopback UDP port it listens on.
    pub fn port(&self) -> u16 {
        self.port
    }

    /// The vehicle's true pose, once the simulation runs.
    pub fn pose(&self) -> Option<TruePose> {
        *lock(&self.shared.pose)
    }
}

impl TruthProbe for SimPx4 {
    fn crashed(&self) -> bool {
        self.shared.crashed.load(Ordering::Relaxed)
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
