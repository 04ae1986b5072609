//! The simulator: arena, rendered camera, quadrotor dynamics behind a PX4-like MAVLink
//! endpoint, and a lockstep harness. Arrives with the simulator issue; today the crate
//! holds only the command-line interface of `sim`.
