//! Loading the prototype's spatial task format (`domain.json` + task file), with every
//! variant the benchmark sets use, into a [`SpatialTask`]. A malformed file is refused with
//! the JSON path of the fault.

use super::geometry::Rect;
use nalgebra::{Point2, Vector2};
use serde_json::Value;

#[derive(Debug, thiserror::Error, Clone, PartialEq)]
#[error("{path}: {message}")]
pub struct SpatialError {
    /// Where the fault is, as a JSON path (`$.map.wall[3]`).
    pub path: String,
    pub message: String,
}

fn err(path: &str, message: impl Into<String>) -> SpatialError {
    SpatialError {
        path: path.to_string(),
        message: message.into(),
    }
}

/// The orientation of an agent whose file gives none.
pub const NO_ORIENTATION: usize = 8;

/// Orientation name, `None` while unknown.
pub fn orientation_name(d: usize) -> Option<&'static str> {
    DIRECTIONS.get(d).copied()
}

/// Largest map side accepted (the benchmark maps are 200–729).
pub const MAX_SIDE: f64 = 100_000.0;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Agent,
    Table,
    Block,
    /// Anything else on the map (an obstacle the agent must avoid).
    Obstacle,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Object {
    pub name: String,
    pub kind: Kind,
    pub pos: Point2<f64>,
    pub r: f64,
}

/// The 8 orientations, in the order of the focus cells around the centre.
pub const DIRECTIONS: [&str; 8] = [
    "above-left",
    "left",
    "below-left",
    "above",
    "below",
    "above-right",
    "right",
    "below-right",
];

/// Unit step (x right, y down) of each orientation in [`DIRECTIONS`].
pub fn direction_vector(d: usize) -> Vector2<f64> {
    let (x, y) = match DIRECTIONS[d] {
        "above-left" => (-1.0, -1.0),
        "left" => (-1.0, 0.0),
        "below-left" => (-1.0, 1.0),
        "above" => (0.0, -1.0),
        "below" => (0.0, 1.0),
        "above-right" => (1.0, -1.0),
        "right" => (1.0, 0.0),
        _ => (1.0, 1.0),
    };
    Vector2::new(x, y)
}

pub fn direction_index(name: &str) -> Option<usize> {
    DIRECTIONS.iter().position(|d| *d == name)
}

/// Agents on one map at most (each order of them is planned: keep it small).
pub const MAX_AGENTS: usize = 8;

/// Most rectangles in one agent's area (the edges of an area cost every move a test each).
pub const MAX_AREA_RECTS: usize = 64;

#[derive(Clone, Debug, PartialEq)]
pub struct SpatialTask {
    pub name: String,
    pub domain: String,
    pub size: Vector2<f64>,
    /// Walls and vanished walls: all are obstacles.
    pub walls: Vec<Rect>,
    pub vanished: usize,
    /// Every object at the start: the agent first.
    pub objects: Vec<Object>,
    /// The planning agent's name as the plan shows it ("I" for single-agent tasks).
    pub agent_name: String,
    /// Every agent the file names (`agents`); the first plans.
    pub agents: Vec<String>,
    pub start_orientation: usize,
    pub start_holding: Option<usize>,
    pub goal_point: Option<Point2<f64>>,
    pub goal_orientation: Option<usize>,
    pub goal_holding: Option<usize>,
    /// Blocks the goal places, with their goal points.
    pub goal_blocks: Vec<(usize, Point2<f64>)>,
    pub tolerance: f64,
    /// Named areas of the map (`locations`), for explanations.
    pub locations: Vec<(String, Rect)>,
    /// A coalition's agents (empty for one agent): where each starts and what its goal is.
    pub team: Vec<Member>,
}

/// One agent of a spatial coalition.
#[derive(Clone, Debug, PartialEq)]
pub struct Member {
    pub name: String,
    /// Index of the agent's object in [`SpatialTask::objects`].
    pub object: usize,
    pub start_orientation: usize,
    pub start_holding: Option<usize>,
    pub goal_point: Option<Point2<f64>>,
    pub goal_orientation: Option<usize>,
    pub goal_holding: Option<usize>,
    /// Where the agent may go (`capabilities.NAME.area`): its disc stays within these
    /// rectangles. Empty: the whole map.
    pub area: Vec<Rect>,
    /// The map outside `area`, which the agent meets as walls.
    pub fences: Vec<Rect>,
    /// The blocks the agent may carry (`capabilities.NAME.blocks`); `None`: every block.
    pub carries: Option<Vec<usize>>,
}

