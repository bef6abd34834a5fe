//! The VLM refiner against local servers that speak the real request/response shapes of vLLM
//! (OpenAI form), llama.cpp's `llama-server` and Ollama, and fail the way real ones do.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod backend_common;

use std::path::Path;
use std::time::Duration;

use backend_common::{camera, png_bytes, robot, Reply, Seen, Server};
use base64::Engine as _;
use host_planner::cancel::CancelToken;
use host_planner::refine::openai::{Dialect, OpenAiConfig, OpenAiRefiner};
use host_planner::refine::{ObjectRole, RefineError, RefineRequest, Refiner, TurnDirection};
use serde_json::{json, Value};

const COMMAND: &str = "drive to the blue box and keep clear of the green cylinder";

fn good_reply() -> Value {
    json!({
        "prompt": "The robot drives forward at 0.4 m/s, curving left by 30° to avoid the green cylinder, then stops 0.3 m in front of the blue box.",
        "target": {"label": "blue box", "colour": "blue", "shape": "box", "image_px": [900, 310], "bbox_px": [860, 270, 940, 350]},
        "avoid": [{"label": "green cylinder", "colour": "green", "shape": "cylinder", "image_px": [640, 420], "bbox_px": null}],
        "clearance_m": 0.3,
        "speed_m_s": 0.4,
        "stop_distance_m": 0.3,
        "turn": "left",
        "turn_deg": 30,
        "grounding": [
            {"role": "robot", "label": "robot", "colour": "black", "shape": null, "image_px": [300, 640], "bbox_px": null},
            {"role": "target", "label": "blue box", "colour": "blue", "shape": "box", "image_px": [900, 310], "bbox_px": null}
        ]
    })
}

/// A vLLM / OpenAI chat completion carrying `content`.
fn completion(content: &str, finish: &str) -> String {
    json!({
        "id": "chatcmpl-1", "object": "chat.completion", "created": 1, "model": "Qwen/Qwen2.5-VL-7B-Instruct",
        "choices": [{"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": finish}],
        "usage": {"prompt_tokens": 1000, "completion_tokens": 120, "total_tokens": 1120}
    })
    .to_string()
}

/// Ollama's native `/api/chat` answer.
fn ollama_answer(content: &str) -> String {
    json!({"model": "qwen2.5vl:7b", "created_at": "2026-12-14T00:00:00Z",
           "message": {"role": "assistant", "content": content}, "done_reason": "stop", "done": true})
    .to_string()
}

fn config(base: &str, dialect: Dialect) -> OpenAiConfig {
    let base_url = match dialect {
        Dialect::Ollama => base.to_string(),
        _ => format!("{base}/v1"),
    };
    OpenAiConfig { base_url, dialect, backoff_s: 0.01, max_backoff_s: 0.05, request_timeout_s: 30.0, ..OpenAiConfig::default() }
}

struct Fixture {
    scene: Vec<u8>,
    robot: hw_config::RobotConfig,
    camera: hw_config::CameraConfig,
    cancel: CancelToken,
}

impl Fixture {
    fn new() -> Self {
        Self { scene: png_bytes(1280, 704), robot: robot(), camera: camera(), cancel: CancelToken::new() }
    }

    fn req(&self) -> RefineRequest<'_> {
        RefineRequest {
            scene_path: Path::new("scene.png"),
            scene_bytes: &self.scene,
            command: COMMAND,
            robot: &self.robot,
            camera: &self.camera,
            cancel: &self.cancel,
        }
    }
}

fn assert_image_data_url(req: &Seen, scene: &[u8]) {
    let body = req.json();
    let user = &body["messages"][1];
    assert_eq!(user["role"], "user");
    let url = user["content"][0]["image_url"]["url"].as_str().expect("image_url part first");
    let b64 = url.strip_prefix("data:image/png;base64,").expect("a PNG data URL");
    assert_eq!(base64::engine::general_purpose::STANDARD.decode(b64).unwrap(), scene);
    let text = user["content"][1]["text"].as_str().unwrap();
    assert!(text.contains(COMMAND) && text.contains("1280x704"), "{text}");
    let system = body["messages"][0]["content"].as_str().unwrap();
    for step in ["Scene grounding", "Reference resolution", "Motion decomposition", "elevated third-person"] {
        assert!(system.contains(step), "system prompt lacks {step}");
    }
}

