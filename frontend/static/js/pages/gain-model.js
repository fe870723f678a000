// A gain model: its fit (Fig. 9 of the paper: the aligned demonstrations, the GMR mean with its ±2σ band, and
// the stiffness profile it yields), its statistics, and approval by a second technician or admin (not the one who
// fitted it), who confirms it explicitly; the server also refuses a model that would exceed the speed cap.

import { get, post, session } from "../api.js";
import { lineChart } from "../charts.js";
import { announce, clearErrors, fmt, fmtDateTime, h, pageTitle, showApiError, stateBadge } from "../ui.js";

const AXES = ["x", "y", "z"];

export function positionSeries(doc, axis) {
  const t = doc.schedule.time_s;
  const demos = doc.demonstrations.aligned.position.map((demo) => demo.map((p) => 1e3 * p[axis]));
  const mean = doc.gmr.position.mean.map((p) => 1e3 * p[axis]);
  const sd = doc.gmr.position.covariance.map((c) => 1e3 * Math.sqrt(Math.max(c[axis][axis], 0)));
  return { t, demos, mean, upper: mean.map((m, i) => m + 2 * sd[i]), lower: mean.map((m, i) => m - 2 * sd[i]) };
}

export async function render(main, [id]) {
  const plots = [];
  let model = await get(`/gain-models/${id}`);
  const role = session.load().role;
  const canApprove = model.state === "ready" && !model.approved && role !== "clinician";
  const confirm = h("input", { type: "checkbox", id: "approve-confirm", name: "confirm" });
  const approve = h("button", { type: "submit", class: "primary", id: "approve", disabled: true }, "Approve for scans");
  const approveForm = h("form", { id: "approve-form", hidden: !canApprove },
    h("div", {}, confirm, h("label", { for: "approve-confirm" }, "I have reviewed this fit and did not fit it myself")),
    approve,
    h("p", { class: "form-error", role: "alert" }));
  const approval = h("dd", { id: "approval" }, model.approved ? `approved ${fmtDateTime(model.approved_at)}` : "not approved");
  confirm.addEventListener("change", () => { approve.disabled = !confirm.checked; });
  approveForm.addEventListener("submit", async (event) => {
    event.preventDefault();
    clearErrors(approveForm);
    try {
      model = await post(`/gain-models/${id}/approve`, { confirm: confirm.checked });
    } catch (error) {
      showApiError(approveForm, error);  // 409: the fitter; 422: unconfirmed, or over the speed cap (with the figures)
      return;
    }
    approval.textContent = `approved ${fmtDateTime(model.approved_at)}`;
    approveForm.hidden = true;
    announce(`${model.name} approved: it can now be chosen for scans`);
  });
  main.append(
    h("p", { class: "crumbs" }, h("a", { href: "/demonstrations" }, "Demonstrations")),
    pageTitle(`Gain model: ${model.name}`),
    h("dl", { class: "facts card" },
      h("dt", {}, "State"), h("dd", {}, stateBadge(model.state), model.error ? ` — ${model.error}` : ""),
      h("dt", {}, "From"), h("dd", {}, model.session_id ? h("a", { href: `/demonstrations/${model.session_id}` }, `session #${model.session_id}`) : "—", `, ${model.demonstration_ids.length} demonstration(s), ${model.components} GMM components`),
      h("dt", {}, "Fit time"), h("dd", {}, fmt(model.statistics.fit_time_s, 2, "s")),
      h("dt", {}, "Approval"), approval),
    approveForm,
  );
  if (model.state !== "ready") return;

  const doc = await get(`/gain-models/${id}/gains`);
  const axisSelect = h("select", { id: "axis" }, AXES.map((a, i) => h("option", { value: i }, `${a} (world)`)));
  const demoBox = h("div", { class: "chart", id: "fit-chart" });
  const stiffBox = h("div", { class: "chart", id: "stiffness-chart" });
  main.append(
    h("section", { "aria-labelledby": "fitplot-h" },
      h("h2", { id: "fitplot-h" }, "Demonstrations and the learned model"),
      h("p", {}, h("label", { for: "axis" }, "Position axis "), axisSelect),
      demoBox,
      stiffBox,
      h("p", { class: "help" }, `Stiffness mapped into the safe range ${fmt(doc.ranges.K_u_P_n_per_m[0], 0)}–${fmt(doc.ranges.K_u_P_n_per_m[1], 0)} N/m (${doc.ranges.mapping}).`)),
  );
  let fitPlot = null;
  function drawFit() {
    if (fitPlot) fitPlot.destroy();
    const axis = Number(axisSelect.value);
    const s = positionSeries(doc, axis);
    const n = s.demos.length;
    fitPlot = lineChart(demoBox, {
      title: `Position ${AXES[axis]}: ${n} aligned demonstrations, GMR mean and ±2σ`,
      x: { label: "time [s]" },
      yLabel: `${AXES[axis]} [mm]`,
      series: [
        ...s.demos.map((_, i) => ({ label: `demonstration ${i + 1}`, color: "#8a8a8a", width: 1 })),
        { label: "GMR mean", color: "#0b4f8a", width: 2.5 },
        { label: "+2σ", color: "#0b4f8a", width: 1, dash: [4, 4] },
        { label: "−2σ", color: "#0b4f8a", width: 1, dash: [4, 4] },
      ],
      bands: [{ series: [n + 2, n + 3], fill: "rgba(11, 79, 138, 0.15)" }],
      height: 260,
    });
    fitPlot.setData([s.t, ...s.demos, s.mean, s.upper, s.lower]);
    plots[0] = fitPlot;
  }
  axisSelect.addEventListener("change", drawFit);
  drawFit();
  const K = doc.schedule.K_u_P;
  const stiff = lineChart(stiffBox, {
    title: "Translational stiffness profile K_u,P (diagonal)",
    x: { label: "time [s]" },
    yLabel: "stiffness [N/m]",
    series: AXES.map((a) => ({ label: `K ${a}${a}` })),
    height: 220,
  });
  stiff.setData([doc.schedule.time_s, ...AXES.map((_, i) => K.map((k) => k[i][i]))]);
  plots[1] = stiff;
  return () => plots.forEach((p) => p && p.destroy());
}