impl Member {
    pub fn may_carry(&self, b: usize) -> bool {
        self.carries.as_ref().is_none_or(|c| c.contains(&b))
    }
}

impl SpatialTask {
    pub fn agent(&self) -> &Object {
        &self.objects[0]
    }

    /// The task as member `k` of the coalition plans its own part: itself the planning agent,
    /// each object where `at` (by object index) says it is now — the other agents obstacles
    /// there — the edges of its area walls, and `legs` (block, where it goes) the blocks it
    /// is to carry. Every other block is an obstacle to it: another agent carries it, or
    /// nobody should move it.
    pub fn seen_by(&self, k: usize, at: &[Point2<f64>], legs: &[(usize, Point2<f64>)]) -> SpatialTask {
        let m = &self.team[k];
        let mut objects = self.objects.clone();
        for (i, (o, p)) in objects.iter_mut().zip(at).enumerate() {
            o.pos = *p;
            let own = legs.iter().any(|&(b, _)| b == i) || m.start_holding == Some(i) || m.goal_holding == Some(i);
            if o.kind == Kind::Block && !own {
                o.kind = Kind::Obstacle;
            }
        }
        objects.swap(0, m.object);
        // Indices of objects moved by the swap (block and table indices keep their objects).
        let fix = |i: usize| {
            if i == m.object {
                0
            } else if i == 0 {
                m.object
            } else {
                i
            }
        };
        SpatialTask {
            objects,
            agent_name: m.name.clone(),
            agents: vec![m.name.clone()],
            start_orientation: m.start_orientation,
            start_holding: m.start_holding.map(fix),
            goal_point: m.goal_point,
            goal_orientation: m.goal_orientation,
            goal_holding: m.goal_holding.map(fix),
            goal_blocks: legs.iter().map(|&(b, p)| (fix(b), p)).collect(),
            // The area's edges first: the vanished walls stay the last ones.
            walls: m.fences.iter().chain(&self.walls).copied().collect(),
            team: vec![],
            ..self.clone()
        }
    }
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.objects.iter().position(|o| o.name == name)
    }
}

fn num(v: &Value, path: &str) -> Result<f64, SpatialError> {
    v.as_f64()
        .ok_or_else(|| err(path, format!("expected a number, found {v}")))
}

fn rect(v: &Value, path: &str) -> Result<Rect, SpatialError> {
    let a = v
        .as_array()
        .ok_or_else(|| err(path, "expected a rectangle [x1, y1, x2, y2]"))?;
    if a.len() != 4 {
        return Err(err(
            path,
            format!("expected 4 numbers [x1, y1, x2, y2], found {}", a.len()),
        ));
    }
    let n: Vec<f64> = a
        .iter()
        .enumerate()
        .map(|(i, x)| num(x, &format!("{path}[{i}]")))
        .collect::<Result<_, _>>()?;
    Ok(Rect::new(n[0], n[1], n[2], n[3]))
}

fn rects(v: &Value, path: &str) -> Result<Vec<Rect>, SpatialError> {
    let a = v.as_array().ok_or_else(|| err(path, "expected a list of rectangles"))?;
    // A single rectangle may stand alone: [x1, y1, x2, y2].
    if a.first().is_some_and(Value::is_number) {
        return Ok(vec![rect(v, path)?]);
    }
    a.iter()
        .enumerate()
        .map(|(i, r)| rect(r, &format!("{path}[{i}]")))
        .collect()
}

fn object(name: &str, v: &Value, path: &str, kind: Kind) -> Result<Object, SpatialError> {
    let o = v.as_object().ok_or_else(|| err(path, "expected an object {x, y, r}"))?;
    let get = |k: &str| -> Result<f64, SpatialError> {
        let p = format!("{path}.{k}");
        num(o.get(k).ok_or_else(|| err(&p, format!("missing \"{k}\"")))?, &p)
    };
    let r = match o.get("r") {
        Some(x) => num(x, &format!("{path}.r"))?,
        None => 10.0,
    };
    if r <= 0.0 {
        return Err(err(&format!("{path}.r"), "the radius must be positive"));
    }
    Ok(Object {
        name: name.to_string(),
        kind,
        pos: Point2::new(get("x")?, get("y")?),
        r,
    })
}

