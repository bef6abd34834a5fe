//! The evaluation's summaries: one [`Row`] per scenario and one overall, `table.md` beside the
//! paper's Table I, and `grid.png` (one top-down panel per trial).

use std::path::Path;

use plotters::prelude::*;
use serde::Serialize;

use super::{ScenarioDir, Trial};
use crate::report::plot::FONT;

/// The paper's closed-loop figures (DreamToNav, Table I): 23 of 30 trials, final goal error
/// 0.05–0.10 m, tracking error below 0.15 m.
pub const PAPER: &str = "23/30 (76.7 %) | 0.05–0.10 m | < 0.15 m";

/// One line of the table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    /// The scenario's name, or `overall`.
    pub name: String,
    /// Successful trials.
    pub successes: usize,
    /// Trials.
    pub trials: usize,
    /// Median `|final gap − clearance|` of the executed trials, m.
    pub gap_error_median_m: Option<f64>,
    /// Median final position error against the plan's goal, m.
    pub final_error_median_m: Option<f64>,
    /// Median tracking RMS, m.
    pub tracking_rms_median_m: Option<f64>,
    /// Largest tracking error of any trial, m.
    pub tracking_max_m: Option<f64>,
    /// Failures by stage (`verify: 2, execute: 1`).
    pub failures_by_stage: String,
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) })
}

fn row(name: &str, trials: &[&Trial]) -> Row {
    let mut stages: std::collections::BTreeMap<String, usize> = std::collections::BTreeMap::new();
    for t in trials.iter().filter(|t| !t.success) {
        let stage = t.failed_stage.clone().unwrap_or_else(|| "goal".into());
        *stages.entry(stage).or_insert(0) += 1;
    }
    Row {
        name: name.to_string(),
        successes: trials.iter().filter(|t| t.success).count(),
        trials: trials.len(),
        gap_error_median_m: median(trials.iter().filter_map(|t| t.gap_error_m).collect()),
        final_error_median_m: median(trials.iter().filter_map(|t| t.final_error_m).collect()),
        tracking_rms_median_m: median(trials.iter().filter_map(|t| t.tracking_rms_m).collect()),
        tracking_max_m: trials.iter().filter_map(|t| t.tracking_max_m).fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.max(v)))),
        failures_by_stage: stages.iter().map(|(k, v)| format!("{k}: {v}")).collect::<Vec<_>>().join(", "),
    }
}

/// One row per scenario (in the trials' order), then `overall`.
pub fn rows(trials: &[Trial]) -> Vec<Row> {
    let mut names: Vec<&str> = Vec::new();
    for t in trials {
        if !names.contains(&t.scenario.as_str()) {
            names.push(&t.scenario);
        }
    }
    let mut out: Vec<Row> = names.iter().map(|n| row(n, &trials.iter().filter(|t| t.scenario == *n).collect::<Vec<_>>())).collect();
    out.push(row("overall", &trials.iter().collect::<Vec<_>>()));
    out
}

fn m(v: Option<f64>) -> String {
    v.map_or_else(|| "–".to_string(), |x| format!("{x:.3} m"))
}

/// `table.md`: this system per scenario and overall, beside the paper's Table I.
pub fn markdown(rows: &[Row]) -> String {
    let mut s = String::from(
        "# dreamtonav eval\n\n\
         | scenario | success | final gap error (median) | final position error (median) | tracking RMS (median) | tracking max | failures by stage |\n\
         |---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let pct = if r.trials > 0 { 100.0 * r.successes as f64 / r.trials as f64 } else { 0.0 };
        s.push_str(&format!(
            "| {} | {}/{} ({pct:.1} %) | {} | {} | {} | {} | {} |\n",
            r.name,
            r.successes,
            r.trials,
            m(r.gap_error_median_m),
            m(r.final_error_median_m),
            m(r.tracking_rms_median_m),
            m(r.tracking_max_m),
            if r.failures_by_stage.is_empty() { "–" } else { &r.failures_by_stage }
        ));
    }
    s.push_str(&format!(
        "\nThe paper (DreamToNav, Table I, real robots): success | final goal error | tracking error = {PAPER}.\n\n\
         Success: the runtime reported the plan reached, the body box never overlapped an object's footprint, and the final gap \
         to the target's footprint is within the scenario's clearance ± tolerance (simulated robots with slip and drift, true \
         start from the scenario). Final gap error: |final gap − clearance|. Final position error: the true end against the \
         plan's goal. Tracking: the true path against the plan as the follower aligned it.\n"
    ));
    s
}

