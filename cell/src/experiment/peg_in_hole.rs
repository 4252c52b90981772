//! `peg-in-hole` (paper section 6.4, Fig. 12): two holes, one GP per hole; the person heads for one, changes
//! their mind and inserts the peg into the other. The belief over the goals (eq. 12) must follow every switch,
//! and the planner, on models taught and fitted in the trial, must let the peg go in.

use std::path::Path;

use comanip_sim::{AlignConfig, EnvironmentConfig, Scenario};

use super::plot::{Line, Panel, draw};
use super::stats::{grid, mean_band};
use super::{
    Aggregate, Check, Condition, Definition, DemoPerson, Effect, ExperimentError, Figure, FigureInput,
    Metric, PaperValue, ScenarioMode, Table, TeachPlan, TrialData, Variant,
};

const MODES: &str = "modes";
const INSERTED: &str = "inserted_share";
const FOLLOWED: &str = "belief_followed_share";
/// Belief level that counts as "found" (the paper's Fig. 12(b) and the demo summary use 0.9).
const FOUND: f64 = 0.9;
/// The peg counts as inserted when its lower end is this far below the plate's top inside a hole, m.
const INSERT_DEPTH_M: f64 = 0.005;

pub(crate) fn definition() -> Result<Definition, ExperimentError> {
    Ok(Definition {
        name: "peg-in-hole",
        title: "dual peg-in-hole (paper section 6.4, Fig. 12)",
        description: "Each trial the person demonstrates each hole 3 times (the start varied, their force, push and \
                      path varying as a person's do), one GP per hole is fitted with a hinge mean on z, and the cell \
                      runs on that model: the person heads for the left hole, switches to the right one at 4 s and \
                      inserts the peg there. The paper shows one run; here 5 seeded trials, each taught afresh.",
        default_trials: 5,
        conditions: vec![Condition::from_toml(
            MODES,
            "the GP-MPC over both goals, weighted by the belief (eq. 13 with N = 2, the discrete-modes feature)",
            "experiments/peg-in-hole/modes.toml",
            include_str!("../../../experiments/peg-in-hole/modes.toml"),
        )?],
        variants: vec![aligning(Variant::builtin(
            "plate",
            "plate with two holes 16 cm apart, left then right at 4 s (`peg-in-hole`), the person aligning the \
             peg over the hole before pushing it in",
            "peg-in-hole",
        )?)],
        scenario_mode: ScenarioMode::Replace,
        classify: None,
        teach: TeachPlan {
            // A person's demonstrations, as in the other experiments, and length scales of at least 2 cm (about
            // the hole's width, so a fit can still tell the hole from the plate around it): clean, repeatable
            // demonstrations otherwise fit millimetre length scales in z, off which every other path is unknown.
            length_scale_min: 0.02,
            person: DemoPerson::person_like(),
            ..TeachPlan::default()
        },
        // 30 s rather than the scenario's 20: on fitted models the way between the holes takes 8-15 s after the
        // switch at 4 s (the `time_to_insert_s` metric), and the person keeps at it until the peg is in.
        run_duration_s: Some(30.0),
        metrics: vec![
            Metric {
                key: INSERTED,
                description: "the peg's lower end ends at least 5 mm below the plate's top inside the final goal's \
                              hole",
                aggregate: Aggregate::Share,
                compute: inserted,
            },
            Metric {
                key: FOLLOWED,
                description: "the belief in the person's goal passed 0.9 in every stretch of one goal (the first \
                              and after each switch) before the stretch ended",
                aggregate: Aggregate::Share,
                compute: followed,
            },
            Metric {
                key: "belief_time_to_0_9_s",
                description: "seconds from each goal switch until the belief in the new goal first passes 0.9, \
                              mean over the switches (undefined if one never did)",
                aggregate: Aggregate::MeanSd,
                compute: time_to_found_after_switches,
            },
            Metric {
                key: "belief_time_to_0_9_first_goal_s",
                description: "seconds from the person's start until the belief in the first goal passes 0.9",
                aggregate: Aggregate::MeanSd,
                compute: time_to_found_first,
            },
            Metric {
                key: "true_goal_share",
                description: "share of the belief updates after the person starts in which the person's goal is \
                              the more probable (> 0.5)",
                aggregate: Aggregate::MeanSd,
                compute: true_goal_share,
            },
            Metric {
                key: "belief_flips",
                description: "times the belief in the person's goal fell below 0.5 after having passed 0.9 in the \
                              same stretch",
                aggregate: Aggregate::MeanSd,
                compute: flips,
            },
            Metric {
                key: "time_to_insert_s",
                description: "seconds from the last switch until the peg is first inserted (undefined if never)",
                aggregate: Aggregate::MeanSd,
                compute: time_to_insert,
            },
            Metric {
                key: "insertion_depth_m",
                description: "how far the peg's lower end ends below the plate's top, m (negative: above it)",
                aggregate: Aggregate::MeanSd,
                compute: insertion_depth,
            },
            Metric {
                key: "hole_offset_at_end_m",
                description: "horizontal distance of the peg's axis from the final goal's hole centre at the end, m \
                              (the peg enters within the hole's half width less the peg's radius)",
                aggregate: Aggregate::MeanSd,
                compute: hole_offset_at_end,
            },
            Metric {
                key: "damping_x_transit_ns_per_m",
                description: "mean damping rendered along x (the way between the holes) from the last switch until \
                              the peg is over the hole (within its half width), Ns/m",
                aggregate: Aggregate::MeanSd,
                compute: transit_damping,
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
                claim: "the peg goes in on at least 90 % of trials, on models taught and fitted in the trial",
                figures: &["fig12"],
                check: inserted_effect,
            },
            Effect {
                claim: "the belief follows every switch: in every trial the belief in the person's goal passes 0.9 \
                        after the start and after each switch",
                figures: &["fig12"],
                check: followed_effect,
            },
        ],
        figures: vec![Figure {
            id: "fig12",
            file: "fig12_peg_in_hole.png",
            caption: "Belief per goal, the person's force and the peg's position over time, mean and +-1 sd over \
                      trials (Fig. 12(b), (c))",
            draw: fig12,
        }],
        paper: vec![
            PaperValue {
                quantity: "belief follows the switch (Fig. 12(b))",
                condition: MODES,
                variant: "plate",
                metric: FOLLOWED,
                paper: "yes (one run shown)",
            },
            PaperValue {
                quantity: "peg inserted (Fig. 12(a), video)",
                condition: MODES,
                variant: "plate",
                metric: INSERTED,
                paper: "yes (one run shown)",
            },
        ],
        notes: Vec::new(),
    })
}

