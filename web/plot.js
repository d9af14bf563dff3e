// Minimal canvas line plots with labelled, unit-carrying axes (no external libraries).
"use strict";

function niceTicks(lo, hi, n) {
  if (!(hi > lo)) { hi = lo + 1; }
  const raw = (hi - lo) / n, mag = Math.pow(10, Math.floor(Math.log10(raw)));
  const step = [1, 2, 5, 10].map(m => m * mag).find(s => s >= raw);
  const ticks = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + 1e-12; v += step) ticks.push(+v.toPrecision(12));
  return ticks;
}

// series: [{x: [...], y: [...], label, color}]; opts: {xLabel, yLabel, width, height, logY}
function linePlot(series, opts) {
  const w = opts.width || 900, h = opts.height || 260, m = {l: 90, r: 15, t: 20, b: 40};
  const c = document.createElement("canvas");
  c.width = w; c.height = h;
  const g = c.getContext("2d");
  const tf = opts.logY ? (v => (v > 0 ? Math.log10(v) : NaN)) : (v => v);
  let xs = [], ys = [];
  for (const s of series) { xs = xs.concat(s.x.filter((_, i) => Number.isFinite(tf(s.y[i])))); ys = ys.concat(s.y.map(tf).filter(Number.isFinite)); }
  if (!xs.length || !ys.length) { g.fillText("no data", 20, 20); return c; }
  const xlo = Math.min(...xs), xhi = Math.max(...xs);
  let ylo = Math.min(...ys), yhi = Math.max(...ys);
  if (ylo === yhi) { ylo -= 1; yhi += 1; }
  const X = v => m.l + (v - xlo) / (xhi - xlo || 1) * (w - m.l - m.r);
  const Y = v => h - m.b - (tf(v) - ylo) / (yhi - ylo) * (h - m.t - m.b);
  g.font = "11px system-ui"; g.strokeStyle = "#d8dde3"; g.fillStyle = "#444";
  for (const t of niceTicks(xlo, xhi, 8)) {
    g.beginPath(); g.moveTo(X(t), m.t); g.lineTo(X(t), h - m.b); g.stroke();
    g.fillText(String(t), X(t) - 10, h - m.b + 14);
  }
  for (const t of niceTicks(ylo, yhi, 5)) {
    const yy = h - m.b - (t - ylo) / (yhi - ylo) * (h - m.t - m.b);
    g.beginPath(); g.moveTo(m.l, yy); g.lineTo(w - m.r, yy); g.stroke();
    g.fillText(opts.logY ? "1e" + t : String(t), 24, yy + 4);
  }
  g.fillText(opts.xLabel || "", w / 2 - 30, h - 6);
  g.save(); g.translate(14, h / 2 + 40); g.rotate(-Math.PI / 2); g.fillText(opts.yLabel || "", 0, 0); g.restore();
  const colors = ["#0b57d0", "#d2691e", "#1b7f3b", "#8e24aa", "#b3261e", "#00796b"];
  series.forEach((s, i) => {
    g.strokeStyle = s.color || colors[i % colors.length]; g.lineWidth = 1; g.beginPath();
    let pen = false;
    for (let k = 0; k < s.x.length; k++) {
      const yv = Y(s.y[k]);
      if (!Number.isFinite(yv)) { pen = false; continue; }
      if (pen) g.lineTo(X(s.x[k]), yv); else { g.moveTo(X(s.x[k]), yv); pen = true; }
    }
    g.stroke();
    if (s.label) { g.fillStyle = g.strokeStyle; g.fillText(s.label, w - m.r - 160, m.t + 12 + 13 * i); }
  });
  return c;
}