/// The kind of an object: from the domain's type lists, else from its name ("table-7").
fn kind_of(name: &str, is_agent: bool, typed: &[(String, Kind)]) -> Kind {
    if is_agent {
        return Kind::Agent;
    }
    if let Some((_, k)) = typed.iter().find(|(n, _)| n == name) {
        return *k;
    }
    // By the name's beginning, as the validator reads it: "table-7", "table7", "block_c".
    if name.starts_with("table") {
        Kind::Table
    } else if name.starts_with("block") {
        Kind::Block
    } else if name.starts_with("agent") {
        Kind::Agent
    } else {
        Kind::Obstacle
    }
}

fn section<'a>(task: &'a Value, names: &[&str]) -> Result<(&'a Value, String), SpatialError> {
    for n in names {
        if let Some(v) = task.get(*n) {
            return Ok((v, format!("$.{n}")));
        }
    }
    Err(err(
        "$",
        format!(
            "the task has no {}",
            names
                .iter()
                .map(|n| format!("\"{n}\""))
                .collect::<Vec<_>>()
                .join(" or ")
        ),
    ))
}

fn holding(entry: &Value, path: &str, objects: &[Object]) -> Result<Option<usize>, SpatialError> {
    let Some(act) = entry.get("agent-actuator") else {
        return Ok(None);
    };
    let act = act
        .as_object()
        .ok_or_else(|| err(&format!("{path}.agent-actuator"), "expected an object"))?;
    for (k, v) in act {
        if k.starts_with("holding") {
            let cause = v.get("cause").and_then(Value::as_array).cloned().unwrap_or_default();
            for c in cause {
                if let Some(name) = c.as_str()
                    && let Some(i) = objects.iter().position(|o| o.name == name && o.kind == Kind::Block)
                {
                    return Ok(Some(i));
                }
            }
            return Err(err(
                &format!("{path}.agent-actuator.{k}"),
                "holding names no known block",
            ));
        }
    }
    Ok(None)
}

fn orientation(entry: &Value, path: &str) -> Result<Option<usize>, SpatialError> {
    match entry.get("agent-orientation") {
        None => Ok(None),
        Some(Value::String(s)) => direction_index(s).map(Some).ok_or_else(|| {
            err(
                &format!("{path}.agent-orientation"),
                format!("unknown orientation \"{s}\" (one of {})", DIRECTIONS.join(", ")),
            )
        }),
        Some(v) => Err(err(
            &format!("{path}.agent-orientation"),
            format!("expected a string, found {v}"),
        )),
    }
}

