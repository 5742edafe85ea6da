// The cgps dashboard: one page, its views chosen by the URL's fragment (#/, #/run/ID,
// #/run/ID/robot, #/workers). A run's curves come from its event stream (history first, then
// live); they are redrawn at most once per animation frame, however many events arrive.
"use strict";

// What the browser tests read: load and redraw times, and any script error.
const stats = { errors: [], loadedMs: null, redraws: [], latencies: [], points: 0, events: 0 };
window.cgpsDashboard = stats;
window.addEventListener("error", (e) => stats.errors.push(String(e.message)));

const view = document.getElementById("view");
let leaving = []; // what the current view must stop (streams, timers) when another opens

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") e.className = v;
    else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return e;
}

function fmt(x, digits = 4) {
  if (x === null || x === undefined || Number.isNaN(x)) return "–";
  return Math.abs(x) >= 1e4 || (Math.abs(x) < 1e-3 && x !== 0) ? x.toExponential(2) : x.toPrecision(digits);
}

async function api(path, options = {}) {
  const r = await fetch(path, options);
  if (r.status === 401) {
    window.location.href = "/login";
    throw new Error("sign in first");
  }
  if (!r.ok) throw new Error(`${path}: ${r.status} ${(await r.text()).trim()}`);
  return r.json();
}

function stateBadge(state) {
  return el("span", { class: `state ${state}`, "data-state": state }, state);
}

// ---- runs ----

// A page of one table that `path` fills, refreshed every two seconds: `row` makes a row of
// one item of the answer.
async function tablePage(title, id, path, headers, row, empty) {
  view.replaceChildren(el("h1", {}, title));
  const table = el("table", { id });
  view.append(table);
  const draw = async () => {
    const items = await api(path);
    table.replaceChildren(el("tr", {}, ...headers.map((h) => el("th", {}, h))), ...items.map(row));
    if (items.length === 0) table.append(el("tr", {}, el("td", { colspan: headers.length }, empty)));
  };
  await draw();
  const timer = setInterval(() => draw().catch(() => {}), 2000);
  leaving.push(() => clearInterval(timer));
}

function showRuns() {
  const headers = ["run", "state", "iteration", "q's cost", "policy (train)", "policy (held-out)", "verdict", "started"];
  return tablePage("Runs", "runs", "/api/runs", headers, (r) =>
    el("tr", { "data-run": r.run_id },
      el("td", {}, el("a", { href: `#/run/${encodeURIComponent(r.run_id)}` }, r.run_id)),
      el("td", {}, stateBadge(r.state)),
      el("td", { class: "num" }, `${r.completed_iterations} / ${r.total_iterations}`),
      el("td", { class: "num" }, fmt(r.cost_q)),
      el("td", { class: "num" }, fmt(r.cost_policy)),
      el("td", { class: "num" }, fmt(r.cost_policy_test)),
      el("td", { title: r.verdict || "" }, r.verdict === null ? "–" : (r.solved ? "solves the task" : "fails the task")),
      el("td", {}, new Date(r.created_unix_ms).toLocaleString())), "No runs yet.");
}

// ---- one run ----

const PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"];

function lineChart(canvas, yTitle, logarithmic) {
  return new Chart(canvas, {
    type: "line",
    data: { datasets: [] },
    options: {
      animation: false,
      parsing: false,
      normalized: true,
      spanGaps: true,
      maintainAspectRatio: false,
      interaction: { mode: "nearest", intersect: false },
      elements: { point: { radius: 0 }, line: { borderWidth: 1.5 } },
      scales: {
        x: { type: "linear", title: { display: true, text: "iteration" }, ticks: { precision: 0 } },
        y: { type: logarithmic ? "logarithmic" : "linear", title: { display: true, text: yTitle } },
      },
      // Long runs: a line keeps at most a few points per pixel column.
      plugins: { decimation: { enabled: true, algorithm: "lttb", samples: 400 }, legend: { labels: { boxWidth: 12 } } },
    },
  });
}

function dataset(label, color, dashed) {
  return { label, data: [], borderColor: color, backgroundColor: color, borderDash: dashed ? [4, 3] : [] };
}

function mean(v) {
  return v.length ? v.reduce((a, b) => a + b, 0) / v.length : null;
}

// The per-iteration time split: the job phase's wall time, with linearization's share of the
// workers' job time shown as its own part of it, then the coordinator's fit, duals and
// evaluation, and whatever else the iteration spent.
function timeParts(t) {
  const lin = t.traj_opt > 0 ? t.jobs_wall * Math.min(1, t.linearize / t.traj_opt) : 0;
  const rest = Math.max(0, t.total - t.jobs_wall - t.fit - t.duals - t.evaluate);
  return [t.jobs_wall - lin, lin, t.fit, t.duals, t.evaluate, rest];
}
const TIME_LABELS = ["jobs (optimization, sampling)", "jobs (linearization)", "policy fit", "duals", "evaluation", "other"];

