// Plots on uPlot (web/vendor/uplot, MIT): drag to zoom, double-click to reset, cursor readout in
// the legend under the plot (never on the data), units on both axes, x in seconds or hertz (never
// dates), log axes that ignore empty bins, horizontal limit lines.
"use strict";

/* global uPlot */
const COLORS = ["#0b57d0", "#d2691e", "#1b7f3b", "#8e24aa", "#b3261e", "#00796b", "#5f6368"];

function plotWidth(container) {
  const main = document.querySelector("main");
  const w = (container?.clientWidth || main?.clientWidth || 1000) - 24;
  return Math.max(420, Math.min(1200, w));
}

// Values a log axis cannot show (<= 0, or empty bins far below the data) become gaps.
function forLog(y) {
  let peak = 0;
  for (const v of y) if (Number.isFinite(v) && v > peak) peak = v;
  const floor = peak * 1e-9;  // 9 decades below the peak: an empty bin, not data
  return y.map(v => (Number.isFinite(v) && v > floor ? v : null));
}

const clean = y => y.map(v => (Number.isFinite(v) ? v : null));

// Log axis: ticks, labels and grid lines at the decades only (1e-6, 1e-5, ...), readable labels.
const isDecade = v => Math.abs(Math.log10(v) - Math.round(Math.log10(v))) < 1e-9;
const decadeLabel = v => (v >= 1e-3 && v < 1e4 ? String(+v.toPrecision(1)) : v.toExponential(0).replace("e+", "e"));
// Many decades on a short plot: label (and grid) every 2nd or 3rd one so labels never overlap.
function decadeStep(u, splits) {
  const n = splits.filter(v => v != null && v > 0 && isDecade(v)).length;
  const room = Math.max(2, Math.floor((u.bbox?.height || 300) / devicePixelRatio / 26));
  return Math.max(1, Math.ceil(n / room));
}
const shownDecade = (v, step) => v != null && v > 0 && isDecade(v) && Math.round(Math.log10(v)) % step === 0;
const logAxis = {
  filter: (u, splits) => { const k = decadeStep(u, splits); return splits.map(v => (shownDecade(v, k) ? v : null)); },
  values: (u, splits) => { const k = decadeStep(u, splits); return splits.map(v => (shownDecade(v, k) ? decadeLabel(v) : "")); },
};

/**
 * linePlot({x, series: [{label, y, color, dash, width}], xLabel, yLabel, title, logX, logY,
 *           limits: [{value, label}], height, points, integerX})
 * All series share x. Returns a <figure> holding the chart.
 */
export function linePlot(o) {
  const fig = document.createElement("figure");
  fig.className = "plot";
  if (o.title) {
    const cap = document.createElement("figcaption");
    cap.textContent = o.title;
    fig.append(cap);
  }
  const holder = document.createElement("div");
  fig.append(holder);
  let x = o.x.map(Number);
  const ys = o.series.map(s => (o.logY ? forLog(s.y) : clean(s.y)));
  if (o.logX) {
    const keep = x.map(v => v > 0);
    x = x.filter((_, i) => keep[i]);
    for (let k = 0; k < ys.length; k++) ys[k] = ys[k].filter((_, i) => keep[i]);
  }
  const hasData = ys.some(y => y.some(v => v != null));
  if (!x.length || !hasData) {
    const p = document.createElement("p");
    p.className = "muted";
    p.textContent = o.emptyText || "no data to plot";
    fig.append(p);
    return fig;
  }
  const series = [{label: o.xLabel || "x", value: (u, v) => (v == null ? "–" : (+v.toPrecision(6)).toString())}];
  o.series.forEach((s, i) => series.push({
    label: s.label, stroke: s.color || COLORS[i % COLORS.length], width: s.width ?? (o.widen ? 1 + 1.2 * (o.series.length - 1 - i) : 1.25),
    dash: s.dash, spanGaps: false, points: {show: o.points ?? false, size: 5},
    value: (u, v) => (v == null ? "–" : (+v.toPrecision(5)).toString()),
  }));
  const data = [x, ...ys];
  for (const [k, lim] of (o.limits || []).entries()) {
    series.push({label: lim.label, stroke: lim.color || "#b3261e", width: 1, dash: [6, 4], points: {show: false},
      value: () => String(+lim.value.toPrecision(4))});
    data.push(x.map(() => lim.value));
    void k;
  }
  const opts = {
    width: plotWidth(o.container),
    height: o.height || 240,
    scales: {
      x: {time: false, distr: o.logX ? 3 : 1},
      y: {distr: o.logY ? 3 : 1, ...(o.yRange ? {range: o.yRange} : {})},
    },
    axes: [
      {label: o.xLabel, labelSize: 18, stroke: "#444", grid: {stroke: "#e3e7ec"},
        ...(o.integerX ? {incrs: [1, 2, 5, 10, 20, 50, 100]} : {})},  // e.g. iteration counts: no 0.5 ticks
      {label: o.yLabel, labelSize: 18, size: 70, space: 22, stroke: "#444",  // 3+ labels on short plots
        grid: {stroke: "#e3e7ec", ...(o.logY ? {filter: logAxis.filter} : {})},
        ...(o.logY ? {...logAxis, ticks: {filter: logAxis.filter}} : {})},
    ],
    series,
    legend: {show: true, live: true},
    ...(o.band ? {bands: [{series: o.band, fill: "rgba(11, 87, 208, 0.18)"}]} : {}),
    cursor: {drag: {x: true, y: false}},
  };
  const chart = new uPlot(opts, data, holder);
  fig.chart = chart;
  const hint = document.createElement("small");
  hint.className = "hint";
  hint.textContent = "drag to zoom · double-click to reset";
  fig.append(hint);
  return fig;
}

// Series with different x (e.g. min/max envelope) are given on one x by the caller; this helper
// makes an envelope plot of a decimated channel window.
export const prettyUnit = u => (u || "").replace("^2", "²").replace("^3", "³");

export function envelopePlot(s, {title, yLabel, height}) {
  const same = s.min.every((v, i) => v === s.max[i]);
  const series = same ? [{label: s.name, y: s.value}] : [
    {label: "max", y: s.max, color: "#0b57d0"}, {label: "min", y: s.min, color: "#6c9be8"}];
  return linePlot({x: s.t, series, xLabel: "t [s]", yLabel, title, height: height || 200, band: same ? null : [1, 2]});
}
