//! Deterministic random numbers for the seeded parts of the model (fault growth, slip, noise).
//!
//! Own implementation on purpose: "same request + same seed = the same signal, bit for bit"
//! must not hinge on a crate's algorithm choices across versions. The generator is
//! xoshiro256** (Blackman & Vigna 2018) seeded by SplitMix64 (Steele, Lea & Flood 2014), the
//! seeding its authors recommend. Samplers: uniform, standard normal (Marsaglia polar method),
//! gamma (Marsaglia & Tsang 2000, with the `U^(1/shape)` boost for shape < 1). They use only
//! IEEE-exact arithmetic plus `ln`, `exp` and `sqrt`.

/// The project's split of one request seed into streams ([`Rng::stream`]), so that seeded
/// features never share draws and adding one never changes another's numbers.
pub mod streams {
    /// The staged fault-growth path.
    pub const FAULT_GROWTH: u32 = 0;
    /// Measurement noise (`noise_rms`).
    pub const MEASUREMENT_NOISE: u32 = 1;
    /// Ball j's slip jitter (j from 0) uses stream `SLIP_FIRST + j`.
    pub const SLIP_FIRST: u32 = 2;
    /// The sensor background's white noise (MODEL.md §10): past the slip streams of the most
    /// balls a geometry may have (100).
    pub const SENSOR_NOISE: u32 = 110;
    /// The random phases of the sensor background's shaft harmonics and tones.
    pub const SENSOR_PHASES: u32 = 111;
}

/// Why a distribution could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RandomError {
    /// A distribution parameter is outside its allowed range.
    #[error("{parameter} = {value} is outside {range}")]
    OutOfRange {
        /// The parameter's name.
        parameter: &'static str,
        /// The value given.
        value: f64,
        /// The allowed range, in interval notation.
        range: &'static str,
    },
}

/// The SplitMix64 generator: a 64-bit counter through a bijective mixer; used to expand a seed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator whose first output is the mix of `seed + golden gamma`.
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
}

/// xoshiro256**: a fast 256-bit-state generator; the project's one source of randomness.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rng {
    s: [u64; 4],
    /// The second value of the last polar-method pair, so no draw is wasted.
    spare_normal: Option<u64>,
}

impl Rng {
    /// A generator whose state is four SplitMix64 outputs of `seed` (never the all-zero state).
    pub fn new(seed: u64) -> Self {
        let mut expander = SplitMix64::new(seed);
        let s = [expander.next_u64(), expander.next_u64(), expander.next_u64(), expander.next_u64()];
        Self::from_state(s)
    }

    /// Stream `index` of `seed`: the generator of `seed` jumped `index` times by 2^128 draws, so
    /// streams never overlap (e.g. one per ball for slip). Costs about 256 draws per jump.
    pub fn stream(seed: u64, index: u32) -> Self {
        let mut rng = Self::new(seed);
        for _ in 0..index {
            rng.jump();
        }
        rng
    }

    /// A generator with an explicit state; the all-zero state (a fixed point) is replaced by `new(0)`.
    pub fn from_state(s: [u64; 4]) -> Self {
        if s == [0; 4] {
            return Self::new(0);
        }
        Self { s, spare_normal: None }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Advances the state by 2^128 draws (the authors' jump polynomial).
    pub fn jump(&mut self) {
        const JUMP: [u64; 4] =
            [0x180e_c6d3_3cfd_0aba, 0xd5a6_1266_f0c9_392c, 0xa958_2618_e03f_c9aa, 0x39ab_dc45_29b1_661c];
        let mut jumped = [0u64; 4];
        for word in JUMP {
            for bit in 0..64 {
                if word & (1u64 << bit) != 0 {
                    for (acc, s) in jumped.iter_mut().zip(self.s.iter()) {
                        *acc ^= *s;
                    }
                }
                self.next_u64();
            }
        }
        self.s = jumped;
        self.spare_normal = None;
    }

    /// Uniform on [0, 1) with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform on (0, 1): never 0, so its logarithm is finite.
    pub fn uniform_open(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) * (1.0 / (1u64 << 53) as f64)
    }

    /// A standard normal deviate (Marsaglia polar method; the pair's second value is kept for the next call).
    pub fn standard_normal(&mut self) -> f64 {
        if let Some(bits) = self.spare_normal.take() {
            return f64::from_bits(bits);
        }
        loop {
            let x = 2.0 * self.uniform() - 1.0;
            let y = 2.0 * self.uniform() - 1.0;
            let s = x * x + y * y;
            if s > 0.0 && s < 1.0 {
                let factor = (-2.0 * s.ln() / s).sqrt();
                self.spare_normal = Some((y * factor).to_bits());
                return x * factor;
            }
        }
    }
}

/// The gamma distribution with shape k and scale theta (mean k theta, variance k theta^2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gamma {
    shape: f64,
    scale: f64,
    /// Marsaglia-Tsang's d = k' - 1/3 for k' = max(k, k + 1 when boosted).
    d: f64,
    /// Marsaglia-Tsang's c = 1/sqrt(9 d).
    c: f64,
    /// Shapes below 1 draw Gamma(k + 1) and multiply by U^(1/k).
    boosted: bool,
}

