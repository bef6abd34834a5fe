//! What the recorder costs the control path, against no recorder, in one run: the real
//! follower (`follower::process::run_with`, 100 Hz, simulated odometry at 100 Hz) publishes on
//! `dtn/cmd`; a driver stand-in waits on it as `dtn-robot driver` does (the event listener,
//! then the queue) and measures follower→driver latency (receive time − the command's stamp);
//! the follower's loop jitter is |interval − 10 ms| of its `dtn/follower_status` stamps. The
//! recorder (`recorder::run`, a real MCAP file under the temp folder) is switched on and off in
//! alternating blocks of `DTN_BENCH_BLOCK_SECS` (default 5) for `DTN_BENCH_SECS` (default 60)
//! in all, so both conditions see the same machine; samples in the first 0.5 s of a block are
//! left out (the recorder opening its ports).
//!
//! Prints, for each condition, n / p50 / p99 / p99.9 / max of both figures and the ratio
//! with/without, the recorder's messages and drops, and the load average.
//! `cargo bench -p robot-runtime --bench recorder_cost`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // bench code

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use hw_config::{RobotConfig, profiles};
use robot_runtime::clock::{MonotonicClock, monotonic_now_ns};
use robot_runtime::ipc::{IpcContext, IpcSettings, Topic};
use robot_runtime::realtime::RealtimeOptions;
use robot_runtime::recorder::{RecordOptions, Target};
use shared_types::ipc::{FollowerStatus, Odometry, VelocityCommand};

const PERIOD: u64 = 10_000_000;
const SETTLE_NS: u64 = 500_000_000;

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg").map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" ")).unwrap_or_default()
}

