//! 100 Hz loop jitter, |interval − 10 ms|, for `DTN_BENCH_SECS` (default 60) s. Four loops run
//! side by side in one process (same machine, same load), their phases 2.5 ms apart:
//!
//! * `old: WaitSet relative timeout` — the follower's previous wait: absolute bookkeeping, but
//!   the sleep is `WaitSet::wait_and_process_once_with_timeout(next − now)`, i.e. `epoll_wait`
//!   with the timeout rounded up to whole milliseconds;
//! * `new: DeadlineWaiter` — the same empty loop on the new wait (timerfd at the absolute deadline);
//! * `follower` — the real `follower::process::run_with` at `rate_hz = 100` (simulated odometry at
//!   100 Hz), intervals taken from its `dtn/follower_status` stamps, no spin;
//! * `follower spin` — the same with `spin = DTN_BENCH_SPIN_US` (default 200) µs; its CPU cost
//!   (time spun / wall time, in % of one core) is printed.
//!
//! `DTN_BENCH_REALTIME` (`off` default, `try`, `require`) applies the runtime's `--realtime` to
//! every loop thread. Prints p50 / p99 / p99.9 / max next to the goal (p99 ≤ 0.5 ms, idle machine)
//! and the load average.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // bench code

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use hw_config::{RobotConfig, profiles};
use iceoryx2::prelude::{CallbackProgression, SignalHandlingMode, WaitSetBuilder};
use robot_runtime::clock::{MonotonicClock, monotonic_now_ns};
use robot_runtime::follower::process::LoopStats;
use robot_runtime::ipc::{Ipc, IpcContext, IpcSettings, Topic};
use robot_runtime::realtime::{DeadlineWaiter, RealtimeMode, RealtimeOptions, apply_to_current_thread};
use shared_types::ipc::{Control, FollowerStatus, Odometry};

const PERIOD: u64 = 10_000_000;
const GOAL_P99_MS: f64 = 0.5;

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg").map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" ")).unwrap_or_default()
}

/// |interval − period| in ns, sorted, skipping the first 10 intervals (start-up).
fn deviations(stamps: &[u64]) -> Vec<u64> {
    let mut d: Vec<u64> = stamps.windows(2).skip(10).map(|w| (w[1] - w[0]).abs_diff(PERIOD)).collect();
    d.sort_unstable();
    d
}

