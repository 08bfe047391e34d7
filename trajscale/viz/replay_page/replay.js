// The replay page's player: framing, playback controls and strip charts.
// meshcat's world is z-up; its three.js scene is y-up, (x, y, z) there being
// (x, z, -y) here. The camera's parents (the scene's rotation and meshcat's
// "rotated" node) cancel out, so the camera and its orbit target are set in
// three.js world coordinates. trajscaleSetup is filled from Python.
(function () {
  "use strict";
  const THREE = MeshCat.THREE;
  const setup = trajscaleSetup;
  const animator = viewer.animator;
  const pane = document.getElementById("meshcat-pane");
  const toThree = (p) => new THREE.Vector3(p[0], p[2], -p[1]);

  // The camera: aimed at the centre of all the runs, as close as fits them.
  function fit() {
    const [lo, hi] = setup.box;
    const center = toThree(lo.map((v, i) => (v + hi[i]) / 2));
    const back = toThree(setup.direction).normalize();
    const right = new THREE.Vector3(0, 1, 0).cross(back).normalize();
    const up = back.clone().cross(right);
    const camera = viewer.camera;
    camera.fov = setup.fov;
    const aspect = pane.clientWidth / Math.max(1, pane.clientHeight);
    const tanV = Math.tan(THREE.MathUtils.degToRad(camera.fov / 2)) * setup.fill;
    const tanH = tanV * aspect;
    let distance = 0;
    for (const x of [lo[0], hi[0]]) {
      for (const y of [lo[1], hi[1]]) {
        for (const z of [lo[2], hi[2]]) {
          const rel = toThree([x, y, z]).sub(center);
          const depth = rel.dot(back);
          distance = Math.max(
            distance,
            depth + Math.abs(rel.dot(right)) / tanH,
            depth + Math.abs(rel.dot(up)) / tanV
          );
        }
      }
    }
    distance = Math.max(distance, 0.2);
    camera.position.copy(center).addScaledVector(back, distance);
    camera.near = distance / 500;
    camera.far = distance * 100;
    camera.aspect = aspect;
    camera.updateProjectionMatrix();
    viewer.controls.target.copy(center);
    viewer.controls.update();
    viewer.set_dirty();
  }

  // Playback: meshcat's animator, its clips looping with a hold at the end.
  const play = document.getElementById("play");
  const scrub = document.getElementById("scrub");
  const readout = document.getElementById("time");
  const speed = document.getElementById("speed");
  scrub.max = setup.duration;
  function now() { return Math.min(animator.time, setup.duration); }
  function seek(t) {
    if (animator.playing) { animator.pause(); }
    const time = Math.max(0, Math.min(setup.duration, t));
    animator.seek(time);
    animator.display_progress(time);
  }
  function toggle() {
    if (animator.playing) { animator.pause(); } else { animator.play(); }
  }
  play.addEventListener("click", toggle);
  scrub.addEventListener("input", () => seek(parseFloat(scrub.value)));
  speed.addEventListener("change", () => {
    animator.mixer.timeScale = parseFloat(speed.value);
  });
  document.getElementById("view").addEventListener("click", fit);
  document.addEventListener("keydown", (event) => {
    if (event.code === "Space" && event.target.tagName !== "SELECT") {
      event.preventDefault();
      toggle();
    }
  });

  // Strip charts: each run's lines in its colour, a cursor at the time shown.
  const W = 314, H = 84, L = 40, R = 6, T = 6, B = 16;
  const SVG = "http://www.w3.org/2000/svg";
  const cursors = [];
  function element(name, attrs, parent) {
    const e = document.createElementNS(SVG, name);
    for (const k in attrs) { e.setAttribute(k, attrs[k]); }
    if (parent) { parent.appendChild(e); }
    return e;
  }
  const X = (t) => L + (W - L - R) * t / Math.max(setup.duration, 1e-9);
  function draw(panel) {
    const Y = (v) => T + (H - T - B) * (panel.hi - v) / (panel.hi - panel.lo);
    const box = document.createElement("div");
    box.className = "panel";
    const head = document.createElement("div");
    head.className = "head";
    head.textContent = panel.title + (panel.unit ? " [" + panel.unit + "]" : "");
    box.appendChild(head);
    const svg = element("svg", {width: W, height: H});
    const clip = "clip" + cursors.length;
    element("rect", {x: L, y: T, width: W - L - R, height: H - T - B},
      element("clipPath", {id: clip}, svg));
    const plot = element("g", {"clip-path": "url(#" + clip + ")"}, svg);
    if (panel.limit !== null) {
      element("line", {x1: L, x2: W - R, y1: Y(panel.limit), y2: Y(panel.limit),
        stroke: "#888", "stroke-dasharray": "4 3"}, plot);
    }
    for (const line of panel.lines) {
      const times = setup.times[line.run];
      let d = "", pen = "M";
      line.y.forEach((v, k) => {
        if (v === null) { pen = "M"; return; }
        d += pen + X(times[k]).toFixed(1) + " " + Y(v).toFixed(1);
        pen = "L";
      });
      element("path", {d: d, fill: "none", stroke: setup.colors[line.run],
        "stroke-width": line.bound ? 1.2 : 1.6,
        "stroke-dasharray": line.bound ? "5 3" : "none",
        opacity: line.bound ? 0.8 : 1}, plot);
    }
    element("rect", {x: L, y: T, width: W - L - R, height: H - T - B,
      fill: "none", stroke: "#aaa"}, svg);
    const label = (x, y, text, anchor) => {
      element("text", {x: x, y: y, "text-anchor": anchor}, svg).textContent = text;
    };
    label(L - 3, T + 8, panel.hi_label, "end");
    label(L - 3, H - B, panel.lo_label, "end");
    label(L, H - 4, "0 s", "start");
    label(W - R, H - 4, setup.duration.toFixed(2) + " s", "end");
    cursors.push(element("line", {y1: T, y2: H - B, stroke: "#000",
      "stroke-width": 1}, svg));
    box.appendChild(svg);
    const key = document.createElement("div");
    key.className = "head";
    key.textContent = panel.key;
    box.appendChild(key);
    document.getElementById("panels").appendChild(box);
  }
  setup.panels.forEach(draw);

  function refresh() {
    const t = now();
    readout.textContent = "t = " + t.toFixed(3) + " / " +
      setup.duration.toFixed(3) + " s" + (animator.time > setup.duration ?
      "  end" : "");
    play.textContent = animator.playing ? "Pause" : "Play";
    if (document.activeElement !== scrub) { scrub.value = t; }
    const x = X(t);
    for (const c of cursors) { c.setAttribute("x1", x); c.setAttribute("x2", x); }
    requestAnimationFrame(refresh);
  }

  fit();
  // Start at t = 0 once the scene has been drawn (the first frame is slow).
  requestAnimationFrame(() => requestAnimationFrame(() => {
    animator.reset();
    animator.play();
    window.trajscale.started = true;
    refresh();
  }));
  window.trajscale = {setup: setup, fit: fit, seek: seek, time: now,
    play: () => animator.play(), pause: () => animator.pause(), started: false};
})();
