//! The routes of `serve` (see the table in [`super`]), the access check in front of them, and
//! the upload check.
//!
//! Every POST must carry the header `X-DreamToNav: 1`: a page on another site cannot add it
//! without a CORS preflight, which this server never answers, so no other site can make a
//! browser send a plan (CSRF). Without a token, the `Host` header must name this machine by a
//! loopback name (DNS-rebinding).

use std::sync::Arc;

use axum::body::{Body, Bytes};
use axum::extract::{DefaultBodyLimit, Path, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, Method, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde_json::json;
use sha2::{Digest, Sha256};
use subtle::ConstantTimeEq;

use super::assets;
use super::runs::{self, AppState, Refusal, RunRequest};

type Shared = Arc<AppState>;

impl IntoResponse for Refusal {
    fn into_response(self) -> Response {
        let status = StatusCode::from_u16(self.status).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
        (status, Json(json!({ "ok": false, "error": self.message }))).into_response()
    }
}

/// The app.
pub fn router(state: Shared) -> Router {
    Router::new()
        .route("/", get(index))
        .route("/app.js", get(|| async { ([(header::CONTENT_TYPE, "text/javascript; charset=utf-8")], assets::APP_JS) }))
        .route("/app.css", get(|| async { ([(header::CONTENT_TYPE, "text/css; charset=utf-8")], assets::APP_CSS) }))
        .route("/api/examples", get(|| async { Json(runs::list_examples()) }))
        .route("/api/uploads", post(upload).layer(DefaultBodyLimit::disable()))
        .route("/api/runs", get(list_runs).post(new_run))
        .route("/api/runs/{id}", get(get_run))
        .route("/api/runs/{id}/approve", post(approve))
        .route("/runs/{id}/{*file}", get(run_file))
        .route("/api/robot", get(robot_view))
        .route("/api/robot/stop", post(robot_stop))
        .route("/api/robot/cancel", post(robot_cancel))
        .layer(middleware::from_fn_with_state(state.clone(), guard))
        .with_state(state)
}

/// Whether `given` is the token, in constant time (over digests, so the length does not show).
fn token_matches(expected: &str, given: &str) -> bool {
    let (a, b) = (Sha256::digest(expected.as_bytes()), Sha256::digest(given.as_bytes()));
    a.as_slice().ct_eq(b.as_slice()).into()
}

fn cookie_token(headers: &HeaderMap) -> Option<String> {
    let cookies = headers.get(header::COOKIE)?.to_str().ok()?;
    cookies.split(';').map(str::trim).find_map(|c| c.strip_prefix("dtn_token=")).map(str::to_string)
}

fn bearer_token(headers: &HeaderMap) -> Option<String> {
    headers.get(header::AUTHORIZATION)?.to_str().ok()?.strip_prefix("Bearer ").map(|t| t.trim().to_string())
}

fn query_token(req: &Request) -> Option<String> {
    req.uri().query()?.split('&').find_map(|kv| kv.strip_prefix("token=")).map(str::to_string)
}

/// A loopback name in the Host header (`127.0.0.1:P`, `localhost:P`, `[::1]:P`).
fn loopback_host(headers: &HeaderMap) -> bool {
    let Some(host) = headers.get(header::HOST).and_then(|h| h.to_str().ok()) else { return false };
    let name = if let Some(rest) = host.strip_prefix('[') { rest.split(']').next().unwrap_or("") } else { host.split(':').next().unwrap_or("") };
    matches!(name, "127.0.0.1" | "localhost" | "::1")
}

fn refused(status: StatusCode, message: &str) -> Response {
    (status, Json(json!({ "ok": false, "error": message }))).into_response()
}

/// The access check in front of every route.
async fn guard(State(state): State<Shared>, req: Request, next: Next) -> Response {
    let headers = req.headers();
    match &state.token {
        Some(expected) => {
            let given = bearer_token(headers).or_else(|| cookie_token(headers));
            let from_query = if req.uri().path() == "/" { query_token(&req) } else { None };
            if let Some(q) = from_query {
                // `GET /?token=…`: set the cookie and drop the token from the address bar.
                if token_matches(expected, &q) {
                    let cookie = format!("dtn_token={q}; HttpOnly; SameSite=Strict; Path=/");
                    let mut r = (StatusCode::SEE_OTHER, [(header::LOCATION, "/")]).into_response();
                    if let Ok(v) = HeaderValue::from_str(&cookie) {
                        r.headers_mut().insert(header::SET_COOKIE, v);
                    }
                    return r;
                }
                return refused(StatusCode::UNAUTHORIZED, "wrong token");
            }
            if !given.is_some_and(|g| token_matches(expected, &g)) {
                return refused(StatusCode::UNAUTHORIZED, "this server needs its access token: open /?token=TOKEN once, or send Authorization: Bearer TOKEN");
            }
        }
        None => {
            if !loopback_host(headers) {
                return refused(StatusCode::FORBIDDEN, "the Host header is not a loopback name (this server, without --token, answers only 127.0.0.1, localhost and [::1])");
            }
        }
    }
    if req.method() == Method::POST && req.headers().get("x-dreamtonav").and_then(|v| v.to_str().ok()) != Some("1") {
        return refused(StatusCode::FORBIDDEN, "a POST needs the header X-DreamToNav: 1 (the app sends it; other sites cannot)");
    }
    next.run(req).await
}

async fn index() -> impl IntoResponse {
    ([(header::CONTENT_TYPE, "text/html; charset=utf-8"), (header::CACHE_CONTROL, "no-store")], assets::INDEX_HTML)
}

/// An image's file extension, or what is wrong with it.
pub fn check_image(bytes: &[u8]) -> Result<&'static str, String> {
    if bytes.is_empty() {
        return Err("the upload is empty".into());
    }
    let format = image::guess_format(bytes).map_err(|_| {
        let head: Vec<String> = bytes.iter().take(8).map(|b| format!("{b:02x}")).collect();
        format!("the upload is not a PNG, JPEG or WebP image (it starts with bytes {})", head.join(" "))
    })?;
    let ext = match format {
        image::ImageFormat::Png => "png",
        image::ImageFormat::Jpeg => "jpg",
        image::ImageFormat::WebP => "webp",
        other => return Err(format!("the upload is a {other:?} image; PNG, JPEG or WebP please")),
    };
    let decoder = image::ImageReader::with_format(std::io::Cursor::new(bytes), format);
    let (w, h) = decoder.into_dimensions().map_err(|e| format!("the upload is not a readable {ext} image: {e}"))?;
    if w < 64 || h < 64 || w > 12_000 || h > 12_000 {
        return Err(format!("the image is {w}×{h} px; 64 to 12000 px on each side please"));
    }
    image::load_from_memory_with_format(bytes, format).map_err(|e| format!("the upload is not a readable {ext} image: {e}"))?;
    Ok(ext)
}

