// teachbot panel: the page. Plain JavaScript, no libraries, nothing fetched from elsewhere.
"use strict";

const TAB = Array.from(crypto.getRandomValues(new Uint8Array(8)), b => b.toString(16).padStart(2, "0")).join("");
const $ = id => document.getElementById(id);
let ws = null, info = null, last = null, holding = null, holdTimer = null;
let ann = null, annIdx = 0, lastReport = null;

// the key is in the cookie now: keep it out of the address bar, the history and screenshots
if (location.search.includes("key=")) history.replaceState(null, "", "/");

function msg(text, level = "info") {
  const d = document.createElement("div");
  d.className = "msg " + level;
  d.textContent = text;
  $("msgs").prepend(d);
  while ($("msgs").children.length > 6) $("msgs").lastChild.remove();
  setTimeout(() => d.remove(), level === "error" ? 15000 : 7000);
}

async function api(path, body, quiet = false) {
  const opt = body === undefined ? {} : {
    method: "POST", headers: {"Content-Type": "application/json"}, body: JSON.stringify({tab: TAB, ...body}),
  };
  let r;
  try { r = await fetch(path, opt); } catch (e) { msg("the panel does not answer: " + e, "error"); throw e; }
  const text = await r.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch (e) { data = text; }
  if (!r.ok) {
    const why = data && data.detail ? data.detail : ("HTTP " + r.status);
    if (!quiet) msg(why, r.status >= 500 ? "error" : "warn");
    const err = new Error(why); err.status = r.status; throw err;
  }
  return data;
}

// ---- stop: always the WebSocket (no handshake) and a POST as well ---------------------------------
function stop() {
  window.lastStopAt = Date.now();  // when the person pressed it (the page's clock)
  release();
  if (ws && ws.readyState === 1) ws.send(JSON.stringify({t: "stop"}));
  fetch("/api/stop", {method: "POST", headers: {"Content-Type": "application/json"}, body: "{}", keepalive: true})
    .catch(() => msg("Stop could not reach the panel: use the robot's own switch", "error"));
}

// ---- live connection -------------------------------------------------------------------------------
function connect() {
  ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws?tab=" + TAB);
  ws.onopen = () => { $("conn").textContent = "connected"; $("conn").className = "pill on"; };
  ws.onclose = () => {
    $("conn").textContent = "connection lost: reconnecting"; $("conn").className = "pill off";
    release(false);
    setTimeout(connect, 1000);
  };
  ws.onmessage = ev => {
    const m = JSON.parse(ev.data);
    if (m.t === "msg") msg(m.text, m.level);
    else if (m.t === "state") show(m);
  };
}

function fmt(v, d = 3) { return v === null || v === undefined ? "–" : Number(v).toFixed(d); }

function show(m) {
  last = m;
  for (const x of m.msgs || []) msg(x.text, x.level);
  const r = m.robot, c = m.control;
  $("control-status").textContent = c.you ? "this tab controls the robot" :
    (c.taken ? "another tab controls the robot (this tab watches)" : "control free: the first action takes it");
  $("control-status").className = "pill " + (c.you ? "on" : (c.taken ? "warn" : ""));
  $("take-control").hidden = !c.taken;
  if (r.kind === "arm") showArm(r); else showRover(r);
  const rec = m.recording;
  $("rec-start").disabled = false;
  $("rec-stop").disabled = !rec.recording;
  $("rec-status").textContent = rec.recording ? `● recording ${rec.episode}: ${rec.steps} steps, ${rec.seconds} s` :
    (rec.last && rec.last.episode ? `last: ${rec.last.episode} (${rec.last.status}, ${rec.last.steps} steps${rec.last.reason ? ": " + rec.last.reason : ""})` : "not recording");
  $("rec-status").dataset.recording = rec.recording ? "1" : "0";
  if (m.job) showJob(m.job);
  if (m.policy) {
    $("run-status").textContent = "policy: " + m.policy.status + " (" + m.policy.seconds + " s)";
    $("run-log").textContent = m.policy.lines.join("\n");
  }
}

