// hiermap's web page: plans, their steps and explanations, the spatial map with the agent
// moving step by step, precedents, and a form to submit tasks. Plain DOM: every text a user
// or a task supplied goes in as a text node (never as HTML), so a task named `<script>`
// shows as text.

import { drawMap, placeAgent } from "./map.js";

const main = document.getElementById("main");
const STATUSES = ["queued", "running", "solved", "unsolvable", "timeout", "cancelled", "failed", "interrupted", "unverified"];
const KINDS = [["pddl", "PDDL"], ["spatial", "spatial"], ["multi-agent", "multi-agent"]];
let leaving = []; // what the current view must close when another replaces it (streams, timers)

/** An element: `h("a", {href: "/"}, "text", child)`; strings become text nodes. */
export function h(tag, attrs = {}, ...children) {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === undefined || v === null || v === false) continue;
    if (k.startsWith("on")) el.addEventListener(k.slice(2), v);
    else if (k === "dataset") Object.assign(el.dataset, v);
    else el.setAttribute(k, v === true ? "" : String(v));
  }
  for (const c of children.flat(Infinity)) {
    if (c === undefined || c === null || c === false) continue;
    el.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return el;
}

const link = (href, ...children) => h("a", { href, "data-link": true }, ...children);
const badge = (status) => h("span", { class: `badge ${status}` }, status);
const ms = (x) => (typeof x === "number" ? (x < 10 ? x.toFixed(2) : x.toFixed(0)) + " ms" : "");

class ApiError extends Error {
  constructor(status, body) {
    super(body?.error?.message || `HTTP ${status}`);
    this.status = status;
    this.body = body;
  }
}

async function api(path, opts = {}) {
  const res = await fetch(path, { headers: { accept: "application/json", ...(opts.headers || {}) }, ...opts });
  const text = await res.text();
  let body = null;
  try { body = text ? JSON.parse(text) : null; } catch { body = null; }
  if (!res.ok) throw new ApiError(res.status, body);
  return { status: res.status, body };
}

function show(...nodes) {
  for (const close of leaving) close();
  leaving = [];
  main.replaceChildren(...nodes.flat().filter((n) => n !== null && n !== undefined && n !== false));
}

function failure(e) {
  return h("p", { class: "error", role: "alert" }, e instanceof Error ? e.message : String(e));
}

// ---- routing ---------------------------------------------------------------------------

const routes = [
  [/^\/$/, plansView],
  [/^\/plans\/(\d+)$/, planView],
  [/^\/precedents$/, precedentsView],
  [/^\/precedents\/([^/]+)$/, precedentView],
  [/^\/submit$/, submitView],
];

export function go(path) {
  history.pushState(null, "", path);
  route();
}

async function route() {
  const url = new URL(location.href);
  for (const [re, view] of routes) {
    const m = url.pathname.match(re);
    if (m) {
      try {
        await view(decodeURIComponent(m[1] || ""), url.searchParams);
      } catch (e) {
        show(h("h1", {}, "Something went wrong"), failure(e));
      }
      main.focus({ preventScroll: true });
      return;
    }
  }
  show(h("h1", {}, "Not found"), h("p", {}, "No page here. ", link("/", "See the plans.")));
}

document.addEventListener("click", (ev) => {
  const a = ev.target.closest("a[data-link]");
  if (!a || ev.ctrlKey || ev.metaKey || ev.shiftKey || ev.button !== 0) return;
  ev.preventDefault();
  go(a.getAttribute("href"));
});
window.addEventListener("popstate", route);

// ---- plans list ------------------------------------------------------------------------