/// The plate's holes and the tool geometry a trial's metrics need.
struct Plate {
    top: f64,
    centers: Vec<[f64; 2]>,
    half_width: f64,
    /// Peg end below the flange: tip offset z minus the tip radius, m (negative).
    peg_end_z: f64,
    peg_end_xy: [f64; 2],
}

fn plate(s: &Scenario) -> Option<Plate> {
    match &s.environment {
        EnvironmentConfig::Holes {
            plate_top_m,
            centers_m,
            hole_half_width_m,
            ..
        } => Some(Plate {
            top: *plate_top_m,
            centers: centers_m.clone(),
            half_width: *hole_half_width_m,
            peg_end_z: s.tool.tip_offset_m[2] - s.tool.tip_radius_m,
            peg_end_xy: [s.tool.tip_offset_m[0], s.tool.tip_offset_m[1]],
        }),
        _ => None,
    }
}

/// The hole the goal `goal_index` of `s` leads to: the one nearest its last waypoint.
fn goal_hole(s: &Scenario, p: &Plate, goal_index: usize) -> Option<[f64; 2]> {
    let last = s.person.goals.get(goal_index)?.waypoints_m.last()?;
    p.centers
        .iter()
        .min_by(|a, b| {
            let da = (a[0] - last[0]).hypot(a[1] - last[1]);
            let db = (b[0] - last[0]).hypot(b[1] - last[1]);
            da.total_cmp(&db)
        })
        .copied()
}

impl Plate {
    /// Depth of the peg's end below the plate's top (negative above) and whether it is over `hole`.
    fn depth_over(&self, flange: [f64; 3], hole: [f64; 2]) -> (f64, bool) {
        let x = flange[0] + self.peg_end_xy[0] - hole[0];
        let y = flange[1] + self.peg_end_xy[1] - hole[1];
        let over = x.abs() < self.half_width && y.abs() < self.half_width;
        (self.top - (flange[2] + self.peg_end_z), over)
    }

