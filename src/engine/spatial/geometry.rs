//! Geometry of the disc-shaped agent among rectangles and discs (nalgebra points).

use nalgebra::Point2;

/// An axis-aligned rectangle, normalised so that `min <= max` (degenerate ones allowed).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rect {
    pub min: Point2<f64>,
    pub max: Point2<f64>,
}

impl Rect {
    pub fn new(x1: f64, y1: f64, x2: f64, y2: f64) -> Self {
        Rect {
            min: Point2::new(x1.min(x2), y1.min(y2)),
            max: Point2::new(x1.max(x2), y1.max(y2)),
        }
    }

    pub fn contains(&self, p: &Point2<f64>) -> bool {
        p.x >= self.min.x && p.x <= self.max.x && p.y >= self.min.y && p.y <= self.max.y
    }

    /// Do the closed rectangles overlap (touching counts)?
    pub fn intersects(&self, o: &Rect) -> bool {
        self.min.x <= o.max.x && o.min.x <= self.max.x && self.min.y <= o.max.y && o.min.y <= self.max.y
    }

    pub fn point_distance(&self, p: &Point2<f64>) -> f64 {
        let dx = (self.min.x - p.x).max(0.0).max(p.x - self.max.x);
        let dy = (self.min.y - p.y).max(0.0).max(p.y - self.max.y);
        // sqrt rather than hypot: no overflow is possible here, and hypot is several times slower.
        (dx * dx + dy * dy).sqrt()
    }

    pub fn center(&self) -> Point2<f64> {
        nalgebra::center(&self.min, &self.max)
    }
}

/// Distance from `p` to the segment `a`–`b`.
pub fn point_segment_distance(p: &Point2<f64>, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
    let v = b - a;
    let l = v.norm_squared();
    let t = if l == 0.0 {
        0.0
    } else {
        ((p - a).dot(&v) / l).clamp(0.0, 1.0)
    };
    (p - (a + v * t)).norm()
}

