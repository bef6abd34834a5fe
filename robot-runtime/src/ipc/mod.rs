//! The robot's iceoryx2 services and their typed adapters.
//!
//! In: the fixed-size payloads of [`shared_types::ipc`]. Out: typed [`Publisher`]s and
//! [`Subscriber`]s over iceoryx2 publish–subscribe services, each paired with an iceoryx2 event
//! service of the same name so a receiver can block until data arrives (publish–subscribe alone
//! never wakes anyone; busy-spinning on two shared cores gave a p99 of 38 ms).
//!
//! | service            | payload           | history | subscriber buffer | drops                |
//! |--------------------|-------------------|---------|-------------------|----------------------|
//! | `dtn/plan`         | `PlanBuffer`      | 0       | 2                 | oldest, counted      |
//! | `dtn/cmd`          | `VelocityCommand` | 0       | 4                 | superseded, counted  |
//! | `dtn/odom`         | `Odometry`        | 1       | 8                 | superseded, counted  |
//! | `dtn/pose`         | `Odometry`        | 1       | 8                 | superseded, counted  |
//! | `dtn/driver_status`| `DriverStatus`    | 1       | 4                 | superseded, counted  |
//! | `dtn/follower_status`| `FollowerStatus`| 1       | 4                 | superseded, counted  |
//! | `dtn/control`      | `Control`         | 0       | 8                 | oldest, counted      |
//!
//! Plans and control requests have no history on purpose: a follower restarted after a crash
//! must come up idle, never resume an old plan. Every publication carries a sequence number (set
//! by [`Publisher::publish`]); a [`Subscriber`] counts gaps in it as *lost* (buffer overflow) and
//! samples it skipped to deliver the newest as *superseded*.
//!
//! **Dead nodes.** [`IpcContext::open`] removes the resources of every dead node before it
//! creates its own (a `kill -9` leaves `/dev/shm/iox2_*` files and node records behind, and
//! iceoryx2's most reported failure is a service that cannot be opened afterwards). The count
//! is logged and returned in [`IpcContext::cleaned_dead_nodes`].
//!
//! **Isolation.** [`IpcSettings`] carries a service-name root (default `dtn`) and an iceoryx2
//! file prefix (default `iox2_`), so parallel tests and several robots on one host never meet.
//! Child processes inherit both through the `DTN_IPC_ROOT` / `DTN_IPC_PREFIX` environment.
//!
//! All code here is safe Rust: iceoryx2's safe API suffices for the payload types, whose
//! `ZeroCopySend` derives (and their SAFETY note) live in `shared-types`.

mod driver;
mod topic;

use iceoryx2::prelude::*;

pub use driver::IoxDriverIpc;
pub use topic::{Publisher, Stamped, Subscriber, Tap, TopicCounters};

/// The iceoryx2 service flavour used everywhere (inter-process, shared memory).
pub type Ipc = iceoryx2::service::ipc::Service;

/// Environment variable carrying the service-name root to child processes.
pub const ENV_ROOT: &str = "DTN_IPC_ROOT";
/// Environment variable carrying the iceoryx2 file prefix to child processes.
pub const ENV_PREFIX: &str = "DTN_IPC_PREFIX";

