//! The planner service's settings, validated in one place ([`Config::validate`]).

use std::path::{Path, PathBuf};

use comanip_mpc::{PlannerSettings, SettingsError};
use serde::{Deserialize, Serialize};

/// A bad configuration: unreadable, unparsable, or a value out of range (the error names the key).
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read the planner config `{path}`: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The TOML does not parse or has an unknown key.
    #[error("planner config: {0}")]
    Parse(String),
    /// A value is out of its allowed range.
    #[error("planner.{key} = {value}: must be {range}")]
    Invalid {
        /// The key (with an index for arrays, `rotational_mass[1]`).
        key: String,
        /// Its value, as written.
        value: String,
        /// The allowed range.
        range: &'static str,
    },
    /// A setting of the MPC library (the `[mpc]` table) is out of range.
    #[error("planner.mpc: {0}")]
    Mpc(#[from] SettingsError),
}

/// Settings of the planner service. Every field has a default; `services/planner/planner.toml` lists them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The GP model file (JSON written by `ModelSet::save`), one model per mode. Default
    /// `models/default.json`, relative to the working directory. Must not be empty.
    pub model: PathBuf,
    /// Smallest wall time between the starts of two solves, s; 0 solves back to back as fast as it can.
    /// Default 0.01 (at most 100 plans/s, the stream's nominal rate), in [0, 1].
    pub period_s: f64,
    /// A plan may be applied for this many MPC steps after its stamp (`valid_for = valid_for_steps * mpc.dt`).
    /// Default 3, in 1..=100 (and `valid_for` at most 60 s).
    pub valid_for_steps: u32,
    /// A plan's validity in seconds after its stamp, replacing `valid_for_steps * mpc.dt` when set: a validity
    /// shorter than one MPC step makes the driver fall back sooner when plans stop. Default unset, in (0, 60].
    pub valid_for_s: Option<f64>,
    /// Mass of the three rotational axes in every step, kg m^2. Default [0.5, 0.5, 0.5]; each in (0, 100].
    pub rotational_mass: [f64; 3],
    /// Damping of the three rotational axes in every step, N m s/rad. Default [20, 20, 20]; each in [0, 1e4].
    pub rotational_damping: [f64; 3],
    /// Translational mass assumed rendered before any driver status or plan, kg. Default 10, in (0, 1000].
    pub initial_mass: f64,
    /// Translational damping assumed rendered before any driver status or plan, N s/m. Default 800, in
    /// (0, 1e5].
    pub initial_damping: f64,
    /// Latency assumed before the first measurement, s. Default 0.002, in [0, max_lookahead_s].
    pub initial_latency_s: f64,
    /// Number of recent latency measurements whose interquartile mean is the estimate. Default 15, in 1..=64.
    pub latency_window: usize,
    /// Delay the planner cannot measure, added to the lookahead (for example the plan's one-way transport to the
    /// driver when it runs elsewhere), s. Default 0, in [0, 0.5].
    pub extra_latency_s: f64,
    /// Largest lookahead (latency estimate plus extra latency), s. Default 0.1, in [0, 1].
    pub max_lookahead_s: f64,
    /// Integration step of the state prediction over the lookahead, s (the driver's period). Default 0.001,
    /// in [1e-5, 0.1].
    pub prediction_substep_s: f64,
    /// A wrench stamped more than this before the state is not used for the prediction (zero force instead), s.
    /// Default 0.05, in (0, 10].
    pub max_wrench_age_s: f64,
    /// A driver status stamped more than this before the state is not trusted for the rendered impedance (the
    /// last plan's step 0, then the initial values, are used instead), s. Default 0.2, in (0, 10].
    pub max_driver_status_age_s: f64,
    /// A belief stamped more than this before the state is replaced by the uniform belief, s. Default 1, in
    /// (0, 60].
    pub max_belief_age_s: f64,
    /// A robot state stamped more than this before the newest one is a robot clock reset (a controller
    /// reboot, a restarted sim): the warm start, the latency estimate and the last plan are dropped and planning
    /// carries on with the new clock, s. Default 0.02; in (0, 10].
    pub clock_reset_s: f64,
    /// A robot state stamped further after the newest one than this plus the wall time between them is set
    /// aside (a clock fault) unless `clock_confirm_states` in a row follow on its clock, s. Default 0.5; in
    /// (0, 60].
    pub max_clock_jump_s: f64,
    /// States in a row on a jumped-ahead clock that make it the new robot clock. Default 3; in 1..=1000.
    pub clock_confirm_states: u32,
    /// The MPC library's settings (`comanip_mpc::PlannerSettings`; keys and defaults in `mpc/README.md`).
    pub mpc: PlannerSettings,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            model: PathBuf::from("models/default.json"),
            period_s: 0.01,
            valid_for_steps: 3,
            valid_for_s: None,
            rotational_mass: [0.5; 3],
            rotational_damping: [20.0; 3],
            initial_mass: 10.0,
            initial_damping: 800.0,
            initial_latency_s: 0.002,
            latency_window: 15,
            extra_latency_s: 0.0,
            max_lookahead_s: 0.1,
            prediction_substep_s: 0.001,
            max_wrench_age_s: 0.05,
            max_driver_status_age_s: 0.2,
            max_belief_age_s: 1.0,
            clock_reset_s: 0.02,
            max_clock_jump_s: 0.5,
            clock_confirm_states: 3,
            mpc: PlannerSettings::default(),
        }
    }
}