/// How much of an oversize upload is read and thrown away before the 413 goes out, as a
/// multiple of the limit: a client still sending its body when the server closes the
/// connection gets a broken pipe instead of the reply (browsers show "connection reset"), so
/// the server reads on to the body's end, up to this much or [`DRAIN_FOR`].
const DRAIN_FACTOR: usize = 16;
/// The longest an oversize upload is drained.
const DRAIN_FOR: std::time::Duration = std::time::Duration::from_secs(30);

/// The whole body if it is at most `limit` bytes; `None` if it is bigger (read to its end,
/// kept nothing), broken, or still coming after [`DRAIN_FOR`].
async fn read_limited(body: Body, limit: usize) -> Option<Bytes> {
    use http_body_util::BodyExt;
    let mut body = body;
    let mut kept: Vec<u8> = Vec::new();
    let mut seen = 0usize;
    let deadline = tokio::time::Instant::now() + DRAIN_FOR;
    loop {
        let frame = match tokio::time::timeout_at(deadline, body.frame()).await {
            Ok(Some(Ok(frame))) => frame,
            Ok(None) => break,
            Ok(Some(Err(_))) | Err(_) => return None,
        };
        let Ok(data) = frame.into_data() else { continue };
        seen = seen.saturating_add(data.len());
        if seen <= limit {
            kept.extend_from_slice(&data);
        } else {
            kept = Vec::new();
            if seen > limit.saturating_mul(DRAIN_FACTOR) {
                return None;
            }
        }
    }
    (seen <= limit).then(|| Bytes::from(kept))
}

