//! Plant models behind the simulators: motors with velocity lag and acceleration limits, a
//! differential drive with wheel slip, a quadruped with velocity-tracking lag and odometry
//! drift, a seeded RNG, and the true-pose CSV log (the stand-in for motion capture).

use std::io::Write;
use std::path::Path;
use std::sync::Mutex;

use hw_config::robot::DiffDriveKinematics;
use shared_types::geometry::wrap_angle_rad;

/// SplitMix64: small, seeded, reproducible (no dependency on the test-only `rand`).
#[derive(Debug, Clone)]
pub struct SimRng(u64);

impl SimRng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        Self(seed ^ 0x9E37_79B9_7F4A_7C15)
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * core::f64::consts::PI * u2).cos()
    }
}

/// A motor under velocity control: first-order lag toward the target, bounded acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motor {
    /// Velocity, turns/s.
    pub vel_turns_s: f64,
    /// Position, turns.
    pub pos_turns: f64,
    /// Lag time constant, s.
    pub tau_s: f64,
    /// Acceleration limit, turns/s².
    pub max_accel_turns_s2: f64,
}

impl Motor {
    /// A motor at rest.
    pub fn new(tau_s: f64, max_accel_turns_s2: f64) -> Self {
        Self { vel_turns_s: 0.0, pos_turns: 0.0, tau_s, max_accel_turns_s2 }
    }

    /// Advances by `dt` toward `target_turns_s`.
    pub fn step(&mut self, target_turns_s: f64, dt: f64) {
        let alpha = 1.0 - (-dt / self.tau_s.max(1e-6)).exp();
        let dv = ((target_turns_s - self.vel_turns_s) * alpha).clamp(-self.max_accel_turns_s2 * dt, self.max_accel_turns_s2 * dt);
        let v0 = self.vel_turns_s;
        self.vel_turns_s += dv;
        self.pos_turns += 0.5 * (v0 + self.vel_turns_s) * dt;
    }

    /// Position quantised to an encoder of `cpr` counts per turn.
    pub fn encoder_turns(&self, cpr: f64) -> f64 {
        (self.pos_turns * cpr).floor() / cpr
    }
}

/// The true state of a simulated robot.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Truth {
    /// Simulation time, s.
    pub t_s: f64,
    /// x, m (world frame = the robot's start).
    pub x_m: f64,
    /// y, m.
    pub y_m: f64,
    /// Yaw, rad.
    pub yaw_rad: f64,
    /// Forward speed, m/s.
    pub vx_m_s: f64,
    /// Lateral speed, m/s.
    pub vy_m_s: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate_rad_s: f64,
}

impl Truth {
    fn integrate(&mut self, vx: f64, vy: f64, wz: f64, dt: f64) {
        let mid = self.yaw_rad + 0.5 * wz * dt;
        self.x_m += (vx * mid.cos() - vy * mid.sin()) * dt;
        self.y_m += (vx * mid.sin() + vy * mid.cos()) * dt;
        self.yaw_rad = wrap_angle_rad(self.yaw_rad + wz * dt);
        self.vx_m_s = vx;
        self.vy_m_s = vy;
        self.yaw_rate_rad_s = wz;
        self.t_s += dt;
    }
}

/// Motor lag of the diff-drive plants, s.
pub const MOTOR_TAU_S: f64 = 0.05;
/// Wheel slip: relative ground-speed noise (1 σ).
pub const SLIP_STD: f64 = 0.02;

/// A differential drive: two motors, wheels with slip, the true pose.
#[derive(Debug, Clone)]
pub struct DiffDrivePlant {
    k: DiffDriveKinematics,
    /// Left motor.
    pub left: Motor,
    /// Right motor.
    pub right: Motor,
    /// The true state.
    pub truth: Truth,
    rng: SimRng,
    slip_std: f64,
    /// True wheel ground travel (left, right), m.
    pub wheel_travel_m: (f64, f64),
}

