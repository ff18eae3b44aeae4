// The map of a spatial task as SVG: walls, tables, blocks, the nine regions and named
// locations, the goal, the agent's path; `placeAgent` moves the agent, its focus of
// attention (the 3×3 cells around it at the current size) and the block it carries to the
// situation after step k. Names go in as text nodes.

const NS = "http://www.w3.org/2000/svg";
const DIRS = {
  "above-left": [-1, -1], left: [-1, 0], "below-left": [-1, 1], above: [0, -1],
  below: [0, 1], "above-right": [1, -1], right: [1, 0], "below-right": [1, 1],
};

function s(tag, attrs = {}, text) {
  const el = document.createElementNS(NS, tag);
  for (const [k, v] of Object.entries(attrs)) el.setAttribute(k, String(v));
  if (text !== undefined) el.append(document.createTextNode(String(text)));
  return el;
}

const rect = ([x0, y0, x1, y1], attrs) => s("rect", { x: x0, y: y0, width: x1 - x0, height: y1 - y0, ...attrs });

/** Where each block is after each step: `at[k][name] = [x, y]` (k = 0 is the start). */
function blockTimeline(map, steps) {
  const agent = map.objects.find((o) => o.kind === "agent") || { x: 0, y: 0, r: 10 };
  const start = {};
  for (const o of map.objects) if (o.kind === "block") start[o.name] = [o.x, o.y];
  // What each agent holds before each step (a coalition's agents take turns on one map).
  // Each agent of a coalition starts with what it holds (the map's `team`); one agent, as `start` says.
  const heldBy = Object.fromEntries((map.team || []).map((a) => [a.agent, a.holding ?? null]));
  const holdingBefore = steps.map((st) => {
    const h = st.agent in heldBy ? heldBy[st.agent] : map.start?.holding ?? null;
    if (st.state) heldBy[st.agent] = st.state.holding ?? null;
    return h;
  });
  const lastPut = {};
  steps.forEach((st, i) => {
    const before = holdingBefore[i];
    if (before && st.state && !st.state.holding) lastPut[before] = i;
  });
  const goalOf = Object.fromEntries((map.goal?.blocks || []).map((b) => [b.name, [b.x, b.y]]));
  const at = [start];
  steps.forEach((st, i) => {
    const now = { ...at[i] };
    const state = st.state || {};
    const held = holdingBefore[i];
    const holding = st.state ? state.holding ?? null : held;
    if (held && !holding) {
      // Put down: in front of the agent, or on its goal point when this is its last put.
      const o = map.objects.find((x) => x.name === held);
      const [dx, dy] = DIRS[state.orientation] || [0, 0];
      const n = Math.hypot(dx, dy) || 1;
      const reach = (agent.r || 10) + (o?.r || 10);
      // On the table the step names (a hand-over's table too), else as before.
      const table = map.objects.find((x) => x.kind === "table" && x.name === (st.args || [])[1]);
      now[held] = table ? [table.x, table.y]
        : lastPut[held] === i && goalOf[held] ? goalOf[held] : [state.x + (dx / n) * reach, state.y + (dy / n) * reach];
    }
    if (holding && st.state) now[holding] = [state.x, state.y];
    at.push(now);
  });
  return at;
}

