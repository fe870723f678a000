// Loaded first by the 3D scene's page (/scene/): with ?fps=N in its address, the page's animation frames — and so
// its WebGL drawing — run at most N times a second. Where WebGL runs in software this keeps the console's own
// plots at their rate (see scene-embed.js). Without the parameter nothing changes.
(() => {
  const fps = Number(new URLSearchParams(location.search).get("fps"));
  if (!(fps > 0)) return;
  const native = window.requestAnimationFrame.bind(window);
  const period = 1000 / fps;
  /** @type {Map<number, FrameRequestCallback>} */
  let waiting = new Map();
  let nextId = 1;
  let last = 0;
  let scheduled = false;
  function flush(time) {
    scheduled = false;
    last = time;
    const run = waiting;
    waiting = new Map();
    for (const callback of run.values()) callback(time);
  }
  window.requestAnimationFrame = (callback) => {
    const id = nextId++;
    waiting.set(id, callback);
    if (!scheduled) {
      scheduled = true;
      setTimeout(() => native(flush), Math.max(0, last + period - performance.now()));
    }
    return id;
  };
  window.cancelAnimationFrame = (id) => {
    waiting.delete(id);
  };
})();