fn pct(v: &[u64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v[((v.len() as f64 - 1.0) * q).round() as usize] as f64 / 1e3
}

/// Which blocks had the recorder on: `(start, end, on)`, monotonic ns.
type Blocks = Arc<Mutex<Vec<(u64, u64, bool)>>>;

fn on_at(blocks: &[(u64, u64, bool)], t: u64) -> Option<bool> {
    blocks.iter().find(|(s, e, _)| t >= s + SETTLE_NS && t < *e).map(|b| b.2)
}

fn main() {
    let secs: f64 = std::env::var("DTN_BENCH_SECS").ok().and_then(|v| v.parse().ok()).unwrap_or(60.0);
    let block: f64 = std::env::var("DTN_BENCH_BLOCK_SECS").ok().and_then(|v| v.parse().ok()).unwrap_or(5.0);
    println!("recorder_cost: follower 100 Hz, recorder on/off in {block:.0} s blocks over {secs:.0} s; load average before: {}", loadavg());
    let s = IpcSettings::unique_for_test("reccost");
    let mut cfg = RobotConfig::from_toml_str(profiles::ROBOT_UGV_ODRIVE, "ugv-odrive.toml").unwrap();
    cfg.follower.rate_hz = 100.0;
    let stop = Arc::new(AtomicBool::new(false));

    let (ss, st, c) = (s.clone(), stop.clone(), cfg.clone());
    let follower = std::thread::spawn(move || robot_runtime::follower::process::run_with(&c, &ss, &MonotonicClock, &st, &RealtimeOptions::default()).unwrap());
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
    // The driver stand-in: wait, then read, as IoxDriverIpc does.
    let (ss, st) = (s.clone(), stop.clone());
    let driver = std::thread::spawn(move || {
        let ctx = IpcContext::open("bench_driver", &ss).unwrap();
        let sub = ctx.subscriber::<VelocityCommand>(Topic::Cmd).unwrap();
        let mut lat = Vec::with_capacity(16_384);
        while !st.load(Ordering::Relaxed) {
            sub.wait(Duration::from_millis(50));
            let now = monotonic_now_ns();
            sub.drain(|c| lat.push((c.timestamp_ns, now.saturating_sub(c.timestamp_ns)))).unwrap();
        }
        lat
    });
    let (ss, st) = (s.clone(), stop.clone());
    let observer = std::thread::spawn(move || {
        let ctx = IpcContext::open("bench_observer", &ss).unwrap();
        let sub = ctx.subscriber::<FollowerStatus>(Topic::FollowerStatus).unwrap();
        let mut stamps = Vec::with_capacity(16_384);
        while !st.load(Ordering::Relaxed) {
            sub.wait(Duration::from_millis(50));
            sub.drain(|f| stamps.push(f.timestamp_ns)).unwrap();
        }
        stamps
    });

    let blocks: Blocks = Arc::new(Mutex::new(Vec::new()));
    let file = std::env::temp_dir().join(format!("dtn-recorder-cost-{}.mcap", std::process::id()));
    let end = monotonic_now_ns() + (secs * 1e9) as u64;
    let mut on = false;
    let (mut recorded, mut dropped, mut lost) = (0u64, 0u64, 0u64);
    std::thread::sleep(Duration::from_millis(500));
    while monotonic_now_ns() < end {
        let start = monotonic_now_ns();
        let block_end = (start + (block * 1e9) as u64).min(end);
        if on {
            let rec_stop = Arc::new(AtomicBool::new(false));
            let (ss, rs, c, f) = (s.clone(), rec_stop.clone(), cfg.clone(), file.clone());
            let rec = std::thread::spawn(move || robot_runtime::recorder::run(&c, &ss, &RecordOptions { target: Target::File(f), duration: None }, &rs).unwrap());
            robot_runtime::ipc::sleep_until_ns(block_end);
            rec_stop.store(true, Ordering::Relaxed);
            let summary = rec.join().unwrap();
            recorded += summary.messages.values().sum::<u64>();
            dropped += summary.dropped;
            lost += summary.lost;
        } else {
            robot_runtime::ipc::sleep_until_ns(block_end);
        }
        blocks.lock().unwrap().push((start, monotonic_now_ns(), on));
        on = !on;
    }
    stop.store(true, Ordering::Relaxed);
    let stats = follower.join().unwrap();
    let _ = odom.join();
    let lat = driver.join().unwrap();
    let stamps = observer.join().unwrap();
    let _ = std::fs::remove_file(&file);
    let blocks = blocks.lock().unwrap().clone();

    let mut jitter: [Vec<u64>; 2] = [Vec::new(), Vec::new()];
    for w in stamps.windows(2) {
        if let (Some(a), Some(b)) = (on_at(&blocks, w[0]), on_at(&blocks, w[1]))
            && a == b
        {
            jitter[usize::from(a)].push((w[1] - w[0]).abs_diff(PERIOD));
        }
    }
    let mut latency: [Vec<u64>; 2] = [Vec::new(), Vec::new()];
    for &(stamp, l) in &lat {
        if let Some(a) = on_at(&blocks, stamp) {
            latency[usize::from(a)].push(l);
        }
    }
    for v in jitter.iter_mut().chain(latency.iter_mut()) {
        v.sort_unstable();
    }
    println!("  {:<40} {:>6} {:>9} {:>9} {:>9} {:>9}", "figure (us)", "n", "p50", "p99", "p99.9", "max");
    let row = |label: &str, v: &[u64]| println!("  {:<40} {:>6} {:>9.1} {:>9.1} {:>9.1} {:>9.1}", label, v.len(), pct(v, 0.5), pct(v, 0.99), pct(v, 0.999), pct(v, 1.0));
    row("follower loop jitter, no recorder", &jitter[0]);
    row("follower loop jitter, recorder on", &jitter[1]);
    row("follower->driver latency, no recorder", &latency[0]);
    row("follower->driver latency, recorder on", &latency[1]);
    let ratio = |a: &[u64], b: &[u64], q: f64| pct(b, q) / pct(a, q);
    println!(
        "  ratio on/off: jitter p50 {:.2} p99 {:.2}; latency p50 {:.2} p99 {:.2}",
        ratio(&jitter[0], &jitter[1], 0.5),
        ratio(&jitter[0], &jitter[1], 0.99),
        ratio(&latency[0], &latency[1], 0.5),
        ratio(&latency[0], &latency[1], 0.99)
    );
    println!("  follower overruns {}; recorder: {recorded} messages, {dropped} dropped, {lost} lost on IPC", stats.overruns);
    println!("  load average after: {}", loadavg());
}
