// The embedded 3D scene (viser, in an iframe) and what this browser can afford to draw.
//
// Where WebGL runs in software (no GPU: SwiftShader, llvmpipe), a full-rate 3D scene takes most of a core and the
// force plots drop from 20+ Hz to a few. There the scene starts at LOW_FPS frames per second (the scene page
// throttles its own animation frames, see /static/js/scene-rate.js) and says why; a person can switch it to full
// rate or hide it. A hidden scene costs nothing: its connection is closed.

import { sceneSrc } from "./api.js";
import { h } from "./ui.js";

export const SCENE_KEY = "sonospine.scene"; // "hidden" | "low" | "full": the person's choice, per browser
export const LOW_FPS = 4;

/** @returns {{available: boolean, software: boolean, renderer: string}} */
export function webglRenderer() {
  const canvas = document.createElement("canvas");
  /** @type {WebGLRenderingContext | null} */
  const gl = /** @type {any} */ (canvas.getContext("webgl2") || canvas.getContext("webgl"));
  if (!gl) return { available: false, software: true, renderer: "no WebGL" };
  const info = gl.getExtension("WEBGL_debug_renderer_info");
  const renderer = String(info ? gl.getParameter(info.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER));
  const known = renderer.match(/swiftshader|llvmpipe|softpipe|microsoft basic render/i);
  const software = Boolean(known) || /software|mesa offscreen/i.test(renderer);
  const lose = gl.getExtension("WEBGL_lose_context");
  if (lose) lose.loseContext();
  return { available: true, software, renderer: known ? known[0] : renderer.slice(0, 60) };
}


/**
 * The scene card: the iframe, its mode, and the reason for it.
 * @param {{id?: string, title: string, heading?: string, className?: string}} options
 */
export function sceneCard({ id = "scene", title, heading = "3D scene", className = "" }) {
  const gpu = webglRenderer();
  const stored = localStorage.getItem(SCENE_KEY);
  /** @type {"hidden" | "low" | "full"} */
  let mode = stored === "hidden" || stored === "low" || stored === "full" ? stored : gpu.software ? "low" : "full";
  const frame = h("iframe", { id, title, class: className });
  const note = h("p", { id: `${id}-note`, class: "help scene-note" });
  const toggle = h("button", { type: "button", class: "link", id: `${id}-toggle`, "aria-controls": id });
  const rate = h("button", { type: "button", class: "link", id: `${id}-rate`, "aria-controls": id });

  function apply() {
    frame.hidden = mode === "hidden";
    if (mode === "hidden") frame.removeAttribute("src");
    else sceneSrc(mode === "low" ? LOW_FPS : 0).then((src) => (frame.src = src)); // a new single-use ticket
    toggle.textContent = mode === "hidden" ? "Show 3D scene" : "Hide 3D scene";
    rate.hidden = mode === "hidden";
    rate.textContent = mode === "low" ? "Full frame rate" : "Low frame rate";
    const why = gpu.software ? `this browser draws 3D in software (${gpu.renderer})` : "";
    note.textContent =
      mode === "low" ? `3D scene at ${LOW_FPS} frames/s${why ? `: ${why}` : ""}, so that it never slows the force and lateral plots.`
      : mode === "hidden" ? `3D scene hidden${why ? ` (${why})` : ""}; the plots and the ultrasound frame are unaffected.`
      : gpu.software ? `3D scene at full rate although ${why}: the plots may slow down.` : "";
    frame.dataset.mode = mode;
  }
  function choose(next) {
    mode = next;
    localStorage.setItem(SCENE_KEY, mode);
    apply();
  }
  toggle.addEventListener("click", () => choose(mode === "hidden" ? (gpu.software ? "low" : "full") : "hidden"));
  rate.addEventListener("click", () => choose(mode === "low" ? "full" : "low"));
  apply();
  const element = h("section", { "aria-labelledby": `${id}-h`, class: "card scene-card" },
    h("div", { class: "card-head" }, h("h2", { id: `${id}-h` }, heading), h("div", { class: "actions" }, rate, toggle)),
    note, frame);
  return { element, frame, gpu, get mode() { return mode; } };
}
