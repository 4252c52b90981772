//! The planner's bounds must lie within the driver's envelope: what the planner may ask for (mass, damping,
//! force reference, validity, steps, how far ahead it stamps) is checked against what the driver accepts when
//! both configurations load, so a plan the driver would refuse or clip is a configuration error, not a run-time
//! fallback. The planner builds a [`PlannerEnvelope`] from its settings (`comanip_planner::Config::envelope`);
//! `comanip run planner driver`, the demo and `comanip check faults` call [`check_envelope`].

use thiserror::Error;

use crate::config::Config;

/// Everything a planner configuration may put into a plan.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerEnvelope {
    /// Translational mass bounds `[min, max]`, kg.
    pub mass_kg: [f64; 2],
    /// Translational damping bounds, N s/m.
    pub damping_ns_per_m: [f64; 2],
    /// Rotational mass of every step, kg m^2.
    pub rotational_mass_kg_m2: [f64; 3],
    /// Rotational damping of every step, N m s/rad.
    pub rotational_damping_nms_per_rad: [f64; 3],
    /// Largest force reference per axis, N.
    pub max_force_reference_n: f64,
    /// The plans' `valid_for`, s.
    pub valid_for_s: f64,
    /// Steps per plan.
    pub steps: usize,
    /// How far ahead of the robot clock plans may be stamped (the lookahead), s.
    pub max_lookahead_s: f64,
}

/// A planner setting outside the driver's envelope.
#[derive(Debug, Clone, PartialEq, Error)]
#[error(
    "planner {planner_key} = {value} lies outside the driver's envelope: driver.{driver_key} = {allowed}"
)]
pub struct EnvelopeError {
    /// The planner's setting.
    pub planner_key: String,
    /// Its value.
    pub value: String,
    /// The driver's setting it violates.
    pub driver_key: String,
    /// The driver's value.
    pub allowed: String,
}

fn outside(planner_key: &str, value: String, driver_key: &str, allowed: String) -> EnvelopeError {
    EnvelopeError {
        planner_key: planner_key.to_owned(),
        value,
        driver_key: driver_key.to_owned(),
        allowed,
    }
}

fn within(x: f64, b: [f64; 2]) -> bool {
    x >= b[0] && x <= b[1]
}

/// Checks that every plan `planner` can make is one `driver` accepts unclipped; the error names both keys.
pub fn check_envelope(driver: &Config, planner: &PlannerEnvelope) -> Result<(), EnvelopeError> {
    let b = &driver.bounds;
    let pair = |b: [f64; 2]| format!("[{}, {}]", b[0], b[1]);
    if !(within(planner.mass_kg[0], b.mass_kg) && within(planner.mass_kg[1], b.mass_kg)) {
        return Err(outside(
            "mpc.bounds.mass_min/mass_max",
            pair(planner.mass_kg),
            "bounds.mass_kg",
            pair(b.mass_kg),
        ));
    }
    if !(within(planner.damping_ns_per_m[0], b.damping_ns_per_m)
        && within(planner.damping_ns_per_m[1], b.damping_ns_per_m))
    {
        return Err(outside(
            "mpc.bounds.damping_min/damping_max",
            pair(planner.damping_ns_per_m),
            "bounds.damping_ns_per_m",
            pair(b.damping_ns_per_m),
        ));
    }
    for (i, &m) in planner.rotational_mass_kg_m2.iter().enumerate() {
        if !within(m, b.inertia_kg_m2) {
            return Err(outside(
                &format!("rotational_mass[{i}]"),
                m.to_string(),
                "bounds.inertia_kg_m2",
                pair(b.inertia_kg_m2),
            ));
        }
    }
    for (i, &d) in planner.rotational_damping_nms_per_rad.iter().enumerate() {
        if !within(d, b.rot_damping_nms_per_rad) {
            return Err(outside(
                &format!("rotational_damping[{i}]"),
                d.to_string(),
                "bounds.rot_damping_nms_per_rad",
                pair(b.rot_damping_nms_per_rad),
            ));
        }
    }
    if planner.max_force_reference_n > driver.limits.max_force_reference_n {
        return Err(outside(
            "mpc.bounds.force_reference",
            planner.max_force_reference_n.to_string(),
            "limits.max_force_reference_n",
            driver.limits.max_force_reference_n.to_string(),
        ));
    }
    if planner.valid_for_s > driver.plan.max_valid_for_s {
        return Err(outside(
            "valid_for",
            planner.valid_for_s.to_string(),
            "plan.max_valid_for_s",
            driver.plan.max_valid_for_s.to_string(),
        ));
    }
    if planner.steps > driver.plan.max_steps {
        return Err(outside(
            "mpc.horizon",
            planner.steps.to_string(),
            "plan.max_steps",
            driver.plan.max_steps.to_string(),
        ));
    }
    if planner.max_lookahead_s > driver.plan.future_tolerance_s {
        return Err(outside(
            "max_lookahead_s",
            planner.max_lookahead_s.to_string(),
            "plan.future_tolerance_s",
            driver.plan.future_tolerance_s.to_string(),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stack_planner() -> PlannerEnvelope {
        PlannerEnvelope {
            mass_kg: [7.0, 20.0],
            damping_ns_per_m: [500.0, 2000.0],
            rotational_mass_kg_m2: [0.5; 3],
            rotational_damping_nms_per_rad: [20.0; 3],
            max_force_reference_n: 20.0,
            valid_for_s: 0.04,
            steps: 5,
            max_lookahead_s: 0.1,
        }
    }

    #[test]
    fn a_planner_inside_passes_and_each_violation_names_its_keys() {
        let driver = Config::default();
        assert_eq!(check_envelope(&driver, &stack_planner()), Ok(()));
        let mut p = stack_planner();
        p.mass_kg = [0.5, 20.0];
        let e = check_envelope(&driver, &p).unwrap_err();
        assert_eq!(e.driver_key, "bounds.mass_kg");
        let mut p = stack_planner();
        p.damping_ns_per_m = [500.0, 6000.0];
        assert_eq!(
            check_envelope(&driver, &p).unwrap_err().driver_key,
            "bounds.damping_ns_per_m"
        );
        let mut p = stack_planner();
        p.valid_for_s = 3.0;
        let e = check_envelope(&driver, &p).unwrap_err();
        assert_eq!(e.driver_key, "plan.max_valid_for_s");
        assert!(e.to_string().contains("planner valid_for = 3"), "{e}");
        let mut p = stack_planner();
        p.max_force_reference_n = 30.0;
        assert_eq!(
            check_envelope(&driver, &p).unwrap_err().driver_key,
            "limits.max_force_reference_n"
        );
        let mut p = stack_planner();
        p.rotational_damping_nms_per_rad[2] = 0.0;
        assert!(check_envelope(&driver, &p).is_err());
        let mut p = stack_planner();
        p.max_lookahead_s = 0.2;
        assert_eq!(
            check_envelope(&driver, &p).unwrap_err().driver_key,
            "plan.future_tolerance_s"
        );
    }
}