async function plansView(_, params) {
  const status = params.get("status") || "";
  const kind = params.get("kind") || "";
  const q = params.get("q") || "";
  const query = new URLSearchParams();
  if (status) query.set("status", status);
  if (kind) query.set("kind", kind);
  if (q) query.set("q", q);
  query.set("limit", "50");
  if (params.get("cursor")) query.set("cursor", params.get("cursor"));
  const { body } = await api(`/api/plans?${query}`);

  const filters = h("form", { class: "filters", role: "search", onsubmit: (ev) => {
    ev.preventDefault();
    const f = new FormData(ev.target);
    const next = new URLSearchParams();
    for (const k of ["status", "kind", "q"]) if (f.get(k)) next.set(k, f.get(k));
    go(`/?${next}`);
  } },
    h("label", {}, "Status", h("select", { name: "status" }, h("option", { value: "" }, "any"),
      STATUSES.map((s) => h("option", { value: s, selected: s === status }, s)))),
    h("label", {}, "Kind", h("select", { name: "kind" }, h("option", { value: "" }, "any"),
      KINDS.map(([v, t]) => h("option", { value: v, selected: v === kind }, t)))),
    h("label", {}, "Name contains", h("input", { name: "q", type: "search", value: q })),
    h("button", { type: "submit" }, "Filter"));

  const rows = body.plans.map((p) => {
    const st = h("td", {}, badge(p.status));
    const row = h("tr", { dataset: { id: p.id } },
      h("td", { class: "num" }, link(`/plans/${p.id}`, `#${p.id}`)),
      st,
      h("td", {}, p.kind),
      h("td", {}, link(`/plans/${p.id}`, p.name || "(no name)")),
      h("td", { class: "num" }, p.length),
      h("td", { class: "num" }, ms(p.planning_ms)),
      h("td", {}, p.reused ? "reused" : ""),
      h("td", { class: "muted hide-narrow" }, p.created_at.replace("T", " ").replace(/\.\d+Z$/, "")));
    if (p.status === "queued" || p.status === "running") follow(p.id, (s) => st.replaceChildren(badge(s)));
    return row;
  });

  show(
    h("h1", {}, "Plans"),
    filters,
    rows.length
      ? h("div", { class: "table-wrap" }, h("table", {},
          h("thead", {}, h("tr", {}, ["Id", "Status", "Kind", "Task", "Steps", "Planning", "Experience", "Posted"].map(
            (t, i) => h("th", { class: [0, 4, 5].includes(i) ? "num" : i === 7 ? "hide-narrow" : null, scope: "col" }, t)))),
          h("tbody", {}, rows)))
      : h("p", { class: "muted" }, "No plans yet. ", link("/submit", "Submit a task.")),
    body.next_cursor
      ? h("p", {}, link(`/?${new URLSearchParams({ ...Object.fromEntries(query), cursor: body.next_cursor })}`, "Older plans →"))
      : null,
  );
}

/** Follows a live plan's events; `onStatus` gets each status, `onProgress` each progress. */
function follow(id, onStatus, onProgress) {
  const es = new EventSource(`/api/plans/${id}/events`);
  const read = (ev) => { try { return JSON.parse(ev.data); } catch { return {}; } };
  es.addEventListener("state", (ev) => {
    const d = read(ev);
    if (d.status) onStatus(d.status, d);
    if (d.progress && onProgress) onProgress(d.progress);
  });
  es.addEventListener("progress", (ev) => onProgress && onProgress(read(ev)));
  es.addEventListener("done", (ev) => { const d = read(ev); es.close(); onStatus(d.status, d, true); });
  es.onerror = () => es.close();
  leaving.push(() => es.close());
  return es;
}

// ---- one plan --------------------------------------------------------------------------

