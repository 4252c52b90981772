//! The position-controlled robot: commands pass a transport delay and a rate-limited
//! second-order reference model (the robot's bandwidth), and a stiff PD servo with feedforward
//! drives the Bullet body along that reference, so an external force displaces the robot by
//! `force / servo_stiffness` as on a real position-controlled arm.

use crate::math::{
    IDENTITY, Quat, V3, add, clamp_norm, q_conj, q_exp, q_log, q_mul, q_normalize, rotate, rotate_inv, scale,
    sub,
};
use crate::scenario::{DT, RobotConfig};

/// A streamed pose command (world frame): position, orientation `[x, y, z, w]` and the
/// velocities the robot should have there (feedforward; zero if unknown).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RobotCommand {
    /// Flange position, m.
    pub position: [f64; 3],
    /// Flange orientation, unit quaternion `[x, y, z, w]`.
    pub orientation: [f64; 4],
    /// Linear velocity, m/s.
    pub linear_velocity: [f64; 3],
    /// Angular velocity, rad/s (world frame).
    pub angular_velocity: [f64; 3],
}

impl RobotCommand {
    /// Whether every value is finite and the quaternion is (roughly) of unit norm; the sim
    /// replaces an invalid command by the last valid one.
    pub fn is_valid(&self) -> bool {
        let finite = self
            .position
            .iter()
            .chain(&self.orientation)
            .chain(&self.linear_velocity)
            .chain(&self.angular_velocity)
            .all(|v| v.is_finite());
        let n2: f64 = self.orientation.iter().map(|v| v * v).sum();
        finite && (0.81..=1.21).contains(&n2)
    }

    /// Hold a pose at rest.
    pub fn hold(position: [f64; 3], orientation: [f64; 4]) -> Self {
        Self {
            position,
            orientation,
            linear_velocity: [0.0; 3],
            angular_velocity: [0.0; 3],
        }
    }
}

/// Measured robot state (flange = F/T sensor origin), world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct RobotState {
    /// Flange position, m.
    pub position: [f64; 3],
    /// Flange orientation, unit quaternion `[x, y, z, w]`.
    pub orientation: [f64; 4],
    /// Linear velocity, m/s.
    pub linear_velocity: [f64; 3],
    /// Angular velocity, rad/s (world frame).
    pub angular_velocity: [f64; 3],
}

/// Fixed-capacity ring buffer delaying commands by whole steps; allocates only in `new`.
#[derive(Debug, Clone)]
pub(crate) struct DelayLine {
    buffer: Vec<RobotCommand>,
    head: usize,
}

impl DelayLine {
    pub(crate) fn new(delay_steps: usize, initial: RobotCommand) -> Self {
        Self {
            buffer: vec![initial; delay_steps + 1],
            head: 0,
        }
    }

    /// Stores `command` and returns the one pushed `delay_steps` calls ago.
    pub(crate) fn push(&mut self, command: RobotCommand) -> RobotCommand {
        self.buffer[self.head] = command;
        self.head = (self.head + 1) % self.buffer.len();
        self.buffer[self.head]
    }
}

/// The servo: delay, reference model and PD gains.
#[derive(Debug, Clone)]
pub(crate) struct Servo {
    delay: DelayLine,
    omega: f64,
    zeta: f64,
    max_vel: f64,
    max_acc: f64,
    max_ang_vel: f64,
    max_ang_acc: f64,
    mass: f64,
    inertia: V3,
    kp: f64,
    kd: f64,
    kp_rot: f64,
    kd_rot: f64,
    ref_pos: V3,
    ref_vel: V3,
    ref_acc: V3,
    ref_q: Quat,
    ref_w: V3,
    ref_alpha: V3,
    /// The reference one step earlier: the body state is compared with the reference at the
    /// same instant, and the feedforward acceleration carries both to the next one.
    prev: RobotState,
}