/// Why an IPC operation failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IpcError {
    /// The settings are not usable (bad root or prefix).
    #[error("ipc settings: {field} {expected}, got {found:?}")]
    Settings {
        /// Which setting.
        field: &'static str,
        /// What was expected.
        expected: &'static str,
        /// What was found.
        found: String,
    },
    /// The node could not be created.
    #[error("ipc: cannot create node {name:?}: {detail}")]
    Node {
        /// Node name.
        name: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// A service could not be opened or created.
    #[error("ipc: cannot open service {service}: {detail}")]
    Service {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// A port (publisher, subscriber, notifier, listener) could not be created.
    #[error("ipc: cannot create {port} on {service}: {detail}")]
    Port {
        /// Which port.
        port: &'static str,
        /// Service name.
        service: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// Sending failed.
    #[error("ipc: send on {service} failed: {detail}")]
    Send {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// Receiving failed.
    #[error("ipc: receive on {service} failed: {detail}")]
    Receive {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        detail: String,
    },
}

/// Where the services live: name root and file prefix.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IpcSettings {
    /// Root of every service name (`dtn` → `dtn/plan`). 1..=64 of `[A-Za-z0-9_-]`.
    pub root: String,
    /// iceoryx2 file prefix (`iox2_`): files under `/dev/shm` and `/tmp/iceoryx2` start with it.
    /// 1..=32 of `[A-Za-z0-9_]`.
    pub prefix: String,
}

impl Default for IpcSettings {
    fn default() -> Self {
        Self { root: "dtn".into(), prefix: "iox2_".into() }
    }
}

impl IpcSettings {
    /// Settings from `DTN_IPC_ROOT` / `DTN_IPC_PREFIX`, else the defaults.
    pub fn from_env() -> Self {
        let d = Self::default();
        Self {
            root: std::env::var(ENV_ROOT).unwrap_or(d.root),
            prefix: std::env::var(ENV_PREFIX).unwrap_or(d.prefix),
        }
    }

    /// Settings unique to this process and `tag` (tests): root `t<pid>_<tag>`, own prefix.
    pub fn unique_for_test(tag: &str) -> Self {
        let pid = std::process::id();
        let nanos = crate::clock::monotonic_now_ns() % 1_000_000_000;
        let tag: String = tag.chars().filter(|c| c.is_ascii_alphanumeric()).take(12).collect();
        Self { root: format!("t{pid}_{nanos}_{tag}"), prefix: format!("iox2t{pid}_{tag}_") }
    }

    /// Checks root and prefix.
    pub fn validate(&self) -> Result<(), IpcError> {
        let ok_root = !self.root.is_empty()
            && self.root.len() <= 64
            && self.root.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if !ok_root {
            return Err(IpcError::Settings {
                field: "root",
                expected: "must be 1..=64 of [A-Za-z0-9_-]",
                found: self.root.clone(),
            });
        }
        let ok_prefix = !self.prefix.is_empty()
            && self.prefix.len() <= 32
            && self.prefix.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !ok_prefix {
            return Err(IpcError::Settings {
                field: "prefix",
                expected: "must be 1..=32 of [A-Za-z0-9_]",
                found: self.prefix.clone(),
            });
        }
        Ok(())
    }

    /// The full name of a service (`dtn/plan`).
    pub fn service_name(&self, topic: Topic) -> String {
        format!("{}/{}", self.root, topic.suffix())
    }

    /// The iceoryx2 configuration for these settings (no config file is read, so no
    /// "No config file was loaded" warning either).
    pub fn iox_config(&self) -> Result<Config, IpcError> {
        self.validate()?;
        let mut config = Config::default();
        config.global.prefix = FileName::new(self.prefix.as_bytes()).map_err(|e| IpcError::Settings {
            field: "prefix",
            expected: "must be a valid file name",
            found: format!("{} ({e:?})", self.prefix),
        })?;
        // Cleanup of dead nodes is done explicitly in `IpcContext::open`; keep iceoryx2's own
        // on-creation cleanup too (belt and braces).
        config.global.node.cleanup_dead_nodes_on_creation = true;
        config.global.service.cleanup_dead_nodes_on_open = true;
        Ok(config)
    }
}

/// The services of the runtime.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    /// Accepted plans, gateway → follower.
    Plan,
    /// Velocity commands, follower → driver.
    Cmd,
    /// Odometry, driver → follower, gateway.
    Odom,
    /// External pose, localisation → follower.
    Pose,
    /// Driver status.
    DriverStatus,
    /// Follower status.
    FollowerStatus,
    /// Cancel / stop requests, gateway → follower.
    Control,
}

/// Queue settings of one service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Samples a late-joining subscriber receives.
    pub history: usize,
    /// Samples a subscriber's queue holds before the oldest is overwritten.
    pub buffer: usize,
    /// Most publishers (a restarted process overlaps its dead predecessor until cleanup).
    pub max_publishers: usize,
    /// Most subscribers.
    pub max_subscribers: usize,
}

impl Topic {
    /// Every topic.
    pub const ALL: [Topic; 7] = [
        Topic::Plan,
        Topic::Cmd,
        Topic::Odom,
        Topic::Pose,
        Topic::DriverStatus,
        Topic::FollowerStatus,
        Topic::Control,
    ];

