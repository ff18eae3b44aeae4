//! Loading the prototype's spatial task format (`domain.json` + task file), with every
//! variant the benchmark sets use, into a [`SpatialTask`]. A malformed file is refused with
//! the JSON path of the fault.

use super::geometry::{EPS, Rect};
use crate::engine::budget::{Budget, Exhausted};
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

/// Largest coordinate, radius or tolerance accepted, in either sign: walls may lie beyond the
/// map's edges, but sums and squares of such numbers stay far from overflow.
pub const MAX_COORD: f64 = 10.0 * MAX_SIDE;

/// Most walls on one map, vanished walls included (the benchmark maps have at most 11): every
/// move and every grid point is tested against the walls near it, so they bound the work.
pub const MAX_WALLS: usize = 10_000;

/// Most objects on one map, agents, tables, blocks and obstacles together (object indices
/// are packed into bytes in the search's keys).
pub const MAX_OBJECTS: usize = 250;

/// Most tables and most blocks: each goal block and its table get a distance field each.
pub const MAX_TABLES: usize = 64;
pub const MAX_BLOCKS: usize = 32;

/// Most named locations on one map (they only name areas in explanations).
pub const MAX_LOCATIONS: usize = 256;

/// Why a task could not be loaded within a budget: bad input, or the budget ran out.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum LoadError {
    #[error(transparent)]
    Invalid(#[from] SpatialError),
    #[error(transparent)]
    Exhausted(#[from] Exhausted),
}

/// What an object of the map is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
#[schema(as = MapObjectKind)]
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

/// A number of the format (a coordinate, a size, a radius, a tolerance): finite and within
/// ±[`MAX_COORD`].
fn num(v: &Value, path: &str) -> Result<f64, SpatialError> {
    let x = v
        .as_f64()
        .ok_or_else(|| err(path, format!("expected a number, found {}", brief(v))))?;
    if !x.is_finite() || x.abs() > MAX_COORD {
        return Err(err(
            path,
            format!("{x} is out of range (numbers lie within ±{MAX_COORD})"),
        ));
    }
    Ok(x)
}

/// A value as an error message shows it: short, whatever the input holds.
fn brief(v: &Value) -> String {
    let kind = match v {
        Value::Null => return "null".into(),
        Value::Bool(b) => return b.to_string(),
        Value::Number(n) => return n.to_string(),
        Value::String(_) => "a string",
        Value::Array(_) => "a list",
        Value::Object(_) => "an object",
    };
    kind.to_string()
}

/// A value that must be a JSON object.
fn obj<'v>(v: &'v Value, path: &str, what: &str) -> Result<&'v serde_json::Map<String, Value>, SpatialError> {
    v.as_object()
        .ok_or_else(|| err(path, format!("expected {what}, found {}", brief(v))))
}

/// A value that must be a string.
fn string<'v>(v: &'v Value, path: &str, what: &str) -> Result<&'v str, SpatialError> {
    v.as_str()
        .ok_or_else(|| err(path, format!("expected {what}, found {}", brief(v))))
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
    let a = v
        .as_array()
        .ok_or_else(|| err(path, format!("expected a list of rectangles, found {}", brief(v))))?;
    // A single rectangle may stand alone: [x1, y1, x2, y2].
    if a.first().is_some_and(Value::is_number) {
        return Ok(vec![rect(v, path)?]);
    }
    if a.len() > MAX_WALLS {
        return Err(err(
            path,
            format!("{} rectangles: at most {MAX_WALLS} are accepted", a.len()),
        ));
    }
    a.iter()
        .enumerate()
        .map(|(i, r)| rect(r, &format!("{path}[{i}]")))
        .collect()
}

fn object(name: &str, v: &Value, path: &str, kind: Kind) -> Result<Object, SpatialError> {
    let o = obj(v, path, "an object {x, y, r}")?;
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
    if r > MAX_SIDE {
        return Err(err(
            &format!("{path}.r"),
            format!("the radius may be at most {MAX_SIDE} (the largest map side)"),
        ));
    }
    Ok(Object {
        name: name.to_string(),
        kind,
        pos: Point2::new(get("x")?, get("y")?),
        r,
    })
}

