//! A small deterministic random number generator (SplitMix64).
//!
//! The simulator and the tests draw every random quantity from a seed, so a run replays bit
//! for bit. SplitMix64 is tiny, fast, passes BigCrush, and has no platform-dependent parts.

/// The random streams of a simulated run. Each is seeded from the run's one seed here and
/// nowhere else, so the lockstep and the real-time simulation draw the same streams.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// Sensor noise and exposure of the rendered camera.
    Camera,
    /// Scale, shift and noise of the MiDaS-like depth.
    Depth,
    /// Gusts of the wind model.
    Wind,
    /// Random faults (dropped frames).
    Faults,
    /// The draws of a generated arena (`air eval gen`).
    Arena,
    /// The errors of the autopilot's simulated estimator.
    Estimator,
}

impl Stream {
    /// The seed of this stream in the run seeded with `run_seed`.
    pub fn seed(self, run_seed: u64) -> u64 {
        run_seed
            ^ match self {
                Stream::Camera => 0xCA,
                Stream::Depth => 0xDE,
                Stream::Wind => 0x57_1D,
                Stream::Faults => 0xFA_17,
                Stream::Arena => 0xA7E4_A5EE_D000_0000,
                Stream::Estimator => 0xE5_71,
            }
    }
}

/// SplitMix64 (Steele, Lea, Flood 2014).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    pub fn new(seed: u64) -> SplitMix64 {
        SplitMix64 { state: seed }
    }

    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }

    /// Standard normal (Box-Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.next_f64().max(1e-300);
        let u2 = self.next_f64();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// Approximately standard normal: the sum of four 16-bit uniforms from one draw
    /// (Irwin-Hall), scaled to unit variance. Bounded at ±2√3; a few times cheaper than
    /// [`SplitMix64::normal`], for per-pixel noise.
    pub fn approx_normal(&mut self) -> f64 {
        approx_normal_from(self.irwin_hall_sum())
    }

    /// Fills `out` with the draws that [`SplitMix64::approx_normal`] would make, call after
    /// call; [`approx_normal_from`] turns each into its number, bit for bit the same. Apart,
    /// the integer draws run one after another and the arithmetic over all of them
    /// vectorizes.
    pub fn approx_normal_draws(&mut self, out: &mut [u32]) {
        for o in out {
            *o = self.irwin_hall_sum();
        }
    }

    /// The four 16-bit uniforms of one draw, summed.
    fn irwin_hall_sum(&mut self) -> u32 {
        let r = self.next_u64();
        ((r & 0xFFFF) + ((r >> 16) & 0xFFFF) + ((r >> 32) & 0xFFFF) + (r >> 48)) as u32
    }

    /// An independent stream derived from this one (for per-subsystem noise).
    pub fn fork(&mut self) -> SplitMix64 {
        SplitMix64::new(self.next_u64())
    }
}

/// One draw of [`SplitMix64::approx_normal_draws`] (the sum of four 16-bit uniforms) as the
/// approximately standard normal number [`SplitMix64::approx_normal`] makes of it.
pub fn approx_normal_from(sum: u32) -> f64 {
    (f64::from(sum) / 65535.0 - 2.0) * 3f64.sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream() {
        let mut a = SplitMix64::new(42);
        let mut b = SplitMix64::new(42);
        for _ in 0..100 {
            assert_eq!(a.next_u64(), b.next_u64());
        }
    }

    #[test]
    fn approx_normal_has_unit_moments_and_bounds() {
        let mut r = SplitMix64::new(3);
        let n = 100_000;
        let (mut s, mut ss) = (0.0, 0.0);
        for _ in 0..n {
            let g = r.approx_normal();
            assert!(g.abs() <= 2.0 * 3f64.sqrt() + 1e-12, "{g}");
            s += g;
            ss += g * g;
        }
        let mean = s / n as f64;
        let var = ss / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "variance {var}");
    }

    /// A batch of draws is the draws one at a time, bit for bit, and leaves the stream
    /// where they would.
    #[test]
    fn approx_normal_draws_are_approx_normal_in_turn() {
        let (mut one, mut batch) = (SplitMix64::new(11), SplitMix64::new(11));
        let singles: Vec<u64> = (0..1000).map(|_| one.approx_normal().to_bits()).collect();
        let mut draws = vec![0; 1000];
        batch.approx_normal_draws(&mut draws);
        assert_eq!(draws.into_iter().map(|d| approx_normal_from(d).to_bits()).collect::<Vec<_>>(), singles);
        assert_eq!(one.next_u64(), batch.next_u64());
    }

    #[test]
    fn uniform_and_normal_have_the_right_moments() {
        let mut r = SplitMix64::new(1);
        let n = 100_000;
        let (mut su, mut sn, mut snn) = (0.0, 0.0, 0.0);
        for _ in 0..n {
            let u = r.uniform(-1.0, 3.0);
            assert!((-1.0..3.0).contains(&u));
            su += u;
            let g = r.normal();
            sn += g;
            snn += g * g;
        }
        assert!((su / n as f64 - 1.0).abs() < 0.02);
        assert!((sn / n as f64).abs() < 0.02);
        assert!((snn / n as f64 - 1.0).abs() < 0.02);
    }
}
