// A zoomable, pannable view of the coronal image: mouse wheel or the +/− buttons zoom about the pointer (or the
// centre), dragging pans, "Fit" shows the whole image, and "Curves" shows or hides the measured curves. Keyboard:
// with the view focused, + and − zoom, the arrow keys pan, 0 fits.

import { h } from "./ui.js";

const MAX_ZOOM = 12; // × the fitted size
const STEP = 1.25;

/**
 * @param {object} options
 * @param {HTMLImageElement} options.img the image, already given its src (plain or annotated)
 * @param {(show: boolean) => void} [options.onCurves] called when "Curves" is toggled; none: no toggle
 * @param {boolean} [options.curvesShown]
 * @returns {{element: HTMLElement, stage: HTMLElement, fit: () => void}}
 */
export function coronalViewer({ img, onCurves, curvesShown = true }) {
  const stage = h("div", { class: "coronal-stage" }, img);
  const viewport = h("div", {
    class: "coronal-viewport",
    tabindex: "0",
    role: "group",
    "aria-label": "Coronal image: drag to pan, wheel or + and − to zoom, 0 to fit",
  }, stage);
  let k = 1, x = 0, y = 0, fitK = 1;

  function apply() {
    stage.style.transform = `translate(${x}px, ${y}px) scale(${k})`;
    zoomText.textContent = `${Math.round((100 * k) / fitK)} %`;
  }
  function clamp() {
    const w = img.naturalWidth * k, hgt = img.naturalHeight * k;
    const vw = viewport.clientWidth, vh = viewport.clientHeight;
    x = w <= vw ? (vw - w) / 2 : Math.min(0, Math.max(vw - w, x));
    y = hgt <= vh ? (vh - hgt) / 2 : Math.min(0, Math.max(vh - hgt, y));
  }
  function fit() {
    if (!img.naturalWidth) return;
    fitK = Math.min(viewport.clientWidth / img.naturalWidth, viewport.clientHeight / img.naturalHeight);
    k = fitK;
    clamp();
    apply();
  }
  /** Zoom by `factor` keeping the image point under (px, py) (viewport pixels) where it is. */
  function zoom(factor, px = viewport.clientWidth / 2, py = viewport.clientHeight / 2) {
    const next = Math.min(fitK * MAX_ZOOM, Math.max(fitK, k * factor));
    x = px - ((px - x) * next) / k;
    y = py - ((py - y) * next) / k;
    k = next;
    clamp();
    apply();
  }
  function pan(dx, dy) {
    x += dx;
    y += dy;
    clamp();
    apply();
  }

  viewport.addEventListener("wheel", (event) => {
    event.preventDefault();
    const r = viewport.getBoundingClientRect();
    zoom(event.deltaY < 0 ? STEP : 1 / STEP, event.clientX - r.left, event.clientY - r.top);
  }, { passive: false });
  let drag = null;
  viewport.addEventListener("pointerdown", (event) => {
    drag = { x: event.clientX, y: event.clientY };
    viewport.setPointerCapture(event.pointerId);
    viewport.classList.add("dragging");
  });
  viewport.addEventListener("pointermove", (event) => {
    if (!drag) return;
    pan(event.clientX - drag.x, event.clientY - drag.y);
    drag = { x: event.clientX, y: event.clientY };
  });
  const endDrag = () => {
    drag = null;
    viewport.classList.remove("dragging");
  };
  viewport.addEventListener("pointerup", endDrag);
  viewport.addEventListener("pointercancel", endDrag);
  viewport.addEventListener("dblclick", () => zoom(STEP * STEP));
  viewport.addEventListener("keydown", (event) => {
    const moves = { ArrowLeft: [40, 0], ArrowRight: [-40, 0], ArrowUp: [0, 40], ArrowDown: [0, -40] };
    if (event.key === "+" || event.key === "=") zoom(STEP);
    else if (event.key === "-") zoom(1 / STEP);
    else if (event.key === "0") fit();
    else if (moves[event.key]) pan(...moves[event.key]);
    else return;
    event.preventDefault();
  });

  const zoomText = h("output", { class: "zoom-level", id: "coronal-zoom", "aria-live": "polite" }, "100 %");
  const curves = onCurves
    ? h("label", { class: "inline-check" },
      h("input", { type: "checkbox", id: "coronal-curves", checked: curvesShown, onchange: (e) => onCurves(e.target.checked) }),
      "Curves")
    : null;
  const tools = h("div", { class: "viewer-tools", role: "toolbar", "aria-label": "Coronal image view" },
    h("button", { type: "button", id: "coronal-zoom-in", "aria-label": "Zoom in", onclick: () => zoom(STEP) }, "+"),
    h("button", { type: "button", id: "coronal-zoom-out", "aria-label": "Zoom out", onclick: () => zoom(1 / STEP) }, "−"),
    h("button", { type: "button", id: "coronal-fit", onclick: fit }, "Fit"),
    zoomText,
    curves);
  if (img.complete && img.naturalWidth) requestAnimationFrame(fit);
  else img.addEventListener("load", fit, { once: true });
  new ResizeObserver(() => fit()).observe(viewport);
  return { element: h("div", { class: "coronal-viewer" }, tools, viewport), stage, fit };
}
