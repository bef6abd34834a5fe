//! The VLM refiner against stand-ins that behave like the real servers where they differ from a
//! polite OpenAI endpoint (all stand-ins, no model: they find a blue square in the image they
//! decoded and answer its position in *their own* input frame, as Qwen2.5-VL does):
//!
//! * vLLM-like: counts Qwen2.5-VL's visual tokens (28×28 px each after its `smart_resize`, default
//!   `max_pixels` 12,845,056) plus text and `max_tokens` against `--max-model-len 16384`, and
//!   refuses an over-long request with HTTP 400 and vLLM's message ("The decoder prompt (length N)
//!   is longer than the maximum model length of 16384 …", as quoted in QwenLM/Qwen3-VL#1322);
//! * Ollama-like: shrinks images with Ollama's `SmartResize` for qwen2.5vl (multiples of 28,
//!   `maxPixels = 28·28·4·1280`, model/models/qwen25vl/process_image.go), silently;
//! * one that rejects `response_format: json_schema` (400) or any response format (422).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod backend_common;

use std::io::Cursor;
use std::path::Path;

use backend_common::{camera, robot, Reply, Seen, Server};
use base64::Engine as _;
use host_planner::cancel::CancelToken;
use host_planner::refine::openai::{Dialect, OpenAiConfig, OpenAiRefiner};
use host_planner::refine::{RefineError, RefineRequest, Refiner};
use serde_json::{json, Value};

const COMMAND: &str = "drive to the blue box";
/// Where the blue box is in the 12 MP photo (centre, px).
const BOX_CENTRE: [f64; 2] = [3000.0, 900.0];
const BOX_HALF: u32 = 60;

/// A 4000×3000 (12 MP) photo: grey floor, one blue square at [`BOX_CENTRE`].
fn photo_12mp() -> Vec<u8> {
    let (w, h) = (4000u32, 3000u32);
    let mut img = image::RgbImage::from_pixel(w, h, image::Rgb([128, 128, 128]));
    let (cx, cy) = (BOX_CENTRE[0] as u32, BOX_CENTRE[1] as u32);
    for y in cy - BOX_HALF..cy + BOX_HALF {
        for x in cx - BOX_HALF..cx + BOX_HALF {
            img.put_pixel(x, y, image::Rgb([20, 40, 230]));
        }
    }
    let mut v = Vec::new();
    img.write_to(&mut Cursor::new(&mut v), image::ImageFormat::Png).unwrap();
    v
}

/// Qwen2.5-VL's `smart_resize` (HF processor, and Ollama's port of it): round each side to a
/// multiple of 28; above `max_pixels` scale down by `sqrt(h·w / max_pixels)` and floor.
fn smart_resize(h: u32, w: u32, max_pixels: u64) -> (u32, u32) {
    let f = 28.0;
    let (hf, wf) = (f64::from(h), f64::from(w));
    let mut hb = (hf / f).round_ties_even() * f;
    let mut wb = (wf / f).round_ties_even() * f;
    if hb * wb > max_pixels as f64 {
        let beta = (hf * wf / max_pixels as f64).sqrt();
        hb = (hf / beta / f).floor() * f;
        wb = (wf / beta / f).floor() * f;
    }
    (hb as u32, wb as u32)
}

/// The image a request carries, decoded.
fn received_image(req: &Seen) -> image::RgbImage {
    let body = req.json();
    let b64 = match body["messages"][1]["images"][0].as_str() {
        Some(raw) => raw.to_string(),
        None => {
            let url = body["messages"][1]["content"][0]["image_url"]["url"].as_str().unwrap();
            url.split_once(";base64,").unwrap().1.to_string()
        }
    };
    let bytes = base64::engine::general_purpose::STANDARD.decode(b64).unwrap();
    image::load_from_memory(&bytes).unwrap().to_rgb8()
}

/// The "model": the blue square's centre and box in `img`'s pixels.
fn find_blue(img: &image::RgbImage) -> ([f64; 2], [f64; 4]) {
    let (mut n, mut sx, mut sy) = (0.0, 0.0, 0.0);
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, 0.0f64, 0.0f64);
    for (x, y, p) in img.enumerate_pixels() {
        if p[2] > 180 && p[0] < 90 && p[1] < 100 {
            let (xf, yf) = (f64::from(x) + 0.5, f64::from(y) + 0.5);
            n += 1.0;
            sx += xf;
            sy += yf;
            x0 = x0.min(xf - 0.5);
            y0 = y0.min(yf - 0.5);
            x1 = x1.max(xf + 0.5);
            y1 = y1.max(yf + 0.5);
        }
    }
    assert!(n > 0.0, "the stand-in found no blue box in the image it got");
    ([sx / n - 0.5, sy / n - 0.5], [x0, y0, x1, y1])
}

