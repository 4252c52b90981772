//! Scenario files: environment, person, robot, sensor, timing and seed, parsed from TOML and
//! validated in one place ([`Scenario::validate`]).

use std::path::Path;

use serde::Deserialize;

/// Error reading a scenario. Every variant names the offending key or file.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The TOML text does not parse, has an unknown key, or a key has the wrong type.
    #[error("scenario {source_name}: {message}")]
    Parse {
        /// File path or built-in name.
        source_name: String,
        /// The parser's message, which names the key (e.g. "unknown field `stifness`").
        message: String,
    },
    /// A value is outside its allowed range.
    #[error("scenario key `{key}` = {value} is out of range: expected {allowed}")]
    OutOfRange {
        /// Dotted key, e.g. `environment.contact.stiffness_n_per_mm`.
        key: String,
        /// The value found.
        value: String,
        /// The allowed range, with unit.
        allowed: String,
    },
    /// A value is inconsistent with another one.
    #[error("scenario key `{key}` is invalid: {reason}")]
    Invalid {
        /// Dotted key.
        key: String,
        /// Why.
        reason: String,
    },
    /// The scenario file could not be read.
    #[error("cannot read scenario file {path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// No built-in scenario has this name.
    #[error("no built-in scenario `{name}`; available: {available}")]
    UnknownBuiltin {
        /// The requested name.
        name: String,
        /// The built-in names, comma separated.
        available: String,
    },
}

/// The scenarios bundled with the crate: `(name, TOML text)`.
const BUILTINS: &[(&str, &str)] = &[
    ("contact-soft", include_str!("../scenarios/contact-soft.toml")),
    (
        "contact-variance",
        include_str!("../scenarios/contact-variance.toml"),
    ),
    ("contact-stiff", include_str!("../scenarios/contact-stiff.toml")),
    ("rail", include_str!("../scenarios/rail.toml")),
    ("polishing", include_str!("../scenarios/polishing.toml")),
    ("peg-in-hole", include_str!("../scenarios/peg-in-hole.toml")),
];

/// A complete simulation setup. See `sim/README.md` for every key with unit and range.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name, e.g. `peg-in-hole`.
    pub name: String,
    /// What the scenario shows.
    #[serde(default)]
    pub description: String,
    /// Seed of every random quantity (contact position, goal variation, noise).
    pub seed: u64,
    /// Suggested run length, s.
    pub duration_s: f64,
    /// The position-controlled robot.
    pub robot: RobotConfig,
    /// The tool mounted behind the F/T sensor.
    pub tool: ToolConfig,
    /// Static geometry and its contact properties.
    pub environment: EnvironmentConfig,
    /// The person holding the tool.
    pub person: PersonConfig,
    /// Process disturbance (polishing vibration); absent means none.
    #[serde(default)]
    pub disturbance: Option<DisturbanceConfig>,
    /// Force/torque sensor errors.
    #[serde(default)]
    pub sensor: SensorConfig,
}

/// The robot: a stiff servo tracking streamed pose commands through a reference model.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// Moving mass driven by the servo (reflected robot inertia plus tool), kg.
    pub moving_mass_kg: f64,
    /// Principal rotational inertia of the moving body, kg m^2.
    pub inertia_kg_m2: [f64; 3],
    /// Stiffness of the servo's position loop, N/mm (how far a force pushes the robot off its reference).
    pub servo_stiffness_n_per_mm: f64,
    /// Natural frequency of the reference model from command to motion, Hz.
    pub bandwidth_hz: f64,
    /// Damping ratio of the reference model.
    pub damping_ratio: f64,
    /// Transport delay of commands, ms (whole 1 ms steps).
    pub delay_ms: u32,
    /// Translational speed limit, m/s.
    pub max_velocity_m_s: f64,
    /// Translational acceleration limit, m/s^2.
    pub max_acceleration_m_s2: f64,
    /// Rotational speed limit, rad/s.
    pub max_angular_velocity_rad_s: f64,
    /// Rotational acceleration limit, rad/s^2.
    pub max_angular_acceleration_rad_s2: f64,
    /// Initial flange (sensor origin) position, m.
    pub initial_position_m: [f64; 3],
    /// Initial flange orientation, unit quaternion `[x, y, z, w]`.
    #[serde(default = "identity")]
    pub initial_orientation: [f64; 4],
    /// Seeded uniform variation of the initial position, +- m per axis.
    #[serde(default)]
    pub initial_position_variation_m: [f64; 3],
}