/** The SVG of `map` with the path of `steps`; the parts `placeAgent` moves. */
export function drawMap(map, steps, colours = new Map()) {
  const [w, h] = map.size;
  const pad = Math.max(w, h) * 0.03;
  const font = Math.max(Math.min(w, h) / 45, 4);
  const svg = s("svg", { viewBox: `${-pad} ${-pad} ${w + 2 * pad} ${h + 2 * pad}`, role: "img", id: "map-svg" });
  svg.append(s("title", {}, "The task's map"));
  svg.append(rect([0, 0, w, h], { fill: "#fbfbf8", stroke: "#999" }));
  for (const r of map.regions || []) {
    svg.append(rect(r.rect, { fill: "none", stroke: "#ccc", "stroke-dasharray": "4 4" }));
    svg.append(s("text", { x: r.rect[0] + 3, y: r.rect[1] + font + 2, "font-size": font, fill: "#aaa" }, r.name));
  }
  for (const l of map.locations || []) {
    svg.append(rect(l.rect, { fill: "#eef4fc", stroke: "#c7d6ea" }));
    svg.append(s("text", { x: l.rect[0] + 3, y: l.rect[3] - 3, "font-size": font, fill: "#6b89b3" }, l.name));
  }
  for (const wall of map.walls || []) svg.append(rect(wall, { fill: "#555", class: "wall" }));
  // Where a coalition's agents may go: a dashed outline in each agent's colour.
  for (const c of map.capabilities || []) {
    if (!c.area.length) continue;
    const g = s("g", { class: `area ${colours.get(c.agent) || ""}`, "data-agent": c.agent });
    g.append(s("title", {}, `${c.agent}'s area`));
    for (const r of c.area) g.append(rect(r, { fill: "none", "stroke-width": font / 5, "stroke-dasharray": `${font} ${font / 2}` }));
    svg.append(g);
  }
  for (const o of map.objects) {
    if (o.kind === "table") {
      svg.append(s("circle", { cx: o.x, cy: o.y, r: o.r, fill: "#d9b98c", stroke: "#8a6a3d", class: "table" }));
      svg.append(s("text", { x: o.x, y: o.y + font / 3, "font-size": font, "text-anchor": "middle", fill: "#5a4322" }, o.name));
    } else if (o.kind === "obstacle") {
      svg.append(s("circle", { cx: o.x, cy: o.y, r: o.r, fill: "#999" }));
    }
  }
  if (map.goal?.point) {
    const [gx, gy] = map.goal.point;
    svg.append(s("circle", { cx: gx, cy: gy, r: font * 0.8, fill: "none", stroke: "#1d7a3a", "stroke-width": font / 4, class: "goal" }));
  }
  for (const b of map.goal?.blocks || []) {
    svg.append(s("circle", { cx: b.x, cy: b.y, r: font * 0.6, fill: "none", stroke: "#1d7a3a", "stroke-dasharray": "3 2" }));
  }
  const start = map.start || {};
  const pts = [[start.x, start.y], ...steps.map((st) => [st.state?.x, st.state?.y])].filter(([x, y]) => x !== undefined && y !== undefined);
  const path = s("polyline", { points: pts.map((p) => p.join(",")).join(" "), fill: "none", stroke: "#1f5fae",
    "stroke-width": font / 5, "stroke-opacity": 0.35, class: "path" });
  const walked = s("polyline", { points: "", fill: "none", stroke: "#1f5fae", "stroke-width": font / 3.5, class: "walked" });
  const focus = s("g", { class: "focus", fill: "none", stroke: "#f0b429", "stroke-width": font / 5 });
  const blocks = {};
  for (const o of map.objects.filter((x) => x.kind === "block")) {
    const g = s("g", { class: "block", "data-name": o.name });
    g.append(s("rect", { x: -o.r, y: -o.r, width: 2 * o.r, height: 2 * o.r, fill: "#c0504d", stroke: "#7a2e2c" }));
    g.append(s("text", { y: font / 3, "font-size": font, "text-anchor": "middle", fill: "#fff" }, o.name));
    blocks[o.name] = g;
  }
  const agentObj = map.objects.find((o) => o.kind === "agent") || { r: font };
  const agent = s("g", { id: "agent", class: "agent" });
  agent.append(s("circle", { r: agentObj.r, fill: "#1f5fae", stroke: "#0d3466" }));
  const heading = s("line", { x1: 0, y1: 0, x2: agentObj.r * 1.6, y2: 0, stroke: "#0d3466", "stroke-width": font / 4 });
  agent.append(heading);
  // A coalition's other agents: a marker each, in the agent's colour (`colours`: name → class).
  const acting = [...new Set(steps.filter((st) => st.state).map((st) => st.agent))];
  const others = {};
  if (acting.length > 1) {
    const first = map.start?.agent ?? acting[0];
    agent.setAttribute("class", `agent ${colours.get(first) || ""}`);
    for (const o of map.objects.filter((x) => x.kind === "agent" && x.name !== first && acting.includes(x.name))) {
      const g = s("g", { class: `agent other ${colours.get(o.name) || ""}`, "data-name": o.name, transform: `translate(${o.x} ${o.y})` });
      g.append(s("circle", { r: o.r, stroke: "#333" }));
      const hd = s("line", { x1: 0, y1: 0, x2: o.r * 1.6, y2: 0, stroke: "#333", "stroke-width": font / 4 });
      g.append(hd, s("text", { y: -o.r * 1.4, "font-size": font, "text-anchor": "middle", fill: "#333" }, o.name));
      others[o.name] = { g, heading: hd, start: [o.x, o.y], r: o.r };
    }
  }
  svg.append(path, walked, focus, ...Object.values(blocks), ...Object.values(others).map((o) => o.g), agent);
  return { svg, agent, heading, focus, walked, blocks, pts, others, timeline: blockTimeline(map, steps), r: agentObj.r };
}