async function planView(id) {
  const { body: plan } = await api(`/api/plans/${id}`);
  const live = plan.status === "queued" || plan.status === "running";
  const steps = plan.steps || [];
  const stats = plan.stats || {};

  const summary = h("dl", { class: "summary" },
    h("dt", {}, "Status"), h("dd", {}, badge(plan.status)),
    h("dt", {}, "Kind"), h("dd", {}, plan.coalition ? `multi-agent (${plan.kind})` : plan.kind || ""),
    plan.domain ? [h("dt", {}, "Domain"), h("dd", {}, plan.domain)] : null,
    plan.problem ? [h("dt", {}, "Problem"), h("dd", {}, plan.problem)] : null,
    h("dt", {}, "Posted"), h("dd", {}, plan.created_at || ""),
    steps.length || !live ? [h("dt", {}, "Steps"), h("dd", {}, String(steps.length))] : null,
    stats.cost !== undefined ? [h("dt", {}, "Cost"), h("dd", {}, String(stats.cost))] : null,
    stats.planning_ms !== undefined ? [h("dt", {}, "Planning time"), h("dd", {}, ms(stats.planning_ms))] : null,
    stats.reused !== undefined ? [h("dt", {}, "Experience"), h("dd", {},
      stats.reused ? ["reused ", (stats.precedents_used || []).map((p, i) => [i ? ", " : "", link(`/precedents/${encodeURIComponent(p)}`, p)])]
        : "planned without a precedent")] : null,
    plan.error ? [h("dt", {}, "Error"), h("dd", {}, plan.error)] : null,
  );

  const parts = [h("h1", {}, plan.name || `Plan ${id}`), summary];
  if (plan.explanation) parts.push(h("p", { class: "explanation" }, plan.explanation));

  if (live) {
    const progress = h("div", { class: "progress", role: "status", "aria-live": "polite" }, `The plan is ${plan.status}…`);
    const cancel = h("button", { class: "secondary", type: "button", onclick: async () => {
      cancel.disabled = true;
      try { await api(`/api/plans/${id}/cancel`, { method: "POST" }); } catch (e) { progress.replaceChildren(failure(e)); }
    } }, "Cancel");
    // The plan's page again once it is done; progress meanwhile.
    follow(id, (_status, _d, done) => done && route(), (p) => progress.replaceChildren(
      `Planning: ${p.expanded ?? 0} situations expanded, ${p.best_distance ?? "?"} goal facts still missing at best`,
      p.level !== undefined && p.level !== null ? `, focus level ${p.level}` : "",
      p.elapsed_ms !== undefined ? `, ${ms(p.elapsed_ms)}` : "", "."));
    parts.push(progress, h("p", {}, cancel));
    show(...parts);
    return;
  }

  const colours = agentColours(plan);
  const story = storyOf(steps, plan.subplans || [], colours);
  if (plan.coalition) parts.push(...coalitionView(plan.coalition, steps, colours));
  if (plan.kind === "spatial" && steps.length) {
    parts.push(h("h2", {}, "The map"));
    const holder = h("div", { class: "map", "aria-label": "Map of the task with the agent's path" });
    const wrap = h("div", { class: "map-wrap" }, holder);
    parts.push(wrap);
    try {
      const { body: map } = await api(`/api/plans/${id}/map`);
      const pic = drawMap(map, steps, colours);
      holder.append(pic.svg);
      if ((map.capabilities || []).length) {
        parts.splice(parts.indexOf(wrap) + 1, 0, h("ul", { class: "capabilities", id: "capabilities" },
          map.capabilities.map((c) => h("li", {}, agentChip(c.agent, colours),
            c.area.length ? " keeps within the dashed outline in its colour" : " may go anywhere",
            c.blocks === null ? "; may carry any block." : c.blocks.length ? `; may carry only ${c.blocks.join(", ")}.` : "; may carry no block."))));
      }
      const slider = h("input", { type: "range", min: "0", max: String(steps.length), value: "0", step: "1",
        "aria-label": "Step", id: "step-slider" });
      const label = h("span", { class: "mono", "aria-live": "polite" });
      let timer = null;
      const play = h("button", { type: "button", class: "secondary", id: "play" }, "Play");
      const stop = () => { clearInterval(timer); timer = null; play.textContent = "Play"; };
      const at = (k) => {
        slider.value = String(k);
        placeAgent(pic, map, steps, k);
        label.textContent = k === 0 ? "start" : `step ${k} of ${steps.length}: ${steps[k - 1].action} ${(steps[k - 1].args || []).join(" ")}`;
        for (const li of story.querySelectorAll(".step")) li.classList.toggle("current", Number(li.dataset.index) === k);
      };
      slider.addEventListener("input", () => at(Number(slider.value)));
      play.addEventListener("click", () => {
        if (timer) return stop();
        if (Number(slider.value) >= steps.length) at(0);
        play.textContent = "Pause";
        timer = setInterval(() => {
          const k = Number(slider.value) + 1;
          if (k > steps.length) return stop();
          at(k);
        }, 700);
      });
      leaving.push(stop);
      parts.splice(parts.indexOf(wrap) + 1, 0, h("div", { class: "player" }, play, slider, label));
      at(0);
    } catch (e) {
      holder.append(failure(e));
    }
  }
  parts.push(h("h2", {}, "Steps"), steps.length ? story : h("p", { class: "muted" }, "No steps."));
  try {
    const { body: made } = await api(`/api/plans/${id}/precedents`);
    if (made.precedents.length) {
      parts.push(h("h2", {}, "Precedents this plan left"), h("ul", { class: "made" },
        made.precedents.map((p) => h("li", {}, link(`/precedents/${encodeURIComponent(p.id)}`, p.id), " ",
          h("span", { class: "muted" }, p.label || "the whole plan")))));
    }
  } catch { /* an older server without the list: nothing to show */ }
  show(...parts);
}