impl DiffDrivePlant {
    /// A plant for the kinematics; `max_accel_m_s2` bounds the wheels' acceleration.
    pub fn new(k: DiffDriveKinematics, max_accel_m_s2: f64, seed: u64) -> Self {
        let tpm = k.gear_ratio / (2.0 * core::f64::consts::PI * k.wheel_radius_m);
        let m = Motor::new(MOTOR_TAU_S, max_accel_m_s2 * tpm);
        Self { k, left: m, right: m, truth: Truth::default(), rng: SimRng::new(seed), slip_std: SLIP_STD, wheel_travel_m: (0.0, 0.0) }
    }

    /// Motor turns per metre of wheel travel.
    pub fn turns_per_m(&self) -> f64 {
        self.k.gear_ratio / (2.0 * core::f64::consts::PI * self.k.wheel_radius_m)
    }

    /// The kinematics.
    pub fn kinematics(&self) -> &DiffDriveKinematics {
        &self.k
    }

    /// Advances by `dt` with motor velocity targets (turns/s, motor signs).
    pub fn step(&mut self, left_target_turns_s: f64, right_target_turns_s: f64, dt: f64) {
        self.left.step(left_target_turns_s, dt);
        self.right.step(right_target_turns_s, dt);
        let tpm = self.turns_per_m();
        let slip_l = 1.0 + self.slip_std * self.rng.normal();
        let slip_r = 1.0 + self.slip_std * self.rng.normal();
        let vl = self.left.vel_turns_s * self.k.left_direction.sign() / tpm * slip_l;
        let vr = self.right.vel_turns_s * self.k.right_direction.sign() / tpm * slip_r;
        self.wheel_travel_m.0 += vl * dt;
        self.wheel_travel_m.1 += vr * dt;
        let v = 0.5 * (vl + vr);
        let w = (vr - vl) / self.k.track_width_m;
        self.truth.integrate(v, 0.0, w, dt);
    }

    /// Motor targets for a body velocity (as the base's own controller computes them).
    pub fn motor_targets(&self, v_m_s: f64, w_rad_s: f64) -> (f64, f64) {
        let half = 0.5 * self.k.track_width_m;
        let tpm = self.turns_per_m();
        ((v_m_s - w_rad_s * half) * tpm * self.k.left_direction.sign(), (v_m_s + w_rad_s * half) * tpm * self.k.right_direction.sign())
    }

    /// Wheel travel measured by the encoders (motor rotation, no slip), m.
    pub fn encoder_travel_m(&self) -> (f64, f64) {
        let tpm = self.turns_per_m();
        (self.left.pos_turns * self.k.left_direction.sign() / tpm, self.right.pos_turns * self.k.right_direction.sign() / tpm)
    }
}

/// Velocity-tracking lag of the quadruped, s.
pub const GAIT_TAU_S: f64 = 0.25;

/// A quadruped under high-level velocity walking: lagged, acceleration-limited tracking of
/// the commanded velocity, lateral and yaw drift while walking, and its own drifting
/// odometry estimate (the robot's `position` and IMU yaw).
#[derive(Debug, Clone)]
pub struct QuadrupedPlant {
    /// The true state.
    pub truth: Truth,
    /// The robot's own estimate: x, y, yaw.
    pub estimate: (f64, f64, f64),
    vel: (f64, f64, f64),
    max_accel_m_s2: f64,
    rng: SimRng,
    yaw_drift_rad_s: f64,
    lateral_drift_m_s: f64,
    odom_scale: f64,
}

impl QuadrupedPlant {
    /// A plant with the given acceleration limit and seed.
    pub fn new(max_accel_m_s2: f64, seed: u64) -> Self {
        let mut rng = SimRng::new(seed);
        let yaw_drift_rad_s = 0.02 * rng.normal();
        let lateral_drift_m_s = 0.01 * rng.normal();
        let odom_scale = 1.0 + 0.03 * rng.normal();
        Self {
            truth: Truth::default(),
            estimate: (0.0, 0.0, 0.0),
            vel: (0.0, 0.0, 0.0),
            max_accel_m_s2,
            rng,
            yaw_drift_rad_s,
            lateral_drift_m_s,
            odom_scale,
        }
    }

