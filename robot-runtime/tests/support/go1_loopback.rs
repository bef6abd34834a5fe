//! The shipped Go1 robot file on loopback, for tests and benches that run `dtn-robot up`
//! against `dtn-robot sim go1` (included with `#[path]`; not a test of its own).

/// `ROBOT_GO1` with its driver on `127.0.0.1:local` talking to the simulator on
/// `127.0.0.1:sim`, the gateway on `127.0.0.1:listen`, the key in `robot.key` and the replay
/// guard in `state/` beside the file.
pub fn go1_loopback_text(sim: u16, local: u16, listen: u16) -> String {
    let mut e = hw_config::edit::TomlEdit::parse(hw_config::profiles::ROBOT_GO1).unwrap();
    e.set_str("driver.local_addr", &format!("127.0.0.1:{local}")).unwrap();
    e.set_str("driver.robot_addr", &format!("127.0.0.1:{sim}")).unwrap();
    e.set_str("network.listen", &format!("127.0.0.1:{listen}")).unwrap();
    e.set_str("network.key_file", "robot.key").unwrap();
    e.set_str("network.state_dir", "state").unwrap();
    e.finish()
}