/** A colour class per agent of a coalition (in the coalition's order; eight, then again). */
function agentColours(plan) {
  const agents = plan.coalition ? plan.coalition.agents : [];
  return new Map(agents.map((a, i) => [a, `agent-${i % 8}`]));
}

/** An agent's name in its colour. */
function agentChip(agent, colours) {
  return h("span", { class: `chip ${colours.get(agent) || ""}` }, agent);
}

/** How the coalition settled on the plan: who is in it, the message, the candidates with
 * their figures and votes, and each agent's choice. */
function coalitionView(c, steps, colours) {
  const message = steps.find((s) => s.kind === "communicate");
  const out = [h("h2", {}, "The coalition"),
    h("p", { class: "legend" }, "Agents: ", c.agents.map((a, i) => [i ? " " : "", agentChip(a, colours)]),
      h("span", { class: "muted" }, ` · ${c.speaker} speaks as I`))];
  if (message) {
    out.push(h("blockquote", { class: `message ${colours.get(message.agent) || ""}`, id: "message" },
      h("span", { class: "muted" }, `${message.action} from ${message.agent} to ${(message.args || []).join(", ")}: `),
      message.explanation));
  }
  out.push(h("p", { class: "explanation", id: "why" }, c.why));
  const rows = c.candidates.map((k) => h("tr", { class: k.id === c.winner ? "winner" : "" },
    h("td", { class: "num" }, String(k.id), k.id === c.winner ? " ✓" : ""),
    h("td", {}, k.found_by.map((a, i) => [i ? " " : "", agentChip(a, colours)])),
    h("td", { class: "num" }, String(k.length)),
    h("td", { class: "num" }, String(k.longest_run)),
    h("td", { class: "num" }, String(k.agents)),
    h("td", { class: "num" }, String(k.failed_roles)),
    h("td", { class: "num" }, String(c.votes[k.id] || 0)),
    h("td", { class: "mono small" }, k.steps.join("; "))));
  out.push(h("div", { class: "table-wrap" }, h("table", { id: "candidates" },
    h("thead", {}, h("tr", {}, ["plan", "found by", "steps", "longest run", "agents", "failed roles", "votes", "who does what"]
      .map((t, i) => h("th", { class: i >= 2 && i <= 6 ? "num" : "" }, t)))),
    h("tbody", {}, rows))));
  out.push(h("ul", { class: "choices" }, c.choices.map((ch) => h("li", {}, agentChip(ch.agent, colours), " ", ch.reason))));
  out.push(...timelineView(c.agents, steps, colours));
  return out;
}

/** The coalition's steps in time: a row per time step, a column per agent; steps in one row
 * run together. */