impl Servo {
    pub(crate) fn new(cfg: &RobotConfig, position: V3, orientation: Quat) -> Self {
        let kp = cfg.servo_stiffness_n_per_mm * 1000.0;
        // Critically damped position loop; the rotational loop gets the same natural frequency.
        let omega_servo = (kp / cfg.moving_mass_kg).sqrt();
        let i_max = cfg.inertia_kg_m2.iter().copied().fold(0.0, f64::max);
        Self {
            delay: DelayLine::new(cfg.delay_ms as usize, RobotCommand::hold(position, orientation)),
            omega: 2.0 * std::f64::consts::PI * cfg.bandwidth_hz,
            zeta: cfg.damping_ratio,
            max_vel: cfg.max_velocity_m_s,
            max_acc: cfg.max_acceleration_m_s2,
            max_ang_vel: cfg.max_angular_velocity_rad_s,
            max_ang_acc: cfg.max_angular_acceleration_rad_s2,
            mass: cfg.moving_mass_kg,
            inertia: cfg.inertia_kg_m2,
            kp,
            kd: 2.0 * cfg.moving_mass_kg * omega_servo,
            kp_rot: i_max * omega_servo * omega_servo,
            kd_rot: 2.0 * i_max * omega_servo,
            ref_pos: position,
            ref_vel: [0.0; 3],
            ref_acc: [0.0; 3],
            ref_q: q_normalize(orientation),
            ref_w: [0.0; 3],
            ref_alpha: [0.0; 3],
            prev: RobotState {
                position,
                orientation: q_normalize(orientation),
                linear_velocity: [0.0; 3],
                angular_velocity: [0.0; 3],
            },
        }
    }

    /// Takes this step's command and advances the reference model by one step.
    pub(crate) fn update(&mut self, command: &RobotCommand) {
        let c = self.delay.push(*command);
        self.prev = self.reference();
        let w2 = self.omega * self.omega;
        let two_zw = 2.0 * self.zeta * self.omega;

        // Second-order reference model with acceleration and velocity limits (semi-implicit Euler).
        let acc = add(
            scale(sub(c.position, self.ref_pos), w2),
            scale(sub(c.linear_velocity, self.ref_vel), two_zw),
        );
        let acc = clamp_norm(acc, self.max_acc);
        let vel = clamp_norm(add(self.ref_vel, scale(acc, DT)), self.max_vel);
        self.ref_acc = scale(sub(vel, self.ref_vel), 1.0 / DT);
        self.ref_vel = vel;
        self.ref_pos = add(self.ref_pos, scale(vel, DT));

        let cq = q_normalize(c.orientation);
        let err = q_log(q_mul(cq, q_conj(self.ref_q)));
        let alpha = add(scale(err, w2), scale(sub(c.angular_velocity, self.ref_w), two_zw));
        let alpha = clamp_norm(alpha, self.max_ang_acc);
        let w = clamp_norm(add(self.ref_w, scale(alpha, DT)), self.max_ang_vel);
        self.ref_alpha = scale(sub(w, self.ref_w), 1.0 / DT);
        self.ref_w = w;
        self.ref_q = q_normalize(q_mul(q_exp(scale(w, DT)), self.ref_q));
    }

    /// Servo force and torque on the body (world frame), including gravity compensation.
    pub(crate) fn wrench(&self, state: &RobotState, gravity: V3) -> (V3, V3) {
        let force = add(
            add(
                scale(self.ref_acc, self.mass),
                scale(sub(self.prev.position, state.position), self.kp),
            ),
            add(
                scale(sub(self.prev.linear_velocity, state.linear_velocity), self.kd),
                scale(gravity, -self.mass),
            ),
        );
        let q = state.orientation;
        let alpha_body = rotate_inv(q, self.ref_alpha);
        let feedforward = rotate(
            q,
            [
                self.inertia[0] * alpha_body[0],
                self.inertia[1] * alpha_body[1],
                self.inertia[2] * alpha_body[2],
            ],
        );
        let err = q_log(q_mul(self.prev.orientation, q_conj(q)));
        let torque = add(
            feedforward,
            add(
                scale(err, self.kp_rot),
                scale(
                    sub(self.prev.angular_velocity, state.angular_velocity),
                    self.kd_rot,
                ),
            ),
        );
        (force, torque)
    }

    /// The reference pose the servo tracks now (after delay and bandwidth).
    pub(crate) fn reference(&self) -> RobotState {
        RobotState {
            position: self.ref_pos,
            orientation: self.ref_q,
            linear_velocity: self.ref_vel,
            angular_velocity: self.ref_w,
        }
    }
}

impl Default for RobotCommand {
    fn default() -> Self {
        Self::hold([0.0; 3], IDENTITY)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delay_line_delays_by_whole_steps() {
        let mut d = DelayLine::new(3, RobotCommand::default());
        let mut out = Vec::new();
        for i in 0..6 {
            let c = RobotCommand::hold([f64::from(i), 0.0, 0.0], IDENTITY);
            out.push(d.push(c).position[0]);
        }
        assert_eq!(out, vec![0.0, 0.0, 0.0, 0.0, 1.0, 2.0]);
        let mut none = DelayLine::new(0, RobotCommand::default());
        let c = RobotCommand::hold([5.0, 0.0, 0.0], IDENTITY);
        assert_eq!(none.push(c).position[0], 5.0);
    }
}
