// knockopt report: draws the page from the JSON in <script id="data">. No network, no
// libraries; works from a file:// URL. The cost-weighted pick below is the library's
// formula (knockopt::optimize::validate::pick), in the same order of operations.
"use strict";
(function () {
  const D = JSON.parse(document.getElementById("data").textContent);
  const SVGNS = "http://www.w3.org/2000/svg";
  const root = document.getElementById("report");

  function h(tag, attrs, parent, text) {
    const svg = ["svg", "g", "line", "path", "circle", "text", "rect", "polyline", "title"].includes(tag);
    const e = svg ? document.createElementNS(SVGNS, tag) : document.createElement(tag);
    for (const k in attrs || {}) e.setAttribute(k, attrs[k]);
    if (text !== undefined) e.textContent = text;
    if (parent) parent.appendChild(e);
    return e;
  }
  function num(x, p) {
    if (x === null || x === undefined || !isFinite(x)) return "-";
    if (p === undefined) {
      const a = Math.abs(x);
      p = a >= 100 ? 0 : a >= 10 ? 1 : a >= 1 ? 2 : a >= 0.1 ? 3 : 4;
    }
    return x.toFixed(p);
  }
  function tickText(v) {
    const a = Math.abs(v);
    if (a === 0) return "0";
    if (a >= 1e5 || a < 1e-3) return v.toExponential(0);
    return String(Number(v.toPrecision(3)));
  }

  // ---- axes -------------------------------------------------------------------------
  function scale(lo, hi, log, a, b) {
    if (!(hi > lo)) { const m = lo; lo = m - (log ? m / 2 : 0.5 + Math.abs(m) * 0.05); hi = m + (log ? m : 0.5 + Math.abs(m) * 0.05); }
    if (log) {
      const l0 = Math.log10(lo), l1 = Math.log10(hi), pad = 0.04 * (l1 - l0);
      const L0 = l0 - pad, L1 = l1 + pad;
      const f = (v) => a + (Math.log10(v) - L0) / (L1 - L0) * (b - a);
      const ticks = [];
      const d0 = Math.floor(L0), d1 = Math.ceil(L1);
      const mult = d1 - d0 <= 2 ? [1, 2, 5] : d1 - d0 <= 4 ? [1, 3] : [1];
      for (let d = d0; d <= d1; d++) for (const m of mult) {
        const v = m * Math.pow(10, d);
        if (Math.log10(v) >= L0 && Math.log10(v) <= L1) ticks.push(v);
      }
      return { f, ticks, lo: Math.pow(10, L0), hi: Math.pow(10, L1) };
    }
    const pad = 0.04 * (hi - lo), L0 = lo - pad, L1 = hi + pad;
    const f = (v) => a + (v - L0) / (L1 - L0) * (b - a);
    const raw = (L1 - L0) / 5, p = Math.pow(10, Math.floor(Math.log10(raw)));
    const step = [1, 2, 5, 10].map((m) => m * p).find((s) => s >= raw);
    const ticks = [];
    for (let v = Math.ceil(L0 / step) * step; v <= L1 + 1e-12; v += step) ticks.push(Math.abs(v) < step * 1e-9 ? 0 : v);
    return { f, ticks, lo: L0, hi: L1 };
  }
  // Log scale when the positive values span more than a factor 30.
  function wantsLog(vals) {
    const p = vals.filter((v) => v > 0 && isFinite(v));
    if (p.length < 2 || p.length < vals.filter(isFinite).length) return false;
    return Math.max(...p) / Math.min(...p) > 30;
  }
  function chart(parent, opt) {
    // opt: {w, hgt, caption, xl, yl, xs: [lo,hi,log], ys: [...], id}
    const W = opt.w, H = opt.hgt, m = { l: 58, r: 12, t: 22, b: 40 };
    const svg = h("svg", { width: W, height: H, class: "panel", id: opt.id || "" }, parent);
    const x = scale(opt.xs[0], opt.xs[1], opt.xs[2], m.l, W - m.r);
    const y = scale(opt.ys[0], opt.ys[1], opt.ys[2], H - m.b, m.t);
    const g = h("g", { class: "grid" }, svg);
    const ax = h("g", { class: "axis" }, svg);
    for (const t of x.ticks) {
      const px = x.f(t);
      h("line", { x1: px, x2: px, y1: m.t, y2: H - m.b }, g);
      h("text", { x: px, y: H - m.b + 14, "text-anchor": "middle" }, ax, opt.xint ? String(Math.round(t)) : tickText(t));
    }
    for (const t of y.ticks) {
      const py = y.f(t);
      h("line", { x1: m.l, x2: W - m.r, y1: py, y2: py }, g);
      h("text", { x: m.l - 5, y: py + 4, "text-anchor": "end" }, ax, opt.yint ? String(Math.round(t)) : tickText(t));
    }
    h("rect", { x: m.l, y: m.t, width: W - m.l - m.r, height: H - m.t - m.b, fill: "none", stroke: "#888" }, ax);
    h("text", { x: (m.l + W - m.r) / 2, y: 14, "text-anchor": "middle", class: "cap" }, svg, opt.caption);
    h("text", { x: (m.l + W - m.r) / 2, y: H - 6, "text-anchor": "middle" }, svg, opt.xl + (opt.xs[2] ? " (log)" : ""));
    h("text", { x: 12, y: (m.t + H - m.b) / 2, "text-anchor": "middle", transform: `rotate(-90 12 ${(m.t + H - m.b) / 2})` }, svg, opt.yl + (opt.ys[2] ? " (log)" : ""));
    // Everything drawn on the data layer is clipped to the plotting area.
    const cid = "clip-" + Math.random().toString(36).slice(2);
    const defs = document.createElementNS(SVGNS, "defs");
    const cp = document.createElementNS(SVGNS, "clipPath");
    cp.setAttribute("id", cid);
    h("rect", { x: m.l, y: m.t, width: W - m.l - m.r, height: H - m.t - m.b }, cp);
    defs.appendChild(cp);
    svg.appendChild(defs);
    const data = h("g", { "clip-path": `url(#${cid})` }, svg);
    return { svg, data, x, y };
  }
  function range(vals) {
    const f = vals.filter((v) => isFinite(v));
    return [Math.min(...f), Math.max(...f)];
  }

  // ---- front reports (optimize, tune, demo) ----------------------------------------
  function front() {
    const C = D.candidates;
    const off = D.off_reversals_per_hour;
    h("h1", {}, root, `${D.loop}: validated Pareto front`);
    h("p", { class: "sub" }, root,
      `${D.software}; problem ${D.problem}; ${C.length} validated settings, ${D.front.length} on the validated front; ` +
      `figures are means over ${D.seeds.validation} validation scenarios (spreads: p10-p90 over scenarios, 90 % interval of the mean); ` +
      `marked settings also on ${D.seeds.holdout} hold-out seeds. Knocker off: ${num(off, 1)} reversals/h.`);
    const ok = C.filter((c) => c.ok);
    const ise = ok.map((c) => c.val.ise.mean).concat([1]);
    const rev = ok.map((c) => c.val.rev.mean).concat([off]);
    const en = ok.map((c) => c.energy);
    // Energy on a log axis when it spans decades (the knocker-off point, energy 0, is then
    // left out of the energy panels).
    const enLog = wantsLog(en);
    const iseR = range(ise), revR = range(rev), enR = range(enLog ? en : en.concat([0]));
    const revLog = wantsLog(rev);
    const panels = h("div", { class: "panels" }, root);
    const defs = [
      { id: "p-wear", caption: "quality against wear", xl: "stem reversals per hour", yl: "ISE_knocker / ISE_PI", xv: (c) => c.val.rev.mean, yv: (c) => c.val.ise.mean, xs: [revR[0], revR[1], revLog], ys: [iseR[0], iseR[1], true], off: [off, 1] },
      { id: "p-energy", caption: "quality against energy", xl: `pulse energy a·tau (%·${D.time_unit})`, yl: "ISE_knocker / ISE_PI", xv: (c) => c.energy, yv: (c) => c.val.ise.mean, xs: [enR[0], enR[1], enLog], ys: [iseR[0], iseR[1], true], off: [0, 1] },
      { id: "p-wear-energy", caption: "wear against energy", xl: `pulse energy a·tau (%·${D.time_unit})`, yl: "stem reversals per hour", xv: (c) => c.energy, yv: (c) => c.val.rev.mean, xs: [enR[0], enR[1], enLog], ys: [revR[0], revR[1], revLog], off: [0, off] },
    ];
    const dots = {};
    const rings = [];
    const markColour = { "paper heuristic": "#ff7f0e", "Hägglund defaults": "#9467bd", knee: "#000", "cost-weighted pick": "#8c564b" };
    for (const p of defs) {
      const ch = chart(panels, { w: 400, hgt: 330, caption: p.caption, xl: p.xl, yl: p.yl, xs: p.xs, ys: p.ys, id: p.id });
      // Not-confirmed settings first, the front on top.
      const order = ok.slice().sort((a, b) => (a.front === b.front ? 0 : a.front ? 1 : -1));
      for (const c of order) {
        const e = h("circle", { cx: ch.x.f(p.xv(c)), cy: ch.y.f(p.yv(c)), r: c.front ? 4.5 : 3, class: "pt " + (c.front ? "front" : "other"), "data-k": c.k }, ch.data);
        const t = h("title", {}, e, `${c.front ? "front" : "not confirmed"}: a = ${num(c.a, 4)} %, tau = ${c.tau}, hk = ${c.hk} samples`);
        void t;
        e.addEventListener("mouseenter", () => show(c.k, false));
        e.addEventListener("mouseleave", () => show(pinned, false));
        e.addEventListener("click", () => show(c.k, true));
        (dots[c.k] = dots[c.k] || []).push(e);
        for (const m of c.marks) if (markColour[m]) h("circle", { cx: ch.x.f(p.xv(c)), cy: ch.y.f(p.yv(c)), r: 8, class: "mark", stroke: markColour[m] }, ch.data);
      }
      if (!p.xs[2] || p.off[0] > 0) h("circle", { cx: ch.x.f(p.off[0]), cy: ch.y.f(p.off[1]), r: 5, class: "pt off" }, ch.data).appendChild(h("title", {}, null, "knocker off"));
      rings.push({ ring: h("circle", { r: 9, class: "ring", visibility: "hidden" }, ch.data), p, ch });
    }
    const lg = h("div", { class: "legend" }, root);
    const sw = (col, txt, ring) => { const s = h("span", {}, lg); h("span", { class: "sw", style: ring ? `border:2px solid ${col}; background:none; width:9px; height:9px` : `background:${col}` }, s); s.appendChild(document.createTextNode(txt)); };
    sw("#3b6fb6", "validated front");
    sw("#bbb", "not confirmed on validation");
    sw("#000", "knocker off");
    for (const m in markColour) if (C.some((c) => c.marks.includes(m))) sw(markColour[m], m + " (run's costs)", true);
    sw("#2ca02c", "pick at the costs below (live)", true);
    h("p", { class: "note" }, root, "Hover a point to see it, click to keep it. All three projections are linked.");

    // Costs: the live pick.
    const cb = h("div", { class: "costs" }, root);
    h("b", {}, cb, "Your costs: ");
    const l1 = h("label", {}, cb, "value of quality per hour (cost of the knocker-off loop's variability, currency/h) ");
    const vin = h("input", { id: "value-per-hour", type: "number", min: "0", step: "any", value: String(D.costs.variability_per_hour ?? 0) }, l1);
    const l2 = h("label", {}, cb, "cost per 1,000 reversals (currency) ");
    const cin = h("input", { id: "cost-per-1000", type: "number", min: "0", step: "any", value: String(D.costs.per_1000_reversals) }, l2);
    const pk = h("div", { style: "margin-top:6px" }, cb);
    h("span", {}, pk, "pick: ");
    const pickEl = h("span", { id: "pick" }, pk);
    const pickNote = h("div", { class: "note" }, cb,
      "The pick minimises value × ISE ratio + cost per 1,000 × reversals/h / 1000 over the validated front (validation means) and " +
      "recommends the knocker off when no setting is cheaper than the knocker-off loop (ratio 1 at its own reversal rate); the library's rule." +
      (D.costs.max_reversals_per_hour !== null && D.costs.max_reversals_per_hour !== undefined ? ` The run itself used a reversal budget of ${D.costs.max_reversals_per_hour}/h instead.` : "") +
      (D.costs.worst_band ? " The run itself judged each setting at its costliest band scenario (worst_band); this live pick uses the means pooled over the scenarios." : ""));
    void pickNote;

    const row = h("div", { class: "row" }, root);
    const det = h("div", { id: "details" }, row);
    const tr = h("div", { id: "trace" }, row);

    // Front table.
    h("h2", {}, root, "Validated front");
    const tbl = h("table", { id: "front-table" }, root);
    const hd = h("tr", {}, h("thead", {}, tbl));
    for (const t of ["a (%)", "tau (samples)", "hk (samples)", "ISE ratio", "p10-p90", "reversals/h", "p10-p90", "a·tau", "cost/h at your costs", "marks"]) h("th", {}, hd, t);
    const tb = h("tbody", {}, tbl);
    const rows = {};
    for (const k of D.front) {
      const c = C[k];
      const r = h("tr", { "data-k": k }, tb);
      for (const v of [num(c.a, 4), c.tau, c.hk, num(c.val.ise.mean, 4), `${num(c.val.ise.p10, 4)}-${num(c.val.ise.p90, 4)}`, num(c.val.rev.mean, 1), `${num(c.val.rev.p10, 0)}-${num(c.val.rev.p90, 0)}`, num(c.energy, 3), "", c.marks.join("; ")]) h("td", {}, r, String(v));
      r.classList.add("front-row");
      r.addEventListener("click", () => show(k, true));
      rows[k] = r;
    }

    let pinned = D.recommended;
    let current = null;
    function hourly(c, q, c1000) { return c1000 * c.val.rev.mean / 1000 + q * c.val.ise.mean; }
    function livePick() {
      const q = Math.max(0, parseFloat(vin.value) || 0);
      const c1000 = Math.max(0, parseFloat(cin.value) || 0);
      const offCost = c1000 * off / 1000 + q * 1;
      let best = null, bestCost = Infinity;
      for (const k of D.front) {
        const cost = hourly(C[k], q, c1000);
        if (cost < bestCost || (cost === bestCost && k < best)) { best = k; bestCost = cost; }
        rows[k].children[8].textContent = num(cost, 4);
        rows[k].classList.remove("pick");
      }
      const pick = best !== null && bestCost < offCost ? best : null;
      pickEl.setAttribute("data-k", pick === null ? "off" : String(pick));
      if (pick === null) {
        pickEl.textContent = `knocker off (${num(offCost, 4)}/h; cheapest setting ${best === null ? "-" : num(bestCost, 4) + "/h"})`;
        for (const r of rings) r.ring.setAttribute("visibility", "hidden");
      } else {
        const c = C[pick];
        pickEl.textContent = `a = ${num(c.a, 4)} %, tau = ${c.tau}, hk = ${c.hk} samples: ${num(bestCost, 4)}/h against ${num(offCost, 4)}/h knocker off (saves ${num(offCost - bestCost, 4)}/h)`;
        rows[pick].classList.add("pick");
        for (const r of rings) {
          r.ring.setAttribute("cx", r.ch.x.f(r.p.xv(c)));
          r.ring.setAttribute("cy", r.ch.y.f(r.p.yv(c)));
          r.ring.setAttribute("visibility", "visible");
        }
      }
      return pick;
    }
    vin.addEventListener("input", livePick);
    cin.addEventListener("input", livePick);
    vin.addEventListener("change", livePick);
    cin.addEventListener("change", livePick);

    function figs(f) {
      return `${num(f.ise.mean, 4)} [p10-p90 ${num(f.ise.p10, 4)}-${num(f.ise.p90, 4)}; 90 % interval ${num(f.ise.ci90[0], 4)}-${num(f.ise.ci90[1], 4)}]`;
    }
    function revs(f) {
      return `${num(f.rev.mean, 1)} [p10-p90 ${num(f.rev.p10, 0)}-${num(f.rev.p90, 0)}; 90 % interval ${num(f.rev.ci90[0], 0)}-${num(f.rev.ci90[1], 0)}]`;
    }
    function show(k, pin) {
      if (pin) pinned = k;
      if (current !== null) {
        for (const e of dots[current] || []) e.classList.remove("sel");
        if (rows[current]) rows[current].classList.remove("sel");
      }
      current = k;
      det.innerHTML = "";
      tr.innerHTML = "";
      if (k === null || k === undefined) { h("p", { class: "note" }, det, "No setting recommended: hover a point."); return; }
      for (const e of dots[k] || []) e.classList.add("sel");
      if (rows[k]) rows[k].classList.add("sel");
      const c = C[k];
      h("h2", {}, det, `Setting ${k}${c.marks.length ? " (" + c.marks.join(", ") + ")" : ""}`);
      const t = h("table", { id: "setting" }, det);
      const line = (a, b) => { const r = h("tr", {}, t); h("td", { class: "l" }, r, a); h("td", { class: "l" }, r, b); };
      line("amplitude a", `${num(c.a, 4)} % of span`);
      line("pulse width tau", `${c.tau} samples (${num(c.tau_t, 3)} ${D.time_unit})`);
      line("period hk", `${c.hk} samples (${num(c.hk_t, 3)} ${D.time_unit})`);
      line("pulse energy a·tau", `${num(c.energy, 4)} %·${D.time_unit}`);
      line("status", c.front ? "on the validated front" + (c.note ? ` (${c.note})` : "") : "not confirmed: " + (c.note || "dominated on validation"));
      line("training ISE ratio", num(c.train.ise, 4));
      line("validation ISE ratio", c.ok ? figs(c.val) : c.val_status);
      if (c.hold) line(`hold-out ISE ratio (${D.seeds.holdout} seeds)`, figs(c.hold));
      line("training reversals/h", num(c.train.rev, 1));
      line("validation reversals/h", c.ok ? revs(c.val) : "-");
      if (c.hold) line("hold-out reversals/h", revs(c.hold));
      traces(k);
    }
    function traces(k) {
      const T = D.traces;
      if (!T) return;
      const m = T.members[String(k)];
      if (!m) { h("p", { class: "note" }, tr, "No trace: traces are written for the validated front and the marked settings."); return; }
      h("h2", {}, tr, `Trace on ${T.scenario}`);
      const sig = [["PV", "pv"], ["OP (PI output, % of span)", "op"], ["stem (% of span)", "stem"]];
      for (const [name, key] of sig) {
        const vals = m[key].concat(T.off[key]);
        const r = range(vals);
        const ch = chart(tr, { w: 470, hgt: 150, caption: name, xl: `t (${D.time_unit})`, yl: "", xs: [T.t[0], T.t[T.t.length - 1], false], ys: [r[0], r[1], false], id: "trace-" + key });
        const pl = (v, col, w) => h("polyline", { fill: "none", stroke: col, "stroke-width": w, points: v.map((y, i) => `${ch.x.f(T.t[i]).toFixed(1)},${ch.y.f(y).toFixed(1)}`).join(" ") }, ch.data);
        pl(T.off[key], "#999", 1.2);
        pl(m[key], "#d62728", 1.2);
      }
      h("div", { class: "legend" }, tr).innerHTML = '<span><span class="sw" style="background:#d62728"></span>this setting</span><span><span class="sw" style="background:#999"></span>knocker off (same noise)</span>';
      if (T.stride > 1) h("p", { class: "note" }, tr, `one sample in ${T.stride} drawn`);
    }
    livePick();
    show(pinned, true);
    document.body.setAttribute("data-ready", "1");
  }

  // ---- batch summary ----------------------------------------------------------------
  function batch() {
    h("h1", {}, root, `Batch: ${D.rows.length} loops`);
    const saved = D.rows.filter((r) => r.saved_per_hour !== null && r.saved_per_hour > 0);
    const total = saved.reduce((s, r) => s + r.saved_per_hour, 0);
    h("p", { class: "sub", id: "batch-summary" }, root,
      `${D.software}. ${saved.length} loops with a recommended setting that saves cost, ${num(total, 2)}/h in all at the batch's costs. ` +
      "Sort by saved cost to see which valves to compensate first, by wear rate (reversals per hour with the knocker) to see which valves the knocker would wear fastest and are the first to repair.");
    const cols = [
      ["id", "loop", "l"], ["process", "process", "l"], ["valve", "valve / verdict", "l"], ["d", "d (%)"],
      ["setting", "recommended a (%), tau, hk", "l"], ["ise_ratio", "ISE ratio"], ["reversals_per_hour", "wear: reversals/h"],
      ["off_reversals_per_hour", "knocker off reversals/h"], ["cost_per_hour", "cost/h"], ["off_cost_per_hour", "knocker off cost/h"],
      ["saved_per_hour", "saved/h"], ["basis", "basis", "l"], ["status", "status", "l"],
    ];
    const tbl = h("table", { id: "loops", class: "sortable" }, root);
    const hr = h("tr", {}, h("thead", {}, tbl));
    const tb = h("tbody", {}, tbl);
    const ths = cols.map(([key, name, l]) => { const th = h("th", { "data-key": key, class: l || "" }, hr, name); th.addEventListener("click", () => sortBy(key)); return th; });
    let sortKey = "saved_per_hour", dir = -1;
    function val(r, key) { return key === "setting" ? r.a : r[key]; }
    function sortBy(key) {
      if (key === sortKey) dir = -dir; else { sortKey = key; dir = typeof D.rows.find((r) => r[key] !== null)?.[key] === "string" ? 1 : -1; }
      draw();
    }
    function draw() {
      const rows = D.rows.slice().sort((a, b) => {
        const x = val(a, sortKey), y = val(b, sortKey);
        if (x === y) return a.id < b.id ? -1 : 1;
        if (x === null || x === undefined) return 1;
        if (y === null || y === undefined) return -1;
        return (x < y ? -1 : 1) * dir;
      });
      tb.innerHTML = "";
      for (const r of rows) {
        const tr = h("tr", { "data-id": r.id }, tb);
        for (const [key, , l] of cols) {
          let v = r[key];
          if (typeof v === "number") v = key === "d" || key === "ise_ratio" ? num(v, 4) : key.includes("cost") || key.includes("saved") ? num(v, 3) : num(v, 0);
          if (key === "setting") v = r.a === null ? (r.status === "ok" ? "no knocker" : "-") : `${num(r.a, 4)}, ${r.tau}, ${r.hk}`;
          h("td", { class: l || "" }, tr, v === null || v === undefined ? "-" : String(v));
        }
      }
      for (const th of ths) {
        th.classList.remove("sorted-asc", "sorted-desc");
        if (th.getAttribute("data-key") === sortKey) th.classList.add(dir > 0 ? "sorted-asc" : "sorted-desc");
      }
    }
    draw();
    document.body.setAttribute("data-ready", "1");
  }

  function text() {
    h("h1", {}, root, D.title);
    h("p", { class: "sub" }, root, D.summary);
    h("pre", {}, root, D.text);
    document.body.setAttribute("data-ready", "1");
  }

  ({ front, batch, text })[D.kind]();
})();
