//! Scene normalisation: whatever the user photographed → an 8-bit RGB image within a pixel budget,
//! and the record that maps pixels of what was sent back to pixels of the photo.
//!
//! In: the scene file's bytes (PNG, JPEG or WebP of any colour type: RGBA, grey, grey+alpha,
//! palette, 16-bit, CMYK/YCCK JPEG) and a budget `max_pixels` (or none). Out: a [`NormalisedScene`]
//! — the encoded bytes to send (the original file, untouched, when it already is 8-bit RGB PNG or
//! 3-component JPEG within the budget; otherwise a PNG of the decoded pixels converted to 8-bit
//! RGB, shrunk if over the budget) and a [`SceneInput`] record saying what was done.
//!
//! Why: cosmos-predict2.5 opens the input image without converting it to RGB, so an RGBA, grey or
//! palette PNG (or a CMYK JPEG) reaches its 3-channel tokenizer with 4 or 1 channels; and a VLM
//! server either refuses a photo larger than its context (vLLM: HTTP 400) or shrinks it silently
//! (Ollama), after which the coordinates it answers refer to an image the client never saw. Both
//! backends normalise here, and the refiner maps every coordinate it gets back with
//! [`SceneInput::photo_from_sent`].
//!
//! Conversions follow PIL's `Image.convert("RGB")`, which is what the Python servers would have
//! done had they converted: alpha is dropped (not composited), grey is replicated into three
//! channels, palette entries are expanded, 16-bit samples keep their high byte (rounded). CMYK and
//! YCCK JPEGs are converted by the JPEG decoder (`zune-jpeg`, Adobe-inverted CMYK included).
//! Shrinking keeps the aspect ratio: both sides are scaled by `sqrt(max_pixels / (w·h))` and
//! rounded down (at least 1 px), with a triangle (bilinear, area-weighted when shrinking) filter.
//!
//! Frames and units: pixels, origin at the top-left corner of the top-left pixel, x right, y
//! down; pixel centres at half-integers are mapped onto each other (the convention of
//! [`crate::geometry::camera::ResizeCrop`]). EXIF orientation and ICC profiles are not applied
//! (a rotated JPEG stays as stored, as in the servers that read the raw pixels).

use std::io::Cursor;

use serde::{Deserialize, Serialize};

use super::image::{read_header, ImageHeader, ImageHeaderError};

/// Smallest accepted pixel budget (a 64×64 image): below it no model can see anything.
pub const MIN_MAX_PIXELS: u64 = 64 * 64;

/// What was done to the scene before a backend saw it (recorded in the refined task's provenance
/// and beside a dream), so that coordinates can be mapped back and a reader can tell.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneInput {
    /// The photo's format (`png`, `jpg`, `webp`).
    pub photo_format: String,
    /// The photo's pixel layout as stored (`rgb8`, `rgba8`, `l8`, `la8`, `l16`, `rgb16`,
    /// `rgba16`, `indexed`, `cmyk`, …).
    pub photo_colour: String,
    /// Photo width, px.
    pub photo_width: u32,
    /// Photo height, px.
    pub photo_height: u32,
    /// Width of the image sent, px.
    pub sent_width: u32,
    /// Height of the image sent, px.
    pub sent_height: u32,
    /// Whether the sent file was re-encoded (PNG, 8-bit RGB) rather than the photo's own bytes.
    pub converted: bool,
    /// The budget applied, pixels (`None`: no limit).
    pub max_pixels: Option<u64>,
}

impl SceneInput {
    /// Whether the sent image has the photo's own size.
    pub fn same_size(&self) -> bool {
        self.sent_width == self.photo_width && self.sent_height == self.photo_height
    }

    /// Horizontal and vertical scale, sent px per photo px.
    pub fn scale(&self) -> (f64, f64) {
        (f64::from(self.sent_width) / f64::from(self.photo_width), f64::from(self.sent_height) / f64::from(self.photo_height))
    }

    /// A point in the sent image → the same point in the photo (pixel centres onto pixel centres).
    pub fn photo_from_sent(&self, p: [f64; 2]) -> [f64; 2] {
        if self.same_size() {
            return p;
        }
        let (sx, sy) = self.scale();
        [(p[0] + 0.5) / sx - 0.5, (p[1] + 0.5) / sy - 0.5]
    }

    /// A box `[x_min, y_min, x_max, y_max]` in the sent image → the photo (corners mapped as
    /// edges: `x / s`, so a box covering the whole sent image covers the whole photo).
    pub fn photo_box_from_sent(&self, b: [f64; 4]) -> [f64; 4] {
        if self.same_size() {
            return b;
        }
        let (sx, sy) = self.scale();
        [b[0] / sx, b[1] / sy, b[2] / sx, b[3] / sy]
    }
}