function showArm(r) {
  const line = r.ok ? (r.moving ? "moving" : "still") + (r.busy ? " — " + r.busy : "") +
    (r.jog ? ` — jogging ${r.jog.axis} ${r.jog.sign > 0 ? "+" : "−"}` : "") : "NO CONTACT: " + r.error;
  $("robot-line").textContent = line;
  $("robot-line").dataset.moving = r.moving ? "1" : "0";
  const tb = $("joints").tBodies[0];
  if (r.positions && info) {
    if (tb.rows.length !== r.positions.length) {
      tb.innerHTML = "";
      r.positions.forEach((_, i) => {
        const tr = tb.insertRow();
        for (let k = 0; k < 4; k++) tr.insertCell();
        tr.cells[0].textContent = info.robot.joints[i] + " (" + i + ")";
        tr.cells[1].id = "q" + i;
        tr.cells[2].textContent = fmt(info.robot.low[i], 2) + " … " + fmt(info.robot.high[i], 2);
        tr.cells[3].id = "cur" + i;
      });
    }
    r.positions.forEach((q, i) => {
      $("q" + i).textContent = fmt(q);
      $("cur" + i).textContent = r.currents ? fmt(r.currents[i], 2) : "–";
      tb.rows[i].className = r.near_limit[i] ? "near" : "";
    });
  }
  const near = (r.near_limit || []).map((n, i) => n ? info.robot.joints[i] : null).filter(x => x);
  $("safety").textContent = "safety: " + (r.lockdown ? "LOCKDOWN (" + r.lockdown + ")" :
    (r.arm_error ? "arm error: " + r.arm_error : "ok")) + (near.length ? " — near a limit: " + near.join(", ") : "") +
    (r.tool ? ` — tool at (${r.tool.map(v => fmt(v, 3)).join(", ")}) m` : "");
}

function showRover(r) {
  $("robot-line").textContent = r.ok ? (r.jog ? "driving " + r.jog.axis : "still") : "NO CONTACT: " + r.error;
  const s = r.sensors || {};
  const u = s.ultrasonic;
  $("rover-sensors").hidden = false;
  $("rover-sensors").textContent = (u ? `ranges [cm] front ${fmt(u[0], 1)}, rear ${fmt(u[1], 1)}, right ${fmt(u[2], 1)}, left ${fmt(u[3], 1)}` : "no range reading") +
    (s.pose ? ` — pose (${s.pose.map(v => fmt(v, 1)).join(", ")})` : "") + (s.collision && s.collision[0] ? " — COLLISION" : "");
  $("safety").textContent = "tracks PWM: " + (r.pwm ? r.pwm.join(", ") : "–");
}

// ---- hold-to-move ---------------------------------------------------------------------------------
function hold(btn) {
  if (holding) release();
  if (!ws || ws.readyState !== 1) { msg("not connected: cannot move", "warn"); return; }
  holding = btn;
  btn.classList.add("held");
  ws.send(JSON.stringify({t: "jog", axis: btn.dataset.axis, sign: Number(btn.dataset.sign || 1)}));
  holdTimer = setInterval(() => { if (ws && ws.readyState === 1) ws.send(JSON.stringify({t: "hold"})); }, 100);
}

function release(send = true) {
  if (holdTimer) { clearInterval(holdTimer); holdTimer = null; }
  if (holding) {
    holding.classList.remove("held");
    holding = null;
    if (send && ws && ws.readyState === 1) ws.send(JSON.stringify({t: "release"}));
  }
}

function jogButton(parent, label, axis, sign) {
  const b = document.createElement("button");
  b.className = "jog"; b.textContent = label; b.dataset.axis = axis; b.dataset.sign = sign;
  b.id = `jog-${axis}-${sign > 0 ? "plus" : "minus"}`;
  b.addEventListener("pointerdown", e => { e.preventDefault(); b.setPointerCapture(e.pointerId); hold(b); });
  for (const ev of ["pointerup", "pointercancel", "lostpointercapture"]) b.addEventListener(ev, () => release());
  b.addEventListener("contextmenu", e => e.preventDefault());
  parent.appendChild(b);
  return b;
}

