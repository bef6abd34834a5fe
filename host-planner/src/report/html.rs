//! `report.html`: one self-contained review page per output folder, for a person deciding
//! whether to send the robot.
//!
//! In: the files of a finished run's folder — `report.json` (required), `plan.json` (or
//! `rejected/plan.json`), `overlay.png` (the path drawn on the scene as the video model saw
//! it), `executed.csv` and the dream's ground truth when they exist, and whether
//! `annotated.mp4` is there; or, for `eval`, the [`crate::eval::EvalReport`]. Out:
//! `report.html` in the same folder: inline CSS and hand-written JS (`report.css`,
//! `report.js` beside this file, embedded at build time), the data embedded as JSON, the scene
//! image as a `data:` URI and the video referenced beside it as `annotated.mp4`. It loads
//! nothing from the network (no `http(s)://` in any `src` or `href`), so it opens offline.
//!
//! The page shows the refined task and the verdict, the dream video with a frame scrubber, the
//! path over the scene image, an interactive top-down plot (plan, per-frame measurements, the
//! filtered trajectory, camera centres, grounded objects, ground truth and the executed path
//! when known; wheel to zoom, drag to pan, hover for frame, time and speed), the dream checks
//! (figure, threshold, pass), per-stage timings and the error against ground truth. The eval
//! page shows the table and a grid of one top-down panel per trial, each linking to the trial's
//! own `report.html`. Positions are plan frame, m; times s.

use std::path::{Path, PathBuf};

use base64::Engine as _;
use serde_json::{json, Value};

use super::{replace_file, ReportError};

/// The page's file name.
pub const REPORT_HTML: &str = "report.html";

const TEMPLATE: &str = include_str!("report.html");
const STYLE: &str = include_str!("report.css");
const SCRIPT: &str = include_str!("report.js");

fn io_err(path: &Path, e: impl std::fmt::Display) -> ReportError {
    ReportError::Io { path: path.to_path_buf(), message: e.to_string() }
}

/// A JSON value as text that is safe inside `<script type="application/json">` (no `</`, no
/// `<!--`).
fn script_json(v: &Value) -> String {
    // '<', '>' and '&' occur only inside JSON strings, where \u escapes mean the same: neither
    // "</script>" nor "<!--" can appear, and the text is still valid JSON.
    v.to_string().replace('<', "\\u003c").replace('>', "\\u003e").replace('&', "\\u0026")
}

/// The page for `data` (a `{"kind": "run" | "eval", ...}` object) with `title`.
pub fn render(title: &str, data: &Value) -> String {
    let title = title.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;");
    TEMPLATE
        .replace("{{TITLE}}", &title)
        .replace("/*{{STYLE}}*/", STYLE)
        .replace("/*{{SCRIPT}}*/", SCRIPT)
        .replace("{{DATA}}", &script_json(data))
}

/// `t,x,y…` CSV rows as `[[c0, c1, …]]` of the named columns (rows that do not parse are left out).
fn csv_columns(text: &str, columns: &[&str]) -> Vec<Vec<f64>> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').map(str::trim).collect();
    let Some(idx) = columns.iter().map(|c| header.iter().position(|h| h == c)).collect::<Option<Vec<usize>>>() else { return Vec::new() };
    lines
        .filter_map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            idx.iter().map(|&i| v.get(i).and_then(|s| s.trim().parse::<f64>().ok())).collect::<Option<Vec<f64>>>()
        })
        .collect()
}

/// Every `step`-th row (and the last), so that a long log stays small on the page.
fn thin(rows: Vec<Vec<f64>>, max: usize) -> Vec<Vec<f64>> {
    if rows.len() <= max || max == 0 {
        return rows;
    }
    let step = rows.len().div_ceil(max);
    let last = rows.len() - 1;
    rows.into_iter().enumerate().filter(|(i, _)| i % step == 0 || *i == last).map(|(_, r)| r).collect()
}

fn round(v: f64, digits: i32) -> Value {
    let s = 10f64.powi(digits);
    json!((v * s).round() / s)
}

/// A PNG file as a `data:` URI, when it is there.
fn png_data_uri(path: &Path) -> Option<String> {
    let bytes = std::fs::read(path).ok()?;
    Some(format!("data:image/png;base64,{}", base64::engine::general_purpose::STANDARD.encode(bytes)))
}

