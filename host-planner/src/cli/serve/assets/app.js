// DreamToNav serve: the app's script (hand-written, no libraries, nothing from the network).
"use strict";
(function () {
  const $ = id => document.getElementById(id);
  const POST = { "X-DreamToNav": "1" };
  let examples = [], current = null, runTimer = null, robotTimer = null, planPath = null, livePlanId = null;

  async function api(path, opts) {
    const r = await fetch(path, opts);
    let body = null;
    try { body = await r.json(); } catch (e) { body = { error: `${r.status} ${r.statusText}` }; }
    if (!r.ok) throw new Error(body && body.error ? body.error : `${r.status} ${r.statusText}`);
    return body;
  }
  function say(text) { $("message").textContent = text || ""; }
  function opt(sel, value, text) { const o = document.createElement("option"); o.value = value; o.textContent = text; sel.append(o); }

  async function loadExamples() {
    examples = await api("/api/examples");
    for (const e of examples) { opt($("source"), "example:" + e.name, "example: " + e.name); opt($("robot-file"), e.name, e.name + "/robot.toml"); opt($("camera-file"), e.name, e.name + "/camera.toml"); }
    opt($("source"), "upload", "upload a photo…");
    opt($("robot-file"), "", "the scene's example's (or upload…)"); opt($("robot-file"), "upload", "upload a robot TOML…");
    opt($("camera-file"), "auto", "auto: estimate from the photo"); opt($("camera-file"), "upload", "upload a camera TOML…");
    $("robot-file").value = examples.length ? examples[0].name : "upload";
    $("camera-file").value = examples.length ? examples[0].name : "auto";
    cameraChanged();
    sourceChanged();
  }
  function sourceChanged() {
    const v = $("source").value, up = v === "upload";
    $("upload-row").hidden = !up;
    const dl = $("commands"); dl.textContent = "";
    if (!up) {
      const e = examples.find(x => "example:" + x.name === v);
      if (e) { for (const c of e.commands) opt(dl, c, c); $("command").value = e.commands[0] || ""; $("robot-file").value = e.name; $("camera-file").value = e.name; }
      cameraChanged();
    }
  }
  $("source").addEventListener("change", sourceChanged);
  $("robot-file").addEventListener("change", () => { $("robot-upload").hidden = $("robot-file").value !== "upload"; });
  function cameraChanged() {
    $("camera-upload").hidden = $("camera-file").value !== "upload";
    $("camera-auto-row").hidden = $("camera-file").value !== "auto";
  }
  $("camera-file").addEventListener("change", cameraChanged);

  async function fileText(input, what) {
    const f = input.files[0];
    if (!f) throw new Error(`choose the ${what} file to upload`);
    if (f.size > 1e6) throw new Error(`the ${what} file is over 1 MB`);
    return await f.text();
  }

  $("plan-btn").addEventListener("click", async () => {
    say(""); $("plan-btn").disabled = true;
    try {
      const req = { command: $("command").value, seed: Number($("seed").value) || 0, dreams: Number($("dreams").value) || 1 };
      const src = $("source").value;
      if (src === "upload") {
        const f = $("upload").files[0];
        if (!f) throw new Error("choose a photo to upload");
        const up = await api("/api/uploads", { method: "POST", headers: Object.assign({ "Content-Type": f.type || "application/octet-stream" }, POST), body: f });
        req.upload = up.upload;
      } else req.example = src.slice("example:".length);
      const rf = $("robot-file").value, cf = $("camera-file").value;
      if (rf === "upload") req.robot_toml = await fileText($("robot-upload"), "robot"); else if (rf) req.robot_example = rf;
      if (cf === "upload") req.camera_toml = await fileText($("camera-upload"), "camera"); else if (cf) req.camera_example = cf;
      if (cf === "auto") {
        // Empty fields: the photo's EXIF focal length, and the height estimated too.
        const hfov = $("camera-hfov").value, height = $("camera-height").value;
        if (hfov !== "") req.camera_hfov_deg = Number(hfov);
        if (height !== "") req.camera_height_m = Number(height);
      }
      const r = await api("/api/runs", { method: "POST", headers: Object.assign({ "Content-Type": "application/json" }, POST), body: JSON.stringify(req) });
      await refreshRuns();
      open(r.id);
    } catch (e) { say(e.message); } finally { $("plan-btn").disabled = false; }
  });

  async function refreshRuns() {
    const runs = await api("/api/runs");
    const ul = $("runs"); ul.textContent = "";
    for (const r of runs) {
      const li = document.createElement("li");
      li.dataset.id = r.id;
      if (current === r.id) li.className = "sel";
      const st = document.createElement("span"); st.className = "st " + r.state; st.textContent = r.state;
      const t = document.createElement("span"); t.textContent = `#${r.id} ${r.command}`;
      li.append(st, t);
      li.addEventListener("click", () => open(r.id));
      ul.append(li);
    }
  }

  function open(id) {
    current = id;
    for (const li of $("runs").children) li.className = Number(li.dataset.id) === id ? "sel" : "";
    $("run-panel").hidden = false; $("review-panel").hidden = true; $("approve-row").hidden = true;
    $("review").removeAttribute("src");
    clearTimeout(runTimer);
    pollRun(id);
  }

  async function pollRun(id) {
    if (current !== id) return;
    let r;
    try { r = await api(`/api/runs/${id}`); } catch (e) { say(e.message); return; }
    $("run-title").textContent = `Run #${r.id}: ${r.command} (${r.source})`;
    $("run-state").textContent = r.state;
    $("run-error").textContent = r.error || "";
    const t = $("stages"); t.textContent = "";
    for (const s of r.stages) {
      const tr = t.insertRow();
      tr.insertCell().textContent = s.stage;
      const bar = document.createElement("div"); bar.className = "bar";
      const fill = document.createElement("div"); fill.style.width = (s.total ? 100 * s.done / s.total : 0) + "%"; bar.append(fill);
      tr.insertCell().append(bar);
      tr.insertCell().textContent = `${s.done}/${s.total}`;
    }
    const notes = $("notes"); notes.textContent = "";
    for (const n of r.notes.slice(-6)) { const li = document.createElement("li"); li.textContent = n; notes.append(li); }
    const finished = r.state === "done" || r.state === "rejected" || r.state === "failed";
    if (!finished) { runTimer = setTimeout(() => pollRun(id), 600); return; }
    refreshRuns();
    if (r.state !== "failed") {
      $("review-panel").hidden = false;
      $("review").src = `/runs/${id}/report.html`;
      $("review-open").href = `/runs/${id}/report.html`;
      $("approve-row").hidden = false;
      $("approve").disabled = !r.sendable;
      $("approve-why").textContent = r.sendable ? `sends plan ${r.plan_id} to the robot` : "not sendable: the dream check rejected this video (see the checks below)";
    }
  }

  $("approve").addEventListener("click", async () => {
    say(""); $("approve").disabled = true;
    try {
      const r = await api(`/api/runs/${current}/approve`, { method: "POST", headers: POST });
      $("robot-message").textContent = r.message;
      try { planPath = await api(`/runs/${current}/plan.json`); } catch (e) { planPath = null; }
      showLive();
    } catch (e) { say(e.message); $("approve-why").textContent = e.message; }
    finally { $("approve").disabled = false; }
  });
  for (const [btn, path] of [["stop", "/api/robot/stop"], ["cancel", "/api/robot/cancel"]]) {
    $(btn).addEventListener("click", async () => {
      try { const r = await api(path, { method: "POST", headers: POST }); $("robot-message").textContent = r.message; }
      catch (e) { $("robot-message").textContent = e.message; }
    });
  }

  function showLive() { $("live-panel").hidden = false; clearTimeout(robotTimer); pollRobot(); }
  async function pollRobot() {
    let v;
    try { v = await api("/api/robot"); } catch (e) { $("robot-detail").textContent = e.message; robotTimer = setTimeout(pollRobot, 1000); return; }
    $("robot-target").textContent = v.configured ? `robot: ${v.robot}` : "no robot configured (serve --robot HOST:PORT --key FILE)";
    const s = v.status;
    $("robot-state").textContent = v.ended || (s ? s.state : "–");
    $("robot-detail").textContent = s ? `plan ${s.plan_id ?? "–"} · ${(100 * s.progress).toFixed(1)} % · (${s.x_m.toFixed(2)}, ${s.y_m.toFixed(2)}) m · ${s.speed_m_s.toFixed(2)} m/s · off path ${s.tracking_error_m.toFixed(3)} m · driver ${s.driver} · faults ${s.faults}${v.error ? " · " + v.error : ""}` : (v.error || "waiting for status");
    $("robot-progress").style.width = s ? (100 * s.progress) + "%" : "0";
    if (v.plan_id !== livePlanId && v.run_id != null) {
      livePlanId = v.plan_id;
      try { planPath = await api(`/runs/${v.run_id}/plan.json`); } catch (e) { planPath = null; }
    }
    drawLive(v);
    robotTimer = setTimeout(pollRobot, 500);
  }
  function drawLive(v) {
    const svg = $("live-plot"), NS = "http://www.w3.org/2000/svg", W = 600, H = 320;
    svg.textContent = "";
    const plan = planPath && planPath.waypoints ? [[planPath.start.x_m, planPath.start.y_m]].concat(planPath.waypoints.map(w => [w.x_m, w.y_m])) : [];
    const pts = plan.concat(v.track || []);
    if (v.status) pts.push([v.status.x_m, v.status.y_m]);
    if (!pts.length) return;
    const xs = pts.map(p => p[0]), ys = pts.map(p => p[1]);
    const x0 = Math.min(...xs), x1 = Math.max(...xs), y0 = Math.min(...ys), y1 = Math.max(...ys);
    const k = Math.min(W / Math.max(x1 - x0, 0.2), H / Math.max(y1 - y0, 0.2)) * 0.85;
    const sx = x => W / 2 + (x - (x0 + x1) / 2) * k, sy = y => H / 2 - (y - (y0 + y1) / 2) * k;
    const line = (p, color, width) => { const l = document.createElementNS(NS, "polyline"); l.setAttribute("points", p.map(q => `${sx(q[0])},${sy(q[1])}`).join(" ")); l.setAttribute("fill", "none"); l.setAttribute("stroke", color); l.setAttribute("stroke-width", width); svg.append(l); };
    if (plan.length > 1) line(plan, "#ff8c00", 4);
    if ((v.track || []).length > 1) line(v.track, "#1e62d0", 2);
    if (v.status) {
      const c = document.createElementNS(NS, "circle");
      c.setAttribute("cx", sx(v.status.x_m)); c.setAttribute("cy", sy(v.status.y_m)); c.setAttribute("r", 7); c.setAttribute("fill", "#1e62d0"); c.id = "robot-dot";
      svg.append(c);
      line([[v.status.x_m, v.status.y_m], [v.status.x_m + 0.25 * Math.cos(v.status.yaw_rad), v.status.y_m + 0.25 * Math.sin(v.status.yaw_rad)]], "#1e62d0", 3);
    }
  }

  loadExamples().then(refreshRuns).catch(e => say(e.message));
  api("/api/robot").then(v => {
    $("robot-target").textContent = v.configured ? `robot: ${v.robot}` : "no robot configured (serve --robot HOST:PORT --key FILE)";
    if (v.run_id != null) showLive();
  }).catch(() => {});
  document.body.dataset.ready = "1";
})();
