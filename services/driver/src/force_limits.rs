//! Force limits by body region, after ISO/TS 15066:2016 Annex A (Table A.2), and the driver's reaction to them.
//!
//! The measured force on the tool (contact and person together: the F/T sensor cannot tell them apart) is held
//! against the lowest limit of the body regions the cell's risk assessment says the tool may meet
//! (`force_limits.regions`). Above the quasi-static limit the driver goes compliant (zero force reference, the
//! lowest safe impedance: the robot yields to the force and backs off instead of holding a clamp); above the
//! transient limit it also latches a protective stop.

use serde::{Deserialize, Serialize};

use crate::config::{Bounds, ConfigError, Limits};

/// A body region of ISO/TS 15066:2016 Annex A, Table A.2.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BodyRegion {
    /// Skull and forehead.
    SkullForehead,
    /// Face.
    Face,
    /// Neck.
    Neck,
    /// Back and shoulders.
    BackShoulders,
    /// Chest.
    Chest,
    /// Abdomen.
    Abdomen,
    /// Pelvis.
    Pelvis,
    /// Upper arm and elbow joint.
    UpperArmElbow,
    /// Lower arm and wrist joint.
    LowerArmWrist,
    /// Hand and fingers.
    HandFingers,
    /// Thigh and knee.
    ThighKnee,
    /// Lower leg.
    LowerLeg,
}

impl BodyRegion {
    /// Every region, in the order of Table A.2.
    pub const ALL: [BodyRegion; 12] = [
        Self::SkullForehead,
        Self::Face,
        Self::Neck,
        Self::BackShoulders,
        Self::Chest,
        Self::Abdomen,
        Self::Pelvis,
        Self::UpperArmElbow,
        Self::LowerArmWrist,
        Self::HandFingers,
        Self::ThighKnee,
        Self::LowerLeg,
    ];

    /// The name used in `driver.toml`.
    pub fn name(self) -> &'static str {
        match self {
            Self::SkullForehead => "skull_forehead",
            Self::Face => "face",
            Self::Neck => "neck",
            Self::BackShoulders => "back_shoulders",
            Self::Chest => "chest",
            Self::Abdomen => "abdomen",
            Self::Pelvis => "pelvis",
            Self::UpperArmElbow => "upper_arm_elbow",
            Self::LowerArmWrist => "lower_arm_wrist",
            Self::HandFingers => "hand_fingers",
            Self::ThighKnee => "thigh_knee",
            Self::LowerLeg => "lower_leg",
        }
    }

    /// The permissible quasi-static contact force of ISO/TS 15066:2016 Table A.2, N.
    pub fn annex_a_quasi_static_n(self) -> f64 {
        match self {
            Self::SkullForehead => 130.0,
            Self::Face => 65.0,
            Self::Neck => 150.0,
            Self::BackShoulders => 210.0,
            Self::Chest => 140.0,
            Self::Abdomen => 110.0,
            Self::Pelvis => 180.0,
            Self::UpperArmElbow => 150.0,
            Self::LowerArmWrist => 160.0,
            Self::HandFingers => 140.0,
            Self::ThighKnee => 220.0,
            Self::LowerLeg => 130.0,
        }
    }

    /// The permissible transient contact force, N: twice the quasi-static value (the multiplier of Table A.2),
    /// except for skull, forehead and face, where the standard allows no transient contact: the quasi-static
    /// value.
    pub fn annex_a_transient_n(self) -> f64 {
        match self {
            Self::SkullForehead | Self::Face => self.annex_a_quasi_static_n(),
            _ => 2.0 * self.annex_a_quasi_static_n(),
        }
    }
}

/// A cell's own limits for one body region (lower than Annex A where its risk assessment says so).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegionLimit {
    /// The region.
    pub region: BodyRegion,
    /// Quasi-static limit, N; in (0, Annex A value].
    pub quasi_static_n: f64,
    /// Transient limit, N; in [quasi_static_n, Annex A value].
    pub transient_n: f64,
}

/// `[force_limits]`: which body regions the tool may meet, their limits, and the compliant reaction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForceLimits {
    /// The body regions the tool may meet in this cell; the lowest of their limits applies. Default
    /// `["hand_fingers"]` (140 N quasi-static, 280 N transient); at least one.
    pub regions: Vec<BodyRegion>,
    /// Limits replacing Annex A's for some regions (`[[force_limits.region_limits]]` with `region`,
    /// `quasi_static_n`, `transient_n`); each at most the Annex A value. Default none.
    pub region_limits: Vec<RegionLimit>,
    /// Translational mass while compliant, kg. Default 5; within `bounds.mass_kg`.
    pub compliant_mass_kg: f64,
    /// Translational damping while compliant, N s/m: with zero force reference the robot moves away at
    /// `force / damping` (within the speed limit). Default 200; within `bounds.damping_ns_per_m`.
    pub compliant_damping_ns_per_m: f64,
    /// Compliance ends once the force stays below this fraction of the quasi-static limit for `release_s`.
    /// Default 0.5; in (0, 1).
    pub release_fraction: f64,
    /// How long the force must stay low before compliance ends (timed as `timing.fault_stop_s`), s; the driver then ramps from
    /// the compliant impedance to the safe one (fallback), every earlier plan dropped. Default 0.2; in (0, 10].
    pub release_s: f64,
}