fn identity() -> [f64; 4] {
    [0.0, 0.0, 0.0, 1.0]
}

/// Shape of the tool's contact geometry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TipShape {
    /// A sphere: one contact point on a face, so the contact stiffness is exact.
    Sphere,
    /// A vertical capsule (round-ended peg) whose lower end is at `tip_offset_m`.
    Peg,
}

/// The tool beyond the F/T sensor.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToolConfig {
    /// Contact geometry.
    pub tip: TipShape,
    /// Radius of the sphere or peg, m.
    pub tip_radius_m: f64,
    /// Centre of the tip sphere (or of the peg's lower hemisphere) in the sensor frame, m.
    pub tip_offset_m: [f64; 3],
    /// Length of the peg's cylindrical part, m (peg only).
    #[serde(default)]
    pub peg_length_m: f64,
    /// Mass beyond the sensor (its weight is in the F/T reading), kg.
    pub payload_mass_kg: f64,
    /// Centre of mass of the payload in the sensor frame, m.
    pub payload_com_m: [f64; 3],
    /// Where the person's hand holds the tool, sensor frame, m.
    pub handle_offset_m: [f64; 3],
}

/// Contact properties shared by every environment.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactConfig {
    /// Stiffness per contact point, N/mm (a sphere tip on a face makes one point).
    pub stiffness_n_per_mm: f64,
    /// Damping per contact point, Ns/m.
    pub damping_ns_per_m: f64,
    /// Coulomb friction coefficient.
    pub friction: f64,
}

/// Static geometry, chosen by `kind`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum EnvironmentConfig {
    /// Nothing to touch.
    Free,
    /// A flat surface (wall or table top).
    Table {
        /// A point on the surface, m.
        surface_point_m: [f64; 3],
        /// Outward unit normal (towards free space).
        normal: [f64; 3],
        /// Half size of the surface in its plane, m.
        half_size_m: [f64; 2],
        /// Seeded uniform shift of the surface along its normal, +- m (contact position per trial).
        #[serde(default)]
        position_variation_m: f64,
        /// Contact properties.
        contact: ContactConfig,
    },
    /// A U-shaped rail along y: the tool drops into the slot, fixed in x and z, free along y.
    Rail {
        /// Centre of the slot's floor (top face), m.
        floor_center_m: [f64; 3],
        /// Rail length along y, m.
        length_m: f64,
        /// Slot width in x, m.
        slot_width_m: f64,
        /// Height of the side walls above the floor, m.
        wall_height_m: f64,
        /// Contact properties.
        contact: ContactConfig,
    },
    /// A plate with square holes in one row along x (dual peg-in-hole).
    Holes {
        /// Height of the plate's top face, m.
        plate_top_m: f64,
        /// Centre of the plate in x and y, m.
        plate_center_m: [f64; 2],
        /// Half size of the plate in x and y, m.
        plate_half_size_m: [f64; 2],
        /// Hole centres `[x, y]`, all with the same y, m.
        centers_m: Vec<[f64; 2]>,
        /// Half width of each square hole, m.
        hole_half_width_m: f64,
        /// Depth of each hole, m.
        depth_m: f64,
        /// Contact properties.
        contact: ContactConfig,
    },
}

/// How the person moves their hand.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Behaviour {
    /// Pull towards the current waypoint (spring-damper), next waypoint when within tolerance.
    Pull,
    /// Guide the tool: the attractor moves along the waypoints at `speed_m_s` (minimum jerk).
    Demonstrate,
}

