//! Scene normalisation (backend/scene.rs) on every pixel layout a user's photo may have: RGBA,
//! grey, grey+alpha, palette, 16-bit grey/RGB/RGBA PNGs, CMYK and grey JPEGs, and a 12 MP photo
//! under a budget. Each result must decode as 8-bit RGB with the colours PIL's
//! `Image.convert("RGB")` gives (the palette and CMYK fixtures were written by PIL 13 from a
//! red | blue image: tests/fixtures/scenes/).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::io::Cursor;
use std::path::Path;

use host_planner::backend::scene::{normalise, SceneInput};

const RED: [u8; 3] = [255, 0, 0];
const BLUE: [u8; 3] = [0, 0, 255];

fn fixture(name: &str) -> Vec<u8> {
    std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/scenes").join(name)).unwrap()
}

fn encode(img: image::DynamicImage, format: image::ImageFormat) -> Vec<u8> {
    let mut v = Vec::new();
    img.write_to(&mut Cursor::new(&mut v), format).unwrap();
    v
}

/// A 64×48 image, left half red, right half blue, in 16-bit RGBA (converted below).
fn red_blue() -> image::DynamicImage {
    let img = image::ImageBuffer::from_fn(64, 48, |x, _| if x < 32 { image::Rgba([65535u16, 0, 0, 40000]) } else { image::Rgba([0, 0, 65535, 65535]) });
    image::DynamicImage::ImageRgba16(img)
}

/// Normalise, check the result is an 8-bit RGB PNG of the same size, return its pixels.
fn rgb_of(bytes: &[u8], expect_colour: &str) -> (image::RgbImage, SceneInput) {
    let n = normalise(bytes, None).unwrap();
    assert_eq!(n.input.photo_colour, expect_colour);
    assert!(n.input.converted, "{expect_colour} must be re-encoded");
    assert_eq!(n.header.mime, "image/png");
    // The sent PNG's IHDR says 8-bit RGB (colour type 2), which is what a 3-channel tokenizer takes.
    assert_eq!((n.bytes[24], n.bytes[25]), (8, 2), "{expect_colour}: bit depth and colour type of the sent PNG");
    let img = image::load_from_memory(&n.bytes).unwrap();
    assert_eq!(img.color(), image::ColorType::Rgb8);
    (img.to_rgb8(), n.input)
}

fn close(a: [u8; 3], b: [u8; 3], tol: u8) -> bool {
    a.iter().zip(b).all(|(x, y)| x.abs_diff(y) <= tol)
}

#[test]
fn every_png_layout_becomes_8_bit_rgb_with_the_colours_pil_gives() {
    let src = red_blue();
    let cases: Vec<(image::DynamicImage, &str)> = vec![
        (image::DynamicImage::ImageRgba8(src.to_rgba8()), "rgba8"),
        (image::DynamicImage::ImageRgb16(src.to_rgb16()), "rgb16"),
        (src.clone(), "rgba16"),
        (image::DynamicImage::ImageLuma8(src.to_luma8()), "l8"),
        (image::DynamicImage::ImageLumaA8(src.to_luma_alpha8()), "la8"),
        (image::DynamicImage::ImageLuma16(src.to_luma16()), "l16"),
    ];
    for (img, colour) in cases {
        let grey = colour.starts_with('l');
        let (rgb, input) = rgb_of(&encode(img.clone(), image::ImageFormat::Png), colour);
        assert_eq!((input.sent_width, input.sent_height), (64, 48));
        let (left, right) = (rgb.get_pixel(5, 5).0, rgb.get_pixel(60, 40).0);
        if grey {
            // Grey is replicated into three equal channels; alpha is dropped, not composited.
            let l = img.to_luma8().get_pixel(5, 5).0[0];
            assert_eq!(left, [l, l, l], "{colour}");
            assert!(left[0] != right[0], "{colour}: both halves must stay distinguishable");
        } else {
            assert_eq!((left, right), (RED, BLUE), "{colour}: alpha dropped, 16-bit to 8-bit");
        }
    }
}

#[test]
fn a_palette_png_and_a_cmyk_jpeg_become_rgb() {
    let (rgb, _) = rgb_of(&fixture("palette.png"), "indexed1");
    assert_eq!((rgb.get_pixel(5, 5).0, rgb.get_pixel(60, 40).0), (RED, BLUE));
    // PIL's CMYK JPEG (Adobe, inverted): PIL reads it back as (255,0,0) | (0,0,255).
    let (rgb, input) = rgb_of(&fixture("cmyk.jpg"), "cmyk8");
    assert_eq!(input.photo_format, "jpg");
    assert!(close(rgb.get_pixel(5, 5).0, RED, 12), "left half {:?}", rgb.get_pixel(5, 5));
    assert!(close(rgb.get_pixel(60, 40).0, BLUE, 12), "right half {:?}", rgb.get_pixel(60, 40));
}

#[test]
fn a_grey_jpeg_is_converted_and_an_rgb_jpeg_passes_through() {
    let src = red_blue();
    let grey = encode(image::DynamicImage::ImageLuma8(src.to_luma8()), image::ImageFormat::Jpeg);
    let (rgb, _) = rgb_of(&grey, "l8");
    let p = rgb.get_pixel(5, 5).0;
    assert!(p[0] == p[1] && p[1] == p[2]);
    let colour = encode(image::DynamicImage::ImageRgb8(src.to_rgb8()), image::ImageFormat::Jpeg);
    let n = normalise(&colour, Some(1 << 20)).unwrap();
    assert!(!n.input.converted);
    assert_eq!(n.bytes, colour, "an 8-bit 3-component JPEG within the budget is sent as it is");
}

#[test]
fn a_12_mp_photo_is_shrunk_within_the_budget_and_points_map_back() {
    let (w, h) = (4000u32, 3000u32);
    let mut img = image::RgbImage::from_pixel(w, h, image::Rgb([128, 128, 128]));
    for y in 840..960 {
        for x in 2940..3060 {
            img.put_pixel(x, y, image::Rgb([20, 40, 230]));
        }
    }
    let photo = encode(image::DynamicImage::ImageRgb8(img), image::ImageFormat::Png);
    let budget = host_planner::refine::openai::DEFAULT_MAX_PIXELS;
    let n = normalise(&photo, Some(budget)).unwrap();
    let i = &n.input;
    assert!(u64::from(i.sent_width) * u64::from(i.sent_height) <= budget);
    assert!((f64::from(i.sent_width) / f64::from(i.sent_height) - 4.0 / 3.0).abs() < 1e-3);
    assert_eq!((n.header.width, n.header.height), (i.sent_width, i.sent_height));
    let sent = image::load_from_memory(&n.bytes).unwrap().to_rgb8();
    let (mut k, mut sx, mut sy) = (0.0, 0.0, 0.0);
    for (x, y, p) in sent.enumerate_pixels() {
        if p[2] > 180 {
            k += 1.0;
            sx += f64::from(x);
            sy += f64::from(y);
        }
    }
    let back = i.photo_from_sent([sx / k, sy / k]);
    // The square's centre is (2999.5, 899.5) in pixel-centre coordinates.
    assert!((back[0] - 2999.5).abs() < 1.5 && (back[1] - 899.5).abs() < 1.5, "{back:?}");
}
