//! `rail` (paper section 6.2, Fig. 9): the person demonstrates placing the tool into a rail whose mounting (x, z)
//! is repeatable while the goal along it (y) varies; validation runs from other starts show the rendered
//! damping along y kept low against x and z near the rail.

use std::path::Path;

use comanip_sim::{EnvironmentConfig, Scenario};

use super::plot::{Line, Panel, draw};
use super::stats::{grid, mean_band};
use super::{
    Aggregate, Check, Condition, Definition, DemoPerson, Effect, ExperimentError, Figure, FigureInput,
    Metric, PaperValue, ScenarioMode, Table, TeachPlan, TrialData, Variant,
};

const VARIANCE: &str = "model-variance";
const CONTROL: &str = "no-variance";
/// The tool counts as near the rail when its tip is within this height above the rail's walls, m.
const NEAR_M: f64 = 0.03;
const AXES: [&str; 3] = ["x", "y", "z"];

pub(crate) fn definition() -> Result<Definition, ExperimentError> {
    Ok(Definition {
        name: "rail",
        title: "rail assembly (paper section 6.2, Fig. 9)",
        description: "Each trial, the person demonstrates the rail placement 3 times, the goal along the rail (y) \
                      drawn anew each time (+-8 cm) and the start varied; one GP is fitted; the validation run \
                      starts elsewhere (the run's own seed) with the goal drawn again. As in the paper, three \
                      validation trials.",
        default_trials: 3,
        conditions: vec![
            Condition::from_toml(
                VARIANCE,
                "trajectory-covariance and GP force-variance costs on (the paper's model-variance feature)",
                "experiments/rail/model-variance.toml",
                include_str!("../../../experiments/rail/model-variance.toml"),
            )?,
            Condition::from_toml(
                CONTROL,
                "the control: covariance and force-variance costs off",
                "experiments/rail/no-variance.toml",
                include_str!("../../../experiments/rail/no-variance.toml"),
            )?,
        ],
        variants: vec![Variant::builtin(
            "rail",
            "U-rail along y at z = 0.30 m, goal along the rail +-8 cm (`rail`)",
            "rail",
        )?],
        scenario_mode: ScenarioMode::Replace,
        classify: None,
        teach: TeachPlan {
            duration_s: 10.0,
            // As in contact: a person's demonstrations (force noise, their own impedance, push and speed) and
            // length scales of at least 5 cm, so the goal's variation along the rail shows as GP variance in y.
            length_scale_min: 0.05,
            person: DemoPerson::person_like(),
            ..TeachPlan::default()
        },
        run_duration_s: None,
        metrics: vec![
            Metric {
                key: "damping_x_ns_per_m",
                description: "mean damping rendered along x near the rail (tip within 3 cm above its walls), Ns/m",
                aggregate: Aggregate::MeanSd,
                compute: |d| near_rail_mean(d, |s| s.damping[0]),
            },
            Metric {
                key: "damping_y_ns_per_m",
                description: "mean damping rendered along y (the rail) near the rail, Ns/m",
                aggregate: Aggregate::MeanSd,
                compute: |d| near_rail_mean(d, |s| s.damping[1]),
            },
            Metric {
                key: "damping_z_ns_per_m",
                description: "mean damping rendered along z near the rail, Ns/m",
                aggregate: Aggregate::MeanSd,
                compute: |d| near_rail_mean(d, |s| s.damping[2]),
            },
            Metric {
                key: "mass_x_kg",
                description: "mean mass rendered along x near the rail, kg",
                aggregate: Aggregate::MeanSd,
                compute: |d| near_rail_mean(d, |s| s.mass[0]),
            },
            Metric {
                key: "mass_y_kg",
                description: "mean mass rendered along y near the rail, kg",
                aggregate: Aggregate::MeanSd,
                compute: |d| near_rail_mean(d, |s| s.mass[1]),
            },
            Metric {
                key: "mass_z_kg",
                description: "mean mass rendered along z near the rail, kg",
                aggregate: Aggregate::MeanSd,
                compute: |d| near_rail_mean(d, |s| s.mass[2]),
            },
            Metric {
                key: "damping_y_over_xz",
                description: "damping along y over the smaller of x and z, near the rail (trial means)",
                aggregate: Aggregate::MeanSd,
                compute: damping_ratio,
            },
            Metric {
                key: "completed",
                description: "the tip ends in the slot (between the walls, below their top, within the rail's length)",
                aggregate: Aggregate::Share,
                compute: completed,
            },
            Metric {
                key: "mpc_rate_hz",
                description: "plans per simulated second",
                aggregate: Aggregate::MeanSd,
                compute: |d| {
                    let span = d.end_s() - d.truth.first()?.t_s;
                    (span > 0.0).then(|| d.plans.len() as f64 / span)
                },
            },
        ],
        effects: vec![
            Effect {
                claim: "with the model-variance terms, the damping along the rail (y) is clearly lower than along \
                        the repeatable axes (x, z) near the rail: y below half of the smaller of x and z",
                figures: &["fig9"],
                check: anisotropy_effect,
            },
            Effect {
                claim: "the anisotropy comes from the model-variance terms: without them the damping along y is \
                        not clearly lower (its ratio to x, z at least twice that with them)",
                figures: &["fig9"],
                check: mechanism_effect,
            },
            Effect {
                claim: "the task completes: the tip ends in the slot in every model-variance trial",
                figures: &["fig9"],
                check: completion_effect,
            },
        ],
        figures: vec![Figure {
            id: "fig9",
            file: "fig9_rail_impedance.png",
            caption: "Rendered damping and mass per axis and the tip's height above the rail floor over time, mean \
                      and +-1 sd over the validation trials, one column per condition (Fig. 9)",
            draw: fig9,
        }],
        paper: vec![
            PaperValue {
                quantity: "damping along the varying DOF (Fig. 9)",
                condition: VARIANCE,
                variant: "rail",
                metric: "damping_y_ns_per_m",
                paper: "consistently lower than the repeatable DOF",
            },
            PaperValue {
                quantity: "damping along a repeatable DOF (Fig. 9)",
                condition: VARIANCE,
                variant: "rail",
                metric: "damping_x_ns_per_m",
                paper: "increased substantially near the rail",
            },
            PaperValue {
                quantity: "damping along a repeatable DOF (Fig. 9)",
                condition: VARIANCE,
                variant: "rail",
                metric: "damping_z_ns_per_m",
                paper: "increased substantially near the rail",
            },
        ],
        notes: Vec::new(),
    })
}