async fn upload(State(state): State<Shared>, headers: HeaderMap, body: Body) -> Result<Json<serde_json::Value>, Refusal> {
    let limit = state.max_upload_bytes;
    let too_big = Refusal { status: 413, message: format!("the upload is larger than the {} MB limit", limit / 1_000_000) };
    let announced = headers.get(header::CONTENT_LENGTH).and_then(|v| v.to_str().ok()).and_then(|v| v.parse::<usize>().ok());
    if announced.is_some_and(|n| n > limit.saturating_mul(DRAIN_FACTOR)) {
        return Err(too_big); // far too big to read through: refused at once
    }
    let bytes = read_limited(body, limit).await.ok_or(too_big)?;
    let checked = tokio::task::spawn_blocking(move || check_image(&bytes).map(|ext| (ext, bytes))).await.map_err(|e| Refusal { status: 500, message: e.to_string() })?;
    let (ext, bytes) = checked.map_err(Refusal::bad)?;
    let id = state.add_upload(&bytes, ext)?;
    Ok(Json(json!({ "ok": true, "upload": id })))
}

async fn list_runs(State(state): State<Shared>) -> impl IntoResponse {
    Json(state.list())
}

async fn new_run(State(state): State<Shared>, body: Bytes) -> Result<Json<serde_json::Value>, Refusal> {
    let req: RunRequest = serde_json::from_slice(&body).map_err(|e| Refusal::bad(format!("the request: {e}")))?;
    let s = state.clone();
    let (id, args) = tokio::task::spawn_blocking(move || s.prepare(&req)).await.map_err(|e| Refusal { status: 500, message: e.to_string() })??;
    runs::start(state, id, args);
    Ok(Json(json!({ "ok": true, "id": id })))
}

async fn get_run(State(state): State<Shared>, Path(id): Path<u64>) -> Result<Json<runs::Run>, Refusal> {
    state.get(id).map(Json).ok_or_else(|| Refusal { status: 404, message: format!("no run {id}") })
}

async fn approve(State(state): State<Shared>, Path(id): Path<u64>) -> Result<Json<serde_json::Value>, Refusal> {
    let run = state.get(id).ok_or_else(|| Refusal { status: 404, message: format!("no run {id}") })?;
    let s = state.clone();
    let text = tokio::task::spawn_blocking(move || s.live.send(s.robot.as_ref(), &run)).await.map_err(|e| Refusal { status: 500, message: e.to_string() })??;
    Ok(Json(json!({ "ok": true, "message": text })))
}

async fn robot_view(State(state): State<Shared>) -> impl IntoResponse {
    Json(state.live.view(state.robot.as_ref()))
}

async fn robot_stop(State(state): State<Shared>) -> Result<Json<serde_json::Value>, Refusal> {
    let s = state.clone();
    let text = tokio::task::spawn_blocking(move || s.live.stop(s.robot.as_ref())).await.map_err(|e| Refusal { status: 500, message: e.to_string() })??;
    Ok(Json(json!({ "ok": true, "message": text })))
}

async fn robot_cancel(State(state): State<Shared>) -> Result<Json<serde_json::Value>, Refusal> {
    let s = state.clone();
    let text = tokio::task::spawn_blocking(move || s.live.cancel(s.robot.as_ref())).await.map_err(|e| Refusal { status: 500, message: e.to_string() })??;
    Ok(Json(json!({ "ok": true, "message": text })))
}

/// The files of a run the page may fetch, and their types (nothing else in the folder is served).
const RUN_FILES: [(&str, &str); 10] = [
    ("report.html", "text/html; charset=utf-8"),
    ("annotated.mp4", "video/mp4"),
    ("plan.json", "application/json"),
    ("rejected/plan.json", "application/json"),
    ("report.json", "application/json"),
    ("trajectory.csv", "text/csv"),
    ("overlay.png", "image/png"),
    ("plot.png", "image/png"),
    ("executed.csv", "text/csv"),
    ("executed_vs_plan.png", "image/png"),
];