/// One goal of the person: a named sequence of waypoints.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalConfig {
    /// Name reported in the ground truth.
    pub name: String,
    /// Waypoints of the hand, world frame, m; the last one is the goal.
    pub waypoints_m: Vec<[f64; 3]>,
    /// Seeded uniform shift of all waypoints, +- m per axis (goal varies between trials).
    #[serde(default)]
    pub variation_m: [f64; 3],
}

/// A scripted change of goal.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalSwitch {
    /// Time of the switch, s.
    pub at_s: f64,
    /// Name of the new goal.
    pub goal: String,
}

/// The person: arm impedance, goals and timing.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PersonConfig {
    /// Arm stiffness towards the attractor, N/m.
    pub stiffness_n_per_m: f64,
    /// Arm damping, Ns/m.
    pub damping_ns_per_m: f64,
    /// Saturation of the hand force, N.
    pub max_force_n: f64,
    /// When the person starts pushing, s.
    pub start_s: f64,
    /// Duration of the smooth (raised cosine) onset and release, s.
    pub onset_s: f64,
    /// When the person lets go, s (absent: never).
    #[serde(default)]
    pub release_s: Option<f64>,
    /// Standard deviation of the hand-force noise, N.
    pub noise_n: f64,
    /// Bandwidth of the hand-force noise (first order), Hz.
    pub noise_bandwidth_hz: f64,
    /// Pull or demonstrate.
    pub behaviour: Behaviour,
    /// Attractor speed when demonstrating, m/s.
    pub speed_m_s: f64,
    /// Distance at which the next waypoint is taken when pulling, m.
    pub waypoint_tolerance_m: f64,
    /// Pulling towards a goal's last waypoint, the person aligns first (a peg over its hole); absent: no
    /// alignment.
    #[serde(default)]
    pub align: Option<AlignConfig>,
    /// Initial shoulder position, world frame, m.
    pub shoulder_m: [f64; 3],
    /// Upper arm length, m.
    pub upper_arm_m: f64,
    /// Lower arm (to the hand) length, m.
    pub lower_arm_m: f64,
    /// The goals.
    pub goals: Vec<GoalConfig>,
    /// Goal switches in time order; empty means the first goal throughout.
    #[serde(default)]
    pub schedule: Vec<GoalSwitch>,
    /// How the person's demonstrations differ from trial to trial (seeded); default: not at all.
    #[serde(default)]
    pub variation: PersonVariation,
}

/// How the person aligns a peg over its hole before pushing it in, pulling towards a goal's last waypoint: the hand
/// stays at the height of the waypoint before it until it is within `tolerance_m` of the last one horizontally,
/// goes down from there, and up again beyond twice that.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlignConfig {
    /// Horizontal distance from the last waypoint within which the hand goes down to it, m.
    pub tolerance_m: f64,
    /// The arm's horizontal stiffness while aligning and inserting, N/m: a person stiffens the arm for fine
    /// positioning. Absent: `stiffness_n_per_m`.
    #[serde(default)]
    pub stiffness_n_per_m: Option<f64>,
    /// The least horizontal push towards the last waypoint while not yet over it, N: a person pushes a peg that
    /// does not line up harder rather than waiting. Default 0 (the spring alone).
    #[serde(default)]
    pub min_force_n: f64,
}

/// Seeded trial-to-trial variation of the person, as between a person's demonstrations: each trial draws
/// uniform factors `1 +- x` and shifts `+- x` (random stream 7 of the seed). Every field defaults to 0 (none).
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PersonVariation {
    /// Relative +- of the arm stiffness and damping (one factor for both), 0 ..= 0.9.
    pub stiffness: f64,
    /// Relative +- of the force saturation `max_force_n` (the push the person settles at), 0 ..= 0.9.
    pub max_force: f64,
    /// Relative +- of the demonstrating speed `speed_m_s`, 0 ..= 0.9.
    pub speed: f64,
    /// +- shift (m, per axis, each 0 ..= 0.5) of every waypoint but the last of each goal, drawn per
    /// waypoint: the path to a goal varies, the goal itself only by `goals[].variation_m`.
    pub path_m: [f64; 3],
}

