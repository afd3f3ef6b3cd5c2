/*
 * The formation viewer (GET /viewer, and the self-contained file of `formation view`).
 *
 * Plain JavaScript, no dependencies: one canvas draws every robot as a disc of its true radius
 * R (metres scaled to fit), so it stays fluid for n = 1000 robots. The motion is the plan's
 * own: linear between the waypoints (K+1, N, 2) at `times` (K+1,), or, when the plan carries a
 * `trajectory` (piecewise polynomials, see parseTrajectory), those polynomials by Horner's rule.
 *
 * The view fits the whole plan; the wheel zooms about the cursor, a drag pans, a double-click
 * (or "fit", or the 0 key) fits again. Robots are never drawn smaller than MIN_ROBOT_PX across
 * (a note says so when that enlarges them), and their indices are drawn once the discs are
 * LABEL_MIN_PX wide (labels "auto"), always ("on") or never ("off"). The plan's warnings are
 * listed above the summary.
 *
 * For machines: the root element carries data-robots, data-makespan and data-status, and
 * window.formationViewer offers load(plan, request), seek(t), positions(), scale(), toPixel(x, y),
 * closestPair(), frameTime(frames), and for the view zoom(factor, [x, y]), pan(dx, dy), fit(),
 * view(), setLabels(mode), labels() (the indices drawn in the last frame), robotPixelRadius()
 * and warnings(); for a 3D plan (points [x, y, z]) setProjection("top" | "side") and
 * dimension(). A 3D plan is drawn from above (x, y) or from the side (x, z, robots as ellipses
 * R wide and H tall); its separation is the certificate's (the viewer measures none in a
 * projection, where distances are not the plan's).
 */