    /// Horizontal distance of the peg's axis from `hole`'s centre, m.
    fn offset(&self, flange: [f64; 3], hole: [f64; 2]) -> f64 {
        let x = flange[0] + self.peg_end_xy[0] - hole[0];
        let y = flange[1] + self.peg_end_xy[1] - hole[1];
        x.hypot(y)
    }
}

/// A stretch of one goal: `(goal index, start s, end s)`, from the truth's goal index; the first starts at the
/// person's start.
pub(crate) fn segments(d: &TrialData) -> Vec<(usize, f64, f64)> {
    let start = d.scenario.as_ref().map_or(0.0, |s| s.person.start_s);
    let mut out: Vec<(usize, f64, f64)> = Vec::new();
    for s in &d.truth {
        let g = s.goal_index as usize;
        match out.last_mut() {
            Some(last) if last.0 == g => last.2 = s.t_s,
            _ => out.push((g, if out.is_empty() { start.max(s.t_s) } else { s.t_s }, s.t_s)),
        }
    }
    out
}

/// The belief's index of goal `goal_index` (by name; the model's modes are the goals' names).
fn mode_of(d: &TrialData, goal_index: usize) -> Option<usize> {
    let name = &d.scenario.as_ref()?.person.goals.get(goal_index)?.name;
    d.modes.iter().position(|m| m == name)
}

/// Seconds from `start` until the belief in `mode` first reaches [`FOUND`] before `end`.
pub(crate) fn time_to_found(belief: &[(f64, f64)], start: f64, end: f64) -> Option<f64> {
    belief
        .iter()
        .find(|(t, p)| *t >= start && *t <= end && *p >= FOUND)
        .map(|(t, _)| t - start)
}

/// Belief in `mode` over time.
fn belief_of(d: &TrialData, mode: usize) -> Vec<(f64, f64)> {
    d.belief
        .iter()
        .filter_map(|b| b.probabilities.get(mode).map(|p| (b.t_s, *p)))
        .collect()
}

/// Per stretch: the time to [`FOUND`] (None: never).
fn times_to_found(d: &TrialData) -> Option<Vec<Option<f64>>> {
    let segs = segments(d);
    if segs.is_empty() || d.belief.is_empty() {
        return None;
    }
    segs.iter()
        .map(|(g, a, b)| Some(time_to_found(&belief_of(d, mode_of(d, *g)?), *a, *b)))
        .collect()
}

fn followed(d: &TrialData) -> Option<f64> {
    let t = times_to_found(d)?;
    Some(if t.iter().all(Option::is_some) { 1.0 } else { 0.0 })
}

fn time_to_found_first(d: &TrialData) -> Option<f64> {
    times_to_found(d)?.first().copied().flatten()
}

fn time_to_found_after_switches(d: &TrialData) -> Option<f64> {
    let t = times_to_found(d)?;
    let after: Vec<f64> = t.iter().skip(1).copied().collect::<Option<Vec<f64>>>()?;
    (!after.is_empty()).then(|| after.iter().sum::<f64>() / after.len() as f64)
}

/// Share of belief samples in `[start, end]` of each stretch whose belief in the stretch's goal is > 0.5.
fn true_goal_share(d: &TrialData) -> Option<f64> {
    let (mut on, mut n) = (0usize, 0usize);
    for (g, a, b) in segments(d) {
        let mode = mode_of(d, g)?;
        for (t, p) in belief_of(d, mode) {
            if t >= a && t <= b {
                n += 1;
                on += usize::from(p > 0.5);
            }
        }
    }
    (n > 0).then(|| on as f64 / n as f64)
}

/// Drops of the belief in the stretch's goal below 0.5 after it passed [`FOUND`] in that stretch.
pub(crate) fn count_flips(belief: &[(f64, f64)], start: f64, end: f64) -> usize {
    let (mut found, mut flips) = (false, 0);
    for (_, p) in belief.iter().filter(|(t, _)| *t >= start && *t <= end) {
        if *p >= FOUND {
            found = true;
        } else if found && *p < 0.5 {
            flips += 1;
            found = false;
        }
    }
    flips
}

fn flips(d: &TrialData) -> Option<f64> {
    let mut n = 0;
    for (g, a, b) in segments(d) {
        n += count_flips(&belief_of(d, mode_of(d, g)?), a, b);
    }
    Some(n as f64)
}

