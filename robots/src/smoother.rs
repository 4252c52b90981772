//! The last stage before the arm: the driver's commanded pose, smoothed so the Cartesian velocity, acceleration
//! and jerk the arm is asked for stay within [`Smoothing`]'s limits (each at most Franka's), and a cycle without
//! a command answered by braking along the last motion instead of a step. Pure: no I/O, no clock (one call per
//! 1 ms robot cycle), no allocation.
//!
//! The limiter is libfranka's `limitRate` for Cartesian poses (franka-rs's port, [`franka::limit_rate_cartesian_pose`]):
//! from the last commanded pose, twist and acceleration it bounds the jerk, then the acceleration, then the
//! twist the new pose implies. The driver's own limiter already bounds the commanded speed and acceleration
//! (`limits.max_velocity_m_s`, `max_acceleration_m_s2`); what it does not bound is jerk (its acceleration may
//! step within one tick), and a cell PC missing a command must not make the pose stop dead. Both are this stage's.

use nalgebra::{Matrix3, Rotation3, Vector3};

use crate::config::Smoothing;

/// The robot cycle, s (the FCI's 1 kHz).
pub const CYCLE_S: f64 = 1e-3;

/// What [`Smoother::step`] did this cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// The pose to command, column-major `O_T_EE`.
    pub pose: [f64; 16],
    /// The limiter changed the requested pose (by more than 1 um or 1 urad).
    pub limited: bool,
    /// No command was given: the pose brakes along the last twist.
    pub extrapolated: bool,
}

/// Bandwidth of the correction back onto the driver's trajectory, rad/s: the error between the last command and
/// the driver's pose decays critically damped at this rate (time constant 25 ms). The driver's own motion passes
/// through unchanged (feed-forward); only an error (a limited cycle, a restart, a gap) is corrected this way.
pub const TRACKING_BANDWIDTH_RAD_S: f64 = 40.0;

/// Share of the joint acceleration and jerk budget given to the translational part of the command; the
/// rotational part has the rest (see [`Smoother::set_joint_gains`]).
pub const TRANSLATIONAL_SHARE: f64 = 0.75;

/// The Cartesian limits in force: the configured ones, lowered where the arm's configuration maps them to joint
/// accelerations or jerks beyond the joint limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Effective {
    /// Translational acceleration, m/s^2.
    pub acceleration: f64,
    /// Translational jerk, m/s^3.
    pub jerk: f64,
    /// Rotational acceleration, rad/s^2.
    pub angular_acceleration: f64,
    /// Rotational jerk, rad/s^3.
    pub angular_jerk: f64,
}

/// The smoother's state: the last commanded pose and its twist, acceleration and jerk (finite differences over
/// one cycle, as the FCI judges them).
#[derive(Debug, Clone)]
pub struct Smoother {
    limits: Smoothing,
    effective: Effective,
    pose: [f64; 16],
    twist: [f64; 6],
    accel: [f64; 6],
    jerk: [f64; 6],
    /// The driver's feed-forward twist of the previous cycle (none after a reset or a cycle without a command).
    feed_forward: Option<[f64; 6]>,
    max_jerk: f64,
    max_accel: f64,
    max_speed: f64,
}

fn rotation(m: &[f64; 16]) -> Matrix3<f64> {
    Matrix3::new(m[0], m[4], m[8], m[1], m[5], m[9], m[2], m[6], m[10])
}

fn translation(m: &[f64; 16]) -> Vector3<f64> {
    Vector3::new(m[12], m[13], m[14])
}

/// The rotation vector (axis times angle) of a rotation matrix `m`, robust to the rounding that makes a product
/// of two nearly equal rotations slightly non-orthonormal: the angle is `atan2(|vee(m - m^T)| / 2, (tr m - 1) /
/// 2)`, finite where `acos((tr m - 1) / 2)` (nalgebra's `scaled_axis`) turns NaN once the trace passes 3. Exact
/// away from 180 degrees, which one cycle's rotation and a tracking gap never reach.
fn rotation_vector(m: &Matrix3<f64>) -> Vector3<f64> {
    let v = 0.5
        * Vector3::new(
            m[(2, 1)] - m[(1, 2)],
            m[(0, 2)] - m[(2, 0)],
            m[(1, 0)] - m[(0, 1)],
        );
    let sin = v.norm();
    let cos = 0.5 * (m.trace() - 1.0);
    if sin < 1e-12 {
        // At (or numerically at) zero rotation the vector is the skew part itself.
        return if cos > 0.0 { v } else { Vector3::zeros() };
    }
    v * (sin.atan2(cos) / sin)
}

