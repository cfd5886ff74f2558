//! Inclusive pixel rectangles: object footprints and render regions.

use crate::camera::Camera;

/// An inclusive rectangle of pixels: columns `x0..=x1`, rows `y0..=y1`.
/// Never empty (`x0 <= x1`, `y0 <= y1`); "nothing" is `Option::None`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PixelRect {
    /// First column.
    pub x0: u32,
    /// First row.
    pub y0: u32,
    /// Last column (inclusive).
    pub x1: u32,
    /// Last row (inclusive).
    pub y1: u32,
}

impl PixelRect {
    /// A rectangle from inclusive bounds; `None` if empty (`x0 > x1` or `y0 > y1`).
    pub fn new(x0: u32, y0: u32, x1: u32, y1: u32) -> Option<PixelRect> {
        (x0 <= x1 && y0 <= y1).then_some(PixelRect { x0, y0, x1, y1 })
    }

    /// The whole image of `camera`.
    pub fn full(camera: &Camera) -> PixelRect {
        PixelRect {
            x0: 0,
            y0: 0,
            x1: camera.width.saturating_sub(1),
            y1: camera.height.saturating_sub(1),
        }
    }

    /// Number of columns.
    pub fn width(&self) -> u32 {
        self.x1 - self.x0 + 1
    }

    /// Number of rows.
    pub fn height(&self) -> u32 {
        self.y1 - self.y0 + 1
    }

    /// Number of pixels.
    pub fn area(&self) -> usize {
        self.width() as usize * self.height() as usize
    }

    /// Whether pixel `(col, row)` is inside.
    pub fn contains(&self, col: u32, row: u32) -> bool {
        (self.x0..=self.x1).contains(&col) && (self.y0..=self.y1).contains(&row)
    }

    /// The smallest rectangle holding both.
    pub fn union(&self, other: &PixelRect) -> PixelRect {
        PixelRect {
            x0: self.x0.min(other.x0),
            y0: self.y0.min(other.y0),
            x1: self.x1.max(other.x1),
            y1: self.y1.max(other.y1),
        }
    }

    /// The pixels in both, if any.
    pub fn intersect(&self, other: &PixelRect) -> Option<PixelRect> {
        PixelRect::new(
            self.x0.max(other.x0),
            self.y0.max(other.y0),
            self.x1.min(other.x1),
            self.y1.min(other.y1),
        )
    }

    /// Whether the two share at least one pixel.
    pub fn overlaps(&self, other: &PixelRect) -> bool {
        self.intersect(other).is_some()
    }

    /// Union of two optional rectangles.
    pub fn union_opt(a: Option<PixelRect>, b: Option<PixelRect>) -> Option<PixelRect> {
        match (a, b) {
            (Some(a), Some(b)) => Some(a.union(&b)),
            (a, None) => a,
            (None, b) => b,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_operations() {
        let a = PixelRect::new(0, 0, 9, 4).unwrap();
        let b = PixelRect::new(5, 3, 20, 10).unwrap();
        assert_eq!(a.union(&b), PixelRect::new(0, 0, 20, 10).unwrap());
        assert_eq!(a.intersect(&b), PixelRect::new(5, 3, 9, 4));
        assert_eq!(a.area(), 50);
        assert!(PixelRect::new(3, 0, 2, 0).is_none());
        assert!(
            a.intersect(&PixelRect::new(10, 0, 12, 1).unwrap())
                .is_none()
        );
    }
}