    /// The name below the root (`plan`); matches `shared_types::ipc::service`.
    pub fn suffix(self) -> &'static str {
        match self {
            Topic::Plan => "plan",
            Topic::Cmd => "cmd",
            Topic::Odom => "odom",
            Topic::Pose => "pose",
            Topic::DriverStatus => "driver_status",
            Topic::FollowerStatus => "follower_status",
            Topic::Control => "control",
        }
    }

    /// The queue settings (see the table in the module docs).
    pub fn qos(self) -> Qos {
        let (history, buffer) = match self {
            Topic::Plan => (0, 2),
            Topic::Cmd => (0, 4),
            Topic::Odom | Topic::Pose => (1, 8),
            Topic::DriverStatus | Topic::FollowerStatus => (1, 4),
            Topic::Control => (0, 8),
        };
        Qos { history, buffer, max_publishers: 4, max_subscribers: 8 }
    }
}

/// One process's IPC node, created after cleaning up dead nodes.
pub struct IpcContext {
    node: Node<Ipc>,
    settings: IpcSettings,
    cleaned: u64,
}

impl std::fmt::Debug for IpcContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("IpcContext").field("settings", &self.settings).field("cleaned", &self.cleaned).finish()
    }
}

/// Removes the resources of every dead node under `settings`; returns (removed, failed).
pub fn cleanup_dead_nodes(settings: &IpcSettings) -> Result<(u64, u64), IpcError> {
    let config = settings.iox_config()?;
    let mut dead = Vec::new();
    let listed = Node::<Ipc>::list(&config, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        tracing::warn!(error = ?e, "ipc: cannot list nodes for dead-node cleanup");
    }
    let (mut removed, mut failed) = (0u64, 0u64);
    for view in dead {
        match view.try_remove_stale_resources() {
            Ok(()) => removed += 1,
            Err(e) => {
                failed += 1;
                tracing::warn!(error = ?e, "ipc: cannot remove a dead node's resources");
            }
        }
    }
    Ok((removed, failed))
}

impl IpcContext {
    /// Cleans up dead nodes, then creates this process's node named `name`.
    ///
    /// iceoryx2's own signal handling is disabled: processes handle SIGINT/SIGTERM themselves
    /// (the driver must stop the platform before it exits).
    pub fn open(name: &str, settings: &IpcSettings) -> Result<Self, IpcError> {
        iceoryx2::prelude::set_log_level(LogLevel::Error);
        let config = settings.iox_config()?;
        let (cleaned, failed) = cleanup_dead_nodes(settings)?;
        if cleaned > 0 || failed > 0 {
            tracing::info!(cleaned, failed, "ipc: removed resources of dead nodes");
        }
        let node_name = NodeName::new(name)
            .map_err(|e| IpcError::Node { name: name.into(), detail: format!("{e:?}") })?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| IpcError::Node { name: name.into(), detail: format!("{e:?}") })?;
        Ok(Self { node, settings: settings.clone(), cleaned })
    }

    /// Dead nodes whose resources this context removed when it opened.
    pub fn cleaned_dead_nodes(&self) -> u64 {
        self.cleaned
    }

    /// The settings.
    pub fn settings(&self) -> &IpcSettings {
        &self.settings
    }

    /// The iceoryx2 node.
    pub fn node(&self) -> &Node<Ipc> {
        &self.node
    }

    /// A publisher on `topic`.
    pub fn publisher<T: Stamped>(&self, topic: Topic) -> Result<Publisher<T>, IpcError> {
        Publisher::open(self, topic)
    }

    /// A subscriber on `topic`.
    pub fn subscriber<T: Stamped>(&self, topic: Topic) -> Result<Subscriber<T>, IpcError> {
        Subscriber::open(self, topic)
    }

    /// A listener-less, in-place reader of `topic` ([`Tap`]).
    pub fn tap<T: Stamped>(&self, topic: Topic) -> Result<Tap<T>, IpcError> {
        Tap::open(self, topic)
    }
}

/// Sleeps until `deadline_ns` on the monotonic clock: `clock_nanosleep(TIMER_ABSTIME)`, so a
/// loop neither drifts nor loses the time between reading the clock and going to sleep.
pub fn sleep_until_ns(deadline_ns: u64) {
    crate::realtime::sleep_until_ns(deadline_ns);
}
