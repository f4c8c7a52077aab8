//! Vibration severity zones of ISO 20816-3:2022 for broadband velocity RMS on bearing housings. It
//! replaced ISO 10816-3:2009 for these machines and kept its zone boundaries (Annex A), so the zones
//! are named after the current standard; responses still carry them under the old name too.

use serde::{Deserialize, Serialize};

/// Machine group of ISO 20816-3 (as of ISO 10816-3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum MachineGroup {
    /// Group 1: large machines, 300 kW to 50 MW; electrical machines with shaft height >= 315 mm.
    Group1,
    /// Group 2: medium machines, 15 kW to 300 kW; electrical machines with 160 mm <= shaft height < 315 mm.
    #[default]
    Group2,
}

/// Support flexibility of ISO 20816-3 (as of ISO 10816-3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Support {
    /// Lowest natural frequency of machine and support at least 25 % above the main excitation.
    #[default]
    Rigid,
    /// Any other support.
    Flexible,
}

/// Evaluation zone of ISO 20816-3 (as of ISO 10816-3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
pub enum Zone {
    /// Newly commissioned machines.
    A,
    /// Acceptable for unrestricted long-term operation.
    B,
    /// Unsatisfactory for long-term continuous operation; run for a limited period only.
    C,
    /// Severe enough to cause damage.
    D,
}

/// Velocity RMS boundaries between zones (mm/s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct ZoneBoundaries {
    /// Boundary A/B (mm/s).
    pub ab_mm_s: f64,
    /// Boundary B/C (mm/s).
    pub bc_mm_s: f64,
    /// Boundary C/D (mm/s).
    pub cd_mm_s: f64,
}

/// Where the thresholds come from, and where they do not apply.
pub const SOURCE_NOTE: &str = "Zone boundaries of ISO 20816-3:2022, which superseded ISO 10816-3:2009 and kept the \
values of its Annex A (Table A.1 group 1, Table A.2 group 2): broadband r.m.s. velocity on the bearing housings of \
machines of 15 kW to 50 MW running at 120-15000 r/min, measured 10-1000 Hz above 600 r/min. They judge a whole \
machine in situ: they do not apply to smaller machines, to other measurement positions, or to a simulated ring \
acceleration.";

impl ZoneBoundaries {
    /// The boundaries of a group and support.
    pub fn of(group: MachineGroup, support: Support) -> Self {
        let (ab_mm_s, bc_mm_s, cd_mm_s) = match (group, support) {
            (MachineGroup::Group1, Support::Rigid) => (2.3, 4.5, 7.1),
            (MachineGroup::Group1, Support::Flexible) => (3.5, 7.1, 11.0),
            (MachineGroup::Group2, Support::Rigid) => (1.4, 2.8, 4.5),
            (MachineGroup::Group2, Support::Flexible) => (2.3, 4.5, 7.1),
        };
        Self { ab_mm_s, bc_mm_s, cd_mm_s }
    }

    /// The zone a velocity RMS (mm/s) falls in; a value on a boundary belongs to the upper zone.
    pub fn zone(&self, velocity_rms_mm_s: f64) -> Zone {
        if velocity_rms_mm_s < self.ab_mm_s {
            Zone::A
        } else if velocity_rms_mm_s < self.bc_mm_s {
            Zone::B
        } else if velocity_rms_mm_s < self.cd_mm_s {
            Zone::C
        } else {
            Zone::D
        }
    }
}

impl Zone {
    /// What the zone means, in the standard's words.
    pub fn meaning(self) -> &'static str {
        match self {
            Zone::A => "A: the vibration of newly commissioned machines",
            Zone::B => "B: acceptable for unrestricted long-term operation",
            Zone::C => "C: unsatisfactory for long-term continuous operation; run only until a remedy is possible",
            Zone::D => "D: severe enough to cause damage to the machine",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zones_follow_the_tables() {
        let b = ZoneBoundaries::of(MachineGroup::Group2, Support::Rigid);
        assert_eq!(b.zone(0.5), Zone::A);
        assert_eq!(b.zone(1.4), Zone::B);
        assert_eq!(b.zone(3.0), Zone::C);
        assert_eq!(b.zone(4.5), Zone::D);
        let b = ZoneBoundaries::of(MachineGroup::Group1, Support::Flexible);
        assert_eq!((b.ab_mm_s, b.bc_mm_s, b.cd_mm_s), (3.5, 7.1, 11.0));
        assert_eq!(b.zone(10.0), Zone::C);
        // Flexible supports and larger machines tolerate more
        for support in [Support::Rigid, Support::Flexible] {
            let g1 = ZoneBoundaries::of(MachineGroup::Group1, support);
            let g2 = ZoneBoundaries::of(MachineGroup::Group2, support);
            assert!(g1.ab_mm_s > g2.ab_mm_s && g1.cd_mm_s > g2.cd_mm_s);
        }
    }
}