/** Shows the situation after step `k` (0: the start). */
export function placeAgent(pic, map, steps, k) {
  const start = map.start || {};
  const team = Object.keys(pic.others || {}).length > 0;
  // In a coalition the marker of each agent shows its own latest situation.
  const latest = (name) => {
    for (let j = k - 1; j >= 0; j--) if (steps[j].agent === name && steps[j].state) return steps[j].state;
    return null;
  };
  for (const [name, o] of Object.entries(pic.others || {})) {
    const st = latest(name) || { x: o.start[0], y: o.start[1] };
    o.g.setAttribute("transform", `translate(${st.x} ${st.y})`);
    const [dx, dy] = DIRS[st.orientation] || [1, 0];
    const n = Math.hypot(dx, dy) || 1;
    o.heading.setAttribute("x2", String((dx / n) * o.r * 1.6));
    o.heading.setAttribute("y2", String((dy / n) * o.r * 1.6));
  }
  const first = map.start?.agent;
  const own = team ? latest(first) : null;
  const st = k === 0 ? { ...start, cell: steps[0]?.state?.cell }
    : team ? { ...(own || start), cell: steps[k - 1].state?.cell } : steps[k - 1].state || {};
  const x = st.x ?? start.x;
  const y = st.y ?? start.y;
  pic.agent.setAttribute("transform", `translate(${x} ${y})`);
  pic.agent.setAttribute("data-x", String(x));
  pic.agent.setAttribute("data-y", String(y));
  const [dx, dy] = DIRS[st.orientation] || [1, 0];
  const n = Math.hypot(dx, dy) || 1;
  pic.heading.setAttribute("x2", String((dx / n) * pic.r * 1.6));
  pic.heading.setAttribute("y2", String((dy / n) * pic.r * 1.6));
  pic.walked.setAttribute("points", pic.pts.slice(0, k + 1).map((p) => p.join(",")).join(" "));
  pic.focus.replaceChildren();
  if (st.cell) {
    const [x0, y0, x1, y1] = st.cell;
    const cw = x1 - x0;
    const ch = y1 - y0;
    for (let i = -1; i <= 1; i++) {
      for (let j = -1; j <= 1; j++) {
        pic.focus.append(rect([x0 + i * cw, y0 + j * ch, x1 + i * cw, y1 + j * ch], {
          "stroke-opacity": i === 0 && j === 0 ? 1 : 0.55 }));
      }
    }
  }
  const where = pic.timeline[Math.min(k, pic.timeline.length - 1)] || {};
  for (const [name, g] of Object.entries(pic.blocks)) {
    const p = where[name];
    if (p) g.setAttribute("transform", `translate(${p[0]} ${p[1]})`);
    g.classList.toggle("carried", st.holding === name);
  }
}
