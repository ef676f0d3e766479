// The therapist's dashboard: patients, their sessions and models, starting sessions, and the live
// view of every running session (Server-Sent Events from /api/live/events, at most 30 Hz).
"use strict";
const $ = (sel, root = document) => root.querySelector(sel);
const state = {me: null, patient: null, sessions: [], cards: new Map(), tasks: [], latencies: []};
window.dashboard = state;  // for tests and the benchmark: the last update's timings

function say(text, isError = true) {
  const box = $("#message");
  box.textContent = text || ""; box.className = isError ? "error" : "";
}

async function call(method, url, body) {
  const response = await fetch(url, {method, headers: {"Content-Type": "application/json"},
                                     body: body === undefined ? undefined : JSON.stringify(body)});
  const reply = await response.json().catch(() => ({error: `${url}: ${response.status}`}));
  if (response.status === 401) { say(reply.error); setTimeout(() => { location.href = "/login"; }, 1500); }
  if (!response.ok) throw new Error(reply.error || response.statusText);
  return reply;
}

async function loadPatients() {
  const list = await call("GET", "/api/patients");
  const ul = $("#patients"); ul.textContent = "";
  for (const p of list) {
    const li = document.createElement("li");
    li.textContent = `${p.name} (${p.code}, ${p.affected_side}, ${p.diagnosis_code})`;
    li.dataset.patientId = p.id;
    li.addEventListener("click", () => selectPatient(p.id));
    ul.appendChild(li);
  }
  if (list.length && state.patient === null) selectPatient(list[0].id);
}

async function selectPatient(id) {
  state.patient = id;
  document.querySelectorAll("#patients li").forEach((li) => li.classList.toggle("selected", +li.dataset.patientId === id));
  await Promise.all([loadSessions(), loadModels()]);
}

async function loadSessions() {
  const query = state.patient === null ? "" : `?patient=${state.patient}`;
  state.sessions = await call("GET", `/api/sessions${query}`);
  const progress = $("#progress-links");
  progress.innerHTML = state.patient === null ? "" :
    `<a id="progress-report" href="/patients/${state.patient}/progress">progress report</a> · ` +
    `<a href="/patients/${state.patient}/progress.csv">progress CSV</a>`;
  const body = $("#sessions tbody"); body.textContent = "";
  for (const s of state.sessions) {
    const tr = document.createElement("tr");
    tr.dataset.sessionId = s.id;
    tr.innerHTML = `<td><a href="/sessions/${s.id}">${s.id}</a></td><td></td><td></td><td>${s.duration_s.toFixed(1)}</td>` +
      `<td class="quality"></td><td><a class="report" href="/sessions/${s.id}/report">report</a> ` +
      `<span class="therapist-only"><button data-q="good">good</button><button data-q="bad">bad</button></span></td>`;
    tr.children[1].textContent = s.task; tr.children[2].textContent = s.mode;
    tr.querySelector(".quality").textContent = s.quality || "";
    tr.querySelectorAll("button[data-q]").forEach((b) => b.addEventListener("click", async () => {
      try { await call("POST", `/api/sessions/${s.id}/mark`, {quality: b.dataset.q}); await loadSessions(); say(""); }
      catch (e) { say(e.message); }
    }));
    body.appendChild(tr);
  }
  applyRole();
}

async function loadModels() {
  const query = state.patient === null ? "" : `?patient=${state.patient}`;
  const list = await call("GET", `/api/models${query}`);
  const ul = $("#models"), select = $("#model");
  ul.textContent = ""; select.innerHTML = '<option value="">none</option>';
  for (const m of list) {
    const li = document.createElement("li");
    li.dataset.modelId = m.id;
    li.textContent = `model ${m.id}: ${m.kind}, ${m.task}, from sessions ${m.sessions.join(", ")}`;
    ul.appendChild(li);
    const option = document.createElement("option");
    option.value = m.id; option.textContent = `model ${m.id} (${m.task})`;
    select.appendChild(option);
  }
}

async function loadTasks() {
  state.tasks = await call("GET", "/api/tasks");
  const select = $("#task"); select.textContent = "";
  for (const t of state.tasks) {
    const option = document.createElement("option");
    option.value = t.name; option.textContent = `${t.name} (${t.goals.join(", ")})`;
    select.appendChild(option);
  }
  select.addEventListener("change", showLevels);
  showLevels();
}

function showLevels() {
  const task = state.tasks.find((t) => t.name === $("#task").value), select = $("#difficulty");
  select.textContent = "";
  for (const level of task ? task.levels : []) {
    const option = document.createElement("option");
    option.value = level; option.textContent = level; option.selected = level === task.active_level;
    select.appendChild(option);
  }
}

async function startSession(event) {
  event.preventDefault();
  const model = $("#model").value;
  const body = {patient_id: state.patient, task: $("#task").value, robot: $("#robot").value, mode: $("#mode").value,
                seconds: +$("#seconds").value, realtime: $("#realtime").checked,
                model_id: model ? +model : null, difficulty: $("#difficulty").value || null};
  if (body.robot === "udp") {
    body.controller = $("#controller").value; body.key_file = $("#key-file").value; body.approach = $("#approach").checked;
  }
  try { await call("POST", "/api/live", body); say(""); } catch (e) { say(e.message); }
}

async function learn() {
  const good = state.sessions.filter((s) => s.quality === "good").map((s) => s.id);
  try {
    const model = await call("POST", "/api/models/learn", {session_ids: good});
    say(`model ${model.id} learnt from sessions ${model.sessions.join(", ")}`, false);
    await loadModels();
  } catch (e) { say(e.message); }
}