function buildDrive() {
  const r = info.robot;
  if (r.kind === "arm") {
    const jj = $("jog-joints");
    r.joints.forEach((name, i) => {
      const l = document.createElement("span"); l.textContent = name + " (" + i + ")"; jj.appendChild(l);
      jogButton(jj, "−", String(i), -1); jogButton(jj, "+", String(i), 1);
      jj.appendChild(document.createElement("span"));
    });
    const jc = $("jog-cart");
    r.axes.forEach(a => {
      const l = document.createElement("span"); l.textContent = "tool " + a; jc.appendChild(l);
      jogButton(jc, "−", a, -1); jogButton(jc, "+", a, 1);
      jc.appendChild(document.createElement("span"));
    });
  } else {
    $("jog-joints").hidden = true; $("jog-cart").hidden = true; $("poses").hidden = true;
    $("joints").hidden = true;
    const jr = $("jog-rover"); jr.hidden = false;
    r.directions.forEach(d => { const l = document.createElement("span"); l.textContent = d; jr.appendChild(l);
      jogButton(jr, "hold", d, 1); jr.appendChild(document.createElement("span")); jr.appendChild(document.createElement("span")); });
  }
}

// ---- teach / train ----------------------------------------------------------------------------------
function showJob(j) {
  $("job-status").textContent = `${j.kind}: ${j.status} (${j.seconds} s)` + (j.percent !== null ? ` ${j.percent.toFixed(0)}%` : "");
  $("job-status").dataset.status = j.status;
  $("job-percent").value = j.percent || 0;
  $("job-cancel").disabled = !j.running;
  $("job-start").disabled = j.running;
  $("job-log").textContent = j.lines.join("\n");
  $("report-open").disabled = !j.report;
  $("report-open").dataset.path = j.report || "";
  drawCurve(j.curve);
  if (j.report && j.report !== lastReport && !j.running) { lastReport = j.report; openReport(j.report); }
}

function drawCurve(c) {
  const cv = $("curve"), g = cv.getContext("2d");
  g.clearRect(0, 0, cv.width, cv.height);
  g.fillStyle = "#6b7280"; g.font = "11px sans-serif";
  const pts = c["return"] || [];
  if (!pts.length) { g.fillText("reward curve: waiting for the first episodes…", 10, 20); return; }
  const xs = pts.map(p => p[0]), ys = pts.map(p => p[1]);
  const x0 = Math.min(...xs), x1 = Math.max(...xs, x0 + 1), y0 = Math.min(...ys), y1 = Math.max(...ys, y0 + 1e-6);
  const X = x => 40 + (x - x0) / (x1 - x0) * (cv.width - 50), Y = y => cv.height - 20 - (y - y0) / (y1 - y0) * (cv.height - 35);
  g.fillText("episode return", 40, 12); g.fillText(fmt(y1, 1), 2, 20); g.fillText(fmt(y0, 1), 2, cv.height - 20);
  g.fillText("step " + x1, cv.width - 70, cv.height - 5);
  g.strokeStyle = "#2563eb"; g.beginPath();
  pts.forEach((p, i) => i ? g.lineTo(X(p[0]), Y(p[1])) : g.moveTo(X(p[0]), Y(p[1])));
  g.stroke();
  g.fillStyle = "#16a34a";
  for (const p of c.success || []) g.fillRect(X(p[0]) - 2, cv.height - 20 - p[1] * (cv.height - 35) - 2, 5, 5);
  if ((c.success || []).length) g.fillText("■ eval success rate (0-1)", 150, 12);
}