/// Polishing spindle vibration: a rotating unbalance plus high-passed broadband noise.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceConfig {
    /// Spindle rotation frequency, Hz.
    pub spindle_hz: f64,
    /// Amplitude of the rotating unbalance force, N.
    pub unbalance_n: f64,
    /// RMS of the broadband part, N (before high-pass).
    pub broadband_n: f64,
    /// Cut-off of the broadband part's second-order high-pass, Hz.
    pub highpass_hz: f64,
    /// Spindle axis (world frame); the unbalance rotates in the plane normal to it.
    pub axis: [f64; 3],
    /// Share of the broadband part along the axis.
    pub axial_fraction: f64,
    /// Spindle start, s (ramps up over 0.2 s).
    pub start_s: f64,
}

/// F/T sensor errors. Default: no bias, no drift, 0.05 N and 0.003 Nm noise.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorConfig {
    /// Constant offset `[fx, fy, fz, tx, ty, tz]`, N and Nm.
    #[serde(default)]
    pub bias: [f64; 6],
    /// Linear drift of the offset, N/s and Nm/s.
    #[serde(default)]
    pub drift_per_s: [f64; 6],
    /// White noise on each force axis (standard deviation), N.
    #[serde(default = "default_noise_force")]
    pub noise_force_n: f64,
    /// White noise on each torque axis (standard deviation), Nm.
    #[serde(default = "default_noise_torque")]
    pub noise_torque_nm: f64,
}

fn default_noise_force() -> f64 {
    0.05
}

fn default_noise_torque() -> f64 {
    0.003
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            bias: [0.0; 6],
            drift_per_s: [0.0; 6],
            noise_force_n: default_noise_force(),
            noise_torque_nm: default_noise_torque(),
        }
    }
}

/// Simulation step, s (1 kHz, like the admittance loop and the F/T stream).
pub const DT: f64 = 1e-3;

impl Scenario {
    /// Names of the bundled scenarios.
    pub fn builtin_names() -> impl Iterator<Item = &'static str> {
        BUILTINS.iter().map(|(name, _)| *name)
    }

    /// A bundled scenario by name (`contact-soft`, `contact-variance`, `contact-stiff`, `rail`,
    /// `polishing`, `peg-in-hole`).
    pub fn builtin(name: &str) -> Result<Self, ScenarioError> {
        let text = BUILTINS
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, text)| *text)
            .ok_or_else(|| ScenarioError::UnknownBuiltin {
                name: name.to_owned(),
                available: Self::builtin_names().collect::<Vec<_>>().join(", "),
            })?;
        Self::from_toml_str(text, name)
    }

    /// Reads and validates a scenario file.
    pub fn from_path(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parses and validates scenario TOML; `source_name` names it in errors.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Self, ScenarioError> {
        let scenario: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            source_name: source_name.to_owned(),
            message: e.to_string(),
        })?;
        scenario.validate()?;
        Ok(scenario)
    }

    /// The same scenario with another seed (another trial).
    #[must_use]
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// Checks every value against its range. The one place where scenarios are validated.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        range("duration_s", self.duration_s, 0.001, 3600.0, "s")?;
        self.robot.validate()?;
        self.tool.validate(&self.robot)?;
        self.environment.validate(&self.tool)?;
        self.person.validate()?;
        if let Some(d) = &self.disturbance {
            d.validate()?;
        }
        self.sensor.validate()
    }
}

