//! The lockstep simulator: one call to [`Sim::step`] advances robot, person, disturbance,
//! Bullet and the F/T sensor by exactly 1 ms.

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::disturbance::Polishing;
use crate::environment::{self, EnvironmentTruth};
use crate::ffi::{BulletWorld, WorldCreation};
use crate::math::{V3, add, cross, rotate, scale};
use crate::person::{Goal, Person};
use crate::robot::{RobotCommand, RobotState, Servo};
use crate::scenario::{DT, Scenario, ScenarioError, TipShape};
use crate::sensor::FtSensor;

/// Gravity in the world (robot base) frame, m/s^2.
pub const GRAVITY: [f64; 3] = [0.0, 0.0, -9.81];

/// Error creating a simulation.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The scenario is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// Bullet could not be set up.
    #[error("Bullet world could not be created")]
    Bullet,
}

impl From<WorldCreation> for SimError {
    fn from(_: WorldCreation) -> Self {
        Self::Bullet
    }
}

/// Ground truth of one step, for checking estimators. Forces are in the world frame, torques
/// in the world frame about the sensor origin (the flange), unless stated.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Truth {
    /// Force of the person's hand on the tool, N.
    pub human_force: [f64; 3],
    /// Torque of the hand force about the sensor origin, Nm.
    pub human_torque: [f64; 3],
    /// Contact force of the environment on the tool, N.
    pub contact_force: [f64; 3],
    /// Contact torque about the sensor origin, Nm.
    pub contact_torque: [f64; 3],
    /// Process disturbance force (polishing), N.
    pub disturbance_force: [f64; 3],
    /// Torque of the disturbance (applied at the tool tip) about the sensor origin, Nm.
    pub disturbance_torque: [f64; 3],
    /// Weight of the payload beyond the sensor, N.
    pub payload_weight: [f64; 3],
    /// The true external wrench on the flange `[f, tau]` in the sensor frame, before offset and
    /// noise: the F/T reading is this plus [`Truth::ft_offset`] plus noise.
    pub ft_true: [f64; 6],
    /// Bias plus drift of the F/T sensor now, sensor frame.
    pub ft_offset: [f64; 6],
    /// Index of the person's current goal.
    pub goal_index: usize,
    /// Name of the person's current goal.
    pub goal_name: Arc<str>,
    /// Where the person's arm is pulling the hand now, m.
    pub attractor: [f64; 3],
    /// Position of the hand (the handle), m.
    pub hand: [f64; 3],
    /// The person's shoulder, m (for ergonomics).
    pub shoulder: [f64; 3],
    /// Whether any contact point carries force.
    pub in_contact: bool,
    /// Number of contact points carrying force.
    pub contact_points: u32,
    /// Deepest penetration among loaded contact points, m.
    pub penetration_m: f64,
    /// The servo's reference pose (command after delay and bandwidth).
    pub servo_reference: RobotState,
}

/// Everything one step produces.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SimOutput {
    /// Step counter, starting at 1 for the first step.
    pub step: u64,
    /// Simulated time at the end of the step, s (`step * 1 ms`, no accumulated rounding).
    pub time_s: f64,
    /// Measured robot state (flange).
    pub robot: RobotState,
    /// Raw F/T reading `[fx, fy, fz, tx, ty, tz]` in the sensor frame, N and Nm.
    pub ft_raw: [f64; 6],
    /// Ground truth.
    pub truth: Truth,
}

impl SimOutput {
    /// Simulated time at the end of the step, ns.
    pub fn time_ns(&self) -> u64 {
        self.step * 1_000_000
    }
}

/// The simulator. Deterministic: one scenario and seed give bit-identical outputs.
pub struct Sim {
    scenario: Scenario,
    world: BulletWorld,
    servo: Servo,
    person: Person,
    disturbance: Option<Polishing>,
    sensor: FtSensor,
    environment: EnvironmentTruth,
    initial: RobotCommand,
    last_valid: RobotCommand,
    rejected: u64,
    step: u64,
    state: RobotState,
}

impl std::fmt::Debug for Sim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sim")
            .field("scenario", &self.scenario.name)
            .field("step", &self.step)
            .field("state", &self.state)
            .finish_non_exhaustive()
    }
}

