//! The iceoryx2 layer: round trips, wake-up by event, counted drops, isolation of roots, and
//! cleanup of a `kill -9`ed process's resources at the next start.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use robot_runtime::ipc::{IpcContext, IpcSettings, Topic, cleanup_dead_nodes};
use shared_types::ipc::{Odometry, PlanBuffer, VelocityCommand};

#[test]
fn publish_subscribe_round_trip_with_wake_up() {
    let s = IpcSettings::unique_for_test("rt");
    let ctx = IpcContext::open("rt", &s).unwrap();
    let sub = ctx.subscriber::<VelocityCommand>(Topic::Cmd).unwrap();
    let mut publ = ctx.publisher::<VelocityCommand>(Topic::Cmd).unwrap();
    assert_eq!(sub.take_latest().unwrap(), None);
    assert!(!sub.wait(Duration::from_millis(20)), "no notification without a publication");
    // The publisher stays alive until the sample is read (a dropped publisher's undelivered
    // samples may go with it).
    let (done_tx, done_rx) = std::sync::mpsc::channel::<()>();
    let t = std::thread::spawn({
        let s = s.clone();
        move || {
            let ctx = IpcContext::open("rt_pub", &s).unwrap();
            let mut p = ctx.publisher::<VelocityCommand>(Topic::Cmd).unwrap();
            std::thread::sleep(Duration::from_millis(50));
            let c = VelocityCommand { vx_m_s: 0.25, mode: 1, ..Default::default() };
            p.publish(c, 42).unwrap();
            let _ = done_rx.recv_timeout(Duration::from_secs(60));
        }
    });
    assert!(sub.wait(Duration::from_secs(10)), "woken by the publisher's notification");
    let got = sub.take_latest().unwrap().unwrap();
    assert_eq!((got.vx_m_s, got.timestamp_ns, got.seq), (0.25, 42, 1));
    done_tx.send(()).unwrap();
    t.join().unwrap();
    // A big payload (a full plan buffer) goes through too.
    let plan_sub = ctx.subscriber::<PlanBuffer>(Topic::Plan).unwrap();
    let mut plan_pub = ctx.publisher::<PlanBuffer>(Topic::Plan).unwrap();
    let mut b = PlanBuffer::EMPTY;
    b.len = 4096;
    b.points[4095].x_m = 3.5;
    plan_pub.publish(b, 7).unwrap();
    let got = plan_sub.take_latest().unwrap().unwrap();
    assert_eq!(got.points[4095].x_m, 3.5);
    let _ = &mut publ;
}

#[test]
fn overflow_and_superseded_samples_are_counted() {
    let s = IpcSettings::unique_for_test("drops");
    let ctx = IpcContext::open("drops", &s).unwrap();
    let sub = ctx.subscriber::<Odometry>(Topic::Odom).unwrap();
    let mut publ = ctx.publisher::<Odometry>(Topic::Odom).unwrap();
    let depth = Topic::Odom.qos().buffer as u64;
    for i in 0..(depth + 5) {
        publ.publish(Odometry::default(), i).unwrap();
    }
    let latest = sub.take_latest().unwrap().unwrap();
    assert_eq!(latest.seq, depth + 5);
    let c = sub.counters();
    assert_eq!(c.received, depth);
    assert_eq!(c.superseded, depth - 1);
    // The overwritten ones are invisible to the subscriber except as a gap: counted when the
    // next sample after the gap arrives.
    for i in 0..(depth + 3) {
        publ.publish(Odometry::default(), i).unwrap();
    }
    let mut seen = Vec::new();
    sub.drain(|o| seen.push(o.seq)).unwrap();
    assert_eq!(seen.len() as u64, depth);
    assert_eq!(sub.counters().lost, 3);
}

