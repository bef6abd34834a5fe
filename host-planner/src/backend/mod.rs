//! The toolbox the model backends share (the VLM refiner and the Cosmos dreamers): the blocking
//! HTTP client with timeouts and cancellation ([`http`]), the scene image's header ([`image`]),
//! the scene's normalisation to 8-bit RGB within a backend's pixel budget ([`scene`]), API keys that never print ([`ApiKey`]), `key=value` options ([`split_option`]) and message
//! excerpts.
//!
//! In: URLs, encoded images, option strings. Out: responses, image formats and sizes in pixels,
//! parsed options. No backend's types: [`crate::refine`] and [`crate::dream`] both build on it.

pub mod http;
pub mod image;
pub mod scene;

/// An API key read from the environment. Its `Debug` output never shows it.
#[derive(Clone, PartialEq, Eq)]
pub struct ApiKey(String);

impl ApiKey {
    /// Wrap a secret obtained elsewhere.
    pub(crate) fn new(secret: &str) -> Self {
        Self(secret.to_string())
    }

    /// The secret itself (only for the `Authorization` header).
    pub(crate) fn expose(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Debug for ApiKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ApiKey(***)")
    }
}

/// Split a `key=value` option (as given to `--refiner-opt` / `--dreamer-opt`).
pub fn split_option(opt: &str) -> Option<(&str, &str)> {
    let (k, v) = opt.split_once('=')?;
    let k = k.trim();
    (!k.is_empty()).then_some((k, v.trim()))
}

/// Cut `text` to at most `max_chars` characters, marking the cut; for error messages.
pub(crate) fn excerpt(text: &str, max_chars: usize) -> String {
    let mut out: String = text.chars().take(max_chars).collect();
    if text.chars().count() > max_chars {
        out.push('…');
    }
    out.replace('\n', "\\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn excerpt_cuts_and_marks() {
        assert_eq!(excerpt("abcdef", 3), "abc…");
        assert_eq!(excerpt("a\nb", 10), "a\\nb");
    }
}
