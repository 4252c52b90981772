//! The person: a hand on the tool pulling towards the current goal like a spring-damper (arm
//! impedance), saturated, with a smooth onset, low-pass noise and scripted goal switches.

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::math::{V3, add, clamp_norm, norm, scale, sub};
use crate::scenario::{Behaviour, DT, PersonConfig};

/// A goal as realised in this trial (after the seeded variation).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Goal {
    /// Name from the scenario.
    pub name: Arc<str>,
    /// Hand waypoints, world frame, m; the last one is the goal position.
    pub waypoints: Vec<[f64; 3]>,
}

/// A straight minimum-jerk segment of the demonstration attractor.
#[derive(Debug, Clone, Copy)]
struct Segment {
    from: V3,
    to: V3,
    start_s: f64,
    duration_s: f64,
}

#[derive(Debug, Clone)]
pub(crate) struct Person {
    cfg: PersonConfig,
    goals: Vec<Goal>,
    schedule: Vec<(f64, usize)>,
    next_switch: usize,
    goal: usize,
    waypoint: usize,
    /// Pulling: the hand is over the last waypoint (within `person.align.tolerance_m`) and goes down to it.
    aligned: bool,
    segment: Option<Segment>,
    attractor: V3,
    attractor_vel: V3,
    noise: V3,
    noise_pole: f64,
    shoulder: V3,
    rng: ChaCha8Rng,
}

/// What the person does in one step.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PersonSample {
    pub force: V3,
    pub attractor: V3,
    pub shoulder: V3,
}

/// Raised-cosine envelope: 0 before `start`, 1 after `start + ramp`, and back down after `release`.
pub(crate) fn envelope(t: f64, start: f64, ramp: f64, release: Option<f64>) -> f64 {
    let up = smooth_step(t, start, ramp);
    match release {
        Some(r) => up * (1.0 - smooth_step(t, r, ramp)),
        None => up,
    }
}

fn smooth_step(t: f64, start: f64, ramp: f64) -> f64 {
    if t <= start {
        0.0
    } else if ramp <= 0.0 || t >= start + ramp {
        1.0
    } else {
        0.5 - 0.5 * (std::f64::consts::PI * (t - start) / ramp).cos()
    }
}

/// Minimum-jerk profile s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 and its derivative.
fn min_jerk(tau: f64) -> (f64, f64) {
    let tau = tau.clamp(0.0, 1.0);
    let t2 = tau * tau;
    let t3 = t2 * tau;
    (
        t3 * (10.0 - 15.0 * tau + 6.0 * t2),
        30.0 * t2 * (1.0 - 2.0 * tau + t2),
    )
}

impl Person {
    /// `goal_rng` draws the per-trial goal variation, `noise_rng` the force noise; the person's own
    /// trial-to-trial variation (`cfg.variation`) comes from stream 7 of `noise_rng`'s seed.
    pub(crate) fn new(cfg: &PersonConfig, goal_rng: &mut ChaCha8Rng, noise_rng: ChaCha8Rng) -> Self {
        let mut variation_rng = ChaCha8Rng::from_seed(noise_rng.get_seed());
        variation_rng.set_stream(7);
        let mut cfg = cfg.clone();
        let path = cfg.variation.path_m;
        let mut goals: Vec<Goal> = cfg
            .goals
            .iter()
            .map(|g| {
                let mut shift = [0.0; 3];
                for (s, v) in shift.iter_mut().zip(g.variation_m) {
                    *s = if v > 0.0 {
                        goal_rng.random_range(-v..=v)
                    } else {
                        0.0
                    };
                }
                Goal {
                    name: Arc::from(g.name.as_str()),
                    waypoints: g.waypoints_m.iter().map(|w| add(*w, shift)).collect(),
                }
            })
            .collect();
        // The person's own variation: arm impedance, push and speed factors, then the path to each goal.
        let v = cfg.variation.clone();
        let mut factor = |x: f64| {
            if x > 0.0 {
                1.0 + variation_rng.random_range(-x..=x)
            } else {
                1.0
            }
        };
        let (k, f, s) = (factor(v.stiffness), factor(v.max_force), factor(v.speed));
        cfg.stiffness_n_per_m *= k;
        cfg.damping_ns_per_m *= k;
        cfg.max_force_n *= f;
        cfg.speed_m_s *= s;
        if path.iter().any(|p| *p > 0.0) {
            for goal in &mut goals {
                let last = goal.waypoints.len() - 1;
                for w in &mut goal.waypoints[..last] {
                    for (c, p) in w.iter_mut().zip(path) {
                        if p > 0.0 {
                            *c += variation_rng.random_range(-p..=p);
                        }
                    }
                }
            }
        }
        let index = |name: &str| goals.iter().position(|g| &*g.name == name).unwrap_or(0);
        let schedule: Vec<(f64, usize)> = cfg.schedule.iter().map(|s| (s.at_s, index(&s.goal))).collect();
        let noise_pole = (-2.0 * std::f64::consts::PI * cfg.noise_bandwidth_hz * DT).exp();
        let shoulder = cfg.shoulder_m;
        Self {
            cfg,
            goals,
            schedule,
            next_switch: 0,
            goal: 0,
            waypoint: 0,
            aligned: false,
            segment: None,
            attractor: shoulder,
            attractor_vel: [0.0; 3],
            noise: [0.0; 3],
            noise_pole,
            shoulder,
            rng: noise_rng,
        }
    }