#[test]
fn roots_are_isolated() {
    let a = IpcSettings::unique_for_test("isoa");
    let b = IpcSettings::unique_for_test("isob");
    let ca = IpcContext::open("a", &a).unwrap();
    let cb = IpcContext::open("b", &b).unwrap();
    let sub_b = cb.subscriber::<VelocityCommand>(Topic::Cmd).unwrap();
    let mut pub_a = ca.publisher::<VelocityCommand>(Topic::Cmd).unwrap();
    pub_a.publish(VelocityCommand::default(), 1).unwrap();
    assert_eq!(sub_b.take_latest().unwrap(), None);
    assert!(IpcSettings { root: "bad/root".into(), prefix: "x_".into() }.validate().is_err());
    assert!(IpcSettings { root: "ok".into(), prefix: "bad-prefix".into() }.validate().is_err());
}

/// Child half of `killed_process_resources_are_cleaned_at_next_start`.
#[test]
fn child_holds_services_until_killed() {
    let (Ok(root), Ok(prefix)) = (std::env::var("DTN_TEST_CHILD_ROOT"), std::env::var("DTN_TEST_CHILD_PREFIX")) else {
        return; // Only meaningful when spawned by the parent test.
    };
    let s = IpcSettings { root, prefix };
    let ctx = IpcContext::open("victim", &s).unwrap();
    let mut p = ctx.publisher::<VelocityCommand>(Topic::Cmd).unwrap();
    let _sub = ctx.subscriber::<Odometry>(Topic::Odom).unwrap();
    p.publish(VelocityCommand::default(), 1).unwrap();
    println!("READY");
    loop {
        std::thread::sleep(Duration::from_secs(1));
    }
}

fn count_files(dir: &str, prefix: &str) -> usize {
    std::fs::read_dir(dir)
        .map(|d| d.filter_map(Result::ok).filter(|e| e.file_name().to_string_lossy().starts_with(prefix)).count())
        .unwrap_or(0)
}

#[test]
fn killed_process_resources_are_cleaned_at_next_start() {
    let s = IpcSettings::unique_for_test("kill");
    let exe = std::env::current_exe().unwrap();
    let mut child = Command::new(exe)
        .args(["--exact", "child_holds_services_until_killed", "--nocapture", "--test-threads=1"])
        .env("DTN_TEST_CHILD_ROOT", &s.root)
        .env("DTN_TEST_CHILD_PREFIX", &s.prefix)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Wait for READY.
    use std::io::BufRead;
    let out = child.stdout.take().unwrap();
    let mut lines = std::io::BufReader::new(out).lines();
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        assert!(Instant::now() < deadline, "child never became ready");
        match lines.next() {
            Some(Ok(l)) if l.contains("READY") => break,
            Some(_) => continue,
            None => panic!("child exited early"),
        }
    }
    let shm_before = count_files("/dev/shm", &s.prefix);
    assert!(shm_before > 0, "the child created shared memory under /dev/shm/{}*", s.prefix);
    // kill -9
    let pid = child.id() as i32;
    let rc = unsafe_free_kill(pid);
    assert!(rc, "kill -9 {pid}");
    let _ = child.wait();
    assert_eq!(count_files("/dev/shm", &s.prefix), shm_before, "kill -9 leaves the files behind");

    // The next start removes the dead node's resources and can use every service again.
    let (removed, failed) = cleanup_dead_nodes(&s).unwrap();
    assert_eq!((removed, failed), (1, 0));
    let ctx = IpcContext::open("successor", &s).unwrap();
    let sub = ctx.subscriber::<VelocityCommand>(Topic::Cmd).unwrap();
    let mut p = ctx.publisher::<VelocityCommand>(Topic::Cmd).unwrap();
    p.publish(VelocityCommand::default(), 5).unwrap();
    assert_eq!(sub.take_latest().unwrap().map(|c| c.timestamp_ns), Some(5));
    drop((sub, p, ctx));
    assert!(
        count_files("/dev/shm", &s.prefix) < shm_before,
        "the dead publisher's data segment is gone"
    );
}