/// `bytes=START-[END]` of a file of `len` bytes: the inclusive range.
fn byte_range(headers: &HeaderMap, len: u64) -> Option<(u64, u64)> {
    let spec = headers.get(header::RANGE)?.to_str().ok()?.strip_prefix("bytes=")?;
    let (a, b) = spec.split_once('-')?;
    let start: u64 = a.trim().parse().ok()?;
    let end: u64 = if b.trim().is_empty() { len.checked_sub(1)? } else { b.trim().parse::<u64>().ok()?.min(len.checked_sub(1)?) };
    (start <= end).then_some((start, end))
}

async fn run_file(State(state): State<Shared>, Path((id, file)): Path<(u64, String)>, headers: HeaderMap) -> Response {
    let Some((name, mime)) = RUN_FILES.iter().find(|(n, _)| *n == file) else {
        return refused(StatusCode::NOT_FOUND, &format!("{file}: not a file a run serves"));
    };
    let Some(run) = state.get(id) else { return refused(StatusCode::NOT_FOUND, &format!("no run {id}")) };
    let path = run.dir.join(name);
    let Ok(Ok(bytes)) = tokio::task::spawn_blocking(move || std::fs::read(path)).await else {
        return refused(StatusCode::NOT_FOUND, &format!("run {id} has no {name} (yet)"));
    };
    let len = bytes.len() as u64;
    let base = [(header::CONTENT_TYPE, *mime), (header::ACCEPT_RANGES, "bytes"), (header::CACHE_CONTROL, "no-cache")];
    match byte_range(&headers, len) {
        Some((start, end)) => {
            let part = bytes.get(start as usize..=end as usize).map(<[u8]>::to_vec).unwrap_or_default();
            let range = format!("bytes {start}-{end}/{len}");
            (StatusCode::PARTIAL_CONTENT, base, [(header::CONTENT_RANGE, range)], part).into_response()
        }
        None => (StatusCode::OK, base, bytes).into_response(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn token_compare() {
        assert!(token_matches("0123456789abcdef", "0123456789abcdef"));
        assert!(!token_matches("0123456789abcdef", "0123456789abcdeF"));
        assert!(!token_matches("0123456789abcdef", ""));
    }

    #[test]
    fn uploads_must_be_images() {
        assert!(check_image(b"").unwrap_err().contains("empty"));
        let e = check_image(b"%PDF-1.7 not an image").unwrap_err();
        assert!(e.contains("not a PNG, JPEG or WebP"), "{e}");
        // A PNG header with a broken body.
        let mut png = vec![0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];
        png.extend_from_slice(&[0; 40]);
        assert!(check_image(&png).is_err());
        let mut ok = Vec::new();
        image::RgbImage::new(80, 64).write_to(&mut std::io::Cursor::new(&mut ok), image::ImageFormat::Png).unwrap();
        assert_eq!(check_image(&ok), Ok("png"));
        let mut tiny = Vec::new();
        image::RgbImage::new(8, 8).write_to(&mut std::io::Cursor::new(&mut tiny), image::ImageFormat::Png).unwrap();
        assert!(check_image(&tiny).unwrap_err().contains("8×8"));
    }

    #[test]
    fn ranges() {
        let mut h = HeaderMap::new();
        assert_eq!(byte_range(&h, 100), None);
        h.insert(header::RANGE, HeaderValue::from_static("bytes=10-"));
        assert_eq!(byte_range(&h, 100), Some((10, 99)));
        h.insert(header::RANGE, HeaderValue::from_static("bytes=10-500"));
        assert_eq!(byte_range(&h, 100), Some((10, 99)));
        h.insert(header::RANGE, HeaderValue::from_static("bytes=200-"));
        assert_eq!(byte_range(&h, 100), None);
    }

    #[test]
    fn hosts() {
        for (host, ok) in [("127.0.0.1:7460", true), ("localhost:1", true), ("[::1]:7460", true), ("evil.example:7460", false), ("127.0.0.1.evil:80", false)] {
            let mut h = HeaderMap::new();
            h.insert(header::HOST, HeaderValue::from_static(host));
            assert_eq!(loopback_host(&h), ok, "{host}");
        }
    }
}