/// Does the segment `a`–`b` meet the closed rectangle (Liang–Barsky clipping)?
pub fn segment_hits_rect(a: &Point2<f64>, b: &Point2<f64>, r: &Rect) -> bool {
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    let d = b - a;
    for (p, q) in [
        (-d.x, a.x - r.min.x),
        (d.x, r.max.x - a.x),
        (-d.y, a.y - r.min.y),
        (d.y, r.max.y - a.y),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return false;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}

/// Distance between the segment `a`–`b` and a rectangle.
pub fn segment_rect_distance(a: &Point2<f64>, b: &Point2<f64>, r: &Rect) -> f64 {
    if segment_hits_rect(a, b, r) {
        return 0.0;
    }
    let corners = [
        r.min,
        Point2::new(r.min.x, r.max.y),
        Point2::new(r.max.x, r.min.y),
        r.max,
    ];
    corners
        .iter()
        .map(|c| point_segment_distance(c, a, b))
        .fold(r.point_distance(a).min(r.point_distance(b)), f64::min)
}

/// Tolerance for touching: a disc exactly at distance r is free.
pub const EPS: f64 = 1e-6;

/// The parts of the map `[0, size]` outside every rectangle of `area`, as few rectangles:
/// an agent confined to `area` meets them as walls. The map is cut along every edge of the
/// area's rectangles; each piece outside them all is kept, and pieces side by side in a row,
/// then rows of the same span one above another, are merged.
pub fn complement(size: &nalgebra::Vector2<f64>, area: &[Rect]) -> Vec<Rect> {
    let cuts = |lo: fn(&Rect) -> f64, hi: fn(&Rect) -> f64, side: f64| {
        let mut v: Vec<f64> = vec![0.0, side];
        for r in area {
            v.push(lo(r).clamp(0.0, side));
            v.push(hi(r).clamp(0.0, side));
        }
        v.sort_by(f64::total_cmp);
        v.dedup_by(|a, b| (*a - *b).abs() <= EPS);
        v
    };
    let xs = cuts(|r| r.min.x, |r| r.max.x, size.x);
    let ys = cuts(|r| r.min.y, |r| r.max.y, size.y);
    // Runs of outside pieces per row: (x0, x1) spans.
    let mut out: Vec<Rect> = vec![];
    let mut open: Vec<Rect> = vec![]; // rectangles still growing downwards
    for j in 0..ys.len() - 1 {
        let (y0, y1) = (ys[j], ys[j + 1]);
        let mut spans: Vec<(f64, f64)> = vec![];
        for i in 0..xs.len() - 1 {
            let (x0, x1) = (xs[i], xs[i + 1]);
            let c = Point2::new((x0 + x1) / 2.0, (y0 + y1) / 2.0);
            if area.iter().any(|r| r.contains(&c)) {
                continue;
            }
            match spans.last_mut() {
                Some(s) if (s.1 - x0).abs() <= EPS => s.1 = x1,
                _ => spans.push((x0, x1)),
            }
        }
        let mut next = vec![];
        for (x0, x1) in spans {
            match open
                .iter()
                .position(|r| (r.min.x - x0).abs() <= EPS && (r.max.x - x1).abs() <= EPS)
            {
                Some(k) => {
                    let mut r = open.swap_remove(k);
                    r.max.y = y1;
                    next.push(r);
                }
                None => next.push(Rect::new(x0, y0, x1, y1)),
            }
        }
        out.append(&mut open);
        open = next;
    }
    out.append(&mut open);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_and_rectangle_distances() {
        let r = Rect::new(10.0, 10.0, 20.0, 20.0);
        let (a, b) = (Point2::new(0.0, 0.0), Point2::new(30.0, 0.0));
        assert!((segment_rect_distance(&a, &b, &r) - 10.0).abs() < 1e-9);
        assert_eq!(
            segment_rect_distance(&Point2::new(0.0, 15.0), &Point2::new(30.0, 15.0), &r),
            0.0
        );
        // Degenerate wall (a line) and a diagonal pass near its corner.
        let line = Rect::new(5.0, 0.0, 5.0, 10.0);
        let d = segment_rect_distance(&Point2::new(0.0, 20.0), &Point2::new(10.0, 12.0), &line);
        assert!(d > 0.0 && d < 10.0);
        assert!(
            (point_segment_distance(&Point2::new(5.0, 5.0), &Point2::new(0.0, 0.0), &Point2::new(10.0, 0.0)) - 5.0)
                .abs()
                < 1e-9
        );
        assert!(r.intersects(&Rect::new(20.0, 20.0, 30.0, 30.0)));
        assert!(!r.intersects(&Rect::new(21.0, 20.0, 30.0, 30.0)));
    }

    #[test]
    fn the_complement_of_an_area_covers_exactly_the_rest_of_the_map() {
        let size = nalgebra::Vector2::new(100.0, 100.0);
        // The left half: one rectangle outside it, the right half.
        assert_eq!(
            complement(&size, &[Rect::new(0.0, 0.0, 50.0, 100.0)]),
            vec![Rect::new(50.0, 0.0, 100.0, 100.0)]
        );
        // The whole map: nothing outside.
        assert!(complement(&size, &[Rect::new(-10.0, -10.0, 200.0, 200.0)]).is_empty());
        // An L of two rectangles: every point is in the area or in the complement, never both.
        let area = [Rect::new(0.0, 0.0, 30.0, 100.0), Rect::new(0.0, 70.0, 100.0, 100.0)];
        let out = complement(&size, &area);
        assert_eq!(out.len(), 1, "{out:?}");
        for i in 0..=20 {
            for j in 0..=20 {
                let p = Point2::new(i as f64 * 5.0 + 0.5, j as f64 * 5.0 + 0.5);
                if p.x > 100.0 || p.y > 100.0 {
                    continue;
                }
                let inside = area.iter().any(|r| r.contains(&p));
                let outside = out.iter().any(|r| r.contains(&p));
                assert!(inside != outside, "{p:?}: in the area {inside}, outside {outside}");
            }
        }
    }
}