fn check(key: impl Into<String>, value: f64, ok: bool, range: &'static str) -> Result<(), ConfigError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::Invalid {
            key: key.into(),
            value: value.to_string(),
            range,
        })
    }
}

impl Config {
    /// Parses and validates a TOML text.
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let config: Self = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    /// Reads, parses and validates a TOML file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text)
    }

    /// How long after its stamp a plan may be applied, s: `valid_for_s`, or else `valid_for_steps * mpc.dt`.
    pub fn valid_for(&self) -> f64 {
        self.valid_for_s
            .unwrap_or(f64::from(self.valid_for_steps) * self.mpc.dt)
    }

    /// Checks every value (and the MPC settings); the error names the first key out of range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.model.as_os_str().is_empty() {
            return Err(ConfigError::Invalid {
                key: "model".into(),
                value: "\"\"".into(),
                range: "a model file path",
            });
        }
        // Before the library's checks, whose per-axis lists would complain about their length first.
        if self.mpc.dim != 3 {
            return Err(ConfigError::Invalid {
                key: "mpc.dim".into(),
                value: self.mpc.dim.to_string(),
                range: "3 (the service plans the translational axes)",
            });
        }
        self.mpc.validate()?;
        if self.mpc.solver.hessian != comanip_mpc::HessianKind::GaussNewton {
            return Err(ConfigError::Invalid {
                key: "mpc.solver.hessian".into(),
                value: "exact".into(),
                range: "gauss_newton (the exact Hessian is an offline reference: it allocates per solve)",
            });
        }
        let v = self.period_s;
        check("period_s", v, (0.0..=1.0).contains(&v), "in [0, 1] s")?;
        let n = self.valid_for_steps;
        let valid_for = f64::from(n) * self.mpc.dt;
        check(
            "valid_for_steps",
            f64::from(n),
            (1..=100).contains(&n) && valid_for <= 60.0,
            "in 1..=100, with valid_for_steps * mpc.dt <= 60 s",
        )?;
        if let Some(v) = self.valid_for_s {
            // Shorter than the period between solves, every plan would expire before the next one came.
            check(
                "valid_for_s",
                v,
                v > 0.0 && v <= 60.0 && v > self.period_s,
                "in (0, 60] s and longer than period_s",
            )?;
        }
        for (i, &v) in self.rotational_mass.iter().enumerate() {
            check(
                format!("rotational_mass[{i}]"),
                v,
                v > 0.0 && v <= 100.0,
                "in (0, 100] kg m^2",
            )?;
        }
        for (i, &v) in self.rotational_damping.iter().enumerate() {
            check(
                format!("rotational_damping[{i}]"),
                v,
                (0.0..=1e4).contains(&v),
                "in [0, 1e4] N m s/rad",
            )?;
        }
        let v = self.initial_mass;
        check("initial_mass", v, v > 0.0 && v <= 1000.0, "in (0, 1000] kg")?;
        let v = self.initial_damping;
        check("initial_damping", v, v > 0.0 && v <= 1e5, "in (0, 1e5] N s/m")?;
        let v = self.max_lookahead_s;
        check("max_lookahead_s", v, (0.0..=1.0).contains(&v), "in [0, 1] s")?;
        let v = self.initial_latency_s;
        check(
            "initial_latency_s",
            v,
            v >= 0.0 && v <= self.max_lookahead_s,
            "in [0, max_lookahead_s] s",
        )?;
        let n = self.latency_window;
        check(
            "latency_window",
            n as f64,
            (1..=crate::predict::MAX_LATENCY_WINDOW).contains(&n),
            "in 1..=64",
        )?;
        let v = self.extra_latency_s;
        check("extra_latency_s", v, (0.0..=0.5).contains(&v), "in [0, 0.5] s")?;
        let v = self.prediction_substep_s;
        check(
            "prediction_substep_s",
            v,
            (1e-5..=0.1).contains(&v),
            "in [1e-5, 0.1] s",
        )?;
        let v = self.max_wrench_age_s;
        check("max_wrench_age_s", v, v > 0.0 && v <= 10.0, "in (0, 10] s")?;
        let v = self.max_driver_status_age_s;
        check("max_driver_status_age_s", v, v > 0.0 && v <= 10.0, "in (0, 10] s")?;
        let v = self.max_belief_age_s;
        check("max_belief_age_s", v, v > 0.0 && v <= 60.0, "in (0, 60] s")?;
        let v = self.clock_reset_s;
        check("clock_reset_s", v, v > 0.0 && v <= 10.0, "in (0, 10] s")?;
        let v = self.max_clock_jump_s;
        check("max_clock_jump_s", v, v > 0.0 && v <= 60.0, "in (0, 60] s")?;
        let n = self.clock_confirm_states;
        check(
            "clock_confirm_states",
            f64::from(n),
            (1..=1000).contains(&n),
            "in 1..=1000",
        )?;
        Ok(())
    }

    /// Everything a plan of this configuration may ask of the driver, for
    /// [`comanip_driver::check_envelope`]: the planner's bounds must lie within the driver's envelope.
    pub fn envelope(&self) -> comanip_driver::PlannerEnvelope {
        let b = &self.mpc.bounds;
        comanip_driver::PlannerEnvelope {
            mass_kg: [b.mass_min, b.mass_max],
            damping_ns_per_m: [b.damping_min, b.damping_max],
            rotational_mass_kg_m2: self.rotational_mass,
            rotational_damping_nms_per_rad: self.rotational_damping,
            max_force_reference_n: b.force_reference.iter().copied().fold(0.0, f64::max),
            valid_for_s: self.valid_for(),
            steps: self.mpc.horizon,
            max_lookahead_s: self.max_lookahead_s,
        }
    }

    /// Checks this configuration against a driver's: every plan it can make must lie within the driver's
    /// envelope (neither refused nor clipped). `comanip run planner driver` and the demo call it.
    pub fn check_driver(&self, driver: &comanip_driver::Config) -> Result<(), comanip_driver::EnvelopeError> {
        comanip_driver::check_envelope(driver, &self.envelope())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_file_equals_the_defaults() {
        let text = include_str!("../planner.toml");
        assert_eq!(Config::from_toml_str(text).unwrap(), Config::default());
    }

    #[test]
    fn out_of_range_names_the_key() {
        let e = Config::from_toml_str("period_s = -1.0").unwrap_err();
        assert_eq!(e.to_string(), "planner.period_s = -1: must be in [0, 1] s");
        let e = Config::from_toml_str("rotational_mass = [1.0, 0.0, 1.0]").unwrap_err();
        assert!(e.to_string().contains("rotational_mass[1]"), "{e}");
        let e = Config::from_toml_str("initial_latency_s = 0.5").unwrap_err();
        assert!(e.to_string().contains("initial_latency_s"), "{e}");
        let e = Config::from_toml_str("[mpc]\nhorizon = 0").unwrap_err();
        assert!(e.to_string().contains("horizon"), "{e}");
        let e = Config::from_toml_str("[mpc]\ndim = 6").unwrap_err();
        assert!(e.to_string().contains("mpc.dim"), "{e}");
        let e = Config::from_toml_str("valid_for_s = 0.0").unwrap_err();
        assert_eq!(
            e.to_string(),
            "planner.valid_for_s = 0: must be in (0, 60] s and longer than period_s"
        );
        let e = Config::from_toml_str("period_s = 0.05\nvalid_for_s = 0.04").unwrap_err();
        assert!(e.to_string().contains("valid_for_s"), "{e}");
        let e = Config::from_toml_str("[mpc.solver]\nhessian = \"exact\"").unwrap_err();
        assert!(e.to_string().contains("mpc.solver.hessian"), "{e}");
    }

    #[test]
    fn the_default_planner_lies_within_the_default_driver() {
        let planner = Config::default();
        let mut driver = comanip_driver::Config::default();
        assert_eq!(planner.check_driver(&driver), Ok(()));
        driver.bounds.mass_kg = [8.0, 50.0];
        let e = planner.check_driver(&driver).unwrap_err();
        assert_eq!(e.driver_key, "bounds.mass_kg");
        let planner = Config {
            valid_for_s: Some(3.0),
            ..Config::default()
        };
        let e = planner
            .check_driver(&comanip_driver::Config::default())
            .unwrap_err();
        assert_eq!(e.driver_key, "plan.max_valid_for_s");
    }

    #[test]
    fn valid_for_s_replaces_the_steps() {
        let c = Config::from_toml_str("valid_for_steps = 2").unwrap();
        assert!((c.valid_for() - 2.0 * c.mpc.dt).abs() < 1e-12);
        let c = Config::from_toml_str("valid_for_steps = 2\nvalid_for_s = 0.035").unwrap();
        assert_eq!(c.valid_for(), 0.035);
    }

    #[test]
    fn mpc_keys_are_read() {
        let c = Config::from_toml_str(
            "[mpc]\nhorizon = 7\ndt = 0.095\n[mpc.solver]\nmode = \"real_time_iteration\"",
        )
        .unwrap();
        assert_eq!(c.mpc.horizon, 7);
        assert_eq!(c.mpc.dt, 0.095);
        assert_eq!(c.mpc.solver.mode, comanip_mpc::SolveMode::RealTimeIteration);
        assert!(Config::from_toml_str("[mpc]\nhorizn = 7").is_err());
        let c = Config::from_toml_str(
            "[mpc.costs]\nforce_reference_target_n = [0.0, 0.0, 15.0]\n\
             force_reference_target_weight = [0.0, 0.0, 0.1]",
        )
        .unwrap();
        assert_eq!(c.mpc.costs.force_reference_target_n, [0.0, 0.0, 15.0]);
        assert_eq!(c.mpc.costs.force_reference_target_weight, [0.0, 0.0, 0.1]);
        let e = Config::from_toml_str("[mpc.costs]\nforce_reference_target_weight = [0.0, 0.0, -1.0]")
            .unwrap_err();
        assert!(
            e.to_string().contains("costs.force_reference_target_weight[2]"),
            "{e}"
        );
    }

    /// `[mpc] predictive_variance = true` reaches the GP model the service's planner plans on (built as the
    /// node builds it): with the impedance held (zero rate limits) the first predicted step's velocity variance
    /// is `b^2 Sigma_f(x_0)`, so it grows by the predictive-to-latent variance ratio at the start.
    #[test]
    fn predictive_variance_from_toml_reaches_the_planner() {
        use comanip_models::{ForceModel, ForcePrediction};
        use comanip_mpc::{Planner, PlannerInput, PlannerModel};
        let set = comanip_mpc::builtin_gp_models().unwrap();
        let x0 = [0.46, 0.004, -0.30];
        let held = "[mpc.bounds]\nmass_rate = 0.0\ndamping_rate = 0.0\n";
        let first_step_variance = |toml: &str| -> [f64; 3] {
            let config = Config::from_toml_str(toml).unwrap();
            let mut planner = Planner::new(PlannerModel::Gp(set.clone()), config.mpc.clone()).unwrap();
            let plan = planner
                .solve(&PlannerInput {
                    pose: &x0,
                    velocity: &[0.02, 0.0, -0.05],
                    belief: &[0.5, 0.5],
                    mass: &[10.0; 3],
                    damping: &[800.0; 3],
                })
                .unwrap();
            [0, 1, 2].map(|i| plan.predicted_state(0, 1).covariance[i].vel)
        };
        let latent = first_step_variance(held);
        let predictive = first_step_variance(&format!("[mpc]\npredictive_variance = true\n{held}"));
        let mut lat = ForcePrediction::zeros(3, 3);
        let mut pred = ForcePrediction::zeros(3, 3);
        set.modes()[0].predict_into(&x0, &mut lat);
        set.with_predictive_variance(true).modes()[0].predict_into(&x0, &mut pred);
        for i in 0..3 {
            let want = pred.variance[i] / lat.variance[i];
            let got = predictive[i] / latent[i];
            assert!(want > 1.01, "axis {i}: x{want}");
            assert!(
                (got / want - 1.0).abs() < 1e-6,
                "axis {i}: planner x{got}, model x{want}"
            );
        }
    }
}
