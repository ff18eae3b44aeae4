//! A spatial task's map as data for a picture drawn elsewhere (the web page): its size,
//! walls, objects, the nine regions, named locations, the agent's start and the goal.

use super::focus::regions;
use super::geometry::Rect;
use super::task::{DIRECTIONS, Kind, SpatialTask};
use serde::Serialize;
use utoipa::ToSchema;

/// Rectangles as `[x0, y0, x1, y1]` (x right, y down).
pub type Corners = [f64; 4];

/// A spatial task's map, for drawing it: rectangles are `[x0, y0, x1, y1]`, x right, y
/// down. The plan's steps carry the agent's situation after each.
#[derive(Clone, Debug, PartialEq, Serialize, ToSchema)]
pub struct MapView {
    /// Width and height.
    #[schema(min_items = 2, max_items = 2)]
    pub size: [f64; 2],
    #[schema(value_type = Vec<[f64; 4]>)]
    pub walls: Vec<Corners>,
    /// Every object at the start, the planning agent first.
    pub objects: Vec<MapObject>,
    /// The nine regions of the map.
    pub regions: Vec<NamedRect>,
    /// Named areas of the map.
    pub locations: Vec<NamedRect>,
    pub start: MapStart,
    pub goal: MapGoal,
    /// What confines a coalition's agents (only those whose capabilities do).
    pub capabilities: Vec<MapCapability>,
    /// A coalition's agents at the start, in the coalition's order (empty for one agent).
    pub team: Vec<MapStart>,
}

/// Where an agent of a coalition may go and what it may carry.
#[derive(Clone, Debug, PartialEq, Serialize, ToSchema)]
pub struct MapCapability {
    pub agent: String,
    /// Rectangles the agent keeps within; empty: the whole map.
    #[schema(value_type = Vec<[f64; 4]>)]
    pub area: Vec<Corners>,
    /// The only blocks it may carry; null: any.
    #[schema(required)]
    pub blocks: Option<Vec<String>>,
}

#[derive(Clone, Debug, PartialEq, Serialize, ToSchema)]
pub struct MapObject {
    pub name: String,
    pub kind: Kind,
    pub x: f64,
    pub y: f64,
    /// Radius.
    pub r: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, ToSchema)]
pub struct NamedRect {
    pub name: String,
    #[schema(value_type = [f64; 4], min_items = 4, max_items = 4)]
    pub rect: Corners,
}

/// An agent at the start.
#[derive(Clone, Debug, PartialEq, Serialize, ToSchema)]
pub struct MapStart {
    pub agent: String,
    pub x: f64,
    pub y: f64,
    pub orientation: &'static str,
    /// The block it holds, if any.
    #[schema(required)]
    pub holding: Option<String>,
}

#[derive(Clone, Debug, PartialEq, Serialize, ToSchema)]
pub struct MapGoal {
    /// Where the agent must end, when the goal says.
    #[schema(required)]
    pub point: Option<[f64; 2]>,
    #[schema(required)]
    pub orientation: Option<&'static str>,
    #[schema(required)]
    pub holding: Option<String>,
    /// Blocks the goal places, at their goal points.
    pub blocks: Vec<MapPoint>,
}

#[derive(Clone, Debug, PartialEq, Serialize, ToSchema)]
pub struct MapPoint {
    pub name: String,
    pub x: f64,
    pub y: f64,
}

fn corners(r: &Rect) -> Corners {
    [r.min.x, r.min.y, r.max.x, r.max.y]
}

/// The map of `task`.
pub fn map_view(task: &SpatialTask) -> MapView {
    let name_of = |i: usize| task.objects.get(i).map(|o| o.name.clone());
    let agent = task.agent();
    MapView {
        size: [task.size.x, task.size.y],
        walls: task.walls.iter().map(corners).collect(),
        objects: task
            .objects
            .iter()
            .map(|o| MapObject {
                name: o.name.clone(),
                kind: o.kind,
                x: o.pos.x,
                y: o.pos.y,
                r: o.r,
            })
            .collect(),
        regions: regions(task.size)
            .iter()
            .enumerate()
            .map(|(k, r)| NamedRect {
                name: format!("region-{k}"),
                rect: corners(r),
            })
            .collect(),
        locations: task
            .locations
            .iter()
            .map(|(name, r)| NamedRect {
                name: name.clone(),
                rect: corners(r),
            })
            .collect(),
        start: MapStart {
            agent: task.agent_name.clone(),
            x: agent.pos.x,
            y: agent.pos.y,
            orientation: DIRECTIONS[task.start_orientation.min(DIRECTIONS.len() - 1)],
            holding: task.start_holding.and_then(name_of),
        },
        goal: MapGoal {
            point: task.goal_point.map(|p| [p.x, p.y]),
            orientation: task.goal_orientation.map(|d| DIRECTIONS[d.min(DIRECTIONS.len() - 1)]),
            holding: task.goal_holding.and_then(name_of),
            blocks: task
                .goal_blocks
                .iter()
                .filter_map(|&(i, p)| {
                    Some(MapPoint {
                        name: name_of(i)?,
                        x: p.x,
                        y: p.y,
                    })
                })
                .collect(),
        },
        capabilities: task
            .team
            .iter()
            .filter(|m| !m.area.is_empty() || m.carries.is_some())
            .map(|m| MapCapability {
                agent: m.name.clone(),
                area: m.area.iter().map(corners).collect(),
                blocks: m
                    .carries
                    .as_ref()
                    .map(|c| c.iter().filter_map(|&b| name_of(b)).collect()),
            })
            .collect(),
        team: task
            .team
            .iter()
            .map(|m| {
                let o = &task.objects[m.object];
                MapStart {
                    agent: m.name.clone(),
                    x: o.pos.x,
                    y: o.pos.y,
                    orientation: DIRECTIONS[m.start_orientation.min(DIRECTIONS.len() - 1)],
                    holding: m.start_holding.and_then(name_of),
                }
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::spatial::load;

    #[test]
    fn the_map_names_what_the_task_holds() {
        let domain = include_str!("../../../examples/spatial/domain.json");
        let task = include_str!("../../../examples/spatial/two-rooms.json");
        let t = load(domain, task).unwrap();
        let m = map_view(&t);
        assert_eq!(m.size, [t.size.x, t.size.y]);
        assert_eq!(m.walls.len(), t.walls.len());
        assert_eq!(m.regions.len(), 9);
        assert_eq!(m.objects[0].kind, Kind::Agent);
        assert_eq!(m.start.x, t.agent().pos.x);
        assert!(m.objects.iter().any(|o| o.kind == Kind::Block));
        for r in &m.regions {
            assert!(r.rect[0] < r.rect[2] && r.rect[1] < r.rect[3]);
        }
    }
}
