// Apogee guided calibration: polls GET /api/calibration/live (raw accelerometer, stillness, pose
// progress — computed on the server by estimator/calibration/static_detect), then solve / save / reset.
"use strict";

(function () {
  const $ = (id) => document.getElementById(id);
  const POLL_MS = 250;
  const POSES = ["+x", "-x", "+y", "-y", "+z", "-z"];
  const SVG = "http://www.w3.org/2000/svg";
  const TOKEN = new URLSearchParams(location.search).get("token");
  const stats = { polls: 0, live: null, result: null, saved: null, errors: 0 };
  window.apogeeCal = stats; // read by the browser tests
  let lastResultKey = null;

  const fmt = (x, digits = 2) => (x === null || x === undefined || !Number.isFinite(x) ? "–" : x.toFixed(digits));
  const signed = (x, digits = 4) => (Number.isFinite(x) ? (x >= 0 ? "+" : "") + x.toFixed(digits) : "–");
  const label = (pose) => pose.replace("-", "−");

  async function api(path, method) {
    const opts = { method: method || "GET", headers: {} };
    if (TOKEN && opts.method !== "GET") opts.headers["X-Apogee-Token"] = TOKEN;
    const r = await fetch(path, opts);
    const text = await r.text();
    let data = null;
    try { data = text ? JSON.parse(text) : null; } catch (_) { data = text; }
    if (!r.ok) {
      const detail = data && data.detail ? data.detail : text || r.statusText;
      throw new Error(typeof detail === "string" ? detail : JSON.stringify(detail));
    }
    return data;
  }

  function el(name, attrs, parent) {
    const e = document.createElementNS(SVG, name);
    for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
    if (parent) parent.appendChild(e);
    return e;
  }

  function arrow(svg, x1, y1, x2, y2, cls, color) {
    el("line", { x1, y1, x2, y2, class: cls, stroke: color || "currentColor", "stroke-width": 3 }, svg);
    const a = Math.atan2(y2 - y1, x2 - x1);
    const h = 9;
    const p = [
      [x2, y2],
      [x2 - h * Math.cos(a - 0.45), y2 - h * Math.sin(a - 0.45)],
      [x2 - h * Math.cos(a + 0.45), y2 - h * Math.sin(a + 0.45)],
    ];
    el("polygon", { points: p.map((q) => q.join(",")).join(" "), fill: color || "currentColor", class: cls }, svg);
  }

  // ------------------------------------------------------------------ the six pose figures
  // Each: the device as a cube resting on a table, seen obliquely, with its three body axes drawn
  // as they point in that pose (the named axis up; for a "−" pose the + end points into the table).
  const NEXT = { x: ["y", "z"], y: ["z", "x"], z: ["x", "y"] };
  const ISO = { e: [-0.87, 0.5], n: [0.87, 0.5], u: [0, -1] }; // world axes on screen (right-handed)
  function poseFigure(pose) {
    const svg = el("svg", { viewBox: "0 0 120 110", role: "img", "aria-label": `${label(pose)} axis up` });
    el("line", { x1: 5, y1: 93, x2: 115, y2: 93, stroke: "#888", "stroke-width": 3 }, svg);
    const c = [60, 55];
    const h = 18; // half the cube's edge on screen
    const corner = (e, n, u) => [
      c[0] + h * (e * ISO.e[0] + n * ISO.n[0] + u * ISO.u[0]),
      c[1] + h * (e * ISO.e[1] + n * ISO.n[1] + u * ISO.u[1]),
    ];
    const faces = [
      [[1, -1, -1], [1, 1, -1], [1, 1, 1], [1, -1, 1]],
      [[-1, 1, -1], [1, 1, -1], [1, 1, 1], [-1, 1, 1]],
      [[-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]],
    ];
    const shades = ["#c9ced6", "#d9dde3", "#eceef2"];
    faces.forEach((f, i) => {
      const pts = f.map((q) => corner(...q).map((v) => v.toFixed(1)).join(",")).join(" ");
      el("polygon", { points: pts, fill: shades[i], stroke: "#555", "stroke-width": 1 }, svg);
    });
    // Body axes in world axes: "+a" puts a up, "−a" puts a down (turned about the next axis).
    const a = pose[1];
    const [b, d] = NEXT[a];
    const sign = pose[0] === "-" ? -1 : 1;
    const world = { [a]: [0, 0, sign], [b]: [1, 0, 0], [d]: [0, sign, 0] };
    const len = 34;
    for (const axis of ["x", "y", "z"]) {
      const [e, n, u] = world[axis];
      const tip = [
        c[0] + len * (e * ISO.e[0] + n * ISO.n[0] + u * ISO.u[0]),
        c[1] + len * (e * ISO.e[1] + n * ISO.n[1] + u * ISO.u[1]),
      ];
      const mine = axis === a;
      const color = mine ? "#eb5014" : "#444";
      arrow(svg, c[0], c[1], tip[0], tip[1], mine ? "pose-axis" : "body-axis", color);
      const t = el("text", {
        x: (tip[0] + (tip[0] >= c[0] ? 3 : -15)).toFixed(1),
        y: (tip[1] + (tip[1] < c[1] ? 4 : 10)).toFixed(1),
        "font-size": mine ? 13 : 11,
        "font-weight": mine ? 700 : 400,
        fill: color,
      }, svg);
      t.textContent = `+${axis}`;
    }
    return svg;
  }

  const poseEls = {};
  for (const pose of POSES) {
    const box = document.createElement("div");
    box.className = "pose";
    box.dataset.pose = pose;
    box.appendChild(poseFigure(pose));
    const name = document.createElement("div");
    name.className = "name";
    name.textContent = `${label(pose)} up`;
    const out = document.createElement("div");
    out.className = "bar-out";
    const bar = document.createElement("div");
    bar.className = "bar-in";
    out.appendChild(bar);
    const held = document.createElement("small");
    held.className = "held muted";
    held.textContent = "not held yet";
    box.append(name, out, held);
    $("poses").appendChild(box);
    poseEls[pose] = { box, bar, held };
  }

  // ------------------------------------------------------------------ the live gravity vector
  // Oblique projection of the body axes (right-handed): x to the lower left, y to the lower right, z up.
  const AX = { x: [-0.87, 0.5], y: [0.87, 0.5], z: [0, -1] };
  const R = 90;
  const gsvg = $("gvec");
  for (const [name, [ux, uy]] of Object.entries(AX)) {
    el("line", { x1: -ux * R, y1: -uy * R, x2: ux * R, y2: uy * R, class: "axis" }, gsvg);
    const t = el("text", { x: ux * (R + 8) - 4, y: uy * (R + 8) + 4, class: "axis-label" }, gsvg);
    t.textContent = `+${name}`;
  }
  const gLine = el("line", { x1: 0, y1: 0, x2: 0, y2: 0, class: "g" }, gsvg);
  const gTip = el("circle", { cx: 0, cy: 0, r: 6, fill: "#eb5014" }, gsvg);

  function drawVector(a) {
    if (!a) return;
    const n = Math.hypot(a[0], a[1], a[2]) || 1;
    const s = R / n;
    const x = s * (a[0] * AX.x[0] + a[1] * AX.y[0] + a[2] * AX.z[0]);
    const y = s * (a[0] * AX.x[1] + a[1] * AX.y[1] + a[2] * AX.z[1]);
    gLine.setAttribute("x2", x.toFixed(1));
    gLine.setAttribute("y2", y.toFixed(1));
    gTip.setAttribute("cx", x.toFixed(1));
    gTip.setAttribute("cy", y.toFixed(1));
  }

  // ------------------------------------------------------------------ polling
  function showLive(live) {
    stats.live = live;
    $("min-still").textContent = fmt(live.min_still_s, 0);
    $("cal-progress").textContent = `${live.done} / 6`;
    $("cal-progress").className = "badge" + (live.done === 6 ? " ok" : "");
    $("cal-samples").textContent = live.samples
      ? `${live.samples} IMU samples` + (live.rate_hz ? ` · ${fmt(live.rate_hz, 0)} Hz` : "")
      : live.mode === "replay"
        ? "this station is replaying a recording: calibration needs a live source (apogee serve)"
        : "waiting for IMU data…";
    const active = $("cal-active");
    active.textContent = live.active ? `calibration: ${live.active.split("/").pop()}` : "no calibration active";
    active.title = live.active || "the estimator uses the raw IMU";
    active.className = "badge" + (live.active ? " ok" : "");
    const a = live.accel_mps2;
    $("g-x").textContent = a ? signed(a[0], 3) : "–";
    $("g-y").textContent = a ? signed(a[1], 3) : "–";
    $("g-z").textContent = a ? signed(a[2], 3) : "–";
    $("g-norm").textContent = fmt(live.accel_norm_mps2, 3);
    const w = live.gyro_dps;
    $("w-dps").textContent = w ? fmt(Math.hypot(w[0], w[1], w[2]), 2) : "–";
    $("cur-pose").textContent = live.current_pose ? label(live.current_pose) : "–";
    const off = live.current_off_axis_deg;
    const tilted = off !== null && off > live.max_off_axis_deg;
    $("cur-off").textContent = off === null ? "" : `${fmt(off, 1)}° off` + (tilted ? " — not counted" : "");
    $("cur-off").className = tilted ? "bad" : "";
    $("cur-off").title = tilted ? `a pose counts within ${live.max_off_axis_deg}° of its axis` : "";
    const still = $("still");
    still.textContent = live.samples ? (live.still ? `still ${fmt(live.still_for_s, 1)} s` : "moving") : "–";
    still.className = "badge" + (live.samples ? (live.still ? " ok" : " bad") : "");
    drawVector(a);
    for (const p of live.poses) {
      const e = poseEls[p.pose];
      const frac = Math.min(1, p.held_s / live.min_still_s);
      e.bar.style.width = `${(100 * frac).toFixed(0)}%`;
      e.box.classList.toggle("done", p.done);
      e.box.classList.toggle("current", live.still && live.current_pose === p.pose);
      e.held.textContent = p.held_s > 0 ? `held ${fmt(p.held_s, 1)} s` : "not held yet";
    }
    $("solve").classList.toggle("active", live.done === 6);
    const key = live.result ? JSON.stringify(live.result.poses) + live.result.verdict : null;
    if (key !== lastResultKey) {
      lastResultKey = key;
      if (live.result) showResult(live.result);
    }
  }

  async function poll() {
    try {
      showLive(await api("api/calibration/live"));
      stats.polls += 1;
    } catch (err) {
      stats.errors += 1;
      $("cal-samples").textContent = `no answer from the station: ${err.message}`;
    }
    setTimeout(poll, POLL_MS);
  }

  // ------------------------------------------------------------------ result
  function showResult(r) {
    stats.result = r;
    $("result").hidden = false;
    const v = $("verdict");
    v.textContent = r.verdict;
    v.className = "badge " + (r.ok ? "ok" : "bad");
    $("method").textContent = r.method === "none" ? "" : `method: ${r.method}`;
    const list = (id, items) => {
      const ul = $(id);
      ul.replaceChildren(...items.map((text) => Object.assign(document.createElement("li"), { textContent: text })));
    };
    list("problems", r.problems);
    list("warnings", r.warnings);
    const body = $("residuals").querySelector("tbody");
    body.replaceChildren();
    for (const p of r.poses) {
      const tr = document.createElement("tr");
      tr.dataset.pose = p.pose;
      const cells = [label(p.pose), p.samples, fmt(p.accel_std_mg, 1), fmt(p.off_axis_deg, 1),
        p.residual_mg === null ? "–" : signed(p.residual_mg, 2), p.verdict];
      cells.forEach((c, i) => {
        const td = document.createElement("td");
        td.textContent = c;
        if (i === 5 && c !== "ok" && c !== "unused") td.className = "bad";
        tr.appendChild(td);
      });
      body.appendChild(tr);
    }
    const sol = $("solution");
    sol.replaceChildren();
    if (r.calibration) {
      const c = r.calibration;
      const rows = c.G.map((row, i) => (i === 0 ? "G = " : "    ") + row.map((x) => signed(x, 5)).join("  "));
      const pre = document.createElement("pre");
      pre.textContent = [
        ...rows,
        `b = ${c.bias_mps2.map((x) => signed(x, 4)).join("  ")} m/s²`,
        `gyro bias = ${c.gyro_bias_dps.map((x) => signed(x, 4)).join("  ")} °/s`,
        `residuals: rms ${fmt(c.rms_residual_mg, 2)} mg`,
      ].join("\n");
      sol.appendChild(pre);
    }
    $("save").disabled = !r.ok;
  }

  function error(msg) {
    const e = $("cal-error");
    e.hidden = !msg;
    e.textContent = msg || "";
  }

  $("solve").addEventListener("click", async () => {
    error(null);
    try {
      const r = await api("api/calibration/solve", "POST");
      lastResultKey = JSON.stringify(r.poses) + r.verdict;
      showResult(r);
    } catch (err) { error(`solve failed: ${err.message}`); }
  });

  $("save").addEventListener("click", async () => {
    error(null);
    try {
      const r = await api("api/calibration/save", "POST");
      stats.saved = r;
      const p = $("saved");
      p.hidden = false;
      p.textContent = `saved to ${r.path} — now the active calibration (the estimator restarted with it)`;
      $("save").disabled = true;
    } catch (err) { error(`save failed: ${err.message}`); }
  });

  $("reset").addEventListener("click", async () => {
    error(null);
    try {
      await api("api/calibration/reset", "POST");
      $("result").hidden = true;
      $("saved").hidden = true;
      $("save").disabled = true;
      lastResultKey = null;
    } catch (err) { error(`reset failed: ${err.message}`); }
  });

  poll();
})();
