//! The paper's pseudo-physical logic: the 9 static map regions, the agent's focus of
//! attention (3×3 cells centred on it, of the current level's size), what each cell holds,
//! and the relations (include, closely, nearly, far away; 8 directions and inside). Each
//! situation is also written into the sign world model as a meaning of a situation sign.

use super::geometry::Rect;
use super::search::{BlockAt, Space, State};
use super::task::{DIRECTIONS, Kind};
use crate::engine::sign::{EventSpec, Link, MatrixId, Network, SignKind, WorldModel};
use nalgebra::{Point2, Vector2};

/// What a cell (or region) holds.
#[derive(Clone, Debug, PartialEq)]
pub enum Content {
    Nothing,
    /// The cell lies beyond the edge of the map.
    Outside,
    Wall,
    /// Names of objects whose centres lie in it (tables, blocks, other agents).
    Objects(Vec<String>),
}

impl Content {
    pub fn describe(&self) -> String {
        let mut s = String::new();
        self.describe_into(&mut s);
        s
    }

    /// [`Content::describe`] appended to `out`.
    pub fn describe_into(&self, out: &mut String) {
        match self {
            Content::Nothing => out.push_str("nothing"),
            Content::Outside => out.push_str("the edge of the map"),
            Content::Wall => out.push_str("a wall"),
            Content::Objects(names) => {
                for (i, n) in names.iter().enumerate() {
                    if i > 0 {
                        out.push_str(" and ");
                    }
                    out.push_str(n);
                }
            }
        }
    }
}

/// Direction name of focus cell `k` (3i + j, i column, j row) relative to the centre.
pub fn cell_direction(k: usize) -> &'static str {
    match k {
        0 => "above-left",
        1 => "left",
        2 => "below-left",
        3 => "above",
        4 => "inside",
        5 => "below",
        6 => "above-right",
        7 => "right",
        _ => "below-right",
    }
}

/// The focus cell index that lies in orientation `d` (index into [`DIRECTIONS`]).
pub fn cell_of_direction(d: usize) -> usize {
    match DIRECTIONS[d] {
        "above-left" => 0,
        "left" => 1,
        "below-left" => 2,
        "above" => 3,
        "below" => 5,
        "above-right" => 6,
        "right" => 7,
        _ => 8,
    }
}

pub fn regions(size: Vector2<f64>) -> [Rect; 9] {
    let (w, h) = (size.x / 3.0, size.y / 3.0);
    std::array::from_fn(|k| {
        let (i, j) = ((k / 3) as f64, (k % 3) as f64);
        Rect::new(i * w, j * h, (i + 1.0) * w, (j + 1.0) * h)
    })
}

pub fn region_of(size: Vector2<f64>, p: &Point2<f64>) -> usize {
    let i = ((p.x / (size.x / 3.0)).floor() as i64).clamp(0, 2) as usize;
    let j = ((p.y / (size.y / 3.0)).floor() as i64).clamp(0, 2) as usize;
    3 * i + j
}

/// The focus of attention of a situation: its 9 cells and what they hold.
#[derive(Clone, Debug)]
pub struct Focus {
    pub cells: [Rect; 9],
    pub contents: Vec<Content>,
    pub region: usize,
    pub level: u8,
}

fn content(space: &Space, s: &State, cell: &Rect) -> Content {
    let t = space.task;
    let mut names = vec![];
    for (i, o) in t.objects.iter().enumerate() {
        if i == 0 {
            continue;
        }
        let p = match o.kind {
            Kind::Block => {
                if s.blocks[i] == BlockAt::Held {
                    continue;
                }
                space.block_pos(s, i)
            }
            _ => o.pos,
        };
        if cell.contains(&p) {
            names.push(o.name.clone());
        }
    }
    if !names.is_empty() {
        return Content::Objects(names);
    }
    let c = cell.center();
    if c.x < 0.0 || c.y < 0.0 || c.x > t.size.x || c.y > t.size.y {
        return Content::Outside;
    }
    // Only the part of the cell inside the map counts: the border walls lie outside it.
    let map = Rect::new(0.0, 0.0, t.size.x, t.size.y);
    let inside = Rect::new(
        cell.min.x.max(0.0),
        cell.min.y.max(0.0),
        cell.max.x.min(t.size.x),
        cell.max.y.min(t.size.y),
    );
    if map.intersects(cell)
        && t.walls.iter().any(|w| {
            w.intersects(&inside) && !(w.max.x <= 0.0 || w.max.y <= 0.0 || w.min.x >= t.size.x || w.min.y >= t.size.y)
        })
    {
        return Content::Wall;
    }
    Content::Nothing
}