fn reply_for(centre: [f64; 2], bbox: [f64; 4]) -> Value {
    json!({
        "prompt": "The robot drives forward at 0.4 m/s, then stops 0.3 m in front of the blue box.",
        "target": {"label": "blue box", "colour": "blue", "shape": "box", "image_px": centre, "bbox_px": bbox},
        "avoid": [], "clearance_m": 0.3, "speed_m_s": 0.4, "stop_distance_m": 0.3, "turn": "straight", "turn_deg": null,
        "grounding": [{"role": "target", "label": "blue box", "colour": "blue", "shape": "box", "image_px": centre, "bbox_px": null}]
    })
}

fn completion(content: &str) -> String {
    json!({"id": "c", "object": "chat.completion", "created": 1, "model": "m",
           "choices": [{"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": "stop"}]})
    .to_string()
}

/// The vLLM-like stand-in's answer to one request.
fn vllm_like(req: &Seen, max_model_len: u64) -> Reply {
    let img = received_image(req);
    let (h, w) = smart_resize(img.height(), img.width(), 12_845_056);
    let image_tokens = u64::from(h / 28) * u64::from(w / 28);
    // The system prompt, the user turn and the schema: about 2,000 tokens of text.
    let text_tokens = 2_000;
    let max_tokens = req.json()["max_tokens"].as_u64().unwrap_or(0);
    let prompt_len = image_tokens + text_tokens;
    if prompt_len + max_tokens > max_model_len {
        let msg = format!(
            "The decoder prompt (length {prompt_len}) is longer than the maximum model length of {max_model_len}. Make sure that `max_model_len` is no smaller than the number of text tokens plus multimodal tokens. For image inputs, the number of image tokens depends on the number of images, and possibly their aspect ratios as well."
        );
        return Reply::Status(400, json!({"object": "error", "message": msg, "type": "BadRequestError", "param": null, "code": 400}).to_string());
    }
    let resized = image::imageops::resize(&img, w, h, image::imageops::FilterType::Triangle);
    let (c, b) = find_blue(&resized);
    Reply::Status(200, completion(&reply_for(c, b).to_string()))
}

/// The Ollama-like stand-in (native `/api/chat`): shrinks silently, answers in its frame.
fn ollama_like(req: &Seen) -> Reply {
    let img = received_image(req);
    let (h, w) = smart_resize(img.height(), img.width(), 28 * 28 * 4 * 1280);
    let resized = image::imageops::resize(&img, w, h, image::imageops::FilterType::Triangle);
    let (c, b) = find_blue(&resized);
    let content = reply_for(c, b).to_string();
    Reply::Status(200, json!({"model": "qwen2.5vl:7b", "message": {"role": "assistant", "content": content}, "done_reason": "stop", "done": true}).to_string())
}

fn config(base: &str, dialect: Dialect) -> OpenAiConfig {
    let base_url = if dialect == Dialect::Ollama { base.to_string() } else { format!("{base}/v1") };
    OpenAiConfig { base_url, dialect, backoff_s: 0.01, max_backoff_s: 0.05, request_timeout_s: 60.0, ..OpenAiConfig::default() }
}

fn refine(c: OpenAiConfig, scene: &[u8]) -> Result<host_planner::refine::RefinedTask, RefineError> {
    let (robot, camera, cancel) = (robot(), camera(), CancelToken::new());
    let req = RefineRequest { scene_path: Path::new("photo.png"), scene_bytes: scene, command: COMMAND, robot: &robot, camera: &camera, cancel: &cancel };
    OpenAiRefiner::new(c).unwrap().refine(&req)
}

fn assert_near_box(p: [f64; 2], tol_px: f64) {
    let d = ((p[0] - BOX_CENTRE[0]).powi(2) + (p[1] - BOX_CENTRE[1]).powi(2)).sqrt();
    assert!(d <= tol_px, "target at {p:?}, the box is at {BOX_CENTRE:?} in the photo ({d:.1} px off)");
}

#[test]
fn a_12_mp_photo_fits_a_vllm_context_of_16384_and_its_coordinates_come_back_in_photo_pixels() {
    let photo = photo_12mp();
    let server = Server::start(1, |_, r| vllm_like(r, 16_384));
    let task = refine(config(&server.base, Dialect::OpenAi), &photo).unwrap();
    let seen = server.seen();
    assert_eq!(seen.len(), 1);
    let sent = received_image(&seen[0]);
    assert!(u64::from(sent.width()) * u64::from(sent.height()) <= host_planner::refine::openai::DEFAULT_MAX_PIXELS);
    let text = seen[0].json()["messages"][1]["content"][1]["text"].as_str().unwrap().to_string();
    assert!(text.contains(&format!("{}x{}", sent.width(), sent.height())), "the model is told the size it was sent: {text}");
    let target = task.target.as_ref().unwrap();
    // The server answered in its 28-multiple frame (a few px from the sent one), mapped back 1.9x.
    assert_near_box(target.image_px.unwrap(), 12.0);
    let b = target.bbox_px.unwrap();
    assert!((b[2] - b[0] - 120.0).abs() < 8.0, "box width in photo px: {b:?}");
    let input = task.provenance.scene_input.as_ref().unwrap();
    assert_eq!((input.photo_width, input.photo_height, input.sent_width, input.sent_height), (4000, 3000, sent.width(), sent.height()));
    assert!(input.converted);
}

