// Apogee dashboard: /ws/telemetry frames → numbers, plots, timeline; REST for replay, sources, flights.
// The 3D view is viser's own client in an iframe (see web/README.md for why).
"use strict";

(function () {
  const $ = (id) => document.getElementById(id);
  const PLOT_MIN_DT_S = 0.05; // plots keep at most 20 points per second of flight time
  const PLOT_MAX_POINTS = 4000; // then decimate by two (and double the spacing)
  const EVENT_NAMES = ["liftoff", "burnout", "apogee", "drogue", "main", "landing"];

  // Counters that the browser tests and bench/browser.py read.
  const stats = {
    wsFrames: 0, wsBytes: 0, stateFrames: 0, replayFrames: 0, eventsFrames: 0,
    connected: false, firstStateAtMs: null, lastState: null, lastReplay: null, renders: 0,
    openedAtMs: performance.now(), viserUrl: null, status: null,
  };
  window.apogee = stats;

  let latest = null; // newest state frame, drawn on the next animation frame
  let dirty = false;
  let replay = null;
  let events = {}; // live events from the websocket (causal)
  let replayEvents = null; // every event of the recording (GET /api/replay), for jumping ahead
  let seeking = false;
  // Input the estimator cannot use (a state's input_check.usable false: an IMU below 20 Hz, a
  // vehicle that says it is no rocket): the vehicle's own estimate is shown instead of ours.
  let ownActive = false;

  // ------------------------------------------------------------------ helpers
  const fmt = (x, digits = 1) => (x === null || x === undefined || !Number.isFinite(x) ? "–" : x.toFixed(digits));
  const num = (x) => (x === null || x === undefined || !Number.isFinite(x) ? null : x);

  // A page opened as /?token=… (server bound beyond loopback) sends the token with control calls;
  // the server also keeps it in a same-site cookie.
  const TOKEN = new URLSearchParams(location.search).get("token");

  async function api(path, body, method) {
    const opts = { method: method || (body === undefined ? "GET" : "POST"), headers: {} };
    if (TOKEN && opts.method !== "GET") opts.headers["X-Apogee-Token"] = TOKEN;
    if (body !== undefined) {
      opts.headers["Content-Type"] = "application/json";
      opts.body = JSON.stringify(body);
    }
    const r = await fetch(path, opts);
    const text = await r.text();
    let data = null;
    try { data = text ? JSON.parse(text) : null; } catch (_) { data = text; }
    if (!r.ok) {
      const detail = data && data.detail ? data.detail : text || r.statusText;
      throw new Error(`${path}: ${typeof detail === "string" ? detail : JSON.stringify(detail)}`);
    }
    return data;
  }

  // ------------------------------------------------------------------ plots
  function makeSeries(names) {
    return { t: [], cols: names.map(() => []), lastT: -Infinity, dt: PLOT_MIN_DT_S };
  }
  const series = {
    alt: makeSeries(["altitude", "onboard"]),
    vs: makeSeries(["vertical speed", "onboard"]),
    acc: makeSeries(["measured", "seed model"]),
    tilt: makeSeries(["tilt", "tilt 2σ"]),
    track: makeSeries(["north", "east"]), // the recovery map's track, metres from the pad
  };

  // The station's history of the flight (a "history" frame: on connect and after each seek) is
  // the plots' base; "headless" = the replayed file's whole estimate, which live states leave as
  // it is; "live" = the flight so far, which the states then extend.
  let historySource = null;
  const HISTORY_COLUMNS = {
    alt: ["altitude_m", "onboard_altitude_m"],
    vs: ["vertical_speed_mps", "onboard_vertical_speed_mps"],
    acc: ["accel_mps2", "seed_accel_mps2"],
    track: ["north_m", "east_m"],
  };

  function onHistory(m) {
    stats.historyFrames = (stats.historyFrames || 0) + 1;
    if (ownActive) return; // the plots show the vehicle's own numbers, not our estimate's history
    stats.history = { source: m.source, points: m.time_s.length };
    historySource = m.source;
    const t = m.time_s;
    for (const [key, names] of Object.entries(HISTORY_COLUMNS)) loadSeries(series[key], t, names.map((n) => m[n] || t.map(() => null)));
    const tilt = m.tilt_deg, sigma = m.tilt_sigma_deg;
    loadSeries(series.tilt, t, [tilt, tilt.map((v, i) => (v === null || sigma[i] === null ? null : v + 2 * sigma[i]))]);
    if (!onboardShown && m.onboard_altitude_m.some((v) => v !== null) && plots.alt) showOnboard();
    lastPlotDraw = 0;
    lastMapDraw = 0;
  }

  function loadSeries(s, t, cols) {
    s.t = t.slice();
    s.cols = cols.map((c) => c.slice());
    s.lastT = t.length ? t[t.length - 1] : -Infinity;
    s.dt = t.length > 1 ? Math.max(PLOT_MIN_DT_S, (t[t.length - 1] - t[0]) / (t.length - 1)) : PLOT_MIN_DT_S;
  }

  function pushPoint(s, t, values) {
    if (historySource === "headless") return; // the whole flight is there already
    if (t < s.lastT - 1e-6) truncate(s, t); // replay seek backwards
    if (t - s.lastT < s.dt) return;
    s.t.push(t);
    values.forEach((v, i) => s.cols[i].push(num(v)));
    s.lastT = t;
    if (s.t.length > PLOT_MAX_POINTS) {
      const keep = (_, i) => i % 2 === 0;
      s.t = s.t.filter(keep);
      s.cols = s.cols.map((c) => c.filter(keep));
      s.dt *= 2;
    }
  }

  function truncate(s, t) {
    let n = s.t.length;
    while (n > 0 && s.t[n - 1] >= t) n--;
    s.t.length = n;
    s.cols.forEach((c) => { c.length = n; });
    s.lastT = n ? s.t[n - 1] : -Infinity;
  }

  const plots = {};
  stats.plots = plots;

  // A vertical line at the replay cursor (live: the newest state) on every plot.
  function cursorLine() {
    return {
      hooks: {
        draw: [(u) => {
          const t = cursorTime();
          if (t === null) return;
          const x = Math.round(u.valToPos(t - (liftoffTime() ?? 0), "x", true));
          if (x < u.bbox.left || x > u.bbox.left + u.bbox.width) return;
          const ctx = u.ctx;
          ctx.save();
          ctx.strokeStyle = "#d64545";
          ctx.lineWidth = 1.5 * devicePixelRatio;
          ctx.beginPath();
          ctx.moveTo(x, u.bbox.top);
          ctx.lineTo(x, u.bbox.top + u.bbox.height);
          ctx.stroke();
          ctx.restore();
        }],
      },
    };
  }

  function cursorTime() {
    if (replay && Number.isFinite(replay.cursor_s)) return replay.cursor_s;
    return latest && Number.isFinite(latest.time_s) ? latest.time_s : null;
  }
  function makePlot(key, el, title, unit, colors) {
    const width = Math.max(240, el.clientWidth || 300);
    const opts = {
      title, width, height: 170,
      scales: { x: { time: false } },
      legend: { show: series[key].cols.length > 1 },
      axes: [{ label: "s since liftoff", size: 32 }, { label: unit, size: 50 }],
      plugins: [cursorLine()],
      series: [{ label: "T+ s" }].concat(
        series[key].cols.map((_, i) => ({ stroke: colors[i], width: 1.5, spanGaps: false })),
      ),
    };
    const names = {
      alt: ["altitude", "onboard"], vs: ["vertical speed", "onboard"],
      acc: ["measured", "seed model"], tilt: ["tilt (°)", "tilt + 2σ"],
    }[key];
    opts.series.slice(1).forEach((s, i) => { s.label = names[i]; });
    if (key === "tilt" || key === "alt" || key === "vs") opts.series[2].dash = [4, 4];
    plots[key] = new uPlot(opts, [[], ...series[key].cols.map(() => [])], el);
    if (key === "alt" || key === "vs") showOnboardLegend(plots[key], false);
  }

  // The "onboard" legend entry only once the flight computer's own estimate is there.
  let onboardShown = false;
  function showOnboardLegend(plot, show) {
    const row = plot.root.querySelectorAll(".u-legend .u-series")[2];
    if (row) row.style.display = show ? "" : "none";
  }

  function showOnboard() {
    onboardShown = true;
    showOnboardLegend(plots.alt, true);
    showOnboardLegend(plots.vs, true);
  }

  function initPlots() {
    if (typeof uPlot === "undefined") return;
    makePlot("alt", $("plot-alt"), "altitude above pad", "m", ["#eb5014", "#7c3aed"]);
    makePlot("vs", $("plot-vs"), "vertical speed", "m/s", ["#3c6eff", "#7c3aed"]);
    makePlot("acc", $("plot-acc"), "axial acceleration", "m/s²", ["#1c1f24", "#d68f1f"]);
    makePlot("tilt", $("plot-tilt"), "tilt", "°", ["#1f9d55", "#9ca3af"]);
    const ro = new ResizeObserver(() => {
      for (const [key, p] of Object.entries(plots)) {
        const w = Math.max(240, $("plot-" + key).clientWidth);
        if (Math.abs(w - p.width) > 4) p.setSize({ width: w, height: 170 });
      }
    });
    ro.observe(document.querySelector(".plots"));
  }

  let lastPlotDraw = 0;
  function drawPlots(now) {
    if (now - lastPlotDraw < 100) return; // 10 Hz is plenty for a plot
    lastPlotDraw = now;
    const t0 = liftoffTime() ?? 0; // x: the flight's clock, seconds since liftoff
    for (const [key, p] of Object.entries(plots)) {
      const s = series[key];
      const kind = PLOT_UNITS[key];
      const label = kind ? unitName(kind) : p.axes[1].label;
      if (p.axes[1].label !== label) p.axes[1].label = label;
      const cols = kind ? s.cols.map((c) => c.map((v) => inUnit(kind, v))) : s.cols;
      p.setData([t0 ? s.t.map((t) => t - t0) : s.t, ...cols]);
    }
  }

  // ------------------------------------------------------------------ numbers
  function setText(id, text) {
    const el = $(id);
    if (el && el.textContent !== text) el.textContent = text;
  }

  // The vehicle's own estimate (ATTITUDE, GLOBAL_POSITION_INT) where ours cannot be used.
  function drawOwn(stateFrame) {
    const own = stateFrame.vehicle_own || {};
    const check = stateFrame.input_check || {};
    setText("w-alt", fmt(inUnit("length", own.relative_alt_m), 1));
    setText("w-climb", fmt(inUnit("speed", own.climb_mps), 1));
    setText("w-roll", fmt(own.roll_deg, 1));
    setText("w-pitch", fmt(own.pitch_deg, 1));
    setText("w-yaw", fmt(own.yaw_deg, 0));
    setText("w-gs", fmt(inUnit("speed", own.ground_speed_mps), 1));
    setText("w-msl", fmt(inUnit("length", own.alt_m), 1));
    setText("w-imu", fmt(check.imu_rate_hz, 1));
  }

  function ownEstimate(stateFrame) {
    const check = stateFrame.input_check;
    const own = !!(check && check.usable === false);
    if (own !== ownActive) {
      ownActive = own;
      stats.ownEstimate = own;
      $("numbers").classList.toggle("own-estimate", own);
      $("input-warning").hidden = !own;
      $("events-own").hidden = !own;
      if (own) {
        for (const s of Object.values(series)) loadSeries(s, [], s.cols.map(() => []));
        historySource = "own";
        if (summary && summary.report === "/api/replay/report.html") $("summary").hidden = true;
      }
      drawTimeline();
    }
    if (own) setText("input-reasons", (check.reasons || []).map((r) => r.text).join("; ") + ".");
    stats.inputCheck = check || null;
    return own;
  }

  function drawNumbers(stateFrame) {
    if (ownEstimate(stateFrame)) drawOwn(stateFrame);
    setText("v-altitude", fmt(inUnit("length", stateFrame.altitude_m), 1));
    setText("v-vspeed", fmt(inUnit("speed", stateFrame.vertical_speed_mps), 1));
    setText("v-accel", fmt(inUnit("accel", stateFrame.accel_mps2), 1));
    setText("v-tilt", fmt(stateFrame.tilt_deg, 1));
    setText("v-tilt-sigma", Number.isFinite(stateFrame.tilt_sigma_deg) ? `° ± ${stateFrame.tilt_sigma_deg.toFixed(1)}` : "°");
    setText("v-roll", fmt(stateFrame.roll_rate_dps, 0));
    setText("v-tsl", fmt(stateFrame.time_since_liftoff_s, 1));
    setText("v-maxalt", fmt(inUnit("length", stateFrame.max_altitude_m), 1));
    setText("v-papogee", fmt(inUnit("length", stateFrame.predicted_apogee_m), 0));
    setText("v-time", fmt(stateFrame.time_s, 2));
    setText("v-age", fmt(stateFrame.sample_age_s, 2));
    const gps = stateFrame.gps;
    const fixed = gps && Number.isFinite(gps.fix_type) && gps.fix_type >= 2;
    setText("v-gps", fixed ? `fix ${gps.fix_type}` : "no GPS fix");
    setText("v-sats", gps && gps.satellites !== undefined ? `${gps.satellites} sats` : "");
    const link = stateFrame.link;
    if (link) {
      setText("v-link", link.packets !== undefined ? `${link.packets}` : "ok");
      const loss = `packets${Number.isFinite(link.loss_pct) ? ` · ${link.loss_pct.toFixed(1)} % loss` : ""}`;
      const rssi = Number.isFinite(link.rssi) ? ` · rssi ${link.rssi}` : "";
      setText("v-loss", loss + rssi);
    } else {
      setText("v-link", "–");
      setText("v-loss", "");
    }
    drawOnboard(stateFrame.onboard);
    const phase = ownActive ? "own" : stateFrame.phase || "";
    const badge = $("phase");
    if (badge.dataset.phase !== phase) {
      badge.dataset.phase = phase;
      badge.textContent = ownActive ? "vehicle's own estimate" : phase || "–";
      badge.title = ownActive ? "our estimator cannot use this vehicle's input: its own attitude and position are shown" : "flight phase (our estimate)";
    }
  }

  // The flight computer's own estimate (an imported flight's reference stream), beside ours.
  function drawOnboard(ob) {
    const show = (id, value, digits, unit) => {
      const el = $(id);
      const has = ob && Number.isFinite(value);
      if (el.hidden === has) el.hidden = !has;
      if (has) setText(id, `onboard ${value.toFixed(digits)}${unit}`);
    };
    show("o-altitude", ob && inUnit("length", ob.altitude_m), 1, ` ${unitName("length")}`);
    show("o-vspeed", ob && inUnit("speed", ob.vertical_speed_mps), 1, ` ${unitName("speed")}`);
    show("o-tilt", ob && ob.tilt_deg, 1, "°");
    const el = $("o-phase");
    const state = ob && ob.state ? ob.state : "";
    if (el.hidden === !!state) el.hidden = !state;
    if (state) setText("o-phase", `onboard: ${state}`);
  }

  function frame(now) {
    if (dirty && latest) {
      dirty = false;
      drawNumbers(latest);
      drawRecovery(latest);
      stats.renders++;
    }
    drawTimelineCursor();
    drawPlots(now);
    drawMap(now);
    requestAnimationFrame(frame);
  }

  // ------------------------------------------------------------------ telemetry websocket
  // ------------------------------------------------------------------ seeking
  // From a seek (this page's or another's: a new replay generation) until the first state at the
  // new cursor, the page says "seeking…" and the numbers are marked stale.
  let seekStartedMs = null;
  function startSeeking() {
    calloutsFromHere();
    if (seekStartedMs === null) seekStartedMs = performance.now();
    stats.seeking = true;
    drawSeeking();
  }

  function stateAtCursor(stateFrame) {
    if (!replay || !Number.isFinite(replay.cursor_s)) return true;
    const speed = Number.isFinite(replay.speed) && !replay.paused ? replay.speed : 0;
    return Math.abs(stateFrame.time_s - replay.cursor_s) <= 0.25 + 0.5 * speed;
  }

  const SEEK_GIVE_UP_MS = 15000; // a cursor before the estimator's first state (on the pad, aligning) has none
  setInterval(() => {
    if (stats.seeking && performance.now() - seekStartedMs > SEEK_GIVE_UP_MS) {
      stats.seeking = false;
      seekStartedMs = null;
      drawSeeking();
    }
  }, 1000);

  function drawSeeking() {
    const badge = $("seeking");
    if (badge.hidden === !!stats.seeking) badge.hidden = !stats.seeking;
    $("numbers").classList.toggle("stale", !!(stats.seeking || stats.stale));
  }

  // ------------------------------------------------------------------ link health
  // Live, the page's own clock says when packets, IMU samples or GPS fixes stop: a stopped sender
  // sends no frame to say so. The newest packet age heard (a state's link, /api/status) grows
  // with the time since it was heard.
  const LINK_LOST_S = 2, LINK_RED_S = 10, NO_IMU_S = 2, GPS_OLD_S = 3;
  let packetAge = null; // {age_s, atMs}
  let lastStateMs = null;
  function heardPacketAge(age) {
    if (Number.isFinite(age)) packetAge = { age_s: age, atMs: performance.now() };
  }

  function health(now) {
    const live = !!(stats.status && stats.status.mode === "live");
    const since = (ms) => (ms === null ? Infinity : (now - ms) / 1000);
    const pkt = packetAge ? packetAge.age_s + since(packetAge.atMs) : null;
    const s = latest;
    const gps = s && s.gps;
    const fix = gps && Number.isFinite(gps.fix_type) && gps.fix_type >= 2;
    const gpsAge = fix && s && Number.isFinite(gps.time_s) ? s.time_s - gps.time_s : null;
    const linkLost = live && pkt !== null && pkt > LINK_LOST_S ? pkt : null;
    const worker = stats.status && stats.status.worker;
    let noImu = null; // packets arrive, but no IMU: "never" (none fed yet) or seconds since the last state
    if (live && pkt !== null && linkLost === null) {
      if (worker && worker.fed === 0) noImu = "never";
      else if (lastStateMs !== null && since(lastStateMs) > NO_IMU_S) noImu = since(lastStateMs);
    }
    const noGps = s ? !fix || (gpsAge !== null && gpsAge > GPS_OLD_S) : false;
    return { live, linkLost, noImu, noGps };
  }

  function setBadge(el, text, cls, title) {
    if (el.textContent !== text) el.textContent = text;
    if (el.className !== cls) el.className = cls;
    if (title !== undefined && el.title !== title) el.title = title;
  }

  function drawHealth() {
    const h = health(performance.now());
    stats.health = h;
    const el = $("conn-status");
    if (!stats.connected) setBadge(el, "disconnected", "badge bad", "telemetry websocket");
    else if (h.linkLost !== null) {
      setBadge(el, `link lost ${Math.floor(h.linkLost)} s`, h.linkLost > LINK_RED_S ? "badge bad" : "badge warn",
        "no packet from any source since then");
    } else if (h.noImu !== null) {
      setBadge(el, h.noImu === "never" ? "no IMU" : `no IMU ${Math.floor(h.noImu)} s`, "badge warn",
        "packets arrive, but no IMU sample (no state) since then");
    } else setBadge(el, "connected", "badge ok", "telemetry websocket");
    const gpsTile = $("v-gps").parentElement;
    gpsTile.classList.toggle("warn", h.noGps);
    const stale = !stats.connected || h.linkLost !== null || h.noImu !== null;
    if (stale !== !!stats.stale) {
      stats.stale = stale;
      drawSeeking();
    }
  }
  setInterval(drawHealth, 250);

  function onState(stateFrame) {
    lastStateMs = performance.now();
    if (stateFrame.link) heardPacketAge(stateFrame.link.last_packet_age_s);
    if (stats.seeking && stateAtCursor(stateFrame)) {
      stats.seeking = false;
      stats.lastSeekToStateMs = performance.now() - seekStartedMs;
      seekStartedMs = null;
      drawSeeking();
    }
    stats.stateFrames++;
    if (stats.firstStateAtMs === null) stats.firstStateAtMs = performance.now();
    stats.lastState = stateFrame;
    latest = stateFrame;
    dirty = true;
    const t = stateFrame.time_s;
    if (!Number.isFinite(t)) return;
    if (ownEstimate(stateFrame)) {
      const own = stateFrame.vehicle_own || {};
      pushPoint(series.alt, t, [own.relative_alt_m, null]);
      pushPoint(series.vs, t, [own.climb_mps, null]);
      pushPoint(series.acc, t, [null, null]);
      pushPoint(series.tilt, t, [null, null]);
      if (Number.isFinite(own.north_m)) pushPoint(series.track, t, [own.north_m, own.east_m]);
      return;
    }
    const ob = stateFrame.onboard || {};
    if (!onboardShown && stateFrame.onboard && plots.alt) showOnboard();
    pushPoint(series.alt, t, [stateFrame.altitude_m, ob.altitude_m]);
    pushPoint(series.vs, t, [stateFrame.vertical_speed_mps, ob.vertical_speed_mps]);
    pushPoint(series.acc, t, [stateFrame.accel_mps2, stateFrame.seed_accel_mps2]);
    const sigma = num(stateFrame.tilt_sigma_deg);
    pushPoint(series.tilt, t, [stateFrame.tilt_deg, sigma === null ? null : stateFrame.tilt_deg + 2 * sigma]);
    const pos = stateFrame.pos_ned_m;
    if (pos) pushPoint(series.track, t, [pos[0], pos[1]]);
    canopyCallout(stateFrame);
  }

  function connect() {
    const proto = location.protocol === "https:" ? "wss" : "ws";
    // ack=1: the page acknowledges every frame it took ({"type":"ack","frames":N}, N in all on this
    // connection); the hub keeps at most 64 unacknowledged in flight and drops the page 2 s after it
    // stops taking them (a frozen tab), whatever the network's buffers hold (server/hub.py).
    const ws = new WebSocket(`${proto}://${location.host}/ws/telemetry?ack=1`);
    let received = 0;
    ws.onopen = () => {
      stats.connected = true;
      drawHealth();
    };
    ws.onclose = () => {
      stats.connected = false;
      drawHealth();
      setTimeout(connect, 1000);
    };
    ws.onmessage = (ev) => {
      received++;
      if (ws.readyState === WebSocket.OPEN) ws.send(`{"type":"ack","frames":${received}}`);
      stats.wsFrames++;
      stats.wsBytes += ev.data.length;
      let m;
      try { m = JSON.parse(ev.data); } catch (_) { return; }
      if (m.vehicle) { // another vehicle's frame (the primary's have none): the vehicle list's
        if (window.apogeeVehicles) window.apogeeVehicles.frame(m);
        return;
      }
      if (m.type === "state") onState(m); // m: a StateFrame (server/frames.py)
      else if (m.type === "replay") onReplay(m);
      else if (m.type === "history") onHistory(m);
      else if (m.type === "events") onEvents(m.events || {});
    };
  }

  // ------------------------------------------------------------------ replay
  function onReplay(m) {
    stats.replayFrames++;
    stats.lastReplay = m;
    if (replay && m.generation !== replay.generation) startSeeking();
    replay = m;
    $("replay-panel").hidden = false;
    const seek = $("seek");
    seek.min = String(m.start_s);
    seek.max = String(m.end_s);
    if (!seeking) seek.value = String(m.cursor_s);
    setText("cursor", `${fmt(m.cursor_s - m.start_s, 1)} / ${fmt(m.end_s - m.start_s, 1)} s${m.paused ? " · paused" : ""}${m.waiting_for_estimator ? " · estimator warming up" : ""}`);
    $("btn-play").classList.toggle("active", !m.paused);
    $("btn-pause").classList.toggle("active", !!m.paused);
    const sp = $("speed");
    if (m.speed === null || m.as_fast_as_possible) setText("cursor", $("cursor").textContent + " · max speed");
    if (document.activeElement !== sp && (Number.isFinite(m.speed) || m.as_fast_as_possible)) {
      const v = m.as_fast_as_possible ? "max" : String(m.speed);
      if (![...sp.options].some((o) => o.value === v)) sp.add(new Option(`${m.speed}×`, v));
      sp.value = v;
    }
    drawTimeline();
  }

  async function replayCall(path, body) {
    try {
      const r = await api(path, body);
      showError("replay-error", null);
      return r;
    } catch (e) {
      showError("replay-error", e);
      return null;
    }
  }

  function initReplayControls() {
    $("btn-play").onclick = () => replayCall("/api/replay/play", {});
    $("btn-pause").onclick = () => replayCall("/api/replay/pause", {});
    $("speed").onchange = (e) => {
      const v = e.target.value; // "max": as fast as the estimator goes
      replayCall("/api/replay/speed", { speed: v === "max" ? "max" : parseFloat(v) });
    };
    const seek = $("seek");
    seek.addEventListener("input", () => { seeking = true; });
    seek.addEventListener("change", async () => {
      startSeeking();
      await replayCall("/api/replay/seek", { time_s: parseFloat(seek.value) });
      seeking = false;
    });
  }

  // ------------------------------------------------------------------ events timeline
  function eventList() {
    const out = [];
    if (ownActive) return out; // our estimator's events do not apply
    const known = replayEvents || events;
    for (const name of EVENT_NAMES) {
      const v = known[name + "_s"] ?? events[name + "_s"];
      if (Array.isArray(v)) v.forEach((t, i) => Number.isFinite(t) && out.push({ name, label: v.length > 1 ? `${name} ${i + 1}` : name, t }));
      else if (Number.isFinite(v)) out.push({ name, label: name, t: v });
    }
    return out.sort((a, b) => a.t - b.t);
  }

  function timeRange() {
    if (replay && Number.isFinite(replay.start_s) && replay.end_s > replay.start_s) return [replay.start_s, replay.end_s];
    const s = series.alt;
    const list = eventList();
    const t0 = Math.min(s.t.length ? s.t[0] : Infinity, list.length ? list[0].t - 5 : Infinity);
    const t1 = Math.max(s.t.length ? s.t[s.t.length - 1] : -Infinity, list.length ? list[list.length - 1].t + 5 : -Infinity);
    return Number.isFinite(t0) && t1 > t0 ? [t0, t1] : null;
  }

  function onEvents(e) {
    stats.eventsFrames++;
    stats.events = e;
    events = e;
    eventCallouts(e);
    drawTimeline();
    if (e.landing_s !== null && e.landing_s !== undefined) liveSummaryAfterLanding();
  }

  // The flight's own clock: T+ seconds since liftoff (vehicle time while liftoff is unknown), the
  // same in every browser, however late it was opened.
  function liftoffTime() {
    const v = (replayEvents && replayEvents.liftoff_s) ?? events.liftoff_s;
    return Number.isFinite(v) ? v : null;
  }

  function flightClock(t) {
    const t0 = liftoffTime();
    if (t0 === null) return `${fmt(t, 1)} s`;
    const d = t - t0;
    return `T${d < 0 ? "−" : "+"}${Math.abs(d).toFixed(1)} s`;
  }

  function seekTo(t) {
    if (!replay) return;
    startSeeking();
    replayCall("/api/replay/seek", { time_s: t });
  }

  // Keep one element per key between messages: made once, updated in place, removed when gone.
  // A button rebuilt under a press loses the click (mousedown and mouseup on different elements).
  function keyed(parent, items, keyOf, make, update) {
    const old = new Map();
    for (const n of parent.querySelectorAll(":scope > [data-key]")) old.set(n.dataset.key, n);
    const els = items.map((item) => {
      const k = keyOf(item);
      let el = old.get(k);
      if (el) old.delete(k);
      else { el = make(item); el.dataset.key = k; }
      el.item = item;
      update(el, item);
      return el;
    });
    old.forEach((n) => n.remove());
    const now = [...parent.querySelectorAll(":scope > [data-key]")];
    if (now.length !== els.length || now.some((n, i) => n !== els[i])) els.forEach((el) => parent.appendChild(el));
  }

  function setElText(el, text) {
    if (el.textContent !== text) el.textContent = text;
  }
  stats.keyed = keyed; // (the vehicle list keeps its elements the same way: web/static/vehicles.js)
  stats.setElText = setElText;

  function drawTimeline() {
    const bar = $("timeline");
    const range = timeRange();
    const list = eventList();
    // Two label rows; a label that would overlap both rows' last labels is left off (the list names it).
    const width = bar.clientWidth || 300;
    const rowEnds = [-Infinity, -Infinity];
    for (const ev of list) {
      const px = range ? ((ev.t - range[0]) / (range[1] - range[0])) * width : 0;
      ev.row = rowEnds[0] <= px ? 0 : rowEnds[1] <= px ? 1 : -1;
      if (ev.row >= 0) rowEnds[ev.row] = px + 7 * ev.label.length + 10;
    }
    keyed($("event-list"), list, (ev) => ev.label, (ev) => {
      const li = document.createElement("li");
      li.dataset.event = ev.name;
      li.onclick = () => seekTo(li.item.t);
      return li;
    }, (li, ev) => setElText(li, `${ev.label} ${flightClock(ev.t)}`));
    keyed(bar, range ? list : [], (ev) => ev.label, (ev) => {
      const mark = document.createElement("div");
      mark.className = "tl-event";
      mark.dataset.event = ev.name;
      mark.appendChild(document.createElement("span"));
      mark.onclick = (e) => { e.stopPropagation(); seekTo(mark.item.t); };
      return mark;
    }, (mark, ev) => {
      const x = (100 * (ev.t - range[0])) / (range[1] - range[0]);
      const left = `${x}%`;
      if (mark.style.left !== left) mark.style.left = left;
      const label = mark.firstChild;
      setElText(label, ev.label);
      label.style.top = ev.row ? "17px" : "2px";
      label.hidden = ev.row < 0;
      label.style.left = x > 75 ? "auto" : "";
      label.style.right = x > 75 ? "5px" : "";
    });
    const seen = new Set();
    const names = list.filter((ev) => !seen.has(ev.name) && seen.add(ev.name)).map((ev) => ev.name);
    keyed($("jump"), names, (name) => name, (name) => {
      const b = document.createElement("button");
      b.type = "button";
      b.dataset.event = name;
      b.textContent = `⇥ ${name}`;
      b.onclick = () => { startSeeking(); replayCall("/api/replay/jump", { event: name }); };
      return b;
    }, () => {});
  }

  function drawTimelineCursor() {
    const range = timeRange();
    const t = replay ? replay.cursor_s : latest ? latest.time_s : null;
    if (!range || t === null) return;
    const x = Math.min(100, Math.max(0, (100 * (t - range[0])) / (range[1] - range[0])));
    $("timeline-cursor").style.left = `${x}%`;
  }

  function initTimeline() {
    $("timeline").addEventListener("click", (e) => {
      const range = timeRange();
      if (!range || !replay) return;
      const box = e.currentTarget.getBoundingClientRect();
      seekTo(range[0] + ((e.clientX - box.left) / box.width) * (range[1] - range[0]));
    });
  }

  // ------------------------------------------------------------------ status, sources, flights
  // viser's client turns its control panel into a bottom sheet that starts open and covers half
  // of a view no wider than its "xs" breakpoint (36em, 576 px). There (a phone) the iframe is laid
  // out VISER_MIN_PX wide and scaled down to the view's width: viser's desktop layout, whose panel
  // starts minimized to a bar, and the 3D view full width.
  const VISER_MOBILE_MAX_PX = 576, VISER_MIN_PX = 600;
  function fitViser() {
    const box = document.querySelector(".view3d");
    const frame = $("viser");
    const w = box.clientWidth, h = box.clientHeight;
    const scaled = w > 0 && w <= VISER_MOBILE_MAX_PX;
    const s = w / VISER_MIN_PX;
    const want = scaled
      ? { position: "absolute", width: `${VISER_MIN_PX}px`, height: `${h / s}px`, minHeight: "0", transform: `scale(${s})`, transformOrigin: "0 0" }
      : { position: "", width: "", height: "", minHeight: "", transform: "", transformOrigin: "" };
    for (const [k, v] of Object.entries(want)) if (frame.style[k] !== v) frame.style[k] = v;
    stats.viserScale = scaled ? s : 1;
  }
  new ResizeObserver(fitViser).observe(document.querySelector(".view3d"));

  function setViser(port) {
    if (!port || stats.viserUrl) return;
    const url = `${location.protocol}//${location.hostname}:${port}/`;
    stats.viserUrl = url;
    $("viser").src = url;
    $("viser-missing").hidden = true;
  }

  function drawSources(list) {
    const sources = (list || []).map((src) => (typeof src === "string" ? { conn: src } : src));
    keyed($("source-list"), sources, (src) => String(src.id ?? src.conn), (src) => {
      const li = document.createElement("li");
      li.appendChild(document.createElement("span"));
      if (src.id !== undefined) {
        const b = document.createElement("button");
        b.type = "button";
        b.textContent = "disconnect";
        b.onclick = async () => {
          try { await api(`/api/sources/${encodeURIComponent(li.item.id)}`, undefined, "DELETE"); } catch (e) { showSourceError(e); }
          pollStatus();
        };
        li.append(" ", b);
      }
      return li;
    }, (li, src) => {
      const conn = src.conn || src.name || JSON.stringify(src);
      setElText(li.firstChild, conn + (src.packets !== undefined ? ` · ${src.packets} packets` : ""));
    });
  }

  function showError(id, e) {
    const p = $(id);
    p.hidden = !e;
    p.textContent = e ? String(e.message || e) : "";
  }
  const showSourceError = (e) => showError("source-error", e);

  // "senders=1/1 3120 rx 0 lost · 1/191 80 rx 0 lost": each (system/component) heard, from /api/status.
  function sendersText(senders) {
    if (!Array.isArray(senders) || senders.length === 0) return [];
    const one = (x) => `${x.system_id}/${x.component_id} ${x.received ?? "?"} rx ${x.lost ?? 0} lost`;
    return [`senders=${senders.map(one).join(" · ")}`];
  }

  let summaryShown = false; // the replay's summary is shown once, unless another was asked for
  async function pollStatus() {
    try {
      const s = await api("/api/status");
      const first = !stats.status;
      stats.status = s;
      if (first) loadFlights(); // its rows' "replay" buttons depend on the mode
      setText("mode", s.mode || "–");
      setViser(s.viser_port);
      drawSources(s.sources);
      if (s.mode === "replay") $("replay-panel").hidden = false;
      const v = s.vehicle;
      setText("vehicle", v && v.system_id !== undefined && v.system_id !== null ? `vehicle ${v.system_id}/${v.component_id}` : "");
      const link = s.link;
      if (link) heardPacketAge(link.last_packet_age_s);
      const scalar = (v) => v === null || ["number", "string", "boolean"].includes(typeof v);
      const scalars = link ? Object.entries(link).filter(([, v]) => scalar(v) && v !== null)
        .map(([k, v]) => `${k}=${typeof v === "number" ? +v.toFixed(2) : v}`) : [];
      setText("link-detail", scalars.concat(link ? sendersText(link.senders) : []).join("  "));
      if (s.replay && !replay) onReplay({ type: "replay", ...s.replay });
      drawStarting(s.worker);
      if (window.apogeeVehicles) window.apogeeVehicles.status(s);
      // The recording's events come from the station's pre-pass: ask until it has them.
      mapTiles = s.map_tiles || null;
      if (Number.isFinite(events.landing_s)) liveSummaryAfterLanding(); // (the events may come first)
      const complete = replayEvents && Number.isFinite(replayEvents.liftoff_s) && Number.isFinite(replayEvents.landing_s);
      if (s.mode === "replay" && (!complete || !summaryShown)) {
        const r = await api("/api/replay");
        if (r && r.events) {
          replayEvents = r.events;
          stats.replayEvents = replayEvents;
          drawTimeline();
        }
        if (r && r.summary && !summaryShown && !ownActive) {
          summaryShown = true;
          showSummary(r.summary, (r.file || "").split("/").pop(), "/api/replay/report.html");
        }
      }
    } catch (e) {
      console.warn(e);
    }
  }

  // Before the estimator's first state the phase badge says why nothing moves yet.
  function drawStarting(w) {
    const badge = $("phase");
    if (stats.lastState || badge.dataset.phase || !w) return;
    const [text, title] = w.fed > 0
      ? ["estimator starting…", "aligning on the pad; the first run after an install or an update also compiles the filter (up to a minute)"]
      : ["waiting for IMU", "no IMU sample received yet"];
    if (badge.textContent !== text) {
      badge.textContent = text;
      badge.title = title;
    }
  }

  function humanSize(n) {
    if (!Number.isFinite(n)) return "";
    const units = ["B", "kB", "MB", "GB"];
    let i = 0;
    while (n >= 1000 && i < units.length - 1) { n /= 1000; i++; }
    return `${n.toFixed(i ? 1 : 0)} ${units[i]}`;
  }

  function flightName(f) {
    const when = f.started_utc ? f.started_utc.replace("T", " ").replace(/\.\d+/, "") : "";
    return [when, f.source || f.file || f.name].filter(Boolean).join(" · ") || `flight ${f.id}`;
  }

  // "Replay" beside a library flight: a replay station switches its replay to that file; the page
  // then starts again from the new file's history.
  async function replayFlight(f) {
    try {
      await api("/api/replay/open", { flight_id: f.id });
      showError("upload-error", null);
      location.reload();
    } catch (e) {
      showError("upload-error", e);
    }
  }

  async function loadFlights() {
    let data;
    try { data = await api("/api/flights"); } catch (e) { console.warn(e); return; }
    const flights = Array.isArray(data) ? data : (data && data.flights) || [];
    keyed($("flight-table").querySelector("tbody"), flights, (f) => String(f.id), (f) => {
      const tr = document.createElement("tr");
      const id = encodeURIComponent(f.id);
      tr.append(document.createElement("td"), document.createElement("td"));
      const td3 = document.createElement("td");
      for (const kind of ["tlog", "csv", "kml", "report"]) {
        const a = document.createElement("a");
        a.href = (f.urls && f.urls[kind]) || `/api/flights/${id}/${kind}`;
        a.textContent = kind;
        a.setAttribute("download", "");
        a.className = "download";
        td3.appendChild(a);
      }
      tr.appendChild(td3);
      const td4 = document.createElement("td");
      const sum = document.createElement("button");
      sum.type = "button";
      sum.className = "show-summary";
      sum.textContent = "summary";
      sum.onclick = () => {
        const row = tr.item;
        loadSummary((row.urls && row.urls.summary) || `/api/flights/${id}/summary`, flightName(row), (row.urls && row.urls.report) || `/api/flights/${id}/report.html`);
      };
      const play = document.createElement("button");
      play.type = "button";
      play.className = "replay-flight";
      play.textContent = "replay";
      play.title = "open this flight in replay (a replay station switches to it)";
      play.onclick = () => replayFlight(tr.item);
      td4.append(sum, " ", play);
      tr.appendChild(td4);
      return tr;
    }, (tr, f) => {
      const name = flightName(f);
      setElText(tr.cells[0], name + (f.status && f.status !== "done" ? ` (${f.status})` : ""));
      const replayable = !!(stats.status && stats.status.mode === "replay");
      const play = tr.querySelector("button.replay-flight");
      if (play.hidden === replayable) play.hidden = !replayable;
      const facts = [];
      if (Number.isFinite(f.duration_s)) facts.push(`${f.duration_s.toFixed(0)} s`);
      if (Number.isFinite(f.max_altitude_m)) facts.push(`${inUnit("length", f.max_altitude_m).toFixed(0)} ${unitName("length")}`);
      if (Number.isFinite(f.size_bytes)) facts.push(humanSize(f.size_bytes));
      if (Number.isFinite(f.packets)) facts.push(`${f.packets} packets`);
      setElText(tr.cells[1], facts.join(" · "));
    });
  }

  function initForms() {
    $("source-form").addEventListener("submit", async (e) => {
      e.preventDefault();
      const conn = $("source-conn").value.trim();
      if (!conn) return;
      try {
        await api("/api/sources", { conn });
        showSourceError(null);
        $("source-conn").value = "";
      } catch (err) {
        showSourceError(err);
      }
      pollStatus();
    });
    $("upload-form").addEventListener("submit", async (e) => {
      e.preventDefault();
      const file = $("upload-file").files[0];
      if (!file) return;
      const body = new FormData();
      body.append("file", file);
      const r = await fetch("/api/flights", { method: "POST", body, headers: TOKEN ? { "X-Apogee-Token": TOKEN } : {} });
      showError("upload-error", r.ok ? null : new Error(`upload failed: ${await r.text()}`));
      if (r.ok) $("upload-file").value = "";
      loadFlights();
    });
  }

  // ------------------------------------------------------------------ units
  // Inside the page every number is SI; it is converted at the last step, to the units this
  // browser chose (localStorage: the same for every page of the station it opens).
  const FT_PER_M = 3.280839895;
  const UNITS = {
    length: { m: { k: 1, name: "m", spoken: "metres" }, ft: { k: FT_PER_M, name: "ft", spoken: "feet" } },
    speed: { "m/s": { k: 1, name: "m/s" }, "ft/s": { k: FT_PER_M, name: "ft/s" }, mph: { k: 2.2369362921, name: "mph" } },
  };
  const PLOT_UNITS = { alt: "length", vs: "speed", acc: "accel" };
  function stored(key, fallback) {
    try { return localStorage.getItem(key) ?? fallback; } catch (_) { return fallback; }
  }
  function store(key, value) {
    try { localStorage.setItem(key, value); } catch (_) { /* private mode: this page only */ }
  }
  const prefs = {
    length: stored("apogee.units.length", "m") in UNITS.length ? stored("apogee.units.length", "m") : "m",
    speed: stored("apogee.units.speed", "m/s") in UNITS.speed ? stored("apogee.units.speed", "m/s") : "m/s",
    callouts: stored("apogee.callouts", "off") === "on",
  };
  stats.prefs = prefs;

  function unit(kind) {
    if (kind === "accel") return { k: UNITS.length[prefs.length].k, name: `${UNITS.length[prefs.length].name}/s²` };
    return UNITS[kind][prefs[kind]];
  }
  const unitName = (kind) => unit(kind).name;
  const inUnit = (kind, x) => (num(x) === null ? null : x * unit(kind).k);
  stats.units = { inUnit, unitName }; // (the vehicle list's numbers, web/static/vehicles.js)

  function drawUnits() {
    for (const el of document.querySelectorAll("[data-unit]")) setElText(el, unitName(el.dataset.unit));
    dirty = true;
    lastPlotDraw = 0;
    lastMapDraw = 0;
    drawSummary();
  }

  function initPrefs() {
    for (const kind of ["length", "speed"]) {
      const sel = $(`unit-${kind}`);
      sel.value = prefs[kind];
      sel.addEventListener("change", () => {
        prefs[kind] = sel.value;
        store(`apogee.units.${kind}`, sel.value);
        drawUnits();
      });
    }
    const box = $("callouts");
    box.checked = prefs.callouts;
    box.addEventListener("change", () => {
      prefs.callouts = box.checked;
      store("apogee.callouts", box.checked ? "on" : "off");
      if (!box.checked && window.speechSynthesis) speechSynthesis.cancel();
    });
    drawUnits();
  }

  // ------------------------------------------------------------------ callouts
  // Spoken by the browser (speechSynthesis), when switched on: each new event of the flight as
  // it happens, and under a canopy the altitude every 10 s of flight. Events already known when
  // the page connects or seeks are not read out again.
  const CANOPY = ["drogue", "main"];
  const CANOPY_CALLOUT_S = 10;
  const speech = { spoken: new Set(), baseline: true, canopyT: null };

  function say(text) {
    if (!prefs.callouts || !window.speechSynthesis || typeof SpeechSynthesisUtterance === "undefined") return;
    speechSynthesis.speak(new SpeechSynthesisUtterance(text));
  }

  function calloutsFromHere() {
    speech.baseline = true;
    speech.canopyT = null;
  }

  function calloutText(name, label, e) {
    if (name === "apogee" && Number.isFinite(e.apogee_m)) {
      return `apogee ${Math.round(inUnit("length", e.apogee_m))} ${unit("length").spoken}`;
    }
    return label;
  }

  function eventCallouts(e) {
    if (ownActive) return;
    const fresh = [];
    const now = new Set();
    for (const name of EVENT_NAMES) {
      const v = e[name + "_s"];
      const times = Array.isArray(v) ? v : [v];
      times.forEach((t, i) => {
        if (!Number.isFinite(t)) return;
        const label = times.length > 1 && i > 0 ? `${name} ${i + 1}` : name;
        now.add(label);
        if (!speech.spoken.has(label)) fresh.push([t, calloutText(name, label, e), label]);
      });
    }
    for (const label of speech.spoken) if (!now.has(label)) speech.spoken.delete(label); // seeked back before it
    if (speech.baseline) {
      fresh.forEach((f) => speech.spoken.add(f[2]));
      speech.baseline = false;
      return;
    }
    fresh.sort((a, b) => a[0] - b[0]).forEach(([, text, label]) => {
      speech.spoken.add(label);
      say(text);
    });
  }

  function canopyCallout(s) {
    if (ownActive || !CANOPY.includes(s.phase) || !Number.isFinite(s.altitude_m)) {
      speech.canopyT = null;
      return;
    }
    const t = s.time_s;
    if (speech.canopyT !== null && t - speech.canopyT < CANOPY_CALLOUT_S && t >= speech.canopyT) return;
    const first = speech.canopyT === null;
    speech.canopyT = t;
    if (!first) say(`altitude ${Math.round(inUnit("length", s.altitude_m))} ${unit("length").spoken}`);
  }

  // ------------------------------------------------------------------ recovery
  // The last GPS fix and the landing point (a state's `recovery`, computed by the station from the
  // pad), distances and bearings from the pad and, when this device shares its location, from it.
  const EARTH_RADIUS_M = 6371008.8;
  let phone = null; // {lat_deg, lon_deg, accuracy_m}
  let mapTiles = null; // the station's --map-tiles URL template, or null: no tiles
  let lastMapDraw = 0;

  // Distance (m) and initial bearing (° from true north) between two points: the haversine
  // formula and the forward azimuth on a sphere of the Earth's mean radius.
  function distanceBearing(lat1, lon1, lat2, lon2) {
    const r = Math.PI / 180;
    const p1 = lat1 * r, p2 = lat2 * r, dl = (lon2 - lon1) * r;
    const a = Math.sin((p2 - p1) / 2) ** 2 + Math.cos(p1) * Math.cos(p2) * Math.sin(dl / 2) ** 2;
    const d = 2 * EARTH_RADIUS_M * Math.asin(Math.min(1, Math.sqrt(a)));
    const y = Math.sin(dl) * Math.cos(p2);
    const x = Math.cos(p1) * Math.sin(p2) - Math.sin(p1) * Math.cos(p2) * Math.cos(dl);
    return { distance_m: d, bearing_deg: ((Math.atan2(y, x) / r) + 360) % 360 };
  }

  // North, east (m) of a point from the pad (local tangent plane on the sphere; the map's scale).
  function neOf(pad, lat, lon) {
    const r = Math.PI / 180;
    return [(lat - pad.lat_deg) * r * EARTH_RADIUS_M, (lon - pad.lon_deg) * r * EARTH_RADIUS_M * Math.cos(pad.lat_deg * r)];
  }

  const COMPASS = ["N", "NE", "E", "SE", "S", "SW", "W", "NW"];
  function away(distance_m, bearing_deg, from) {
    if (!Number.isFinite(distance_m)) return "";
    const d = inUnit("length", distance_m);
    const dist = d >= 10000 ? `${(d / 1000).toFixed(1)} k${unitName("length")}` : `${d.toFixed(0)} ${unitName("length")}`;
    return `${dist} at ${bearing_deg.toFixed(0)}° ${COMPASS[Math.round(bearing_deg / 45) % 8]} from ${from}`;
  }

  function drawPoint(id, p) {
    const has = !!(p && Number.isFinite(p.lat_deg) && Number.isFinite(p.lon_deg));
    const coord = has ? `${p.lat_deg.toFixed(6)}, ${p.lon_deg.toFixed(6)}` : "–";
    setText(`${id}-coord`, coord);
    const geo = $(`${id}-geo`);
    if (geo.hidden === has) geo.hidden = !has;
    if (has && geo.getAttribute("href") !== `geo:${coord.replace(" ", "")}`) geo.setAttribute("href", `geo:${coord.replace(" ", "")}`);
    const parts = has ? [away(p.distance_m, p.bearing_deg, "the pad")] : [];
    if (has && phone) {
      const fromPhone = distanceBearing(phone.lat_deg, phone.lon_deg, p.lat_deg, p.lon_deg);
      parts.push(away(fromPhone.distance_m, fromPhone.bearing_deg, "you"));
    }
    setText(`${id}-from`, parts.join(" · "));
  }

  function drawRecovery(stateFrame) {
    const s = stateFrame;
    const rec = s && stateFrame.recovery;
    stats.recovery = rec || null;
    const pad = rec && rec.pad;
    setText("rec-pad", pad ? `pad ${pad.lat_deg.toFixed(6)}, ${pad.lon_deg.toFixed(6)}${pad.source === "first_fix" ? " (first fix)" : ""}` : "no pad position yet (no GPS fix)");
    const landing = rec && rec.landing;
    setText("rec-landing-label", landing ? (landing.kind === "actual" ? "landing point" : "predicted landing (drift under the canopy)") : "landing point (predicted under the canopy)");
    drawPoint("rec-landing", landing);
    drawPoint("rec-fix", rec && rec.fix);
    const fix = rec && rec.fix;
    let age = null;
    if (fix && Number.isFinite(fix.time_s) && Number.isFinite(s.time_s)) {
      age = s.time_s - fix.time_s;
      if (stats.status && stats.status.mode === "live" && lastStateMs !== null) age += (performance.now() - lastStateMs) / 1000;
    }
    setText("rec-fix-age", age === null ? "" : `${Math.max(0, age).toFixed(0)} s ago`);
    if (phone) setText("rec-phone", `you: ${phone.lat_deg.toFixed(6)}, ${phone.lon_deg.toFixed(6)} (±${phone.accuracy_m.toFixed(0)} m)`);
  }
  setInterval(() => latest && drawRecovery(latest), 1000); // the fix's age grows when nothing comes

  // 1, 2, 5 × 10ⁿ: the scale bar's length in the shown unit.
  function niceLength(x) {
    const p = 10 ** Math.floor(Math.log10(x));
    return [5, 2, 1].map((m) => m * p).find((v) => v <= x) || p;
  }

  // The map: local metres around the pad (north up), drawn as SVG; tiles only from --map-tiles.
  function drawMap(now) {
    if (now - lastMapDraw < 500) return;
    lastMapDraw = now;
    const svg = $("rec-map");
    const W = 320, H = 200;
    const rec = latest && latest.recovery;
    const pad = rec && rec.pad;
    const tr = series.track;
    const pts = [];
    for (let i = 0; i < tr.t.length; i++) if (tr.cols[0][i] !== null && tr.cols[1][i] !== null) pts.push([tr.cols[0][i], tr.cols[1][i]]);
    const marks = [{ kind: "pad", ne: [0, 0] }];
    if (rec && rec.fix) marks.push({ kind: "fix", ne: [rec.fix.north_m, rec.fix.east_m] });
    if (rec && rec.landing) marks.push({ kind: rec.landing.kind === "actual" ? "landing" : "predicted", ne: [rec.landing.north_m, rec.landing.east_m] });
    if (phone && pad) marks.push({ kind: "phone", ne: neOf(pad, phone.lat_deg, phone.lon_deg) });
    const all = pts.concat(marks.map((m) => m.ne));
    let [n0, n1, e0, e1] = [Infinity, -Infinity, Infinity, -Infinity];
    for (const [n, e] of all) { n0 = Math.min(n0, n); n1 = Math.max(n1, n); e0 = Math.min(e0, e); e1 = Math.max(e1, e); }
    const cn = (n0 + n1) / 2, ce = (e0 + e1) / 2;
    const span = Math.max(100, (n1 - n0) * 1.25, ((e1 - e0) * 1.25 * H) / W);
    const k = H / span; // px per metre
    const x = (e) => W / 2 + (e - ce) * k, y = (n) => H / 2 - (n - cn) * k;
    const parts = [];
    if (mapTiles && pad) parts.push(tileImages(pad, k, cn, ce, W, H));
    if (pts.length > 1) parts.push(`<polyline class="track" points="${pts.map(([n, e]) => `${x(e).toFixed(1)},${y(n).toFixed(1)}`).join(" ")}"/>`);
    for (const m of marks) {
      const [px, py] = [x(m.ne[1]).toFixed(1), y(m.ne[0]).toFixed(1)];
      if (m.kind === "pad") parts.push(`<rect class="m-pad" x="${px - 4}" y="${py - 4}" width="8" height="8"><title>pad</title></rect>`);
      else parts.push(`<circle class="m-${m.kind}" cx="${px}" cy="${py}" r="${m.kind === "fix" ? 4 : 6}"><title>${m.kind}</title></circle>`);
    }
    const u = unit("length");
    const barUnits = niceLength((W / 4 / k) * u.k);
    const barPx = (barUnits / u.k) * k;
    parts.push(`<g class="scale"><path d="M10 ${H - 12} v4 h${barPx.toFixed(1)} v-4"/><text x="10" y="${H - 16}">${barUnits} ${u.name}</text></g>`);
    parts.push(`<g class="north"><path d="M${W - 16} 30 l6 -18 l6 18 l-6 -5 z"/><text x="${W - 10}" y="42" text-anchor="middle">N</text></g>`);
    svg.innerHTML = parts.join("");
    stats.map = { trackPoints: pts.length, metresPerPx: 1 / k, marks: marks.map((m) => m.kind), scale: `${barUnits} ${u.name}` };
  }

  // Web-Mercator tiles (z/x/y) under the map, placed by their corners in metres from the pad.
  function tileImages(pad, k, cn, ce, W, H) {
    const r = Math.PI / 180;
    const mPerPx = 1 / k;
    const z = Math.max(0, Math.min(19, Math.round(Math.log2((156543.03 * Math.cos(pad.lat_deg * r)) / mPerPx))));
    const n2 = 2 ** z;
    const tileX = (lon) => ((lon + 180) / 360) * n2;
    const tileY = (lat) => ((1 - Math.log(Math.tan(lat * r) + 1 / Math.cos(lat * r)) / Math.PI) / 2) * n2;
    const lonOf = (tx) => (tx / n2) * 360 - 180;
    const latOf = (ty) => Math.atan(Math.sinh(Math.PI * (1 - (2 * ty) / n2))) / r;
    const deg = (n, e) => [pad.lat_deg + n / (EARTH_RADIUS_M * r), pad.lon_deg + e / (EARTH_RADIUS_M * r * Math.cos(pad.lat_deg * r))];
    const [latTop, lonLeft] = deg(cn + H / 2 / k, ce - W / 2 / k);
    const [latBottom, lonRight] = deg(cn - H / 2 / k, ce + W / 2 / k);
    const out = [];
    for (let tx = Math.floor(tileX(lonLeft)); tx <= Math.floor(tileX(lonRight)) && out.length < 24; tx++) {
      for (let ty = Math.floor(tileY(latTop)); ty <= Math.floor(tileY(latBottom)) && out.length < 24; ty++) {
        const [nw, se] = [neOf(pad, latOf(ty), lonOf(tx)), neOf(pad, latOf(ty + 1), lonOf(tx + 1))];
        const px = W / 2 + (nw[1] - ce) * k, py = H / 2 - (nw[0] - cn) * k;
        const href = mapTiles.replace("{z}", z).replace("{x}", tx).replace("{y}", ty);
        out.push(`<image class="tile" href="${href}" x="${px.toFixed(1)}" y="${py.toFixed(1)}" width="${((se[1] - nw[1]) * k).toFixed(1)}" height="${((nw[0] - se[0]) * k).toFixed(1)}" preserveAspectRatio="none"/>`);
      }
    }
    return out.join("");
  }

  async function copyText(text, button) {
    let ok = false;
    try {
      if (navigator.clipboard && window.isSecureContext) { await navigator.clipboard.writeText(text); ok = true; }
    } catch (_) { ok = false; }
    if (!ok) { // plain http on a phone (no clipboard API): a selected textarea and the copy command
      const area = document.createElement("textarea");
      area.value = text;
      area.setAttribute("readonly", "");
      area.style.position = "fixed";
      area.style.opacity = "0";
      document.body.appendChild(area);
      area.select();
      try { ok = document.execCommand("copy"); } catch (_) { ok = false; }
      area.remove();
    }
    stats.copied = ok ? text : null;
    button.textContent = ok ? "copied" : "select and copy";
    setTimeout(() => { button.textContent = "copy"; }, 1500);
  }

  function initRecovery() {
    for (const b of document.querySelectorAll("button.copy")) {
      b.addEventListener("click", () => {
        const text = $(b.dataset.copy).textContent;
        if (text && text !== "–") copyText(text, b);
      });
    }
    $("btn-locate").addEventListener("click", () => {
      if (!navigator.geolocation) { setText("rec-phone", "this browser gives no location"); return; }
      setText("rec-phone", "asking for this device's location…");
      navigator.geolocation.watchPosition((pos) => {
        phone = { lat_deg: pos.coords.latitude, lon_deg: pos.coords.longitude, accuracy_m: pos.coords.accuracy };
        stats.phone = phone;
        lastMapDraw = 0;
        if (latest) drawRecovery(latest);
      }, (err) => setText("rec-phone", `no location: ${err.message || "refused"}${window.isSecureContext ? "" : " (needs https or localhost)"}`),
      { enableHighAccuracy: true, maximumAge: 5000 });
    });
  }

  // ------------------------------------------------------------------ flight summary
  // The headless estimate's table of the flight: the replayed file's (GET /api/replay), a library
  // flight's (its row's "summary"), and live, the recording's once the rocket has landed.
  let summary = null; // {data, title, report}
  function showSummary(data, title, report) {
    summary = { data, title, report };
    stats.summary = summary;
    $("summary").hidden = false;
    setText("summary-title", title || "");
    const a = $("summary-report");
    if (a.getAttribute("href") !== report) a.setAttribute("href", report);
    drawSummary();
  }

  function summaryRows(d) {
    const mx = d.max || {}, ev = d.events || {}, descent = d.descent_mps || {};
    const at = (t) => (Number.isFinite(t) ? ` at T+${t.toFixed(1)} s` : "");
    const val = (kind, x, digits) => (num(x) === null ? "–" : `${inUnit(kind, x).toFixed(digits)} ${unitName(kind)}`);
    const tplus = (t) => (Number.isFinite(t) ? `T+${t.toFixed(2)} s` : "–");
    const rows = [
      ["max-altitude", "max altitude", val("length", mx.altitude_m, 0) + at(mx.altitude_t)],
      ["max-speed", "max speed", val("speed", mx.speed_mps, 1) + at(mx.speed_t)],
      ["max-mach", "max Mach", (Number.isFinite(mx.mach) ? mx.mach.toFixed(2) : "–") + at(mx.mach_t)],
      ["max-accel", "max acceleration", (Number.isFinite(mx.accel_mps2) ? `${val("accel", mx.accel_mps2, 1)} (${(mx.accel_mps2 / 9.80665).toFixed(1)} g)` : "–") + at(mx.accel_t)],
      ["burnout", "burnout", (ev.burnout || []).map(tplus).join(", ") || "–"],
      ["apogee", "apogee", ev.apogee === null || ev.apogee === undefined ? "–" : `${tplus(ev.apogee)} · ${val("length", d.apogee_m, 0)}`],
      ["drogue", "drogue", tplus(ev.drogue)],
      ["main", "main", tplus(ev.main)],
      ["landing", "landing", tplus(ev.landing)],
      ["descent-drogue", "descent under drogue", val("speed", descent.drogue, 1)],
      ["descent-main", "descent under main", val("speed", descent.main, 1)],
    ];
    const land = d.landing;
    if (land) {
      const where = Number.isFinite(land.lat_deg) ? `${land.lat_deg.toFixed(6)}, ${land.lon_deg.toFixed(6)} · ` : "";
      rows.push(["landing-point", "landing point", where + away(land.distance_m, land.bearing_deg, "the pad")]);
    }
    return rows;
  }

  function drawSummary() {
    if (!summary) return;
    keyed($("summary-table").querySelector("tbody"), summaryRows(summary.data), (r) => r[0], (r) => {
      const tr = document.createElement("tr");
      tr.append(document.createElement("th"), document.createElement("td"));
      tr.firstChild.textContent = r[1];
      return tr;
    }, (tr, r) => setElText(tr.cells[1], r[2]));
  }

  async function loadSummary(url, title, report) {
    summaryShown = true; // what the crew asked for is not replaced by the replay's
    setText("summary-note", "estimating the flight…");
    $("summary").hidden = false;
    try {
      showSummary(await api(url), title, report);
      setText("summary-note", "");
    } catch (e) {
      setText("summary-note", String(e.message || e));
    }
  }

  let liveSummaryAsked = false;
  function liveSummaryAfterLanding() {
    const rec = stats.status && stats.status.recording;
    if (liveSummaryAsked || !stats.status || stats.status.mode !== "live" || !rec || !rec.flight_id) return;
    liveSummaryAsked = true;
    const base = `/api/flights/${encodeURIComponent(rec.flight_id)}`;
    loadSummary(`${base}/summary`, "this flight", `${base}/report.html`);
  }

  // For radio.js (the serial port list): the API call, the status poll, the sources' error line.
  window.apogeeUi = { api, pollStatus, showSourceError };

  // ------------------------------------------------------------------ start
  initPlots();
  initPrefs();
  initRecovery();
  initReplayControls();
  initTimeline();
  initForms();
  connect();
  pollStatus();
  loadFlights();
  setInterval(pollStatus, 2000);
  setInterval(loadFlights, 15000);
  requestAnimationFrame(frame);
})();