impl Gamma {
    /// Largest shape accepted: beyond it the normal approximation is exact to double precision anyway.
    pub const MAX_SHAPE: f64 = 1e12;
    /// Smallest shape accepted: below it every draw underflows to 0.
    pub const MIN_SHAPE: f64 = 1e-12;

    /// A gamma distribution; shape in [1e-12, 1e12], scale positive and finite.
    pub fn new(shape: f64, scale: f64) -> Result<Self, RandomError> {
        if !(Self::MIN_SHAPE..=Self::MAX_SHAPE).contains(&shape) {
            return Err(RandomError::OutOfRange { parameter: "gamma shape", value: shape, range: "[1e-12, 1e12]" });
        }
        if !(scale > 0.0 && scale.is_finite()) {
            return Err(RandomError::OutOfRange { parameter: "gamma scale", value: scale, range: "(0, inf)" });
        }
        let boosted = shape < 1.0;
        let d = if boosted { shape + 1.0 } else { shape } - 1.0 / 3.0;
        Ok(Self { shape, scale, d, c: 1.0 / (9.0 * d).sqrt(), boosted })
    }

    /// The shape k.
    pub fn shape(&self) -> f64 {
        self.shape
    }

    /// The scale theta.
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// One draw; always finite and >= 0 (tiny shapes may round to exactly 0).
    pub fn sample(&self, rng: &mut Rng) -> f64 {
        let standard = loop {
            let x = rng.standard_normal();
            let cube_root = 1.0 + self.c * x;
            if cube_root <= 0.0 {
                continue;
            }
            let v = cube_root * cube_root * cube_root;
            let u = rng.uniform_open();
            let x2 = x * x;
            // The squeeze accepts about 98 % of draws without a logarithm.
            if u < 1.0 - 0.0331 * x2 * x2 || u.ln() < 0.5 * x2 + self.d * (1.0 - v + v.ln()) {
                break self.d * v;
            }
        };
        let standard = if self.boosted {
            // exp(ln U / k) rather than powf: it underflows gracefully to 0 for tiny k.
            standard * (rng.uniform_open().ln() / self.shape).exp()
        } else {
            standard
        };
        standard * self.scale
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix64_matches_the_published_reference_outputs() {
        let mut sm = SplitMix64::new(0);
        let outputs: Vec<u64> = (0..4).map(|_| sm.next_u64()).collect();
        assert_eq!(outputs, [0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, 0x06C45D188009454F, 0xF88BB8A8724C81EC]);
    }

    #[test]
    fn xoshiro_first_output_matches_hand_computation() {
        // State (1, 2, 3, 4): rotl(2 * 5, 7) * 9 = 1280 * 9.
        let mut rng = Rng::from_state([1, 2, 3, 4]);
        assert_eq!(rng.next_u64(), 11520);
        // The update: s2 = 3^1 = 2, s3 = 4^2 = 6, s1 = 2^2 = 0, s0 = 1^6 = 7, s2 ^= 2<<17, s3 = rotl(6, 45).
        assert_eq!(rng.s, [7, 0, 2 ^ (2 << 17), 6u64.rotate_left(45)]);
    }

    #[test]
    fn same_seed_same_stream_and_distinct_seeds_differ() {
        let draws = |seed: u64| -> Vec<u64> {
            let mut rng = Rng::new(seed);
            (0..1000).map(|_| rng.next_u64()).collect()
        };
        assert_eq!(draws(42), draws(42));
        for (s1, s2) in [(0, 1), (1, 2), (42, 43), (u64::MAX, 0)] {
            let (a, b) = (draws(s1), draws(s2));
            let equal = a.iter().zip(&b).filter(|(x, y)| x == y).count();
            assert_eq!(equal, 0, "seeds {s1} and {s2} share {equal} of 1000 draws");
        }
    }

    #[test]
    fn streams_are_distinct_and_uncorrelated() {
        let n = 20_000;
        let mut a = Rng::stream(7, 0);
        let mut b = Rng::stream(7, 1);
        let (xs, ys): (Vec<f64>, Vec<f64>) = (0..n).map(|_| (a.uniform() - 0.5, b.uniform() - 0.5)).unzip();
        let cov: f64 = xs.iter().zip(&ys).map(|(x, y)| x * y).sum::<f64>() / n as f64;
        // Correlation of independent uniforms: sd 1/sqrt(n); the variance of U - 1/2 is 1/12.
        let correlation = cov * 12.0;
        assert!(correlation.abs() < 5.0 / (n as f64).sqrt(), "correlation {correlation}");
        assert_ne!(Rng::stream(7, 0), Rng::stream(7, 1));
        assert_eq!(Rng::stream(7, 3), Rng::stream(7, 3));
    }

    #[test]
    fn uniform_stays_in_its_interval_with_the_right_moments() {
        let mut rng = Rng::new(3);
        let n = 200_000;
        let (mut sum, mut sum2) = (0.0, 0.0);
        for _ in 0..n {
            let u = rng.uniform();
            assert!((0.0..1.0).contains(&u));
            let w = rng.uniform_open();
            assert!(w > 0.0 && w < 1.0);
            sum += u;
            sum2 += u * u;
        }
        let mean = sum / n as f64;
        let var = sum2 / n as f64 - mean * mean;
        assert!((mean - 0.5).abs() < 5.0 * (1.0 / 12.0 / n as f64).sqrt(), "mean {mean}");
        assert!((var - 1.0 / 12.0).abs() < 5.0 * (1.0 / 180.0 / n as f64).sqrt(), "variance {var}");
    }

    #[test]
    fn standard_normal_has_the_moments_of_n01() {
        let mut rng = Rng::new(11);
        let n = 400_000;
        let xs: Vec<f64> = (0..n).map(|_| rng.standard_normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        let m3 = xs.iter().map(|x| (x - mean).powi(3)).sum::<f64>() / n as f64;
        let m4 = xs.iter().map(|x| (x - mean).powi(4)).sum::<f64>() / n as f64;
        let nf = n as f64;
        // Standard errors of the sample moments of N(0, 1): 1, sqrt(2), sqrt(15), sqrt(96) over sqrt(n).
        assert!(mean.abs() < 5.0 / nf.sqrt(), "mean {mean}");
        assert!((var - 1.0).abs() < 5.0 * 2f64.sqrt() / nf.sqrt(), "variance {var}");
        assert!(m3.abs() < 5.0 * 15f64.sqrt() / nf.sqrt(), "third moment {m3}");
        assert!((m4 - 3.0).abs() < 5.0 * 96f64.sqrt() / nf.sqrt(), "fourth moment {m4}");
        // The tails: P(|X| > 2) = 0.0455.
        let beyond_two = xs.iter().filter(|x| x.abs() > 2.0).count() as f64 / nf;
        let p = 0.045500263896;
        assert!((beyond_two - p).abs() < 5.0 * (p * (1.0 - p) / nf).sqrt(), "P(|X|>2) = {beyond_two}");
    }

    #[test]
    fn gamma_mean_and_variance_match_for_small_and_large_shapes() {
        let n = 400_000;
        for (shape, scale) in [(0.05, 2.0), (0.5, 1.0), (3.0, 0.5), (50.0, 1e-4)] {
            let gamma = Gamma::new(shape, scale).unwrap();
            let mut rng = Rng::new(shape.to_bits());
            let xs: Vec<f64> = (0..n).map(|_| gamma.sample(&mut rng)).collect();
            assert!(xs.iter().all(|x| x.is_finite() && *x >= 0.0));
            let nf = n as f64;
            let mean = xs.iter().sum::<f64>() / nf;
            let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / nf;
            let (true_mean, true_var) = (shape * scale, shape * scale * scale);
            // Fourth central moment of a gamma: (3 k^2 + 6 k) theta^4, for the variance's standard error.
            let mu4 = (3.0 * shape * shape + 6.0 * shape) * scale.powi(4);
            let se_mean = (true_var / nf).sqrt();
            let se_var = ((mu4 - true_var * true_var) / nf).sqrt();
            assert!((mean - true_mean).abs() < 5.0 * se_mean, "shape {shape}: mean {mean} vs {true_mean}");
            assert!((var - true_var).abs() < 5.0 * se_var, "shape {shape}: variance {var} vs {true_var}");
        }
    }

    /// erf by Abramowitz & Stegun 7.1.26 (|error| < 1.5e-7), enough for a KS test at n = 1e5.
    fn erf(x: f64) -> f64 {
        let t = 1.0 / (1.0 + 0.3275911 * x.abs());
        let poly = t * (0.254829592 + t * (-0.284496736 + t * (1.421413741 + t * (-1.453152027 + t * 1.061405429))));
        (1.0 - poly * (-x * x).exp()).copysign(x)
    }

    fn ks_statistic(mut xs: Vec<f64>, cdf: impl Fn(f64) -> f64) -> f64 {
        xs.sort_by(f64::total_cmp);
        let n = xs.len() as f64;
        xs.iter()
            .enumerate()
            .map(|(i, &x)| {
                let f = cdf(x);
                (f - i as f64 / n).abs().max(((i + 1) as f64 / n - f).abs())
            })
            .fold(0.0, f64::max)
    }

    type Cdf = Box<dyn Fn(f64) -> f64>;

    #[test]
    fn gamma_distribution_matches_closed_form_cdfs() {
        let n = 100_000;
        // Kolmogorov-Smirnov: D < 1.63 / sqrt(n) at the 1 % level.
        let limit = 1.63 / (n as f64).sqrt();
        let cases: [(f64, Cdf); 3] = [
            // Gamma(1/2, 1) is chi^2_1 / 2: P(X <= x) = erf(sqrt(x)); exercises the boost.
            (0.5, Box::new(|x: f64| erf(x.sqrt()))),
            (1.0, Box::new(|x: f64| 1.0 - (-x).exp())),
            (3.0, Box::new(|x: f64| 1.0 - (-x).exp() * (1.0 + x + 0.5 * x * x))),
        ];
        for (shape, cdf) in cases {
            let gamma = Gamma::new(shape, 1.0).unwrap();
            let mut rng = Rng::new(99);
            let xs: Vec<f64> = (0..n).map(|_| gamma.sample(&mut rng)).collect();
            let d = ks_statistic(xs, cdf);
            assert!(d < limit, "shape {shape}: KS statistic {d} >= {limit}");
        }
    }

    #[test]
    fn gamma_rejects_parameters_out_of_range() {
        assert!(matches!(Gamma::new(0.0, 1.0), Err(RandomError::OutOfRange { parameter: "gamma shape", .. })));
        assert!(matches!(Gamma::new(f64::NAN, 1.0), Err(RandomError::OutOfRange { .. })));
        assert!(matches!(Gamma::new(1.0, -1.0), Err(RandomError::OutOfRange { parameter: "gamma scale", .. })));
        assert!(matches!(Gamma::new(1.0, f64::INFINITY), Err(RandomError::OutOfRange { .. })));
    }
}
