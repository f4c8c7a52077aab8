//! Anti-alias decimation from the internal step to the output rate (MODEL.md §6 "Step and output").
//!
//! The internal step is dt = 1/(N fs_out). The output is a linear-phase FIR low-pass of the
//! full-rate signal (flat to 0.4 fs_out, >= 80 dB down from 0.5 fs_out up to the input Nyquist,
//! i.e. everything that would alias into [0, 0.5 fs_out)), kept every N-th sample. One filter
//! at the full rate would need thousands of taps, so N is split into a cascade of stages:
//!
//! * the odd prime factors first, largest first, each a polyphase Kaiser-windowed-sinc low-pass
//!   that only has to reject what would alias into [0, 0.5 fs_out) (a wide transition band);
//! * then half-band stages for the factors 2 (every other tap is zero);
//! * last, the smallest factor, the one sharp stage (0.4 -> 0.5 fs_out), at the lowest rate.
//!
//! Every stage is symmetric with an odd tap count, so the cascade has an exact linear phase and a
//! whole-number delay `D = delay_input_samples()` (input samples). The decimation phase is chosen
//! so that output frames land on the output grid: the k-th frame returned (k = 0, 1, ...) is the
//! filtered signal at input index `(k - output_latency()) N`, where input index 0 is the first
//! frame pushed. To align output sample j with time `settle + j / fs_out` when pushing from t = 0:
//! drop the first `settle_s * fs_out + output_latency()` frames, and push `delay_input_samples()`
//! frames beyond the last wanted input index (keep simulating the physics; do not pad with zeros)
//! so the last wanted frame comes out.

use super::cpu::x86_64_v3_available;
use super::error::SolverError;
use super::fir::{kaiser_beta, kaiser_lowpass, kaiser_taps, stopband_peak};

/// The anti-alias requirement, as fractions of the output rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AntiAliasSpec {
    /// Passband edge / fs_out (default 0.4): flat within the design ripple below it.
    pub passband_edge: f64,
    /// Stopband edge / fs_out (default 0.5): attenuated by `attenuation_db` from it to the input Nyquist.
    pub stopband_edge: f64,
    /// Stopband attenuation (dB, default 80).
    pub attenuation_db: f64,
}

impl Default for AntiAliasSpec {
    fn default() -> Self {
        Self { passband_edge: 0.4, stopband_edge: 0.5, attenuation_db: 80.0 }
    }
}

impl AntiAliasSpec {
    /// Extra attenuation each stage is designed for: Kaiser's length formula is an estimate.
    const DESIGN_MARGIN_DB: f64 = 3.0;

    fn validate(&self) -> Result<(), SolverError> {
        if !(self.stopband_edge > 0.0 && self.stopband_edge <= 0.5) {
            return Err(SolverError::OutOfRange {
                parameter: "anti-alias stopband edge / fs_out",
                value: self.stopband_edge,
                range: "(0, 0.5]",
            });
        }
        if !(self.passband_edge > 0.0 && self.passband_edge < self.stopband_edge) {
            return Err(SolverError::OutOfRange {
                parameter: "anti-alias passband edge / fs_out",
                value: self.passband_edge,
                range: "(0, stopband edge)",
            });
        }
        if !(20.0..=150.0).contains(&self.attenuation_db) {
            return Err(SolverError::OutOfRange {
                parameter: "anti-alias attenuation (dB)",
                value: self.attenuation_db,
                range: "[20, 150]",
            });
        }
        Ok(())
    }
}

/// Most internal steps per output sample a decimator accepts.
pub const MAX_STEPS_PER_SAMPLE: usize = 1 << 16;
/// Most channels one decimator filters.
pub const MAX_CHANNELS: usize = 64;
/// Most filter taps a cascade may hold (memory: 8 bytes per tap, plus 16 per tap and channel).
pub const MAX_TAPS: usize = 1 << 18;

