// The scan region, marked on a depth image of the table: "Take depth image" renders one (POST
// /robots/{id}/depth-snapshots), the first click sets the start (the lower vertebra, default L5), the second the end
// (the upper, default T1); a third click starts again. The backend deprojects the clicks onto the back when the
// scan is created and refuses marks it can't use (the message names the mark). Without marks the simulated
// technician marks the region, as before.

import { imageUrl, post } from "./api.js";
import { h } from "./ui.js";

// The levels a scoliosis scan may start or end at, cranial first (the backend checks the order).
const LEVELS = ["C7", ...Array.from({ length: 12 }, (_, i) => `T${i + 1}`), ...Array.from({ length: 5 }, (_, i) => `L${i + 1}`), "S1"];
const MARK_COLOURS = { start: "#00e0ff", end: "#7cff4f" }; // cyan and green: visible on the warm depth colours

/**
 * @typedef {{snapshot_id: string, start_px: number[], end_px: number[], start_level: string, end_level: string}} RegionMarks
 * @param {() => number | null} robotId the robot chosen on the page (the snapshot is of its table)
 * @param {() => void} onChange called when the marks change (the page re-checks whether Start may be pressed)
 */
export function regionMarker(robotId, onChange) {
  /** @type {{id: string, width: number, height: number} | null} */
  let snapshot = null;
  /** @type {HTMLImageElement | null} */
  let image = null;
  /** @type {{start: number[] | null, end: number[] | null}} */
  const marks = { start: null, end: null };

  const levelSelect = (name, label, value) => {
    const id = `region-${name}`;
    const select = h("select", { id, name }, LEVELS.map((level) => h("option", { value: level }, level)));
    select.value = value;
    return { select, wrapper: h("div", { class: "field" }, h("label", { for: id }, label), select) };
  };
  const startLevel = levelSelect("start_level", "Start (lower vertebra)", "L5");
  const endLevel = levelSelect("end_level", "End (upper vertebra)", "T1");
  const canvas = /** @type {HTMLCanvasElement} */ (
    h("canvas", { id: "region-canvas", class: "depth-image", width: 640, height: 480, hidden: true, "aria-describedby": "region-state" })
  );
  canvas.setAttribute("aria-label", "Depth image of the patient: click the start, then the end of the scan");
  const take = h("button", { type: "button", id: "take-depth-image" }, "Take depth image");
  const clear = h("button", { type: "button", id: "clear-marks", disabled: true }, "Clear marks");
  const state = h("p", { id: "region-state", "aria-live": "polite" });
  const error = h("p", { class: "form-error", id: "region-error", role: "alert" });
  const element = h(
    "fieldset",
    { class: "region-marker", id: "scan-region" },
    h("legend", {}, "Scan region"),
    h("div", { class: "grid2" }, startLevel.wrapper, endLevel.wrapper),
    h("div", { class: "actions" }, take, clear),
    canvas,
    state,
    error,
  );

  function describe() {
    const [lo, hi] = [startLevel.select.value, endLevel.select.value];
    if (!marks.start) {
      state.textContent = "Not marked: the simulated technician marks L5–T1." + (snapshot ? ` To mark it yourself, click the start (${lo}) on the depth image, then the end (${hi}).` : "");
    } else if (!marks.end) {
      state.textContent = `Start (${lo}) marked at column ${marks.start[0]}, row ${marks.start[1]}: now click the end (${hi}).`;
    } else {
      state.textContent = `Marked: ${lo} at [${marks.start.join(", ")}] to ${hi} at [${marks.end.join(", ")}].`;
    }
    clear.disabled = !marks.start;
  }

  function draw() {
    const g = canvas.getContext("2d");
    if (!g || !image) return;
    g.drawImage(image, 0, 0, canvas.width, canvas.height);
    if (marks.start && marks.end) {
      g.strokeStyle = "#ffffff";
      g.lineWidth = 2;
      g.setLineDash([6, 4]);
      g.beginPath();
      g.moveTo(marks.start[0], marks.start[1]);
      g.lineTo(marks.end[0], marks.end[1]);
      g.stroke();
      g.setLineDash([]);
    }
    for (const which of /** @type {const} */ (["start", "end"])) {
      const p = marks[which];
      if (!p) continue;
      const label = which === "start" ? startLevel.select.value : endLevel.select.value;
      g.fillStyle = MARK_COLOURS[which];
      g.strokeStyle = "#000000";
      g.lineWidth = 2;
      g.beginPath();
      g.arc(p[0], p[1], 6, 0, 2 * Math.PI);
      g.fill();
      g.stroke();
      g.font = "bold 16px system-ui, sans-serif";
      g.lineWidth = 3;
      g.strokeText(label, p[0] + 10, p[1] + 5);
      g.fillText(label, p[0] + 10, p[1] + 5);
    }
  }

  function reset() {
    marks.start = marks.end = null;
    error.textContent = "";
    describe();
    draw();
    onChange();
  }

  /** Forget the image too (another robot was chosen: the image is of its table, not this one's). */
  function forget() {
    snapshot = image = null;
    canvas.hidden = true;
    reset();
  }

  take.addEventListener("click", async () => {
    const id = robotId();
    if (!id) return;
    take.disabled = true;
    error.textContent = "";
    state.textContent = "Taking the depth image…";
    try {
      const taken = await post(`/robots/${id}/depth-snapshots`);
      const url = await imageUrl(`/robots/${id}/depth-snapshots/${taken.id}.png`);
      const loaded = new Image();
      await new Promise((resolve, reject) => {
        loaded.onload = resolve;
        loaded.onerror = () => reject(new Error("the depth image could not be shown"));
        loaded.src = url;
      });
      snapshot = taken;
      image = loaded;
      canvas.width = taken.width;
      canvas.height = taken.height;
      canvas.hidden = false;
      reset();
    } catch (e) {
      error.textContent = e.message;
      describe();
    } finally {
      take.disabled = false;
    }
  });
  canvas.addEventListener("click", (event) => {
    if (!snapshot) return;
    const box = canvas.getBoundingClientRect();
    // The canvas may be drawn smaller than the image (narrow screens): clicks are in the image's pixels.
    const px = [
      Math.round(((event.clientX - box.left) * canvas.width) / box.width),
      Math.round(((event.clientY - box.top) * canvas.height) / box.height),
    ];
    if (!marks.start || marks.end) {
      marks.start = px;
      marks.end = null;
    } else {
      marks.end = px;
    }
    error.textContent = "";
    describe();
    draw();
    onChange();
  });
  for (const select of [startLevel.select, endLevel.select]) {
    select.addEventListener("change", () => {
      describe();
      draw();
    });
  }
  clear.addEventListener("click", reset);
  describe();

  return {
    element,
    forget,
    /** @returns {RegionMarks | null} the marks for ScanCreate.region_marks, or null (the simulated technician's) */
    value() {
      if (!snapshot || !marks.start || !marks.end) return null;
      return {
        snapshot_id: snapshot.id,
        start_px: marks.start,
        end_px: marks.end,
        start_level: startLevel.select.value,
        end_level: endLevel.select.value,
      };
    },
    /** Whether the marking is half done (a start without an end): the scan should not start on half a region. */
    incomplete() {
      return Boolean(marks.start && !marks.end);
    },
    /** @param {Error} e the API's refusal of the marks */
    showError(e) {
      error.textContent = e.message;
    },
  };
}