/// The kind of an object: from the domain's type lists, else from its name ("table-7").
fn kind_of(name: &str, is_agent: bool, typed: &rustc_hash::FxHashMap<String, Kind>) -> Kind {
    if is_agent {
        return Kind::Agent;
    }
    if let Some(k) = typed.get(name) {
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
            let path = format!("$.{n}");
            obj(v, &path, "an object (the agent's state, \"objects\", …)")?;
            return Ok((v, path));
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
    let act = obj(act, &format!("{path}.agent-actuator"), "an object")?;
    for (k, v) in act {
        if k.starts_with("holding") {
            let p = format!("{path}.agent-actuator.{k}");
            let h = obj(v, &p, "an object {\"cause\": [names], \"effect\": […]}")?;
            let cause = match h.get("cause") {
                None => &[][..],
                Some(c) => c.as_array().ok_or_else(|| {
                    err(
                        &format!("{p}.cause"),
                        format!("expected a list of names, found {}", brief(c)),
                    )
                })?,
            };
            for (i, c) in cause.iter().enumerate() {
                let name = string(c, &format!("{p}.cause[{i}]"), "a name")?;
                if let Some(i) = objects.iter().position(|o| o.name == name && o.kind == Kind::Block) {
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
            format!("expected a string, found {}", brief(v)),
        )),
    }
}

/// Bytes a parsed JSON document may take per byte of its text (a number of a wall list is a
/// 32-byte value for as little as 2 characters): the estimate the loader asks its budget for.
const VALUE_BYTES_PER_TEXT_BYTE: usize = 24;

/// Parses a domain file and a task file (their texts), within the default budget (no time
/// limit, the default memory allowance).
pub fn load(domain_text: &str, task_text: &str) -> Result<SpatialTask, SpatialError> {
    load_within(domain_text, task_text, &Budget::unlimited()).map_err(|e| match e {
        LoadError::Invalid(e) => e,
        LoadError::Exhausted(x) => err("$", format!("too large to load: {x}")),
    })
}

/// A domain fault: said of the domain file (callers tell the files apart by the prefix).
fn in_domain(e: SpatialError) -> SpatialError {
    SpatialError {
        message: format!("domain: {}", e.message),
        ..e
    }
}

/// Parses a domain file and a task file (their texts) within `budget`: its time, cancel flag
/// and memory allowance hold while the text is read and checked.
pub fn load_within(domain_text: &str, task_text: &str, budget: &Budget) -> Result<SpatialTask, LoadError> {
    let (domain, task) = parse_documents(domain_text, task_text, budget)?;
    let typed = typed_names(&domain, budget)?;
    let domain_name = match domain.get("domain-name") {
        None => "spatial".to_string(),
        Some(v) => string(v, "$.domain-name", "a name").map_err(in_domain)?.to_string(),
    };
    let name = match task.get("task-name") {
        None => "spatial task".to_string(),
        Some(v) => string(v, "$.task-name", "a name")?.to_string(),
    };
    let map = task.get("map").ok_or_else(|| err("$", "the task has no \"map\""))?;
    let map_obj = obj(map, "$.map", "an object")?;
    let size = map_size(map)?;
    let (walls, vanished) = map_walls(map)?;
    budget.check()?;
    let (start, start_path) = section(&task, &["global-start", "start"])?;
    let (finish, finish_path) = section(&task, &["global-finish", "finish"])?;
    let agents = agent_names(&task)?;
    let objs_path = format!("{start_path}.objects");
    let me = &agents[0];
    let kind_of = |name: &str, is_agent: bool| kind_of(name, is_agent, &typed);
    let (mut objects, mut places) = start_objects(start, &objs_path, &agents, &kind_of)?;
    map_objects(map_obj, &mut objects, &mut places, &kind_of, budget)?;
    at_most_tables_and_blocks(&objects, &places)?;
    let locations = map_locations(map)?;
    let (start_e, start_e_path) = agent_entry(start, &start_path, me)?;
    let (finish_e, finish_e_path) = agent_entry(finish, &finish_path, me)?;
    // Unknown (the file gives none): the first move or the goal's orientation needs a rotate.
    let start_orientation = orientation(&start_e, &start_e_path)?.unwrap_or(NO_ORIENTATION);
    let start_holding = holding(&start_e, &start_e_path, &objects)?;
    let goal_orientation = orientation(&finish_e, &finish_e_path)?;
    let goal_holding = holding(&finish_e, &finish_e_path, &objects)?;
    let no_objects = serde_json::Map::new();
    let fobjs_path = format!("{finish_path}.objects");
    let fobjs = match finish.get("objects") {
        None => &no_objects,
        Some(v) => obj(v, &fobjs_path, "an object of {x, y, r}")?,
    };
    let (goal_point, goal_blocks) = goal_objects(fobjs, &fobjs_path, &objects, &agents, budget)?;
    let tolerance = match task.get("goal-tolerance") {
        Some(v) => num(v, "$.goal-tolerance")?,
        None => 2.0 * objects[0].r,
    };
    if tolerance < 0.0 {
        return Err(err("$.goal-tolerance", "the tolerance must not be negative").into());
    }
    // A coalition: each agent's own start and goal, under its name.
    let mut team = vec![];
    if agents.len() > 1 {
        let sections = Sections {
            start: (start, &start_path),
            finish: (finish, &finish_path),
            goals: (fobjs, &fobjs_path),
            objects: &objs_path,
        };
        team = members(&agents, &sections, &objects)?;
    }
    if let Some(c) = task.get("capabilities") {
        if team.is_empty() {
            return Err(err(
                "$.capabilities",
                "capabilities divide the work among a coalition's agents; this task has one agent",
            )
            .into());
        }
        capabilities(c, size, &objects, &mut team, tolerance)?;
    }
    let goals: Vec<(usize, Point2<f64>)> = if team.is_empty() {
        goal_point.map(|g| (0, g)).into_iter().collect()
    } else {
        team.iter()
            .filter_map(|m| m.goal_point.map(|g| (m.object, g)))
            .collect()
    };
    let scene = Scene {
        objects: &objects,
        walls: &walls,
        size,
    };
    where_they_stand(&scene, &places, budget)?;
    for (i, g) in goals {
        let path = format!("{fobjs_path}.{}", objects[i].name);
        goal_fits(&scene, i, g, tolerance, budget, &path)?;
    }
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

/// The two texts as JSON objects, within the budget's memory.
fn parse_documents(domain_text: &str, task_text: &str, budget: &Budget) -> Result<(Value, Value), LoadError> {
    budget.check()?;
    budget.fits(
        domain_text
            .len()
            .saturating_add(task_text.len())
            .saturating_mul(VALUE_BYTES_PER_TEXT_BYTE),
    )?;
    let domain: Value = serde_json::from_str(domain_text).map_err(|e| err("$", format!("domain: not JSON ({e})")))?;
    let task: Value = serde_json::from_str(task_text).map_err(|e| err("$", format!("not JSON ({e})")))?;
    budget.check()?;
    if !domain.is_object() {
        return Err(err("$", "domain: expected a JSON object").into());
    }
    if !task.is_object() {
        return Err(err("$", "expected a JSON object").into());
    }
    Ok((domain, task))
}

/// Names the domain's type lists give a kind to (e.g. "types": {"table": ["t1", …]}).
fn typed_names(domain: &Value, budget: &Budget) -> Result<rustc_hash::FxHashMap<String, Kind>, LoadError> {
    let mut typed: rustc_hash::FxHashMap<String, Kind> = Default::default();
    let Some(types) = domain.get("types") else {
        return Ok(typed);
    };
    let types = obj(types, "$.types", "an object of type lists").map_err(in_domain)?;
    for (ty, members) in types {
        let kind = match ty.as_str() {
            "table" => Kind::Table,
            "block" => Kind::Block,
            "agent" => Kind::Agent,
            _ => continue,
        };
        let p = format!("$.types.{ty}");
        let list = members
            .as_array()
            .ok_or_else(|| in_domain(err(&p, format!("expected a list of names, found {}", brief(members)))))?;
        for (i, m) in list.iter().enumerate() {
            budget.tick()?;
            let name = string(m, &format!("{p}[{i}]"), "a name").map_err(in_domain)?;
            typed.entry(name.to_string()).or_insert(kind);
        }
    }
    Ok(typed)
}

/// `map-size` (or `map_size`): positive, at most [`MAX_SIDE`] a side.
fn map_size(map: &Value) -> Result<Vector2<f64>, SpatialError> {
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
    Ok(size)
}

/// The map's walls, the vanished ones last, and how many are vanished.
fn map_walls(map: &Value) -> Result<(Vec<Rect>, usize), SpatialError> {
    let mut walls = match map.get("wall") {
        Some(w) => rects(w, "$.map.wall")?,
        None => vec![],
    };
    let mut vanished = 0;
    if let Some(v) = map.get("vanished") {
        let v = obj(v, "$.map.vanished", "{\"wall\": [...]}")?;
        if let Some(w) = v.get("wall") {
            let extra = rects(w, "$.map.vanished.wall")?;
            vanished = extra.len();
            walls.extend(extra);
            if walls.len() > MAX_WALLS {
                return Err(err(
                    "$.map.vanished.wall",
                    format!(
                        "{} walls with the vanished ones: at most {MAX_WALLS} are accepted",
                        walls.len()
                    ),
                ));
            }
        }
    }
    Ok((walls, vanished))
}

/// `agents`: the planning agent first; `["I"]` when the file names none.
fn agent_names(task: &Value) -> Result<Vec<String>, SpatialError> {
    let agents: Vec<String> = match task.get("agents") {
        None => vec!["I".into()],
        Some(Value::Array(a)) if !a.is_empty() && a.len() <= MAX_AGENTS => a
            .iter()
            .enumerate()
            .map(|(i, x)| string(x, &format!("$.agents[{i}]"), "a name").map(str::to_string))
            .collect::<Result<_, _>>()?,
        Some(Value::Array(a)) if a.len() > MAX_AGENTS => {
            return Err(err(
                "$.agents",
                format!("at most {MAX_AGENTS} agents, found {}", a.len()),
            ));
        }
        Some(_) => return Err(err("$.agents", "expected a non-empty list of agent names")),
    };
    for (i, a) in agents.iter().enumerate() {
        if agents[..i].contains(a) {
            return Err(err(&format!("$.agents[{i}]"), format!("\"{a}\" is named twice")));
        }
    }
    Ok(agents)
}

/// The start's objects, the planning agent first, and where each was given (for the checks
/// of where it stands).
fn start_objects(
    start: &Value,
    objs_path: &str,
    agents: &[String],
    kind_of: &dyn Fn(&str, bool) -> Kind,
) -> Result<(Vec<Object>, Vec<String>), SpatialError> {
    let objs = obj(
        start
            .get("objects")
            .ok_or_else(|| err(objs_path, "missing: expected an object of {x, y, r}"))?,
        objs_path,
        "an object of {x, y, r}",
    )?;
    if objs.len() > MAX_OBJECTS {
        return Err(err(
            objs_path,
            format!("{} objects: at most {MAX_OBJECTS} are accepted", objs.len()),
        ));
    }
    let me = &agents[0];
    let agent_key = if objs.contains_key(me) {
        me.clone()
    } else {
        "agent".to_string()
    };
    let agent_v = objs
        .get(&agent_key)
        .ok_or_else(|| err(objs_path, format!("no \"{agent_key}\" (the planning agent)")))?;
    let mut objects = vec![object(
        &agent_key,
        agent_v,
        &format!("{objs_path}.{agent_key}"),
        Kind::Agent,
    )?];
    let mut places = vec![format!("{objs_path}.{agent_key}")];
    for (name, v) in objs {
        if *name == agent_key {
            continue;
        }
        let is_agent = agents.contains(name);
        let path = format!("{objs_path}.{name}");
        objects.push(object(name, v, &path, kind_of(name, is_agent))?);
        places.push(path);
    }
    Ok((objects, places))
}

/// Fixed objects under the map: "non-movable": {name: {x, y, r}}, or a bare "table-3": {...}.
fn map_objects(
    map_obj: &serde_json::Map<String, Value>,
    objects: &mut Vec<Object>,
    places: &mut Vec<String>,
    kind_of: &dyn Fn(&str, bool) -> Kind,
    budget: &Budget,
) -> Result<(), LoadError> {
    for (k, v) in map_obj {
        budget.tick()?;
        match k.as_str() {
            "wall" | "vanished" | "map-size" | "map_size" | "locations" => {}
            "non-movable" => {
                let group = obj(v, "$.map.non-movable", "an object of {x, y, r}")?;
                for (name, o) in group {
                    if !objects.iter().any(|x| &x.name == name) {
                        let path = format!("$.map.non-movable.{name}");
                        objects.push(object(name, o, &path, kind_of(name, false))?);
                        places.push(path);
                    }
                    if objects.len() > MAX_OBJECTS {
                        return Err(err(
                            "$.map.non-movable",
                            format!("more than {MAX_OBJECTS} objects on the map"),
                        )
                        .into());
                    }
                }
            }
            _ => {
                // An object by its coordinates or by its name ("table-3"); anything else under
                // the map (a note, say) is no object and is left alone.
                let looks = v.get("x").is_some() || v.get("y").is_some() || kind_of(k, false) != Kind::Obstacle;
                if looks && !objects.iter().any(|x| &x.name == k) {
                    let path = format!("$.map.{k}");
                    objects.push(object(k, v, &path, kind_of(k, false))?);
                    if objects.len() > MAX_OBJECTS {
                        return Err(err(&path, format!("more than {MAX_OBJECTS} objects on the map")).into());
                    }
                    places.push(path);
                }
            }
        }
    }
    Ok(())
}

fn at_most_tables_and_blocks(objects: &[Object], places: &[String]) -> Result<(), SpatialError> {
    for (kind, most, what) in [(Kind::Table, MAX_TABLES, "tables"), (Kind::Block, MAX_BLOCKS, "blocks")] {
        if let Some(i) = objects
            .iter()
            .enumerate()
            .filter(|(_, o)| o.kind == kind)
            .nth(most)
            .map(|(i, _)| i)
        {
            return Err(err(&places[i], format!("more than {most} {what} on the map")));
        }
    }
    Ok(())
}

/// The map's named rectangles.
fn map_locations(map: &Value) -> Result<Vec<(String, Rect)>, SpatialError> {
    let mut locations = vec![];
    if let Some(locs) = map.get("locations") {
        let locs = obj(locs, "$.map.locations", "an object of named rectangles")?;
        if locs.len() > MAX_LOCATIONS {
            return Err(err(
                "$.map.locations",
                format!("{} locations: at most {MAX_LOCATIONS} are accepted", locs.len()),
            ));
        }
        for (name, r) in locs {
            locations.push((name.clone(), rect(r, &format!("$.map.locations.{name}"))?));
        }
    }
    Ok(locations)
}

/// Agent `a`'s own entries of a start or finish section, and their path: under the agent's
/// name in multi-agent files, else the section itself without its objects.
fn agent_entry(part: &Value, part_path: &str, a: &str) -> Result<(Value, String), SpatialError> {
    match part.get(a) {
        Some(v) if v.is_object() => Ok((v.clone(), format!("{part_path}.{a}"))),
        Some(v) => Err(err(
            &format!("{part_path}.{a}"),
            format!("expected an object (the agent's own state), found {}", brief(v)),
        )),
        None => {
            let mut own = part.clone();
            if let Some(o) = own.as_object_mut() {
                o.remove("objects");
            }
            Ok((own, part_path.to_string()))
        }
    }
}

/// The finish's objects: the planning agent's goal point and the blocks' goal places. Only
/// blocks are carried and only agents move: a goal moving a table is one no plan meets.
fn goal_objects(
    fobjs: &serde_json::Map<String, Value>,
    fobjs_path: &str,
    objects: &[Object],
    agents: &[String],
    budget: &Budget,
) -> Result<GoalPlaces, LoadError> {
    let mut goal_point = None;
    let mut goal_blocks = vec![];
    for (name, v) in fobjs {
        budget.tick()?;
        let path = format!("{fobjs_path}.{name}");
        let Some(i) = objects.iter().position(|o| &o.name == name) else {
            return Err(err(&path, format!("no object \"{name}\" at the start")).into());
        };
        let at = object(name, v, &path, objects[i].kind)?.pos;
        if i == 0 {
            goal_point = Some(at);
        } else if objects[i].kind == Kind::Block {
            goal_blocks.push((i, at));
        } else if !agents.contains(name) && (at - objects[i].pos).norm() > EPS {
            return Err(err(
                &path,
                format!(
                    "{name} stands at ({:.1}, {:.1}) and cannot move: only blocks are carried and agents go",
                    objects[i].pos.x, objects[i].pos.y
                ),
            )
            .into());
        }
    }
    Ok((goal_point, goal_blocks))
}

/// The planning agent's goal point, and each block of the goal with its place.
type GoalPlaces = (Option<Point2<f64>>, Vec<(usize, Point2<f64>)>);

/// The sections a coalition's members are read from, with their paths.
struct Sections<'a> {
    start: (&'a Value, &'a str),
    finish: (&'a Value, &'a str),
    goals: (&'a serde_json::Map<String, Value>, &'a str),
    /// The path of the start's objects.
    objects: &'a str,
}

/// Each agent of a coalition with its own start and goal.
fn members(agents: &[String], s: &Sections, objects: &[Object]) -> Result<Vec<Member>, SpatialError> {
    let mut team = vec![];
    for a in agents {
        let index = objects
            .iter()
            .position(|o| &o.name == a)
            .ok_or_else(|| err(s.objects, format!("no \"{a}\" (an agent of the coalition)")))?;
        let (s_e, s_path) = agent_entry(s.start.0, s.start.1, a)?;
        let (f_e, f_path) = agent_entry(s.finish.0, s.finish.1, a)?;
        let goal_point = match s.goals.0.get(a) {
            Some(v) => Some(object(a, v, &format!("{}.{a}", s.goals.1), Kind::Agent)?.pos),
            None => None,
        };
        team.push(Member {
            name: a.clone(),
            object: index,
            start_orientation: orientation(&s_e, &s_path)?.unwrap_or(NO_ORIENTATION),
            start_holding: holding(&s_e, &s_path, objects)?,
            goal_point,
            goal_orientation: orientation(&f_e, &f_path)?,
            goal_holding: holding(&f_e, &f_path, objects)?,
            area: vec![],
            fences: vec![],
            carries: None,
        });
    }
    Ok(team)
}

/// What the checks of where things stand read: the objects, the walls and the map's size.
struct Scene<'a> {
    objects: &'a [Object],
    walls: &'a [Rect],
    size: Vector2<f64>,
}

/// Is the disc of radius `r` at `p` clear of every wall (touching is allowed)? The first wall
/// it overlaps otherwise.
fn overlapped<'w>(walls: &'w [Rect], p: &Point2<f64>, r: f64, budget: &Budget) -> Result<Option<&'w Rect>, Exhausted> {
    for w in walls {
        budget.tick()?;
        if w.point_distance(p) < r - EPS {
            return Ok(Some(w));
        }
    }
    Ok(None)
}

