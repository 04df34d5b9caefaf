"""The browser side of Apogee: the viser 3D scene (:mod:`web.scene`) and the dashboard page (``static/``).

The dashboard is a FastAPI-served page (``static/index.html``) with viser's own client in an
iframe at ``http://<page host>:<viser_port>/`` (the port from ``GET /api/status``), not a
same-origin relay of viser's websocket and not viser's GUI alone. Why:

* viser's client must match the server's version exactly; the iframe loads the client that
  the running viser server ships, so the two can never disagree. A relay would have to serve
  that client and proxy its websocket frame by frame through the main process — the process
  that also ingests telemetry — adding a copy and a hop to every 3D frame for no gain.
* viser's own GUI is a side panel of widgets: fine for the camera mode, rocket size and layer
  toggles (they live there, per client), but not for a phone-sized dashboard with plots,
  an event timeline, replay controls, sources and the flight library. The page does those
  with plain HTML/CSS grid and uPlot, fed by ``/ws/telemetry``.
* The cost: the browser must reach a second port (viser's). On a field laptop both ports are
  served from the same host, and the page uses its own host name for the iframe, so a phone
  that reaches the page reaches the 3D view too; if only the page's port is forwarded, the
  dashboard still works, without the 3D panel.

See ``web/README.md`` for the page's structure and the tests that drive it in Chromium.
"""
