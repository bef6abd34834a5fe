//! The small blocking HTTP client both model backends use (the VLM refiner and the Cosmos server
//! dreamer): `ureq` with connect and overall timeouts, run on a worker thread so the caller can
//! give up at once when the [`CancelToken`] is set.
//!
//! Cancellation abandons the request: the caller returns immediately, and the worker thread (and
//! its socket) ends when the server answers or the overall timeout fires, whichever comes first.
//! `ureq` has no way to abort a blocking read from another thread; for a planner that exits after
//! Ctrl-C this is the same outcome as aborting.

use std::sync::mpsc;
use std::time::Duration;

use crate::cancel::CancelToken;

/// How a request failed below the level of HTTP statuses.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Failure {
    /// The token was set while waiting.
    Cancelled,
    /// No complete answer within the overall timeout.
    Timeout,
    /// The URL's scheme needs TLS, which this build lacks.
    TlsNotBuilt,
    /// Connection refused, DNS failure, reset, a body over the size limit, …
    Transport(String),
}

/// A completed HTTP exchange (any status).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Response {
    /// Status code.
    pub status: u16,
    /// The whole body.
    pub body: Vec<u8>,
}

/// Timeouts and limits of one client.
#[derive(Debug, Clone)]
pub(crate) struct Client {
    agent: ureq::Agent,
    /// Largest body accepted, bytes.
    max_body: u64,
}

impl Client {
    /// A client with these timeouts and body limit.
    pub(crate) fn new(connect_timeout: Duration, overall_timeout: Duration, max_body: u64) -> Self {
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .timeout_connect(Some(connect_timeout))
            .timeout_global(Some(overall_timeout))
            .http_status_as_error(false)
            // Model servers on a LAN are addressed directly; never route through a proxy from the
            // environment that could see the API key.
            .proxy(None)
            .build()
            .into();
        Self { agent, max_body }
    }

    /// `POST url` with a JSON body and extra headers.
    pub(crate) fn post_json(
        &self,
        url: &str,
        headers: &[(String, String)],
        body: Vec<u8>,
        cancel: &CancelToken,
    ) -> Result<Response, Failure> {
        self.run(url, cancel, Some(body), headers)
    }

    /// `GET url`.
    pub(crate) fn get(&self, url: &str, headers: &[(String, String)], cancel: &CancelToken) -> Result<Response, Failure> {
        self.run(url, cancel, None, headers)
    }

    fn run(&self, url: &str, cancel: &CancelToken, body: Option<Vec<u8>>, headers: &[(String, String)]) -> Result<Response, Failure> {
        if url.starts_with("https://") && !cfg!(feature = "https") {
            return Err(Failure::TlsNotBuilt);
        }
        if cancel.is_cancelled() {
            return Err(Failure::Cancelled);
        }
        let (tx, rx) = mpsc::channel();
        let agent = self.agent.clone();
        let url_owned = url.to_string();
        let headers = headers.to_vec();
        let max_body = self.max_body;
        std::thread::Builder::new()
            .name("http-request".into())
            .spawn(move || {
                let _ = tx.send(exchange(&agent, &url_owned, body, &headers, max_body));
            })
            .map_err(|e| Failure::Transport(format!("cannot start the request thread: {e}")))?;
        loop {
            match rx.recv_timeout(CancelToken::POLL_INTERVAL) {
                Ok(result) => return result,
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    if cancel.is_cancelled() {
                        return Err(Failure::Cancelled);
                    }
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(Failure::Transport("the request thread ended without an answer".into()))
                }
            }
        }
    }
}

fn exchange(agent: &ureq::Agent, url: &str, body: Option<Vec<u8>>, headers: &[(String, String)], max_body: u64) -> Result<Response, Failure> {
    let result = match body {
        Some(bytes) => {
            let mut req = agent.post(url).header("Content-Type", "application/json").header("Accept", "application/json");
            for (k, v) in headers {
                req = req.header(k.as_str(), v.as_str());
            }
            req.send(&bytes[..])
        }
        None => {
            let mut req = agent.get(url).header("Accept", "application/json");
            for (k, v) in headers {
                req = req.header(k.as_str(), v.as_str());
            }
            req.call()
        }
    };
    let mut resp = result.map_err(map_error)?;
    let status = resp.status().as_u16();
    let body = resp.body_mut().with_config().limit(max_body).read_to_vec().map_err(map_error)?;
    Ok(Response { status, body })
}

fn map_error(e: ureq::Error) -> Failure {
    match e {
        ureq::Error::Timeout(_) => Failure::Timeout,
        ureq::Error::Io(io) if matches!(io.kind(), std::io::ErrorKind::TimedOut | std::io::ErrorKind::WouldBlock) => Failure::Timeout,
        other => Failure::Transport(other.to_string()),
    }
}

/// `base` joined with `path`, with exactly one slash between them.
pub(crate) fn join_url(base: &str, path: &str) -> String {
    format!("{}/{}", base.trim_end_matches('/'), path.trim_start_matches('/'))
}

/// Check that a base URL is `http://` or `https://` with a host.
pub(crate) fn check_base_url(url: &str) -> Result<(), String> {
    let rest = url
        .strip_prefix("http://")
        .or_else(|| url.strip_prefix("https://"))
        .ok_or_else(|| format!("must start with http:// or https://, got \"{url}\""))?;
    if rest.is_empty() || rest.starts_with('/') {
        return Err(format!("has no host: \"{url}\""));
    }
    Ok(())
}

/// The `Authorization` header for a bearer token, if any.
pub(crate) fn bearer(key: Option<&super::ApiKey>) -> Vec<(String, String)> {
    key.map(|k| vec![("Authorization".to_string(), format!("Bearer {}", k.expose()))]).unwrap_or_default()
}

/// Exponential backoff: `base · 2^(attempt−1)`, capped at `max`.
pub(crate) fn backoff(base: Duration, max: Duration, attempt: u32) -> Duration {
    let factor = 2u32.saturating_pow(attempt.saturating_sub(1).min(16));
    base.saturating_mul(factor).min(max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_join_and_validate() {
        assert_eq!(join_url("http://h:8000/v1/", "/chat/completions"), "http://h:8000/v1/chat/completions");
        assert!(check_base_url("http://127.0.0.1:8000/v1").is_ok());
        assert!(check_base_url("127.0.0.1:8000").is_err());
        assert!(check_base_url("http:///v1").is_err());
    }

    #[test]
    fn backoff_doubles_and_caps() {
        let b = Duration::from_millis(100);
        let m = Duration::from_secs(1);
        assert_eq!(backoff(b, m, 1), Duration::from_millis(100));
        assert_eq!(backoff(b, m, 3), Duration::from_millis(400));
        assert_eq!(backoff(b, m, 30), m);
    }

    #[test]
    fn refused_connections_and_cancellation_are_reported() {
        // A port that was just free: bind, learn the port, close.
        let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        let c = Client::new(Duration::from_secs(2), Duration::from_secs(5), 1 << 20);
        let url = format!("http://127.0.0.1:{port}/x");
        assert!(matches!(c.get(&url, &[], &CancelToken::new()), Err(Failure::Transport(_))));
        let t = CancelToken::new();
        t.cancel();
        assert_eq!(c.get(&url, &[], &t), Err(Failure::Cancelled));
    }
}