/// Seeded random stream `stream` of `seed`: each purpose has its own, so changing one noise
/// setting does not change the others' draws.
fn stream(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

impl Sim {
    /// Builds the world for `scenario` (validated again here, so any `Scenario` value is safe).
    pub fn new(scenario: Scenario) -> Result<Self, SimError> {
        scenario.validate()?;
        let seed = scenario.seed;
        let mut world = BulletWorld::new(GRAVITY)?;
        let environment = environment::build(&mut world, &scenario.environment, &mut stream(seed, 1));

        let tool = &scenario.tool;
        match tool.tip {
            TipShape::Sphere => world.add_tool_sphere(tool.tip_offset_m, tool.tip_radius_m),
            TipShape::Peg => {
                let center = add(tool.tip_offset_m, [0.0, 0.0, tool.peg_length_m / 2.0]);
                world.add_tool_capsule(center, tool.tip_radius_m, tool.peg_length_m);
            }
        }
        let robot = &scenario.robot;
        let mut init_rng = stream(seed, 6);
        let mut position = robot.initial_position_m;
        for (p, v) in position.iter_mut().zip(robot.initial_position_variation_m) {
            if v > 0.0 {
                *p += init_rng.random_range(-v..=v);
            }
        }
        let orientation = robot.initial_orientation;
        world.create_tool(
            robot.moving_mass_kg,
            robot.inertia_kg_m2,
            position,
            orientation,
            1.0,
        );
        let servo = Servo::new(robot, position, orientation);
        let person = Person::new(&scenario.person, &mut stream(seed, 2), stream(seed, 3));
        let disturbance = scenario
            .disturbance
            .as_ref()
            .map(|d| Polishing::new(d, stream(seed, 4)));
        let sensor = FtSensor::new(&scenario.sensor, stream(seed, 5));
        let state = body_state(&world);
        Ok(Self {
            initial: RobotCommand::hold(position, orientation),
            last_valid: RobotCommand::hold(position, orientation),
            rejected: 0,
            scenario,
            world,
            servo,
            person,
            disturbance,
            sensor,
            environment,
            step: 0,
            state,
        })
    }

    /// The scenario this simulation runs.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// A command holding the initial pose (what a driver would send before it starts).
    pub fn initial_command(&self) -> RobotCommand {
        self.initial
    }

    /// The robot state now (before the next step).
    pub fn robot_state(&self) -> RobotState {
        self.state
    }

    /// The person's goals as realised in this trial.
    pub fn goals(&self) -> &[Goal] {
        self.person.goals()
    }

    /// The environment as realised in this trial.
    pub fn environment(&self) -> &EnvironmentTruth {
        &self.environment
    }

    /// Simulated time now, s.
    pub fn time_s(&self) -> f64 {
        self.step as f64 * DT
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// Commands refused so far (non-finite values or a quaternion far from unit norm).
    pub fn rejected_commands(&self) -> u64 {
        self.rejected
    }

    /// Advances the simulation by 1 ms with this step's command. Allocates nothing. An invalid
    /// command ([`RobotCommand::is_valid`]) is counted and replaced by the last valid one.
    pub fn step(&mut self, command: &RobotCommand) -> SimOutput {
        let command = if command.is_valid() {
            self.last_valid = *command;
            *command
        } else {
            self.rejected += 1;
            self.last_valid
        };
        let t = self.step as f64 * DT;
        let tool = &self.scenario.tool;
        let q = self.state.orientation;

        self.servo.update(&command);
        let (servo_force, servo_torque) = self.servo.wrench(&self.state, GRAVITY);

        let r_handle = rotate(q, tool.handle_offset_m);
        let hand = add(self.state.position, r_handle);
        let hand_vel = add(
            self.state.linear_velocity,
            cross(self.state.angular_velocity, r_handle),
        );
        let person = self.person.step(t, hand, hand_vel);
        let human_torque = cross(r_handle, person.force);

        let r_tip = rotate(q, tool.tip_offset_m);
        let disturbance = self.disturbance.as_mut().map(|d| d.step(t)).unwrap_or([0.0; 3]);
        let disturbance_torque = cross(r_tip, disturbance);

        self.world.apply_tool_wrench(
            add(servo_force, add(person.force, disturbance)),
            add(servo_torque, add(human_torque, disturbance_torque)),
        );
        self.world.step(DT);
        self.step += 1;
        self.state = body_state(&self.world);
        let contact = self.world.contact(DT);

        let t_end = self.step as f64 * DT;
        let q = self.state.orientation;
        let payload_weight = scale(GRAVITY, tool.payload_mass_kg);
        let weight_torque = cross(rotate(q, tool.payload_com_m), payload_weight);
        let force = add(add(contact.force, person.force), add(disturbance, payload_weight));
        let torque = add(
            add(contact.torque, human_torque),
            add(disturbance_torque, weight_torque),
        );
        let ft_raw = self.sensor.read(t_end, q, force, torque);
        let f_s = crate::math::rotate_inv(q, force);
        let m_s = crate::math::rotate_inv(q, torque);

        SimOutput {
            step: self.step,
            time_s: t_end,
            robot: self.state,
            ft_raw,
            truth: Truth {
                human_force: person.force,
                human_torque,
                contact_force: contact.force,
                contact_torque: contact.torque,
                disturbance_force: disturbance,
                disturbance_torque,
                payload_weight,
                ft_true: [f_s[0], f_s[1], f_s[2], m_s[0], m_s[1], m_s[2]],
                ft_offset: self.sensor.offset(t_end),
                goal_index: self.person.goal_index(),
                goal_name: Arc::clone(self.person.goal_name()),
                attractor: person.attractor,
                hand,
                shoulder: person.shoulder,
                in_contact: contact.points > 0,
                contact_points: contact.points,
                penetration_m: contact.max_penetration,
                servo_reference: self.servo.reference(),
            },
        }
    }
}

fn body_state(world: &BulletWorld) -> RobotState {
    let s = world.tool_state();
    RobotState {
        position: s.position,
        orientation: s.orientation,
        linear_velocity: s.linear_velocity,
        angular_velocity: s.angular_velocity,
    }
}

/// Position of a point given in the sensor frame, world frame.
pub fn point_in_world(state: &RobotState, offset: [f64; 3]) -> [f64; 3] {
    let r: V3 = rotate(state.orientation, offset);
    add(state.position, r)
}