/// The per-frame rows of report.json as compact arrays:
/// `[frame, t, x, y, measured_x | null, measured_y | null, camera_x, camera_y, flag]`.
fn per_frame(report: &Value) -> Vec<Value> {
    let rows = report.get("per_frame").and_then(Value::as_array).cloned().unwrap_or_default();
    rows.iter()
        .map(|r| {
            let f = |k: &str| r.get(k).and_then(Value::as_f64);
            let m = r.get("measured").and_then(Value::as_array);
            let m_at = |i: usize| m.and_then(|m| m.get(i)).and_then(Value::as_f64).map_or(Value::Null, |v| round(v, 4));
            let cam = |k: &str| r.get("camera").and_then(|c| c.get(k)).and_then(Value::as_f64).map_or(Value::Null, |v| round(v, 4));
            json!([
                f("frame").unwrap_or(0.0),
                f("t").map_or(Value::Null, |v| round(v, 4)),
                f("x").map_or(Value::Null, |v| round(v, 4)),
                f("y").map_or(Value::Null, |v| round(v, 4)),
                m_at(0),
                m_at(1),
                cam("x"),
                cam("y"),
                r.get("flag").cloned().unwrap_or(Value::Null),
            ])
        })
        .collect()
}

/// The grounded objects of the refined task: `{label, role, x, y}`.
fn objects(report: &Value) -> Vec<Value> {
    let Some(g) = report.pointer("/task/grounding").and_then(Value::as_array) else { return Vec::new() };
    g.iter()
        .filter_map(|o| {
            let gm = o.pointer("/object/ground_m")?.as_array()?;
            Some(json!({
                "label": o.pointer("/object/label").cloned().unwrap_or(Value::Null),
                "role": o.get("role").cloned().unwrap_or(Value::Null),
                "x": gm.first()?.as_f64()?,
                "y": gm.get(1)?.as_f64()?,
            }))
        })
        .collect()
}

/// The data of a run folder's page (see the module doc).
pub fn run_data(out: &Path) -> Result<Value, ReportError> {
    let report_path = out.join("report.json");
    let text = std::fs::read_to_string(&report_path).map_err(|e| io_err(&report_path, e))?;
    let mut report: Value = serde_json::from_str(&text).map_err(|e| io_err(&report_path, format!("not JSON: {e}")))?;
    let frames = per_frame(&report);
    let objs = objects(&report);
    if let Some(map) = report.as_object_mut() {
        map.remove("per_frame");
    }
    let (plan_path, rejected) = if out.join("plan.json").is_file() { (out.join("plan.json"), false) } else { (out.join(super::REJECTED_DIR).join("plan.json"), true) };
    let plan: Value = std::fs::read_to_string(&plan_path).ok().and_then(|t| serde_json::from_str(&t).ok()).unwrap_or(Value::Null);
    let truth_file = report.pointer("/inputs/ground_truth").and_then(Value::as_str).map(PathBuf::from);
    let truth = truth_file
        .and_then(|p| std::fs::read_to_string(p).ok())
        .map(|t| thin(csv_columns(&t, &["x", "y"]), 2000))
        .unwrap_or_default();
    let executed = std::fs::read_to_string(out.join("executed.csv")).map(|t| thin(csv_columns(&t, &["t", "x", "y"]), 2000)).unwrap_or_default();
    let fps = report.pointer("/video/fps").and_then(Value::as_f64).unwrap_or(0.0);
    Ok(json!({
        "kind": "run",
        "report": report,
        "per_frame": frames,
        "objects": objs,
        "plan": plan,
        "plan_rejected": rejected && !plan.is_null(),
        "truth": truth,
        "executed": executed,
        "fps": fps,
        "video": if out.join("annotated.mp4").is_file() { Value::from("annotated.mp4") } else { Value::Null },
        "scene": png_data_uri(&out.join("overlay.png")),
    }))
}

