// Live telemetry over the scan's WebSocket, decoupled from drawing: messages land in a bounded queue (oldest
// dropped first when the page can't keep up), and the page drains it once per animation frame.

import { ticketedWsUrl } from "./api.js";

export const MAX_PENDING = 600; // ~6 s at 100 Hz; beyond this the oldest samples are dropped

/** @typedef {(message: any) => void} Handler */

export class TelemetryClient {
  /**
   * @param {number | string} scanId
   * @param {{onEnd?: Handler, onState?: Handler, onSafety?: Handler, onFrame?: Handler}} [handlers]
   */
  constructor(scanId, { onEnd = () => {}, onState = () => {}, onSafety = () => {}, onFrame = () => {} } = {}) {
    this.scanId = scanId;
    this.pending = [];
    this.handlers = { onEnd, onState, onSafety, onFrame };
    this.stats = { received: 0, droppedClient: 0, droppedServer: 0, frames: 0, firstAt: null, lastAt: null };
    this.ended = false;
    this.closed = false;
    this.connect();
  }

  async connect() {
    let url;
    try {
      url = await ticketedWsUrl(`/api/v1/scans/${this.scanId}/telemetry`); // a new single-use ticket each time
    } catch (_) {
      if (!this.closed) setTimeout(() => !this.closed && this.connect(), 1000);
      return;
    }
    if (this.closed) return;
    this.ws = new WebSocket(url);
    this.ws.onmessage = (event) => this.receive(JSON.parse(event.data));
    this.ws.onclose = (event) => {
      if (this.closed || this.ended) return;
      if (event.code >= 4400) {
        this.handlers.onEnd({ state: "unavailable", reason: `live view refused (code ${event.code}); sign in again` });
        return;
      }
      setTimeout(() => !this.closed && this.connect(), 1000); // the backend restarted or the network blinked
    };
  }

  receive(message) {
    const now = performance.now();
    switch (message.type) {
      case "telemetry":
        this.stats.received += 1;
        this.stats.firstAt ??= now;
        this.stats.lastAt = now;
        this.stats.lastTimeS = message.time_s;
        this.stats.droppedServer = message.dropped || 0;
        this.pending.push(message);
        if (this.pending.length > MAX_PENDING) {
          const excess = this.pending.length - MAX_PENDING;
          this.pending.splice(0, excess);
          this.stats.droppedClient += excess;
        }
        break;
      case "frame":
        this.stats.frames += 1;
        this.latestFrame = message; // only the newest frame is ever drawn
        this.handlers.onFrame(message);
        break;
      case "state":
        this.handlers.onState(message.state);
        break;
      case "safety":
        this.handlers.onSafety(message);
        break;
      case "end":
        this.ended = true;
        this.handlers.onEnd(message);
        break;
      default:
        break;
    }
  }

  /** Everything received since the last call, oldest first. */
  drain() {
    const out = this.pending;
    this.pending = [];
    return out;
  }

  close() {
    this.closed = true;
    if (this.ws) this.ws.close();
  }
}

/** Fixed-length columns for a scrolling chart: append, then trim to the last `windowS` seconds. */
export class Window {
  constructor(columns, windowS = 20) {
    this.windowS = windowS;
    this.data = Array.from({ length: columns }, () => []);
  }

  push(row) {
    row.forEach((v, i) => this.data[i].push(v ?? null));
  }

  trim() {
    const t = this.data[0];
    if (!t.length) return;
    const from = t[t.length - 1] - this.windowS;
    let cut = 0;
    while (cut < t.length && t[cut] < from) cut += 1;
    if (cut) for (const column of this.data) column.splice(0, cut);
  }
}

/** What the two lateral curves are (shown under the live and the result plots). */
export const LATERAL_NOTE =
  "Detected (left axis): where the spinous process is in the image, in mm from the image centre; 0 means the probe " +
  "is centred on it. Reference (right axis): where the controller steers the probe across the back, in mm from the " +
  "patient's midline at L5 (patient x). Different origins, so separate axes: the reference moves so that the " +
  "detected offset stays near 0.";