struct Rail {
    x: f64,
    y: f64,
    floor_z: f64,
    half_width: f64,
    wall_h: f64,
    half_length: f64,
    tip_offset: [f64; 3],
    tip_radius: f64,
}

fn rail(s: &Scenario) -> Option<Rail> {
    match &s.environment {
        EnvironmentConfig::Rail {
            floor_center_m,
            length_m,
            slot_width_m,
            wall_height_m,
            ..
        } => Some(Rail {
            x: floor_center_m[0],
            y: floor_center_m[1],
            floor_z: floor_center_m[2],
            half_width: slot_width_m / 2.0,
            wall_h: *wall_height_m,
            half_length: length_m / 2.0,
            tip_offset: s.tool.tip_offset_m,
            tip_radius: s.tool.tip_radius_m,
        }),
        _ => None,
    }
}

impl Rail {
    /// The tip's lowest point, from the flange position (tool upright).
    fn tip_bottom(&self, flange: [f64; 3]) -> [f64; 3] {
        [
            flange[0] + self.tip_offset[0],
            flange[1] + self.tip_offset[1],
            flange[2] + self.tip_offset[2] - self.tip_radius,
        ]
    }

    fn near(&self, flange: [f64; 3]) -> bool {
        self.tip_bottom(flange)[2] <= self.floor_z + self.wall_h + NEAR_M
    }

    fn in_slot(&self, flange: [f64; 3]) -> bool {
        let t = self.tip_bottom(flange);
        (t[0] - self.x).abs() < self.half_width
            && t[2] < self.floor_z + self.wall_h
            && (t[1] - self.y).abs() < self.half_length
    }
}