/// Whether `m`'s rotation block is a rotation (orthonormal within 1e-6, right-handed): the tracking law builds the
/// command from the last one and only reads the target's rotation through a difference, so a skewed target
/// would otherwise pass unnoticed.
fn rigid(m: &[f64; 16]) -> bool {
    let r = rotation(m);
    (r.transpose() * r - Matrix3::identity()).abs().max() < 1e-6 && r.determinant() > 0.0
}

fn norm3(v: &[f64]) -> f64 {
    v.iter().take(3).map(|x| x * x).sum::<f64>().sqrt()
}

fn compose(r: &Matrix3<f64>, p: &Vector3<f64>) -> [f64; 16] {
    let mut m = [0.0; 16];
    for col in 0..3 {
        for row in 0..3 {
            m[col * 4 + row] = r[(row, col)];
        }
    }
    m[12] = p[0];
    m[13] = p[1];
    m[14] = p[2];
    m[15] = 1.0;
    m
}

/// `v` shortened by `step` (never reversed).
fn brake(v: Vector3<f64>, step: f64) -> Vector3<f64> {
    let n = v.norm();
    if n <= step || n == 0.0 {
        Vector3::zeros()
    } else {
        v * ((n - step) / n)
    }
}

impl Smoother {
    /// A smoother with `limits`, at rest at the identity pose until [`Smoother::reset`].
    pub fn new(limits: &Smoothing) -> Self {
        let mut pose = [0.0; 16];
        for i in 0..4 {
            pose[i * 5] = 1.0;
        }
        Self {
            limits: limits.clone(),
            effective: Self::configured(limits),
            pose,
            twist: [0.0; 6],
            accel: [0.0; 6],
            jerk: [0.0; 6],
            feed_forward: None,
            max_jerk: 0.0,
            max_accel: 0.0,
            max_speed: 0.0,
        }
    }

    fn configured(l: &Smoothing) -> Effective {
        Effective {
            acceleration: l.max_acceleration_m_s2,
            jerk: l.max_jerk_m_s3,
            angular_acceleration: l.max_angular_acceleration_rad_s2,
            angular_jerk: l.max_angular_jerk_rad_s3,
        }
    }

    /// Starts from `pose` at rest (the start of a motion: the robot's own reference).
    pub fn reset(&mut self, pose: &[f64; 16]) {
        self.pose = *pose;
        self.twist = [0.0; 6];
        self.accel = [0.0; 6];
        self.jerk = [0.0; 6];
        self.feed_forward = None;
    }

    /// Lowers the Cartesian acceleration and jerk limits for this cycle so the joint accelerations and jerks they
    /// imply stay within `max_joint_acceleration_rad_s2` and `max_joint_jerk_rad_s3`.
    ///
    /// `linear` and `angular` are the largest row norms, over the seven joints, of the translational and
    /// rotational columns of the Jacobian's pseudo-inverse `J^+` at the arm's configuration (rad/m, rad/rad):
    /// the joint acceleration is `J^+ (a - dJ dq)`, so with `|a| <= s A / linear` and `|alpha| <= (1 - s) A /
    /// angular` (`s` = [`TRANSLATIONAL_SHARE`]) no joint exceeds `A` (the `dJ dq` term, a few percent at the
    /// driver's speeds, is left to the margin between `A` and the robot's limit). Non-finite or non-positive
    /// gains leave the configured limits. The gains change with the configuration, slowly at the driver's speeds,
    /// so the limits do not step.
    pub fn set_joint_gains(&mut self, linear: f64, angular: f64) {
        let l = &self.limits;
        let mut e = Self::configured(l);
        let cap = |limit: &mut f64, budget: f64, gain: f64| {
            if gain.is_finite() && gain > 0.0 {
                *limit = limit.min(budget / gain);
            }
        };
        let s = TRANSLATIONAL_SHARE;
        cap(&mut e.acceleration, s * l.max_joint_acceleration_rad_s2, linear);
        cap(&mut e.jerk, s * l.max_joint_jerk_rad_s3, linear);
        cap(
            &mut e.angular_acceleration,
            (1.0 - s) * l.max_joint_acceleration_rad_s2,
            angular,
        );
        cap(&mut e.angular_jerk, (1.0 - s) * l.max_joint_jerk_rad_s3, angular);
        self.effective = e;
    }