/// Every agent starts where its disc can be (within the map, clear of the walls, the tables,
/// the obstacles and the other agents), and no table or block stands in a wall: a task
/// otherwise starts in a situation the rules forbid, and whatever plan it got would be a lie.
fn where_they_stand(scene: &Scene, places: &[String], budget: &Budget) -> Result<(), LoadError> {
    let Scene { objects, walls, size } = *scene;
    for (i, o) in objects.iter().enumerate() {
        let at = |what: String| LoadError::Invalid(err(&places[i], what));
        let (x, y) = (o.pos.x, o.pos.y);
        if o.kind == Kind::Obstacle {
            continue;
        }
        if o.kind == Kind::Agent && (x < -EPS || y < -EPS || x > size.x + EPS || y > size.y + EPS) {
            return Err(at(format!(
                "{} starts at ({x:.1}, {y:.1}), outside the map [0, {}] × [0, {}]",
                o.name, size.x, size.y
            )));
        }
        // An agent's whole disc must be clear; a table or block may lean on a wall (the
        // agent reaches it from the other side), but not stand in one.
        let wall = if o.kind == Kind::Agent {
            overlapped(walls, &o.pos, o.r, budget)?
        } else {
            let mut found = None;
            for w in walls {
                budget.tick()?;
                if w.contains(&o.pos) {
                    found = Some(w);
                    break;
                }
            }
            found
        };
        if let Some(w) = wall {
            let what = match o.kind {
                Kind::Agent => "its disc overlaps",
                _ => "its centre lies in",
            };
            return Err(at(format!(
                "{} at ({x:.1}, {y:.1}) with radius {}: {what} the wall [{}, {}, {}, {}]",
                o.name, o.r, w.min.x, w.min.y, w.max.x, w.max.y
            )));
        }
        if o.kind != Kind::Agent {
            continue;
        }
        let other = objects.iter().enumerate().find(|&(j, b)| {
            j != i
                && matches!(b.kind, Kind::Table | Kind::Obstacle | Kind::Agent)
                && (b.pos - o.pos).norm() < o.r + b.r - EPS
        });
        if let Some((_, b)) = other {
            return Err(at(format!(
                "{} at ({x:.1}, {y:.1}) with radius {}: its disc overlaps {} at ({:.1}, {:.1})",
                o.name, o.r, b.name, b.pos.x, b.pos.y
            )));
        }
    }
    Ok(())
}