    /// Advances by `dt` toward the commanded body velocity (`walking` false: standing).
    pub fn step(&mut self, cmd: (f64, f64, f64), walking: bool, dt: f64) {
        let target = if walking { cmd } else { (0.0, 0.0, 0.0) };
        let alpha = 1.0 - (-dt / GAIT_TAU_S).exp();
        let a = self.max_accel_m_s2 * dt;
        self.vel.0 += ((target.0 - self.vel.0) * alpha).clamp(-a, a);
        self.vel.1 += ((target.1 - self.vel.1) * alpha).clamp(-a, a);
        self.vel.2 += ((target.2 - self.vel.2) * alpha).clamp(-2.0 * a, 2.0 * a);
        let moving = walking && (self.vel.0.abs() + self.vel.1.abs() + self.vel.2.abs()) > 0.02;
        let (dvy, dwz) = if moving { (self.lateral_drift_m_s, self.yaw_drift_rad_s) } else { (0.0, 0.0) };
        let noise = if moving { 0.01 * self.rng.normal() } else { 0.0 };
        let (vx, vy, wz) = (self.vel.0 + noise, self.vel.1 + dvy, self.vel.2 + dwz);
        self.truth.integrate(vx, vy, wz, dt);
        // The robot's estimate: scaled leg odometry, IMU yaw with a slower drift.
        let (ex, ey, eyaw) = self.estimate;
        let eyaw2 = wrap_angle_rad(eyaw + (wz + 0.3 * dwz) * dt);
        let mid = eyaw + 0.5 * (eyaw2 - eyaw);
        let (svx, svy) = (self.vel.0 * self.odom_scale, self.vel.1 * self.odom_scale);
        self.estimate = (ex + (svx * mid.cos() - svy * mid.sin()) * dt, ey + (svx * mid.sin() + svy * mid.cos()) * dt, eyaw2);
    }

    /// The body velocity the robot reports (forward, left, yaw rate).
    pub fn reported_velocity(&self) -> (f64, f64, f64) {
        (self.vel.0 * self.odom_scale, self.vel.1 * self.odom_scale, self.vel.2 + 0.3 * self.yaw_drift_rad_s)
    }
}

/// The true pose as CSV (`t_s,x_m,y_m,yaw_rad,vx_m_s,vy_m_s,yaw_rate_rad_s,unix_s`), one row
/// per `every_s` of simulation time, flushed once a second. `unix_s` is the wall clock when the
/// row was written (µs), so the truth lines up with other logs of the same machine (candump).
pub struct TruthLog {
    out: Option<std::io::BufWriter<std::fs::File>>,
    every_s: f64,
    next_t_s: f64,
    last_flush_s: f64,
}

impl TruthLog {
    /// A log to `path` (None: no log).
    pub fn create(path: Option<&Path>, every_s: f64) -> std::io::Result<Self> {
        let out = match path {
            Some(p) => {
                let mut w = std::io::BufWriter::new(std::fs::File::create(p)?);
                writeln!(w, "t_s,x_m,y_m,yaw_rad,vx_m_s,vy_m_s,yaw_rate_rad_s,unix_s")?;
                Some(w)
            }
            None => None,
        };
        Ok(Self { out, every_s, next_t_s: 0.0, last_flush_s: 0.0 })
    }

    /// Records `t` if a row is due.
    pub fn record(&mut self, t: &Truth) {
        let Some(w) = &mut self.out else { return };
        if t.t_s + 1e-9 < self.next_t_s {
            return;
        }
        self.next_t_s = t.t_s + self.every_s;
        let unix_s = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64());
        let r = writeln!(
            w,
            "{:.4},{:.5},{:.5},{:.5},{:.4},{:.4},{:.4},{:.6}",
            t.t_s, t.x_m, t.y_m, t.yaw_rad, t.vx_m_s, t.vy_m_s, t.yaw_rate_rad_s, unix_s
        );
        if r.is_err() || t.t_s - self.last_flush_s >= 1.0 {
            self.last_flush_s = t.t_s;
            if w.flush().is_err() {
                tracing::warn!("sim: truth log write failed; logging stops");
                self.out = None;
            }
        }
    }

    /// Flushes.
    pub fn flush(&mut self) {
        if let Some(w) = &mut self.out {
            let _ = w.flush();
        }
    }
}