// ---- a small Markdown reader for the report (headings, tables, images, videos, lists, code) -----------
function esc(s) { return s.replace(/[&<>"']/g, ch => ({"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;"}[ch])); }
function fileUrl(dir, src) {
  if (/^[a-z]+:/i.test(src) || src.startsWith("/")) return null;  // only files next to the report
  return "/api/file?path=" + encodeURIComponent((dir ? dir + "/" : "") + src);
}
function inline(s, dir) {
  s = esc(s);
  s = s.replace(/!\[([^\]]*)\]\(([^)\s]+)\)/g, (_, alt, src) => {
    const u = fileUrl(dir, src); if (!u) return alt;
    return /\.(mp4|webm)$/i.test(src) ? `<video controls src="${u}"></video>` : `<img alt="${alt}" src="${u}">`;
  });
  s = s.replace(/\[([^\]]+)\]\(([^)\s]+)\)/g, (_, t, href) => {
    const u = fileUrl(dir, href);
    if (!u) return t;
    return /\.(mp4|webm)$/i.test(href) ? `<video controls src="${u}"></video>` : `<a href="${u}" target="_blank">${t}</a>`;
  });
  s = s.replace(/`([^`]+)`/g, "<code>$1</code>").replace(/\*\*([^*]+)\*\*/g, "<b>$1</b>");
  return s;
}
function markdown(md, dir) {
  const out = []; const lines = md.split("\n"); let i = 0;
  while (i < lines.length) {
    const l = lines[i];
    if (l.startsWith("```")) { const code = []; i++; while (i < lines.length && !lines[i].startsWith("```")) code.push(lines[i++]); i++; out.push("<pre>" + esc(code.join("\n")) + "</pre>"); continue; }
    const h = l.match(/^(#{1,4})\s+(.*)/);
    if (h) { out.push(`<h${h[1].length + 1}>${inline(h[2], dir)}</h${h[1].length + 1}>`); i++; continue; }
    if (l.startsWith("|")) {
      const rows = []; while (i < lines.length && lines[i].startsWith("|")) rows.push(lines[i++]);
      const cells = r => r.replace(/^\||\|$/g, "").split("|").map(c => c.trim());
      let html = "<table>";
      rows.forEach((r, k) => { if (k === 1 && /^[\s|:-]+$/.test(r)) return; const tag = k === 0 ? "th" : "td"; html += "<tr>" + cells(r).map(c => `<${tag}>${inline(c, dir)}</${tag}>`).join("") + "</tr>"; });
      out.push(html + "</table>"); continue;
    }
    if (/^\s*[-*]\s+/.test(l)) { const items = []; while (i < lines.length && /^\s*[-*]\s+/.test(lines[i])) items.push(lines[i++].replace(/^\s*[-*]\s+/, "")); out.push("<ul>" + items.map(x => "<li>" + inline(x, dir) + "</li>").join("") + "</ul>"); continue; }
    if (!l.trim()) { i++; continue; }
    const para = []; while (i < lines.length && lines[i].trim() && !/^(#|\||```|\s*[-*]\s)/.test(lines[i])) para.push(lines[i++]);
    out.push("<p>" + inline(para.join(" "), dir) + "</p>");
  }
  return out.join("\n");
}
async function openReport(path) {
  const r = await fetch("/api/file?path=" + encodeURIComponent(path));
  if (!r.ok) { msg("cannot open the report: HTTP " + r.status, "warn"); return; }
  const dir = path.includes("/") ? path.slice(0, path.lastIndexOf("/")) : "";
  $("report").innerHTML = `<h3>Report: ${esc(path)}</h3>` + markdown(await r.text(), dir);
}

// ---- datasets, runs -------------------------------------------------------------------------------
async function refreshDatasets() {
  const ds = await api("/api/datasets");
  const ul = $("datasets"); ul.innerHTML = "";
  for (const d of ds) {
    const li = document.createElement("li");
    li.textContent = `${d.name}: ${d.episodes} episode(s), ${d.videos.length} video(s)` + (d.goal ? ", goal image" : ", no goal image yet");
    ul.appendChild(li);
  }
  const name = $("dataset").value;
  const cur = ds.find(d => d.name === name);
  $("goal-img").hidden = !(cur && cur.goal);
  if (cur && cur.goal) $("goal-img").src = "/api/file?path=" + encodeURIComponent(name + "/goal.png") + "&t=" + Date.now();
}
// The Run tab's list is read when the tab opens and then every RUNS_EVERY_MS while it is shown: a
// run that finishes training (here or in a terminal) after the tab was opened appears by itself,
// and one failed read does not leave the list empty until someone presses "refresh".
const RUNS_EVERY_MS = 3000;
let runsShown = null, runsReading = false;
async function refreshRuns(quiet = false) {
  if (runsReading) return;  // a read is on its way: its answer is as fresh as this one's
  runsReading = true;
  try {
    const paths = (await api("/api/runs", undefined, quiet)).map(r => r.path);
    if (paths.join("\n") === runsShown) return;  // unchanged: an open drop-down stays open
    const sel = $("runs"); const keep = sel.value; sel.innerHTML = "";
    for (const p of paths) { const o = document.createElement("option"); o.value = o.textContent = p; sel.appendChild(o); }
    if (paths.includes(keep)) sel.value = keep;  // the person's choice stays chosen
    runsShown = paths.join("\n");
  } finally {
    runsReading = false;
  }
}
function pollRuns() {
  if (!$("tab-run").hidden && !document.hidden && ws && ws.readyState === 1) refreshRuns(true).catch(() => {});
}

