//! follower → driver IPC latency, one way, two processes: the parent publishes at 1 kHz,
//! stamped with CLOCK_MONOTONIC just before sending; the child (this binary re-executed) waits
//! and measures receive time − stamp. Two peers in the same run, for each real-time mode:
//!
//! * `iceoryx2 dtn/cmd` — the runtime's own path: `Publisher::publish` (loan, copy, send, notify)
//!   → the driver's `IoxDriverIpc::wait` + `take_command`, as `dtn-robot driver` runs it;
//! * `iceoryx2 + command spin` — the same with the driver's command spin (`--cmd-spin-us`,
//!   here `DTN_BENCH_CMD_SPIN_US`, default 200, as the systemd unit runs it): the driver polls the queue from `spin` before to
//!   `spin` after the next command is due; its CPU cost (% of one core at 1 kHz) is printed;
//! * `unix datagram` — the same 64-byte command through a plain Unix datagram socket (blocking
//!   `recv`), the floor the kernel's wake-up path allows.
//!
//! * `pair` — the project's path and **raw iceoryx2** publish/subscribe (a bare service of
//!   the same payload: `send_copy` + `notify`, `timed_wait` + `receive`, none of the
//!   project's wrappers) between the *same two processes* in the same run, in alternating
//!   blocks of 1 000 samples, so both see the same machine: the ratio of their p50 and p99 is
//!   the project's own cost, whatever the VM does to both.
//!
//! Prints p50 / p99 / p99.9 / max next to the goal (p99 ≤ 20 µs), the receiver's skipped
//! samples (superseded or lost), the sender's own time in its send call (part of the latency),
//! and the load average.
//! `cargo bench -p robot-runtime --bench ipc_latency`; env `DTN_BENCH_SAMPLES` (default 10000),
//! `DTN_BENCH_MODES` (default `off,try`: `--realtime` of both processes; the receiver runs one
//! priority step above the sender, as the driver does above the follower).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // bench code

use std::io::{BufRead, BufReader};
use std::os::unix::net::UnixDatagram;
use std::process::{Command, Stdio};
use std::time::Duration;

use robot_runtime::clock::monotonic_now_ns;
use robot_runtime::drivers::DriverIpc;
use iceoryx2::prelude::ServiceName;
use robot_runtime::ipc::{Ipc, IoxDriverIpc, IpcContext, IpcSettings, Topic};
use robot_runtime::realtime::{RealtimeMode, RealtimeOptions, apply_to_current_thread};
use shared_types::ipc::VelocityCommand;

const GOAL_P99_US: f64 = 20.0;

fn mode_from(s: &str) -> RealtimeMode {
    match s {
        "try" => RealtimeMode::Try,
        "require" => RealtimeMode::Require,
        _ => RealtimeMode::Off,
    }
}

fn rt(mode: RealtimeMode) -> RealtimeOptions {
    RealtimeOptions { mode, ..Default::default() }
}

fn child(peer: &str, n: usize, mode: RealtimeMode) {
    let opts = rt(mode);
    let mut lat = Vec::with_capacity(n);
    let mut skipped = 0u64;
    let mut spun_ns = 0u64;
    let started = monotonic_now_ns();
    if peer == "pair" {
        pair_child(n, &opts);
        return;
    }
    if peer.starts_with("iox") {
        let s = IpcSettings { root: std::env::var("DTN_BENCH_ROOT").unwrap(), prefix: std::env::var("DTN_BENCH_PREFIX").unwrap() };
        let ctx = IpcContext::open("bench_driver", &s).unwrap();
        let mut ipc = IoxDriverIpc::open(&ctx).unwrap();
        apply_to_current_thread("bench_driver", &opts, opts.priority + 1).unwrap();
        if peer == "iox-spin" {
            let us = std::env::var("DTN_BENCH_CMD_SPIN_US").ok().and_then(|v| v.parse().ok()).unwrap_or(200);
            ipc.set_command_spin(1_000_000, Duration::from_micros(us));
        }
        println!("READY");
        let mut idle = 0;
        while lat.len() < n && idle < 5 {
            ipc.wait(1_000_000_000);
            match ipc.take_command() {
                Some(c) => {
                    lat.push(monotonic_now_ns().saturating_sub(c.timestamp_ns));
                    idle = 0;
                }
                None => idle += 1,
            }
        }
        let c = ipc.command_counters();
        skipped = c.superseded + c.lost;
        spun_ns = ipc.spun_ns();
    } else {
        let path = std::env::var("DTN_BENCH_SOCK").unwrap();
        let sock = UnixDatagram::bind(&path).unwrap();
        sock.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        apply_to_current_thread("bench_driver", &opts, opts.priority + 1).unwrap();
        println!("READY");
        let mut buf = [0u8; 64];
        while lat.len() < n {
            let Ok(len) = sock.recv(&mut buf) else { break };
            let now = monotonic_now_ns();
            assert_eq!(len, 64);
            lat.push(now.saturating_sub(u64::from_le_bytes(buf[..8].try_into().unwrap())));
        }
        let _ = std::fs::remove_file(&path);
    }
    for l in lat {
        println!("{l}");
    }
    let cost = spun_ns as f64 / (monotonic_now_ns() - started) as f64 * 100.0;
    println!("DONE {skipped} {cost:.1}");
}

