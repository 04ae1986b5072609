//! `air sim` (feature `sim`): the simulator's parts that the runtime drives as values, and
//! the lockstep loop.
//!
//! | module | what it holds |
//! |---|---|
//! | [`px4`] | the simulated PX4 on its own thread behind UDP, with ground truth ([`crate::runtime::TruthProbe`]) |
//! | [`camera`] | the simulated camera as a [`vision::camera::CameraSource`] |
//! | [`midas`] | MiDaS-like depth from the renderer's depth buffer, as a [`crate::depth::DepthEngine`] |
//! | [`lockstep`] | the mission in simulated time, with fault injection |
//! | [`live_faults`] | fault injection in the real-time simulation |

pub mod camera;
pub mod live_faults;
pub mod lockstep;
pub mod midas;
pub mod px4;