(function () {
  "use strict";

  // Evaluate plan.trajectory instead of linear waypoints when the plan has one.
  const USE_TRAJECTORY = true;
  const SEPARATION_SAMPLES = 240;
  const MARGIN = { left: 54, right: 14, top: 14, bottom: 36 }; // CSS px around the world
  const COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22"];
  const CLOSEST = "#d62728";
  // Smallest disc drawn (px across): a robot of 1 mm in a 3 km scene is still seen.
  const MIN_ROBOT_PX = 4;
  // Labels "auto": drawn once a disc is this wide on screen (px), at most MAX_LABELS of them.
  const LABEL_MIN_PX = 18;
  const MAX_LABELS = 1500;
  // Zoom range, relative to the view that fits the whole plan.
  const ZOOM_MIN = 0.25;
  const ZOOM_MAX = 1e6;

  const $ = (id) => document.getElementById(id);
  const root = document.documentElement;

  const state = {
    plan: null,
    request: null,
    n: 0,
    radius: 0.1,
    radiusFromRequest: false,
    obstacles: [], // [[x, y], ...] per obstacle
    goals: null, // Float64Array (2N)
    motion: null, // {t0, t1, at(t, out)}
    t: 0,
    playing: false,
    speed: 1,
    pos: null, // Float64Array (2N), positions at t
    closest: null, // {i, j, distance}
    separation: null, // {times, min}
    dim: 2, // 3 for a plan of points [x, y, z]
    projection: "top", // a 3D plan's view: "top" (x, y) or "side" (x, z)
    axes: [0, 1], // the plan's axes drawn as the screen's x and y
    aspect: 1, // drawn height over width of a robot (H / R from the side)
    view: { scale: 1, ox: 0, oy: 0, width: 0, height: 0, dpr: 1 },
    fit: { scale: 1, cx: 0, cy: 0 }, // the view of the whole plan (layout)
    camera: { k: 1, cx: null, cy: null }, // zoom relative to fit and the world point at the centre
    labelMode: "auto",
    labelled: [], // robot indices labelled in the last frame
    rows: null, // motion.paths(), computed once per plan
    redraw: 0, // requestAnimationFrame id of a pending background rebuild
    background: null, // offscreen canvas: grid, axes, obstacles, paths, marks
    lastFrame: 0,
    token: "", // bearer token for the service (see setToken)
  };

  // ---------------------------------------------------------------- motion -------------------

  function fail(field, reason) {
    throw new Error(field + ": " + reason);
  }

  function isNumber(v) {
    return typeof v === "number" && Number.isFinite(v);
  }

  /**
   * Waypoints (K+1, N, 2) as a flat Float64Array, checked against times (K+1,); of a 3D plan
   * (K+1, N, 3), the two axes of the view (`state.axes`: x, y from above, x, z from the side).
   */
  function flattenWaypoints(times, waypoints) {
    const [ax, ay] = state.axes;
    if (!Array.isArray(times) || times.length < 2) fail("plan.times", "needs at least 2 entries");
    if (!Array.isArray(waypoints) || waypoints.length !== times.length)
      fail("plan.waypoints", "needs one row per entry of times (" + times.length + ")");
    const n = Array.isArray(waypoints[0]) ? waypoints[0].length : 0;
    if (n < 1) fail("plan.waypoints", "rows must list the robots' positions");
    const flat = new Float64Array(times.length * n * 2);
    for (let k = 0; k < times.length; k++) {
      if (!isNumber(times[k])) fail("plan.times[" + k + "]", "not a finite number");
      if (k > 0 && !(times[k] > times[k - 1])) fail("plan.times", "must be strictly increasing");
      const row = waypoints[k];
      if (!Array.isArray(row) || row.length !== n) fail("plan.waypoints[" + k + "]", "needs " + n + " positions");
      for (let i = 0; i < n; i++) {
        const p = row[i];
        if (!Array.isArray(p) || p.length !== state.dim || !isNumber(p[ax]) || !isNumber(p[ay]))
          fail("plan.waypoints[" + k + "][" + i + "]", state.dim === 3 ? "not a point [x, y, z]" : "not a point [x, y]");
        flat[(k * n + i) * 2] = p[ax];
        flat[(k * n + i) * 2 + 1] = p[ay];
      }
    }
    return { times: Float64Array.from(times), flat: flat, n: n };
  }

  /** Piecewise-linear motion through the waypoints (the contract's plan). */
  function linearMotion(times, waypoints) {
    const w = flattenWaypoints(times, waypoints);
    const T = w.times;
    const K = T.length - 1;
    const n = w.n;
    const W = w.flat;
    return {
      n: n,
      t0: T[0],
      t1: T[K],
      kind: "linear",
      at: function (t, out) {
        if (!(t > T[0])) return copyRow(W, 0, n, out);
        if (!(t < T[K])) return copyRow(W, K, n, out);
        let lo = 0;
        let hi = K;
        while (hi - lo > 1) {
          const mid = (lo + hi) >> 1;
          if (T[mid] <= t) lo = mid;
          else hi = mid;
        }
        const a = (t - T[lo]) / (T[lo + 1] - T[lo]);
        const p = lo * n * 2;
        const q = p + n * 2;
        for (let m = 0; m < n * 2; m++) out[m] = W[p + m] + a * (W[q + m] - W[p + m]);
        return out;
      },
      paths: function () {
        const rows = [];
        for (let k = 0; k <= K; k++) rows.push(W.subarray(k * n * 2, (k + 1) * n * 2));
        return rows;
      },
    };
  }

  function copyRow(W, k, n, out) {
    for (let m = 0; m < n * 2; m++) out[m] = W[k * n * 2 + m];
    return out;
  }

  /**
   * A trajectory: {durations (P,) s, coefficients (P, N, 2, d+1)}, piece p a polynomial in its
   * local time tau in [0, durations[p]], coefficients ascending (c0 + c1 tau + ... + cd tau^d),
   * starting at `t0` (default: the plan's times[0], else 0). This is the one place that knows
   * the field's shape.
   */
  function trajectoryMotion(raw, t0) {
    if (raw === null || typeof raw !== "object") fail("plan.trajectory", "must be an object");
    const durations = raw.durations;
    const coefficients = raw.coefficients;
    if (!Array.isArray(durations) || durations.length < 1) fail("plan.trajectory.durations", "needs at least one piece");
    if (!Array.isArray(coefficients) || coefficients.length !== durations.length)
      fail("plan.trajectory.coefficients", "needs shape (P, N, 2, d+1) with P = " + durations.length);
    if (isNumber(raw.t0)) t0 = raw.t0;
    const P = durations.length;
    const n = Array.isArray(coefficients[0]) ? coefficients[0].length : 0;
    const first = n > 0 && Array.isArray(coefficients[0][0]) ? coefficients[0][0][0] : null;
    const D = Array.isArray(first) ? first.length : 0; // d + 1
    if (n < 1 || D < 1) fail("plan.trajectory.coefficients", "needs shape (P, N, 2, d+1)");
    const starts = new Float64Array(P + 1);
    starts[0] = t0;
    const C = new Float64Array(P * n * 2 * D);
    for (let p = 0; p < P; p++) {
      if (!isNumber(durations[p]) || durations[p] <= 0) fail("plan.trajectory.durations[" + p + "]", "must be > 0");
      starts[p + 1] = starts[p] + durations[p];
      const piece = coefficients[p];
      if (!Array.isArray(piece) || piece.length !== n) fail("plan.trajectory.coefficients[" + p + "]", "needs " + n + " robots");
      for (let i = 0; i < n; i++) {
        for (let axis = 0; axis < 2; axis++) {
          const c = piece[i] && piece[i][state.axes[axis]];
          if (!Array.isArray(c) || c.length !== D)
            fail("plan.trajectory.coefficients[" + p + "][" + i + "][" + axis + "]", "needs " + D + " coefficients");
          for (let j = 0; j < D; j++) {
            if (!isNumber(c[j])) fail("plan.trajectory.coefficients[" + p + "][" + i + "][" + axis + "][" + j + "]", "not a finite number");
            C[((p * n + i) * 2 + axis) * D + j] = c[j];
          }
        }
      }
    }
    function at(t, out) {
      let p = 0;
      if (t >= starts[P]) {
        p = P - 1;
        t = starts[P];
      } else if (t > starts[0]) {
        let lo = 0;
        let hi = P;
        while (hi - lo > 1) {
          const mid = (lo + hi) >> 1;
          if (starts[mid] <= t) lo = mid;
          else hi = mid;
        }
        p = lo;
      } else {
        t = starts[0];
      }
      const tau = t - starts[p];
      for (let m = 0; m < n * 2; m++) {
        const base = (p * n * 2 + m) * D;
        let v = C[base + D - 1];
        for (let j = D - 2; j >= 0; j--) v = v * tau + C[base + j]; // Horner
        out[m] = v;
      }
      return out;
    }
    return {
      n: n,
      t0: starts[0],
      t1: starts[P],
      kind: "trajectory (" + P + " pieces, degree " + (D - 1) + ")",
      at: at,
      paths: function () {
        const rows = [];
        const per = Math.max(2, Math.min(24, Math.ceil(4000 / P)));
        for (let p = 0; p < P; p++)
          for (let s = 0; s < per; s++) rows.push(at(starts[p] + (durations[p] * s) / per, new Float64Array(2 * n)));
        rows.push(at(starts[P], new Float64Array(2 * n)));
        return rows;
      },
    };
  }

  /** 3 for a 3D plan (points [x, y, z], a trajectory with three axes), else 2. */
  function dimOf(plan) {
    const row = Array.isArray(plan.waypoints) && Array.isArray(plan.waypoints[0]) ? plan.waypoints[0] : null;
    const point = row && Array.isArray(row[0]) ? row[0] : Array.isArray(plan.goals) ? plan.goals[0] : null;
    const piece = plan.trajectory && Array.isArray(plan.trajectory.coefficients) ? plan.trajectory.coefficients[0] : null;
    const axes = Array.isArray(piece) && Array.isArray(piece[0]) ? piece[0].length : 2;
    return (Array.isArray(point) && point.length === 3) || axes === 3 ? 3 : 2;
  }

  function motionOf(plan) {
    if (USE_TRAJECTORY && plan.trajectory != null) {
      const t0 = Array.isArray(plan.times) && isNumber(plan.times[0]) ? plan.times[0] : 0;
      return trajectoryMotion(plan.trajectory, t0);
    }
    if (plan.times == null || plan.waypoints == null) return null;
    return linearMotion(plan.times, plan.waypoints);
  }

  // ---------------------------------------------------------------- separation ---------------

  /** The closest pair of centres at positions (2N): sort by x, sweep while dx < best. */
  function closestPair(pos, n, order) {
    if (n < 2) return null;
    order.sort((a, b) => pos[2 * a] - pos[2 * b]);
    let best = Infinity;
    let bi = -1;
    let bj = -1;
    for (let a = 0; a < n; a++) {
      const i = order[a];
      const xi = pos[2 * i];
      const yi = pos[2 * i + 1];
      for (let b = a + 1; b < n; b++) {
        const j = order[b];
        const dx = pos[2 * j] - xi;
        if (dx >= best) break;
        const dy = pos[2 * j + 1] - yi;
        const d = Math.sqrt(dx * dx + dy * dy);
        if (d < best) {
          best = d;
          bi = i;
          bj = j;
        }
      }
    }
    return { i: Math.min(bi, bj), j: Math.max(bi, bj), distance: best };
  }

  function sampleSeparation(motion, n) {
    const m = SEPARATION_SAMPLES;
    const times = new Float64Array(m + 1);
    const min = new Float64Array(m + 1);
    const pos = new Float64Array(2 * n);
    const order = Array.from({ length: n }, (_, i) => i);
    for (let s = 0; s <= m; s++) {
      const t = motion.t0 + ((motion.t1 - motion.t0) * s) / m;
      motion.at(t, pos);
      const c = closestPair(pos, n, order);
      times[s] = t;
      min[s] = c ? c.distance : NaN;
    }
    return { times: times, min: min };
  }

  // ---------------------------------------------------------------- loading ------------------

  function setMessage(text, kind) {
    const el = $("message");
    el.textContent = text || "";
    el.className = "message" + (kind ? " " + kind : "");
  }

  /** The vertical semi-axis H of a 3D request's robots (robot.height), else R. */
  function heightOf(request, radius) {
    const robot = request && request.robot;
    return robot && isNumber(robot.height) && robot.height > 0 ? robot.height : radius;
  }

  /** One robot's outline at pixel (X, Y), horizontal radius r px: a disc, or seen from the
   * side (3D) an ellipse H/R as tall (`state.aspect`). */
  function robotShape(ctx, X, Y, r) {
    ctx.moveTo(X + r, Y);
    if (state.aspect === 1) ctx.arc(X, Y, r, 0, 2 * Math.PI);
    else ctx.ellipse(X, Y, r, r * state.aspect, 0, 0, 2 * Math.PI);
  }

  function radiusOf(request) {
    const robot = request && request.robot;
    return robot && isNumber(robot.radius) && robot.radius > 0 ? robot.radius : null;
  }

  function obstaclesOf(request) {
    const list = (request && request.obstacles) || [];
    if (!Array.isArray(list)) fail("request.obstacles", "must be a list");
    return list.map(function (o, k) {
      const poly = o && o.polygon;
      if (!Array.isArray(poly) || poly.length < 3) fail("request.obstacles[" + k + "].polygon", "needs at least 3 points");
      return poly;
    });
  }

  /** Show `plan` (a PlanResponse) for `request` (a TransformRequest, optional). */
  function load(plan, request) {
    if (plan === null || typeof plan !== "object" || Array.isArray(plan)) fail("plan", "must be a JSON object (a plan response)");
    if (request != null && (typeof request !== "object" || Array.isArray(request))) fail("request", "must be a JSON object");
    state.dim = dimOf(plan);
    state.axes = state.dim === 3 && state.projection === "side" ? [0, 2] : [0, 1];
    const motion = motionOf(plan);
    // Prisms are drawn from above (their polygons); not from the side.
    const obstacles = state.dim === 3 && state.axes[1] === 2 ? [] : obstaclesOf(request);
    const fromRequest = radiusOf(request);
    const n = motion ? motion.n : Array.isArray(plan.goals) ? plan.goals.length : 0;
    let goals = null;
    if (Array.isArray(plan.goals) && plan.goals.length === n) {
      goals = new Float64Array(2 * n);
      plan.goals.forEach(function (g, i) {
        goals[2 * i] = g[state.axes[0]];
        goals[2 * i + 1] = g[state.axes[1]];
      });
    }
    state.plan = plan;
    state.request = request || null;
    state.motion = motion;
    state.n = n;
    state.goals = goals;
    state.obstacles = obstacles;
    state.radiusFromRequest = fromRequest !== null;
    if (fromRequest !== null) state.radius = fromRequest;
    else state.radius = Number($("radius").value) > 0 ? Number($("radius").value) : 0.1;
    $("radius").value = String(state.radius);
    $("radius-note").textContent = state.radiusFromRequest ? "from the request" : "no request: R assumed, set it here";
    state.pos = new Float64Array(2 * n);
    state.order = Array.from({ length: n }, (_, i) => i);
    // A projection's distances are not the plan's: a 3D plan's separation is its certificate's.
    state.separation = motion && n >= 2 && state.dim === 2 ? sampleSeparation(motion, n) : null;
    state.aspect = state.axes[1] === 2 ? heightOf(request, state.radius) / state.radius : 1;
    $("projection").disabled = state.dim !== 3;
    state.rows = motion ? motion.paths() : null;
    state.camera = { k: 1, cx: null, cy: null };
    state.playing = false;
    const scrub = $("scrub");
    scrub.min = String(motion ? motion.t0 : 0);
    scrub.max = String(motion ? motion.t1 : 1);
    root.dataset.robots = String(n);
    root.dataset.makespan = motion ? String(motion.t1 - motion.t0) : "";
    root.dataset.status = String(plan.status || (motion ? "unknown" : ""));
    root.dataset.motion = motion ? motion.kind : "none";
    renderSummary();
    renderWarnings(plan.warnings);
    layout();
    seek(motion ? motion.t0 : 0);
    if (!motion) setMessage("the plan has no motion (status " + plan.status + (plan.reason ? ": " + plan.reason : "") + ")", "error");
    return { robots: n, makespan: motion ? motion.t1 - motion.t0 : null, status: plan.status };
  }

  function formatValue(v) {
    if (v === null || v === undefined) return "–";
    if (typeof v === "number") return Number.isInteger(v) ? String(v) : v.toPrecision(6).replace(/\.?0+$/, "");
    if (typeof v === "boolean") return v ? "yes" : "no";
    return String(v);
  }

  function renderSummary() {
    const plan = state.plan;
    const dl = $("summary");
    dl.textContent = "";
    const rows = [
      ["status", plan.status, plan.status === "ok" ? "ok" : "bad"],
      ["reason", plan.reason],
      ["field", plan.field],
      ["case", plan.case],
      ["robots", state.n],
      ["R", state.radius + " m" + (state.radiusFromRequest ? "" : " (assumed)")],
      ["motion", state.motion ? state.motion.kind : "none"],
      ["view", state.dim === 3 ? (state.axes[1] === 2 ? "3D plan, side (x, z)" : "3D plan, top (x, y)") : "plane"],
    ];
    if (plan.solver) rows.push(["planner", plan.solver.method]);
    if (plan.assignment_method) rows.push(["assignment", plan.assignment_method]);
    const metrics = plan.metrics || {};
    Object.keys(metrics).forEach((k) => rows.push([k, metrics[k]]));
    if (plan.validation) rows.push(["validation ok", plan.validation.ok]);
    if (plan.certificate) rows.push(["certificate ok", plan.certificate.ok]);
    rows.forEach(function (row) {
      if (row[1] === undefined || (row[1] === null && row[0] === "field")) return;
      const dt = document.createElement("dt");
      dt.textContent = row[0];
      const dd = document.createElement("dd");
      dd.textContent = formatValue(row[1]);
      if (row[2]) dd.className = row[2];
      dl.append(dt, dd);
    });
  }

  /** The plan's warnings (strings, or objects with a message), one item each. */
  function renderWarnings(warnings) {
    const list = $("warnings");
    list.textContent = "";
    if (!Array.isArray(warnings)) return;
    for (const w of warnings) {
      const text = typeof w === "string" ? w : w && typeof w === "object" && w.message ? String(w.message) : JSON.stringify(w);
      const li = document.createElement("li");
      li.textContent = "\u26a0 " + text;
      list.append(li);
    }
  }

  /** What a JSON document is: {plan, request}, from a plan, a request, or both. */
  function classify(doc, name) {
    const where = name ? name + ": " : "";
    if (doc === null || typeof doc !== "object" || Array.isArray(doc))
      throw new Error(where + "expected a JSON object (a request, a plan, or {\"request\", \"plan\"})");
    if (doc.plan && typeof doc.plan === "object") return { plan: doc.plan, request: doc.request || null };
    if ("start" in doc && "target" in doc) return { plan: null, request: doc };
    if ("status" in doc || "waypoints" in doc || "trajectory" in doc) return { plan: doc, request: null };
    throw new Error(where + "neither a request (start, target) nor a plan (status, times, waypoints)");
  }

  function parseJson(text, name) {
    try {
      return JSON.parse(text);
    } catch (err) {
      throw new Error((name || "the input") + " is not valid JSON: " + err.message);
    }
  }

  function problemText(status, body) {
    if (body && typeof body === "object" && body.title) {
      const fields = (body.errors || []).map((e) => e.field + ": " + e.reason).join("\n");
      return "HTTP " + status + " " + body.title + (body.detail ? ": " + body.detail : "") + (fields && fields !== body.detail ? "\n" + fields : "");
    }
    return "HTTP " + status;
  }

  async function planRequest(request) {
    setMessage("planning " + (request.start && request.start.polygon ? request.start.polygon.n + " robots" : "") + " through POST /transform ...", "info");
    root.dataset.busy = "1";
    try {
      let response;
      try {
        const headers = { "content-type": "application/json" };
        const token = currentToken();
        if (token) headers.authorization = "Bearer " + token;
        response = await fetch(transformUrl(), { method: "POST", headers: headers, body: JSON.stringify(request) });
      } catch (err) {
        throw new Error("cannot reach the service at " + transformUrl() + ": " + err.message);
      }
      const text = await response.text();
      let body = null;
      try {
        body = JSON.parse(text);
      } catch (_) {
        body = null;
      }
      if (response.status === 401)
        throw new Error(problemText(response.status, body) + "\n" + (currentToken() ? "the token was refused: check it" : "this service needs a token: type it in the token field"));
      if (!response.ok) throw new Error(problemText(response.status, body));
      if (body === null) throw new Error("the service answered something that is not JSON");
      load(body, request);
      const count = Array.isArray(body.warnings) ? body.warnings.length : 0;
      const warned = count ? "; " + count + " warning" + (count > 1 ? "s" : "") + ", listed beside the scene" : "";
      if (state.motion) setMessage("planned: " + body.status + (body.reason ? " (" + body.reason + ")" : "") + warned, body.status === "ok" ? "info" : "error");
    } finally {
      delete root.dataset.busy;
    }
  }

  // ---------------------------------------------------------------- token --------------------
  // A bearer token for a service with FORMATION_API_TOKENS: typed into the page, kept in memory
  // and in this tab's sessionStorage (gone when the tab closes), sent only as the Authorization
  // header of POST /transform; never put in a URL or in localStorage.
  const TOKEN_KEY = "formation-viewer-token";

  function storage() {
    try {
      return window.sessionStorage;
    } catch (_) {
      return null; // e.g. storage disabled: the token stays in memory only
    }
  }

  function currentToken() {
    return state.token;
  }

  function setToken(token) {
    state.token = String(token || "").trim();
    const store = storage();
    if (store) {
      try {
        if (state.token) store.setItem(TOKEN_KEY, state.token);
        else store.removeItem(TOKEN_KEY);
      } catch (_) {
        // quota or privacy mode: memory only
      }
    }
    if ($("token").value !== state.token) $("token").value = state.token;
  }

  function restoreToken() {
    const store = storage();
    let saved = "";
    try {
      saved = (store && store.getItem(TOKEN_KEY)) || "";
    } catch (_) {
      saved = "";
    }
    state.token = saved;
    $("token").value = saved;
  }

  function transformUrl() {
    return location.protocol === "http:" || location.protocol === "https:" ? new URL("transform", location.href).href : "http://127.0.0.1:8000/transform";
  }

  /** Load documents (each a parsed JSON value, with a name for messages). */
  async function accept(docs) {
    let plan = null;
    let request = null;
    for (const doc of docs) {
      const got = classify(doc.value, doc.name);
      if (got.plan) plan = got.plan;
      if (got.request) request = got.request;
    }
    if (plan) {
      load(plan, request);
      if (state.motion) setMessage("loaded a plan" + (request ? " with its request" : " (no request: R is assumed)"), "info");
    } else if (request) {
      await planRequest(request);
    }
  }

  function report(err) {
    setMessage(err && err.message ? err.message : String(err), "error");
  }

  function readFiles(files) {
    return Promise.all(
      Array.from(files).map((file) => file.text().then((text) => ({ name: file.name, value: parseJson(text, file.name) })))
    );
  }

  // ---------------------------------------------------------------- drawing ------------------

  function layout() {
    const canvas = $("scene");
    const dpr = window.devicePixelRatio || 1;
    const width = Math.max(1, canvas.clientWidth);
    const height = Math.max(1, canvas.clientHeight);
    canvas.width = Math.round(width * dpr);
    canvas.height = Math.round(height * dpr);
    const v = state.view;
    v.width = width;
    v.height = height;
    v.dpr = dpr;
    const b = bounds();
    const sx = (width - MARGIN.left - MARGIN.right) / (b.x1 - b.x0);
    const sy = (height - MARGIN.top - MARGIN.bottom) / (b.y1 - b.y0);
    state.fit = { scale: Math.max(1e-9, Math.min(sx, sy)), cx: (b.x0 + b.x1) / 2, cy: (b.y0 + b.y1) / 2 };
    applyCamera();
    buildBackground();
    const sep = $("separation");
    sep.width = Math.round(sep.clientWidth * dpr);
    sep.height = Math.round(sep.clientHeight * dpr);
  }

  // ---------------------------------------------------------------- view ---------------------

  function centrePx() {
    const v = state.view;
    return [MARGIN.left + (v.width - MARGIN.left - MARGIN.right) / 2, MARGIN.top + (v.height - MARGIN.top - MARGIN.bottom) / 2];
  }

  /** The view's scale and origin from the fit and the camera (zoom k, world centre). */
  function applyCamera() {
    const v = state.view;
    const cam = state.camera;
    const cx = cam.cx === null ? state.fit.cx : cam.cx;
    const cy = cam.cy === null ? state.fit.cy : cam.cy;
    const c = centrePx();
    v.scale = state.fit.scale * cam.k;
    v.ox = c[0] - cx * v.scale;
    v.oy = c[1] + cy * v.scale;
    const r = state.radius * v.scale;
    let note = cam.k === 1 && cam.cx === null ? "" : "zoom \u00d7" + (cam.k < 10 ? cam.k.toFixed(2) : cam.k.toPrecision(3));
    if (state.motion && 2 * r < MIN_ROBOT_PX) note += (note ? "; " : "") + "robots enlarged to " + MIN_ROBOT_PX + " px (true size " + (2 * r).toFixed(2) + " px)";
    $("zoom-note").textContent = note;
  }

  /** Keep the camera as the view is now (after a zoom or pan moved the origin). */
  function keepCamera(k) {
    const v = state.view;
    const c = centrePx();
    state.camera = { k: k, cx: (c[0] - v.ox) / v.scale, cy: (v.oy - c[1]) / v.scale };
    applyCamera();
    scheduleRedraw();
  }

  /** Zoom by `factor` about the pixel (x, y) (CSS px in the canvas; default its centre). */
  function zoom(factor, at) {
    const v = state.view;
    const c = centrePx();
    const x = at ? Number(at[0]) : c[0];
    const y = at ? Number(at[1]) : c[1];
    const k = Math.min(ZOOM_MAX, Math.max(ZOOM_MIN, state.camera.k * Number(factor)));
    if (!Number.isFinite(k)) return state.camera.k;
    const wx = (x - v.ox) / v.scale;
    const wy = (v.oy - y) / v.scale;
    v.scale = state.fit.scale * k;
    v.ox = x - wx * v.scale;
    v.oy = y + wy * v.scale;
    keepCamera(k);
    return k;
  }

  /** Move the scene by (dx, dy) CSS px. */
  function pan(dx, dy) {
    state.view.ox += Number(dx) || 0;
    state.view.oy += Number(dy) || 0;
    keepCamera(state.camera.k);
  }

  function fitView() {
    state.camera = { k: 1, cx: null, cy: null };
    applyCamera();
    scheduleRedraw();
  }

  /** Rebuild the background and draw, once per animation frame however many events came. */
  function scheduleRedraw() {
    if (state.redraw) return;
    state.redraw = requestAnimationFrame(function () {
      state.redraw = 0;
      redrawNow();
    });
  }

  function redrawNow() {
    if (state.redraw) {
      cancelAnimationFrame(state.redraw);
      state.redraw = 0;
    }
    buildBackground();
    seek(state.t);
  }

  function bounds() {
    let x0 = Infinity;
    let y0 = Infinity;
    let x1 = -Infinity;
    let y1 = -Infinity;
    function add(x, y) {
      if (x < x0) x0 = x;
      if (x > x1) x1 = x;
      if (y < y0) y0 = y;
      if (y > y1) y1 = y;
    }
    if (state.rows) for (const row of state.rows) for (let m = 0; m < row.length; m += 2) add(row[m], row[m + 1]);
    if (state.goals) for (let m = 0; m < state.goals.length; m += 2) add(state.goals[m], state.goals[m + 1]);
    for (const poly of state.obstacles) for (const p of poly) add(p[0], p[1]);
    if (!Number.isFinite(x0)) return { x0: -1, x1: 1, y0: -1, y1: 1 };
    const pad = state.radius * 1.5 + 0.02 * Math.max(x1 - x0, y1 - y0, 1e-9);
    return { x0: x0 - pad, x1: x1 + pad, y0: y0 - pad, y1: y1 + pad };
  }

  function px(x) {
    return state.view.ox + x * state.view.scale;
  }
  function py(y) {
    return state.view.oy - y * state.view.scale;
  }

  function niceStep(span, target) {
    const raw = span / Math.max(1, target);
    const mag = Math.pow(10, Math.floor(Math.log10(raw)));
    const f = raw / mag;
    return (f < 1.5 ? 1 : f < 3.5 ? 2 : f < 7.5 ? 5 : 10) * mag;
  }

  function buildBackground() {
    const v = state.view;
    const bg = state.background || document.createElement("canvas");
    state.background = bg;
    bg.width = Math.round(v.width * v.dpr);
    bg.height = Math.round(v.height * v.dpr);
    const ctx = bg.getContext("2d");
    ctx.setTransform(v.dpr, 0, 0, v.dpr, 0, 0);
    ctx.fillStyle = "#fff";
    ctx.fillRect(0, 0, v.width, v.height);
    // Grid and axes in metres.
    const xmin = (0 - v.ox) / v.scale;
    const xmax = (v.width - v.ox) / v.scale;
    const ymin = (v.oy - v.height) / v.scale;
    const ymax = v.oy / v.scale;
    const step = niceStep(Math.max(xmax - xmin, ymax - ymin), 10);
    const digits = Math.max(0, -Math.floor(Math.log10(step) + 1e-9));
    ctx.lineWidth = 1;
    ctx.strokeStyle = "#ececec";
    ctx.fillStyle = "#555";
    ctx.font = "11px system-ui, sans-serif";
    ctx.beginPath();
    for (let x = Math.ceil(xmin / step) * step; x <= xmax; x += step) {
      ctx.moveTo(Math.round(px(x)) + 0.5, MARGIN.top);
      ctx.lineTo(Math.round(px(x)) + 0.5, v.height - MARGIN.bottom);
    }
    for (let y = Math.ceil(ymin / step) * step; y <= ymax; y += step) {
      ctx.moveTo(MARGIN.left, Math.round(py(y)) + 0.5);
      ctx.lineTo(v.width - MARGIN.right, Math.round(py(y)) + 0.5);
    }
    ctx.stroke();
    ctx.textAlign = "center";
    ctx.textBaseline = "top";
    for (let x = Math.ceil(xmin / step) * step; x <= xmax; x += step) {
      const X = px(x);
      if (X >= MARGIN.left && X <= v.width - MARGIN.right) ctx.fillText((Math.abs(x) < step / 1e6 ? 0 : x).toFixed(digits), X, v.height - MARGIN.bottom + 4);
    }
    ctx.textAlign = "right";
    ctx.textBaseline = "middle";
    for (let y = Math.ceil(ymin / step) * step; y <= ymax; y += step) {
      const Y = py(y);
      if (Y >= MARGIN.top && Y <= v.height - MARGIN.bottom) ctx.fillText((Math.abs(y) < step / 1e6 ? 0 : y).toFixed(digits), MARGIN.left - 6, Y);
    }
    ctx.textAlign = "center";
    ctx.textBaseline = "bottom";
    ctx.fillText("x [m]", (MARGIN.left + v.width - MARGIN.right) / 2, v.height - 2);
    ctx.save();
    ctx.translate(12, (MARGIN.top + v.height - MARGIN.bottom) / 2);
    ctx.rotate(-Math.PI / 2);
    ctx.textBaseline = "middle";
    ctx.fillText("y [m]", 0, 0);
    ctx.restore();
    // The world inside the axes only (a zoomed scene would cover the tick labels).
    clipToPlot(ctx);
    // Obstacles, filled.
    ctx.fillStyle = "rgba(110, 110, 110, 0.85)";
    ctx.strokeStyle = "#404040";
    for (const poly of state.obstacles) {
      ctx.beginPath();
      poly.forEach((p, k) => (k ? ctx.lineTo(px(p[0]), py(p[1])) : ctx.moveTo(px(p[0]), py(p[1]))));
      ctx.closePath();
      ctx.fill();
      ctx.stroke();
    }
    if (!state.motion) return ctx.restore();
    const n = state.n;
    const rows = state.rows;
    // Paths, one stroke per colour; steps under half a pixel are merged (zoomed-out scenes).
    ctx.lineWidth = n > 200 ? 0.5 : 1;
    ctx.globalAlpha = n > 200 ? 0.35 : 0.55;
    for (let c = 0; c < COLOURS.length; c++) {
      ctx.strokeStyle = COLOURS[c];
      ctx.beginPath();
      for (let i = c; i < n; i += COLOURS.length) {
        let X = px(rows[0][2 * i]);
        let Y = py(rows[0][2 * i + 1]);
        ctx.moveTo(X, Y);
        const last = rows.length - 1;
        for (let k = 1; k <= last; k++) {
          const x = px(rows[k][2 * i]);
          const y = py(rows[k][2 * i + 1]);
          if (k < last && Math.abs(x - X) + Math.abs(y - Y) < 0.5) continue;
          ctx.lineTo(x, y);
          X = x;
          Y = y;
        }
      }
      ctx.stroke();
    }
    ctx.globalAlpha = 1;
    // Start marks: hollow discs of the true radius (at least MIN_ROBOT_PX across); goal marks: crosses.
    const r = Math.max(state.radius * v.scale, MIN_ROBOT_PX / 2);
    ctx.strokeStyle = "#7aa6d8";
    ctx.lineWidth = 1;
    ctx.beginPath();
    const start = rows[0];
    for (let i = 0; i < n; i++) {
      robotShape(ctx, px(start[2 * i]), py(start[2 * i + 1]), r);
    }
    ctx.stroke();
    const goals = state.goals || rows[rows.length - 1];
    const g = Math.max(2, Math.min(6, r * 0.6));
    ctx.strokeStyle = "#333";
    ctx.beginPath();
    for (let i = 0; i < n; i++) {
      const X = px(goals[2 * i]);
      const Y = py(goals[2 * i + 1]);
      ctx.moveTo(X - g, Y - g);
      ctx.lineTo(X + g, Y + g);
      ctx.moveTo(X - g, Y + g);
      ctx.lineTo(X + g, Y - g);
    }
    ctx.stroke();
    ctx.restore();
  }

  function clipToPlot(ctx) {
    const v = state.view;
    ctx.save();
    ctx.beginPath();
    ctx.rect(MARGIN.left, MARGIN.top, v.width - MARGIN.left - MARGIN.right, v.height - MARGIN.top - MARGIN.bottom);
    ctx.clip();
  }

  function draw() {
    const started = performance.now();
    const v = state.view;
    const ctx = $("scene").getContext("2d");
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    if (state.background) ctx.drawImage(state.background, 0, 0);
    ctx.setTransform(v.dpr, 0, 0, v.dpr, 0, 0);
    const n = state.n;
    const pos = state.pos;
    if (state.motion && n > 0) {
      clipToPlot(ctx);
      const r = robotPixelRadius();
      const stroke = r > 3;
      ctx.lineWidth = 1;
      ctx.strokeStyle = "rgba(0, 0, 0, 0.6)";
      for (let c = 0; c < COLOURS.length; c++) {
        ctx.fillStyle = COLOURS[c];
        ctx.beginPath();
        for (let i = c; i < n; i += COLOURS.length) {
          robotShape(ctx, px(pos[2 * i]), py(pos[2 * i + 1]), r);
        }
        ctx.fill();
      }
      const c = state.closest;
      if (c) {
        const ax = px(pos[2 * c.i]);
        const ay = py(pos[2 * c.i + 1]);
        const bx = px(pos[2 * c.j]);
        const by = py(pos[2 * c.j + 1]);
        ctx.strokeStyle = CLOSEST;
        ctx.lineWidth = 2;
        ctx.beginPath();
        ctx.moveTo(ax + r + 2, ay);
        ctx.arc(ax, ay, r + 2, 0, 2 * Math.PI);
        ctx.moveTo(bx + r + 2, by);
        ctx.arc(bx, by, r + 2, 0, 2 * Math.PI);
        ctx.moveTo(ax, ay);
        ctx.lineTo(bx, by);
        ctx.stroke();
      }
      if (stroke && n <= 200) {
        ctx.strokeStyle = "rgba(0, 0, 0, 0.55)";
        ctx.lineWidth = 1;
        ctx.beginPath();
        for (let i = 0; i < n; i++) {
          robotShape(ctx, px(pos[2 * i]), py(pos[2 * i + 1]), r - 0.5);
        }
        ctx.stroke();
      }
      drawLabels(ctx, r);
      ctx.restore();
    } else state.labelled = [];
    drawSeparation();
    state.lastFrame = performance.now() - started;
  }

  /** The radius (CSS px) robots are drawn with: the true one, or MIN_ROBOT_PX / 2 at least. */
  function robotPixelRadius() {
    return Math.max(state.radius * state.view.scale, MIN_ROBOT_PX / 2);
  }

  /** Each visible robot's index on (or beside) its disc, per the labels mode. */
  function drawLabels(ctx, r) {
    const v = state.view;
    const show = state.labelMode === "on" || (state.labelMode === "auto" && 2 * r >= LABEL_MIN_PX);
    state.labelled = [];
    if (!show) return;
    const pos = state.pos;
    const inside = 2 * r >= 16; // the index fits on the disc; else beside it
    ctx.font = (inside ? Math.min(14, Math.max(10, r * 0.8)) : 10) + "px system-ui, sans-serif";
    ctx.textAlign = inside ? "center" : "left";
    ctx.textBaseline = "middle";
    ctx.lineJoin = "round";
    ctx.lineWidth = 3;
    ctx.strokeStyle = "rgba(255, 255, 255, 0.9)"; // a halo for labels beside the disc
    ctx.fillStyle = "#111";
    for (let i = 0; i < state.n && state.labelled.length < MAX_LABELS; i++) {
      const X = px(pos[2 * i]);
      const Y = py(pos[2 * i + 1]);
      if (X < MARGIN.left - r || X > v.width - MARGIN.right + r || Y < MARGIN.top - r || Y > v.height - MARGIN.bottom + r) continue;
      const tx = inside ? X : X + r + 2;
      const ty = inside ? Y : Y - r - 2;
      if (!inside) ctx.strokeText(String(i), tx, ty);
      ctx.fillText(String(i), tx, ty);
      state.labelled.push(i);
    }
  }

  function drawSeparation() {
    const canvas = $("separation");
    const dpr = state.view.dpr;
    const w = canvas.width / dpr;
    const h = canvas.height / dpr;
    const ctx = canvas.getContext("2d");
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = "#fff";
    ctx.fillRect(0, 0, w, h);
    const sep = state.separation;
    if (!sep || !state.motion) return;
    const two = 2 * state.radius;
    let top = two;
    for (const d of sep.min) if (d > top) top = d;
    top *= 1.08;
    const L = 30;
    const B = 14;
    const X = (t) => L + ((t - state.motion.t0) / (state.motion.t1 - state.motion.t0)) * (w - L - 4);
    const Y = (d) => h - B - (d / top) * (h - B - 4);
    ctx.font = "10px system-ui, sans-serif";
    ctx.fillStyle = "#555";
    ctx.textAlign = "right";
    ctx.textBaseline = "middle";
    ctx.fillText(top.toPrecision(2), L - 3, Y(top));
    ctx.fillText("2R", L - 3, Y(two));
    ctx.fillText("0", L - 3, Y(0));
    ctx.textAlign = "center";
    ctx.textBaseline = "bottom";
    ctx.fillText("t [s] \u2192 " + state.motion.t1.toFixed(2), w / 2, h);
    ctx.strokeStyle = CLOSEST;
    ctx.setLineDash([4, 3]);
    ctx.beginPath();
    ctx.moveTo(L, Y(two));
    ctx.lineTo(w - 4, Y(two));
    ctx.stroke();
    ctx.setLineDash([]);
    ctx.strokeStyle = "#1f77b4";
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    for (let s = 0; s < sep.times.length; s++) (s ? ctx.lineTo : ctx.moveTo).call(ctx, X(sep.times[s]), Y(sep.min[s]));
    ctx.stroke();
    ctx.strokeStyle = "#222";
    ctx.lineWidth = 1;
    ctx.beginPath();
    ctx.moveTo(X(state.t), 2);
    ctx.lineTo(X(state.t), h - B);
    ctx.stroke();
  }

  function updateClock() {
    const m = state.motion;
    $("clock").textContent = m
      ? "t = " + state.t.toFixed(3) + " s / makespan " + (m.t1 - m.t0).toFixed(3) + " s"
      : "t = 0.000 s / makespan –";
    $("scrub").value = String(state.t);
    $("play").innerHTML = state.playing ? "&#10074;&#10074;" : "&#9654;";
    const c = state.closest;
    $("closest").textContent = c
      ? "closest pair now: robots " + c.i + " and " + c.j + ", " + c.distance.toFixed(4) + " m apart (2R = " + (2 * state.radius).toFixed(4) + " m)"
      : "";
  }

  // ---------------------------------------------------------------- time ---------------------

  /** Move to time t (s, clamped to the plan) and draw that moment at once. */
  function seek(t) {
    const m = state.motion;
    t = Number(t);
    if (!m) {
      state.t = 0;
      state.closest = null;
    } else {
      state.t = Math.min(m.t1, Math.max(m.t0, Number.isFinite(t) ? t : m.t0));
      m.at(state.t, state.pos);
      state.closest = state.dim === 2 ? closestPair(state.pos, state.n, state.order) : null;
    }
    draw();
    updateClock();
    return state.t;
  }

  function tick(now) {
    if (!state.playing) return;
    const dt = Math.min(0.1, (now - state.wall) / 1000);
    state.wall = now;
    const next = state.t + dt * state.speed;
    seek(next);
    if (state.t >= state.motion.t1) state.playing = false;
    updateClock();
    if (state.playing) requestAnimationFrame(tick);
  }

  function play() {
    if (!state.motion) return;
    if (state.t >= state.motion.t1) seek(state.motion.t0);
    state.playing = true;
    state.wall = performance.now();
    updateClock();
    requestAnimationFrame(tick);
  }

  function pause() {
    state.playing = false;
    updateClock();
  }

  /**
   * Mean time (ms) to compute and draw one frame, over `frames` frames across the plan. Each
   * frame reads one pixel back, so the canvas is really rasterised, not only recorded.
   */
  function frameTime(frames) {
    frames = frames || 100;
    const m = state.motion;
    if (!m) return NaN;
    const ctx = $("scene").getContext("2d");
    const started = performance.now();
    for (let f = 0; f < frames; f++) {
      seek(m.t0 + ((m.t1 - m.t0) * f) / Math.max(1, frames - 1));
      ctx.getImageData(0, 0, 1, 1);
    }
    return (performance.now() - started) / frames;
  }

  /** Frames per second while playing for `ms` milliseconds (requestAnimationFrame's pace). */
  function measureFps(ms) {
    return new Promise(function (resolve) {
      if (!state.motion) return resolve(NaN);
      let frames = 0;
      const until = performance.now() + (ms || 2000);
      seek(state.motion.t0);
      state.speed = Math.max(state.speed, (state.motion.t1 - state.motion.t0) / ((ms || 2000) / 1000));
      play();
      function count(now) {
        frames += 1;
        if (now < until) requestAnimationFrame(count);
        else {
          pause();
          resolve((frames * 1000) / (ms || 2000));
        }
      }
      requestAnimationFrame(count);
    });
  }

  // ---------------------------------------------------------------- wiring -------------------

  function wire() {
    $("go").addEventListener("click", function () {
      const text = $("source").value.trim();
      if (!text) return setMessage("paste a request or a plan first", "error");
      Promise.resolve()
        .then(() => accept([{ name: "the pasted text", value: parseJson(text, "the pasted text") }]))
        .catch(report);
    });
    $("files").addEventListener("change", function (e) {
      readFiles(e.target.files).then(accept).catch(report);
    });
    const zone = document.body;
    zone.addEventListener("dragover", function (e) {
      e.preventDefault();
      $("drop-zone").classList.add("dragging");
    });
    zone.addEventListener("dragleave", () => $("drop-zone").classList.remove("dragging"));
    zone.addEventListener("drop", function (e) {
      e.preventDefault();
      $("drop-zone").classList.remove("dragging");
      const dt = e.dataTransfer;
      let work;
      if (dt && dt.files && dt.files.length) work = readFiles(dt.files);
      else {
        const text = dt ? dt.getData("text/plain") : "";
        work = Promise.resolve().then(() => [{ name: "the dropped text", value: parseJson(text, "the dropped text") }]);
      }
      work.then(accept).catch(report);
    });
    $("play").addEventListener("click", () => (state.playing ? pause() : play()));
    $("scrub").addEventListener("input", function (e) {
      pause();
      seek(Number(e.target.value));
    });
    $("speed").addEventListener("change", (e) => (state.speed = Number(e.target.value)));
    $("token").addEventListener("input", (e) => setToken(e.target.value));
    wireView();
    $("radius").addEventListener("change", function (e) {
      const r = Number(e.target.value);
      if (!(r > 0) || !state.plan) return;
      state.radius = r;
      state.radiusFromRequest = false;
      $("radius-note").textContent = "set by hand";
      renderSummary();
      layout();
      seek(state.t);
    });
    document.addEventListener("keydown", function (e) {
      if (e.code === "Space" && e.target === document.body) {
        e.preventDefault();
        state.playing ? pause() : play();
      }
    });
    if (typeof ResizeObserver !== "undefined")
      new ResizeObserver(function () {
        layout();
        seek(state.t);
      }).observe($("scene"));
    else window.addEventListener("resize", () => (layout(), seek(state.t)));
  }

  /** Wheel zooms about the cursor, a drag pans, a double-click fits; "fit" and "labels" too. */
  function wireView() {
    const canvas = $("scene");
    canvas.addEventListener(
      "wheel",
      function (e) {
        e.preventDefault();
        const unit = e.deltaMode === 1 ? 16 : e.deltaMode === 2 ? 400 : 1; // lines, pages
        const factor = Math.exp(-Math.max(-600, Math.min(600, e.deltaY * unit)) * 0.002);
        const box = canvas.getBoundingClientRect();
        zoom(factor, [e.clientX - box.left, e.clientY - box.top]);
      },
      { passive: false }
    );
    let drag = null;
    canvas.addEventListener("pointerdown", function (e) {
      if (e.button !== 0) return;
      drag = { x: e.clientX, y: e.clientY, id: e.pointerId };
      canvas.setPointerCapture(e.pointerId);
      canvas.classList.add("panning");
    });
    canvas.addEventListener("pointermove", function (e) {
      if (!drag || e.pointerId !== drag.id) return;
      const dx = e.clientX - drag.x;
      const dy = e.clientY - drag.y;
      drag.x = e.clientX;
      drag.y = e.clientY;
      if (dx || dy) pan(dx, dy);
    });
    function end(e) {
      if (!drag || e.pointerId !== drag.id) return;
      drag = null;
      canvas.classList.remove("panning");
    }
    canvas.addEventListener("pointerup", end);
    canvas.addEventListener("pointercancel", end);
    canvas.addEventListener("dblclick", fitView);
    $("fit").addEventListener("click", fitView);
    $("labels").addEventListener("change", (e) => setLabels(e.target.value));
    $("projection").addEventListener("change", (e) => setProjection(e.target.value));
    document.addEventListener("keydown", function (e) {
      if (e.target !== document.body) return;
      if (e.key === "+" || e.key === "=") zoom(1.5);
      else if (e.key === "-") zoom(1 / 1.5);
      else if (e.key === "0") fitView();
    });
  }

  /** A 3D plan's view: "top" (x, y) or "side" (x, z); the plan is loaded again, seen so. */
  function setProjection(name) {
    if (name !== "top" && name !== "side") throw new Error("view: top or side");
    state.projection = name;
    $("projection").value = name;
    if (state.plan && state.dim === 3) {
      const t = state.t;
      load(state.plan, state.request);
      seek(t);
    }
  }

  function setLabels(mode) {
    if (mode !== "auto" && mode !== "on" && mode !== "off") throw new Error("labels: auto, on or off");
    state.labelMode = mode;
    $("labels").value = mode;
    seek(state.t);
  }

  window.formationViewer = {
    load: load,
    seek: seek,
    positions: function () {
      const out = [];
      for (let i = 0; i < state.n; i++) out.push([state.pos[2 * i], state.pos[2 * i + 1]]);
      return out;
    },
    time: () => state.t,
    makespan: () => (state.motion ? state.motion.t1 - state.motion.t0 : null),
    scale: () => state.view.scale,
    toPixel: (x, y) => [px(x), py(y)],
    radius: () => state.radius,
    closestPair: () => state.closest,
    separation: () => (state.separation ? { times: Array.from(state.separation.times), min: Array.from(state.separation.min) } : null),
    plan: () => state.plan,
    request: () => state.request,
    message: () => $("message").textContent,
    play: play,
    pause: pause,
    setSpeed: function (s) {
      state.speed = Number(s);
      $("speed").value = String(s);
    },
    frameTime: frameTime,
    measureFps: measureFps,
    lastFrameTime: () => state.lastFrame,
    accept: (docs) => accept(docs).catch(report),
    zoom: function (factor, at) {
      const k = zoom(factor, at);
      redrawNow();
      return k;
    },
    pan: function (dx, dy) {
      pan(dx, dy);
      redrawNow();
    },
    fit: function () {
      fitView();
      redrawNow();
    },
    view: () => ({ scale: state.view.scale, zoom: state.camera.k, fitScale: state.fit.scale, ox: state.view.ox, oy: state.view.oy, width: state.view.width, height: state.view.height }),
    setLabels: setLabels,
    setProjection: setProjection,
    dimension: () => state.dim,
    labels: () => state.labelled.slice(),
    robotPixelRadius: robotPixelRadius,
    warnings: () => Array.from($("warnings").children, (li) => li.textContent.replace(/^\u26a0 /, "")),
  };

  wire();
  restoreToken();
  layout();
  draw();
  const embedded = $("formation-data");
  const text = embedded ? embedded.textContent.trim() : "";
  if (text) {
    try {
      const doc = JSON.parse(text);
      load(doc.plan, doc.request || null);
    } catch (err) {
      report(err);
    }
  }
})();