/// N = ceil(1 / (fs_out dt_requested)): internal steps per output sample, so dt = 1/(N fs_out) <= dt_requested.
///
/// A ratio within 1e-9 (relative) of an integer counts as that integer, so that e.g. 10 kHz at
/// 10 us gives 10, not 11, despite rounding in the product.
pub fn steps_per_sample(sample_rate_hz: f64, dt_requested_s: f64) -> Result<usize, SolverError> {
    if !(sample_rate_hz > 0.0 && sample_rate_hz.is_finite()) {
        return Err(SolverError::OutOfRange {
            parameter: "output sample rate (Hz)",
            value: sample_rate_hz,
            range: "(0, inf)",
        });
    }
    if !(dt_requested_s > 0.0 && dt_requested_s.is_finite()) {
        return Err(SolverError::OutOfRange {
            parameter: "requested time step (s)",
            value: dt_requested_s,
            range: "(0, inf)",
        });
    }
    let ratio = 1.0 / (sample_rate_hz * dt_requested_s);
    if ratio > MAX_STEPS_PER_SAMPLE as f64 {
        return Err(SolverError::OutOfRange {
            parameter: "internal steps per output sample",
            value: ratio.ceil(),
            range: "[1, 65536]",
        });
    }
    Ok(((ratio * (1.0 - 1e-9)).ceil() as usize).max(1))
}

/// The smallest N' >= `steps_per_sample(..)` whose prime factors are 2, 3 and 5 only.
///
/// The step dt = 1/(N' fs_out) only gets smaller, so it is safe; it keeps the cascade cheap when N
/// would be a large prime (a single sharp stage of ~50 N taps).
pub fn choose_steps_per_sample(sample_rate_hz: f64, dt_requested_s: f64) -> Result<usize, SolverError> {
    let n = steps_per_sample(sample_rate_hz, dt_requested_s)?;
    let is_smooth = |mut m: usize| {
        for p in [2, 3, 5] {
            while m.is_multiple_of(p) {
                m /= p;
            }
        }
        m == 1
    };
    // Smooth numbers are dense: there is one below 2n, so this loop is short.
    Ok((n..).find(|&m| is_smooth(m)).unwrap_or(n))
}

/// The prime factors of n in cascade order: odd factors largest first, then the 2s, and the
/// smallest factor last (the one sharp stage, run at the lowest rate).
fn cascade_factors(n: usize) -> Vec<usize> {
    let mut primes = Vec::new();
    let (mut m, mut p) = (n, 2);
    while m > 1 {
        if p * p > m {
            primes.push(m);
            break;
        }
        while m % p == 0 {
            primes.push(p);
            m /= p;
        }
        p += 1;
    }
    if primes.is_empty() {
        return primes;
    }
    primes.sort_unstable();
    let last = primes.remove(0);
    primes.sort_unstable_by(|a, b| {
        // Odd factors (descending) before the 2s.
        (*a == 2).cmp(&(*b == 2)).then(b.cmp(a))
    });
    primes.push(last);
    primes
}

/// One polyphase branch: the sub-filter h[q d + p] and the delay line of the samples it sees.
#[derive(Debug, Clone)]
struct Branch {
    /// First non-zero q.
    first: usize,
    /// Coefficients h[q d + p] for q in first..first + coeffs.len().
    coeffs: Vec<f64>,
    /// Delay-line length: the largest q with a non-zero coefficient, plus one (0: no taps).
    history: usize,
    /// Per channel, 2 * history values: each sample is written twice so the newest `history`
    /// samples are always one contiguous slice.
    lines: Vec<f64>,
    /// Position of the newest sample in each channel's line.
    pos: usize,
}

/// A decimate-by-d FIR stage for several channels with shared taps.
#[derive(Debug, Clone)]
struct Stage {
    factor: usize,
    taps: usize,
    nonzero_taps: usize,
    /// Polyphase (half-band stages: one branch holds only the centre tap, the other the odd
    /// taps, so the zeros cost nothing) or one dense delay line (one long dot product per output
    /// beats d short ones).
    polyphase: bool,
    branches: Vec<Branch>,
    /// Polyphase branch the next input goes to, counting down d-1, ..., 1, 0; an output follows 0.
    next_branch: usize,
    initial_branch: usize,
    output: Vec<f64>,
}

