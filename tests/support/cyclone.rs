//! The Eclipse Cyclone DDS stand-in the ROS 2 tests share (`ros2_cyclone_listen.py` beside this
//! file): its loopback configuration and the check that python3 has `cyclonedds`.
#![allow(dead_code)] // each test uses part of it

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// `CYCLONEDDS_URI` for Cyclone on the loopback interface only.
pub const LOOPBACK: &str = "<CycloneDDS><Domain><General><Interfaces><NetworkInterface name=\"lo\"/></Interfaces></General>\
    <Discovery><Peers><Peer address=\"127.0.0.1\"/></Peers><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>20</MaxAutoParticipantIndex></Discovery></Domain></CycloneDDS>";

/// The listener script.
pub fn listener() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/support/ros2_cyclone_listen.py")
}

/// Whether python3 has cyclonedds; without it, prints `SKIPPED: <reason>` (and fails under CI).
pub fn available(ci: bool) -> bool {
    let ok = Command::new("python3").args(["-c", "import cyclonedds.domain"]).stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok_and(|s| s.success());
    if !ok {
        let reason = "python3 with cyclonedds not found (pip install -r .ci/requirements.txt)";
        assert!(!ci, "CI is set and {reason}");
        println!("SKIPPED: {reason}");
    }
    ok
}