    pub(crate) fn goals(&self) -> &[Goal] {
        &self.goals
    }

    pub(crate) fn goal_index(&self) -> usize {
        self.goal
    }

    pub(crate) fn goal_name(&self) -> &Arc<str> {
        &self.goals[self.goal].name
    }

    /// Plans the demonstration path from `from` through the current goal's waypoints.
    fn plan_from(&mut self, from: V3, t: f64) {
        self.waypoint = 0;
        self.segment = Some(self.segment_to(from, 0, t));
    }

    fn segment_to(&self, from: V3, waypoint: usize, t: f64) -> Segment {
        let to = self.goals[self.goal].waypoints[waypoint];
        // Min-jerk peak speed is 1.875 x the mean; slow the mean so the peak is `speed_m_s`.
        let duration = (1.875 * norm(sub(to, from)) / self.cfg.speed_m_s).max(0.05);
        Segment {
            from,
            to,
            start_s: t,
            duration_s: duration,
        }
    }

    /// Hand force at time `t` given the hand's position and velocity (world frame).
    pub(crate) fn step(&mut self, t: f64, hand: V3, hand_vel: V3) -> PersonSample {
        let started = t >= self.cfg.start_s;
        while self.next_switch < self.schedule.len() && self.schedule[self.next_switch].0 <= t {
            self.goal = self.schedule[self.next_switch].1;
            self.next_switch += 1;
            self.waypoint = 0;
            self.aligned = false;
            if started && self.cfg.behaviour == Behaviour::Demonstrate {
                self.plan_from(self.attractor, t);
            }
        }
        if !started {
            // Not yet engaged: the hand rests on the tool.
            self.attractor = hand;
            self.attractor_vel = [0.0; 3];
        } else {
            match self.cfg.behaviour {
                Behaviour::Pull => self.pull(hand),
                Behaviour::Demonstrate => self.demonstrate(t, hand),
            }
        }

        let mut spring = scale(sub(self.attractor, hand), self.cfg.stiffness_n_per_m);
        if let Some(align) = &self.cfg.align
            && self.aligning()
        {
            // Fine positioning over the hole: a stiffer arm across the insertion (co-contraction).
            if let Some(k) = align.stiffness_n_per_m {
                spring[0] = k * (self.attractor[0] - hand[0]);
                spring[1] = k * (self.attractor[1] - hand[1]);
            }
            // Not over the hole yet: at least this much horizontal push towards it.
            let horizontal = spring[0].hypot(spring[1]);
            if !self.aligned && horizontal > 0.0 && horizontal < align.min_force_n {
                spring[0] *= align.min_force_n / horizontal;
                spring[1] *= align.min_force_n / horizontal;
            }
        }
        let damper = scale(sub(self.attractor_vel, hand_vel), self.cfg.damping_ns_per_m);
        let force = clamp_norm(add(spring, damper), self.cfg.max_force_n);

        // First-order low-pass noise with stationary standard deviation `noise_n`.
        let gain = self.cfg.noise_n * (1.0 - self.noise_pole * self.noise_pole).sqrt();
        for n in &mut self.noise {
            let w: f64 = self.rng.sample(StandardNormal);
            *n = self.noise_pole * *n + gain * w;
        }
        let gate = envelope(t, self.cfg.start_s, self.cfg.onset_s, self.cfg.release_s);
        let force = scale(add(force, self.noise), gate);

        self.update_shoulder(hand);
        PersonSample {
            force,
            attractor: self.attractor,
            shoulder: self.shoulder,
        }
    }

    /// Pulling towards the last waypoint of a goal with alignment on (`person.align`).
    fn aligning(&self) -> bool {
        let last = self.goals[self.goal].waypoints.len() - 1;
        self.cfg.behaviour == Behaviour::Pull && self.cfg.align.is_some() && last > 0 && self.waypoint == last
    }

    fn pull(&mut self, hand: V3) {
        let waypoints = &self.goals[self.goal].waypoints;
        if self.waypoint + 1 < waypoints.len()
            && norm(sub(waypoints[self.waypoint], hand)) < self.cfg.waypoint_tolerance_m
        {
            self.waypoint += 1;
        }
        self.attractor = waypoints[self.waypoint];
        self.attractor_vel = [0.0; 3];
        // Aligning before the insertion: the last waypoint's height only once the hand is over it.
        let last = waypoints.len() - 1;
        if let Some(align) = self.cfg.align.as_ref().map(|a| a.tolerance_m)
            && self.aligning()
        {
            // Hysteresis: down within `align`, back up beyond twice that.
            let off = sub(waypoints[last], hand);
            let horizontal = off[0].hypot(off[1]);
            self.aligned = horizontal <= align || (self.aligned && horizontal <= 2.0 * align);
            if !self.aligned {
                self.attractor[2] = waypoints[last - 1][2];
            }
        }
    }