async function showRun(id) {
  const run = await api(`/api/runs/${encodeURIComponent(id)}`);
  const badge = el("span", { id: "run-state" }, stateBadge(run.state));
  const progress = el("span", { id: "run-progress" }, `${run.completed_iterations} / ${run.total_iterations} iterations`);
  const cancel = el("button", { id: "cancel", type: "button" }, "Cancel run");
  const download = el("a", { id: "download-policy", href: `/api/runs/${encodeURIComponent(id)}/policy`, download: `${id}-policy.json` }, "Download policy");
  const robot = el("a", { id: "robot-link", href: `#/run/${encodeURIComponent(id)}/robot` }, "The robot");
  const message = el("span", { id: "run-message", class: "error" }, run.error || "");
  const TERMINAL = ["succeeded", "failed", "cancelled"];
  cancel.hidden = TERMINAL.includes(run.state);
  const verdict = el("p", { id: "verdict", class: "verdict" }, run.verdict || "");
  const canvases = ["cost", "kl", "lambda", "fit", "time"].map((name) => el("canvas", { id: `chart-${name}` }));
  const titles = ["Cost (mean over conditions)", "KL per condition (mean over t)", "λ over conditions and t", "Policy fit loss", "Time per iteration, s"];
  const jobs = el("table", { id: "jobs" });
  const jobsTitle = el("h2", {}, "Jobs");
  view.replaceChildren(
    el("h1", {}, `Run ${id} `, badge),
    el("div", { class: "actions" }, progress, robot, download, cancel, message),
    verdict,
    el("div", { class: "grid" }, ...canvases.map((c, i) => el("div", { class: "panel" }, el("h2", {}, titles[i]), el("div", { style: "height:240px" }, c)))),
    el("div", { class: "panel", style: "margin-top:1em" }, jobsTitle, jobs));

  const cost = lineChart(canvases[0], "cost", true);
  cost.data.datasets.push(dataset("q", PALETTE[0]), dataset("policy (train)", PALETTE[1]), dataset("policy (held-out)", PALETTE[2], true));
  const kl = lineChart(canvases[1], "nats per step", true);
  const lambda = lineChart(canvases[2], "λ", false);
  lambda.data.datasets.push(dataset("min", PALETTE[2]), dataset("mean", PALETTE[0]), dataset("max", PALETTE[3]));
  const fit = lineChart(canvases[3], "loss", false);
  fit.data.datasets.push(dataset("fit loss", PALETTE[4]));
  const time = new Chart(canvases[4], {
    type: "bar",
    data: { datasets: TIME_LABELS.map((l, i) => ({ label: l, data: [], backgroundColor: PALETTE[i] })) },
    options: {
      animation: false, parsing: false, normalized: true, maintainAspectRatio: false,
      scales: { x: { type: "linear", stacked: true, offset: true, title: { display: true, text: "iteration" }, ticks: { precision: 0 } }, y: { stacked: true, title: { display: true, text: "s" } } },
      plugins: { legend: { labels: { boxWidth: 12 } } },
    },
  });
  const charts = [cost, kl, lambda, fit, time];

  // Events up to this sequence are the history the page opened on; the load is measured to
  // the first redraw that has all of them.
  const historyEnd = run.next_sequence;
  let lastSequence = -1;
  let dirty = false;
  let pendingLatency = [];
  const redraw = () => {
    dirty = false;
    const t0 = performance.now();
    for (const c of charts) c.update("none");
    const now = performance.now();
    stats.points = cost.data.datasets[0].data.length;
    stats.redraws.push({ ms: now - t0, points: stats.points, lines: charts.reduce((n, c) => n + c.data.datasets.length, 0) });
    if (stats.loadedMs === null && lastSequence + 1 >= historyEnd) {
      stats.loadedMs = now;
      document.body.dataset.loaded = "true";
    } else if (stats.loadedMs !== null) {
      for (const unixMs of pendingLatency) stats.latencies.push(Date.now() - unixMs);
    }
    pendingLatency = [];
  };
  const schedule = () => {
    if (!dirty) {
      dirty = true;
      requestAnimationFrame(redraw);
    }
  };

  const onIteration = (r, unixMs) => {
    const x = r.iteration;
    cost.data.datasets[0].data.push({ x, y: mean(r.cost_q) });
    cost.data.datasets[1].data.push({ x, y: mean(r.cost_policy) });
    if (r.cost_policy_test.length) cost.data.datasets[2].data.push({ x, y: mean(r.cost_policy_test) });
    r.kl.forEach((v, i) => {
      if (!kl.data.datasets[i]) kl.data.datasets.push(dataset(`condition ${i}`, PALETTE[i % PALETTE.length], i >= PALETTE.length));
      kl.data.datasets[i].data.push({ x, y: v });
    });
    lambda.data.datasets[0].data.push({ x, y: r.lambda.min });
    lambda.data.datasets[1].data.push({ x, y: r.lambda.mean });
    lambda.data.datasets[2].data.push({ x, y: r.lambda.max });
    fit.data.datasets[0].data.push({ x, y: r.fit_loss });
    timeParts(r.timings).forEach((v, i) => time.data.datasets[i].data.push({ x, y: v }));
    progress.textContent = `${r.iteration + 1} / ${run.total_iterations} iterations`;
    if (stats.loadedMs !== null) pendingLatency.push(unixMs);
  };

  const events = new EventSource(`/api/runs/${encodeURIComponent(id)}/events?from=0`);
  events.addEventListener("run", (m) => {
    const e = JSON.parse(m.data);
    if (e.sequence <= lastSequence) return; // a reconnect resumes after the last id, but be sure
    lastSequence = e.sequence;
    stats.events += 1;
    const kind = e.kind || {};
    if (e.error) message.textContent = `event ${e.sequence}: ${e.error}`;
    if (kind.iteration) onIteration(kind.iteration, e.unix_ms);
    else if (kind.state) {
      badge.replaceChildren(stateBadge(kind.state.state));
      cancel.hidden = TERMINAL.includes(kind.state.state);
      message.textContent = kind.state.state === "failed" ? kind.state.message : "";
    } else if (kind.verdict) {
      api(`/api/runs/${encodeURIComponent(id)}`).then((r) => { verdict.textContent = r.verdict || ""; }).catch(() => {});
    }
    schedule();
  });
  events.addEventListener("end", () => {
    events.close();
    schedule();
  });
  events.onerror = () => {
    // The stream reconnects by itself; a 401 (signed out) is found by asking once.
    api(`/api/runs/${encodeURIComponent(id)}`).catch(() => {});
  };
  if (historyEnd === 0) schedule();

  cancel.addEventListener("click", async () => {
    cancel.disabled = true;
    try {
      const r = await api(`/api/runs/${encodeURIComponent(id)}/cancel`, { method: "POST" });
      badge.replaceChildren(stateBadge(r.state));
    } catch (e) {
      message.textContent = String(e.message);
    }
    cancel.disabled = false;
  });

  const drawJobs = async () => {
    const j = await api(`/api/runs/${encodeURIComponent(id)}/jobs`);
    jobsTitle.textContent = j.jobs.length ? `Jobs of iteration ${j.iteration}` : "Jobs (none dispatched yet)";
    const head = el("tr", {}, ...["condition", "worker", "state", "attempt", "seconds", "last error"].map((h) => el("th", {}, h)));
    jobs.replaceChildren(head, ...j.jobs.map((job) => el("tr", { "data-condition": job.condition },
      el("td", { class: "num" }, job.condition),
      el("td", {}, job.worker || "–"),
      el("td", {}, stateBadge(job.state)),
      el("td", { class: "num" }, job.attempt),
      el("td", { class: "num" }, job.seconds.toFixed(1)),
      el("td", { class: "error" }, job.last_error))));
  };
  await drawJobs();
  const timer = setInterval(() => drawJobs().catch(() => {}), 1000);
  leaving.push(() => { events.close(); clearInterval(timer); charts.forEach((c) => c.destroy()); });
}

