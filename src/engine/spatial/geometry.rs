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
}