impl RobotConfig {
    /// Largest servo stiffness, N/m, that the 1 ms explicit step integrates accurately
    /// (servo natural frequency times the step at most 0.5).
    pub fn max_servo_stiffness_n_per_m(&self) -> f64 {
        self.moving_mass_kg * (0.5 / DT).powi(2)
    }

    fn validate(&self) -> Result<(), ScenarioError> {
        range("robot.moving_mass_kg", self.moving_mass_kg, 0.1, 200.0, "kg")?;
        for (i, v) in self.inertia_kg_m2.iter().enumerate() {
            range(&format!("robot.inertia_kg_m2[{i}]"), *v, 1e-4, 100.0, "kg m^2")?;
        }
        let kmax = self.max_servo_stiffness_n_per_m() / 1000.0;
        range(
            "robot.servo_stiffness_n_per_mm",
            self.servo_stiffness_n_per_mm,
            0.1,
            kmax,
            "N/mm (upper bound: moving_mass_kg * 250 N/mm/kg)",
        )?;
        range("robot.bandwidth_hz", self.bandwidth_hz, 0.1, 80.0, "Hz")?;
        range("robot.damping_ratio", self.damping_ratio, 0.2, 3.0, "")?;
        range("robot.delay_ms", f64::from(self.delay_ms), 0.0, 200.0, "ms")?;
        range(
            "robot.max_velocity_m_s",
            self.max_velocity_m_s,
            0.001,
            10.0,
            "m/s",
        )?;
        range(
            "robot.max_acceleration_m_s2",
            self.max_acceleration_m_s2,
            0.01,
            200.0,
            "m/s^2",
        )?;
        range(
            "robot.max_angular_velocity_rad_s",
            self.max_angular_velocity_rad_s,
            0.001,
            20.0,
            "rad/s",
        )?;
        range(
            "robot.max_angular_acceleration_rad_s2",
            self.max_angular_acceleration_rad_s2,
            0.01,
            1000.0,
            "rad/s^2",
        )?;
        vector("robot.initial_position_m", &self.initial_position_m, 10.0, "m")?;
        unit_quaternion("robot.initial_orientation", &self.initial_orientation)?;
        for (i, v) in self.initial_position_variation_m.iter().enumerate() {
            range(
                &format!("robot.initial_position_variation_m[{i}]"),
                *v,
                0.0,
                0.5,
                "m",
            )?;
        }
        Ok(())
    }
}

impl ToolConfig {
    fn validate(&self, robot: &RobotConfig) -> Result<(), ScenarioError> {
        range("tool.tip_radius_m", self.tip_radius_m, 0.001, 0.2, "m")?;
        vector("tool.tip_offset_m", &self.tip_offset_m, 1.0, "m")?;
        range("tool.peg_length_m", self.peg_length_m, 0.0, 1.0, "m")?;
        range(
            "tool.payload_mass_kg",
            self.payload_mass_kg,
            0.0,
            robot.moving_mass_kg,
            "kg (at most robot.moving_mass_kg)",
        )?;
        vector("tool.payload_com_m", &self.payload_com_m, 1.0, "m")?;
        vector("tool.handle_offset_m", &self.handle_offset_m, 1.0, "m")
    }
}

impl ContactConfig {
    /// Stiffness per contact point in N/m.
    pub fn stiffness_n_per_m(&self) -> f64 {
        self.stiffness_n_per_mm * 1000.0
    }

    fn validate(&self) -> Result<(), ScenarioError> {
        range(
            "environment.contact.stiffness_n_per_mm",
            self.stiffness_n_per_mm,
            0.1,
            10_000.0,
            "N/mm",
        )?;
        range(
            "environment.contact.damping_ns_per_m",
            self.damping_ns_per_m,
            0.0,
            100_000.0,
            "Ns/m",
        )?;
        range("environment.contact.friction", self.friction, 0.0, 2.0, "")
    }
}

impl EnvironmentConfig {
    /// The contact properties, if there is anything to touch.
    pub fn contact(&self) -> Option<&ContactConfig> {
        match self {
            Self::Free => None,
            Self::Table { contact, .. } | Self::Rail { contact, .. } | Self::Holes { contact, .. } => {
                Some(contact)
            }
        }
    }