/// Samples per block of the `pair` peer (the project's path and raw iceoryx2 alternate).
const PAIR_BLOCK: usize = 1000;
/// `vx_m_s` of the marker that ends a block.
const BLOCK_END: f32 = -1.0;

/// The raw iceoryx2 service of the `pair` peer: a bare publish-subscribe service of the same
/// payload plus an event service for the wake-up, as iceoryx2's own examples build them.
struct Raw {
    _pubsub: iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, VelocityCommand, ()>,
    _event: iceoryx2::service::port_factory::event::PortFactory<Ipc>,
    publisher: Option<iceoryx2::port::publisher::Publisher<Ipc, VelocityCommand, ()>>,
    notifier: Option<iceoryx2::port::notifier::Notifier<Ipc>>,
    subscriber: Option<iceoryx2::port::subscriber::Subscriber<Ipc, VelocityCommand, ()>>,
    listener: Option<iceoryx2::port::listener::Listener<Ipc>>,
}

impl Raw {
    fn open(ctx: &IpcContext, sending: bool) -> Self {
        let name: ServiceName = format!("{}/bench_raw_cmd", ctx.settings().root).as_str().try_into().unwrap();
        let ev_name: ServiceName = format!("{}/bench_raw_cmd_event", ctx.settings().root).as_str().try_into().unwrap();
        let pubsub = ctx.node().service_builder(&name).publish_subscribe::<VelocityCommand>().open_or_create().unwrap();
        let event = ctx.node().service_builder(&ev_name).event().open_or_create().unwrap();
        let (publisher, notifier, subscriber, listener) = if sending {
            (Some(pubsub.publisher_builder().create().unwrap()), Some(event.notifier_builder().create().unwrap()), None, None)
        } else {
            (None, None, Some(pubsub.subscriber_builder().create().unwrap()), Some(event.listener_builder().create().unwrap()))
        };
        Self { _pubsub: pubsub, _event: event, publisher, notifier, subscriber, listener }
    }
}

/// The receiving side of `pair`: blocks alternate raw iceoryx2 (even) and the project's
/// `IoxDriverIpc` (odd); each ends with a marker sample.
fn pair_child(n: usize, opts: &RealtimeOptions) {
    let s = IpcSettings { root: std::env::var("DTN_BENCH_ROOT").unwrap(), prefix: std::env::var("DTN_BENCH_PREFIX").unwrap() };
    let ctx = IpcContext::open("bench_driver", &s).unwrap();
    let mut ipc = IoxDriverIpc::open(&ctx).unwrap();
    let raw = Raw::open(&ctx, false);
    apply_to_current_thread("bench_driver", opts, opts.priority + 1).unwrap();
    println!("READY");
    let (mut lat_raw, mut lat_proj) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let blocks = 2 * n.div_ceil(PAIR_BLOCK);
    let (sub, lis) = (raw.subscriber.as_ref().unwrap(), raw.listener.as_ref().unwrap());
    for b in 0..blocks {
        let mut idle = 0;
        'block: while idle < 5 {
            if b % 2 == 0 {
                let _ = lis.timed_wait(|_| {}, Duration::from_secs(1));
                let mut got = false;
                while let Ok(Some(sample)) = sub.receive() {
                    let c = *sample.payload();
                    drop(sample);
                    got = true;
                    if c.vx_m_s == BLOCK_END {
                        break 'block;
                    }
                    lat_raw.push(monotonic_now_ns().saturating_sub(c.timestamp_ns));
                }
                idle = if got { 0 } else { idle + 1 };
            } else {
                ipc.wait(1_000_000_000);
                match ipc.take_command() {
                    Some(c) if c.vx_m_s == BLOCK_END => break 'block,
                    Some(c) => {
                        lat_proj.push(monotonic_now_ns().saturating_sub(c.timestamp_ns));
                        idle = 0;
                    }
                    None => idle += 1,
                }
            }
        }
    }
    for l in lat_raw {
        println!("R {l}");
    }
    for l in lat_proj {
        println!("P {l}");
    }
    println!("DONE 0 0");
}