#[test]
fn vllm_form_sends_schema_image_and_key_and_parses_the_reply() {
    let server = Server::start(1, |_, _| Reply::Status(200, completion(&good_reply().to_string(), "stop")));
    let mut c = config(&server.base, Dialect::OpenAi);
    c.api_key_env = Some("DTN_TEST_KEY".into());
    let refiner = OpenAiRefiner::with_key_lookup(c, |v| (v == "DTN_TEST_KEY").then(|| "sk-local-test".to_string())).unwrap();
    assert!(!format!("{refiner:?}").contains("sk-local-test"), "the key leaked into Debug output");
    let f = Fixture::new();
    let task = refiner.refine(&f.req()).unwrap();

    let seen = server.seen();
    assert_eq!(seen.len(), 1);
    let r = &seen[0];
    assert_eq!((r.method.as_str(), r.path.as_str()), ("POST", "/v1/chat/completions"));
    assert_eq!(r.header("authorization"), Some("Bearer sk-local-test"));
    let body = r.json();
    assert_eq!(body["model"], "Qwen/Qwen2.5-VL-7B-Instruct");
    assert_eq!(body["temperature"], 0.0);
    assert_eq!(body["response_format"]["type"], "json_schema");
    assert_eq!(body["response_format"]["json_schema"]["strict"], true);
    assert_eq!(body["response_format"]["json_schema"]["schema"], host_planner::refine::schema::reply_schema());
    assert_image_data_url(r, &f.scene);

    assert_eq!(task.command, COMMAND);
    assert_eq!(task.target.as_ref().unwrap().label, "blue box");
    assert_eq!(task.target.as_ref().unwrap().image_px, Some([900.0, 310.0]));
    // Ground positions come from the camera file: the box's bottom edge, ahead and to the right.
    let g = task.target.as_ref().unwrap().ground_m.expect("target on the ground");
    assert!(g[0] > 0.5 && g[1] < 0.0, "{g:?}");
    assert_eq!(task.avoid[0].colour.as_deref(), Some("green"));
    assert_eq!((task.speed_m_s, task.turn, task.turn_deg), (Some(0.4), TurnDirection::Left, Some(30.0)));
    assert_eq!(task.grounding[0].role, ObjectRole::Robot);
    assert_eq!((task.provenance.backend.as_str(), task.provenance.model.as_str()), ("openai", "Qwen/Qwen2.5-VL-7B-Instruct"));
    assert!(task.prompt.starts_with("The robot drives forward at 0.4 m/s"));
}

#[test]
fn llama_cpp_form_puts_the_schema_directly_under_response_format() {
    let server = Server::start(1, |_, _| Reply::Status(200, completion(&good_reply().to_string(), "stop")));
    let refiner = OpenAiRefiner::new(config(&server.base, Dialect::LlamaCpp)).unwrap();
    let f = Fixture::new();
    refiner.refine(&f.req()).unwrap();
    let r = &server.seen()[0];
    assert_eq!(r.path, "/v1/chat/completions");
    assert_eq!(r.header("authorization"), None);
    let body = r.json();
    assert_eq!(body["response_format"]["type"], "json_object");
    assert_eq!(body["response_format"]["schema"], host_planner::refine::schema::reply_schema());
    assert_image_data_url(r, &f.scene);
}

#[test]
fn ollama_native_form_uses_format_and_raw_base64_images() {
    let server = Server::start(1, |_, _| Reply::Status(200, ollama_answer(&good_reply().to_string())));
    let mut c = config(&server.base, Dialect::Ollama);
    c.model = "qwen2.5vl:7b".into();
    let refiner = OpenAiRefiner::new(c).unwrap();
    let f = Fixture::new();
    let task = refiner.refine(&f.req()).unwrap();
    let r = &server.seen()[0];
    assert_eq!(r.path, "/api/chat");
    let body = r.json();
    assert_eq!(body["format"], host_planner::refine::schema::reply_schema());
    assert_eq!(body["stream"], false);
    assert_eq!(body["options"]["temperature"], 0.0);
    let img = body["messages"][1]["images"][0].as_str().unwrap();
    assert_eq!(base64::engine::general_purpose::STANDARD.decode(img).unwrap(), f.scene);
    assert_eq!(task.provenance.model, "qwen2.5vl:7b");
}