function timelineView(agents, steps, colours) {
  const acts = steps.filter((s) => s.kind !== "communicate" && s.t !== undefined && s.t !== null);
  if (!acts.length) return [];
  const span = Math.max(...acts.map((s) => s.t)) + 1;
  const rows = [];
  for (let t = 0; t < span; t++) {
    const now = acts.filter((s) => s.t === t);
    rows.push(h("tr", { class: now.length > 1 ? "together" : "" },
      h("td", { class: "num" }, String(t)),
      agents.map((a) => h("td", { class: `mono small ${colours.get(a) || ""}` },
        now.filter((s) => s.agent === a).map((s, i) => [i ? "; " : "", `${s.index}. ${s.action} ${(s.args || []).join(" ")}`])))));
  }
  return [h("h2", {}, "In time"),
    h("p", { class: "legend", id: "makespan" },
      `${acts.length} steps in ${span} time step${span === 1 ? "" : "s"}: the steps of a row run together.`),
    h("div", { class: "table-wrap" }, h("table", { id: "timeline" },
      h("thead", {}, h("tr", {}, h("th", { class: "num" }, "time"), agents.map((a) => h("th", {}, agentChip(a, colours))))),
      h("tbody", {}, rows)))];
}

/** The steps as a story, the sub-plans as collapsible groups (nested by their ranges; a
 * range that overlaps another without nesting is shown flat). */
function storyOf(steps, subplans, colours = new Map()) {
  const groups = [...subplans].sort((a, b) => a.from - b.from || b.to - a.to);
  const build = (from, to, inside) => {
    const out = [];
    let k = from;
    while (k <= to) {
      const gi = inside.findIndex((g) => g.from === k && g.to <= to && g.to >= g.from);
      if (gi >= 0) {
        const g = inside[gi];
        const nested = inside.filter((x, j) => j !== gi && x.from >= g.from && x.to <= g.to);
        out.push(h("li", {}, h("details", { class: "group", open: true },
          h("summary", {}, g.label || "a sub-plan",
            h("span", { class: "muted" }, ` (steps ${g.from}–${g.to}${g.level ? `, level ${g.level}` : ""})`),
            g.precedent ? [" from ", link(`/precedents/${encodeURIComponent(g.precedent)}`, g.precedent)] : null),
          h("ol", { class: "story" }, build(g.from, g.to, nested)))));
        k = g.to + 1;
      } else {
        if (steps[k - 1]) out.push(stepItem(steps[k - 1], colours));
        k += 1;
      }
    }
    return out;
  };
  return h("ol", { class: "story", id: "story" }, build(1, steps.length, groups));
}

function stepItem(s, colours = new Map()) {
  const colour = colours.get(s.agent);
  return h("li", { class: ["step", colour, s.kind === "communicate" ? "said" : ""].filter(Boolean).join(" "),
    dataset: { index: s.index, agent: s.agent } },
    h("span", { class: "n" }, `${s.index}.`),
    h("span", { class: "act" }, s.action, " ", (s.args || []).join(" ")),
    h("span", { class: "why" }, s.explanation || ""),
    h("span", { class: "meta" },
      colour ? ["agent ", agentChip(s.agent, colours)] : `agent ${s.agent}`, s.level !== undefined ? ` · level ${s.level}` : "",
      colour && s.t !== undefined && s.t !== null ? ` · time ${s.t}` : "",
      s.kind && s.kind !== "action" ? ` · ${s.kind}` : "",
      s.precedent ? [" · from precedent ", link(`/precedents/${encodeURIComponent(s.precedent)}`, s.precedent)] : ""));
}

// ---- precedents ------------------------------------------------------------------------

