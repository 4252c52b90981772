//! What several of the driver's test files share.

use comanip_protocol::msgs::{ImpedancePlan, ImpedanceStep};
use comanip_protocol::ros::Time;

/// A plan like the stack's: `steps` steps of 12 kg and 800 N s/m (0.5 kg m^2, 20 N m s/rad), zero force
/// reference, 50 ms apart, valid for 40 ms from `stamp_ns`.
pub fn test_plan(id: u64, stamp_ns: u64, steps: usize) -> ImpedancePlan {
    let mut plan = ImpedancePlan {
        plan_id: id,
        step_dt: 0.05,
        valid_for: 0.04,
        steps: vec![
            ImpedanceStep {
                mass: [12.0, 12.0, 12.0, 0.5, 0.5, 0.5],
                damping: [800.0, 800.0, 800.0, 20.0, 20.0, 20.0],
                ..ImpedanceStep::default()
            };
            steps
        ],
        ..ImpedancePlan::default()
    };
    plan.header.stamp = Time::from_nanos(stamp_ns);
    plan
}