/// Sum of products with four independent accumulators: lane l sums the products l, l + 4, ...
/// in order, then (l0 + l1) + (l2 + l3) + the tail, on every path.
#[inline(always)]
fn dot<const WIDE: bool>(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let ((a4, a_tail), (b4, b_tail)) = (a[..n].as_chunks::<4>(), b[..n].as_chunks::<4>());
    #[cfg(target_arch = "x86_64")]
    let acc = if WIDE {
        // SAFETY: WIDE is only set inside `cascade_wide`, which runs when the CPU has AVX2.
        unsafe { lane_sums_avx2(a4, b4) }
    } else {
        lane_sums(a4, b4)
    };
    #[cfg(not(target_arch = "x86_64"))]
    let acc = lane_sums(a4, b4);
    let mut tail = 0.0;
    for (x, y) in a_tail.iter().zip(b_tail) {
        tail += x * y;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// The four lane sums of [`dot`].
#[inline(always)]
fn lane_sums(a: &[[f64; 4]], b: &[[f64; 4]]) -> [f64; 4] {
    let mut acc = [0.0f64; 4];
    for (x, y) in a.iter().zip(b) {
        acc = [acc[0] + x[0] * y[0], acc[1] + x[1] * y[1], acc[2] + x[2] * y[2], acc[3] + x[3] * y[3]];
    }
    acc
}

/// [`lane_sums`] in one 256-bit register (the compiler's own vectorisation of it shuffles pairs).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn lane_sums_avx2(a: &[[f64; 4]], b: &[[f64; 4]]) -> [f64; 4] {
    use std::arch::x86_64::{_mm256_add_pd, _mm256_loadu_pd, _mm256_mul_pd, _mm256_setzero_pd, _mm256_storeu_pd};
    let mut acc = _mm256_setzero_pd();
    for (x, y) in a.iter().zip(b) {
        // SAFETY: each pointer addresses four f64 of a live array.
        let (x, y) = unsafe { (_mm256_loadu_pd(x.as_ptr()), _mm256_loadu_pd(y.as_ptr())) };
        acc = _mm256_add_pd(acc, _mm256_mul_pd(x, y));
    }
    let mut lanes = [0.0f64; 4];
    // SAFETY: `lanes` holds four f64.
    unsafe { _mm256_storeu_pd(lanes.as_mut_ptr(), acc) };
    lanes
}

impl Stage {
    fn new(taps: &[f64], factor: usize, channels: usize, phase: usize, polyphase: bool) -> Self {
        let branch_count = if polyphase { factor } else { 1 };
        let branches = (0..branch_count)
            .map(|p| {
                let sub: Vec<f64> = taps.iter().skip(p).step_by(branch_count).copied().collect();
                match (sub.iter().position(|c| *c != 0.0), sub.iter().rposition(|c| *c != 0.0)) {
                    (Some(first), Some(last)) => Branch {
                        first,
                        coeffs: sub[first..=last].to_vec(),
                        history: last + 1,
                        lines: vec![0.0; channels * 2 * (last + 1)],
                        pos: 0,
                    },
                    _ => Branch { first: 0, coeffs: Vec::new(), history: 0, lines: Vec::new(), pos: 0 },
                }
            })
            .collect();
        Self {
            factor,
            taps: taps.len(),
            nonzero_taps: taps.iter().filter(|c| **c != 0.0).count(),
            polyphase,
            branches,
            next_branch: phase,
            initial_branch: phase,
            output: vec![0.0; channels],
        }
    }

    /// Takes one input frame into its branch's delay lines; true when an output is due (then
    /// [`emit`](Self::emit) computes it). The cheap part, run for every input.
    #[inline(always)]
    fn store(&mut self, frame: &[f64]) -> bool {
        let p = self.next_branch;
        let branch = &mut self.branches[if self.polyphase { p } else { 0 }];
        let h = branch.history;
        if h > 0 {
            let pos = if branch.pos == 0 { h - 1 } else { branch.pos - 1 };
            branch.pos = pos;
            // Channel c's line starts at c * 2h (indexing, not chunks: no division per input).
            let mut at = pos;
            for &x in frame {
                branch.lines[at] = x;
                branch.lines[at + h] = x;
                at += 2 * h;
            }
        }
        if p != 0 {
            self.next_branch = p - 1;
            return false;
        }
        self.next_branch = self.factor - 1;
        true
    }

    /// Computes the output frame into `self.output` once [`store`](Self::store) said it is due.
    #[inline(always)]
    fn emit<const WIDE: bool>(&mut self) {
        for (c, out) in self.output.iter_mut().enumerate() {
            let mut sum = 0.0;
            for b in &self.branches {
                if b.history > 0 {
                    let start = c * 2 * b.history + b.pos + b.first;
                    sum += dot::<WIDE>(&b.coeffs, &b.lines[start..start + b.coeffs.len()]);
                }
            }
            *out = sum;
        }
    }

    /// Takes one input frame; true when an output frame is ready in `self.output`.
    #[inline(always)]
    fn push<const WIDE: bool>(&mut self, frame: &[f64]) -> bool {
        let due = self.store(frame);
        if due {
            self.emit::<WIDE>();
        }
        due
    }

    fn reset(&mut self) {
        for b in &mut self.branches {
            b.lines.iter_mut().for_each(|x| *x = 0.0);
            b.pos = 0;
        }
        self.next_branch = self.initial_branch;
        self.output.iter_mut().for_each(|x| *x = 0.0);
    }
}

/// What one stage of the cascade is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StageSummary {
    /// Its decimation factor.
    pub factor: usize,
    /// Its tap count (odd).
    pub taps: usize,
    /// Its non-zero taps: the multiply-adds per stage output and channel.
    pub nonzero_taps: usize,
}