/// The final goal's hole and the plate.
fn final_hole(d: &TrialData) -> Option<(Plate, [f64; 2], f64)> {
    let s = d.scenario.as_ref()?;
    let p = plate(s)?;
    let (g, start, _) = *segments(d).last()?;
    let hole = goal_hole(s, &p, g)?;
    Some((p, hole, start))
}

fn insertion_depth(d: &TrialData) -> Option<f64> {
    let (p, hole, _) = final_hole(d)?;
    let end = d.states.last()?;
    let (depth, over) = p.depth_over(end.position, hole);
    // Beside the hole the peg cannot be below the top; report the height above it.
    Some(if over { depth } else { depth.min(0.0) })
}

/// The person of the experiment's runs and demonstrations aligns the peg over the hole before pushing it in,
/// as a person inserting a peg with 2 mm of clearance does: down only within 1.5 mm of the hole's axis, a stiffer
/// arm across the insertion (1500 N/m against the pull's 400) and at least 4 N towards the hole until it is over
/// it. Without it the person pushed down while still up to 1 cm off (the pull's waypoint tolerance) and the peg
/// stood on the plate beside the hole. `comanip demo` keeps the scenario's person, who does not align.
fn aligning(mut plate: Variant) -> Variant {
    plate.scenario.person.align = Some(AlignConfig {
        tolerance_m: 0.0015,
        stiffness_n_per_m: Some(1500.0),
        min_force_n: 4.0,
    });
    plate
}

fn hole_offset_at_end(d: &TrialData) -> Option<f64> {
    let (p, hole, _) = final_hole(d)?;
    let end = d.states.last()?;
    Some(p.offset(end.position, hole))
}

fn inserted(d: &TrialData) -> Option<f64> {
    let (p, hole, _) = final_hole(d)?;
    let end = d.states.last()?;
    let (depth, over) = p.depth_over(end.position, hole);
    Some(if over && depth >= INSERT_DEPTH_M { 1.0 } else { 0.0 })
}

fn time_to_insert(d: &TrialData) -> Option<f64> {
    let (p, hole, start) = final_hole(d)?;
    d.states
        .iter()
        .filter(|s| s.t_s >= start)
        .find(|s| {
            let (depth, over) = p.depth_over(s.position, hole);
            over && depth >= INSERT_DEPTH_M
        })
        .map(|s| s.t_s - start)
}

