//! A picture of a spatial task and its plan: walls, tables, blocks, the 9 regions, the
//! agent's path with numbered steps, and the focus cells where the level changes.

use super::focus::regions;
use super::task::{Kind, SpatialTask};
use crate::engine::plan::Plan;
use std::fmt::Write;

/// Text as SVG (XML) text or attribute content: every character that could end the text or
/// the attribute, or start markup, written as its entity, so a name from the task file
/// (`<script>…`, a quote) stays a name.
fn esc(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            // Control characters are not allowed in XML 1.0 at all: a visible stand-in.
            c if (c as u32) < 0x20 && !matches!(c, '\t' | '\n' | '\r') => out.push('\u{fffd}'),
            c => out.push(c),
        }
    }
    out
}

/// The task and its plan as an SVG picture; every name in it escaped.
pub fn draw(task: &SpatialTask, plan: &Plan) -> String {
    let (w, h) = (task.size.x, task.size.y);
    let pad = 30.0;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" viewBox="{} {} {} {}" width="{}" height="{}" font-family="sans-serif">"#,
        -pad,
        -pad,
        w + 2.0 * pad,
        h + 2.0 * pad,
        (w + 2.0 * pad).min(900.0),
        ((h + 2.0 * pad) * (w + 2.0 * pad).min(900.0) / (w + 2.0 * pad)).round()
    );
    let _ = writeln!(
        s,
        r##"<rect x="0" y="0" width="{w}" height="{h}" fill="#fbfbf8" stroke="#999"/>"##
    );
    let fs = (w.min(h) / 45.0).max(4.0);
    for (k, r) in regions(task.size).iter().enumerate() {
        let _ = writeln!(
            s,
            r##"<rect x="{}" y="{}" width="{}" height="{}" fill="none" stroke="#ccc" stroke-dasharray="4 4"/><text x="{}" y="{}" font-size="{fs}" fill="#aaa">region-{k}</text>"##,
            r.min.x,
            r.min.y,
            r.max.x - r.min.x,
            r.max.y - r.min.y,
            r.min.x + 3.0,
            r.min.y + fs + 2.0
        );
    }
    for (i, wl) in task.walls.iter().enumerate() {
        let vanished = i >= task.walls.len() - task.vanished;
        let _ = writeln!(
            s,
            r##"<rect x="{}" y="{}" width="{}" height="{}" fill="{}" stroke="#333" stroke-width="2"/>"##,
            wl.min.x,
            wl.min.y,
            (wl.max.x - wl.min.x).max(0.5),
            (wl.max.y - wl.min.y).max(0.5),
            if vanished { "#d9c7ee" } else { "#555" }
        );
    }
    for o in task.objects.iter().skip(1) {
        let (fill, label) = match o.kind {
            Kind::Table => ("#c8a165", true),
            Kind::Block => ("#4f81bd", true),
            Kind::Agent => ("#9c9", true),
            Kind::Obstacle => ("#888", true),
        };
        let _ = writeln!(
            s,
            r##"<circle cx="{}" cy="{}" r="{}" fill="{fill}" fill-opacity="0.8"/>"##,
            o.pos.x, o.pos.y, o.r
        );
        if label {
            let _ = writeln!(
                s,
                r##"<text x="{}" y="{}" font-size="{fs}" fill="#333">{}</text>"##,
                o.pos.x + o.r + 2.0,
                o.pos.y,
                esc(&o.name)
            );
        }
    }
    if let Some(g) = task.goal_point {
        let _ = writeln!(
            s,
            r##"<circle cx="{}" cy="{}" r="{}" fill="none" stroke="#c33" stroke-dasharray="3 3"/>"##,
            g.x, g.y, task.tolerance
        );
    }
    // The path, with the focus cell drawn where the level changes.
    let a = task.agent();
    let mut pts = vec![(a.pos.x, a.pos.y)];
    for st in &plan.steps {
        if let Some(state) = &st.state {
            if st.action == "move" {
                pts.push((state.x, state.y));
            }
            if st.action == "clarify" {
                let c = state.cell;
                let _ = writeln!(
                    s,
                    r##"<rect x="{}" y="{}" width="{}" height="{}" fill="none" stroke="#e69f00" stroke-opacity="0.7" stroke-width="1.5"/>"##,
                    c[0] - (c[2] - c[0]),
                    c[1] - (c[3] - c[1]),
                    3.0 * (c[2] - c[0]),
                    3.0 * (c[3] - c[1])
                );
            }
        }
    }
    let path: Vec<String> = pts.iter().map(|(x, y)| format!("{x:.1},{y:.1}")).collect();
    let _ = writeln!(
        s,
        r##"<polyline points="{}" fill="none" stroke="#c33" stroke-width="2"/>"##,
        path.join(" ")
    );
    let _ = writeln!(
        s,
        r##"<circle cx="{}" cy="{}" r="{}" fill="#2a2" />"##,
        a.pos.x, a.pos.y, a.r
    );
    let mut n = 0;
    for st in &plan.steps {
        if let (Some(state), "move") = (&st.state, st.action.as_str()) {
            n += 1;
            let _ = writeln!(
                s,
                r##"<text x="{:.1}" y="{:.1}" font-size="{fs}" fill="#c33">{}</text>"##,
                state.x + 3.0,
                state.y - 3.0,
                st.index
            );
        }
    }
    let _ = n;
    let _ = writeln!(
        s,
        r##"<text x="0" y="{}" font-size="{fs}">{} — {:?}, {} steps</text>"##,
        h + fs + 6.0,
        esc(&task.name),
        plan.status,
        plan.steps.len()
    );
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markup_in_names_is_escaped() {
        assert_eq!(
            esc(r#"<script>alert("x" & 'y')</script>"#),
            "&lt;script&gt;alert(&quot;x&quot; &amp; &#39;y&#39;)&lt;/script&gt;"
        );
        assert_eq!(esc("table-1"), "table-1");
        assert_eq!(esc("a\u{1}b"), "a\u{fffd}b");
    }
}
