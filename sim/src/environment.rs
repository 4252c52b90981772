//! Static geometry built from the scenario: a table/wall, a rail, or a plate with holes. Every box
//! carries the contact stiffness (per contact point) and damping.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::ffi::BulletWorld;
use crate::math::{IDENTITY, add, q_from_z_to, scale};
use crate::scenario::EnvironmentConfig;

/// Where the environment ended up in this trial.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EnvironmentTruth {
    /// Kind from the scenario (`free`, `table`, `rail`, `holes`).
    pub kind: &'static str,
    /// A point on the contact surface after the trial's seeded shift (table: the surface; rail:
    /// the slot floor centre; holes: the plate top above the plate centre), m.
    pub surface_point_m: [f64; 3],
    /// The surface's outward normal.
    pub normal: [f64; 3],
    /// Shift of the contact surface along its normal drawn for this trial, m.
    pub position_shift_m: f64,
    /// Contact stiffness per point, N/m (0 when free).
    pub stiffness_n_per_m: f64,
    /// Contact damping per point, Ns/m.
    pub damping_ns_per_m: f64,
    /// Hole centres at the plate top (holes only), m.
    pub holes_m: Vec<[f64; 3]>,
}

const THICK: f64 = 0.05;

pub(crate) fn build(
    world: &mut BulletWorld,
    cfg: &EnvironmentConfig,
    rng: &mut ChaCha8Rng,
) -> EnvironmentTruth {
    let (k, d, mu) = cfg
        .contact()
        .map(|c| (c.stiffness_n_per_m(), c.damping_ns_per_m, c.friction))
        .unwrap_or((0.0, 0.0, 0.0));
    let mut truth = EnvironmentTruth {
        kind: "free",
        surface_point_m: [0.0; 3],
        normal: [0.0, 0.0, 1.0],
        position_shift_m: 0.0,
        stiffness_n_per_m: k,
        damping_ns_per_m: d,
        holes_m: Vec::new(),
    };
    let mut add_box = |half: [f64; 3], center: [f64; 3], q: [f64; 4]| {
        world.add_static_box(half, center, q, mu, k, d);
    };
    match cfg {
        EnvironmentConfig::Free => {}
        EnvironmentConfig::Table {
            surface_point_m,
            normal,
            half_size_m,
            position_variation_m,
            ..
        } => {
            let shift = if *position_variation_m > 0.0 {
                rng.random_range(-*position_variation_m..=*position_variation_m)
            } else {
                0.0
            };
            let surface = add(*surface_point_m, scale(*normal, shift));
            let center = add(surface, scale(*normal, -THICK));
            add_box(
                [half_size_m[0], half_size_m[1], THICK],
                center,
                q_from_z_to(*normal),
            );
            truth.kind = "table";
            truth.surface_point_m = surface;
            truth.normal = *normal;
            truth.position_shift_m = shift;
        }
        EnvironmentConfig::Rail {
            floor_center_m: c,
            length_m,
            slot_width_m,
            wall_height_m,
            ..
        } => {
            let wall = 0.02;
            let half_len = length_m / 2.0;
            let half_slot = slot_width_m / 2.0;
            add_box(
                [half_slot + wall, half_len, THICK],
                [c[0], c[1], c[2] - THICK],
                IDENTITY,
            );
            for side in [-1.0, 1.0] {
                add_box(
                    [wall / 2.0, half_len, wall_height_m / 2.0],
                    [
                        c[0] + side * (half_slot + wall / 2.0),
                        c[1],
                        c[2] + wall_height_m / 2.0,
                    ],
                    IDENTITY,
                );
            }
            truth.kind = "rail";
            truth.surface_point_m = *c;
        }
        EnvironmentConfig::Holes {
            plate_top_m,
            plate_center_m: pc,
            plate_half_size_m: ph,
            centers_m,
            hole_half_width_m: a,
            depth_m,
            ..
        } => {
            let zc = plate_top_m - depth_m / 2.0;
            let hz = depth_m / 2.0;
            let y = centers_m[0][1];
            let (x0, x1) = (pc[0] - ph[0], pc[0] + ph[0]);
            let (y0, y1) = (pc[1] - ph[1], pc[1] + ph[1]);
            // Strips in front of and behind the row of holes, then the pieces between holes.
            let mut strip = |xa: f64, xb: f64, ya: f64, yb: f64| {
                if xb - xa > 1e-6 && yb - ya > 1e-6 {
                    add_box(
                        [(xb - xa) / 2.0, (yb - ya) / 2.0, hz],
                        [(xa + xb) / 2.0, (ya + yb) / 2.0, zc],
                        IDENTITY,
                    );
                }
            };
            strip(x0, x1, y0, y - a);
            strip(x0, x1, y + a, y1);
            let mut xs: Vec<f64> = centers_m.iter().map(|c| c[0]).collect();
            xs.sort_by(f64::total_cmp);
            let mut left = x0;
            for x in &xs {
                strip(left, x - a, y - a, y + a);
                left = x + a;
            }
            strip(left, x1, y - a, y + a);
            // Hole bottoms: one floor under the whole plate.
            add_box(
                [ph[0], ph[1], THICK],
                [pc[0], pc[1], plate_top_m - depth_m - THICK],
                IDENTITY,
            );
            truth.kind = "holes";
            truth.surface_point_m = [pc[0], pc[1], *plate_top_m];
            truth.holes_m = centers_m.iter().map(|c| [c[0], c[1], *plate_top_m]).collect();
        }
    }
    truth
}
