// Connecting the radio: the serial ports the station found (GET /api/serial/ports, with their USB
// names; SiK/RFD900-style radios marked and listed first), a baud rate, one click to connect
// (POST /api/sources {"conn": "DEVICE,BAUD"}). Shown on a live station only; the list is asked
// for again every 5 s (a radio plugged in shows up) and its options are updated in place.
"use strict";

(function () {
  const $ = (id) => document.getElementById(id);
  const ui = window.apogeeUi;
  const stats = window.apogee;
  const REFRESH_MS = 5000;
  let ports = [];
  let baudChosen = false; // the crew picked a rate: a new port list does not reset it

  function optionsInPlace(select, items, key, text) {
    const old = new Map([...select.options].map((o) => [o.value, o]));
    items.forEach((item, i) => {
      let o = old.get(key(item));
      if (!o) { o = document.createElement("option"); o.value = key(item); }
      old.delete(key(item));
      if (o.textContent !== text(item)) o.textContent = text(item);
      if (select.options[i] !== o) select.insertBefore(o, select.options[i] || null);
    });
    for (const o of old.values()) o.remove();
  }

  function connectedDevices() {
    const sources = (stats.status && stats.status.sources) || [];
    return new Set(sources.filter((s) => s.kind === "serial").map((s) => String(s.conn).split(",")[0].replace(/^serial:/, "")));
  }

  function portText(p, connected) {
    const mark = p.kind === "radio" ? "★ " : "";
    return `${mark}${p.device} — ${p.label}${connected.has(p.device) ? " (connected)" : ""}`;
  }

  function draw(answer) {
    ports = answer.ports || [];
    stats.radioPorts = ports;
    const connected = connectedDevices();
    const select = $("radio-port");
    const had = select.value;
    optionsInPlace(select, ports, (p) => p.device, (p) => portText(p, connected));
    if (!ports.some((p) => p.device === had) && ports.length) select.value = ports[0].device; // the likeliest radio
    const bauds = answer.baud_rates || [];
    const baud = $("radio-baud");
    optionsInPlace(baud, bauds, (b) => String(b), (b) => String(b));
    if (!baudChosen) baud.value = String(portBaud() || answer.default_baud || 57600);
    $("radio-connect").disabled = ports.length === 0;
    const note = $("radio-note");
    note.hidden = ports.length > 0;
    note.textContent = ports.length ? "" : "no serial port found: plug the radio in (it is listed within 5 s), or type a connection below";
  }

  function portBaud() {
    const p = ports.find((x) => x.device === $("radio-port").value);
    return p ? p.baud : null;
  }

  async function refresh() {
    const live = stats.status && stats.status.mode === "live";
    $("radio-form").hidden = !live;
    if (!live) { $("radio-note").hidden = true; return; }
    try {
      draw(await ui.api("/api/serial/ports"));
    } catch (e) {
      const note = $("radio-note");
      note.hidden = false;
      note.textContent = String(e.message || e);
    }
  }

  $("radio-port").addEventListener("change", () => { if (!baudChosen) $("radio-baud").value = String(portBaud() || 57600); });
  $("radio-baud").addEventListener("change", () => { baudChosen = true; });
  $("radio-refresh").addEventListener("click", refresh);
  $("radio-form").addEventListener("submit", async (e) => {
    e.preventDefault();
    const device = $("radio-port").value;
    if (!device) return;
    const conn = `${device},${$("radio-baud").value}`;
    try {
      await ui.api("/api/sources", { conn });
      ui.showSourceError(null);
    } catch (err) {
      ui.showSourceError(err);
    }
    await ui.pollStatus();
    refresh();
  });

  // The first status tells the mode: ask for the ports as soon as it is there, then every 5 s.
  const first = setInterval(() => { if (stats.status) { clearInterval(first); refresh(); } }, 100);
  setInterval(refresh, REFRESH_MS);
})();
