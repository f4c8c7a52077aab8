//! Kinematic fault frequencies of a bearing with a fixed outer ring (MODEL.md §1).

use super::Geometry;
use serde::{Deserialize, Serialize};

/// The characteristic frequencies of a bearing at one shaft speed, in Hz and in shaft orders.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct FaultFrequencies {
    /// Shaft speed (rpm).
    pub shaft_speed_rpm: f64,
    /// Shaft rotation frequency f_r (Hz).
    pub shaft_hz: f64,
    /// Fundamental train (cage) frequency (Hz).
    pub ftf_hz: f64,
    /// Ball pass frequency, outer race (Hz).
    pub bpfo_hz: f64,
    /// Ball pass frequency, inner race (Hz).
    pub bpfi_hz: f64,
    /// Ball spin frequency (Hz); a ball defect strikes the races at twice this.
    pub bsf_hz: f64,
    /// Twice the ball spin frequency (Hz): the rate of a ball defect's strikes.
    pub two_bsf_hz: f64,
    /// The same frequencies as multiples of the shaft frequency.
    pub orders: FaultOrders,
}

/// Characteristic frequencies divided by the shaft frequency.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct FaultOrders {
    /// FTF / f_r.
    pub ftf: f64,
    /// BPFO / f_r.
    pub bpfo: f64,
    /// BPFI / f_r.
    pub bpfi: f64,
    /// BSF / f_r.
    pub bsf: f64,
    /// 2 BSF / f_r.
    pub two_bsf: f64,
}

impl FaultOrders {
    /// The orders of a geometry: they depend on the geometry only.
    pub fn of(geometry: &Geometry) -> Self {
        let g = geometry.diameter_ratio();
        let z = f64::from(geometry.balls);
        let ftf = 0.5 * (1.0 - g);
        let bsf = geometry.pitch_diameter_m / (2.0 * geometry.ball_diameter_m) * (1.0 - g * g);
        Self { ftf, bpfo: z * ftf, bpfi: 0.5 * z * (1.0 + g), bsf, two_bsf: 2.0 * bsf }
    }
}

impl FaultFrequencies {
    /// The frequencies at a shaft speed in rpm.
    pub fn at_rpm(geometry: &Geometry, shaft_speed_rpm: f64) -> Self {
        let orders = FaultOrders::of(geometry);
        let fr = shaft_speed_rpm / 60.0;
        Self {
            shaft_speed_rpm,
            shaft_hz: fr,
            ftf_hz: orders.ftf * fr,
            bpfo_hz: orders.bpfo * fr,
            bpfi_hz: orders.bpfi * fr,
            bsf_hz: orders.bsf * fr,
            two_bsf_hz: orders.two_bsf * fr,
            orders,
        }
    }
}

/// The smallest and largest value of a quantity over a record.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ValueRange {
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
}

/// The characteristic frequencies of a record whose speed varies (MODEL.md §9): each a range over
/// the record, in Hz; the orders do not depend on the speed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct FaultFrequencyRanges {
    /// Shaft speed (rpm).
    pub shaft_speed_rpm: ValueRange,
    /// Shaft rotation frequency f_r (Hz).
    pub shaft_hz: ValueRange,
    /// Fundamental train (cage) frequency (Hz).
    pub ftf_hz: ValueRange,
    /// Ball pass frequency, outer race (Hz).
    pub bpfo_hz: ValueRange,
    /// Ball pass frequency, inner race (Hz).
    pub bpfi_hz: ValueRange,
    /// Ball spin frequency (Hz).
    pub bsf_hz: ValueRange,
    /// Twice the ball spin frequency (Hz).
    pub two_bsf_hz: ValueRange,
    /// The frequencies as multiples of the shaft frequency: fixed lines in an order spectrum.
    pub orders: FaultOrders,
}

/// A job's characteristic frequencies as its status document states them: numbers when the shaft
/// speed is constant, each a range over the output when it varies (the two shapes share no
/// numeric field, so a document matches exactly one).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(untagged)]
pub enum JobFaultFrequencies {
    /// At a constant shaft speed.
    Constant(FaultFrequencies),
    /// Over an output whose shaft speed varies (MODEL.md §9).
    Varying(FaultFrequencyRanges),
}