pub fn focus(space: &Space, s: &State) -> Focus {
    let c = space.cell[s.level as usize];
    let cells: [Rect; 9] = std::array::from_fn(|k| {
        let (di, dj) = ((k / 3) as f64 - 1.0, (k % 3) as f64 - 1.0);
        let centre = s.pos + Vector2::new(di * c.x, dj * c.y);
        Rect::new(
            centre.x - c.x / 2.0,
            centre.y - c.y / 2.0,
            centre.x + c.x / 2.0,
            centre.y + c.y / 2.0,
        )
    });
    let contents = cells.iter().map(|r| content(space, s, r)).collect();
    Focus {
        cells,
        contents,
        region: region_of(space.task.size, &s.pos),
        level: s.level,
    }
}

/// Distance relation of a map region to the agent's focus: include (the region holds the
/// agent), closely (it touches the centre cell), nearly (another focus cell), far away.
pub fn region_distance(f: &Focus, region: &Rect, agent: &Point2<f64>) -> &'static str {
    if region.contains(agent) {
        "include"
    } else if region.intersects(&f.cells[4]) {
        "closely"
    } else if f.cells.iter().any(|c| c.intersects(region)) {
        "nearly"
    } else {
        "faraway"
    }
}

/// Direction of a point from the agent: one of the 8, or inside when (nearly) on it.
pub fn direction_to(from: &Point2<f64>, to: &Point2<f64>, slack: f64) -> &'static str {
    let d = to - from;
    let sx = if d.x > slack {
        1
    } else if d.x < -slack {
        -1
    } else {
        0
    };
    let sy = if d.y > slack {
        1
    } else if d.y < -slack {
        -1
    } else {
        0
    };
    match (sx, sy) {
        (-1, -1) => "above-left",
        (-1, 0) => "left",
        (-1, 1) => "below-left",
        (0, -1) => "above",
        (0, 1) => "below",
        (1, -1) => "above-right",
        (1, 0) => "right",
        (1, 1) => "below-right",
        _ => "inside",
    }
}

/// Writes situations into a sign world model: the `Location` and `Content` signs, the
/// relation and direction signs, and one situation sign per recorded situation.
pub struct SituationSigns {
    pub model: WorldModel,
    location: crate::engine::sign::SignId,
    content: crate::engine::sign::SignId,
    /// Signs every situation names, made once: the focus cells, the map regions, the
    /// relations and the contents.
    cells: [crate::engine::sign::SignId; 9],
    regions: [crate::engine::sign::SignId; 9],
    fixed: Fixed,
    /// The map situation's contents while the blocks stay where they are.
    map_contents: Option<(Vec<BlockAt>, Vec<Content>)>,
}

/// Sign ids of the words a situation uses.
struct Fixed {
    closely: crate::engine::sign::SignId,
    nothing: crate::engine::sign::SignId,
    outside: crate::engine::sign::SignId,
    wall: crate::engine::sign::SignId,
    orientation: crate::engine::sign::SignId,
    holding: crate::engine::sign::SignId,
    handempty: crate::engine::sign::SignId,
}

impl Default for SituationSigns {
    fn default() -> Self {
        Self::new()
    }
}

impl SituationSigns {
    pub fn new() -> Self {
        let mut model = WorldModel::new();
        let location = model.add_sign("Location", SignKind::Predicate);
        let content = model.add_sign("Content", SignKind::Predicate);
        for r in ["include", "contain", "closely", "nearly", "faraway"] {
            model.add_sign(r, SignKind::Predicate);
        }
        for d in DIRECTIONS.iter().chain(["inside"].iter()) {
            model.add_sign(d, SignKind::Object);
        }
        let cells = std::array::from_fn(|k| model.add_sign(&format!("cell-{k}"), SignKind::Object));
        let regions = std::array::from_fn(|k| model.add_sign(&format!("region-{k}"), SignKind::Object));
        let fixed = Fixed {
            closely: model.sign_named(SignKind::Predicate, "closely").expect("made above"),
            nothing: model.add_sign("nothing", SignKind::Object),
            outside: model.add_sign("outside", SignKind::Object),
            wall: model.add_sign("wall", SignKind::Object),
            orientation: model.add_sign("orientation", SignKind::Predicate),
            holding: model.add_sign("holding", SignKind::Predicate),
            handempty: model.add_sign("handempty", SignKind::Predicate),
        };
        SituationSigns {
            model,
            location,
            content,
            cells,
            regions,
            fixed,
            map_contents: None,
        }
    }

