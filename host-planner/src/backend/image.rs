//! The format and size of an encoded scene image, read from its header (no decoding).
//!
//! In: the bytes of a PNG, JPEG or WebP file. Out: [`ImageHeader`] — MIME type, file extension
//! and size in pixels — for `data:` URLs, for telling a VLM the pixel frame it must answer in,
//! and for the resize + crop a video model applies. Both backends (refine and dream) use it.

/// What an image file's header says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImageHeader {
    /// `image/png`, `image/jpeg` or `image/webp`.
    pub mime: &'static str,
    /// Lower-case file extension without the dot (`png`, `jpg`, `webp`).
    pub extension: &'static str,
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
}

/// Why a header could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ImageHeaderError {
    /// Not a PNG, JPEG or WebP file.
    #[error("not a PNG, JPEG or WebP file (starts with {magic})")]
    UnknownFormat {
        /// The first bytes, hex.
        magic: String,
    },
    /// The file ends before its size is stated.
    #[error("{format} file is truncated before its image size")]
    Truncated {
        /// The format.
        format: &'static str,
    },
    /// A zero width or height.
    #[error("{format} header gives an empty image ({width}x{height})")]
    Empty {
        /// The format.
        format: &'static str,
        /// Width, px.
        width: u32,
        /// Height, px.
        height: u32,
    },
}

/// Read the format and size from an encoded image.
pub fn read_header(bytes: &[u8]) -> Result<ImageHeader, ImageHeaderError> {
    let h = if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        png(bytes)?
    } else if bytes.starts_with(&[0xFF, 0xD8]) {
        jpeg(bytes)?
    } else if bytes.len() >= 12 && &bytes[0..4] == b"RIFF" && &bytes[8..12] == b"WEBP" {
        webp(bytes)?
    } else {
        let magic = bytes.iter().take(8).map(|b| format!("{b:02x}")).collect::<Vec<_>>().join(" ");
        return Err(ImageHeaderError::UnknownFormat { magic });
    };
    if h.width == 0 || h.height == 0 {
        return Err(ImageHeaderError::Empty { format: h.extension, width: h.width, height: h.height });
    }
    Ok(h)
}

fn be32(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_be_bytes(b.get(at..at + 4)?.try_into().ok()?))
}

fn be16(b: &[u8], at: usize) -> Option<u16> {
    Some(u16::from_be_bytes(b.get(at..at + 2)?.try_into().ok()?))
}

fn le16(b: &[u8], at: usize) -> Option<u16> {
    Some(u16::from_le_bytes(b.get(at..at + 2)?.try_into().ok()?))
}

fn le24(b: &[u8], at: usize) -> Option<u32> {
    let s = b.get(at..at + 3)?;
    Some(u32::from(s[0]) | (u32::from(s[1]) << 8) | (u32::from(s[2]) << 16))
}

fn png(b: &[u8]) -> Result<ImageHeader, ImageHeaderError> {
    // Signature (8), IHDR length (4), "IHDR" (4), width (4), height (4).
    let t = ImageHeaderError::Truncated { format: "png" };
    if b.get(12..16) != Some(b"IHDR") {
        return Err(t);
    }
    let (Some(width), Some(height)) = (be32(b, 16), be32(b, 20)) else { return Err(t) };
    Ok(ImageHeader { mime: "image/png", extension: "png", width, height })
}