    /// The limits in force (after [`Smoother::set_joint_gains`]).
    pub fn effective(&self) -> Effective {
        self.effective
    }

    /// The last commanded acceleration (linear then angular, base frame), per s^2.
    pub fn acceleration(&self) -> [f64; 6] {
        self.accel
    }

    /// The last commanded jerk (linear then angular, base frame), per s^3.
    pub fn jerk(&self) -> [f64; 6] {
        self.jerk
    }

    /// The last commanded pose.
    pub fn pose(&self) -> &[f64; 16] {
        &self.pose
    }

    /// The last commanded twist (linear then angular, base frame).
    pub fn twist(&self) -> [f64; 6] {
        self.twist
    }

    /// Whether the last command is at rest: speed below 0.1 mm/s and 1 mrad/s, acceleration below 1 mm/s^2.
    pub fn at_rest(&self) -> bool {
        norm3(&self.twist[..3]) < 1e-4 && norm3(&self.twist[3..]) < 1e-3 && norm3(&self.accel[..3]) < 1e-3
    }

    /// Largest translational speed (m/s), acceleration (m/s^2) and jerk (m/s^3) commanded since construction.
    pub fn peaks(&self) -> [f64; 3] {
        [self.max_speed, self.max_accel, self.max_jerk]
    }

    /// The pose one cycle on along the last twist, braked at the acceleration limit.
    fn braking_target(&self) -> [f64; 16] {
        let e = &self.effective;
        let v = brake(
            Vector3::new(self.twist[0], self.twist[1], self.twist[2]),
            e.acceleration * CYCLE_S,
        );
        let w = brake(
            Vector3::new(self.twist[3], self.twist[4], self.twist[5]),
            e.angular_acceleration * CYCLE_S,
        );
        let r = Rotation3::new(w * CYCLE_S).into_inner() * rotation(&self.pose);
        compose(&r, &(translation(&self.pose) + v * CYCLE_S))
    }

    /// The pose to ask the limiter for, given the driver's pose `target` and twist `feed_forward`.
    ///
    /// While the last command is on the driver's trajectory (the normal case: the driver integrates its own
    /// velocity) this is the driver's pose itself: the acceleration asked for is the feed-forward's change over
    /// the cycle. Off it (a cycle the limiter changed, a restart from the measured pose, commands missing for a
    /// while) a critically damped correction is added, `-w^2 e - 2 w de` on the position error `e` against the
    /// driver's pose carried back one cycle along its twist and the velocity error `de` against the previous
    /// feed-forward (`w` = [`TRACKING_BANDWIDTH_RAD_S`]), its speed capped at `sqrt(a |e|)` (half the
    /// acceleration limit's braking curve, but not below `a / 4w`) so a large gap closes without overshoot. Linear near the trajectory,
    /// it asks for accelerations a few percent of the error's: the bang-bang limit cycle of closing every
    /// micrometre in one cycle (the limiter then alternating at its jerk limit, +-0.6 m/s^2 every 10 ms while the
    /// driver moved at a steady 17 mm/s) cannot start.
    fn tracking_target(&self, target: &[f64; 16], feed_forward: &[f64; 6]) -> [f64; 16] {
        let e = &self.effective;
        let w = TRACKING_BANDWIDTH_RAD_S;
        let v_last = Vector3::new(self.twist[0], self.twist[1], self.twist[2]);
        let w_last = Vector3::new(self.twist[3], self.twist[4], self.twist[5]);
        let v_ff = Vector3::new(feed_forward[0], feed_forward[1], feed_forward[2]);
        let w_ff = Vector3::new(feed_forward[3], feed_forward[4], feed_forward[5]);
        // The previous feed-forward, or (none: after a reset or a braked cycle) the last command's own twist.
        let (v_ff0, w_ff0) = match &self.feed_forward {
            Some(f) => (Vector3::new(f[0], f[1], f[2]), Vector3::new(f[3], f[4], f[5])),
            None => (v_last, w_last),
        };
        let p_last = translation(&self.pose);
        let r_last = rotation(&self.pose);
        // The errors of the last command against the driver's trajectory one cycle back.
        let e_pos = p_last - (translation(target) - v_ff * CYCLE_S);
        let r_ref = Rotation3::new(-w_ff * CYCLE_S).into_inner() * rotation(target);
        let e_rot = rotation_vector(&(r_last * r_ref.transpose()));
        // The next twist: feed-forward acceleration plus the correction, the correction's speed capped.
        let next =
            |last: Vector3<f64>, ff0: Vector3<f64>, ff: Vector3<f64>, err: Vector3<f64>, a_max: f64| {
                let de = last - ff0;
                let v = last + (ff - ff0) + (-w * w * err - 2.0 * w * de) * CYCLE_S;
                let correction = v - ff;
                // The braking curve, and never below the speed at which the correction's own deceleration (2 w u)
                // is half the limit: near the trajectory it is linear and the cap never binds.
                let cap = (a_max * err.norm()).sqrt().max(a_max / (4.0 * w));
                let n = correction.norm();
                if n > cap && n > 0.0 {
                    ff + correction * (cap / n)
                } else {
                    v
                }
            };
        let v = next(v_last, v_ff0, v_ff, e_pos, e.acceleration);
        let wv = next(w_last, w_ff0, w_ff, e_rot, e.angular_acceleration);
        let r = Rotation3::new(wv * CYCLE_S).into_inner() * r_last;
        compose(&r, &(p_last + v * CYCLE_S))
    }