/// Writes `report.html` for the run folder `out` (after report.json and the plan are in
/// place); its path.
pub fn write_run(out: &Path) -> Result<PathBuf, ReportError> {
    let data = run_data(out)?;
    let command = data.pointer("/report/task/command").and_then(Value::as_str).map(str::to_string);
    let title = match command {
        Some(c) => format!("DreamToNav — {c}"),
        None => format!("DreamToNav — {}", data.pointer("/report/inputs/video").and_then(Value::as_str).unwrap_or("extraction")),
    };
    let path = out.join(REPORT_HTML);
    replace_file(&path, render(&title, &data).as_bytes())?;
    Ok(path)
}

/// Writes `report.html` for an eval's output folder `out`: the table and the trial grid
/// (`trials` and `rows` as in eval.json); its path.
pub fn write_eval(out: &Path, report: &crate::eval::EvalReport) -> Result<PathBuf, ReportError> {
    let mut value = serde_json::to_value(report).map_err(|e| ReportError::Encode(e.to_string()))?;
    // Each trial's folder, relative to the eval folder when it is inside it (the page's links).
    if let Some(trials) = value.get_mut("trials").and_then(Value::as_array_mut) {
        for (t, trial) in trials.iter_mut().zip(&report.trials) {
            // The paths grid.png draws (not in eval.json), thinned and rounded for the page.
            let pts = |p: &[(f64, f64)]| -> Value { thin(p.iter().map(|&(x, y)| vec![x, y]).collect(), 400).into_iter().map(|r| json!([round(r[0], 3), round(r[1], 3)])).collect() };
            if let Some(map) = t.as_object_mut() {
                map.insert("plan_path".into(), pts(&trial.plan_path));
                map.insert("true_path".into(), pts(&trial.true_path));
            }
            let folder = t.get("folder").and_then(Value::as_str).map(PathBuf::from);
            let link = folder.filter(|f| f.join(REPORT_HTML).is_file()).map(|f| f.strip_prefix(out).map(Path::to_path_buf).unwrap_or(f).join(REPORT_HTML));
            if let Some(map) = t.as_object_mut() {
                map.insert("report_html".into(), link.map_or(Value::Null, |l| Value::from(l.display().to_string())));
            }
        }
    }
    let data = json!({ "kind": "eval", "eval": value });
    let path = out.join(REPORT_HTML);
    replace_file(&path, render("DreamToNav — eval", &data).as_bytes())?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn script_json_cannot_close_the_script_element() {
        let v = json!({ "command": "go </script><script>alert(1)</script> <!--" });
        let s = script_json(&v);
        assert!(!s.contains("</") && !s.contains("<!--"), "{s}");
        let back: Value = serde_json::from_str(&s).unwrap();
        assert_eq!(back, v, "still the same JSON");
    }

    #[test]
    fn csv_columns_by_name_skipping_bad_rows() {
        let rows = csv_columns("t,x,y,yaw\n0,1,2,3\nbad,1,2,3\n1,4,5,6\n", &["t", "y"]);
        assert_eq!(rows, vec![vec![0.0, 2.0], vec![1.0, 5.0]]);
        assert!(csv_columns("a,b\n1,2\n", &["x"]).is_empty(), "a missing column gives nothing");
    }

    #[test]
    fn thin_keeps_the_last_row() {
        let rows: Vec<Vec<f64>> = (0..10).map(|i| vec![f64::from(i)]).collect();
        let t = thin(rows, 3);
        assert!(t.len() <= 4 && t.last() == Some(&vec![9.0]), "{t:?}");
    }

    #[test]
    fn a_folder_without_report_json_is_an_error_naming_it() {
        let dir = std::env::temp_dir().join(format!("dtn-html-empty-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let e = write_run(&dir).unwrap_err().to_string();
        assert!(e.contains("report.json"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_page_is_self_contained_and_carries_the_data() {
        let page = render("t <x>", &json!({ "kind": "run", "plan": { "plan_id": 77 } }));
        assert!(page.contains("t &lt;x&gt;"));
        assert!(page.contains("\"plan_id\":77"));
        for bad in ["src=\"http", "href=\"http", "src='http", "href='http", "@import", "url(http"] {
            assert!(!page.contains(bad), "the page loads nothing from the network: found {bad}");
        }
        assert!(!page.contains("{{"), "every placeholder filled");
    }
}
