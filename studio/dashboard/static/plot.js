// A small strip chart on a canvas: series of (t, value) over the last `span` seconds, each scaled to
// its own range. Points arrive at most 30 Hz (the server decimates); drawing is one pass per update.
"use strict";
class StripChart {
  constructor(canvas, series, span = 20) {
    this.canvas = canvas; this.ctx = canvas.getContext("2d"); this.span = span;
    this.series = series.map((s) => ({...s, points: []}));  // {name, color, max}
    this.drawn = 0;
  }
  push(t, values) {
    this.series.forEach((s, i) => {
      const last = s.points[s.points.length - 1];
      if (last && t < last[0]) s.points.length = 0;  // a new run: the clock went back
      s.points.push([t, values[i]]);
      while (s.points.length && s.points[0][0] < t - this.span) s.points.shift();
    });
  }
  draw() {
    const {ctx, canvas} = this, w = canvas.width, h = canvas.height;
    ctx.clearRect(0, 0, w, h);
    ctx.strokeStyle = "#ccd"; ctx.strokeRect(0.5, 0.5, w - 1, h - 1);
    const end = Math.max(...this.series.map((s) => s.points.length ? s.points[s.points.length - 1][0] : 0));
    const start = end - this.span;
    this.series.forEach((s, k) => {
      if (!s.points.length) return;
      const top = Math.max(s.max || 0, ...s.points.map((p) => p[1])) || 1;
      ctx.strokeStyle = s.color; ctx.beginPath();
      s.points.forEach(([t, v], i) => {
        const x = (t - start) / this.span * w, y = h - 2 - v / top * (h - 4);
        if (i) ctx.lineTo(x, y); else ctx.moveTo(x, y);
      });
      ctx.stroke();
      ctx.fillStyle = s.color; ctx.fillText(`${s.name} (max ${top.toFixed(s.max === 1 ? 2 : 1)})`, 4, 12 + 12 * k);
    });
    this.drawn = performance.now();
  }
}
window.StripChart = StripChart;