/// Parses a domain file and a task file (their texts).
pub fn load(domain_text: &str, task_text: &str) -> Result<SpatialTask, SpatialError> {
    let domain: Value = serde_json::from_str(domain_text).map_err(|e| {
        err(
            "$",
            format!("domain: not JSON ({e} at line {} column {})", e.line(), e.column()),
        )
    })?;
    let task: Value = serde_json::from_str(task_text).map_err(|e| {
        err(
            "$",
            format!("not JSON ({e} at line {} column {})", e.line(), e.column()),
        )
    })?;
    if !domain.is_object() {
        return Err(err("$", "domain: expected a JSON object"));
    }
    if !task.is_object() {
        return Err(err("$", "expected a JSON object"));
    }
    // Names the domain's type lists give a kind to (e.g. "types": {"table": ["t1", …]}).
    let mut typed: Vec<(String, Kind)> = vec![];
    if let Some(types) = domain.get("types").and_then(Value::as_object) {
        for (ty, members) in types {
            let kind = match ty.as_str() {
                "table" => Kind::Table,
                "block" => Kind::Block,
                "agent" => Kind::Agent,
                _ => continue,
            };
            for m in members.as_array().into_iter().flatten().filter_map(Value::as_str) {
                typed.push((m.to_string(), kind));
            }
        }
    }
    let map = task.get("map").ok_or_else(|| err("$", "the task has no \"map\""))?;
    let map_obj = map.as_object().ok_or_else(|| err("$.map", "expected an object"))?;
    let (size_v, size_key) = match (map.get("map-size"), map.get("map_size")) {
        (Some(v), _) => (v, "map-size"),
        (None, Some(v)) => (v, "map_size"),
        _ => return Err(err("$.map", "no \"map-size\" (or \"map_size\")")),
    };
    let size_path = format!("$.map.{size_key}");
    let sz = size_v
        .as_array()
        .filter(|a| a.len() == 2)
        .ok_or_else(|| err(&size_path, "expected [width, height]"))?;
    let size = Vector2::new(
        num(&sz[0], &format!("{size_path}[0]"))?,
        num(&sz[1], &format!("{size_path}[1]"))?,
    );
    if size.x <= 0.0 || size.y <= 0.0 {
        return Err(err(&size_path, "the map size must be positive"));
    }
    if size.x > MAX_SIDE || size.y > MAX_SIDE {
        return Err(err(
            &size_path,
            format!("the map may be at most {MAX_SIDE} units a side"),
        ));
    }
    let mut walls = match map.get("wall") {
        Some(w) => rects(w, "$.map.wall")?,
        None => vec![],
    };
    let mut vanished = 0;
    if let Some(v) = map.get("vanished") {
        if let Some(w) = v.get("wall") {
            let extra = rects(w, "$.map.vanished.wall")?;
            vanished = extra.len();
            walls.extend(extra);
        } else if !v.is_object() {
            return Err(err("$.map.vanished", "expected {\"wall\": [...]}"));
        }
    }
    let (start, start_path) = section(&task, &["global-start", "start"])?;
    let (finish, finish_path) = section(&task, &["global-finish", "finish"])?;
    let agents: Vec<String> = match task.get("agents") {
        None => vec!["I".into()],
        Some(Value::Array(a)) if !a.is_empty() => a
            .iter()
            .enumerate()
            .map(|(i, x)| {
                x.as_str()
                    .map(str::to_string)
                    .ok_or_else(|| err(&format!("$.agents[{i}]"), "expected a name"))
            })
            .collect::<Result<_, _>>()?,
        Some(_) => return Err(err("$.agents", "expected a non-empty list of agent names")),
    };
    for (i, a) in agents.iter().enumerate() {
        if agents[..i].contains(a) {
            return Err(err(&format!("$.agents[{i}]"), format!("\"{a}\" is named twice")));
        }
    }
    if agents.len() > MAX_AGENTS {
        return Err(err("$.agents", format!("at most {MAX_AGENTS} agents")));
    }
    let objs = start
        .get("objects")
        .and_then(Value::as_object)
        .ok_or_else(|| err(&format!("{start_path}.objects"), "expected an object of {x, y, r}"))?;
    let me = &agents[0];
    let agent_key = if objs.contains_key(me) {
        me.clone()
    } else {
        "agent".to_string()
    };
    let agent_v = objs.get(&agent_key).ok_or_else(|| {
        err(
            &format!("{start_path}.objects"),
            format!("no \"{agent_key}\" (the planning agent)"),
        )
    })?;
    let mut objects = vec![object(
        &agent_key,
        agent_v,
        &format!("{start_path}.objects.{agent_key}"),
        Kind::Agent,
    )?];
    for (name, v) in objs {
        if *name == agent_key {
            continue;
        }
        let is_agent = agents.contains(name);
        objects.push(object(
            name,
            v,
            &format!("{start_path}.objects.{name}"),
            kind_of(name, is_agent, &typed),
        )?);
    }
    // Fixed objects under the map: "non-movable": {name: {x, y, r}}, or a bare "table-3": {...}.
    for (k, v) in map_obj {
        if k == "non-movable" {
            let group = v
                .as_object()
                .ok_or_else(|| err("$.map.non-movable", "expected an object of {x, y, r}"))?;
            for (name, o) in group {
                if !objects.iter().any(|x| &x.name == name) {
                    objects.push(object(
                        name,
                        o,
                        &format!("$.map.non-movable.{name}"),
                        kind_of(name, false, &typed),
                    )?);
                }
            }
        } else if v.get("x").is_some() && v.get("y").is_some() && !objects.iter().any(|x| &x.name == k) {
            objects.push(object(k, v, &format!("$.map.{k}"), kind_of(k, false, &typed))?);
        }
    }
    let mut locations = vec![];
    if let Some(locs) = map.get("locations").and_then(Value::as_object) {
        for (name, r) in locs {
            locations.push((name.clone(), rect(r, &format!("$.map.locations.{name}"))?));
        }
    }
    // Per-agent entries sit under the agent's name in multi-agent files.
    let entry = |part: &Value| -> Value {
        part.get(me)
            .filter(|x| x.is_object())
            .cloned()
            .unwrap_or_else(|| part.clone())
    };
    let (start_e, finish_e) = (entry(start), entry(finish));
    // Unknown (the file gives none): the first move or the goal's orientation needs a rotate.
    let start_orientation = orientation(&start_e, &start_path)?.unwrap_or(NO_ORIENTATION);
    let start_holding = holding(&start_e, &start_path, &objects)?;
    let goal_orientation = orientation(&finish_e, &finish_path)?;
    let goal_holding = holding(&finish_e, &finish_path, &objects)?;
    let fobjs = match finish.get("objects") {
        None => Default::default(),
        Some(Value::Object(o)) => o.clone(),
        Some(_) => {
            return Err(err(
                &format!("{finish_path}.objects"),
                "expected an object of {x, y, r}",
            ));
        }
    };
    let goal_point = match fobjs.get(&agent_key) {
        Some(v) => Some(
            object(
                &agent_key,
                v,
                &format!("{finish_path}.objects.{agent_key}"),
                Kind::Agent,
            )?
            .pos,
        ),
        None => None,
    };
    let mut goal_blocks = vec![];
    for (name, v) in &fobjs {
        if let Some(i) = objects.iter().position(|o| &o.name == name && o.kind == Kind::Block) {
            let p = object(name, v, &format!("{finish_path}.objects.{name}"), Kind::Block)?.pos;
            goal_blocks.push((i, p));
        }
    }
    let tolerance = match task.get("goal-tolerance") {
        Some(v) => num(v, "$.goal-tolerance")?,
        None => 2.0 * objects[0].r,
    };
    if tolerance < 0.0 {
        return Err(err("$.goal-tolerance", "the tolerance must not be negative"));
    }
    // A coalition: each agent's own start and goal, under its name.
    let mut team = vec![];
    if agents.len() > 1 {
        for a in &agents {
            let index = objects.iter().position(|o| &o.name == a).ok_or_else(|| {
                err(
                    &format!("{start_path}.objects"),
                    format!("no \"{a}\" (an agent of the coalition)"),
                )
            })?;
            let own = |part: &Value| {
                part.get(a)
                    .filter(|x| x.is_object())
                    .cloned()
                    .unwrap_or_else(|| part.clone())
            };
            let (s_e, f_e) = (own(start), own(finish));
            let goal_point = match fobjs.get(a) {
                Some(v) => Some(object(a, v, &format!("{finish_path}.objects.{a}"), Kind::Agent)?.pos),
                None => None,
            };
            team.push(Member {
                name: a.clone(),
                object: index,
                start_orientation: orientation(&s_e, &start_path)?.unwrap_or(NO_ORIENTATION),
                start_holding: holding(&s_e, &start_path, &objects)?,
                goal_point,
                goal_orientation: orientation(&f_e, &finish_path)?,
                goal_holding: holding(&f_e, &finish_path, &objects)?,
                area: vec![],
                fences: vec![],
                carries: None,
            });
        }
    }
    if let Some(c) = task.get("capabilities") {
        if team.is_empty() {
            return Err(err(
                "$.capabilities",
                "capabilities divide the work among a coalition's agents; this task has one agent",
            ));
        }
        capabilities(c, size, &objects, &mut team, tolerance)?;
    }
    let name = task
        .get("task-name")
        .and_then(Value::as_str)
        .unwrap_or("spatial task")
        .to_string();
    let domain_name = domain
        .get("domain-name")
        .and_then(Value::as_str)
        .unwrap_or("spatial")
        .to_string();
    Ok(SpatialTask {
        name,
        domain: domain_name,
        size,
        walls,
        vanished,
        objects,
        agent_name: if agents.len() == 1 { "I".into() } else { me.clone() },
        agents: agents.clone(),
        start_orientation,
        start_holding,
        goal_point,
        goal_orientation,
        goal_holding,
        goal_blocks,
        tolerance,
        locations,
        team,
    })
}