    fn validate(&self, tool: &ToolConfig) -> Result<(), ScenarioError> {
        if let Some(c) = self.contact() {
            c.validate()?;
        }
        match self {
            Self::Free => Ok(()),
            Self::Table {
                surface_point_m,
                normal,
                half_size_m,
                position_variation_m,
                ..
            } => {
                vector("environment.surface_point_m", surface_point_m, 10.0, "m")?;
                let n = crate::math::norm(*normal);
                if (n - 1.0).abs() > 1e-6 {
                    return Err(ScenarioError::OutOfRange {
                        key: "environment.normal".into(),
                        value: format!("{normal:?} (norm {n})"),
                        allowed: "a unit vector".into(),
                    });
                }
                for (i, v) in half_size_m.iter().enumerate() {
                    range(&format!("environment.half_size_m[{i}]"), *v, 0.01, 10.0, "m")?;
                }
                range(
                    "environment.position_variation_m",
                    *position_variation_m,
                    0.0,
                    0.2,
                    "m",
                )
            }
            Self::Rail {
                floor_center_m,
                length_m,
                slot_width_m,
                wall_height_m,
                ..
            } => {
                vector("environment.floor_center_m", floor_center_m, 10.0, "m")?;
                range("environment.length_m", *length_m, 0.01, 10.0, "m")?;
                range("environment.slot_width_m", *slot_width_m, 0.002, 1.0, "m")?;
                range("environment.wall_height_m", *wall_height_m, 0.001, 1.0, "m")?;
                if 2.0 * tool.tip_radius_m >= *slot_width_m {
                    return Err(ScenarioError::Invalid {
                        key: "environment.slot_width_m".into(),
                        reason: format!(
                            "{slot_width_m} m does not fit the tool tip (diameter {} m)",
                            2.0 * tool.tip_radius_m
                        ),
                    });
                }
                Ok(())
            }
            Self::Holes {
                plate_top_m,
                plate_center_m,
                plate_half_size_m,
                centers_m,
                hole_half_width_m,
                depth_m,
                ..
            } => {
                range("environment.plate_top_m", *plate_top_m, -10.0, 10.0, "m")?;
                for i in 0..2 {
                    range(
                        &format!("environment.plate_center_m[{i}]"),
                        plate_center_m[i],
                        -10.0,
                        10.0,
                        "m",
                    )?;
                    range(
                        &format!("environment.plate_half_size_m[{i}]"),
                        plate_half_size_m[i],
                        0.01,
                        5.0,
                        "m",
                    )?;
                }
                range(
                    "environment.hole_half_width_m",
                    *hole_half_width_m,
                    0.001,
                    0.5,
                    "m",
                )?;
                range("environment.depth_m", *depth_m, 0.001, 1.0, "m")?;
                if centers_m.is_empty() || centers_m.len() > 8 {
                    return Err(ScenarioError::OutOfRange {
                        key: "environment.centers_m".into(),
                        value: format!("{} holes", centers_m.len()),
                        allowed: "1 to 8 holes".into(),
                    });
                }
                if tool.tip_radius_m >= *hole_half_width_m {
                    return Err(ScenarioError::Invalid {
                        key: "environment.hole_half_width_m".into(),
                        reason: format!(
                            "{hole_half_width_m} m does not fit the peg (radius {} m)",
                            tool.tip_radius_m
                        ),
                    });
                }
                let y = centers_m[0][1];
                let mut xs: Vec<f64> = centers_m.iter().map(|c| c[0]).collect();
                xs.sort_by(f64::total_cmp);
                for (i, c) in centers_m.iter().enumerate() {
                    if (c[1] - y).abs() > 1e-9 {
                        return Err(ScenarioError::Invalid {
                            key: format!("environment.centers_m[{i}]"),
                            reason: "all holes must share one y (one row along x)".into(),
                        });
                    }
                    let inside = (c[0] - plate_center_m[0]).abs() + hole_half_width_m < plate_half_size_m[0]
                        && (c[1] - plate_center_m[1]).abs() + hole_half_width_m < plate_half_size_m[1];
                    if !inside {
                        return Err(ScenarioError::Invalid {
                            key: format!("environment.centers_m[{i}]"),
                            reason: "hole is not inside the plate".into(),
                        });
                    }
                }
                if xs.windows(2).any(|w| w[1] - w[0] <= 2.0 * hole_half_width_m) {
                    return Err(ScenarioError::Invalid {
                        key: "environment.centers_m".into(),
                        reason: "holes overlap".into(),
                    });
                }
                Ok(())
            }
        }
    }
}