fn pct(v: &[u64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v[((v.len() as f64 - 1.0) * q).round() as usize] as f64 / 1e6
}

/// An empty 100 Hz loop that waits like the old follower (or like the new one) until `end`.
fn peer_loop(old: bool, settings: IpcSettings, rt: RealtimeOptions, phase: u64, end: u64) -> Vec<u64> {
    let ctx = IpcContext::open(if old { "bench_old" } else { "bench_new" }, &settings).unwrap();
    // A listener attached as in the follower (nobody publishes on it).
    let control = ctx.subscriber::<Control>(Topic::Control).unwrap();
    apply_to_current_thread("bench_peer", &rt, rt.priority).unwrap();
    let mut stamps = Vec::with_capacity(8192);
    let mut next = monotonic_now_ns() + phase;
    if old {
        let ws = WaitSetBuilder::new().signal_handling_mode(SignalHandlingMode::Disabled).create::<Ipc>().unwrap();
        let _g = ws.attach_notification(control.listener()).unwrap();
        while monotonic_now_ns() < end {
            let now = monotonic_now_ns();
            if now < next {
                let _ = ws.wait_and_process_once_with_timeout(|_| CallbackProgression::Stop, Duration::from_nanos(next - now));
            }
            if monotonic_now_ns() >= next {
                stamps.push(monotonic_now_ns());
                next += PERIOD;
            }
        }
    } else {
        let w = DeadlineWaiter::new(Duration::ZERO).unwrap();
        let _g = w.attach(control.listener()).unwrap();
        while monotonic_now_ns() < end {
            w.wait_until(next);
            if monotonic_now_ns() >= next {
                stamps.push(monotonic_now_ns());
                next += PERIOD;
            }
        }
    }
    stamps
}

/// The real follower at 100 Hz with its own IPC root; returns its status stamps and loop stats.
fn follower(rt: RealtimeOptions, phase: u64, end: u64) -> (Vec<u64>, LoopStats, u64) {
    let s = IpcSettings::unique_for_test(&format!("jit{}", rt.spin.as_micros()));
    let mut cfg = RobotConfig::from_toml_str(profiles::ROBOT_UGV_ODRIVE, "ugv-odrive.toml").unwrap();
    cfg.follower.rate_hz = 100.0;
    let stop = Arc::new(AtomicBool::new(false));
    let ctx = IpcContext::open("bench_observer", &s).unwrap();
    let sub = ctx.subscriber::<FollowerStatus>(Topic::FollowerStatus).unwrap();
    std::thread::sleep(Duration::from_nanos(phase));
    let (ss, st) = (s.clone(), stop.clone());
    let f = std::thread::spawn(move || robot_runtime::follower::process::run_with(&cfg, &ss, &MonotonicClock, &st, &rt).unwrap());
    let (ss, st) = (s.clone(), stop.clone());
    let odom = std::thread::spawn(move || {
        let ctx = IpcContext::open("bench_odom", &ss).unwrap();
        let mut p = ctx.publisher::<Odometry>(Topic::Odom).unwrap();
        let mut next = monotonic_now_ns() + PERIOD / 2;
        while !st.load(Ordering::Relaxed) {
            next += PERIOD;
            robot_runtime::ipc::sleep_until_ns(next);
            p.publish(Odometry::default(), monotonic_now_ns()).unwrap();
        }
    });
    let mut stamps = Vec::with_capacity(8192);
    while monotonic_now_ns() < end {
        sub.wait(Duration::from_millis(50));
        sub.drain(|f| stamps.push(f.timestamp_ns)).unwrap();
    }
    stop.store(true, Ordering::Relaxed);
    let stats = f.join().unwrap();
    let _ = odom.join();
    (stamps, stats, sub.counters().lost)
}

fn main() {
    let secs: f64 = std::env::var("DTN_BENCH_SECS").ok().and_then(|v| v.parse().ok()).unwrap_or(60.0);
    let spin_us: u64 = std::env::var("DTN_BENCH_SPIN_US").ok().and_then(|v| v.parse().ok()).unwrap_or(200);
    let mode = match std::env::var("DTN_BENCH_REALTIME").as_deref() {
        Ok("try") => RealtimeMode::Try,
        Ok("require") => RealtimeMode::Require,
        _ => RealtimeMode::Off,
    };
    let rt = RealtimeOptions { mode, ..Default::default() };
    let rt_spin = RealtimeOptions { spin: Duration::from_micros(spin_us), ..rt };
    println!("loop_jitter: 100 Hz, |interval-10ms| over {secs:.0} s, realtime {}; load average before: {}", mode.as_arg(), loadavg());
    let end = monotonic_now_ns() + (secs * 1e9) as u64;
    let s = IpcSettings::unique_for_test("jitpeers");
    let (s1, s2) = (s.clone(), s.clone());
    let old = std::thread::spawn(move || peer_loop(true, s1, rt, 0, end));
    let new = std::thread::spawn(move || peer_loop(false, s2, rt, PERIOD / 4, end));
    let f0 = std::thread::spawn(move || follower(rt, PERIOD / 2, end));
    let f1 = std::thread::spawn(move || follower(rt_spin, 3 * PERIOD / 4, end));
    let old = old.join().unwrap();
    let new = new.join().unwrap();
    let (f0_stamps, f0_stats, f0_lost) = f0.join().unwrap();
    let (f1_stamps, f1_stats, f1_lost) = f1.join().unwrap();
    println!(
        "  {:<34} {:>6} {:>8} {:>8} {:>8} {:>8} {:>9}  goal p99 <= {GOAL_P99_MS} ms",
        "loop", "n", "p50 ms", "p99 ms", "p99.9 ms", "max ms", "overruns"
    );
    let row = |label: &str, stamps: &[u64], overruns: Option<u64>, extra: String, judged: bool| {
        let d = deviations(stamps);
        let p99 = pct(&d, 0.99);
        println!(
            "  {:<34} {:>6} {:>8.3} {:>8.3} {:>8.3} {:>8.3} {:>9}  {}{}",
            label,
            d.len(),
            pct(&d, 0.5),
            p99,
            pct(&d, 0.999),
            pct(&d, 1.0),
            overruns.map_or("-".into(), |o| o.to_string()),
            if judged { if p99 <= GOAL_P99_MS { "met" } else { "MISSED" } } else { "(peer)" },
            extra
        );
    };
    row("old: WaitSet relative timeout", &old, None, String::new(), false);
    row("new: DeadlineWaiter (timerfd)", &new, None, String::new(), false);
    row("follower (new wait, no spin)", &f0_stamps, Some(f0_stats.overruns), format!("  lost_status={f0_lost}"), true);
    let cost = f1_stats.spun_ns as f64 / (secs * 1e9) * 100.0;
    row(
        &format!("follower (new wait, spin {spin_us} us)"),
        &f1_stamps,
        Some(f1_stats.overruns),
        format!("  lost_status={f1_lost} spin cost {cost:.2} % of a core"),
        true,
    );
    println!("  load average after: {}", loadavg());
}