/// Reads `capabilities`: `{"NAME": {"area": rectangles, "blocks": [names]}}`, each part
/// optional. An agent's start and goal must lie within its area.
fn capabilities(
    v: &Value,
    size: Vector2<f64>,
    objects: &[Object],
    team: &mut [Member],
    tolerance: f64,
) -> Result<(), SpatialError> {
    let c = v.as_object().ok_or_else(|| {
        err(
            "$.capabilities",
            "expected an object: {\"agent\": {\"area\": …, \"blocks\": […]}}",
        )
    })?;
    for (name, entry) in c {
        let path = format!("$.capabilities.{name}");
        let Some(k) = team.iter().position(|m| &m.name == name) else {
            let names: Vec<&str> = team.iter().map(|m| m.name.as_str()).collect();
            return Err(err(
                &path,
                format!("no agent \"{name}\" (the agents are {})", names.join(", ")),
            ));
        };
        let m = &mut team[k];
        let e = entry
            .as_object()
            .ok_or_else(|| err(&path, "expected an object with \"area\" and/or \"blocks\""))?;
        for (k, x) in e {
            match k.as_str() {
                "area" => {
                    let area = rects(x, &format!("{path}.area"))?;
                    if area.is_empty() {
                        return Err(err(
                            &format!("{path}.area"),
                            "an empty area: the agent could go nowhere",
                        ));
                    }
                    if area.len() > MAX_AREA_RECTS {
                        return Err(err(
                            &format!("{path}.area"),
                            format!("at most {MAX_AREA_RECTS} rectangles, found {}", area.len()),
                        ));
                    }
                    m.fences = super::geometry::complement(&size, &area);
                    m.area = area;
                }
                "blocks" => {
                    let list = x
                        .as_array()
                        .ok_or_else(|| err(&format!("{path}.blocks"), "expected a list of block names"))?;
                    let mut carries = vec![];
                    for (i, b) in list.iter().enumerate() {
                        let p = format!("{path}.blocks[{i}]");
                        let bn = b.as_str().ok_or_else(|| err(&p, "expected a block's name"))?;
                        let idx = objects
                            .iter()
                            .position(|o| o.name == bn && o.kind == Kind::Block)
                            .ok_or_else(|| err(&p, format!("no block \"{bn}\" on the map")))?;
                        carries.push(idx);
                    }
                    m.carries = Some(carries);
                }
                other => {
                    return Err(err(
                        &format!("{path}.{other}"),
                        format!("unknown capability \"{other}\" (expected \"area\" or \"blocks\")"),
                    ));
                }
            }
        }
        let o = &objects[m.object];
        if let Some(f) = m
            .fences
            .iter()
            .find(|f| f.point_distance(&o.pos) < o.r - super::geometry::EPS)
        {
            return Err(err(
                &format!("{path}.area"),
                format!(
                    "{name} starts at ({:.1}, {:.1}), not wholly within its area (it overlaps [{:.1}, {:.1}, {:.1}, {:.1}], outside the area)",
                    o.pos.x, o.pos.y, f.min.x, f.min.y, f.max.x, f.max.y
                ),
            ));
        }
        // The goal must be within the tolerance of some place where the disc fits in the area.
        let fits = |p: &Point2<f64>| {
            m.fences
                .iter()
                .all(|f| f.point_distance(p) >= o.r - super::geometry::EPS)
        };
        let near_goal = |g: Point2<f64>| {
            std::iter::once(g)
                .chain((1..=2).flat_map(|ring| {
                    (0..16).map(move |i| {
                        let a = i as f64 * std::f64::consts::PI / 8.0;
                        g + Vector2::new(a.cos(), a.sin()) * (tolerance * ring as f64 / 2.0)
                    })
                }))
                .any(|p| fits(&p))
        };
        if let Some(g) = m.goal_point
            && !m.fences.is_empty()
            && !near_goal(g)
        {
            return Err(err(
                &format!("{path}.area"),
                format!("{name}'s goal ({:.1}, {:.1}) lies outside its area", g.x, g.y),
            ));
        }
        for h in [m.start_holding, m.goal_holding].into_iter().flatten() {
            if !m.may_carry(h) {
                return Err(err(
                    &format!("{path}.blocks"),
                    format!(
                        "{name} holds {} at its start or goal but may not carry it",
                        objects[h].name
                    ),
                ));
            }
        }
    }
    Ok(())
}
