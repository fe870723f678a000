// uPlot wrappers: sized to their container, labelled for screen readers, cheap to update with setData.

const COLORS = ["#0b4f8a", "#b3261e", "#1b7f3b", "#7a4b00", "#5b3fa0"];

/**
 * A line chart in `container`. `series`: [{label, color?, dash?, width?, points?}], first is x.
 * `x`: {time: bool, label}. Returns the uPlot instance (call .setData([...columns])).
 * @param {HTMLElement} container
 * @param {{title: string, x?: {time?: boolean, label?: string, range?: any}, yLabel?: string, y2Label?: string | null,
 *   y2Range?: any, series: Array<Record<string, any>>, height?: number, yRange?: any, bands?: any[], zoom?: boolean,
 *   live?: boolean}} options
 */
export function lineChart(
  container,
  { title, x = {}, yLabel = "", y2Label = null, y2Range = null, series, height = 220, yRange = null, bands = [], zoom = false, live = false },
) {
  /** @type {Record<string, any>} */
  const scales = { x: { time: !!x.time, ...(x.range ? { range: x.range } : {}) }, y: yRange ? { range: yRange } : {} };
  /** @type {Array<Record<string, any>>} */
  const axes = [
    { label: x.label || "", stroke: "#222", grid: { stroke: "#e3e3e3" } },
    { label: yLabel, stroke: "#222", grid: { stroke: "#e3e3e3" } },
  ];
  if (y2Label) {
    // A second quantity with its own unit or origin: its own scale and an axis on the right.
    scales.y2 = y2Range ? { range: y2Range } : {};
    axes.push({ label: y2Label, scale: "y2", side: 1, stroke: "#1b7f3b", grid: { show: false } });
  }
  const opts = {
    title,
    width: Math.max(container.clientWidth, 280),
    height,
    scales,
    axes,
    series: [
      { label: x.label || "x" },
      ...series.map((s, i) => ({
        label: s.label,
        scale: s.scale || "y",
        stroke: s.color || COLORS[i % COLORS.length],
        width: s.width || 2,
        dash: s.dash,
        fill: s.fill,
        points: s.points || { show: false },
        spanGaps: s.spanGaps ?? false,
      })),
    ],
    bands,
    // Interactive charts: the legend follows the cursor, and dragging across the plot zooms in (double-click: out).
    legend: { live },
    cursor: { drag: { x: zoom, y: false } },
  };
  const plot = new uPlot(opts, [[], ...series.map(() => [])], container);
  plot.root.setAttribute("role", "img");
  plot.root.setAttribute("aria-label", title);
  const observer = new ResizeObserver(() => {
    const width = Math.max(container.clientWidth, 280);
    if (Math.abs(width - plot.width) > 2) plot.setSize({ width, height });
  });
  observer.observe(container);
  const destroy = plot.destroy.bind(plot);
  plot.destroy = () => {
    observer.disconnect();
    destroy();
  };
  return plot;
}
