//! The gateway: authenticated planner messages in over TCP, accepted plans and control
//! requests out over IPC, acknowledgements and a status stream back.
//!
//! * In: frames on the robot file's `network.listen` address (see
//!   [`shared_types::wire`]: header first, HMAC-SHA256 tag, per-sender replay guard shared by
//!   every connection); `dtn/odom`, `dtn/pose`, `dtn/driver_status`, `dtn/follower_status`.
//! * Out: `Ack` for every `Plan`, `Cancel` and `Stop` (and for refused frames) with a typed
//!   [`RefusalReason`](shared_types::robot_to_planner::RefusalReason); `Pong` for `Ping`;
//!   `Status` at `network.status_rate_hz`; accepted plans on `dtn/plan` (plan frame, metres),
//!   cancel / stop on `dtn/control`.
//!
//! A plan is checked by [`validate::check_plan`]: robot name, speed caps against
//! `limits.max_linear_m_s`, path length against `safety.max_path_length_m`, readiness (fresh
//! odometry, live driver and follower), and its start pose within `safety.max_start_offset_m`
//! of the robot's pose (see [`StartCheck`]).
//!
//! Replays are refused across restarts: the replay guard lives in `network.state_dir`
//! ([`replay_store`], written before a frame is acted on), and with a synchronized clock
//! (`network.clock`) plans older or newer than `network.max_plan_age_s` are refused too.
//!
//! Structure: [`server`] (tokio: connections, bounded buffers, timeouts), [`admission`] (which
//! connections are kept: peers without the key cannot starve the planner), [`replay_store`]
//! (the persisted replay guard), [`log_limit`] (rate-limited logging of peer-caused events),
//! [`bridge`] (the one thread that owns the iceoryx2 ports), [`validate`] (pure checks and
//! conversions).

pub mod admission;
pub mod bridge;
pub mod log_limit;
pub mod replay_store;
pub mod server;
pub mod validate;

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use hw_config::RobotConfig;
use hw_config::key::{KeyFileError, KeyFilePolicy};
use shared_types::wire::AuthKey;

pub use server::{GatewayCounters, GatewayOptions};
pub use validate::StartCheck;

use crate::clock::monotonic_now_ns;
use crate::ipc::{IpcError, IpcSettings};

/// Why the gateway could not start.
#[derive(Debug, thiserror::Error)]
pub enum GatewayError {
    /// The key file was refused (unreadable, shared permissions, not a key, weak).
    #[error("network.key_file: {0}")]
    KeyFile(#[from] KeyFileError),
    /// The replay guard's state could not be opened.
    #[error("network.state_dir: {0}")]
    ReplayState(#[from] replay_store::ReplayStoreError),
    /// The listen address could not be bound.
    #[error("cannot listen on network.listen = {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The error.
        source: std::io::Error,
    },
    /// IPC failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// The async runtime could not start.
    #[error("cannot start the async runtime: {0}")]
    Runtime(std::io::Error),
}

/// Reads the hex key named by `network.key_file` with [`hw_config::key`]'s checks; a tolerated
/// permission problem is logged as a warning.
pub fn load_key(cfg: &RobotConfig, policy: KeyFilePolicy) -> Result<AuthKey, GatewayError> {
    let loaded = hw_config::key::load_key_file(&cfg.network.key_file, policy)?;
    if let Some(w) = &loaded.warning {
        tracing::warn!("{w}");
    }
    Ok(loaded.key)
}

/// A running gateway (its own threads); dropped or [`GatewayHandle::stop`]ped, it shuts down.
pub struct GatewayHandle {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    shutdown: tokio::sync::watch::Sender<bool>,
    server: Option<std::thread::JoinHandle<()>>,
    bridge: Option<std::thread::JoinHandle<()>>,
    counters: Arc<GatewayCounters>,
}

impl std::fmt::Debug for GatewayHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GatewayHandle").field("addr", &self.addr).finish()
    }
}

impl GatewayHandle {
    /// The bound address (useful with port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The counters.
    pub fn counters(&self) -> &GatewayCounters {
        &self.counters
    }

    /// Stops and joins the threads.
    pub fn stop(mut self) {
        self.shutdown_now();
    }

    fn shutdown_now(&mut self) {
        let _ = self.shutdown.send(true);
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.server.take() {
            let _ = h.join();
        }
        if let Some(h) = self.bridge.take() {
            let _ = h.join();
        }
    }
}

impl Drop for GatewayHandle {
    fn drop(&mut self) {
        self.shutdown_now();
    }
}

/// Starts the gateway on `addr` (normally `cfg.network.listen`).
pub fn start(
    cfg: &RobotConfig,
    key: AuthKey,
    settings: &IpcSettings,
    opts: GatewayOptions,
    addr: SocketAddr,
) -> Result<GatewayHandle, GatewayError> {
    let store = replay_store::ReplayStore::open(&cfg.network.state_dir, &cfg.name)?;
    tracing::info!(path = %store.path().display(), senders = store.guard().len(), floor = store.guard().floor(), "gateway: replay guard restored");
    let stop = Arc::new(AtomicBool::new(false));
    let (bridge, bridge_join) = bridge::spawn(settings.clone(), stop.clone())?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .thread_name("gateway-net")
        .enable_all()
        .build()
        .map_err(GatewayError::Runtime)?;
    let std_listener = std::net::TcpListener::bind(addr).map_err(|source| GatewayError::Bind { addr, source })?;
    let local = std_listener.local_addr().map_err(|source| GatewayError::Bind { addr, source })?;
    std_listener.set_nonblocking(true).map_err(|source| GatewayError::Bind { addr, source })?;
    let counters = Arc::new(GatewayCounters::default());
    let shared = Arc::new(server::Shared {
        cfg: cfg.clone(),
        key,
        store: Mutex::new(store),
        registry: Mutex::new(server::Registry::new(cfg, &opts)),
        log: Mutex::new(log_limit::LogLimiter::new(opts.log_burst, 10_000_000_000)),
        bridge,
        opts,
        fresh: validate::Freshness::from_config(cfg),
        started_ns: monotonic_now_ns(),
        counters: counters.clone(),
    });
    let (shutdown, shutdown_rx) = tokio::sync::watch::channel(false);
    let server = std::thread::Builder::new()
        .name("gateway".into())
        .spawn(move || {
            rt.block_on(async move {
                match tokio::net::TcpListener::from_std(std_listener) {
                    Ok(listener) => server::serve(listener, shared, shutdown_rx).await,
                    Err(e) => tracing::error!(error = %e, "gateway: cannot register the listener"),
                }
            });
            rt.shutdown_timeout(std::time::Duration::from_secs(1));
        })
        .map_err(GatewayError::Runtime)?;
    tracing::info!(%local, robot = %cfg.name, "gateway listening");
    Ok(GatewayHandle { addr: local, stop, shutdown, server: Some(server), bridge: Some(bridge_join), counters })
}

/// Runs the gateway process until `stop` is set.
pub fn run(cfg: &RobotConfig, settings: &IpcSettings, opts: GatewayOptions, key_policy: KeyFilePolicy, stop: &AtomicBool) -> Result<(), GatewayError> {
    let key = load_key(cfg, key_policy)?;
    let handle = start(cfg, key, settings, opts, cfg.network.listen)?;
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    handle.stop();
    Ok(())
}
