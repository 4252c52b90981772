//! The Franka backend's flight recorder: the last cycles' commands and their derivatives, kept in a ring
//! allocated once, written as CSV when a motion ends (a reflex included) if `franka.trace_path` is set.
//!
//! Each row is one 1 ms robot cycle: what the driver asked for, what was commanded after smoothing, the
//! commanded pose's velocity, acceleration and jerk (finite differences over one cycle, as the FCI judges them),
//! the joint acceleration and jerk they imply through the pseudo-inverse of the zero Jacobian at the measured
//! joint angles (the derivative of the Jacobian neglected), and the cycle's timing. That is the data a Franka
//! reflex (`cartesian_motion_generator_joint_velocity_discontinuity` and its siblings) or a
//! `communication_constraints_violation` is judged on.

use std::io::Write;
use std::path::Path;

/// One cycle of the flight recorder.
#[derive(Debug, Clone, Copy, Default)]
pub struct TraceRow {
    /// Motion index (1 for the first, one more per recovery).
    pub motion: u32,
    /// Robot time, ms.
    pub time_ms: u64,
    /// Robot cycles since the previous state this client saw (1 when none was missed).
    pub period_ms: u64,
    /// The driver's command did not come within `command_wait_us`.
    pub late: bool,
    /// State in to command out, us.
    pub latency_us: f32,
    /// Of that, the wait for the driver's command, us.
    pub wait_us: f32,
    /// Wall time since the previous state came in, us (0 on a motion's first): how regularly the robot's states
    /// arrive, against the 1 ms of robot time between them.
    pub gap_us: f32,
    /// Position the driver asked for (the last commanded one when late), m.
    pub asked: [f64; 3],
    /// Position commanded after smoothing, m.
    pub commanded: [f64; 3],
    /// Commanded translational velocity, acceleration and jerk, m/s, m/s^2, m/s^3.
    pub velocity: [f64; 3],
    /// Commanded translational acceleration, m/s^2.
    pub acceleration: [f64; 3],
    /// Commanded translational jerk, m/s^3.
    pub jerk: [f64; 3],
    /// Norms of the commanded angular velocity, acceleration and jerk, rad/s, rad/s^2, rad/s^3.
    pub angular: [f64; 3],
    /// Translational acceleration and jerk limits in force this cycle (the joint-aware ones), m/s^2, m/s^3.
    pub limits: [f64; 2],
    /// Largest implied joint acceleration `|J^+ a|`, rad/s^2, and its joint (1..7).
    pub joint_acceleration: (f64, u8),
    /// Largest implied joint jerk `|J^+ j|`, rad/s^3, and its joint (1..7).
    pub joint_jerk: (f64, u8),
    /// Largest measured joint speed, rad/s.
    pub joint_speed: f64,
    /// The robot's `control_command_success_rate`.
    pub success_rate: f64,
}

/// A ring of the last `capacity` cycles.
#[derive(Debug)]
pub struct Trace {
    rows: Vec<TraceRow>,
    next: usize,
    full: bool,
}

impl Trace {
    /// A ring of `capacity` rows (at least one), allocated here and never again.
    pub fn new(capacity: usize) -> Self {
        Self {
            rows: vec![TraceRow::default(); capacity.max(1)],
            next: 0,
            full: false,
        }
    }

    /// Records one cycle, overwriting the oldest when full. Allocates nothing.
    pub fn push(&mut self, row: TraceRow) {
        self.rows[self.next] = row;
        self.next += 1;
        if self.next == self.rows.len() {
            self.next = 0;
            self.full = true;
        }
    }

    /// Rows recorded and still held.
    pub fn len(&self) -> usize {
        if self.full { self.rows.len() } else { self.next }
    }

    /// Whether nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The held rows, oldest first.
    pub fn rows(&self) -> impl Iterator<Item = &TraceRow> {
        // rows[next..] are the oldest once the ring has wrapped; rows[..next] the newest.
        let (newest, oldest) = self.rows.split_at(self.next);
        let oldest: &[TraceRow] = if self.full { oldest } else { &[] };
        oldest.iter().chain(newest)
    }

    /// Writes the held rows, oldest first, as CSV with a header line.
    pub fn write_csv(&self, path: &Path) -> std::io::Result<()> {
        let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
        writeln!(
            out,
            "motion,time_ms,period_ms,late,latency_us,wait_us,gap_us,asked_x,asked_y,asked_z,x,y,z,vx,vy,vz,ax,ay,az,jx,jy,jz,\
             w,dw,ddw,a_limit,j_limit,qdd_max,qdd_joint,qddd_max,qddd_joint,dq_max,success_rate"
        )?;
        for r in self.rows() {
            write!(
                out,
                "{},{},{},{},{:.1},{:.1},{:.1}",
                r.motion,
                r.time_ms,
                r.period_ms,
                u8::from(r.late),
                r.latency_us,
                r.wait_us,
                r.gap_us
            )?;
            for v in r
                .asked
                .iter()
                .chain(&r.commanded)
                .chain(&r.velocity)
                .chain(&r.acceleration)
                .chain(&r.jerk)
                .chain(&r.angular)
                .chain(&r.limits)
            {
                write!(out, ",{v:.9}")?;
            }
            writeln!(
                out,
                ",{:.6},{},{:.3},{},{:.6},{:.4}",
                r.joint_acceleration.0,
                r.joint_acceleration.1,
                r.joint_jerk.0,
                r.joint_jerk.1,
                r.joint_speed,
                r.success_rate
            )?;
        }
        out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(t: u64) -> TraceRow {
        TraceRow {
            time_ms: t,
            ..TraceRow::default()
        }
    }

    #[test]
    fn the_ring_keeps_the_newest_rows_oldest_first() {
        let mut trace = Trace::new(3);
        assert!(trace.is_empty());
        trace.push(row(1));
        trace.push(row(2));
        assert_eq!(trace.rows().map(|r| r.time_ms).collect::<Vec<_>>(), [1, 2]);
        for t in 3..=7 {
            trace.push(row(t));
        }
        assert_eq!(trace.len(), 3);
        assert_eq!(trace.rows().map(|r| r.time_ms).collect::<Vec<_>>(), [5, 6, 7]);
    }

    #[test]
    fn the_csv_has_a_header_and_one_line_per_row() {
        let mut trace = Trace::new(10);
        for t in 0..4 {
            trace.push(row(t));
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("trace.csv");
        trace.write_csv(&path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 5);
        let columns = lines[0].split(',').count();
        assert!(
            lines[1..].iter().all(|l| l.split(',').count() == columns),
            "{text}"
        );
        assert!(lines[4].starts_with("0,3,"), "{}", lines[4]);
    }
}