fn transit_damping(d: &TrialData) -> Option<f64> {
    let (p, hole, start) = final_hole(d)?;
    let arrive = d
        .states
        .iter()
        .filter(|s| s.t_s >= start)
        .find(|s| p.depth_over(s.position, hole).1)
        .map_or(d.end_s(), |s| s.t_s);
    let values: Vec<f64> = d
        .driver
        .iter()
        .filter(|s| s.t_s >= start && s.t_s <= arrive && s.mpc)
        .map(|s| s.damping[0])
        .collect();
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

fn inserted_effect(t: &Table) -> Check {
    let mut rows = Vec::new();
    let mut holds = true;
    for v in t.variants() {
        let Some(share) = t.mean(MODES, &v, INSERTED) else {
            return Check::new(false, format!("not measured: {MODES} on {v}"));
        };
        let depth = t.mean(MODES, &v, "insertion_depth_m");
        let time = t.mean(MODES, &v, "time_to_insert_s");
        holds &= share >= 0.9;
        rows.push(format!(
            "{v}: inserted in {:.0} % of trials (depth at the end {}, {} after the switch)",
            share * 100.0,
            depth.map_or("-".into(), |d| format!("{:.1} mm", d * 1e3)),
            time.map_or("-".into(), |t| format!("in after {t:.1} s")),
        ));
    }
    if rows.is_empty() {
        return Check::new(false, "not measured: no trial finished");
    }
    Check::new(holds, rows.join("; "))
}

fn followed_effect(t: &Table) -> Check {
    let mut rows = Vec::new();
    let mut holds = true;
    for v in t.variants() {
        let Some(share) = t.mean(MODES, &v, FOLLOWED) else {
            return Check::new(false, format!("not measured: {MODES} on {v}"));
        };
        holds &= share >= 1.0;
        let fmt = |k: &str| t.mean(MODES, &v, k).map_or("-".into(), |x| format!("{x:.2}"));
        rows.push(format!(
            "{v}: followed in {:.0} % of trials; to 0.9 after the start {} s, after the switch {} s; on the true \
             goal {} of the time, {} flips per trial",
            share * 100.0,
            fmt("belief_time_to_0_9_first_goal_s"),
            fmt("belief_time_to_0_9_s"),
            fmt("true_goal_share"),
            fmt("belief_flips"),
        ));
    }
    if rows.is_empty() {
        return Check::new(false, "not measured: no trial finished");
    }
    Check::new(holds, rows.join("; "))
}

fn fig12(input: &FigureInput<'_>, path: &Path) -> Result<(), ExperimentError> {
    let mut panels = Vec::new();
    for v in input.variants {
        let trials = input.trials_of(MODES, &v.name);
        if trials.is_empty() {
            continue;
        }
        let end = trials.iter().map(|t| t.data.end_s()).fold(0.0, f64::max);
        let g = grid(0.0, end, 0.02);
        let modes = trials[0].data.modes.clone();
        let belief = modes
            .iter()
            .enumerate()
            .map(|(m, name)| Line {
                label: format!("P({name})"),
                colour: m,
                dashed: false,
                points: mean_band(
                    &trials.iter().map(|t| belief_of(&t.data, m)).collect::<Vec<_>>(),
                    &g,
                ),
            })
            .collect();
        let series = |f: &dyn Fn(&TrialData) -> Vec<(f64, f64)>| -> Vec<(f64, f64, f64)> {
            mean_band(&trials.iter().map(|t| f(&t.data)).collect::<Vec<_>>(), &g)
        };
        let force = ["x", "y", "z"]
            .iter()
            .enumerate()
            .map(|(k, axis)| Line {
                label: format!("person f{axis}"),
                colour: k,
                dashed: false,
                points: series(&|d| {
                    d.truth
                        .iter()
                        .step_by(10)
                        .map(|s| (s.t_s, s.human_force[k]))
                        .collect()
                }),
            })
            .collect();
        let position = [(0, "flange x"), (2, "flange z")]
            .iter()
            .map(|(k, label)| Line {
                label: (*label).to_owned(),
                colour: *k,
                dashed: false,
                points: series(&|d| {
                    d.states
                        .iter()
                        .step_by(10)
                        .map(|s| (s.t_s, s.position[*k]))
                        .collect()
                }),
            })
            .collect();
        let mut references = Vec::new();
        if let Some(p) = plate(&v.scenario) {
            for (i, c) in p.centers.iter().enumerate() {
                references.push((c[0], format!("hole {i} x")));
            }
            references.push((
                p.top - p.peg_end_z - INSERT_DEPTH_M,
                "inserted below (flange z)".to_owned(),
            ));
        }
        panels.push(Panel {
            title: format!("{}: belief (eq. 12)", v.name),
            x_desc: "time (s)".into(),
            y_desc: "probability".into(),
            lines: belief,
            references: Vec::new(),
            y_range: Some((-0.05, 1.05)),
            x_range: None,
        });
        panels.push(Panel {
            title: format!("{}: the person's force", v.name),
            x_desc: "time (s)".into(),
            y_desc: "force (N)".into(),
            lines: force,
            references: Vec::new(),
            y_range: None,
            x_range: None,
        });
        panels.push(Panel {
            title: format!("{}: peg position", v.name),
            x_desc: "time (s)".into(),
            y_desc: "position (m)".into(),
            lines: position,
            references,
            y_range: None,
            x_range: None,
        });
    }
    let rows = panels.len();
    draw(
        path,
        "Dual peg-in-hole (Fig. 12)",
        (1200, 320 * rows.max(1) as u32),
        rows,
        1,
        &panels,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_to_found_and_flips_on_a_belief_series() {
        let b: Vec<(f64, f64)> = [
            (0.0, 0.5),
            (1.0, 0.7),
            (1.5, 0.95),
            (2.0, 0.4),
            (2.5, 0.92),
            (3.0, 0.99),
        ]
        .into_iter()
        .collect();
        assert_eq!(time_to_found(&b, 0.5, 3.0), Some(1.0));
        assert_eq!(time_to_found(&b, 0.5, 1.2), None);
        assert_eq!(count_flips(&b, 0.0, 3.0), 1);
        assert_eq!(count_flips(&b, 2.1, 3.0), 0);
    }
}