/// Mean of `f` over the driver's reports in MPC mode while the tool is near the rail.
fn near_rail_mean(d: &TrialData, f: fn(&super::DriverSample) -> f64) -> Option<f64> {
    let r = rail(d.scenario.as_ref()?)?;
    let values: Vec<f64> = d
        .driver
        .iter()
        .filter(|s| s.mpc && d.state_at(s.t_s).is_some_and(|st| r.near(st.position)))
        .map(f)
        .collect();
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

fn damping_ratio(d: &TrialData) -> Option<f64> {
    let x = near_rail_mean(d, |s| s.damping[0])?;
    let y = near_rail_mean(d, |s| s.damping[1])?;
    let z = near_rail_mean(d, |s| s.damping[2])?;
    Some(y / x.min(z))
}

fn completed(d: &TrialData) -> Option<f64> {
    let r = rail(d.scenario.as_ref()?)?;
    let end = d.states.last()?;
    Some(if r.in_slot(end.position) { 1.0 } else { 0.0 })
}

fn anisotropy_effect(t: &Table) -> Check {
    let v = "rail";
    let (Some(x), Some(y), Some(z)) = (
        t.mean(VARIANCE, v, "damping_x_ns_per_m"),
        t.mean(VARIANCE, v, "damping_y_ns_per_m"),
        t.mean(VARIANCE, v, "damping_z_ns_per_m"),
    ) else {
        return Check::new(false, "not measured: model-variance near the rail");
    };
    Check::new(
        y < 0.5 * x.min(z),
        format!("near the rail, damping x {x:.0}, y {y:.0}, z {z:.0} Ns/m"),
    )
}

fn mechanism_effect(t: &Table) -> Check {
    let (Some(with), Some(without)) = (
        t.mean(VARIANCE, "rail", "damping_y_over_xz"),
        t.mean(CONTROL, "rail", "damping_y_over_xz"),
    ) else {
        return Check::new(false, "not measured: both conditions near the rail");
    };
    Check::new(
        without >= 2.0 * with,
        format!("damping y / min(x, z) near the rail: {VARIANCE} {with:.2}, {CONTROL} {without:.2}"),
    )
}

fn completion_effect(t: &Table) -> Check {
    match t.mean(VARIANCE, "rail", "completed") {
        Some(c) => Check::new(
            c >= 1.0,
            format!("tip in the slot at the end in {:.0} % of trials", c * 100.0),
        ),
        None => Check::new(false, "not measured"),
    }
}

fn fig9(input: &FigureInput<'_>, path: &Path) -> Result<(), ExperimentError> {
    let Some(variant) = input.variants.first() else {
        return Ok(());
    };
    let geometry = rail(&variant.scenario);
    let mut rows: [Vec<Panel>; 3] = [Vec::new(), Vec::new(), Vec::new()];
    for c in input.conditions {
        let trials = input.trials_of(c.name, &variant.name);
        let end = trials.iter().map(|t| t.data.end_s()).fold(0.0, f64::max);
        let g = grid(0.0, end, 0.02);
        let band = |f: &dyn Fn(&TrialData) -> Vec<(f64, f64)>| {
            let series: Vec<Vec<(f64, f64)>> = trials.iter().map(|t| f(&t.data)).collect();
            mean_band(&series, &g)
        };
        let mut damping = Vec::new();
        let mut mass = Vec::new();
        for (a, name) in AXES.iter().enumerate() {
            damping.push(Line {
                label: format!("D{name}"),
                colour: a,
                dashed: a == 1,
                points: band(&|d| {
                    d.driver
                        .iter()
                        .filter(|s| s.mpc)
                        .map(|s| (s.t_s, s.damping[a]))
                        .collect()
                }),
            });
            mass.push(Line {
                label: format!("M{name}"),
                colour: a,
                dashed: a == 1,
                points: band(&|d| {
                    d.driver
                        .iter()
                        .filter(|s| s.mpc)
                        .map(|s| (s.t_s, s.mass[a]))
                        .collect()
                }),
            });
        }
        let height = geometry.as_ref().map_or_else(Vec::new, |r| {
            vec![Line {
                label: "tip above the rail floor".into(),
                colour: 4,
                dashed: false,
                points: band(&|d| {
                    d.states
                        .iter()
                        .step_by(10)
                        .map(|s| (s.t_s, r.tip_bottom(s.position)[2] - r.floor_z))
                        .collect()
                }),
            }]
        });
        let n = trials.len();
        rows[0].push(Panel {
            title: format!("{}: damping (n = {n})", c.name),
            x_desc: "time (s)".into(),
            y_desc: "damping (Ns/m)".into(),
            lines: damping,
            ..Panel::default()
        });
        rows[1].push(Panel {
            title: format!("{}: mass", c.name),
            x_desc: "time (s)".into(),
            y_desc: "mass (kg)".into(),
            lines: mass,
            ..Panel::default()
        });
        rows[2].push(Panel {
            title: format!(
                "{}: tip height (rail walls at {:.2} m)",
                c.name,
                geometry.as_ref().map_or(0.0, |r| r.wall_h)
            ),
            x_desc: "time (s)".into(),
            y_desc: "height (m)".into(),
            lines: height,
            references: geometry.as_ref().map_or_else(Vec::new, |r| {
                vec![(r.wall_h + NEAR_M, "near the rail below".to_owned())]
            }),
            ..Panel::default()
        });
    }
    let cols = input.conditions.len().max(1);
    let panels: Vec<Panel> = rows.into_iter().flatten().collect();
    draw(
        path,
        "Rail: rendered impedance per axis, mean and +-1 sd over validation trials (paper Fig. 9)",
        (700 * cols as u32, 1100),
        3,
        cols,
        &panels,
    )
}