impl PersonConfig {
    fn validate(&self) -> Result<(), ScenarioError> {
        range(
            "person.stiffness_n_per_m",
            self.stiffness_n_per_m,
            0.0,
            10_000.0,
            "N/m",
        )?;
        range(
            "person.damping_ns_per_m",
            self.damping_ns_per_m,
            0.0,
            1_000.0,
            "Ns/m",
        )?;
        range("person.max_force_n", self.max_force_n, 0.0, 300.0, "N")?;
        range("person.start_s", self.start_s, 0.0, 3600.0, "s")?;
        range("person.onset_s", self.onset_s, 0.0, 60.0, "s")?;
        if let Some(r) = self.release_s {
            range("person.release_s", r, self.start_s, 3600.0, "s (after start_s)")?;
        }
        range("person.noise_n", self.noise_n, 0.0, 50.0, "N")?;
        range(
            "person.noise_bandwidth_hz",
            self.noise_bandwidth_hz,
            0.01,
            100.0,
            "Hz",
        )?;
        range("person.speed_m_s", self.speed_m_s, 0.001, 5.0, "m/s")?;
        range(
            "person.waypoint_tolerance_m",
            self.waypoint_tolerance_m,
            0.0001,
            1.0,
            "m",
        )?;
        if let Some(a) = &self.align {
            range("person.align.tolerance_m", a.tolerance_m, 0.0001, 0.1, "m")?;
            if let Some(k) = a.stiffness_n_per_m {
                range("person.align.stiffness_n_per_m", k, 0.0, 1e5, "N/m")?;
            }
            range("person.align.min_force_n", a.min_force_n, 0.0, 100.0, "N")?;
        }
        vector("person.shoulder_m", &self.shoulder_m, 10.0, "m")?;
        range("person.upper_arm_m", self.upper_arm_m, 0.1, 1.0, "m")?;
        range("person.lower_arm_m", self.lower_arm_m, 0.1, 1.0, "m")?;
        let v = &self.variation;
        range("person.variation.stiffness", v.stiffness, 0.0, 0.9, "(relative)")?;
        range("person.variation.max_force", v.max_force, 0.0, 0.9, "(relative)")?;
        range("person.variation.speed", v.speed, 0.0, 0.9, "(relative)")?;
        for (j, p) in v.path_m.iter().enumerate() {
            range(&format!("person.variation.path_m[{j}]"), *p, 0.0, 0.5, "m")?;
        }
        if self.goals.is_empty() {
            return Err(ScenarioError::Invalid {
                key: "person.goals".into(),
                reason: "at least one goal is needed".into(),
            });
        }
        for (i, g) in self.goals.iter().enumerate() {
            if g.waypoints_m.is_empty() {
                return Err(ScenarioError::Invalid {
                    key: format!("person.goals[{i}].waypoints_m"),
                    reason: "at least one waypoint is needed".into(),
                });
            }
            for (j, w) in g.waypoints_m.iter().enumerate() {
                vector(&format!("person.goals[{i}].waypoints_m[{j}]"), w, 10.0, "m")?;
            }
            for (j, v) in g.variation_m.iter().enumerate() {
                range(&format!("person.goals[{i}].variation_m[{j}]"), *v, 0.0, 1.0, "m")?;
            }
            if self.goals[..i].iter().any(|o| o.name == g.name) {
                return Err(ScenarioError::Invalid {
                    key: format!("person.goals[{i}].name"),
                    reason: format!("duplicate goal name `{}`", g.name),
                });
            }
        }
        let mut last = f64::NEG_INFINITY;
        for (i, s) in self.schedule.iter().enumerate() {
            range(&format!("person.schedule[{i}].at_s"), s.at_s, 0.0, 3600.0, "s")?;
            if s.at_s < last {
                return Err(ScenarioError::Invalid {
                    key: format!("person.schedule[{i}].at_s"),
                    reason: "switches must be in time order".into(),
                });
            }
            last = s.at_s;
            if !self.goals.iter().any(|g| g.name == s.goal) {
                return Err(ScenarioError::Invalid {
                    key: format!("person.schedule[{i}].goal"),
                    reason: format!("no goal named `{}`", s.goal),
                });
            }
        }
        Ok(())
    }
}