// ---- the robot ----

// Whether the viewer paused or scrubbed an animation: a newer policy's renders then wait
// until they play again, so the robot does not jump under the slider.
let robotHeld = false;

// An animated SVG's loop length, s: every animation shares one `dur`.
function loopSeconds(svg) {
  const a = svg.querySelector("animate");
  return a ? parseFloat(a.getAttribute("dur")) : 0;
}

function robotSplit(split, title) {
  const holder = el("div", { class: "animation", "data-split": split.split });
  holder.innerHTML = split.animated;
  const svg = holder.querySelector("svg");
  const seconds = loopSeconds(svg);
  const first = svg.querySelector(".robot animate");
  const frames = first ? first.getAttribute("keyTimes").split(";").length : 0;
  holder.dataset.frames = String(frames);
  const slider = el("input", { type: "range", min: 0, max: seconds, step: 0.01, value: 0, class: "time", "data-split": split.split });
  const clock = el("span", { class: "clock" }, "0.00 s");
  const play = el("button", { type: "button", class: "play" }, "Pause");
  let playing = true;
  const follow = () => {
    if (!playing) return;
    const t = svg.getCurrentTime() % seconds;
    slider.value = t;
    clock.textContent = `${t.toFixed(2)} s`;
    requestAnimationFrame(follow);
  };
  requestAnimationFrame(follow);
  play.addEventListener("click", () => {
    playing = !playing;
    robotHeld = !playing;
    if (playing) {
      svg.unpauseAnimations();
      requestAnimationFrame(follow);
    } else svg.pauseAnimations();
    play.textContent = playing ? "Pause" : "Play";
  });
  slider.addEventListener("input", () => {
    playing = false;
    robotHeld = true;
    svg.pauseAnimations();
    play.textContent = "Play";
    svg.setCurrentTime(parseFloat(slider.value));
    clock.textContent = `${parseFloat(slider.value).toFixed(2)} s`;
  });
  const still = el("div", { class: "still", "data-split": split.split });
  still.innerHTML = split.still;
  return el("div", { class: "panel robot", style: "margin-bottom:1em" },
    el("h2", {}, title),
    el("div", { class: "controls" }, play, slider, clock, el("span", {}, `${frames} frames`)),
    holder,
    el("h2", {}, "Filmstrip"),
    still);
}

