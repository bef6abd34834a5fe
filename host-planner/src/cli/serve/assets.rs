//! The app's page, script and style, embedded in the binary (nothing is fetched from anywhere
//! else; the review page of a run is that run's own `report.html`, shown in a frame).

/// `GET /`.
pub const INDEX_HTML: &str = include_str!("assets/index.html");
/// `GET /app.js`.
pub const APP_JS: &str = include_str!("assets/app.js");
/// `GET /app.css`.
pub const APP_CSS: &str = include_str!("assets/app.css");