    /// One robot cycle this client never answered (a state it did not see): the robot extrapolated its reference
    /// at constant acceleration ("keep acceleration constant and integrate", libfranka's packet-loss rule:
    /// `v += a dt`, then `p += v dt`, the rotation by the advanced angular velocity), so the smoother does the
    /// same, and its next command continues the robot's own reference instead of the smoother's plan for cycles
    /// that never went out.
    pub fn coast(&mut self) {
        let twist: [f64; 6] = std::array::from_fn(|i| self.twist[i] + self.accel[i] * CYCLE_S);
        let v = Vector3::new(twist[0], twist[1], twist[2]);
        let w = Vector3::new(twist[3], twist[4], twist[5]);
        let r = Rotation3::new(w * CYCLE_S).into_inner() * rotation(&self.pose);
        self.pose = compose(&r, &(translation(&self.pose) + v * CYCLE_S));
        self.twist = twist;
        self.jerk = [0.0; 6];
        self.max_speed = self.max_speed.max(norm3(&twist));
        // The driver's trajectory is taken to go on the same way: its twist advances by the same acceleration.
        if let Some(f) = self.feed_forward.as_mut() {
            for (f, a) in f.iter_mut().zip(&self.accel) {
                *f += a * CYCLE_S;
            }
        }
    }