/// The sending side of `pair`: returns sorted (raw, project) latencies from the same two
/// processes.
fn run_pair(n: usize, mode: RealtimeMode) -> (Vec<u64>, Vec<u64>) {
    let s = IpcSettings::unique_for_test("latpair");
    let mut c = Command::new(std::env::current_exe().unwrap())
        .env("DTN_BENCH_CHILD", "pair")
        .env("DTN_BENCH_CHILD_MODE", mode.as_arg())
        .env("DTN_BENCH_ROOT", &s.root)
        .env("DTN_BENCH_PREFIX", &s.prefix)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(c.stdout.take().unwrap()).lines();
    assert_eq!(lines.next().unwrap().unwrap(), "READY");
    let ctx = IpcContext::open("bench_follower", &s).unwrap();
    let mut publ = ctx.publisher::<VelocityCommand>(Topic::Cmd).unwrap();
    let raw = Raw::open(&ctx, true);
    let (rp, rn) = (raw.publisher.as_ref().unwrap(), raw.notifier.as_ref().unwrap());
    std::thread::sleep(Duration::from_millis(200));
    let cmd = VelocityCommand { vx_m_s: 0.1, mode: 1, ..Default::default() };
    let blocks = 2 * n.div_ceil(PAIR_BLOCK);
    let mut seq = 0u64;
    for b in 0..blocks {
        let mut next = monotonic_now_ns();
        for i in 0..=PAIR_BLOCK {
            next += 1_000_000;
            robot_runtime::ipc::sleep_until_ns(next);
            let mut v = cmd;
            if i == PAIR_BLOCK {
                v.vx_m_s = BLOCK_END;
            }
            let t0 = monotonic_now_ns();
            if b % 2 == 0 {
                seq += 1;
                v.seq = seq;
                v.timestamp_ns = t0;
                rp.send_copy(v).unwrap();
                let _ = rn.notify();
            } else {
                publ.publish(v, t0).unwrap();
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let (mut raw_lat, mut proj_lat) = (Vec::new(), Vec::new());
    for l in lines {
        let l = l.unwrap();
        if l.starts_with("DONE") {
            break;
        }
        if let Some(v) = l.strip_prefix("R ") {
            raw_lat.push(v.parse().unwrap());
        } else if let Some(v) = l.strip_prefix("P ") {
            proj_lat.push(v.parse().unwrap());
        }
    }
    let _ = c.wait();
    raw_lat.sort_unstable();
    proj_lat.sort_unstable();
    (raw_lat, proj_lat)
}

fn pct(v: &[u64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let i = ((v.len() as f64 - 1.0) * p).round() as usize;
    v[i.min(v.len() - 1)] as f64 / 1000.0
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg").map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" ")).unwrap_or_default()
}

/// Runs one peer: returns sorted latencies (ns), the samples the receiver skipped, and the
/// sorted time the sender spent in its send call (ns; part of the latency).
fn run_peer(peer: &str, n: usize, mode: RealtimeMode) -> (Vec<u64>, String, Vec<u64>) {
    let s = IpcSettings::unique_for_test(&format!("lat{peer}"));
    let sock = format!("/tmp/dtn-bench-lat-{}-{peer}.sock", std::process::id());
    let _ = std::fs::remove_file(&sock);
    let mut c = Command::new(std::env::current_exe().unwrap())
        .env("DTN_BENCH_CHILD", peer)
        .env("DTN_BENCH_CHILD_MODE", mode.as_arg())
        .env("DTN_BENCH_ROOT", &s.root)
        .env("DTN_BENCH_PREFIX", &s.prefix)
        .env("DTN_BENCH_SOCK", &sock)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(c.stdout.take().unwrap()).lines();
    assert_eq!(lines.next().unwrap().unwrap(), "READY");
    let cmd = VelocityCommand { vx_m_s: 0.1, mode: 1, ..Default::default() };
    let period = 1_000_000u64;
    let mut send = Vec::with_capacity(n);
    if peer.starts_with("iox") {
        let ctx = IpcContext::open("bench_follower", &s).unwrap();
        let mut publ = ctx.publisher::<VelocityCommand>(Topic::Cmd).unwrap();
        std::thread::sleep(Duration::from_millis(200));
        let mut next = monotonic_now_ns();
        for _ in 0..n {
            next += period;
            robot_runtime::ipc::sleep_until_ns(next);
            let t0 = monotonic_now_ns();
            publ.publish(cmd, t0).unwrap();
            send.push(monotonic_now_ns() - t0);
        }
    } else {
        let tx = UnixDatagram::unbound().unwrap();
        tx.connect(&sock).unwrap();
        std::thread::sleep(Duration::from_millis(200));
        let mut buf = [0u8; 64];
        buf[8..12].copy_from_slice(&cmd.vx_m_s.to_le_bytes());
        let mut next = monotonic_now_ns();
        for _ in 0..n {
            next += period;
            robot_runtime::ipc::sleep_until_ns(next);
            let t0 = monotonic_now_ns();
            buf[..8].copy_from_slice(&t0.to_le_bytes());
            tx.send(&buf).unwrap();
            send.push(monotonic_now_ns() - t0);
        }
    }
    let mut lat: Vec<u64> = Vec::new();
    let mut skipped = String::new();
    for l in lines {
        let l = l.unwrap();
        if let Some(rest) = l.strip_prefix("DONE ") {
            skipped = rest.to_string();
            break;
        }
        lat.push(l.parse().unwrap());
    }
    let _ = c.wait();
    lat.sort_unstable();
    send.sort_unstable();
    (lat, skipped, send)
}

fn main() {
    let n: usize = std::env::var("DTN_BENCH_SAMPLES").ok().and_then(|v| v.parse().ok()).unwrap_or(10_000);
    if let Ok(peer) = std::env::var("DTN_BENCH_CHILD") {
        child(&peer, n, mode_from(&std::env::var("DTN_BENCH_CHILD_MODE").unwrap_or_default()));
        return;
    }
    let modes = std::env::var("DTN_BENCH_MODES").unwrap_or_else(|_| "off,try".into());
    println!("ipc_latency: follower->driver one way, 2 processes, 1 kHz, n={n} per peer; load average before: {}", loadavg());
    println!(
        "  {:<7} {:<34} {:>8} {:>8} {:>8} {:>9} {:>6} {:>15}  goal p99 <= {GOAL_P99_US} us",
        "rt", "peer", "p50 us", "p99 us", "p99.9 us", "max us", "skip", "send p50/p99 us"
    );
    for mode in modes.split(',').map(mode_from) {
        // The sender is the follower: its thread gets the follower's priority.
        let opts = rt(mode);
        let applied = apply_to_current_thread("bench_follower", &opts, opts.priority).unwrap();
        if mode != RealtimeMode::Off && applied.fifo_priority.is_none() {
            println!("  (realtime {}: SCHED_FIFO not permitted here; running SCHED_OTHER)", mode.as_arg());
        }
        for (peer, label) in [
            ("iox", "iceoryx2 dtn/cmd (driver wait+take)"),
            ("iox-spin", "iceoryx2 dtn/cmd + command spin"),
            ("uds", "unix datagram socket (recv)"),
        ] {
            let (lat, done, send) = run_peer(peer, n, mode);
            let (skipped, cost) = done.split_once(' ').unwrap_or((done.as_str(), "0"));
            let p99 = pct(&lat, 0.99);
            println!(
                "  {:<7} {:<34} {:>8.1} {:>8.1} {:>8.1} {:>9.1} {:>6} {:>15}  {}{}",
                mode.as_arg(),
                label,
                pct(&lat, 0.5),
                p99,
                pct(&lat, 0.999),
                pct(&lat, 1.0),
                skipped,
                format!("{:.1}/{:.1}", pct(&send, 0.5), pct(&send, 0.99)),
                if peer.starts_with("iox") { if p99 <= GOAL_P99_US { "met" } else { "MISSED" } } else { "(peer)" },
                if peer == "iox-spin" { format!("  spin cost {cost} % of a core") } else { String::new() }
            );
        }
        // The project's path against raw iceoryx2, between the same two processes.
        let (raw, proj) = run_pair(n, mode);
        for (label, lat) in [("pair: raw iceoryx2 pub/sub + event", &raw), ("pair: dtn/cmd (driver wait+take)", &proj)] {
            println!(
                "  {:<7} {:<34} {:>8.1} {:>8.1} {:>8.1} {:>9.1} {:>6} {:>15}",
                mode.as_arg(),
                label,
                pct(lat, 0.5),
                pct(lat, 0.99),
                pct(lat, 0.999),
                pct(lat, 1.0),
                n.saturating_sub(lat.len()),
                "-"
            );
        }
        println!(
            "  {:<7} dtn/cmd / raw iceoryx2, same two processes: p50 {:.2}x, p99 {:.2}x (absolute p99 {:.1} us against {:.1} us)",
            mode.as_arg(),
            pct(&proj, 0.5) / pct(&raw, 0.5),
            pct(&proj, 0.99) / pct(&raw, 0.99),
            pct(&proj, 0.99),
            pct(&raw, 0.99)
        );
    }
    println!("  load average after: {}", loadavg());
}
