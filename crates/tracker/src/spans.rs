//! The union of a few pixel rectangles as merged row spans: what the first
//! block of a frame and the occlusion posterior visit instead of the
//! bounding rectangle of every box (which, for boxes spread over the image,
//! is most of it while the boxes cover a fraction).

use depth_render::rect::PixelRect;

/// One row's run of pixels: row `y`, columns `x0..=x1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Span {
    /// Row.
    pub y: usize,
    /// First column.
    pub x0: usize,
    /// Last column (inclusive).
    pub x1: usize,
}

/// Replaces `out` by the spans covering exactly the union of `rects`: row
/// by row, top to bottom, each row's spans left to right, disjoint and not
/// touching (touching runs are merged).
pub(crate) fn union_spans(rects: &[PixelRect], out: &mut Vec<Span>) {
    out.clear();
    let Some(top) = rects.iter().map(|r| r.y0).min() else {
        return;
    };
    let bottom = rects.iter().map(|r| r.y1).max().unwrap_or(top);
    let mut row: Vec<(usize, usize)> = Vec::with_capacity(rects.len());
    for y in top..=bottom {
        row.clear();
        row.extend(
            rects
                .iter()
                .filter(|r| r.y0 <= y && y <= r.y1)
                .map(|r| (r.x0 as usize, r.x1 as usize)),
        );
        row.sort_unstable();
        let mut it = row.iter();
        let Some(&(mut a, mut b)) = it.next() else {
            continue;
        };
        for &(c, d) in it {
            if c <= b + 1 {
                b = b.max(d);
            } else {
                out.push(Span {
                    y: y as usize,
                    x0: a,
                    x1: b,
                });
                (a, b) = (c, d);
            }
        }
        out.push(Span {
            y: y as usize,
            x0: a,
            x1: b,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spans_cover_the_union_exactly_once() {
        let rects = [
            PixelRect::new(2, 1, 10, 4).unwrap(),
            PixelRect::new(11, 3, 15, 8).unwrap(), // touches the first
            PixelRect::new(20, 0, 22, 2).unwrap(),
            PixelRect::new(5, 6, 7, 9).unwrap(),
            PixelRect::new(6, 7, 13, 7).unwrap(), // overlaps two
        ];
        let mut spans = Vec::new();
        union_spans(&rects, &mut spans);
        let mut seen = vec![vec![0u32; 30]; 12];
        for (i, s) in spans.iter().enumerate() {
            assert!(s.x0 <= s.x1);
            if i > 0 {
                let p = spans[i - 1];
                assert!(
                    p.y < s.y || (p.y == s.y && p.x1 + 1 < s.x0),
                    "{p:?} then {s:?}"
                );
            }
            for n in &mut seen[s.y][s.x0..=s.x1] {
                *n += 1;
            }
        }
        for (y, row) in seen.iter().enumerate() {
            for (x, &n) in row.iter().enumerate() {
                let inside = rects.iter().any(|r| r.contains(x as u32, y as u32));
                assert_eq!(n, u32::from(inside), "pixel ({x}, {y})");
            }
        }
        union_spans(&[], &mut spans);
        assert!(spans.is_empty());
    }
}
