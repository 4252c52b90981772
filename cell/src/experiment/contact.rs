//! `contact` (paper section 6.1, Fig. 7): the person pulls the tool from free space into contact and presses;
//! low-impedance MPC against the chance constraint (eq. 18) and the well-damped constraint (eq. 20), on a soft
//! surface, a surface whose height varies between trials, and a stiff one.

use std::path::Path;

use comanip_sim::{EnvironmentConfig, Scenario};

use super::plot::{Line, Panel, draw};
use super::stats::{grid, mean_band, rms};
use super::{
    Aggregate, Check, Condition, Definition, DemoPerson, Effect, ExperimentError, Figure, FigureInput,
    Metric, PaperValue, ScenarioMode, Table, TeachPlan, TrialData, Variant,
};

const LOW: &str = "low-impedance";
const CHANCE: &str = "chance";
const WELL: &str = "well-damped";
const PEAK: &str = "peak_contact_force_n";
const LOSSES: &str = "contact_losses";
const SOFTENED: &str = "softened_share";

/// Contact lost for at least this long after the first touch counts as a loss, s.
const LOSS_MIN_S: f64 = 0.005;
/// The moving average the force oscillation is taken against, s.
const OSCILLATION_WINDOW_S: f64 = 0.25;

pub(crate) fn definition() -> Result<Definition, ExperimentError> {
    Ok(Definition {
        name: "contact",
        title: "contact uncertainty and stiffness (paper section 6.1, Fig. 7)",
        description: "The person pulls the tool from 4 cm above a table into contact and presses about 15 N. Each \
                      trial the person demonstrates (3 times), the GPs are fitted with a hinge mean on z, and the \
                      three conditions run on that model. The paper used one model per contact condition and \
                      three trials; here every trial is taught afresh from its own seed.",
        default_trials: 3,
        conditions: vec![
            Condition::from_toml(
                LOW,
                "low-impedance MPC: mass and damping held at 5 kg and 500 Ns/m, no contact constraint",
                "experiments/contact/low-impedance.toml",
                include_str!("../../../experiments/contact/low-impedance.toml"),
            )?,
            Condition::from_toml(
                CHANCE,
                "+ force chance constraint (eq. 18) on z: fbar = 12 N, eps = 0.5 as the paper writes eq. 18",
                "experiments/contact/chance.toml",
                include_str!("../../../experiments/contact/chance.toml"),
            )?,
            Condition::from_toml(
                WELL,
                "+ well-damped constraint (eq. 20) on z: zeta = 1.2, stiffness from the GP mean's slope (eq. 19)",
                "experiments/contact/well-damped.toml",
                include_str!("../../../experiments/contact/well-damped.toml"),
            )?,
        ],
        variants: vec![
            Variant::builtin("soft", "45 N/mm table (`contact-soft`)", "contact-soft")?,
            Variant::builtin(
                "variance",
                "45 N/mm table whose height varies +-1 cm between trials (`contact-variance`)",
                "contact-variance",
            )?,
            Variant::builtin(
                "stiff",
                "126 N/mm, lightly damped table (`contact-stiff`)",
                "contact-stiff",
            )?,
        ],
        scenario_mode: ScenarioMode::AddVariant,
        classify: Some(classify),
        teach: TeachPlan {
            // A person's demonstrations: a few newtons of force noise, each with its own arm, push and speed,
            // so the fits land in the authors' regime (length scales about 0.1 m, noise variance of N^2 order)
            // rather than millimetre length scales that interpolate one clean demonstration.
            length_scale_min: 0.05,
            person: DemoPerson::person_like(),
            ..TeachPlan::default()
        },
        run_duration_s: None,
        metrics: vec![
            Metric {
                key: PEAK,
                description: "largest contact force (norm) of the run, N (sim truth)",
                aggregate: Aggregate::MeanSd,
                compute: peak_contact_force,
            },
            Metric {
                key: LOSSES,
                description: "times contact was lost for 5 ms or more after the first touch",
                aggregate: Aggregate::MeanSd,
                compute: contact_losses,
            },
            Metric {
                key: "force_oscillation_rms_n",
                description: "RMS of the contact force (norm) about its 0.25 s centred moving average, from the \
                              first touch to the end, N",
                aggregate: Aggregate::MeanSd,
                compute: force_oscillation_rms,
            },
            Metric {
                key: "time_to_first_contact_s",
                description: "sim time of the first touch, s (the person starts pulling at 0.5 s)",
                aggregate: Aggregate::MeanSd,
                compute: |d| d.first_contact_s(),
            },
            Metric {
                key: "damping_z_at_contact_ns_per_m",
                description: "damping the driver rendered along z at the first touch, Ns/m",
                aggregate: Aggregate::MeanSd,
                compute: damping_at_contact,
            },
            Metric {
                key: "damping_z_in_contact_ns_per_m",
                description: "mean damping rendered along z while in contact, Ns/m",
                aggregate: Aggregate::MeanSd,
                compute: damping_in_contact,
            },
            Metric {
                key: "mpc_rate_hz",
                description: "plans per simulated second (the paper's Table 2 rate)",
                aggregate: Aggregate::MeanSd,
                compute: mpc_rate,
            },
            Metric {
                key: "converged_share",
                description: "share of plans whose solve converged",
                aggregate: Aggregate::MeanSd,
                compute: |d| status_share(d, 0, false),
            },
            Metric {
                key: SOFTENED,
                description: "share of plans from 0.5 s before the first touch to the end whose constraint could \
                              not be met within the bounds (`softened`)",
                aggregate: Aggregate::MeanSd,
                compute: |d| status_share(d, 2, true),
            },
        ],
        effects: vec![
            Effect {
                claim: "on the stiff surface, well-damped keeps contact (no loss) while low-impedance loses it and \
                        peaks higher",
                figures: &["fig7"],
                check: stiff_effect,
            },
            Effect {
                claim: "on the stiff surface, the well-damped constraint is satisfiable within the damping bound \
                        (fewer than 10 % of its plans near and in contact softened)",
                figures: &["fig7"],
                check: satisfiable_effect,
            },
            Effect {
                claim: "under contact position variance, both constraints lower the peak force against \
                        low-impedance",
                figures: &["fig7"],
                check: variance_effect,
            },
            Effect {
                claim: "on the soft surface, the three conditions differ little (peaks within 20 % or 2 N of \
                        low-impedance's, no condition loses contact more than once on average)",
                figures: &["fig7"],
                check: soft_effect,
            },
        ],
        figures: vec![Figure {
            id: "fig7",
            file: "fig7_contact_force.png",
            caption: "Contact force over time, mean and +-1 sd band over trials, one panel per variant (Fig. 7)",
            draw: fig7,
        }],
        paper: vec![
            PaperValue {
                quantity: "contact force peak (Fig. 7 top, read off the figure)",
                condition: LOW,
                variant: "soft",
                metric: PEAK,
                paper: "about 15-20 N, conditions alike",
            },
            PaperValue {
                quantity: "contact force peak (Fig. 7 middle)",
                condition: LOW,
                variant: "variance",
                metric: PEAK,
                paper: "highest of the three",
            },
            PaperValue {
                quantity: "contact force peak (Fig. 7 middle)",
                condition: CHANCE,
                variant: "variance",
                metric: PEAK,
                paper: "lower than low-impedance",
            },
            PaperValue {
                quantity: "contact force peak (Fig. 7 middle)",
                condition: WELL,
                variant: "variance",
                metric: PEAK,
                paper: "lower than low-impedance",
            },
            PaperValue {
                quantity: "contact force peak (Fig. 7 bottom)",
                condition: LOW,
                variant: "stiff",
                metric: PEAK,
                paper: "highest, contact lost by oscillation",
            },
            PaperValue {
                quantity: "contact losses (Fig. 7 bottom)",
                condition: WELL,
                variant: "stiff",
                metric: LOSSES,
                paper: "stable contact, fewer oscillations",
            },
            PaperValue {
                quantity: "MPC rate, Hz (Table 2, replay of the rail data)",
                condition: WELL,
                variant: "stiff",
                metric: "mpc_rate_hz",
                paper: "22.2",
            },
            PaperValue {
                quantity: "MPC rate, Hz (Table 2, replay of the rail data)",
                condition: CHANCE,
                variant: "stiff",
                metric: "mpc_rate_hz",
                paper: "13.0",
            },
        ],
        notes: vec![
            "Damping bound: eq. 20 asks D_z >= 2 zeta sqrt(M_z K_e) = 1905 Ns/m on 126 N/mm at the 5 kg mass floor \
             (zeta = 1.2). With the planner's default bounds (mass >= 7 kg, damping <= 2000 Ns/m) eq. 20 can only \
             hold for K_e <= 2000^2 / (4 * 1.2^2 * 7) = 99 kN/m, so on 126 N/mm every plan was `softened`. The \
             constrained conditions ship damping <= 4000 Ns/m (K_e up to 556 kN/m at 5 kg) and a damping rate of \
             1000 Ns/m per MPC step, so the damping can reach 1905 Ns/m within two steps of the horizon that \
             first sees the contact."
                .into(),
            "Low impedance: \"the low impedance test condition kept the minimum mass 5 kg and damping 500 Ns/m\" \
             (section 6.1) is read as the impedance held at that minimum (bounds 5-5.05 kg, 500-505 Ns/m): the \
             planner plans the force reference only, while the constrained conditions start from the same floor \
             and may raise the impedance. With the low-impedance condition free to raise its impedance too, its \
             covariance and velocity costs raised the damping to about 1750 Ns/m before the touch and nothing \
             oscillated on the stiff surface."
                .into(),
        ],
    })
}