fn font_once() -> Result<(), String> {
    use std::sync::OnceLock;
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).map_err(|_| "bundled font is not a valid TrueType font".to_string()))
        .clone()
}

/// `grid.png`: one top-down panel per trial (objects, the target in orange, the plan, the true
/// path, the true start), titled with the scenario, trial and verdict.
pub fn grid(trials: &[Trial], scenarios: &[ScenarioDir], path: &Path) -> Result<(), String> {
    font_once()?;
    let n = trials.len().max(1);
    let cols = n.min(5);
    let rows = n.div_ceil(cols);
    let (pw, ph) = (320u32, 300u32);
    let (w, h) = (pw * cols as u32, ph * rows as u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let panels = root.split_evenly((rows, cols));
        for (t, area) in trials.iter().zip(panels.iter()) {
            let Some(s) = scenarios.iter().find(|s| s.name == t.scenario) else { continue };
            let mut pts: Vec<(f64, f64)> = t.plan_path.iter().chain(t.true_path.iter()).copied().collect();
            for o in &s.scenario.objects {
                pts.extend(o.footprint());
            }
            pts.push((s.scenario.robot_start.x_m, s.scenario.robot_start.y_m));
            let (x0, x1) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.0), b.max(p.0)));
            let (y0, y1) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.1), b.max(p.1)));
            let span = (x1 - x0).max(y1 - y0).max(0.5) * 0.55;
            let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
            let title = format!("{} #{} {}", t.scenario, t.trial, if t.success { "ok" } else { t.failed_stage.as_deref().unwrap_or("miss") });
            // y to the left: draw -y on the horizontal axis so the picture is the top-down view
            // with x up.
            let mut chart = ChartBuilder::on(area)
                .caption(title, ("sans-serif", 14))
                .margin(6)
                .build_cartesian_2d((-cy - span)..(-cy + span), (cx - span)..(cx + span))
                .map_err(|e| e.to_string())?;
            chart.configure_mesh().disable_mesh().label_style(("sans-serif", 10)).draw().map_err(|e| e.to_string())?;
            let view = |p: &(f64, f64)| (-p.1, p.0);
            for o in &s.scenario.objects {
                let fp: Vec<(f64, f64)> = o.footprint().iter().map(view).collect();
                let col = if o.name == s.scenario.goal.target { RGBColor(255, 150, 30) } else { RGBColor(120, 120, 120) };
                chart.draw_series(std::iter::once(Polygon::new(fp, col.filled()))).map_err(|e| e.to_string())?;
            }
            chart.draw_series(LineSeries::new(t.plan_path.iter().map(view), RGBColor(40, 120, 255).stroke_width(2))).map_err(|e| e.to_string())?;
            chart.draw_series(LineSeries::new(t.true_path.iter().map(view), RGBColor(200, 30, 30).stroke_width(2))).map_err(|e| e.to_string())?;
            let st = view(&(s.scenario.robot_start.x_m, s.scenario.robot_start.y_m));
            chart.draw_series(std::iter::once(Circle::new(st, 4, GREEN.filled()))).map_err(|e| e.to_string())?;
        }
        root.present().map_err(|e| e.to_string())?;
    }
    crate::report::save_png(path, w, h, &buf).map_err(|e| e.to_string())
}
