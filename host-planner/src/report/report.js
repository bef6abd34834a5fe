// DreamToNav report page: hand-written, no libraries, nothing loaded from the network.
// Reads the JSON in #dtn-data (see host-planner/src/report/html.rs) and draws the page.
"use strict";
(function () {
  const D = JSON.parse(document.getElementById("dtn-data").textContent);
  const main = document.getElementById("main");
  const tip = document.getElementById("tip");
  const SVGNS = "http://www.w3.org/2000/svg";
  main.textContent = "";

  function el(tag, attrs, ...kids) {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (k === "class") e.className = v; else if (k === "text") e.textContent = v; else e.setAttribute(k, v);
    }
    for (const k of kids) if (k != null) e.append(k);
    return e;
  }
  function svg(tag, attrs) {
    const e = document.createElementNS(SVGNS, tag);
    for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
    return e;
  }
  function card(title, wide) {
    const c = el("section", { class: wide ? "card wide" : "card" }, el("h2", { text: title }));
    main.append(c);
    return c;
  }
  function fmt(v, d) { return v == null || !isFinite(v) ? "–" : Number(v).toFixed(d == null ? 3 : d); }
  function kv(pairs) {
    const box = el("div", { class: "kv" });
    for (const [k, v] of pairs) if (v != null) box.append(el("div", { text: k }), el("div", { text: String(v) }));
    return box;
  }
  function badge(ok, yes, no) { return el("span", { class: ok ? "badge ok" : "badge bad", text: ok ? yes : no }); }
  function showTip(ev, text) {
    tip.hidden = false; tip.textContent = text;
    tip.style.left = (ev.clientX + 14) + "px"; tip.style.top = (ev.clientY + 14) + "px";
  }
  function hideTip() { tip.hidden = true; }

  // A zoomable, pannable top-down plot. layers: [{name, color, pts: [[x, y, info]], line, dot, r}]
  // World: x to the right, y up (plan frame, m). Returns {svg, mark(x, y)}.
  function topDown(layers, opts) {
    opts = opts || {};
    const W = opts.width || 800, H = opts.height || 460;
    const s = svg("svg", { class: "plot", viewBox: `0 0 ${W} ${H}`, preserveAspectRatio: "xMidYMid meet" });
    if (opts.height) s.style.height = opts.height + "px";
    let xs = [], ys = [];
    for (const l of layers) for (const p of l.pts) if (p[0] != null && p[1] != null) { xs.push(p[0]); ys.push(p[1]); }
    if (!xs.length) { xs = [0, 1]; ys = [0, 1]; }
    const x0 = Math.min(...xs), x1 = Math.max(...xs), y0 = Math.min(...ys), y1 = Math.max(...ys);
    const span = Math.max(x1 - x0, y1 - y0, 0.2) * 1.15;
    const home = { cx: (x0 + x1) / 2, cy: (y0 + y1) / 2, scale: Math.min(W, H) / span };
    let view = Object.assign({}, home);
    const gGrid = svg("g"), gData = svg("g"), gMark = svg("g");
    s.append(gGrid, gData, gMark);
    const toScreen = (x, y) => [W / 2 + (x - view.cx) * view.scale, H / 2 - (y - view.cy) * view.scale];
    const toWorld = (px, py) => [view.cx + (px - W / 2) / view.scale, view.cy - (py - H / 2) / view.scale];
    let marker = null;
    function draw() {
      gGrid.textContent = ""; gData.textContent = "";
      const [wx0, wy1] = toWorld(0, 0), [wx1, wy0] = toWorld(W, H);
      const raw = 80 / view.scale, mag = Math.pow(10, Math.floor(Math.log10(raw)));
      const step = [1, 2, 5, 10].map(m => m * mag).find(v => v >= raw);
      for (let x = Math.ceil(wx0 / step) * step; x <= wx1; x += step) {
        const [px] = toScreen(x, 0);
        gGrid.append(svg("line", { x1: px, y1: 0, x2: px, y2: H, stroke: "#eceef2" }));
        const t = svg("text", { x: px + 2, y: H - 4 }); t.textContent = x.toFixed(step < 0.1 ? 2 : 1); gGrid.append(t);
      }
      for (let y = Math.ceil(wy0 / step) * step; y <= wy1; y += step) {
        const [, py] = toScreen(0, y);
        gGrid.append(svg("line", { x1: 0, y1: py, x2: W, y2: py, stroke: "#eceef2" }));
        const t = svg("text", { x: 2, y: py - 2 }); t.textContent = y.toFixed(step < 0.1 ? 2 : 1); gGrid.append(t);
      }
      if (W >= 600) { const ax = svg("text", { x: W - 190, y: 14 }); ax.textContent = "x (m) →, y (m) ↑, plan frame"; gGrid.append(ax); }
      for (const l of layers) {
        const pts = l.pts.filter(p => p[0] != null && p[1] != null);
        if (l.line && pts.length > 1) {
          gData.append(svg("polyline", { points: pts.map(p => toScreen(p[0], p[1]).join(",")).join(" "), fill: "none", stroke: l.color, "stroke-width": l.width || 2, "stroke-dasharray": l.dash || "" }));
        }
        if (l.dot) for (const p of pts) {
          const [px, py] = toScreen(p[0], p[1]);
          const c = svg("circle", { cx: px, cy: py, r: l.r || 3, fill: l.color, "fill-opacity": l.opacity || 0.8 });
          gData.append(c);
          if (l.label) { const t = svg("text", { x: px + 6, y: py - 6 }); t.textContent = p[2] && p[2].label || ""; t.style.fill = l.color; gData.append(t); }
        }
      }
      if (marker) placeMark(marker[0], marker[1]);
    }
    function placeMark(x, y) {
      gMark.textContent = "";
      marker = [x, y];
      if (x == null || y == null) return;
      const [px, py] = toScreen(x, y);
      gMark.append(svg("circle", { cx: px, cy: py, r: 7, fill: "none", stroke: "#000", "stroke-width": 2 }));
    }
    function svgPoint(ev) {
      const r = s.getBoundingClientRect();
      const k = Math.min(r.width / W, r.height / H);
      return [(ev.clientX - r.left - (r.width - W * k) / 2) / k, (ev.clientY - r.top - (r.height - H * k) / 2) / k];
    }
    s.addEventListener("wheel", ev => {
      ev.preventDefault();
      const [px, py] = svgPoint(ev), [wx, wy] = toWorld(px, py);
      view.scale *= Math.exp(-ev.deltaY * 0.0015);
      view.scale = Math.min(Math.max(view.scale, home.scale / 20), home.scale * 200);
      const [nx, ny] = toWorld(px, py);
      view.cx += wx - nx; view.cy += wy - ny;
      draw();
    }, { passive: false });
    let drag = null;
    s.addEventListener("pointerdown", ev => { drag = svgPoint(ev); s.setPointerCapture(ev.pointerId); });
    s.addEventListener("pointerup", () => { drag = null; });
    s.addEventListener("pointermove", ev => {
      const p = svgPoint(ev);
      if (drag) {
        view.cx -= (p[0] - drag[0]) / view.scale; view.cy += (p[1] - drag[1]) / view.scale; drag = p; draw(); hideTip(); return;
      }
      let best = null, bd = 12 * 12;
      for (const l of layers) if (l.hover) for (const q of l.pts) {
        if (q[0] == null || q[1] == null) continue;
        const [qx, qy] = toScreen(q[0], q[1]), d = (qx - p[0]) ** 2 + (qy - p[1]) ** 2;
        if (d < bd) { bd = d; best = [l, q]; }
      }
      if (best) showTip(ev, best[0].hover(best[1])); else hideTip();
    });
    s.addEventListener("pointerleave", hideTip);
    s.addEventListener("dblclick", () => { view = Object.assign({}, home); draw(); });
    draw();
    return { svg: s, mark: placeMark };
  }
  function legend(layers) {
    const l = el("div", { class: "legend" });
    for (const x of layers) if (x.pts.length) { const sp = el("span", { text: x.name }); sp.style.setProperty("--c", x.color); l.append(sp); }
    l.append(el("span", { class: "muted", text: "wheel: zoom · drag: pan · double-click: reset · hover: details" }));
    return l;
  }

  function runPage() {
    const R = D.report || {}, P = D.plan, F = D.per_frame || [], fps = D.fps || 0;
    const verdict = document.getElementById("verdict");
    const ver = R.verification;
    if (ver) verdict.append(badge(ver.passed && !D.plan_rejected, "dream check passed", "dream check REJECTED"));
    if (R.execution) verdict.append(" ", badge(R.execution.end_state === "reached", "executed: reached", "executed: " + R.execution.end_state));

    // The task.
    const task = card("Task");
    const T = R.task;
    if (T) {
      task.append(kv([
        ["command", T.command], ["refined prompt", T.prompt],
        ["target", T.target ? `${T.target.label || "?"}${T.target.ground_m ? ` at (${fmt(T.target.ground_m[0], 2)}, ${fmt(T.target.ground_m[1], 2)}) m` : ""}` : null],
        ["speed", T.speed_m_s != null ? `${fmt(T.speed_m_s, 2)} m/s` : null],
        ["stop distance", T.stop_distance_m != null ? `${fmt(T.stop_distance_m, 2)} m` : null],
        ["refiner", T.provenance ? `${T.provenance.backend}: ${T.provenance.model}` : null],
        ["dreamer", R.dream ? `${R.dream.backend}: ${R.dream.model}` : null],
      ]));
    } else {
      task.append(el("p", { class: "muted", text: "An extraction from a given video (no refined task)." }));
    }
    if (P) {
      task.append(el("h2", { text: "Plan" }), kv([
        ["plan id", P.plan_id], ["robot", P.robot], ["waypoints", P.waypoints ? P.waypoints.length : null],
        ["length", R.path ? `${fmt(R.path.length_m, 2)} m, about ${fmt(R.path.duration_s, 1)} s` : null],
        ["start", P.start ? `(${fmt(P.start.x_m)}, ${fmt(P.start.y_m)}) m, heading ${fmt(P.start.yaw_rad * 180 / Math.PI, 1)}°` : null],
        ["max speed", `${fmt(P.max_speed_m_s, 2)} m/s, goal tolerance ${fmt(P.goal_tolerance_m, 3)} m`],
        ["sendable", D.plan_rejected ? "no — the dream check rejected it (rejected/plan.json)" : "yes (plan.json)"],
      ]));
    }

    // The camera file, when `--camera auto` estimated it from the photo.
    const C = R.camera_estimate;
    if (C) {
      const cam = card("Camera (estimated from the photo)");
      cam.id = "camera-estimate";
      const pm = (v, sg, d, unit) => `${fmt(v, d)} ± ${fmt(sg, d)}${unit} (1σ)`;
      cam.append(kv([
        ["from", C.method],
        ["height", C.height_given ? `${fmt(C.height_m, 2)} m (given)` : pm(C.height_m, C.height_sigma_m, 2, " m")],
        ["pitch", pm(C.pitch_deg, C.pitch_sigma_deg, 1, "°")],
        ["roll", pm(C.roll_deg, C.roll_sigma_deg, 1, "°")],
        ["lens", `${C.width_px}×${C.height_px}, f ${fmt(C.f_px, 1)} px, horizontal FOV ${fmt(C.hfov_deg, 1)}° (${C.focal_source})`],
        ["robot fit", C.robot ? `at (${fmt(C.robot.pose[0], 2)}, ${fmt(C.robot.pose[1], 2)}) m, silhouette RMS ${fmt(C.robot.rms_px, 2)} px` : null],
        ["marker", C.marker ? `${fmt(C.marker.side_m, 3)} m square at (${fmt(C.marker.centre_m[0], 2)}, ${fmt(C.marker.centre_m[1], 2)}) m, corner RMS ${fmt(C.marker.rms_px, 2)} px, seen ${fmt(C.marker.elevation_deg, 0)}° above the floor` : null],
        ["camera file", C.camera_file],
      ]));
      cam.append(el("p", { class: "muted", text: "What the mount's 1σ does to positions on the ground:" }));
      const ge = el("table", { id: "camera-ground-errors" }, el("tr", {}, ...["at", "x, y (m)", "ground-position 1σ (m)"].map(h => el("th", { text: h }))));
      for (const g of C.ground_errors || []) {
        ge.append(el("tr", {}, el("td", { text: g.at }), el("td", { class: "num", text: `${fmt(g.x_m, 2)}, ${fmt(g.y_m, 2)}` }), el("td", { class: "num", text: g.sigma_m == null ? "not in view" : fmt(g.sigma_m) })));
      }
      cam.append(ge);
      if (C.assumptions && C.assumptions.length) cam.append(el("p", { class: "muted", text: "Assumed: " + C.assumptions.join("; ") + "." }));
    }

    // The video with a frame scrubber, and the top-down plot it drives.
    const vc = card("Dream video (annotated)");
    let video = null;
    const n = F.length;
    const slider = el("input", { type: "range", min: 0, max: Math.max(n - 1, 0), value: 0, step: 1, id: "frame-scrubber" });
    const label = el("span", { class: "muted", id: "frame-label", text: "" });
    if (D.video) {
      video = el("video", { src: D.video, controls: "", muted: "", preload: "metadata", playsinline: "" });
      vc.append(video);
    } else {
      vc.append(el("p", { class: "muted", text: "No annotated.mp4 in this folder (written without --no-video and with ffmpeg)." }));
    }
    vc.append(el("div", { class: "scrub" }, el("span", { text: "frame" }), slider, label));

    const pathPts = P && P.waypoints ? [[P.start.x_m, P.start.y_m, null]].concat(P.waypoints.map(w => [w.x_m, w.y_m, w])) : [];
    const speedAt = i => {
      const a = F[Math.max(i - 1, 0)], b = F[Math.min(i + 1, n - 1)];
      if (!a || !b || b[1] === a[1] || a[2] == null || b[2] == null) return null;
      return Math.hypot(b[2] - a[2], b[3] - a[3]) / (b[1] - a[1]);
    };
    const frameInfo = q => { const i = F.indexOf(q); const f = F[i] || q; return `frame ${f[0]}  t ${fmt(f[1], 2)} s\n(${fmt(f[2])}, ${fmt(f[3])}) m\nspeed ${fmt(speedAt(i), 2)} m/s  ${f[8] || ""}`; };
    const layers = [
      { name: "planned path", color: "#ff8c00", pts: pathPts, line: true, dot: true, r: 2, width: 3,
        hover: q => q[2] ? `waypoint (${fmt(q[0])}, ${fmt(q[1])}) m\nspeed cap ${q[2].speed_cap_m_s != null ? fmt(q[2].speed_cap_m_s, 2) + " m/s" : "–"}` : `start (${fmt(q[0])}, ${fmt(q[1])}) m` },
      { name: "per-frame measurements", color: "#1e78dc", pts: F.filter(f => f[4] != null).map(f => [f[4], f[5], f]), dot: true, r: 2.5, opacity: 0.6,
        hover: q => `measured, ${frameInfo(q[2])}` },
      { name: "trajectory (filtered)", color: "#6a3fb5", pts: F.map(f => [f[2], f[3], f]), line: true, width: 1.5, hover: q => frameInfo(q[2]) },
      { name: "camera centres", color: "#7a7a7a", pts: F.filter(f => f[6] != null).map(f => [f[6], f[7], f]), dot: true, r: 2, hover: q => `camera, frame ${q[2][0]}\n(${fmt(q[0])}, ${fmt(q[1])}) m` },
      { name: "ground truth", color: "#2e7d32", pts: (D.truth || []).map(p => [p[0], p[1]]), line: true, dash: "5 4", width: 1.5 },
      { name: "executed (simulator)", color: "#d81b60", pts: (D.executed || []).map(p => [p[1], p[2], p]), line: true, width: 2, hover: q => `executed t ${fmt(q[2][0], 2)} s\n(${fmt(q[0])}, ${fmt(q[1])}) m` },
      { name: "objects", color: "#444", pts: (D.objects || []).map(o => [o.x, o.y, o]), dot: true, r: 6, label: true, hover: q => `${q[2].role}: ${q[2].label}\n(${fmt(q[0], 2)}, ${fmt(q[1], 2)}) m` },
    ];
    const pc = card("Top-down (plan frame)");
    const plot = topDown(layers);
    pc.append(plot.svg, legend(layers));
    plot.svg.id = "topdown";

    function showFrame(i, seek) {
      const f = F[i];
      if (!f) return;
      slider.value = i;
      label.textContent = `${f[0]} / ${n - 1}  t ${fmt(f[1], 2)} s  (${fmt(f[2], 2)}, ${fmt(f[3], 2)}) m  ${fmt(speedAt(i), 2)} m/s`;
      plot.mark(f[2], f[3]);
      if (seek && video && fps > 0) video.currentTime = (f[0] + 0.5) / fps;
    }
    slider.addEventListener("input", () => { if (video) video.pause(); showFrame(Number(slider.value), true); });
    if (video) video.addEventListener("timeupdate", () => {
      if (fps > 0 && !video.seeking) showFrame(Math.min(Math.floor(video.currentTime * fps), n - 1), false);
    });
    showFrame(0, false);

    // The path on the scene image.
    const sc = card("Path on the scene (first frame)");
    if (D.scene) sc.append(el("img", { class: "scene", src: D.scene, alt: "the planned path drawn on the scene" }));
    else sc.append(el("p", { class: "muted", text: "No overlay.png in this folder." }));

    // The checks.
    if (ver) {
      const cc = card("Dream checks", true);
      cc.append(el("p", {}, badge(ver.passed, "passed", "rejected"), " ", el("span", { class: "muted", text: `${ver.checks.filter(c => c.passed).length} of ${ver.checks.length} checks pass` })));
      const t = el("table", { id: "checks" }, el("tr", {}, ...["check", "figure", "threshold", "unit", "", "detail"].map(h => el("th", { text: h }))));
      for (const c of ver.checks) {
        t.append(el("tr", {}, el("td", { text: c.check }), el("td", { class: "num", text: fmt(c.figure) }), el("td", { class: "num", text: fmt(c.threshold) }),
          el("td", { text: c.unit || "" }), el("td", { class: c.passed ? "pass" : "fail", text: c.passed ? "pass" : "FAIL" }), el("td", { text: c.detail || "" })));
      }
      cc.append(t);
    }

    // Ground truth, execution, detection.
    const ec = card("Errors and counts");
    const G = R.ground_truth, E = R.execution, S = R.trajectory;
    ec.append(kv([
      ["against ground truth", G ? `ATE RMSE ${fmt(G.ate_rmse_m)} m, final position ${fmt(G.final_position_error_m)} m, max ${fmt(G.max_error_m)} m (${G.frames} frames)` : "no ground truth for this video"],
      ["executed", E ? `${E.end_state} after ${fmt(E.duration_s, 1)} s on ${String(E.simulator).split(":")[0]}: tracking RMS ${fmt(E.tracking_rms_m)} m (max ${fmt(E.tracking_max_m)} m), final error ${fmt(E.final_error_m)} m` : null],
      ["robot seen", S ? `${S.detected} of ${S.frames} frames (${S.bridged} bridged, ${S.interpolated} interpolated, ${S.rejected} rejected)` : null],
      ["camera", R.camera_motion ? `travel ${fmt(R.camera_motion.camera_travel_m)} m, reprojection RMS mean ${fmt(R.camera_motion.mean_reprojection_rms_px, 2)} px` : null],
      ["video", R.video ? `${R.video.width}×${R.video.height}, ${R.video.frames} frames at ${fmt(R.video.fps, 1)} fps` : null],
    ]));
    if (R.notes && R.notes.length) ec.append(el("p", { class: "muted", text: R.notes.join(" · ") }));

    // Timings.
    const tc = card("Stage timings");
    const st = (R.timings_s && R.timings_s.stages) || [];
    const max = Math.max(...st.map(s => s.seconds), 1e-9);
    const tt = el("table", { id: "timings" }, el("tr", {}, el("th", { text: "stage" }), el("th", { text: "s" }), el("th", { text: "" })));
    for (const s of st) {
      const bar = el("div", { class: "bar" }); bar.style.width = (100 * s.seconds / max).toFixed(1) + "%";
      tt.append(el("tr", {}, el("td", { text: s.stage }), el("td", { class: "num", text: fmt(s.seconds, 2) }), el("td", { style: "width:50%" }, bar)));
    }
    tt.append(el("tr", {}, el("th", { text: "total" }), el("td", { class: "num", text: fmt(R.timings_s && R.timings_s.total, 2) }), el("td")));
    tc.append(tt);
  }

  function evalPage() {
    const V = D.eval || {};
    const tc = card("Closed-loop table", true);
    const t = el("table", { id: "eval-table" }, el("tr", {}, ...["scenario", "success", "final gap error (median, m)", "final position error (median, m)", "tracking RMS (median, m)", "tracking max (m)", "failures by stage"].map(h => el("th", { text: h }))));
    for (const r of V.rows || []) {
      t.append(el("tr", {}, el("td", { text: r.name }), el("td", { class: "num", text: `${r.successes}/${r.trials}` }), el("td", { class: "num", text: fmt(r.gap_error_median_m) }),
        el("td", { class: "num", text: fmt(r.final_error_median_m) }), el("td", { class: "num", text: fmt(r.tracking_rms_median_m) }), el("td", { class: "num", text: fmt(r.tracking_max_m) }),
        el("td", { text: r.failures_by_stage || "–" })));
    }
    tc.append(t);
    const gc = card("Trials", true);
    const grid = el("div", { class: "grid", id: "trial-grid" });
    for (const tr of V.trials || []) {
      const layers = [
        { name: "plan", color: "#ff8c00", pts: (tr.plan_path || []).map(p => [p[0], p[1]]), line: true, width: 3 },
        { name: "true path", color: "#d81b60", pts: (tr.true_path || []).map(p => [p[0], p[1]]), line: true, width: 2 },
      ];
      const plot = topDown(layers, { width: 300, height: 200 });
      const head = el("div", {}, badge(tr.success, "success", tr.failed_stage ? "failed: " + tr.failed_stage : "failed"), " ", el("b", { text: `${tr.scenario} #${tr.trial}` }));
      const info = el("div", { class: "muted", text: tr.message || `${tr.end_state || ""} final error ${fmt(tr.final_error_m)} m, gap error ${fmt(tr.gap_error_m)} m` });
      const cell = el("div", { class: "cell" }, head, plot.svg, info);
      if (tr.report_html) cell.append(el("a", { href: tr.report_html, text: "review page" }));
      grid.append(cell);
    }
    gc.append(grid, legend([{ name: "plan", color: "#ff8c00", pts: [1] }, { name: "true path (simulator)", color: "#d81b60", pts: [1] }]));
  }

  if (D.kind === "eval") evalPage(); else runPage();
  document.body.dataset.ready = "1";
})();