impl FaultFrequencyRanges {
    /// The ranges for shaft speeds from `min_rpm` to `max_rpm` (every frequency is proportional to the speed).
    pub fn between_rpm(geometry: &Geometry, min_rpm: f64, max_rpm: f64) -> Self {
        let (lo, hi) = (FaultFrequencies::at_rpm(geometry, min_rpm), FaultFrequencies::at_rpm(geometry, max_rpm));
        let r = |a: f64, b: f64| ValueRange { min: a, max: b };
        Self {
            shaft_speed_rpm: r(lo.shaft_speed_rpm, hi.shaft_speed_rpm),
            shaft_hz: r(lo.shaft_hz, hi.shaft_hz),
            ftf_hz: r(lo.ftf_hz, hi.ftf_hz),
            bpfo_hz: r(lo.bpfo_hz, hi.bpfo_hz),
            bpfi_hz: r(lo.bpfi_hz, hi.bpfi_hz),
            bsf_hz: r(lo.bsf_hz, hi.bsf_hz),
            two_bsf_hz: r(lo.two_bsf_hz, hi.two_bsf_hz),
            orders: lo.orders,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn uer204_matches_model_md() {
        let g = Geometry::ball_mm(8, 7.92, 34.55, 0.0);
        let f = FaultFrequencies::at_rpm(&g, 2100.0);
        assert!(close(f.orders.bpfo, 3.0831, 5e-5), "{}", f.orders.bpfo);
        assert!(close(f.orders.bpfi, 4.9169, 5e-5), "{}", f.orders.bpfi);
        assert!(close(f.bpfo_hz, 107.91, 5e-3), "{}", f.bpfo_hz);
        assert!(close(f.bpfi_hz, 172.09, 5e-3), "{}", f.bpfi_hz);
        assert!(close(f.ftf_hz, 13.488, 5e-4), "{}", f.ftf_hz);
        assert!(close(f.bsf_hz, 72.33, 5e-3), "{}", f.bsf_hz);
    }

    #[test]
    fn cwru_drive_end_matches_published_orders() {
        let g = Geometry::ball_mm(9, 0.3126 * 25.4, 1.537 * 25.4, 0.0);
        let o = FaultOrders::of(&g);
        assert!(close(o.bpfo, 3.5848, 5e-5), "{}", o.bpfo);
        assert!(close(o.bpfi, 5.4152, 5e-5), "{}", o.bpfi);
        assert!(close(o.ftf, 0.39831, 5e-6), "{}", o.ftf);
        assert!(close(o.bsf, 2.3567, 5e-5), "{}", o.bsf);
        // CWRU's "ball spin" 4.7135 is 2 BSF
        assert!(close(o.two_bsf, 4.7135, 1e-4), "{}", o.two_bsf);
    }

    proptest! {
        #[test]
        fn kinematic_identities(
            z in 3u32..40,
            d_mm in 1.0f64..50.0,
            ratio in 0.05f64..0.45,
            psi in 0.0f64..44.0,
            rpm in 1.0f64..30000.0,
        ) {
            let g = Geometry::ball_mm(z, d_mm, d_mm / ratio, psi);
            let f = FaultFrequencies::at_rpm(&g, rpm);
            let zf = f64::from(z);
            let tol = 1e-9 * f.bpfi_hz.max(1.0);
            prop_assert!(close(f.bpfo_hz + f.bpfi_hz, zf * f.shaft_hz, tol));
            prop_assert!(close(f.bpfo_hz, zf * f.ftf_hz, tol));
            prop_assert!(f.ftf_hz < 0.5 * f.shaft_hz && f.ftf_hz > 0.0);
            prop_assert!(f.bpfo_hz < f.bpfi_hz);
            prop_assert!(close(f.two_bsf_hz, 2.0 * f.bsf_hz, tol));
            // Orders times f_r give the frequencies
            prop_assert!(close(f.orders.bpfi * f.shaft_hz, f.bpfi_hz, tol));
        }
    }
}