/// A streaming, multichannel anti-alias decimator by N = internal steps per output sample.
#[derive(Debug, Clone)]
pub struct Decimator {
    steps_per_sample: usize,
    channels: usize,
    spec: AntiAliasSpec,
    stages: Vec<Stage>,
    delay_input_samples: usize,
    /// Output frame for N = 1 (no stages).
    passthrough: Vec<f64>,
    /// The cascade runs compiled for x86-64-v3 (AVX2, FMA).
    wide_simd: bool,
}

impl Decimator {
    /// Stages up to this many taps have their stopband measured at design time (cost ~8 L^2);
    /// longer ones, where Kaiser's formula is accurate, rely on the design margin.
    const VERIFIED_TAPS: usize = 2048;

    /// A decimator by `steps_per_sample` for `channels` channels with the default 0.4 / 0.5 / 80 dB spec.
    pub fn new(steps_per_sample: usize, channels: usize) -> Result<Self, SolverError> {
        Self::with_spec(steps_per_sample, channels, AntiAliasSpec::default())
    }

    /// A decimator with an explicit anti-alias spec; designs and plans every stage once, here.
    pub fn with_spec(steps_per_sample: usize, channels: usize, spec: AntiAliasSpec) -> Result<Self, SolverError> {
        if !(1..=MAX_STEPS_PER_SAMPLE).contains(&steps_per_sample) {
            return Err(SolverError::OutOfRange {
                parameter: "internal steps per output sample",
                value: steps_per_sample as f64,
                range: "[1, 65536]",
            });
        }
        if !(1..=MAX_CHANNELS).contains(&channels) {
            return Err(SolverError::OutOfRange {
                parameter: "decimator channels",
                value: channels as f64,
                range: "[1, 64]",
            });
        }
        spec.validate()?;
        let factors = cascade_factors(steps_per_sample);
        let attenuation = spec.attenuation_db + AntiAliasSpec::DESIGN_MARGIN_DB;
        let beta = kaiser_beta(attenuation);
        // Designs in units of fs_out: stage j runs at `rate` = N / (product of earlier factors).
        let mut designs = Vec::with_capacity(factors.len());
        let mut rate = steps_per_sample as f64;
        let mut total_taps = 0usize;
        for (j, &d) in factors.iter().enumerate() {
            let is_last = j + 1 == factors.len();
            let next_rate = rate / d as f64;
            let (cutoff, transition, half_band) = if is_last {
                (0.5 * (spec.passband_edge + spec.stopband_edge), spec.stopband_edge - spec.passband_edge, false)
            } else if d == 2 {
                // Band edges at rate/4 -/+ (rate/4 - stopband edge): passband up to the stopband edge.
                (0.25 * rate, 0.5 * rate - 2.0 * spec.stopband_edge, true)
            } else {
                let stop = next_rate - spec.stopband_edge;
                (0.5 * (spec.passband_edge + stop), stop - spec.passband_edge, false)
            };
            // Half-bands keep 4k + 3 taps, so that their outermost taps are non-zero ones.
            let step = if half_band { 4 } else { 2 };
            let mut taps = kaiser_taps(attenuation, transition / rate);
            if half_band && (taps / 2).is_multiple_of(2) {
                taps += 2;
            }
            if total_taps + taps > MAX_TAPS {
                return Err(SolverError::TooManyTaps { steps_per_sample, taps: total_taps + taps, limit: MAX_TAPS });
            }
            // Kaiser's length formula is loose for short filters (wide transitions): measure the
            // stopband and lengthen until the spec itself (without the margin) is met.
            let required = 10f64.powf(-spec.attenuation_db / 20.0);
            let stop_from = (cutoff + 0.5 * transition) / rate;
            while taps <= Self::VERIFIED_TAPS
                && stopband_peak(&kaiser_lowpass(taps, cutoff / rate, beta, half_band), stop_from, 8) > required
            {
                taps += step;
            }
            total_taps += taps;
            if total_taps > MAX_TAPS {
                return Err(SolverError::TooManyTaps { steps_per_sample, taps: total_taps, limit: MAX_TAPS });
            }
            designs.push((d, taps, cutoff / rate, half_band));
            rate = next_rate;
        }
        // Delay (input samples) and the decimation phase that puts outputs on the output grid.
        let mut delay = 0usize;
        let mut stride = 1usize;
        for &(d, taps, _, _) in &designs {
            delay += stride * (taps / 2);
            stride *= d;
        }
        let mut phase = delay % steps_per_sample;
        let stages = designs
            .iter()
            .map(|&(d, taps, cutoff, half_band)| {
                let h = kaiser_lowpass(taps, cutoff, beta, half_band);
                let stage = Stage::new(&h, d, channels, phase % d, half_band);
                phase /= d;
                stage
            })
            .collect();
        Ok(Self {
            steps_per_sample,
            channels,
            spec,
            stages,
            delay_input_samples: delay,
            passthrough: vec![0.0; channels],
            wide_simd: x86_64_v3_available(),
        })
    }

