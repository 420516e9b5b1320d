// thor-sim sweep report: tables, Plotly charts, the episode viewer (canvas), discordant pairs.
// All data is in the page (script#report-data); nothing is fetched.
"use strict";
(function () {
  const D = JSON.parse(document.getElementById("report-data").textContent);
  const $ = (id) => document.getElementById(id);
  const MISSING = -32768;
  const PAGE = 25;
  const PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
    "#7f7f7f", "#bcbd22", "#17becf", "#393b79", "#ad494a", "#637939", "#843c39"];
  const cellIndex = new Map(D.cells.map((c, i) => [c.label, i]));

  function el(tag, attrs, ...children) {
    const node = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (k === "class") node.className = v; else if (k.startsWith("on")) node.addEventListener(k.slice(2), v);
      else node.setAttribute(k, v);
    }
    for (const c of children) node.append(c instanceof Node ? c : document.createTextNode(String(c)));
    return node;
  }
  const fmt = (v, d = 2) => (v === null || v === undefined || Number.isNaN(v) ? "–" : Number(v).toFixed(d));
  const fmtP = (p) => (p === null || p === undefined ? "–" : p < 0.001 ? Number(p).toPrecision(2) : Number(p).toFixed(3));
  const ci = (v) => (!v || v[0] === null ? "–" : v[1] === null ? fmt(v[0]) : `${fmt(v[0])} [${fmt(v[1])}, ${fmt(v[2])}]`);

  // ---------------------------------------------------------------- header
  $("meta").textContent = `${D.sweep} · ${D.cells.length} cells · ${D.n_episodes} episodes · ` +
    `${Object.keys(D.traces).length} episode traces embedded (at most ${D.max_traces}) · run directory ${D.out}`;
  if (D.note) { $("note").hidden = false; $("note").textContent = D.note; }

  // ---------------------------------------------------------------- in-sample marks
  // a cell (or pair) whose predictor or policy was trained on the recordings it replays
  const inSample = (r) => (r.sample === "in-sample" ?
    { class: "in-sample", title: `in-sample: trained on ${String(r.in_sample_recordings || "").split(";").join(", ")}` } : {});
  const marked = (r, name = r.cell) => (r.sample === "in-sample" ? `${name} [in-sample]` : name);
  if (D.summary.some((r) => r.sample === "in-sample")) $("in-sample-legend").hidden = false;

  // ---------------------------------------------------------------- paired comparisons
  const shown = new Map(D.paired_metrics);
  const pairKey = (r) => `${r.cell} vs ${r.reference}`;
  const verdicts = new Map();
  for (const r of D.paired) if (r.verdict && !verdicts.has(pairKey(r))) verdicts.set(pairKey(r), r);
  for (const [key, r] of verdicts) {
    // the sentence names its label ("... : safer — ..."); the bare label only without one
    $("verdicts").append(el("li", {}, r.verdict_text || `${key}: ${r.verdict}`));
  }
  if (!D.paired.length) $("verdicts").append(el("li", {}, "No cell has a reference to compare with."));
  {
    const head = ["cell", "reference", "metric", "pairs", "mean difference [95% CI]", "n01 / n10", "McNemar p", "Holm p"];
    if (D.paired.some((r) => "verdict" in r)) head.push("verdict");
    const t = $("paired");
    t.append(el("tr", {}, ...head.map((h, i) => el("th", { class: i < 3 || i === 8 ? "text" : "" }, h))));
    for (const r of D.paired) {
      if (!shown.has(r.metric)) continue;
      const diff = r.mean_difference === null ? "–" :
        `${fmt(r.mean_difference, 3)} [${fmt(r.ci_low, 3)}, ${fmt(r.ci_high, 3)}]`;
      const cells = [r.cell, r.reference, shown.get(r.metric), fmt(r.n_pairs, 0), diff,
        r.n01 === null ? "–" : `${r.n01} / ${r.n10}`, fmtP(r.p_value), fmtP(r.p_holm)];
      if (head.length > 8) cells.push(r.verdict || "");
      cells[0] = marked(r, r.cell);
      t.append(el("tr", inSample(r), ...cells.map((c, i) => el("td", { class: i < 3 || i === 8 ? "text" : "" }, c))));
    }
  }

  // ---------------------------------------------------------------- summary (sortable)
  function sortable(table, header, rows, render) {
    let key = -1, dir = 1;
    function draw() {
      table.replaceChildren(el("tr", {}, ...header.map((h, i) => {
        const th = el("th", { class: (i === key ? (dir > 0 ? "asc" : "desc") : "") + (h.text ? " text" : "") }, h.label);
        th.addEventListener("click", () => { dir = key === i ? -dir : 1; key = i; draw(); });
        return th;
      })));
      const sorted = rows.slice();
      if (key >= 0) {
        sorted.sort((a, b) => {
          const x = header[key].value(a), y = header[key].value(b);
          if (x === y) return 0; if (x === null) return 1; if (y === null) return -1;
          return (x < y ? -1 : 1) * dir;
        });
      }
      for (const r of sorted) table.append(render(r));
    }
    draw();
  }
  {
    const header = [{ label: "cell", text: true, value: (r) => r.cell }, { label: "n", value: (r) => r.n },
      { label: "failed", value: (r) => r.failed }];
    for (const [m, label] of D.summary_metrics) header.push({ label, value: (r) => (r.values[m] ? r.values[m][0] : null) });
    sortable($("summary"), header, D.summary, (r) => el("tr", inSample(r), el("td", { class: "text" }, marked(r)),
      el("td", {}, fmt(r.n, 0)), el("td", {}, fmt(r.failed, 0)),
      ...D.summary_metrics.map(([m]) => el("td", {}, ci(r.values[m])))));
  }

  // ---------------------------------------------------------------- charts (Plotly)
  const plotConfig = { displaylogo: false, responsive: true };
  for (const [m, label] of D.paired_metrics) $("forest-metric").append(el("option", { value: m }, label));
  function forest() {
    const m = $("forest-metric").value;
    const rows = D.paired.filter((r) => r.metric === m && r.mean_difference !== null);
    const y = rows.map(pairKey);
    Plotly.react("forest", [{
      type: "scatter", mode: "markers", x: rows.map((r) => r.mean_difference), y,
      error_x: { type: "data", symmetric: false, array: rows.map((r) => r.ci_high - r.mean_difference),
        arrayminus: rows.map((r) => r.mean_difference - r.ci_low) },
      customdata: rows.map((r) => [r.n_pairs, r.n01 === null ? "–" : `${r.n01} / ${r.n10}`, fmtP(r.p_value), fmtP(r.p_holm)]),
      hovertemplate: "%{y}<br>difference %{x:.3f}<br>n = %{customdata[0]} pairs<br>n01 / n10 = %{customdata[1]}" +
        "<br>McNemar p = %{customdata[2]} (Holm %{customdata[3]})<extra></extra>",
    }], { title: { text: `paired difference (cell − reference): ${shown.get(m)}` }, margin: { l: 330, t: 50, b: 40 },
      xaxis: { zeroline: true, zerolinecolor: "#888" }, yaxis: { automargin: true, autorange: "reversed" },
      height: Math.max(200, 100 + 28 * rows.length) }, plotConfig);
  }
  $("forest-metric").addEventListener("change", forest);
  if (D.paired_metrics.length) forest();
  function bars(div, metric, title) {
    const rows = D.summary.filter((r) => r.values[metric] && r.values[metric][0] !== null);
    Plotly.newPlot(div, [{
      type: "bar", x: rows.map((r) => r.cell), y: rows.map((r) => r.values[metric][0]),
      error_y: { type: "data", symmetric: false, array: rows.map((r) => (r.values[metric][2] ?? r.values[metric][0]) - r.values[metric][0]),
        arrayminus: rows.map((r) => r.values[metric][0] - (r.values[metric][1] ?? r.values[metric][0])) },
      hovertemplate: "%{x}<br>%{y:.3f}<extra></extra>",
    }], { title: { text: title }, margin: { b: 140 }, xaxis: { automargin: true } }, plotConfig);
  }
  bars("safety", "collision", "safety: collision rate per cell (95% CI)");
  bars("distance", "min_distance_to_human", "safety: minimum distance to people per cell [m] (95% CI)");
  {
    const rows = D.summary.filter((r) => r.values.ade && r.values.ade[0] !== null && r.values.collision && r.values.collision[0] !== null);
    Plotly.newPlot("error", [{
      type: "scatter", mode: "markers+text", x: rows.map((r) => r.values.ade[0]), y: rows.map((r) => r.values.collision[0]),
      text: rows.map((r) => r.cell), textposition: "top center", cliponaxis: false,
      hovertemplate: "%{text}<br>ADE %{x:.3f} m<br>collision rate %{y:.3f}<extra></extra>",
    }], { title: { text: "forecast error vs collision rate" }, xaxis: { title: { text: "closed-loop ADE [m]" } },
      yaxis: { title: { text: "collision rate" } } }, plotConfig);
  }

  // ---------------------------------------------------------------- traces
  const decoded = new Map();
  function unpack(p) {
    const bin = atob(p.b);
    const bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    return p.t === "i4" ? new Int32Array(bytes.buffer) : new Int16Array(bytes.buffer);
  }
  function trace(ci, ep) {
    const key = `${ci}:${ep}`;
    if (decoded.has(key)) return decoded.get(key);
    const t = D.traces[key];
    if (!t) return null;
    const out = { raw: t, n: t.n, dt: t.dt, layout: D.layouts[t.layout], robotXY: unpack(t.robot_xy),
      robotH: unpack(t.robot_h), peopleXY: unpack(t.people_xy), peopleAct: unpack(t.people_act),
      nPeople: t.people_xy.s[1], fcStep: unpack(t.fc_step), fcPerson: unpack(t.fc_person), fcXY: unpack(t.fc_xy),
      horizon: t.fc_xy.s[1] || 12, planXY: unpack(t.plan_xy), planOff: t.plan_off, byStep: new Map() };
    for (let k = 0; k < out.fcStep.length; k++) {
      const s = out.fcStep[k];
      if (!out.byStep.has(s)) out.byStep.set(s, []);
      out.byStep.get(s).push(k);
    }
    decoded.set(key, out);
    return out;
  }

  // ---------------------------------------------------------------- drawing
  function draw(canvas, tr, step) {
    const ctx = canvas.getContext("2d");
    const W = canvas.width, H = canvas.height;
    ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, W, H);
    if (!tr) {
      ctx.fillStyle = "#777"; ctx.font = "16px sans-serif";
      ctx.fillText("no trace embedded for this episode", 20, H / 2);
      return;
    }
    const [x0, y0, x1, y1] = tr.layout.bounds;
    const s = Math.min((W - 20) / (x1 - x0), (H - 30) / (y1 - y0));
    const ox = (W - s * (x1 - x0)) / 2, oy = 24 + (H - 30 - s * (y1 - y0)) / 2;
    const X = (x) => ox + (x - x0) * s, Y = (y) => oy + (y1 - y) * s;
    const k = Math.min(step, tr.n - 1);
    ctx.strokeStyle = "#333"; ctx.lineWidth = 2; ctx.strokeRect(X(x0), Y(y1), s * (x1 - x0), s * (y1 - y0));
    ctx.fillStyle = "#c9c9c9";
    for (const poly of tr.layout.obstacles) {
      ctx.beginPath(); poly.forEach(([x, y], i) => (i ? ctx.lineTo(X(x), Y(y)) : ctx.moveTo(X(x), Y(y)))); ctx.closePath(); ctx.fill();
    }
    const g = tr.raw.goal;
    ctx.strokeStyle = "#0a7d32"; ctx.lineWidth = 2; ctx.beginPath(); ctx.arc(X(g[0]), Y(g[1]), tr.raw.goal_r * s, 0, 2 * Math.PI); ctx.stroke();
    ctx.beginPath(); ctx.moveTo(X(g[0]) - 5, Y(g[1])); ctx.lineTo(X(g[0]) + 5, Y(g[1])); ctx.moveTo(X(g[0]), Y(g[1]) - 5); ctx.lineTo(X(g[0]), Y(g[1]) + 5); ctx.stroke();
    // robot trail
    ctx.strokeStyle = "rgba(20,60,200,0.55)"; ctx.lineWidth = 2; ctx.beginPath();
    for (let i = 0; i <= k; i++) { const x = X(tr.robotXY[2 * i] / 100), y = Y(tr.robotXY[2 * i + 1] / 100); i ? ctx.lineTo(x, y) : ctx.moveTo(x, y); }
    ctx.stroke();
    // planned path of this state
    if (k + 1 < tr.planOff.length) {
      const a = tr.planOff[k], b = tr.planOff[k + 1];
      if (b > a) {
        ctx.setLineDash([6, 4]); ctx.strokeStyle = "#ff8c00"; ctx.lineWidth = 2; ctx.beginPath();
        ctx.moveTo(X(tr.robotXY[2 * k] / 100), Y(tr.robotXY[2 * k + 1] / 100));
        for (let i = a; i < b; i++) ctx.lineTo(X(tr.planXY[2 * i] / 100), Y(tr.planXY[2 * i + 1] / 100));
        ctx.stroke(); ctx.setLineDash([]);
      }
    }
    // people and their forecasts
    const P = tr.nPeople, pr = Math.max(2, tr.raw.person_r * s);
    const colour = (p) => { const a = tr.peopleAct[k * P + p]; return a >= 0 ? PALETTE[a % PALETTE.length] : "#888"; };
    for (const f of tr.byStep.get(k) || []) {
      const p = tr.fcPerson[f], base = (k * P + p) * 2;
      if (tr.peopleXY[base] === MISSING) continue;
      ctx.strokeStyle = colour(p); ctx.globalAlpha = 0.8; ctx.lineWidth = 1.5; ctx.beginPath();
      ctx.moveTo(X(tr.peopleXY[base] / 100), Y(tr.peopleXY[base + 1] / 100));
      for (let h = 0; h < tr.horizon; h++) {
        const q = (f * tr.horizon + h) * 2; ctx.lineTo(X(tr.fcXY[q] / 100), Y(tr.fcXY[q + 1] / 100));
      }
      ctx.stroke(); ctx.globalAlpha = 1;
    }
    for (let p = 0; p < P; p++) {
      const base = (k * P + p) * 2;
      if (tr.peopleXY[base] === MISSING) continue;
      ctx.fillStyle = colour(p); ctx.beginPath(); ctx.arc(X(tr.peopleXY[base] / 100), Y(tr.peopleXY[base + 1] / 100), pr, 0, 2 * Math.PI); ctx.fill();
    }
    // robot
    const rx = X(tr.robotXY[2 * k] / 100), ry = Y(tr.robotXY[2 * k + 1] / 100), h = tr.robotH[k] / 1000;
    ctx.fillStyle = "#1438c8"; ctx.beginPath(); ctx.arc(rx, ry, Math.max(3, tr.raw.robot_r * s), 0, 2 * Math.PI); ctx.fill();
    ctx.strokeStyle = "#fff"; ctx.lineWidth = 2; ctx.beginPath(); ctx.moveTo(rx, ry);
    ctx.lineTo(rx + Math.cos(h) * tr.raw.robot_r * s, ry - Math.sin(h) * tr.raw.robot_r * s); ctx.stroke();
    // contacts so far
    ctx.strokeStyle = "#d00000"; ctx.lineWidth = 3;
    for (const c of tr.raw.contacts) {
      if (c.step > k) continue;
      const cx = X(c.x), cy = Y(c.y);
      ctx.beginPath(); ctx.moveTo(cx - 7, cy - 7); ctx.lineTo(cx + 7, cy + 7); ctx.moveTo(cx + 7, cy - 7); ctx.lineTo(cx - 7, cy + 7); ctx.stroke();
    }
    ctx.fillStyle = "#222"; ctx.font = "14px sans-serif";
    const hit = tr.raw.contacts.filter((c) => c.step <= k).length;
    ctx.fillText(`t = ${(k * tr.dt).toFixed(1)} s · step ${k}/${tr.n - 1}${hit ? ` · ${hit} contact${hit > 1 ? "s" : ""}` : ""}`, 8, 16);
  }

  // ---------------------------------------------------------------- viewer
  const state = { a: 0, b: -1, ep: 0, t: 0, timer: null };
  const E = D.episodes;
  const rowOf = new Map(E.cell.map((c, i) => [`${c}:${E.episode[i]}`, i]));
  for (const [i, c] of D.cells.entries()) {
    $("cell-a").append(el("option", { value: i }, c.label));
    $("filter-cell").append(el("option", { value: i }, c.label));
  }
  $("cell-b").append(el("option", { value: -1 }, "— none —"));
  for (const [i, c] of D.cells.entries()) $("cell-b").append(el("option", { value: i }, c.label));
  $("filter-cell").prepend(el("option", { value: "" }, "all"));
  $("filter-cell").value = "";
  function episodesWithTraces(ci) {
    return Object.keys(D.traces).filter((k) => k.startsWith(`${ci}:`)).map((k) => Number(k.split(":")[1])).sort((x, y) => x - y);
  }
  function fillEpisodes() {
    const eps = new Set(episodesWithTraces(state.a));
    if (state.b >= 0) for (const e of episodesWithTraces(state.b)) eps.add(e);
    eps.add(state.ep);
    const sel = $("episode"); sel.replaceChildren();
    for (const e of [...eps].sort((x, y) => x - y)) {
      const both = D.traces[`${state.a}:${e}`] && (state.b < 0 || D.traces[`${state.b}:${e}`]);
      sel.append(el("option", { value: e }, `${e}${both ? "" : " (no trace)"}`));
    }
    sel.value = String(state.ep);
  }
  function caption(pane, ci) {
    const cap = pane.querySelector("figcaption");
    const i = rowOf.get(`${ci}:${state.ep}`);
    if (ci < 0) { cap.textContent = ""; return; }
    const seed = i === undefined ? "?" : E.seed[i];
    const outcome = i === undefined ? "not in this run" : E.outcome[i];
    const tr = trace(ci, state.ep);
    const extra = tr && tr.raw.identical === false ? " · re-run metrics differ from the record" : "";
    cap.replaceChildren(el("b", {}, D.cells[ci].label), ` · episode ${state.ep} (seed ${seed}) · `,
      el("span", { class: `outcome-${outcome}` }, outcome),
      i === undefined ? "" : ` · min distance ${fmt(E.min_distance_to_human[i])} m · steps ${fmt(E.episode_steps[i], 0)}`, extra);
  }
  function render() {
    const ta = trace(state.a, state.ep), tb = state.b >= 0 ? trace(state.b, state.ep) : null;
    const n = Math.max(ta ? ta.n : 1, tb ? tb.n : 1);
    const slider = $("slider");
    slider.max = String(n - 1);
    if (state.t > n - 1) state.t = n - 1;
    slider.value = String(state.t);
    const dt = (ta || tb || { dt: 0.4 }).dt;
    $("clock").textContent = `t = ${(state.t * dt).toFixed(1)} s`;
    draw($("pane-a").querySelector("canvas"), ta, state.t);
    caption($("pane-a"), state.a);
    $("pane-b").hidden = state.b < 0;
    if (state.b >= 0) { draw($("pane-b").querySelector("canvas"), tb, state.t); caption($("pane-b"), state.b); }
    $("viewer-note").textContent = ta || tb ? "" :
      `This episode is not embedded; replay it with: thor-sim episode replay ${D.out} --cell ${D.cells[state.a].label} --episode ${state.ep}`;
  }
  function open(a, b, ep) {
    stop();
    state.a = a; state.b = b; state.ep = ep; state.t = 0;
    $("cell-a").value = String(a); $("cell-b").value = String(b);
    fillEpisodes(); render();
    $("viewer-section").scrollIntoView({ behavior: "instant", block: "start" });
  }
  function stop() { if (state.timer) { clearInterval(state.timer); state.timer = null; } $("play").textContent = "play"; }
  $("play").addEventListener("click", () => {
    if (state.timer) { stop(); return; }
    if (state.t >= Number($("slider").max)) state.t = 0;
    $("play").textContent = "pause";
    const ta = trace(state.a, state.ep);
    state.timer = setInterval(() => {
      if (state.t >= Number($("slider").max)) { stop(); return; }
      state.t += 1; render();
    }, 1000 * ((ta && ta.dt) || 0.4));
  });
  $("slider").addEventListener("input", () => { state.t = Number($("slider").value); render(); });
  $("cell-a").addEventListener("change", () => { state.a = Number($("cell-a").value); fillEpisodes(); render(); });
  $("cell-b").addEventListener("change", () => { state.b = Number($("cell-b").value); fillEpisodes(); render(); });
  $("episode").addEventListener("change", () => { stop(); state.ep = Number($("episode").value); state.t = 0; render(); });
  {
    const items = [el("span", {}, el("span", { class: "swatch", style: "background:#1438c8" }), "robot (trail, heading)"),
      el("span", {}, el("span", { class: "swatch", style: "background:#ff8c00" }), "planned path (dashed)"),
      el("span", {}, el("span", { class: "swatch", style: "background:#d00000" }), "contact"),
      el("span", {}, el("span", { class: "swatch", style: "background:#0a7d32" }), "goal"),
      el("span", {}, "people coloured by action, each with its forecast:")];
    D.actions.forEach((a, i) => items.push(el("span", {}, el("span", { class: "swatch", style: `background:${PALETTE[i % PALETTE.length]}` }), a)));
    $("legend").append(...items);
  }

  // ---------------------------------------------------------------- discordant pairs
  for (const d of D.discordant) {
    const a = cellIndex.get(d.cell), b = cellIndex.get(d.reference);
    const n01 = d.episodes.filter((e) => e[1] === 1).length;
    const body = el("div", {});
    for (const [ep, cellHit] of d.episodes) {
      const ok = D.traces[`${a}:${ep}`] && D.traces[`${b}:${ep}`];
      const btn = el("button", { class: "open", type: "button", title: cellHit ? "the cell collided, the reference did not" : "the reference collided, the cell did not" },
        `episode ${ep}: ${cellHit ? "cell" : "reference"} collided${ok ? "" : " (no trace)"}`);
      btn.addEventListener("click", () => open(a, b, ep));
      body.append(btn);
    }
    if (!d.episodes.length) body.append("none: in every pair both collided or neither did");
    $("discordant").append(el("details", d.episodes.length <= 20 ? { open: "" } : {}, el("summary", {},
      `${d.cell} vs ${d.reference}: ${d.episodes.length} discordant (n01 ${n01} / n10 ${d.episodes.length - n01})`), body));
  }
  if (!D.discordant.length) $("discordant").append("No comparisons.");

  // ---------------------------------------------------------------- episode table
  let page = 0;
  function filtered() {
    const c = $("filter-cell").value, o = $("filter-outcome").value, out = [];
    for (let i = 0; i < E.cell.length; i++) {
      if ((c === "" || E.cell[i] === Number(c)) && (o === "" || E.outcome[i] === o)) out.push(i);
    }
    return out;
  }
  function table() {
    const rows = filtered(), pages = Math.max(1, Math.ceil(rows.length / PAGE));
    page = Math.min(page, pages - 1);
    $("page").textContent = `page ${page + 1} of ${pages} (${rows.length} episodes)`;
    const t = $("episodes");
    t.replaceChildren(el("tr", {}, el("th", { class: "text" }, "cell"), el("th", {}, "episode"), el("th", {}, "seed"),
      el("th", { class: "text" }, "outcome"), ...D.episode_columns.map(([, l]) => el("th", {}, l)), el("th", {}, "trace")));
    for (const i of rows.slice(page * PAGE, (page + 1) * PAGE)) {
      const has = Boolean(D.traces[`${E.cell[i]}:${E.episode[i]}`]);
      const tr = el("tr", { class: "clickable" }, el("td", { class: "text" }, D.cells[E.cell[i]].label), el("td", {}, E.episode[i]),
        el("td", {}, E.seed[i] ?? "–"), el("td", { class: `text outcome-${E.outcome[i]}` }, E.outcome[i]),
        ...D.episode_columns.map(([m]) => el("td", {}, fmt(E[m][i], m === "collision" || m === "success" || m === "episode_steps" ? 0 : 2))),
        el("td", {}, has ? "view" : "–"));
      tr.addEventListener("click", () => open(E.cell[i], state.b === E.cell[i] ? -1 : state.b, E.episode[i]));
      t.append(tr);
    }
  }
  $("filter-cell").addEventListener("change", () => { page = 0; table(); });
  $("filter-outcome").addEventListener("change", () => { page = 0; table(); });
  $("prev").addEventListener("click", () => { page = Math.max(0, page - 1); table(); });
  $("next").addEventListener("click", () => { page += 1; table(); });
  table();

  // ---------------------------------------------------------------- start
  const first = Object.keys(D.traces)[0];
  if (first) { const [a, ep] = first.split(":").map(Number); state.a = a; state.ep = ep; }
  $("cell-a").value = String(state.a); $("cell-b").value = "-1";
  fillEpisodes(); render();
  window.thorReport = { open, render, state };
})();