    fn content_links(&mut self, c: &Content) -> Vec<Link> {
        match c {
            Content::Nothing => vec![Link::any(self.fixed.nothing)],
            Content::Outside => vec![Link::any(self.fixed.outside)],
            Content::Wall => vec![Link::any(self.fixed.wall)],
            Content::Objects(names) => names
                .iter()
                .map(|n| Link::any(self.model.add_sign(n, SignKind::Object)))
                .collect(),
        }
    }

    /// The focus situation (cells around the agent) and the map situation (the 9 regions)
    /// of `s`, as meanings of a new situation sign; returns (focus, map) matrices.
    pub fn record(&mut self, name: &str, space: &Space, s: &State, f: &Focus) -> (MatrixId, MatrixId) {
        let sign = self.model.add_sign(name, SignKind::Situation);
        let closely = self.fixed.closely;
        let mut events = vec![];
        for k in (0..9).filter(|&k| k != 4) {
            let cell = self.cells[k];
            let mut held = vec![Link::any(self.content), Link::any(cell)];
            held.extend(self.content_links(&f.contents[k]));
            events.push(EventSpec::of(held));
            let dir = self.model.sign_named(SignKind::Object, cell_direction(k)).unwrap();
            events.push(EventSpec::of(vec![
                Link::any(self.location),
                Link::any(closely),
                Link::any(cell),
                Link::any(dir),
            ]));
        }
        let centre = self.cells[4];
        let i = self.model.i;
        events.push(EventSpec::of(vec![
            Link::any(self.content),
            Link::any(centre),
            Link::any(i),
        ]));
        if let Some(name) = super::task::orientation_name(s.orientation) {
            let orient = self.model.sign_named(SignKind::Object, name).unwrap();
            let orientation = self.fixed.orientation;
            events.push(EventSpec::of(vec![
                Link::any(orientation),
                Link::any(i),
                Link::any(orient),
            ]));
        }
        let hand = match s.holding {
            Some(b) => {
                let h = self.fixed.holding;
                let bs = self.model.add_sign(&space.task.objects[b].name, SignKind::Object);
                vec![Link::any(h), Link::any(i), Link::any(bs)]
            }
            None => vec![Link::any(self.fixed.handempty), Link::any(i)],
        };
        events.push(EventSpec::of(hand));
        let focus_m = self.model.add_matrix(sign, Network::Meaning, &events, &[]);
        let regs = regions(space.task.size);
        // What the regions hold changes only when a block moves.
        let contents = match self.map_contents.take() {
            Some((blocks, c)) if blocks == s.blocks => c,
            _ => regs.iter().map(|r| content(space, s, r)).collect(),
        };
        let mut map_events = vec![];
        for (k, r) in regs.iter().enumerate() {
            let rs = self.regions[k];
            let mut held = vec![Link::any(self.content), Link::any(rs)];
            held.extend(self.content_links(&contents[k]));
            map_events.push(EventSpec::of(held));
            let dist = self
                .model
                .sign_named(SignKind::Predicate, region_distance(f, r, &s.pos))
                .unwrap();
            let dir = self
                .model
                .sign_named(SignKind::Object, direction_to(&s.pos, &r.center(), r.max.x - r.min.x))
                .unwrap();
            map_events.push(EventSpec::of(vec![
                Link::any(self.location),
                Link::any(rs),
                Link::any(dist),
                Link::any(dir),
            ]));
        }
        let map_m = self.model.add_matrix(sign, Network::Meaning, &map_events, &[]);
        self.map_contents = Some((s.blocks.clone(), contents));
        (focus_m, map_m)
    }
}