    /// One cycle: `target` is the driver's pose for it (column-major `O_T_EE`) and its feed-forward twist (linear
    /// then angular, base frame), `None` when its command did not come in time (then the last motion brakes). A
    /// non-finite or non-rigid target is treated as none.
    pub fn step(&mut self, target: Option<(&[f64; 16], &[f64; 6])>) -> Step {
        let l = &self.limits;
        let e = self.effective;
        let valid = target.filter(|(t, v)| t.iter().chain(v.iter()).all(|x| x.is_finite()) && rigid(t));
        let extrapolated = valid.is_none();
        let requested = match valid {
            Some((t, v)) => self.tracking_target(t, v),
            None => self.braking_target(),
        };
        // A braked cycle keeps the last feed-forward: the velocity error the braking made is corrected from it.
        if let Some((_, v)) = valid {
            self.feed_forward = Some(*v);
        }
        let limited_pose = franka::limit_rate_cartesian_pose(
            l.max_velocity_m_s,
            e.acceleration,
            e.jerk,
            l.max_angular_velocity_rad_s,
            e.angular_acceleration,
            e.angular_jerk,
            &requested,
            &self.pose,
            &self.twist,
            &self.accel,
        );
        let (pose, extrapolated) = match limited_pose {
            Ok(p) => (p, extrapolated),
            // Not a rigid transform: brake instead (that target is always rigid).
            Err(_) => {
                let braking = self.braking_target();
                let p = franka::limit_rate_cartesian_pose(
                    l.max_velocity_m_s,
                    e.acceleration,
                    e.jerk,
                    l.max_angular_velocity_rad_s,
                    e.angular_acceleration,
                    e.angular_jerk,
                    &braking,
                    &self.pose,
                    &self.twist,
                    &self.accel,
                )
                .unwrap_or(self.pose);
                (p, true)
            }
        };
        // Compared with what the driver asked for, not with the tracking target.
        let asked = valid.map_or(requested, |(t, _)| *t);
        let limited = !extrapolated && {
            let dp = (translation(&pose) - translation(&asked)).norm();
            let dr = rotation_vector(&(rotation(&pose) * rotation(&asked).transpose())).norm();
            dp > 1e-6 || dr > 1e-6
        };
        let v = (translation(&pose) - translation(&self.pose)) / CYCLE_S;
        let w = rotation_vector(&(rotation(&pose) * rotation(&self.pose).transpose())) / CYCLE_S;
        let twist = [v[0], v[1], v[2], w[0], w[1], w[2]];
        let accel: [f64; 6] = std::array::from_fn(|i| (twist[i] - self.twist[i]) / CYCLE_S);
        let jerk: [f64; 6] = std::array::from_fn(|i| (accel[i] - self.accel[i]) / CYCLE_S);
        self.max_speed = self.max_speed.max(norm3(&twist));
        self.max_accel = self.max_accel.max(norm3(&accel));
        self.max_jerk = self.max_jerk.max(norm3(&jerk));
        self.pose = pose;
        self.twist = twist;
        self.accel = accel;
        self.jerk = jerk;
        Step {
            pose,
            limited,
            extrapolated,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::convert::matrix_from_pose;

    fn down(x: f64) -> [f64; 16] {
        matrix_from_pose([x, 0.0, 0.5], [1.0, 0.0, 0.0, 0.0])
    }

    #[test]
    fn a_smooth_command_passes_unchanged() {
        let mut s = Smoother::new(&Smoothing::default());
        s.reset(&down(0.3));
        // 5 mm/s^2 ramp, far inside every limit, integrated as the driver integrates its command (its velocity,
        // then the position by the new velocity).
        let mut limited = 0;
        let (mut x, mut v) = (0.3, 0.0);
        for k in 1..=1000 {
            v += 0.005 * CYCLE_S;
            x += v * CYCLE_S;
            let step = s.step(Some((&down(x), &[v, 0.0, 0.0, 0.0, 0.0, 0.0])));
            limited += usize::from(step.limited);
            let err = (step.pose[12] - x).abs();
            assert!(err < 1e-9, "cycle {k}: {err}");
        }
        assert_eq!(limited, 0);
    }

    /// The driver's pose under a steady 10 N push on its safe admittance (10 kg, 600 N s/m: 16.7 mm/s, reached
    /// with a 17 ms time constant), at `k` cycles, and its velocity.
    fn pushed(k: usize) -> (f64, f64) {
        let (mut x, mut v) = (0.3, 0.0);
        for _ in 0..k {
            v += (10.0 - 600.0 * v) / 10.0 * CYCLE_S;
            x += v * CYCLE_S;
        }
        (x, v)
    }

    #[test]
    fn a_steady_push_is_followed_without_ringing() {
        // The limits at the ready pose with the joint-aware lowering (0.615 m/s^2, 307 m/s^3): the push's first
        // 1 m/s^2 is limited, and the smoother must then settle onto the driver's trajectory. It used to close
        // every micrometre of the lag in one cycle and rang for as long as the push lasted: +-0.6 m/s^2 every 10
        // ms at the jerk limit, the flange's joints at 3 rad/s^2.
        let limits = Smoothing {
            max_acceleration_m_s2: 0.615,
            max_jerk_m_s3: 307.0,
            ..Smoothing::default()
        };
        let mut s = Smoother::new(&limits);
        s.reset(&down(0.3));
        let mut limited = 0;
        let (mut worst_jerk, mut worst_acceleration, mut worst_error) = (0.0f64, 0.0f64, 0.0f64);
        for k in 1..=2000 {
            let (x, v) = pushed(k);
            let step = s.step(Some((&down(x), &[v, 0.0, 0.0, 0.0, 0.0, 0.0])));
            limited += usize::from(step.limited);
            if k > 300 {
                worst_jerk = worst_jerk.max(s.jerk()[0].abs());
                worst_acceleration = worst_acceleration.max(s.acceleration()[0].abs());
                worst_error = worst_error.max((step.pose[12] - x).abs());
            }
        }
        assert!(limited > 0, "the push's start was limited");
        assert!(
            worst_jerk < 1.0 && worst_acceleration < 0.01 && worst_error < 1e-7,
            "after 0.3 s: jerk {worst_jerk} m/s^3, acceleration {worst_acceleration} m/s^2, error {worst_error} m"
        );
        let [_, a, j] = s.peaks();
        assert!(a <= 0.615 * 1.001 && j <= 307.0 * 1.001, "{a} {j}");
    }

    #[test]
    fn a_cycle_never_answered_is_coasted_as_the_robot_extrapolates_it() {
        let mut s = Smoother::new(&Smoothing::default());
        s.reset(&down(0.3));
        // 0.5 m/s^2 along x, reached within the limits.
        let (mut x, mut v) = (0.3, 0.0);
        for k in 0..200 {
            let a = 0.5 * (k as f64 / 50.0).min(1.0);
            v += a * CYCLE_S;
            x += v * CYCLE_S;
            s.step(Some((&down(x), &[v, 0.0, 0.0, 0.0, 0.0, 0.0])));
        }
        let (p0, v0, a0) = (s.pose()[12], s.twist()[0], s.acceleration()[0]);
        assert!(
            (p0 - x).abs() < 1e-8 && (v0 - v).abs() < 1e-6,
            "on the driver's trajectory: {p0} {x} {v0} {v}"
        );
        assert!((a0 - 0.5).abs() < 1e-6, "accelerating: {a0}");
        // Five cycles the robot extrapolated: v += a dt, then p += v dt, the acceleration frozen.
        let (mut p, mut u) = (p0, v0);
        for _ in 0..5 {
            s.coast();
            u += a0 * CYCLE_S;
            p += u * CYCLE_S;
        }
        assert!((s.pose()[12] - p).abs() < 1e-12 && (s.twist()[0] - u).abs() < 1e-9);
        assert_eq!(s.acceleration()[0], a0);
        // The driver's pose for the next cycle is on the same trajectory: it passes without a kink.
        for _ in 0..5 {
            v += 0.5 * CYCLE_S;
            x += v * CYCLE_S;
        }
        v += 0.5 * CYCLE_S;
        x += v * CYCLE_S;
        let step = s.step(Some((&down(x), &[v, 0.0, 0.0, 0.0, 0.0, 0.0])));
        assert!((step.pose[12] - x).abs() < 1e-9, "{} vs {x}", step.pose[12]);
        assert!(s.jerk()[0].abs() < 1.0, "jerk {}", s.jerk()[0]);
    }

    #[test]
    fn a_jump_is_spread_within_the_limits() {
        let limits = Smoothing::default();
        let mut s = Smoother::new(&limits);
        s.reset(&down(0.3));
        // The driver restarts 5 mm away: a step the arm must never see.
        let mut limited = 0;
        for _ in 0..2000 {
            limited += usize::from(s.step(Some((&down(0.305), &[0.0; 6]))).limited);
        }
        let [v, a, j] = s.peaks();
        assert!(
            limited > 10,
            "the step was limited over several cycles: {limited}"
        );
        assert!(v <= limits.max_velocity_m_s * 1.001, "speed {v}");
        assert!(a <= limits.max_acceleration_m_s2 * 1.001, "acceleration {a}");
        assert!(j <= limits.max_jerk_m_s3 * 1.001, "jerk {j}");
        assert!(
            (s.pose()[12] - 0.305).abs() < 1e-4,
            "and it arrives: {}",
            s.pose()[12]
        );
    }

    #[test]
    fn without_commands_the_motion_brakes_to_rest_within_the_limits() {
        let limits = Smoothing::default();
        let mut s = Smoother::new(&limits);
        s.reset(&down(0.3));
        // 0.2 m/s along x, reached smoothly.
        let mut x = 0.3;
        let mut v = 0.0;
        for _ in 0..500 {
            v = f64::min(v + 1.0 * CYCLE_S, 0.2);
            x += v * CYCLE_S;
            s.step(Some((&down(x), &[v, 0.0, 0.0, 0.0, 0.0, 0.0])));
        }
        let before = s.pose()[12];
        let mut steps = 0;
        while !s.at_rest() && steps < 5000 {
            assert!(s.step(None).extrapolated);
            steps += 1;
        }
        assert!(s.at_rest(), "at rest after {steps} cycles");
        // v^2 / 2a = 0.04 / 4 = 10 mm at 2 m/s^2, a little more with the jerk ramp.
        let travel = s.pose()[12] - before;
        assert!(travel > 0.009 && travel < 0.013, "braking distance {travel}");
        let [_, a, j] = s.peaks();
        assert!(
            a <= limits.max_acceleration_m_s2 * 1.001 && j <= limits.max_jerk_m_s3 * 1.001,
            "{a} {j}"
        );
    }

    #[test]
    fn a_non_finite_target_is_never_commanded() {
        let mut s = Smoother::new(&Smoothing::default());
        s.reset(&down(0.3));
        let mut bad = down(0.3);
        bad[12] = f64::NAN;
        let step = s.step(Some((&bad, &[0.0; 6])));
        assert!(step.extrapolated && step.pose.iter().all(|v| v.is_finite()));
        let mut skewed = down(0.3);
        skewed[0] = 3.0; // not a rotation
        let step = s.step(Some((&skewed, &[0.0; 6])));
        assert!(step.extrapolated && (step.pose[0] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_joint_gains_lower_the_limits_so_no_joint_passes_its_own() {
        let limits = Smoothing::default();
        let mut s = Smoother::new(&limits);
        // 3 rad/m (about joint 2 or 4 at the ready pose): 0.75 * 5 / 3 = 1.25 m/s^2, 0.75 * 2500 / 3 = 625 m/s^3.
        s.set_joint_gains(3.0, 2.0);
        let e = s.effective();
        assert!(
            (e.acceleration - 1.25).abs() < 1e-12 && (e.jerk - 625.0).abs() < 1e-9,
            "{e:?}"
        );
        assert!((e.angular_acceleration - 0.625).abs() < 1e-12 && (e.angular_jerk - 312.5).abs() < 1e-9);
        // A small gain leaves the configured limits; a non-finite one too.
        s.set_joint_gains(0.1, 0.1);
        assert_eq!(s.effective().acceleration, limits.max_acceleration_m_s2);
        s.set_joint_gains(f64::NAN, f64::INFINITY);
        assert_eq!(s.effective().jerk, limits.max_jerk_m_s3);

        // A 5 mm jump at 3 rad/m: every cycle within the lowered limits.
        s.set_joint_gains(3.0, 2.0);
        s.reset(&down(0.3));
        for _ in 0..3000 {
            s.step(Some((&down(0.305), &[0.0; 6])));
        }
        let [_, a, j] = s.peaks();
        assert!(
            a <= 1.25 * 1.001 && j <= 625.0 * 1.001,
            "acceleration {a}, jerk {j}"
        );
        assert!(
            (s.pose()[12] - 0.305).abs() < 1e-4,
            "and it arrives: {}",
            s.pose()[12]
        );
    }

    #[test]
    fn a_nearly_orthonormal_rotation_never_makes_the_twist_nan() {
        // The pose franka-sim reports, rounded: its rotation a few 1e-9 off orthonormal. Differencing it with
        // itself gave a trace just above 3, acos(> 1) = NaN, a NaN twist, and the smoother froze on its last pose
        // until a late catch-up at the acceleration limit (the reflex seen against franka-sim).
        let mut pose = down(0.3);
        for v in pose.iter_mut().take(11) {
            *v *= 1.0 + 3e-9;
        }
        let m = rotation(&pose) * rotation(&pose).transpose();
        assert!(m.trace() > 3.0, "the case: trace {}", m.trace());
        assert!(
            rotation_vector(&m)
                .iter()
                .all(|v| v.is_finite() && v.abs() < 1e-8)
        );
        let mut s = Smoother::new(&Smoothing::default());
        s.reset(&pose);
        let mut x = 0.3;
        let mut v = 0.0;
        for _ in 0..200 {
            v = f64::min(v + 1.0 * CYCLE_S, 0.05);
            x += v * CYCLE_S;
            let mut target = pose;
            target[12] = x;
            let step = s.step(Some((&target, &[v, 0.0, 0.0, 0.0, 0.0, 0.0])));
            assert!(!step.extrapolated);
            assert!(
                s.twist().iter().chain(&s.acceleration()).all(|v| v.is_finite()),
                "{:?}",
                s.twist()
            );
        }
        assert!(
            (s.pose()[12] - x).abs() < 1e-6,
            "it follows: {} vs {x}",
            s.pose()[12]
        );
        // And a real rotation still comes out right: 0.01 rad about z.
        let r = Rotation3::new(Vector3::new(0.0, 0.0, 0.01)).into_inner();
        assert!((rotation_vector(&r) - Vector3::new(0.0, 0.0, 0.01)).norm() < 1e-12);
    }
}