    fn demonstrate(&mut self, t: f64, hand: V3) {
        if self.segment.is_none() {
            self.plan_from(hand, t);
        }
        let Some(seg) = self.segment else {
            return;
        };
        let tau = (t - seg.start_s) / seg.duration_s;
        let (s, ds) = min_jerk(tau);
        let delta = sub(seg.to, seg.from);
        self.attractor = add(seg.from, scale(delta, s));
        self.attractor_vel = if tau < 1.0 {
            scale(delta, ds / seg.duration_s)
        } else {
            [0.0; 3]
        };
        let last = self.goals[self.goal].waypoints.len() - 1;
        if tau >= 1.0 && self.waypoint < last {
            self.waypoint += 1;
            self.segment = Some(self.segment_to(seg.to, self.waypoint, t));
        }
    }

    /// The person steps along when the hand gets beyond 95 % of the arm's reach (horizontally).
    fn update_shoulder(&mut self, hand: V3) {
        let reach = 0.95 * (self.cfg.upper_arm_m + self.cfg.lower_arm_m);
        let d = sub(hand, self.shoulder);
        let dz = d[2];
        let horizontal = (d[0] * d[0] + d[1] * d[1]).sqrt();
        let max_h = (reach * reach - dz * dz).max(0.0).sqrt();
        if horizontal > max_h && horizontal > 0.0 {
            let k = (horizontal - max_h) / horizontal;
            self.shoulder[0] += d[0] * k;
            self.shoulder[1] += d[1] * k;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn envelope_is_smooth_and_bounded() {
        assert_eq!(envelope(0.0, 1.0, 0.5, None), 0.0);
        assert!((envelope(1.25, 1.0, 0.5, None) - 0.5).abs() < 1e-12);
        assert_eq!(envelope(2.0, 1.0, 0.5, None), 1.0);
        assert_eq!(envelope(3.0, 1.0, 0.5, Some(2.0)), 0.0);
        let (s, ds) = min_jerk(0.5);
        assert!((s - 0.5).abs() < 1e-12 && (ds - 1.875).abs() < 1e-12);
    }

    #[test]
    fn pulling_into_the_hole_waits_until_the_hand_is_over_it() {
        let scenario = crate::Scenario::builtin("peg-in-hole").unwrap();
        let mut cfg = scenario.person.clone();
        cfg.align = Some(crate::scenario::AlignConfig {
            tolerance_m: 0.002,
            stiffness_n_per_m: Some(1500.0),
            min_force_n: 4.0,
        });
        cfg.noise_n = 0.0;
        cfg.damping_ns_per_m = 0.0;
        cfg.variation = Default::default();
        let seed = |k| ChaCha8Rng::seed_from_u64(k);
        let mut person = Person::new(&cfg, &mut seed(1), seed(2));
        let goal = person.goals[person.goal].waypoints.clone();
        let (above, last) = (goal[goal.len() - 2], goal[goal.len() - 1]);
        let t = cfg.start_s + cfg.onset_s + 1.0;
        // At the waypoint above the hole: the last one is taken.
        person.step(t, above, [0.0; 3]);
        let at = |dx: f64| [last[0] + dx, last[1], above[2] - 0.01];
        // 5 mm off: the person holds the height above the hole while centring the peg, with the stiffer arm
        // (1500 N/m x 5 mm = 7.5 N towards the hole).
        let s = person.step(t, at(0.005), [0.0; 3]);
        assert_eq!(s.attractor[2], above[2]);
        assert!((s.force[0] + 7.5).abs() < 1e-9, "{:?}", s.force);
        // 2.5 mm off: the spring's 3.75 N is raised to the 4 N floor.
        let s = person.step(t, at(0.0025), [0.0; 3]);
        assert!((s.force[0] + 4.0).abs() < 1e-9, "{:?}", s.force);
        // Within 2 mm: down into the hole, the stiff spring alone (2.25 N across against 400 N/m x 8 cm down,
        // the whole saturated at max_force_n); still down at 3 mm (hysteresis), up beyond 4 mm.
        let s = person.step(t, at(0.0015), [0.0; 3]);
        assert_eq!(s.attractor[2], last[2]);
        let down = cfg.stiffness_n_per_m * (last[2] - (above[2] - 0.01));
        assert!(
            (s.force[0] / s.force[2] - (-2.25 / down)).abs() < 1e-9,
            "{:?}",
            s.force
        );
        assert_eq!(person.step(t, at(0.003), [0.0; 3]).attractor[2], last[2]);
        assert_eq!(person.step(t, at(0.0045), [0.0; 3]).attractor[2], above[2]);
        // Without it, the last waypoint throughout.
        cfg.align = None;
        let mut person = Person::new(&cfg, &mut seed(1), seed(2));
        person.step(t, above, [0.0; 3]);
        assert_eq!(person.step(t, at(0.005), [0.0; 3]).attractor[2], last[2]);
    }
}