fn unsafe_free_kill(pid: i32) -> bool {
    Command::new("kill").args(["-9", &pid.to_string()]).status().map(|s| s.success()).unwrap_or(false)
}

#[test]
fn driver_wait_is_woken_by_a_command_and_otherwise_sleeps_to_its_deadline() {
    use robot_runtime::clock::monotonic_now_ns;
    use robot_runtime::drivers::DriverIpc;
    use robot_runtime::ipc::IoxDriverIpc;
    let s = IpcSettings::unique_for_test("drvwait");
    let ctx = IpcContext::open("drvwait", &s).unwrap();
    let mut ipc = IoxDriverIpc::open(&ctx).unwrap();
    // No command: the wait lasts until its (absolute) deadline, never less.
    let t0 = monotonic_now_ns();
    ipc.wait(20_000_000);
    assert!(monotonic_now_ns() - t0 >= 20_000_000, "returned before its deadline");
    assert_eq!(ipc.take_command(), None);
    let (done_tx, done_rx) = std::sync::mpsc::channel::<()>();
    let t = std::thread::spawn({
        let s = s.clone();
        move || {
            let ctx = IpcContext::open("drvwait_pub", &s).unwrap();
            let mut p = ctx.publisher::<VelocityCommand>(Topic::Cmd).unwrap();
            std::thread::sleep(Duration::from_millis(50));
            p.publish(VelocityCommand { vx_m_s: 0.5, mode: 1, ..Default::default() }, 7).unwrap();
            let _ = done_rx.recv_timeout(Duration::from_secs(60));
        }
    });
    // A command wakes it long before a 60 s timeout.
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(60) {
        ipc.wait(60_000_000_000);
        if let Some(c) = ipc.take_command() {
            assert_eq!((c.vx_m_s, c.timestamp_ns), (0.5, 7));
            break;
        }
    }
    assert!(start.elapsed() < Duration::from_secs(60), "not woken by the command");
    done_tx.send(()).unwrap();
    t.join().unwrap();
}

#[test]
fn driver_command_spin_polls_around_the_due_time_and_still_takes_every_command() {
    use robot_runtime::clock::monotonic_now_ns;
    use robot_runtime::drivers::DriverIpc;
    use robot_runtime::ipc::IoxDriverIpc;
    let s = IpcSettings::unique_for_test("drvspin");
    let ctx = IpcContext::open("drvspin", &s).unwrap();
    let mut ipc = IoxDriverIpc::open(&ctx).unwrap();
    ipc.set_command_spin(20_000_000, Duration::from_millis(2));
    let (done_tx, done_rx) = std::sync::mpsc::channel::<()>();
    let t = std::thread::spawn({
        let s = s.clone();
        move || {
            let ctx = IpcContext::open("drvspin_pub", &s).unwrap();
            let mut p = ctx.publisher::<VelocityCommand>(Topic::Cmd).unwrap();
            std::thread::sleep(Duration::from_millis(50));
            let mut next = monotonic_now_ns();
            for i in 1..=10u64 {
                next += 20_000_000;
                robot_runtime::ipc::sleep_until_ns(next);
                p.publish(VelocityCommand { vx_m_s: 0.1, mode: 1, ..Default::default() }, i).unwrap();
            }
            let _ = done_rx.recv_timeout(Duration::from_secs(60));
        }
    });
    let mut got = Vec::new();
    let start = Instant::now();
    while got.len() < 10 && start.elapsed() < Duration::from_secs(30) {
        ipc.wait(5_000_000); // the driver's own period: 5 ms
        if let Some(c) = ipc.take_command() {
            got.push(c.timestamp_ns);
        }
    }
    done_tx.send(()).unwrap();
    t.join().unwrap();
    assert_eq!(got, (1..=10).collect::<Vec<u64>>(), "every command, in order");
    assert!(ipc.spun_ns() > 0, "the spin window was used");
    assert_eq!(ipc.command_counters().lost, 0);
}