async function precedentsView(_, params) {
  const query = new URLSearchParams({ limit: "50" });
  if (params.get("domain")) query.set("domain", params.get("domain"));
  if (params.get("cursor")) query.set("cursor", params.get("cursor"));
  const { body } = await api(`/api/precedents?${query}`);
  show(
    h("h1", {}, "Precedents"),
    h("p", { class: "muted" }, "Each solved plan is kept as the sign of a complex action: later tasks of the same shape replay it."),
    body.precedents.length
      ? h("div", { class: "table-wrap" }, h("table", {},
          h("thead", {}, h("tr", {}, ["Id", "Domain", "Roles", "Steps", "Saved", "Reused"].map((t, i) =>
            h("th", { scope: "col", class: i >= 2 ? "num" : null }, t)))),
          h("tbody", {}, body.precedents.map((p) => h("tr", {},
            h("td", {}, link(`/precedents/${encodeURIComponent(p.id)}`, p.id)),
            h("td", { class: "mono" }, p.domain),
            h("td", { class: "num" }, p.role_count),
            h("td", { class: "num" }, p.column_count),
            h("td", { class: "num" }, p.saved),
            h("td", { class: "num" }, p.used))))))
      : h("p", { class: "muted" }, "No precedents yet."),
    body.next_cursor ? h("p", {}, link(`/precedents?${new URLSearchParams({ ...Object.fromEntries(query), cursor: body.next_cursor })}`, "More →")) : null,
  );
}

const roleName = (p, r) => `${p.roles[r] || "object"}?${r}`;
const atomText = (p, a) => `(${[a.pred, ...a.roles.map((r) => roleName(p, r))].join(" ")})`;
const fillTemplate = (p, t) => t.map((piece) => (typeof piece === "number" ? roleName(p, piece) : piece)).join("");

async function precedentView(id) {
  const { body: p } = await api(`/api/precedents/${encodeURIComponent(id)}`);
  const words = p.words;
  show(
    h("h1", {}, `Precedent ${p.id}`),
    h("dl", { class: "summary" },
      h("dt", {}, "Domain"), h("dd", { class: "mono" }, p.domain),
      p.label ? [h("dt", {}, "Part of a plan"), h("dd", {}, p.label)] : [h("dt", {}, "Kind"), h("dd", {}, "a whole plan")],
      h("dt", {}, "Roles"), h("dd", {}, p.roles.map((_, r) => roleName(p, r)).join(", ") || "none"),
      h("dt", {}, "Saved"), h("dd", {}, `${p.saved} time(s)`),
      h("dt", {}, "Reused"), h("dd", {}, `${p.used} time(s)`),
      h("dt", {}, "Kept since"), h("dd", {}, p.created_at)),
    words ? h("p", { class: "explanation" }, fillTemplate(p, words.summary)) : null,
    h("h2", {}, "Applies to a situation where"),
    p.conditions.length ? h("ul", { class: "mono" }, p.conditions.map((a) => h("li", {}, atomText(p, a))))
      : h("p", { class: "muted" }, "any situation (no conditions)"),
    h("h2", {}, "Achieves"),
    h("ul", { class: "mono" }, p.effects.map((a) => h("li", {}, atomText(p, a)))),
    h("h2", {}, "Its steps"),
    h("ol", { class: "story" }, p.columns.map((c, i) => h("li", { class: "step", dataset: { index: i + 1 } },
      h("span", { class: "n" }, `${i + 1}.`),
      h("span", { class: "act" }, c.action, " ", [...c.roles.map((r) => roleName(p, r)), ...(c.params || [])].join(" ")),
      words && words.steps[i] ? h("span", { class: "why" }, fillTemplate(p, words.steps[i])) : null))),
    h("h2", {}, "Plans that reused it"),
    p.used_by.length
      ? h("ul", {}, p.used_by.map((u) => h("li", {}, link(`/plans/${u.plan}`, `#${u.plan}`), " ", u.problem, " ",
          h("span", { class: "muted" }, u.created_at))))
      : h("p", { class: "muted" }, "None yet."),
  );
}

// ---- submit ----------------------------------------------------------------------------

const EXAMPLES = [["blocks", "A blocks-world task (PDDL)"], ["spatial", "A spatial relocation task"], ["multi-agent", "A multi-agent blocks task"]];