/// Agent `i`'s goal point `g` must be within `tolerance` of a place its disc can be (in the
/// map, clear of walls, tables and obstacles): else no plan reaches it, and saying so at the
/// file's place is better than a search that cannot end well.
fn goal_fits(
    scene: &Scene,
    i: usize,
    g: Point2<f64>,
    tolerance: f64,
    budget: &Budget,
    path: &str,
) -> Result<(), LoadError> {
    let Scene { objects, walls, size } = *scene;
    let r = objects[i].r;
    let fixed = |p: &Point2<f64>| {
        objects
            .iter()
            .all(|o| !matches!(o.kind, Kind::Table | Kind::Obstacle) || (o.pos - p).norm() >= r + o.r - EPS)
    };
    let inside = |p: &Point2<f64>| p.x >= -EPS && p.y >= -EPS && p.x <= size.x + EPS && p.y <= size.y + EPS;
    // The point itself, then rings within the tolerance (a sample: a place the sample misses
    // is a sliver no disc's path would find either).
    let candidates = std::iter::once(g).chain((1..=4).flat_map(|ring| {
        (0..32).map(move |k| {
            let a = k as f64 * std::f64::consts::PI / 16.0;
            g + Vector2::new(a.cos(), a.sin()) * (tolerance * ring as f64 / 4.0)
        })
    }));
    for p in candidates {
        if inside(&p) && fixed(&p) && overlapped(walls, &p, r, budget)?.is_none() {
            return Ok(());
        }
    }
    Err(err(
        path,
        format!(
            "{}'s goal ({:.1}, {:.1}): no place within the tolerance {tolerance:.1} of it holds the agent's disc (radius {r}) clear of the walls, tables and obstacles, within the map",
            objects[i].name, g.x, g.y
        ),
    )
    .into())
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