#[test]
fn a_reply_ignoring_the_schema_is_retried_with_the_error_then_accepted() {
    // vLLM without guided decoding: HTTP 200 and prose.
    let server = Server::start(2, |i, _| {
        let content = if i == 0 { "Sure! The robot should go to the blue box.".to_string() } else { good_reply().to_string() };
        Reply::Status(200, completion(&content, "stop"))
    });
    let refiner = OpenAiRefiner::new(config(&server.base, Dialect::OpenAi)).unwrap();
    let f = Fixture::new();
    let task = refiner.refine(&f.req()).unwrap();
    assert_eq!(task.target.unwrap().label, "blue box");
    let seen = server.seen();
    assert_eq!(seen.len(), 2);
    let second = seen[1].json();
    let msgs = second["messages"].as_array().unwrap();
    assert_eq!(msgs.len(), 4, "system, user, the bad reply, the correction");
    assert_eq!(msgs[2]["role"], "assistant");
    assert!(msgs[3]["content"].as_str().unwrap().contains("not valid JSON"));
}

#[test]
fn replies_that_never_validate_end_in_a_clear_error_with_an_excerpt() {
    let server = Server::start(3, |_, _| {
        let mut r = good_reply();
        r["speed_m_s"] = json!(2.5); // above the UGV's limit, within the schema's generic range
        Reply::Status(200, completion(&r.to_string(), "stop"))
    });
    let refiner = OpenAiRefiner::new(config(&server.base, Dialect::OpenAi)).unwrap();
    let f = Fixture::new();
    match refiner.refine(&f.req()) {
        Err(RefineError::InvalidReply { attempts, reason, excerpt }) => {
            assert_eq!(attempts, 3);
            assert!(reason.contains("/speed_m_s") && reason.contains("max_linear_m_s"), "{reason}");
            assert!(excerpt.starts_with("{") && excerpt.contains("green cylinder"), "{excerpt}");
        }
        other => panic!("expected InvalidReply, got {other:?}"),
    }
    assert_eq!(server.seen().len(), 3);
}

#[test]
fn a_truncated_reply_and_a_malformed_body_are_invalid_replies() {
    let server = Server::start(2, |i, _| {
        if i == 0 {
            Reply::Status(200, completion("{\"prompt\": \"The robot drives", "length"))
        } else {
            Reply::Status(200, "{\"choices\": [{\"message\": ".to_string())
        }
    });
    let mut c = config(&server.base, Dialect::OpenAi);
    c.retries = 1;
    let refiner = OpenAiRefiner::new(c).unwrap();
    let f = Fixture::new();
    match refiner.refine(&f.req()) {
        Err(RefineError::InvalidReply { attempts: 2, reason, .. }) => assert!(reason.contains("not JSON"), "{reason}"),
        other => panic!("expected InvalidReply, got {other:?}"),
    }
    // The first failure (cut off at max_tokens) is what a one-attempt run reports.
    let server = Server::start(1, |_, _| Reply::Status(200, completion("{\"prompt\": \"The robot", "length")));
    let mut c = config(&server.base, Dialect::OpenAi);
    c.retries = 0;
    match OpenAiRefiner::new(c).unwrap().refine(&f.req()) {
        Err(RefineError::InvalidReply { attempts: 1, reason, .. }) => assert!(reason.contains("max_tokens"), "{reason}"),
        other => panic!("expected InvalidReply, got {other:?}"),
    }
}