/// Shared between a running simulator and whoever controls it (tests, the CLI).
#[derive(Debug, Default)]
pub struct SimControl {
    /// Stop the simulator.
    pub stop: std::sync::atomic::AtomicBool,
    /// Stop answering and transmitting (a controller that went silent); input is drained.
    pub paused: std::sync::atomic::AtomicBool,
    /// Raise the controller's own fault (ODrive: a motor error on both axes that clearing does
    /// not remove while set; AgileX: emergency stop); the plant stops.
    pub inject_fault: std::sync::atomic::AtomicBool,
    /// Stop sending heartbeats only (ODrive 0x001, AgileX 0x211 system state) while the
    /// controller keeps obeying commands and sending feedback: a lost heartbeat as the driver
    /// must detect it.
    pub heartbeat_silent: std::sync::atomic::AtomicBool,
    truth: Mutex<Truth>,
}

impl SimControl {
    /// A new control block.
    pub fn new() -> std::sync::Arc<Self> {
        std::sync::Arc::new(Self::default())
    }

    /// The latest true state.
    pub fn truth(&self) -> Truth {
        *self.truth.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Publishes the true state.
    pub fn set_truth(&self, t: Truth) {
        *self.truth.lock().unwrap_or_else(|p| p.into_inner()) = t;
    }

    /// Whether stop was requested.
    pub fn stopping(&self) -> bool {
        self.stop.load(std::sync::atomic::Ordering::SeqCst)
    }

    /// Whether a controller fault is being injected.
    pub fn fault_injected(&self) -> bool {
        self.inject_fault.load(std::sync::atomic::Ordering::SeqCst)
    }

    /// Whether paused.
    pub fn is_paused(&self) -> bool {
        self.paused.load(std::sync::atomic::Ordering::SeqCst)
    }

    /// Whether heartbeats are suppressed.
    pub fn heartbeat_silent(&self) -> bool {
        self.heartbeat_silent.load(std::sync::atomic::Ordering::SeqCst)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hw_config::robot::Direction;

    #[test]
    fn motor_lags_and_respects_accel_limit() {
        let mut m = Motor::new(0.05, 10.0);
        m.step(100.0, 0.01);
        assert!((m.vel_turns_s - 0.1).abs() < 1e-9); // accel-limited
        let mut m = Motor::new(0.05, 1e9);
        for _ in 0..100 {
            m.step(1.0, 0.001);
        }
        assert!((m.vel_turns_s - (1.0 - (-2.0f64).exp())).abs() < 1e-3); // 2 τ
        assert_eq!(Motor { pos_turns: 0.99999, ..m }.encoder_turns(8192.0), 8191.0 / 8192.0);
    }

    #[test]
    fn diff_drive_plant_drives_straight_with_seeded_slip() {
        let k = DiffDriveKinematics {
            wheel_radius_m: 0.1,
            track_width_m: 0.4,
            gear_ratio: 1.0,
            left_direction: Direction::Forward,
            right_direction: Direction::Reversed,
        };
        let mut a = DiffDrivePlant::new(k, 2.0, 7);
        let mut b = DiffDrivePlant::new(k, 2.0, 7);
        let (l, r) = a.motor_targets(0.5, 0.0);
        assert!(l > 0.0 && r < 0.0);
        for _ in 0..2000 {
            a.step(l, r, 0.001);
            b.step(l, r, 0.001);
        }
        assert_eq!(a.truth, b.truth); // same seed, same run
        assert!((a.truth.x_m - 0.95).abs() < 0.05, "{:?}", a.truth);
        assert!(a.truth.y_m.abs() < 0.05);
    }

    #[test]
    fn quadruped_tracks_with_lag_and_drift() {
        let mut q = QuadrupedPlant::new(1.0, 3);
        for _ in 0..1000 {
            q.step((0.5, 0.0, 0.0), true, 0.002);
        }
        assert!(q.truth.vx_m_s > 0.4 && q.truth.vx_m_s < 0.55, "{:?}", q.truth);
        assert!(q.truth.x_m > 0.5 && q.truth.x_m < 1.0);
        assert!((q.estimate.0 - q.truth.x_m).abs() > 1e-4); // estimate drifts from truth
    }
}
