//! The admittance law of eq. 4 with `K = 0`, discretised per tick, and the small shaping functions the driver
//! builds its safety on. Plain functions, no state.
//!
//! Sign convention (eq. 4): `f - f_r = M xdd + D xd`, with `f` the measured external wrench on the tool (what
//! the person and the environment push with, control frame) and `f_r` the force reference. At rest-free steady
//! state the tool moves with `xd = (f - f_r) / D`: a positive `f_r` along an axis is the force the robot lets
//! the environment push back with before it moves, i.e. the robot presses with `f_r` against a surface that
//! pushes with `f = f_r`.

use crate::config::Integrator;

/// One tick of eq. 4 on one axis: the new velocity from velocity `v`, mass `m`, damping `d`, net force
/// `f - f_r` and tick `dt`.
///
/// Backward Euler, `m (v+ - v)/dt + d v+ = f - f_r`, gives `v+ = (m v + dt (f - f_r)) / (m + dt d)`: stable for
/// every positive `m`, `d`, `dt` and exact in steady state. [`Integrator::Authors`] is eq. 5 as the authors
/// implement it in their published code, kept so the driver can render exactly what the planner predicted with.
pub fn admittance_velocity(integrator: Integrator, m: f64, d: f64, v: f64, net_force: f64, dt: f64) -> f64 {
    match integrator {
        Integrator::BackwardEuler => (m * v + dt * net_force) / (m + dt * d),
        Integrator::Authors => m / (m + dt * d) * v + dt / m * net_force,
    }
}

/// The velocity kept when the mass changes from `m_old` to `m_new`.
///
/// Keeping `v` when the mass grows would add kinetic energy `(m_new - m_old) v^2 / 2`; keeping the momentum
/// `m v` when it shrinks would add `p^2/2 (1/m_new - 1/m_old)`. Taking whichever of the two keeps the energy from
/// growing (velocity when the mass shrinks, momentum when it grows) makes a gain change never inject energy.
pub fn velocity_after_mass_change(v: f64, m_old: f64, m_new: f64) -> f64 {
    if m_new > m_old { v * m_old / m_new } else { v }
}

/// `current` moved towards `target` by at most `max_step`.
pub fn rate_limit(current: f64, target: f64, max_step: f64) -> f64 {
    current + (target - current).clamp(-max_step, max_step)
}

/// The cubic smooth-step `3 t^2 - 2 t^3` of `t` clamped to `[0, 1]`: 0 and 1 with zero slope at both ends.
pub fn smooth_step(t: f64) -> f64 {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    t * t * (3.0 - 2.0 * t)
}

/// Largest speed towards a wall `distance` away from which the motion can still stop within the wall,
/// decelerating by at most `accel * dt` per tick of `dt`: `v = sqrt(c^2 + 2 a d) - c` with `c = a dt`.
///
/// Stopping from `v` in steps of `a dt` covers `v^2 / (2a) + v dt / 2`; the extra `c` makes the limit itself fall
/// by at most `a dt` per tick while the motion follows it (the limit is concave in `d`), and keeps it below
/// `d / dt`, so one tick never crosses the wall. 0 at or beyond the wall.
pub fn wall_speed_limit(distance: f64, accel: f64, dt: f64) -> f64 {
    if distance <= 0.0 || distance.is_nan() {
        return 0.0;
    }
    let c = accel * dt.max(0.0);
    (c * c + 2.0 * accel * distance).sqrt() - c
}