fn jpeg(b: &[u8]) -> Result<ImageHeader, ImageHeaderError> {
    // Walk the marker segments to the first start-of-frame (SOF0..SOF15 except DHT, JPG, DAC).
    let t = ImageHeaderError::Truncated { format: "jpg" };
    let mut i = 2;
    loop {
        // Skip fill bytes.
        while b.get(i) == Some(&0xFF) && b.get(i + 1) == Some(&0xFF) {
            i += 1;
        }
        if b.get(i) != Some(&0xFF) {
            return Err(t);
        }
        let Some(&marker) = b.get(i + 1) else { return Err(t) };
        if marker == 0xD8 || marker == 0x01 || (0xD0..=0xD7).contains(&marker) {
            i += 2;
            continue;
        }
        let Some(len) = be16(b, i + 2) else { return Err(t) };
        let is_sof = (0xC0..=0xCF).contains(&marker) && !matches!(marker, 0xC4 | 0xC8 | 0xCC);
        if is_sof {
            // length (2), precision (1), height (2), width (2)
            let (Some(height), Some(width)) = (be16(b, i + 5), be16(b, i + 7)) else { return Err(t) };
            return Ok(ImageHeader { mime: "image/jpeg", extension: "jpg", width: u32::from(width), height: u32::from(height) });
        }
        if marker == 0xD9 || len < 2 {
            return Err(t);
        }
        i += 2 + usize::from(len);
    }
}

fn webp(b: &[u8]) -> Result<ImageHeader, ImageHeaderError> {
    let t = ImageHeaderError::Truncated { format: "webp" };
    let (width, height) = match b.get(12..16) {
        Some(b"VP8 ") => {
            // frame tag (3), start code (3), then 14-bit width and height.
            let (Some(w), Some(h)) = (le16(b, 26), le16(b, 28)) else { return Err(t) };
            (u32::from(w & 0x3FFF), u32::from(h & 0x3FFF))
        }
        Some(b"VP8L") => {
            let Some(s) = b.get(21..25) else { return Err(t) };
            let bits = u32::from_le_bytes([s[0], s[1], s[2], s[3]]);
            ((bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1)
        }
        Some(b"VP8X") => {
            let (Some(w), Some(h)) = (le24(b, 24), le24(b, 27)) else { return Err(t) };
            (w + 1, h + 1)
        }
        _ => return Err(t),
    };
    Ok(ImageHeader { mime: "image/webp", extension: "webp", width, height })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn png_header(w: u32, h: u32) -> Vec<u8> {
        let mut v = b"\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR".to_vec();
        v.extend_from_slice(&w.to_be_bytes());
        v.extend_from_slice(&h.to_be_bytes());
        v.extend_from_slice(&[8, 2, 0, 0, 0]);
        v
    }

    #[test]
    fn reads_png() {
        let h = read_header(&png_header(1280, 704)).unwrap();
        assert_eq!((h.mime, h.width, h.height), ("image/png", 1280, 704));
        assert_eq!(read_header(&png_header(1280, 704)[..18]), Err(ImageHeaderError::Truncated { format: "png" }));
        assert!(matches!(read_header(&png_header(0, 5)), Err(ImageHeaderError::Empty { .. })));
    }

    #[test]
    fn reads_jpeg_after_app_segments() {
        // SOI, APP0 (16 bytes), SOF0 with 480x640 (height, width).
        let mut v = vec![0xFF, 0xD8, 0xFF, 0xE0, 0x00, 0x10];
        v.extend_from_slice(&[0; 14]);
        v.extend_from_slice(&[0xFF, 0xC0, 0x00, 0x11, 0x08, 0x01, 0xE0, 0x02, 0x80, 0x03]);
        let h = read_header(&v).unwrap();
        assert_eq!((h.mime, h.extension, h.width, h.height), ("image/jpeg", "jpg", 640, 480));
        assert!(matches!(read_header(&v[..10]), Err(ImageHeaderError::Truncated { .. })));
    }

    #[test]
    fn reads_webp_lossless() {
        // RIFF....WEBPVP8L, chunk size (4), signature 0x2f, then 14+14 bits of (w-1, h-1).
        let (w, h) = (320u32, 200u32);
        let bits = (w - 1) | ((h - 1) << 14);
        let mut v = b"RIFF\0\0\0\0WEBPVP8L\0\0\0\0\x2f".to_vec();
        v.extend_from_slice(&bits.to_le_bytes());
        let hd = read_header(&v).unwrap();
        assert_eq!((hd.width, hd.height, hd.mime), (320, 200, "image/webp"));
    }

    #[test]
    fn rejects_other_files() {
        assert!(matches!(read_header(b"GIF89a...."), Err(ImageHeaderError::UnknownFormat { .. })));
    }
}