async function submitView() {
  const out = h("div", { id: "submit-result", role: "alert" });
  const domain = h("textarea", { name: "domain", id: "domain", required: true, spellcheck: "false",
    placeholder: "(define (domain …)) or a spatial domain object { … }" });
  const problem = h("textarea", { name: "problem", id: "problem", required: true, spellcheck: "false",
    placeholder: "(define (problem …)) or a spatial task object { … }" });
  const name = h("input", { name: "name", id: "name", maxlength: "200" });
  const example = h("select", { id: "example", onchange: async () => {
    if (!example.value) return;
    try {
      const { body } = await api(`/assets/examples/${example.value}.json`);
      const text = (v) => (typeof v === "string" ? v : JSON.stringify(v, null, 2));
      domain.value = text(body.domain);
      problem.value = text(body.problem);
      name.value = body.name || "";
    } catch (e) { out.replaceChildren(failure(e)); }
  } }, h("option", { value: "" }, "—"), EXAMPLES.map(([v, t]) => h("option", { value: v }, t)));
  const timeLimit = h("input", { name: "time_limit_ms", type: "number", min: "1", value: "10000" });
  const useExp = h("input", { type: "checkbox", name: "use_experience", checked: true });
  const saveExp = h("input", { type: "checkbox", name: "save_experience", checked: true });

  const read = (field, text) => {
    const t = text.trim();
    if (!t.startsWith("{")) return t;
    try { return JSON.parse(t); } catch (e) { throw new Error(`${field}: not JSON (${e.message})`); }
  };
  const form = h("form", { id: "submit-form", onsubmit: async (ev) => {
    ev.preventDefault();
    out.replaceChildren();
    let body;
    try {
      body = {
        domain: read("domain", domain.value), problem: read("problem", problem.value),
        options: { time_limit_ms: Number(timeLimit.value) || undefined, use_experience: useExp.checked,
          save_experience: saveExp.checked, wait_ms: 1500 },
      };
      if (name.value.trim()) body.name = name.value.trim();
    } catch (e) { out.replaceChildren(failure(e)); return; }
    const button = form.querySelector("button[type=submit]");
    button.disabled = true;
    try {
      const { body: plan } = await api("/api/tasks", { method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify(body) });
      go(`/plans/${plan.id}`);
    } catch (e) {
      const d = e.body?.error?.details || {};
      const where = d.line ? `${d.field || "task"} line ${d.line}, column ${d.column}: ` : d.path ? `${d.field ? d.field + " " : ""}${d.path}: ` : "";
      out.replaceChildren(h("p", { class: "error", id: "task-error" }, `${where}${d.message || e.message}`));
      const box = d.field === "domain" ? domain : d.field === "problem" ? problem : null;
      if (box && d.line) selectLine(box, d.line);
    } finally {
      button.disabled = false;
    }
  } },
    h("div", { class: "row" }, h("label", {}, "Start from an example", example), h("label", {}, "Name", name)),
    h("div", { class: "grid2" }, h("label", {}, "Domain", domain), h("label", {}, "Problem", problem)),
    h("fieldset", { class: "row" }, h("legend", {}, "Options"),
      h("label", {}, "Time limit (ms)", timeLimit),
      h("label", {}, h("span", {}, useExp, " use experience")),
      h("label", {}, h("span", {}, saveExp, " save experience"))),
    h("p", {}, h("button", { type: "submit" }, "Plan it")),
    out);
  show(h("h1", {}, "Submit a task"),
    h("p", { class: "muted" }, "Paste a PDDL domain and problem, or a spatial domain and task (JSON objects)."), form);
}

/** Puts the caret on line `n` of a text box, so the error's place is in view. */
function selectLine(box, n) {
  const lines = box.value.split("\n");
  const start = lines.slice(0, n - 1).reduce((s, l) => s + l.length + 1, 0);
  box.focus();
  box.setSelectionRange(start, start + (lines[n - 1] || "").length);
}

route();