#[test]
fn http_500_is_retried_and_422_is_not() {
    let server = Server::start(2, |i, _| {
        if i == 0 {
            Reply::Status(500, "{\"object\":\"error\",\"message\":\"CUDA out of memory\",\"type\":\"InternalServerError\",\"code\":500}".into())
        } else {
            Reply::Status(200, completion(&good_reply().to_string(), "stop"))
        }
    });
    let f = Fixture::new();
    OpenAiRefiner::new(config(&server.base, Dialect::OpenAi)).unwrap().refine(&f.req()).unwrap();
    assert_eq!(server.seen().len(), 2);

    let server = Server::start(3, |_, _| Reply::Status(500, "{\"message\":\"CUDA out of memory\"}".into()));
    match OpenAiRefiner::new(config(&server.base, Dialect::OpenAi)).unwrap().refine(&f.req()) {
        Err(RefineError::Http { status: 500, attempts: 3, body_excerpt, .. }) => assert!(body_excerpt.contains("out of memory")),
        other => panic!("expected Http 500, got {other:?}"),
    }

    // vLLM answers 422 (or 400) when it cannot use the request, e.g. an unsupported schema: the
    // response-format ladder tries json_object, then no format; a server refusing all three fails
    // after those three requests, without backoff retries.
    let server = Server::start(4, |_, _| {
        Reply::Status(422, "{\"detail\":[{\"type\":\"value_error\",\"loc\":[\"body\",\"response_format\"],\"msg\":\"unsupported JSON schema\"}]}".into())
    });
    match OpenAiRefiner::new(config(&server.base, Dialect::OpenAi)).unwrap().refine(&f.req()) {
        Err(RefineError::Http { status: 422, attempts: 1, body_excerpt, .. }) => {
            assert!(body_excerpt.contains("unsupported JSON schema") && body_excerpt.contains("every response format"), "{body_excerpt}")
        }
        other => panic!("expected Http 422, got {other:?}"),
    }
    assert_eq!(server.seen().len(), 3, "one request per rung of the ladder, no retries");
}

#[test]
fn a_server_slower_than_the_timeout_is_a_timeout() {
    let server = Server::start(2, |_, _| Reply::Delayed(Duration::from_secs(20), 200, completion(&good_reply().to_string(), "stop")));
    let mut c = config(&server.base, Dialect::OpenAi);
    c.request_timeout_s = 0.3;
    c.retries = 1;
    let f = Fixture::new();
    match OpenAiRefiner::new(c).unwrap().refine(&f.req()) {
        Err(RefineError::Timeout { attempts: 2, timeout_s, .. }) => assert_eq!(timeout_s, 0.3),
        other => panic!("expected Timeout, got {other:?}"),
    }
}

#[test]
fn a_dead_server_and_a_hangup_are_unreachable() {
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let mut c = config(&format!("http://127.0.0.1:{port}"), Dialect::OpenAi);
    c.retries = 1;
    let f = Fixture::new();
    match OpenAiRefiner::new(c).unwrap().refine(&f.req()) {
        Err(e @ RefineError::Unreachable { .. }) => assert!(e.to_string().contains("BACKENDS.md")),
        other => panic!("expected Unreachable, got {other:?}"),
    }
    let server = Server::start(1, |_, _| Reply::Hangup);
    let mut c = config(&server.base, Dialect::OpenAi);
    c.retries = 0;
    assert!(matches!(OpenAiRefiner::new(c).unwrap().refine(&f.req()), Err(RefineError::Unreachable { .. })));
}

#[test]
fn cancelling_abandons_a_slow_request() {
    let server = Server::start(1, |_, _| Reply::Delayed(Duration::from_secs(30), 200, completion(&good_reply().to_string(), "stop")));
    let refiner = OpenAiRefiner::new(config(&server.base, Dialect::OpenAi)).unwrap();
    let f = Fixture::new();
    let token = f.cancel.clone();
    let canceller = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(200));
        token.cancel();
    });
    assert_eq!(refiner.refine(&f.req()), Err(RefineError::Cancelled));
    canceller.join().unwrap();
}

#[test]
fn bad_inputs_fail_before_any_request() {
    let server = Server::start(1, |_, _| Reply::Status(200, completion(&good_reply().to_string(), "stop")));
    let refiner = OpenAiRefiner::new(config(&server.base, Dialect::OpenAi)).unwrap();
    let mut f = Fixture::new();
    f.scene = b"GIF89a not a scene".to_vec();
    assert!(matches!(refiner.refine(&f.req()), Err(RefineError::Scene { .. })));
    let mut c = config(&server.base, Dialect::OpenAi);
    c.api_key_env = Some("DTN_TEST_KEY_UNSET".into());
    assert_eq!(
        OpenAiRefiner::with_key_lookup(c, |_| None).unwrap_err(),
        RefineError::MissingApiKey { var: "DTN_TEST_KEY_UNSET".into() }
    );
    let mut c = config(&server.base, Dialect::OpenAi);
    c.base_url = "https://gpu-box.invalid/v1".into();
    let f = Fixture::new();
    if !cfg!(feature = "https") {
        assert!(matches!(OpenAiRefiner::new(c).unwrap().refine(&f.req()), Err(RefineError::Config { field, .. }) if field == "base_url"));
    }
    assert!(server.seen().is_empty());
}