// ---- annotation -------------------------------------------------------------------------------------
async function refreshAnnFiles(select) {
  const files = await api("/api/annotations");
  const sel = $("ann-files"); sel.innerHTML = "";
  for (const f of files) { const o = document.createElement("option"); o.value = o.textContent = f; sel.appendChild(o); }
  if (select) sel.value = select;
  if (sel.value) await openAnn(sel.value);
}
async function openAnn(name, keepIdx = false) {
  ann = await api("/api/annotations/" + encodeURIComponent(name.replace(/\.json$/, "")));
  if (!keepIdx) annIdx = ann.next === null ? 0 : ann.next;
  showAnn();
}
function showAnn() {
  if (!ann) return;
  const r = ann.readings[annIdx], lab = ann.labels[annIdx];
  $("ann-index").textContent = `situation ${annIdx + 1} of ${ann.readings.length} in ${ann.file}`;
  $("ann-index").dataset.index = annIdx;
  $("ann-reading").textContent = ann.sensors.map((s, k) => `${s} ${fmt(r[k], 1)} cm`).join(", ");
  $("ann-suggest").textContent = "label: " + (lab || "none yet") + " — Algorithm 2 suggests " + ann.suggest[annIdx];
  for (const b of document.querySelectorAll(".ann-act")) b.classList.toggle("sel", b.dataset.action === lab);
  $("ann-progress").textContent = `${ann.done} of ${ann.readings.length} labelled`;
  $("ann-progress").dataset.done = ann.done;
  drawRover(r);
}
function drawRover(r) {
  const cv = $("ann-view"), g = cv.getContext("2d"), cx = cv.width / 2, cy = cv.height / 2;
  g.clearRect(0, 0, cv.width, cv.height);
  const s = Math.min(1, 90 / Math.max(...r, 1));  // scale ranges to the canvas
  const dirs = [[0, -1], [0, 1], [1, 0], [-1, 0]];  // front, rear, right, left (front up)
  const nearest = r.indexOf(Math.min(...r));
  dirs.forEach(([dx, dy], k) => {
    g.strokeStyle = k === nearest ? "#dc2626" : "#2563eb"; g.lineWidth = 4; g.beginPath();
    g.moveTo(cx + dx * 16, cy + dy * 16); g.lineTo(cx + dx * (16 + r[k] * s), cy + dy * (16 + r[k] * s)); g.stroke();
  });
  g.fillStyle = "#374151"; g.fillRect(cx - 14, cy - 16, 28, 32);
  g.fillStyle = "#fff"; g.fillRect(cx - 4, cy - 14, 8, 6);
  g.fillStyle = "#6b7280"; g.font = "11px sans-serif"; g.fillText("front", cx - 12, 12);
}
async function labelAnn(action) {
  if (!ann) { msg("open or make an annotation file first", "warn"); return; }
  ann = await api(`/api/annotations/${encodeURIComponent(ann.file.replace(/\.json$/, ""))}/label`, {index: annIdx, action});
  if (action !== null && annIdx < ann.readings.length - 1) annIdx++;
  showAnn();
}