#[test]
fn without_a_pixel_budget_vllm_refuses_the_photo_and_the_error_says_what_to_change() {
    let photo = photo_12mp();
    let server = Server::start(3, |_, r| vllm_like(r, 16_384));
    let mut c = config(&server.base, Dialect::OpenAi);
    c.max_pixels = None;
    match refine(c, &photo) {
        Err(RefineError::Http { status: 400, body_excerpt, .. }) => {
            assert!(body_excerpt.contains("maximum model length") && body_excerpt.contains("max_pixels"), "{body_excerpt}")
        }
        other => panic!("expected HTTP 400, got {other:?}"),
    }
    assert_eq!(server.seen().len(), 1, "a context overflow does not walk the response-format ladder");
}

#[test]
fn an_ollama_server_that_shrinks_the_photo_still_yields_photo_coordinates() {
    let photo = photo_12mp();
    let server = Server::start(1, |_, r| ollama_like(r));
    let mut c = config(&server.base, Dialect::Ollama);
    c.model = "qwen2.5vl:7b".into();
    let task = refine(c, &photo).unwrap();
    assert_near_box(task.target.as_ref().unwrap().image_px.unwrap(), 12.0);
    assert_near_box(task.grounding[0].object.image_px.unwrap(), 12.0);
    // Ground positions were computed from the photo's pixels against the camera file's size:
    // the 4:3 photo does not match the 1280x704 camera, so none are filled (not wrong ones).
    assert!(task.target.as_ref().unwrap().ground_m.is_none());
}

#[test]
fn a_server_rejecting_json_schema_gets_json_object_and_the_report_says_so() {
    let scene = backend_common::real_png(1280, 704);
    let server = Server::start(2, |i, r| {
        let rf = &r.json()["response_format"];
        if rf["type"] == "json_schema" {
            assert_eq!(i, 0);
            Reply::Status(400, json!({"object": "error", "message": "xgrammar does not support the given JSON schema", "type": "BadRequestError", "code": 400}).to_string())
        } else {
            assert_eq!(rf, &json!({"type": "json_object"}));
            Reply::Status(200, completion(&reply_for([900.0, 310.0], [860.0, 270.0, 940.0, 350.0]).to_string()))
        }
    });
    let task = refine(config(&server.base, Dialect::OpenAi), &scene).unwrap();
    assert_eq!(server.seen().len(), 2);
    let so = task.provenance.structured_output.as_ref().unwrap();
    assert_eq!(so.used, "json_object");
    assert_eq!(so.refused.len(), 1);
    assert_eq!((so.refused[0].format.as_str(), so.refused[0].status), ("json_schema", 400));
    assert!(so.refused[0].message.contains("xgrammar"));
    // What report.json's `task` carries (the task is serialised into it as is).
    let in_report = serde_json::to_value(&task).unwrap();
    assert_eq!(in_report["provenance"]["structured_output"]["used"], "json_object");
    assert_eq!(in_report["provenance"]["scene_input"]["sent_width"], 1280);
}

#[test]
fn a_server_rejecting_every_response_format_is_asked_without_one_and_validated() {
    let scene = backend_common::real_png(1280, 704);
    for dialect in [Dialect::OpenAi, Dialect::LlamaCpp, Dialect::Ollama] {
        let server = Server::start(3, move |_, r| {
            let b = r.json();
            let constrained = if dialect == Dialect::Ollama { b.get("format").is_some() } else { b.get("response_format").is_some() };
            if constrained {
                return Reply::Status(422, "{\"detail\": \"response_format is not supported\"}".into());
            }
            let content = reply_for([900.0, 310.0], [860.0, 270.0, 940.0, 350.0]).to_string();
            if dialect == Dialect::Ollama {
                Reply::Status(200, json!({"message": {"role": "assistant", "content": content}, "done_reason": "stop", "done": true}).to_string())
            } else {
                Reply::Status(200, completion(&content))
            }
        });
        let task = refine(config(&server.base, dialect), &scene).unwrap();
        let seen = server.seen();
        assert_eq!(seen.len(), 3, "{dialect:?}: json_schema, json_object, none");
        if dialect == Dialect::Ollama {
            assert_eq!(seen[1].json()["format"], "json");
        }
        let so = task.provenance.structured_output.unwrap();
        assert_eq!(so.used, "none", "{dialect:?}");
        assert_eq!(so.refused.iter().map(|r| r.format.as_str()).collect::<Vec<_>>(), ["json_schema", "json_object"]);
    }
}