    /// Takes one frame of `channels()` values at the internal rate; every N-th call returns the output frame.
    #[inline]
    pub fn push(&mut self, frame: &[f64]) -> Result<Option<&[f64]>, SolverError> {
        if frame.len() != self.channels {
            return Err(SolverError::DofMismatch { what: "decimator frame", len: frame.len(), dofs: self.channels });
        }
        let Some(first) = self.stages.first_mut() else {
            self.passthrough.copy_from_slice(frame);
            return Ok(Some(&self.passthrough));
        };
        // Most inputs only enter the first stage's delay line: that part stays inline.
        if !first.store(frame) {
            return Ok(None);
        }
        let ready = self.cascade();
        Ok(if ready { self.stages.last().map(|s| s.output.as_slice()) } else { None })
    }

    /// The first stage's due output and everything it feeds; true when the last stage has an output.
    fn cascade(&mut self) -> bool {
        #[cfg(target_arch = "x86_64")]
        if self.wide_simd {
            // SAFETY: `wide_simd` is set only when the CPU reports AVX2 and FMA.
            return unsafe { self.cascade_wide() };
        }
        self.cascade_body::<false>()
    }

    /// [`cascade`](Self::cascade) compiled for x86-64-v3 (the dot products on 256-bit registers;
    /// no FMA contraction, so the bits equal the baseline's).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn cascade_wide(&mut self) -> bool {
        self.cascade_body::<true>()
    }

    #[inline(always)]
    fn cascade_body<const WIDE: bool>(&mut self) -> bool {
        self.stages[0].emit::<WIDE>();
        for j in 1..self.stages.len() {
            let (done, rest) = self.stages.split_at_mut(j);
            if !rest[0].push::<WIDE>(&done[j - 1].output) {
                return false;
            }
        }
        true
    }

    /// Clears the filter state, as if newly built.
    pub fn reset(&mut self) {
        self.stages.iter_mut().for_each(Stage::reset);
    }

    /// N, the decimation factor.
    pub fn steps_per_sample(&self) -> usize {
        self.steps_per_sample
    }

    /// Channels per frame.
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// The anti-alias spec the stages were designed for.
    pub fn spec(&self) -> AntiAliasSpec {
        self.spec
    }

    /// The cascade's group delay in input samples (a whole number: every stage is odd-length
    /// symmetric); also how many extra inputs flush the last wanted output out.
    pub fn delay_input_samples(&self) -> usize {
        self.delay_input_samples
    }

    /// Frames of latency: the k-th frame returned estimates the signal at input index
    /// `(k - output_latency()) * N` (floor of the delay in output samples).
    pub fn output_latency(&self) -> usize {
        self.delay_input_samples / self.steps_per_sample
    }

    /// Multiply-adds per output sample and channel.
    pub fn macs_per_output_sample(&self) -> usize {
        let mut rate_ratio = self.steps_per_sample;
        self.stages
            .iter()
            .map(|s| {
                rate_ratio /= s.factor;
                s.nonzero_taps * rate_ratio
            })
            .sum()
    }

    /// Multiply-adds per input sample and channel.
    pub fn macs_per_input_sample(&self) -> f64 {
        self.macs_per_output_sample() as f64 / self.steps_per_sample as f64
    }

    /// The stages in the order the signal meets them.
    pub fn stages(&self) -> Vec<StageSummary> {
        self.stages
            .iter()
            .map(|s| StageSummary { factor: s.factor, taps: s.taps, nonzero_taps: s.nonzero_taps })
            .collect()
    }
}

#[cfg(test)]
#[path = "decimate_tests.rs"]
mod tests;