function card(session) {
  let entry = state.cards.get(session.id);
  if (entry) return entry;
  const node = $("#card").content.firstElementChild.cloneNode(true);
  node.dataset.liveId = session.id;
  $(".title", node).textContent = `${session.task} · patient ${session.patient_id} · ${session.robot}`;
  const chart = new StripChart($(".plot", node), [
    {name: "progress", color: "#3a7", max: 1}, {name: "force N", color: "#c60"}, {name: "assist N", color: "#36c"}]);
  const thumb = $(".ar-thumb", node);  // the projected AR view (thumbnails.py); hidden for a task without one
  thumb.onload = () => { thumb.hidden = false; };
  thumb.onerror = () => { thumb.hidden = true; thumb.dataset.off = "1"; };
  node.querySelectorAll("button[data-command]").forEach((b) => b.addEventListener("click", () => command(session.id, b.dataset.command, node)));
  $("#cards").appendChild(node);
  entry = {node, chart, lastT: -1};
  state.cards.set(session.id, entry);
  applyRole();
  return entry;
}

async function command(id, kind, node) {
  const body = {client_wall: Date.now() / 1000};
  if (kind === "mode") body.value = $(".mode-select", node).value;
  if (kind === "assistance") body.value = +$(".assist-level", node).value;
  if (kind === "difficulty") body.value = $(".level-select", node).value;
  try { await call("POST", `/api/live/${id}/${kind}`, body); say(""); } catch (e) { say(e.message); }
}

function show(session) {
  const {node, chart} = card(session), s = session.state || {};
  node.dataset.status = session.status;
  const status = $(".status", node);
  status.textContent = session.status; status.className = `status ${session.status}`;
  const progress = s.mean_progress || 0;
  node.dataset.progress = progress;
  node.dataset.time = s.t || 0;
  $(".fill", node).style.width = `${Math.min(100, progress * 100)}%`;
  $(".progress", node).textContent = `${(progress * 100).toFixed(1)} %`;
  $(".time", node).textContent = `${(s.t || 0).toFixed(1)} / ${session.seconds} s`;
  $(".force", node).textContent = `${(s.force_n || 0).toFixed(1)} N`;
  $(".assistance", node).textContent = session.has_model ? `${(s.assistance ?? 0).toFixed(2)} (${(s.assist_force_n || 0).toFixed(1)} N)` : "no model";
  $(".safety", node).textContent = s.safety ? `${s.safety}${s.hold ? " (holding)" : ""}` : (s.hold ? "holding" : "ok");
  $(".mode", node).textContent = s.mode || session.mode;
  $(".difficulty", node).textContent = s.difficulty || "";
  const levels = $(".level-select", node);
  if (!levels.options.length && session.levels.length) {
    for (const level of session.levels) {
      const option = document.createElement("option");
      option.value = level; option.textContent = level; option.selected = level === s.difficulty;
      levels.appendChild(option);
    }
  }
  const last = session.changes[session.changes.length - 1];
  $(".change", node).textContent = last ? `${last.kind}${last.value !== null && last.value !== undefined ? " " + last.value : ""} by ${last.by} at ${last.t.toFixed(2)} s${last.error ? " — refused: " + last.error : ""}` : "";
  $(".error", node).textContent = session.error || "";
  const thumb = $(".ar-thumb", node), now = Date.now();  // refreshed at <= 2 Hz while it runs, once after
  if (!thumb.dataset.off && !thumb.dataset.final && now - (+thumb.dataset.at || 0) > 500) {
    if (session.ended) thumb.dataset.final = "1";
    thumb.dataset.at = now;
    thumb.src = `/api/live/${session.id}/ar.jpg?at=${now}`;
  }
  if (s.t !== undefined && s.t !== null && s.t !== chart.lastT) {
    chart.lastT = s.t;
    chart.push(s.t, [progress, s.force_n || 0, s.assist_force_n || 0]);
    chart.draw();
    node.dataset.tickWall = s.wall;  // when the worker sampled this state (s since the epoch)
    node.dataset.drawnWall = (performance.timeOrigin + chart.drawn) / 1000;
    state.latencies.push(+node.dataset.drawnWall - s.wall);  // worker sample -> drawn here (s)
    if (state.latencies.length > 2000) state.latencies.shift();
  }
}

function listen() {
  const source = new EventSource("/api/live/events");
  let ended = new Set();
  source.onmessage = (event) => {
    const {sessions} = JSON.parse(event.data);
    for (const session of sessions) {
      show(session);
      if (["completed", "stopped", "e-stopped", "died", "faulted"].includes(session.status) &&
          session.clinic_session_id && !ended.has(session.id)) {
        ended.add(session.id); loadSessions();  // a finished session is in the records now
      }
    }
    state.updates = (state.updates || 0) + 1;
  };
  source.addEventListener("denied", (event) => {
    source.close(); say(JSON.parse(event.data).error); setTimeout(() => { location.href = "/login"; }, 1500);
  });
  source.onerror = () => { if (source.readyState === EventSource.CLOSED) say("the live view lost the server"); };
}

function applyRole() {
  const controls = state.me && state.me.controls;
  document.querySelectorAll(".therapist-only").forEach((el) => { el.style.display = controls ? "" : "none"; });
}

async function main() {
  try { state.me = await call("GET", "/api/me"); } catch (e) { return; }
  $("#who").textContent = `${state.me.username} (${state.me.role})`;
  applyRole();
  $("#start").addEventListener("submit", startSession);
  $("#learn").addEventListener("click", learn);
  $("#stop-all").addEventListener("click", async () => { try { await call("POST", "/api/live/stop-all", {}); } catch (e) { say(e.message); } });
  $("#logout").addEventListener("click", async () => { await call("POST", "/api/logout", {}); location.href = "/login"; });
  try { await Promise.all([loadPatients(), state.me.controls ? loadTasks() : null]); } catch (e) { say(e.message); }
  listen();
}
main();