impl Default for ForceLimits {
    fn default() -> Self {
        Self {
            regions: vec![BodyRegion::HandFingers],
            region_limits: Vec::new(),
            compliant_mass_kg: 5.0,
            compliant_damping_ns_per_m: 200.0,
            release_fraction: 0.5,
            release_s: 0.2,
        }
    }
}

fn invalid(key: &str, value: impl ToString, range: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        key: key.to_owned(),
        value: value.to_string(),
        range: range.into(),
    }
}

impl ForceLimits {
    /// The limits of `region`: the cell's own if it gives some, else Annex A's. (quasi-static, transient), N.
    pub fn region(&self, region: BodyRegion) -> (f64, f64) {
        self.region_limits
            .iter()
            .rev()
            .find(|l| l.region == region)
            .map_or(
                (region.annex_a_quasi_static_n(), region.annex_a_transient_n()),
                |l| (l.quasi_static_n, l.transient_n),
            )
    }

    /// The limits in force: the lowest quasi-static and the lowest transient limit over `regions`, N.
    pub fn effective(&self) -> (f64, f64) {
        self.regions
            .iter()
            .fold((f64::INFINITY, f64::INFINITY), |(q, t), r| {
                let (rq, rt) = self.region(*r);
                (q.min(rq), t.min(rt))
            })
    }

    /// Checks every value; the error names the key.
    pub(crate) fn validate(&self, bounds: &Bounds, limits: &Limits) -> Result<(), ConfigError> {
        if self.regions.is_empty() {
            return Err(invalid(
                "force_limits.regions",
                "[]",
                "at least one body region of ISO/TS 15066 Annex A",
            ));
        }
        for (i, l) in self.region_limits.iter().enumerate() {
            let key = |f: &str| format!("force_limits.region_limits[{i}].{f}");
            let (aq, at) = (l.region.annex_a_quasi_static_n(), l.region.annex_a_transient_n());
            if !(l.quasi_static_n > 0.0 && l.quasi_static_n <= aq) {
                return Err(invalid(
                    &key("quasi_static_n"),
                    l.quasi_static_n,
                    format!("in (0, {aq}] (ISO/TS 15066 Annex A, {})", l.region.name()),
                ));
            }
            if !(l.transient_n >= l.quasi_static_n && l.transient_n <= at) {
                return Err(invalid(
                    &key("transient_n"),
                    l.transient_n,
                    format!(
                        "in [quasi_static_n = {}, {at}] (ISO/TS 15066 Annex A, {})",
                        l.quasi_static_n,
                        l.region.name()
                    ),
                ));
            }
        }
        let (_, transient) = self.effective();
        if transient >= limits.max_wrench_force_n {
            return Err(invalid(
                "limits.max_wrench_force_n",
                limits.max_wrench_force_n,
                format!(
                    "above the transient force limit {transient} N (a force it refuses as implausible is never seen)"
                ),
            ));
        }
        let m = bounds.mass_kg;
        if !(self.compliant_mass_kg >= m[0] && self.compliant_mass_kg <= m[1]) {
            return Err(invalid(
                "force_limits.compliant_mass_kg",
                self.compliant_mass_kg,
                format!("within bounds.mass_kg [{}, {}]", m[0], m[1]),
            ));
        }
        let d = bounds.damping_ns_per_m;
        if !(self.compliant_damping_ns_per_m >= d[0] && self.compliant_damping_ns_per_m <= d[1]) {
            return Err(invalid(
                "force_limits.compliant_damping_ns_per_m",
                self.compliant_damping_ns_per_m,
                format!("within bounds.damping_ns_per_m [{}, {}]", d[0], d[1]),
            ));
        }
        if !(self.release_fraction > 0.0 && self.release_fraction < 1.0) {
            return Err(invalid(
                "force_limits.release_fraction",
                self.release_fraction,
                "in (0, 1)",
            ));
        }
        if !(self.release_s > 0.0 && self.release_s <= 10.0) {
            return Err(invalid("force_limits.release_s", self.release_s, "in (0, 10]"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lowest_region_applies_and_cells_may_only_lower_annex_a() {
        let mut f = ForceLimits::default();
        assert_eq!(f.effective(), (140.0, 280.0));
        f.regions = vec![BodyRegion::LowerArmWrist, BodyRegion::Abdomen];
        assert_eq!(f.effective(), (110.0, 220.0));
        f.regions = vec![BodyRegion::Face];
        assert_eq!(f.effective(), (65.0, 65.0));
        f.regions = vec![BodyRegion::HandFingers];
        f.region_limits = vec![RegionLimit {
            region: BodyRegion::HandFingers,
            quasi_static_n: 100.0,
            transient_n: 200.0,
        }];
        assert_eq!(f.effective(), (100.0, 200.0));
        let (b, l) = (Bounds::default(), Limits::default());
        assert!(f.validate(&b, &l).is_ok());
        f.region_limits[0].quasi_static_n = 150.0;
        let e = f.validate(&b, &l).unwrap_err().to_string();
        assert!(e.contains("force_limits.region_limits[0].quasi_static_n"), "{e}");
        f.region_limits[0].quasi_static_n = 100.0;
        f.region_limits[0].transient_n = 90.0;
        let e = f.validate(&b, &l).unwrap_err().to_string();
        assert!(e.contains("transient_n"), "{e}");
    }
}
