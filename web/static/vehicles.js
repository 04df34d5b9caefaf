// The vehicle list: every vehicle that sends IMU, each estimated on its own (a two-stage flight's
// booster and sustainer). The primary — the first heard — is the dashboard's; the others' frames
// carry `vehicle` (server/README.md) and come here from app.js. Their rockets are in the 3D view,
// each in its own colour with its name. Loaded before app.js; it starts once the page is parsed
// (every script run), using app.js's counters object `window.apogee`.
"use strict";

(function () {
  const $ = (id) => document.getElementById(id);
  let stats = {};
  const COLORS = ["#eb5014", "#00a096", "#28aa28", "#c8aa00"]; // web/scene.py: ROCKET_COLOR, COMPANION_COLORS
  const frames = new Map(); // "2/1" → the newest state frame of that vehicle
  const events = new Map(); // "2/1" → its events
  let rows = []; // /api/status vehicles[]
  let limit = null;
  let dirty = false;

  const keyOf = (v) => `${v.system_id}/${v.component_id}`;
  const fmt = (x, digits) => (x === null || x === undefined || !Number.isFinite(x) ? "–" : x.toFixed(digits));

  function length(x) {
    const u = stats.units;
    return u ? `${fmt(u.inUnit("length", x), 0)} ${u.unitName("length")}` : `${fmt(x, 0)} m`;
  }

  function frame(m) {
    if (!stats.vehicles) return; // (not started: the page is still being parsed)
    const key = keyOf(m.vehicle);
    if (m.type === "state") {
      frames.set(key, m);
      stats.vehicles.frames++;
    } else if (m.type === "events") events.set(key, m.events || {});
    dirty = true;
  }

  function status(s) {
    if (!stats.vehicles) return;
    rows = Array.isArray(s.vehicles) ? s.vehicles : [];
    limit = s.vehicle_limit || null;
    stats.vehicles.rows = rows;
    dirty = true;
  }

  // One line of facts per vehicle: its phase, altitude, top, apogee — from its newest frame
  // (the primary's: the dashboard's), else from the status row.
  function facts(row, stateFrame, ev) {
    const own = stateFrame && stateFrame.input_check && stateFrame.input_check.usable === false;
    const parts = [];
    if (stateFrame && own) {
      const v = stateFrame.vehicle_own || {};
      parts.push("own estimate", `alt ${length(v.relative_alt_m)}`);
    } else if (stateFrame) {
      parts.push(stateFrame.phase, `alt ${length(stateFrame.altitude_m)}`, `max ${length(stateFrame.max_altitude_m)}`);
    } else if (row.phase) parts.push(row.phase, `alt ${length(row.altitude_m)}`);
    else parts.push(row.samples ? "estimator starting…" : "waiting for IMU");
    const e = ev || row.events || {};
    if (!own && Number.isFinite(e.apogee_m)) parts.push(`apogee ${length(e.apogee_m)}`);
    return parts.join(" · ");
  }

  const keyed = (...args) => stats.keyed(...args); // app.js's: elements kept between messages
  const setText = (el, text) => stats.setElText(el, text);

  function draw() {
    if (!dirty) return;
    dirty = false;
    const card = $("vehicles");
    const refused = limit && limit.message;
    const show = rows.length > 1 || !!refused;
    if (card.hidden === show) card.hidden = !show;
    stats.vehicles.list = [];
    keyed($("vehicle-list"), rows, keyOf, (row) => {
      const li = document.createElement("li");
      const swatch = document.createElement("span");
      swatch.className = "swatch";
      const name = document.createElement("span");
      name.className = "v-name";
      const line = document.createElement("span");
      line.className = "v-facts";
      const warn = document.createElement("span");
      warn.className = "v-warn";
      li.append(swatch, name, line, warn);
      return li;
    }, (li, row) => {
      const key = keyOf(row);
      const index = rows.indexOf(row);
      const stateFrame = row.primary ? stats.lastState : frames.get(key);
      li.dataset.primary = row.primary ? "true" : "false";
      li.firstChild.style.background = COLORS[index % COLORS.length];
      setText(li.children[1], `vehicle ${key}${row.primary ? " (primary: the dashboard's)" : ""}`);
      const text = facts(row, stateFrame, row.primary ? stats.events : events.get(key));
      setText(li.children[2], text);
      const check = (stateFrame && stateFrame.input_check) || row.input_check;
      const warning = check && check.usable === false ? check.reasons.map((r) => r.text).join("; ") : "";
      setText(li.children[3], warning);
      li.children[3].hidden = !warning;
      stats.vehicles.list.push({ key, primary: !!row.primary, text, warning });
    });
    const p = $("vehicle-limit");
    if (p.hidden === !!refused) p.hidden = !refused;
    if (refused) setText(p, refused);
  }

  function start() {
    stats = window.apogee;
    stats.vehicles = { rows, frames: 0, list: [] };
    setInterval(() => { dirty = true; draw(); }, 500); // the primary's numbers move without a message here
  }
  document.addEventListener("DOMContentLoaded", start);
  window.apogeeVehicles = { frame, status };
})();