// ---- wiring -----------------------------------------------------------------------------------------
function wire() {
  $("stop").addEventListener("pointerdown", e => { e.preventDefault(); stop(); });  // at press, not release
  $("stop").addEventListener("click", e => e.preventDefault());
  $("stop").addEventListener("keydown", e => { if (e.key === "Enter" || e.key === " ") stop(); });
  document.addEventListener("keydown", e => { if (e.key === "Escape") stop(); });
  window.addEventListener("blur", () => release());
  document.addEventListener("visibilitychange", () => { if (document.hidden) release(); });
  window.addEventListener("pagehide", () => release());
  $("take-control").onclick = () => api("/api/control", {}).then(() => msg("this tab controls the robot now"));
  for (const b of document.querySelectorAll("#tabs button")) b.onclick = () => {
    for (const x of document.querySelectorAll("#tabs button")) x.classList.toggle("on", x === b);
    for (const t of document.querySelectorAll(".tab")) t.hidden = t.id !== "tab-" + b.dataset.tab;
    if (b.dataset.tab === "record") refreshDatasets();
    if (b.dataset.tab === "run") refreshRuns().catch(() => {});  // api() shows what failed
    if (b.dataset.tab === "annotate") refreshAnnFiles();
  };
  $("pose-home").onclick = () => api("/api/move", {pose: "home"});
  $("pose-zero").onclick = () => api("/api/move", {pose: "zero"});
  $("clear-lockdown").onclick = () => api("/api/clear-lockdown", {});
  $("rec-start").onclick = () => api("/api/record/start", {dataset: $("dataset").value, task: $("task").value}).then(() => refreshDatasets()).catch(() => {});
  $("rec-stop").onclick = () => api("/api/record/stop", {}).then(() => refreshDatasets()).catch(() => {});
  $("goal-capture").onclick = () => api("/api/goal", {dataset: $("dataset").value}).then(() => refreshDatasets()).catch(() => {});
  $("lerobot").onclick = () => api("/api/record/lerobot", {dataset: $("dataset").value, task: $("task").value}).then(r => msg("LeRobotDataset written: " + r.lerobot)).catch(() => {});
  $("dataset").onchange = refreshDatasets;
  $("job-kind").onchange = () => { const t = $("job-kind").value === "train"; $("train-fields").hidden = !t; $("teach-fields").hidden = t; };
  $("job-start").onclick = () => {
    const kind = $("job-kind").value, steps = $("job-steps").value;
    const body = {kind, set: $("job-set").value.split("\n").map(s => s.trim()).filter(s => s)};
    if (steps) body.steps = Number(steps);
    if (kind === "teach") { body.dataset = $("job-dataset").value; if ($("job-learner").value) body.learner = $("job-learner").value; }
    else { body.env = $("job-env").value; body.agent = $("job-agent").value; }
    lastReport = null; $("report").innerHTML = "";
    api("/api/job/start", body).then(showJob).catch(() => {});
  };
  $("job-cancel").onclick = () => api("/api/job/cancel", {}).catch(() => {});
  $("report-open").onclick = () => openReport($("report-open").dataset.path);
  $("run-refresh").onclick = () => refreshRuns().catch(() => {});
  $("run-start").onclick = () => api("/api/policy/start", {run: $("runs").value, episodes: Number($("run-episodes").value)}).catch(() => {});
  $("ann-refresh").onclick = () => refreshAnnFiles();
  $("ann-files").onchange = () => openAnn($("ann-files").value);
  $("ann-walk").onclick = () => api("/api/annotations/walk", {name: $("ann-new-name").value, steps: Number($("ann-steps").value)})
    .then(r => { msg(`${r.readings} situations recorded in ${r.file}`); return refreshAnnFiles(r.file); }).catch(() => {});
  for (const b of document.querySelectorAll(".ann-act")) b.onclick = () => labelAnn(b.dataset.action).catch(() => {});
  $("ann-clear").onclick = () => labelAnn(null).catch(() => {});
  $("ann-prev").onclick = () => { if (ann && annIdx > 0) { annIdx--; showAnn(); } };
  $("ann-next").onclick = () => { if (ann && annIdx < ann.readings.length - 1) { annIdx++; showAnn(); } };
  $("ann-rule").onclick = () => { if (!ann) return; api(`/api/annotations/${encodeURIComponent(ann.file.replace(/\.json$/, ""))}/rule`, {expr: $("ann-rule-expr").value})
    .then(a => { ann = a; showAnn(); }).catch(() => {}); };
  document.addEventListener("keydown", e => {
    if ($("tab-annotate").hidden || e.target.tagName === "INPUT") return;
    const k = {f: "forward", b: "backward", l: "left", r: "right"}[e.key];
    if (k) labelAnn(k).catch(() => {});
  });
}

// ---- camera: the next frame once the last one arrived -----------------------------------------------
function camera() {
  const img = $("camera");
  let url = null;
  const next = async () => {
    try {
      const r = await fetch("/api/camera.jpg");
      if (r.status === 200) {
        const u = URL.createObjectURL(await r.blob());
        img.src = u; if (url) URL.revokeObjectURL(url); url = u;
      }
    } catch (e) { /* shown by the connection pill */ }
    setTimeout(next, 200);
  };
  next();
}

async function main() {
  wire();
  info = await api("/api/info");
  $("robot-name").textContent = "— " + info.robot.kind + " " + info.robot.url;
  $("nocam").hidden = info.camera; $("camera").hidden = !info.camera;
  buildDrive();
  connect();
  if (info.camera) camera();
  refreshDatasets().catch(() => {});
  setInterval(pollRuns, RUNS_EVERY_MS);
}
main();