/// The image a backend sends, and what was done to get it.
#[derive(Debug, Clone, PartialEq)]
pub struct NormalisedScene {
    /// The encoded file to send.
    pub bytes: Vec<u8>,
    /// Its header (MIME type, extension, size in pixels).
    pub header: ImageHeader,
    /// What was done.
    pub input: SceneInput,
}

/// Why a scene could not be normalised.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SceneError {
    /// The header is unreadable (not PNG/JPEG/WebP, truncated, empty).
    #[error(transparent)]
    Header(#[from] ImageHeaderError),
    /// The pixels cannot be decoded.
    #[error("cannot decode the {format} image ({width}x{height}): {reason}")]
    Decode {
        /// The format.
        format: &'static str,
        /// Width from the header, px.
        width: u32,
        /// Height from the header, px.
        height: u32,
        /// The decoder's words.
        reason: String,
    },
    /// The converted image cannot be encoded.
    #[error("cannot encode the converted {width}x{height} image as PNG: {reason}")]
    Encode {
        /// Width, px.
        width: u32,
        /// Height, px.
        height: u32,
        /// The encoder's words.
        reason: String,
    },
    /// The budget is too small to be useful.
    #[error("max_pixels must be at least {min} (a 64x64 image), got {got}")]
    Budget {
        /// The smallest accepted budget.
        min: u64,
        /// The budget asked for.
        got: u64,
    },
}

/// The pixel layout a PNG's IHDR or a JPEG's SOF states, as `(name, plain_rgb8)`.
fn stored_layout(bytes: &[u8], header: &ImageHeader) -> (String, bool) {
    match header.extension {
        "png" => {
            // IHDR: bit depth at 24, colour type at 25.
            let depth = bytes.get(24).copied().unwrap_or(0);
            let kind = match bytes.get(25).copied() {
                Some(0) => "l",
                Some(2) => "rgb",
                Some(3) => "indexed",
                Some(4) => "la",
                Some(6) => "rgba",
                _ => "unknown",
            };
            let name = if kind == "indexed" { format!("indexed{depth}") } else { format!("{kind}{depth}") };
            (name, kind == "rgb" && depth == 8)
        }
        "jpg" => match jpeg_components(bytes) {
            Some((8, 3)) => ("ycbcr8".into(), true),
            Some((p, 1)) => (format!("l{p}"), false),
            Some((p, 4)) => (format!("cmyk{p}"), false),
            Some((p, n)) => (format!("{n}x{p}bit"), false),
            None => ("unknown".into(), false),
        },
        // WebP may carry alpha; always decode it.
        _ => ("webp".into(), false),
    }
}

/// `(sample precision, component count)` from a JPEG's first start-of-frame segment.
fn jpeg_components(b: &[u8]) -> Option<(u8, u8)> {
    let mut i = 2;
    loop {
        while b.get(i) == Some(&0xFF) && b.get(i + 1) == Some(&0xFF) {
            i += 1;
        }
        if b.get(i) != Some(&0xFF) {
            return None;
        }
        let marker = *b.get(i + 1)?;
        if marker == 0xD8 || marker == 0x01 || (0xD0..=0xD7).contains(&marker) {
            i += 2;
            continue;
        }
        let len = usize::from(u16::from_be_bytes([*b.get(i + 2)?, *b.get(i + 3)?]));
        let is_sof = (0xC0..=0xCF).contains(&marker) && !matches!(marker, 0xC4 | 0xC8 | 0xCC);
        if is_sof {
            // length (2), precision (1), height (2), width (2), components (1)
            return Some((*b.get(i + 4)?, *b.get(i + 9)?));
        }
        if marker == 0xD9 || len < 2 {
            return None;
        }
        i += 2 + len;
    }
}

/// The size an image of `width` × `height` is shrunk to under `max_pixels` (unchanged if it fits).
pub fn fit_within(width: u32, height: u32, max_pixels: Option<u64>) -> (u32, u32) {
    let Some(max) = max_pixels else { return (width, height) };
    let pixels = u64::from(width) * u64::from(height);
    if pixels <= max {
        return (width, height);
    }
    let s = (max as f64 / pixels as f64).sqrt();
    let mut w = ((f64::from(width) * s).floor() as u32).max(1);
    let mut h = ((f64::from(height) * s).floor() as u32).max(1);
    // Floating point may leave the product a pixel row over; take one more off the longer side.
    while u64::from(w) * u64::from(h) > max && (w > 1 || h > 1) {
        if w >= h {
            w -= 1;
        } else {
            h -= 1;
        }
    }
    (w, h)
}

