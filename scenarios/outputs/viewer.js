// The animation viewer of scenarios/outputs/animate.py. Plotly draws; this script only places the fixed
// meshes at each recorded pose, x = c + R v (R row by row, c the ball centre), and runs the
// controls: play/pause, time slider, playback speed, follow camera (the scene orbits with the
// mouse). Nothing is integrated or interpolated: frame k shows recorded row k.
"use strict";
window.ballbotViewers = window.ballbotViewers || {};

const BallbotViewer = (() => {
  const CONFIG = { displaylogo: false, responsive: true };
  const FOLLOW_HALF_WIDTH = 1.2; // m

  function place(R, c, v) {
    const x = new Array(v.length), y = new Array(v.length), z = new Array(v.length);
    for (let i = 0; i < v.length; i++) {
      const [a, b, d] = v[i];
      x[i] = c[0] + R[0] * a + R[1] * b + R[2] * d;
      y[i] = c[1] + R[3] * a + R[4] * b + R[5] * d;
      z[i] = c[2] + R[6] * a + R[7] * b + R[8] * d;
    }
    return { x, y, z };
  }

  function tiltDeg(R) {
    return (Math.acos(Math.max(-1, Math.min(1, R[8]))) * 180) / Math.PI;
  }

  // the moving traces of frame k: {x, y, z, indices} for one Plotly.restyle call
  function frameUpdate(d, k) {
    const u = { x: [], y: [], z: [], indices: [] };
    const push = (index, p) => { u.x.push(p.x); u.y.push(p.y); u.z.push(p.z); u.indices.push(index); };
    for (const r of d.robots) {
      const c = [r.p[k][0], r.p[k][1], r.r_s];
      push(r.traces.ball, place(r.R_s[k], c, r.ball_mesh));
      push(r.traces.body, place(r.R_b[k], c, r.body_mesh));
      const path = r.p.slice(0, k + 1);
      push(r.traces.trace, { x: path.map((q) => q[0]), y: path.map((q) => q[1]), z: path.map(() => 0.002) });
    }
    if (d.ref) push(d.ref.trace, { x: [d.ref.p[k][0]], y: [d.ref.p[k][1]], z: [0.004] });
    return u;
  }

  function readout(d, k) {
    const lines = [`t = ${d.t[k].toFixed(3)} s   frame ${k + 1}/${d.t.length}`];
    for (const r of d.robots) {
      const p = r.p[k];
      lines.push(`${r.label}: tilt ${tiltDeg(r.R_b[k]).toFixed(1)} deg, p = (${p[0].toFixed(3)}, ${p[1].toFixed(3)}) m`);
    }
    return lines.join("\n");
  }

  function followRanges(d, k, scene) {
    const p = d.robots[0].p[k], h = FOLLOW_HALF_WIDTH, z1 = scene.zaxis.range[1];
    const span = Math.max(2 * h, z1);
    return {
      "scene.xaxis.range": [p[0] - h, p[0] + h],
      "scene.yaxis.range": [p[1] - h, p[1] + h],
      "scene.aspectratio": { x: (2 * h) / span, y: (2 * h) / span, z: z1 / span },
    };
  }

  function homeRanges(scene) {
    return {
      "scene.xaxis.range": scene.xaxis.range.slice(),
      "scene.yaxis.range": scene.yaxis.range.slice(),
      "scene.aspectratio": Object.assign({}, scene.aspectratio),
    };
  }

  function mount(root, d) {
    const q = (s) => root.querySelector(s);
    const view = q(".view"), signals = q(".signals"), slider = q(".slider");
    const play = q(".play"), speed = q(".speed"), follow = q(".follow"), clock = q(".clock");
    const n = d.t.length, scene = d.scene.layout.scene;
    const state = { k: -1, playing: false, simT: d.t[0], last: null };

    function show(k) {
      k = Math.max(0, Math.min(n - 1, Math.round(k)));
      const u = frameUpdate(d, k);
      Plotly.restyle(view, { x: u.x, y: u.y, z: u.z }, u.indices);
      if (follow.checked) Plotly.relayout(view, followRanges(d, k, scene));
      Plotly.relayout(signals, { "shapes[0].x0": d.t[k], "shapes[0].x1": d.t[k] });
      slider.value = k;
      clock.textContent = readout(d, k);
      state.k = k;
      return k;
    }

    // show frame k and play on from its time (the slider, the play button, a caller)
    function seek(k) {
      k = show(k);
      state.simT = d.t[k];
      return k;
    }

    function setPlaying(on) {
      state.playing = on;
      state.last = null;
      play.textContent = on ? "pause" : "play";
      if (on) requestAnimationFrame(tick);
    }

    function tick(now) {
      if (!state.playing) return;
      if (state.last !== null) state.simT += ((now - state.last) / 1000) * parseFloat(speed.value);
      state.last = now;
      let k = Math.max(state.k, 0);
      while (k + 1 < n && d.t[k + 1] <= state.simT) k++;
      if (k !== state.k) show(k);
      if (k === n - 1) setPlaying(false);
      else requestAnimationFrame(tick);
    }

    play.addEventListener("click", () => {
      if (!state.playing && state.k === n - 1) seek(0);
      setPlaying(!state.playing);
    });
    slider.addEventListener("input", () => seek(Number(slider.value)));
    follow.addEventListener("change", () => {
      Plotly.relayout(view, follow.checked ? followRanges(d, state.k, scene) : homeRanges(scene));
    });

    const ready = Promise.all([
      Plotly.newPlot(view, d.scene.data, d.scene.layout, CONFIG),
      Plotly.newPlot(signals, d.signals.data, d.signals.layout, CONFIG),
    ]).then(() => seek(0));
    const viewer = { n, times: d.t, show: seek, ready, frame: () => state.k, play: setPlaying,
                     unmount: () => { setPlaying(false); Plotly.purge(view); Plotly.purge(signals); } };
    window.ballbotViewers[root.id] = viewer;
    return viewer;
  }

  // a report's viewers are drawn one at a time, when their button is pressed (a browser keeps
  // only a few WebGL contexts); a page's single viewer at once
  function mountAll() {
    for (const el of document.querySelectorAll("script.ballbot-data")) {
      const root = document.getElementById(el.dataset.for);
      const button = document.querySelector(`button.load[data-for="${root.id}"]`);
      const start = () => mount(root, JSON.parse(el.textContent));
      if (!button) { start(); continue; }
      button.addEventListener("click", () => {
        for (const [id, v] of Object.entries(window.ballbotViewers)) {
          v.unmount();
          document.getElementById(id).hidden = true;
          delete window.ballbotViewers[id];
        }
        root.hidden = false;
        start();
      });
    }
  }

  // a report's plots are drawn when they come near the view (a page of a hundred stays quick)
  function drawPlots() {
    window.ballbotPlotsDrawn = 0;
    const draw = (el) => {
      const fig = JSON.parse(el.textContent);
      Plotly.newPlot(document.getElementById(el.dataset.for), fig.data, fig.layout, CONFIG).then(() => {
        window.ballbotPlotsDrawn += 1;
      });
    };
    const data = new Map();
    for (const el of document.querySelectorAll("script.ballbot-plot")) data.set(document.getElementById(el.dataset.for), el);
    const io = new IntersectionObserver((entries) => {
      for (const e of entries) {
        if (!e.isIntersecting) continue;
        io.unobserve(e.target);
        draw(data.get(e.target));
      }
    }, { rootMargin: "600px" });
    for (const div of data.keys()) io.observe(div);
  }

  return { mount, mountAll, drawPlots, place };
})();

BallbotViewer.mountAll();
BallbotViewer.drawPlots();