/// The class of a contact scenario added with `--scenario`: `stiff` from 90 N/mm, else `variance` when its
/// height varies between trials, else `soft`.
fn classify(s: &Scenario) -> String {
    let stiffness = s.environment.contact().map_or(0.0, |c| c.stiffness_n_per_mm);
    let varies = matches!(&s.environment, EnvironmentConfig::Table { position_variation_m, .. } if *position_variation_m > 0.0);
    if stiffness >= 90.0 {
        "stiff".into()
    } else if varies {
        "variance".into()
    } else {
        "soft".into()
    }
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn peak_contact_force(d: &TrialData) -> Option<f64> {
    d.truth.iter().map(|s| norm(s.contact_force)).reduce(f64::max)
}

/// Out-of-contact stretches of at least [`LOSS_MIN_S`] after the first touch.
fn contact_losses(d: &TrialData) -> Option<f64> {
    let first = d.truth.iter().position(|s| s.in_contact)?;
    let mut losses = 0u32;
    let mut out_since: Option<f64> = None;
    let mut counted = false;
    for s in &d.truth[first..] {
        if s.in_contact {
            out_since = None;
            counted = false;
        } else {
            let since = *out_since.get_or_insert(s.t_s);
            if !counted && s.t_s - since >= LOSS_MIN_S {
                losses += 1;
                counted = true;
            }
        }
    }
    Some(f64::from(losses))
}

fn force_oscillation_rms(d: &TrialData) -> Option<f64> {
    let first = d.truth.iter().position(|s| s.in_contact)?;
    let f: Vec<f64> = d.truth[first..].iter().map(|s| norm(s.contact_force)).collect();
    let dt = if d.truth.len() > 1 {
        (d.end_s() - d.truth[0].t_s) / (d.truth.len() - 1) as f64
    } else {
        return None;
    };
    let half = ((OSCILLATION_WINDOW_S / 2.0) / dt.max(1e-6)).round() as usize;
    if f.len() < 2 * half + 1 {
        return None;
    }
    let mut prefix = vec![0.0; f.len() + 1];
    for (i, v) in f.iter().enumerate() {
        prefix[i + 1] = prefix[i] + v;
    }
    let n = 2 * half + 1;
    Some(rms((half..f.len() - half).map(|i| {
        let mean = (prefix[i + half + 1] - prefix[i - half]) / n as f64;
        f[i] - mean
    })))
}

fn damping_at_contact(d: &TrialData) -> Option<f64> {
    let t = d.first_contact_s()?;
    d.driver_at(t).map(|s| s.damping[2])
}

fn damping_in_contact(d: &TrialData) -> Option<f64> {
    let values: Vec<f64> = d
        .truth
        .iter()
        .filter(|s| s.in_contact)
        .step_by(10)
        .filter_map(|s| d.driver_at(s.t_s).map(|r| r.damping[2]))
        .collect();
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

fn mpc_rate(d: &TrialData) -> Option<f64> {
    let span = d.end_s() - d.truth.first()?.t_s;
    (span > 0.0).then(|| d.plans.len() as f64 / span)
}

/// Share of plans with `status`; `near_contact`: only plans from 0.5 s before the first touch on (all plans when
/// the tool never touched).
fn status_share(d: &TrialData, status: u8, near_contact: bool) -> Option<f64> {
    let from = if near_contact {
        d.first_contact_s().map_or(f64::NEG_INFINITY, |t| t - 0.5)
    } else {
        f64::NEG_INFINITY
    };
    let plans: Vec<_> = d.plans.iter().filter(|p| p.t_s >= from).collect();
    (!plans.is_empty())
        .then(|| plans.iter().filter(|p| p.status == status).count() as f64 / plans.len() as f64)
}

fn missing(what: &str) -> Check {
    Check::new(false, format!("not measured: {what}"))
}

fn stiff_effect(t: &Table) -> Check {
    let variants = t.variants_of("stiff");
    if variants.is_empty() {
        return missing("no stiff variant ran");
    }
    let mut holds = true;
    let mut detail = Vec::new();
    for v in &variants {
        let (Some(wl), Some(ll), Some(wp), Some(lp)) = (
            t.mean(WELL, v, LOSSES),
            t.mean(LOW, v, LOSSES),
            t.mean(WELL, v, PEAK),
            t.mean(LOW, v, PEAK),
        ) else {
            return missing(&format!("{WELL} or {LOW} on {v}"));
        };
        holds &= wl == 0.0 && ll > 0.0 && lp > wp;
        detail.push(format!(
            "{v}: losses {WELL} {wl:.1}, {LOW} {ll:.1}; peaks {WELL} {wp:.1} N, {LOW} {lp:.1} N"
        ));
    }
    Check::new(holds, detail.join("; "))
}

fn satisfiable_effect(t: &Table) -> Check {
    let variants = t.variants_of("stiff");
    if variants.is_empty() {
        return missing("no stiff variant ran");
    }
    let mut holds = true;
    let mut detail = Vec::new();
    for v in &variants {
        let Some(s) = t.mean(WELL, v, SOFTENED) else {
            return missing(&format!("{WELL} on {v}"));
        };
        let d = t.mean(WELL, v, "damping_z_in_contact_ns_per_m");
        holds &= s < 0.1;
        detail.push(format!(
            "{v}: {:.1} % of {WELL} plans softened, damping in contact {}",
            s * 100.0,
            d.map_or("-".into(), |d| format!("{d:.0} Ns/m"))
        ));
    }
    Check::new(holds, detail.join("; "))
}

fn variance_effect(t: &Table) -> Check {
    let variants = t.variants_of("variance");
    if variants.is_empty() {
        return missing("no variance variant ran");
    }
    let mut holds = true;
    let mut detail = Vec::new();
    for v in &variants {
        let (Some(lp), Some(cp), Some(wp)) = (
            t.mean(LOW, v, PEAK),
            t.mean(CHANCE, v, PEAK),
            t.mean(WELL, v, PEAK),
        ) else {
            return missing(&format!("the three conditions on {v}"));
        };
        holds &= cp < lp && wp < lp;
        detail.push(format!(
            "{v}: peaks {LOW} {lp:.1} N, {CHANCE} {cp:.1} N, {WELL} {wp:.1} N"
        ));
    }
    Check::new(holds, detail.join("; "))
}

fn soft_effect(t: &Table) -> Check {
    let variants = t.variants_of("soft");
    if variants.is_empty() {
        return missing("no soft variant ran");
    }
    let mut holds = true;
    let mut detail = Vec::new();
    for v in &variants {
        let (Some(lp), Some(cp), Some(wp)) = (
            t.mean(LOW, v, PEAK),
            t.mean(CHANCE, v, PEAK),
            t.mean(WELL, v, PEAK),
        ) else {
            return missing(&format!("the three conditions on {v}"));
        };
        let tol = (0.2 * lp).max(2.0);
        let losses: Vec<f64> = [LOW, CHANCE, WELL]
            .iter()
            .filter_map(|c| t.mean(c, v, LOSSES))
            .collect();
        holds &= (cp - lp).abs() <= tol && (wp - lp).abs() <= tol && losses.iter().all(|l| *l <= 1.0);
        detail.push(format!(
            "{v}: peaks {LOW} {lp:.1} N, {CHANCE} {cp:.1} N, {WELL} {wp:.1} N (tolerance {tol:.1} N); losses {losses:?}"
        ));
    }
    Check::new(holds, detail.join("; "))
}

fn fig7(input: &FigureInput<'_>, path: &Path) -> Result<(), ExperimentError> {
    let mut panels = Vec::new();
    for v in input.variants {
        let mut lines = Vec::new();
        let mut end: f64 = 0.0;
        for (ci, c) in input.conditions.iter().enumerate() {
            let trials = input.trials_of(c.name, &v.name);
            if trials.is_empty() {
                continue;
            }
            let series: Vec<Vec<(f64, f64)>> = trials
                .iter()
                .map(|t| {
                    t.data
                        .truth
                        .iter()
                        .map(|s| (s.t_s, norm(s.contact_force)))
                        .collect()
                })
                .collect();
            end = end.max(trials.iter().map(|t| t.data.end_s()).fold(0.0, f64::max));
            lines.push(Line {
                label: format!("{} (n = {})", c.name, trials.len()),
                colour: ci,
                dashed: false,
                points: mean_band(&series, &grid(0.0, end, 0.005)),
            });
        }
        let mut references = Vec::new();
        if input.conditions.iter().any(|c| c.name == CHANCE) {
            references.push((12.0, "chance bound fbar = 12 N".to_owned()));
        }
        panels.push(Panel {
            title: format!("{}: {}", v.name, v.description),
            x_desc: "time (s)".into(),
            y_desc: "contact force (N)".into(),
            lines,
            references,
            y_range: None,
            x_range: None,
        });
    }
    let rows = panels.len();
    draw(
        path,
        "Contact force, mean and +-1 sd over trials (paper Fig. 7)",
        (1200, 380 * rows.max(1) as u32 + 40),
        rows,
        1,
        &panels,
    )
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use super::*;
    use crate::experiment::{Row, mean_sd};

    fn row(condition: &str, variant: &str, peak: f64, losses: f64, softened: f64) -> Row {
        let mut metrics = BTreeMap::new();
        metrics.insert(PEAK.to_owned(), mean_sd(&[peak]));
        metrics.insert(LOSSES.to_owned(), mean_sd(&[losses]));
        metrics.insert(SOFTENED.to_owned(), mean_sd(&[softened]));
        Row {
            condition: condition.into(),
            variant: variant.into(),
            class: variant.into(),
            trials: 1,
            metrics,
        }
    }

    #[test]
    fn effects_decide_on_the_measured_rows() {
        let mut t = Table {
            rows: vec![
                row(LOW, "stiff", 40.0, 3.0, 0.0),
                row(CHANCE, "stiff", 30.0, 1.0, 0.0),
                row(WELL, "stiff", 25.0, 0.0, 0.02),
                row(LOW, "variance", 30.0, 0.0, 0.0),
                row(CHANCE, "variance", 20.0, 0.0, 0.0),
                row(WELL, "variance", 22.0, 0.0, 0.0),
                row(LOW, "soft", 20.0, 0.0, 0.0),
                row(CHANCE, "soft", 19.0, 0.0, 0.0),
                row(WELL, "soft", 21.0, 1.0, 0.0),
            ],
        };
        for check in [stiff_effect, satisfiable_effect, variance_effect, soft_effect] {
            assert!(check(&t).holds, "{}", check(&t).detail);
        }
        // Well-damped losing contact once on the stiff surface, or softened plans, break those claims.
        t.rows[2] = row(WELL, "stiff", 25.0, 1.0, 0.5);
        assert!(!stiff_effect(&t).holds);
        assert!(!satisfiable_effect(&t).holds);
        // A constraint that raises the peak under variance breaks that one; a soft peak 30 % off breaks "alike".
        t.rows[4] = row(CHANCE, "variance", 31.0, 0.0, 0.0);
        assert!(!variance_effect(&t).holds);
        t.rows[8] = row(WELL, "soft", 26.0, 0.0, 0.0);
        assert!(!soft_effect(&t).holds);
        // No stiff rows at all is not a pass.
        t.rows.retain(|r| r.variant != "stiff");
        assert!(!stiff_effect(&t).holds);
    }
}