impl DisturbanceConfig {
    fn validate(&self) -> Result<(), ScenarioError> {
        range("disturbance.spindle_hz", self.spindle_hz, 1.0, 450.0, "Hz")?;
        range("disturbance.unbalance_n", self.unbalance_n, 0.0, 100.0, "N")?;
        range("disturbance.broadband_n", self.broadband_n, 0.0, 100.0, "N")?;
        range("disturbance.highpass_hz", self.highpass_hz, 1.0, 400.0, "Hz")?;
        let n = crate::math::norm(self.axis);
        if (n - 1.0).abs() > 1e-6 {
            return Err(ScenarioError::OutOfRange {
                key: "disturbance.axis".into(),
                value: format!("{:?} (norm {n})", self.axis),
                allowed: "a unit vector".into(),
            });
        }
        range("disturbance.axial_fraction", self.axial_fraction, 0.0, 1.0, "")?;
        range("disturbance.start_s", self.start_s, 0.0, 3600.0, "s")
    }
}

impl SensorConfig {
    fn validate(&self) -> Result<(), ScenarioError> {
        for i in 0..6 {
            range(
                &format!("sensor.bias[{i}]"),
                self.bias[i],
                -1000.0,
                1000.0,
                "N or Nm",
            )?;
            range(
                &format!("sensor.drift_per_s[{i}]"),
                self.drift_per_s[i],
                -10.0,
                10.0,
                "N/s or Nm/s",
            )?;
        }
        range("sensor.noise_force_n", self.noise_force_n, 0.0, 20.0, "N")?;
        range("sensor.noise_torque_nm", self.noise_torque_nm, 0.0, 5.0, "Nm")
    }
}

fn range(key: &str, value: f64, lo: f64, hi: f64, unit: &str) -> Result<(), ScenarioError> {
    // `contains` is false for NaN, so a NaN is refused too.
    if (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(ScenarioError::OutOfRange {
            key: key.to_owned(),
            value: value.to_string(),
            allowed: format!("{lo} ..= {hi} {unit}").trim_end().to_owned(),
        })
    }
}

fn vector(key: &str, v: &[f64; 3], bound: f64, unit: &str) -> Result<(), ScenarioError> {
    for (i, x) in v.iter().enumerate() {
        range(&format!("{key}[{i}]"), *x, -bound, bound, unit)?;
    }
    Ok(())
}

fn unit_quaternion(key: &str, q: &[f64; 4]) -> Result<(), ScenarioError> {
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    if (n - 1.0).abs() <= 1e-6 {
        Ok(())
    } else {
        Err(ScenarioError::OutOfRange {
            key: key.to_owned(),
            value: format!("{q:?} (norm {n})"),
            allowed: "a unit quaternion [x, y, z, w]".into(),
        })
    }
}