/// Normalise a scene file for a backend whose budget is `max_pixels` (see the module doc).
pub fn normalise(bytes: &[u8], max_pixels: Option<u64>) -> Result<NormalisedScene, SceneError> {
    if let Some(m) = max_pixels
        && m < MIN_MAX_PIXELS
    {
        return Err(SceneError::Budget { min: MIN_MAX_PIXELS, got: m });
    }
    let header = read_header(bytes)?;
    let (colour, plain) = stored_layout(bytes, &header);
    let (w, h) = fit_within(header.width, header.height, max_pixels);
    let mut input = SceneInput {
        photo_format: header.extension.to_string(),
        photo_colour: colour,
        photo_width: header.width,
        photo_height: header.height,
        sent_width: w,
        sent_height: h,
        converted: false,
        max_pixels,
    };
    if plain && (w, h) == (header.width, header.height) {
        return Ok(NormalisedScene { bytes: bytes.to_vec(), header, input });
    }
    let decode_err = |reason: String| SceneError::Decode { format: header.extension, width: header.width, height: header.height, reason };
    let decoded = image::ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| decode_err(e.to_string()))?
        .decode()
        .map_err(|e| decode_err(e.to_string()))?;
    let mut rgb = decoded.to_rgb8();
    if (rgb.width(), rgb.height()) != (header.width, header.height) {
        return Err(decode_err(format!("the decoder gave {}x{} pixels, the header says otherwise", rgb.width(), rgb.height())));
    }
    if (w, h) != (header.width, header.height) {
        rgb = image::imageops::resize(&rgb, w, h, image::imageops::FilterType::Triangle);
    }
    let mut out = Vec::new();
    rgb.write_to(&mut Cursor::new(&mut out), image::ImageFormat::Png)
        .map_err(|e| SceneError::Encode { width: w, height: h, reason: e.to_string() })?;
    let sent_header = ImageHeader { mime: "image/png", extension: "png", width: w, height: h };
    input.converted = true;
    Ok(NormalisedScene { bytes: out, header: sent_header, input })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn png_of(img: image::DynamicImage) -> Vec<u8> {
        let mut v = Vec::new();
        img.write_to(&mut Cursor::new(&mut v), image::ImageFormat::Png).unwrap();
        v
    }

    #[test]
    fn budget_keeps_aspect_and_stays_within() {
        assert_eq!(fit_within(1280, 704, None), (1280, 704));
        assert_eq!(fit_within(1280, 704, Some(1280 * 704)), (1280, 704));
        let (w, h) = fit_within(4000, 3000, Some(3_211_264));
        assert!(u64::from(w) * u64::from(h) <= 3_211_264, "{w}x{h}");
        assert!((f64::from(w) / f64::from(h) - 4.0 / 3.0).abs() < 0.002, "{w}x{h}");
        assert!(w >= 2068 && h >= 1551, "no more than a pixel lost: {w}x{h}");
        assert_eq!(fit_within(100_000, 1, Some(4096)), (4096, 1));
    }

    #[test]
    fn plain_rgb_within_budget_passes_through_untouched() {
        let bytes = png_of(image::DynamicImage::ImageRgb8(image::RgbImage::from_pixel(40, 30, image::Rgb([1, 2, 3]))));
        let n = normalise(&bytes, Some(1 << 20)).unwrap();
        assert_eq!(n.bytes, bytes);
        assert!(!n.input.converted && n.input.same_size());
        assert_eq!(n.input.photo_colour, "rgb8");
        assert_eq!(n.input.photo_from_sent([3.0, 4.0]), [3.0, 4.0]);
    }

    #[test]
    fn coordinates_map_back_pixel_centre_to_pixel_centre() {
        let s = SceneInput {
            photo_format: "png".into(),
            photo_colour: "rgb8".into(),
            photo_width: 4000,
            photo_height: 3000,
            sent_width: 2000,
            sent_height: 1500,
            converted: true,
            max_pixels: Some(3_000_000),
        };
        assert_eq!(s.photo_from_sent([0.0, 0.0]), [0.5, 0.5]);
        assert_eq!(s.photo_from_sent([999.5, 749.5]), [1999.5, 1499.5]);
        assert_eq!(s.photo_box_from_sent([0.0, 0.0, 2000.0, 1500.0]), [0.0, 0.0, 4000.0, 3000.0]);
    }

    #[test]
    fn tiny_budgets_and_bad_files_are_errors() {
        assert_eq!(normalise(b"\x89PNG", Some(100)), Err(SceneError::Budget { min: MIN_MAX_PIXELS, got: 100 }));
        assert!(matches!(normalise(b"GIF89a....", None), Err(SceneError::Header(_))));
        // A valid header over garbage: the decoder's error, naming the format and size.
        let mut fake = b"\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR".to_vec();
        fake.extend_from_slice(&64u32.to_be_bytes());
        fake.extend_from_slice(&48u32.to_be_bytes());
        fake.extend_from_slice(&[8, 6, 0, 0, 0, 1, 2, 3, 4]);
        match normalise(&fake, None) {
            Err(SceneError::Decode { format: "png", width: 64, height: 48, .. }) => {}
            other => panic!("expected a decode error, got {other:?}"),
        }
    }
}