async function showRobot(id) {
  robotHeld = false;
  view.replaceChildren(el("h1", {}, `The robot of run `, el("a", { href: `#/run/${encodeURIComponent(id)}` }, id)), el("p", { id: "robot-status" }, "Rendering the latest policy…"));
  let shown = -1;
  const draw = async () => {
    if (shown >= 0 && robotHeld) return;
    const run = await api(`/api/runs/${encodeURIComponent(id)}`);
    if (run.completed_iterations === shown) return;
    let r;
    try {
      r = await api(`/api/runs/${encodeURIComponent(id)}/robot`);
    } catch (e) {
      document.getElementById("robot-status").textContent = String(e.message);
      return;
    }
    shown = r.iteration;
    const names = { train: "Training conditions", test: "Held-out conditions" };
    view.replaceChildren(
      el("h1", {}, `The robot of run `, el("a", { href: `#/run/${encodeURIComponent(id)}` }, id)),
      el("p", { id: "robot-status" }, `The policy after ${r.iteration} iterations, its mean rollout (noise removed) from each condition's mean initial state; ${r.horizon} steps of ${r.dt} s.`),
      ...r.splits.map((s) => robotSplit(s, names[s.split] || s.split)));
  };
  await draw();
  // Each new render simulates every condition on the coordinator: look every 10 s.
  const timer = setInterval(() => draw().catch(() => {}), 10000);
  leaving.push(() => clearInterval(timer));
}

// ---- workers ----

function showWorkers() {
  const headers = ["worker", "address", "slots", "jobs running", "last heartbeat", "jobs done", "jobs failed", "accepting"];
  return tablePage("Workers", "workers", "/api/workers", headers, (w) =>
    el("tr", { "data-worker": w.id },
      el("td", {}, w.id), el("td", {}, w.url),
      el("td", { class: "num" }, w.slots), el("td", { class: "num" }, w.running),
      el("td", { class: "num" }, `${w.last_heartbeat_seconds.toFixed(1)} s ago`),
      el("td", { class: "num" }, w.done), el("td", { class: "num" }, w.failed),
      el("td", {}, w.accepting ? "yes" : "no")), "No workers registered.");
}

// ---- routing ----

async function route() {
  for (const stop of leaving) stop();
  leaving = [];
  // The figures are the new view's (the load time still counts from the document's
  // navigation).
  Object.assign(stats, { loadedMs: null, redraws: [], latencies: [], points: 0, events: 0 });
  delete document.body.dataset.loaded;
  const parts = window.location.hash.replace(/^#\/?/, "").split("/").map(decodeURIComponent);
  try {
    if (parts[0] === "run" && parts[1] && parts[2] === "robot") await showRobot(parts[1]);
    else if (parts[0] === "run" && parts[1]) await showRun(parts[1]);
    else if (parts[0] === "workers") await showWorkers();
    else await showRuns();
  } catch (e) {
    view.replaceChildren(el("p", { class: "error", id: "view-error" }, String(e.message)));
  }
}

window.addEventListener("hashchange", route);
api("/api/session").then((s) => {
  if (!s.token_required) document.querySelector(".logout").hidden = true;
}).catch(() => {});
route();
