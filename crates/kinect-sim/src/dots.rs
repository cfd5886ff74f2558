//! The fixed speckle-dot pattern of the projector, as seen by the camera.
//!
//! The Kinect's pattern is pseudo-random but evenly spread. We generate it
//! as a jittered grid: one dot at a hashed position inside every
//! `cell × cell` block of pixels. The pattern depends only on its seed and
//! the image size, never on the frame.

use crate::hash::{mix64, stream_key};

/// A dot pattern over an image, with the number of dots in every pixel's
/// (clipped) square window precomputed.
#[derive(Debug, Clone, PartialEq)]
pub struct DotPattern {
    width: usize,
    height: usize,
    radius: usize,
    is_dot: Vec<bool>,
    window_dots: Vec<u16>,
    next_dot: Vec<u32>,
    dot_list: Vec<u32>,
}

impl DotPattern {
    /// Generates the pattern for a `width × height` image with one dot per
    /// `cell × cell` block, and counts the dots in every pixel's window of
    /// side `window` (odd), clipped at the image border.
    ///
    /// # Panics
    /// If `cell` is 0 or `window` is even (validated configs never are).
    pub fn new(width: u32, height: u32, cell: u32, window: u32, seed: u64) -> Self {
        assert!(
            cell > 0 && !window.is_multiple_of(2),
            "cell > 0, odd window"
        );
        let (w, h, s) = (width as usize, height as usize, cell as usize);
        let key = stream_key(seed, 0, 0x444f_5453);
        let mut is_dot = vec![false; w * h];
        for by in 0..h.div_ceil(s) {
            for bx in 0..w.div_ceil(s) {
                let r = mix64(key ^ mix64((by as u64) << 32 | bx as u64));
                let ox = (r % s as u64) as usize;
                let oy = ((r >> 32) % s as u64) as usize;
                let (x, y) = (bx * s + ox, by * s + oy);
                if x < w && y < h {
                    is_dot[y * w + x] = true;
                }
            }
        }
        let radius = window as usize / 2;
        // Summed-area table of the dots, then one O(1) box count per pixel.
        let mut sat = vec![0u32; (w + 1) * (h + 1)];
        for y in 0..h {
            let mut run = 0u32;
            for x in 0..w {
                run += is_dot[y * w + x] as u32;
                sat[(y + 1) * (w + 1) + x + 1] = sat[y * (w + 1) + x + 1] + run;
            }
        }
        let mut window_dots = vec![0u16; w * h];
        for y in 0..h {
            let (y0, y1) = (y.saturating_sub(radius), (y + radius + 1).min(h));
            for x in 0..w {
                let (x0, x1) = (x.saturating_sub(radius), (x + radius + 1).min(w));
                let n = sat[y1 * (w + 1) + x1] + sat[y0 * (w + 1) + x0]
                    - sat[y0 * (w + 1) + x1]
                    - sat[y1 * (w + 1) + x0];
                window_dots[y * w + x] = n as u16;
            }
        }
        // next_dot[p]: column of the first dot at or right of p in its row
        // (the width if none).
        let mut next_dot = vec![w as u32; w * h];
        for y in 0..h {
            let mut next = w as u32;
            for x in (0..w).rev() {
                if is_dot[y * w + x] {
                    next = x as u32;
                }
                next_dot[y * w + x] = next;
            }
        }
        let dot_list = (0..w * h)
            .filter(|&p| is_dot[p])
            .map(|p| p as u32)
            .collect();
        DotPattern {
            dot_list,
            width: w,
            height: h,
            radius,
            is_dot,
            window_dots,
            next_dot,
        }
    }

    /// Image width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Image height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Half the window side (the window is `2·radius + 1` pixels wide).
    pub fn radius(&self) -> usize {
        self.radius
    }

    /// One flag per pixel (row-major): a dot falls on this pixel.
    pub fn is_dot(&self) -> &[bool] {
        &self.is_dot
    }

    /// Number of dots in each pixel's window, clipped at the border.
    pub fn window_dots(&self) -> &[u16] {
        &self.window_dots
    }

    /// For each pixel, the column of the first dot at or right of it in its
    /// row (the width if there is none).
    pub fn next_dot(&self) -> &[u32] {
        &self.next_dot
    }

    /// The dot pixels' indices, row-major order.
    pub fn dot_list(&self) -> &[u32] {
        &self.dot_list
    }

    /// Fraction of pixels that hold a dot.
    pub fn density(&self) -> f64 {
        self.is_dot.iter().filter(|&&d| d).count() as f64 / self.is_dot.len().max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_dot_per_cell_and_window_counts_match_brute_force() {
        let p = DotPattern::new(31, 20, 3, 9, 42);
        // 31x20 with 3x3 cells: cells cut by the border may lose their dot.
        let full_cells = (31 / 3) * (20 / 3);
        let n = p.is_dot().iter().filter(|&&d| d).count();
        assert!(n >= full_cells && n <= 11 * 7, "{n}");
        for y in 0..20usize {
            for x in 0..31usize {
                let mut c = 0;
                for yy in y.saturating_sub(4)..(y + 5).min(20) {
                    for xx in x.saturating_sub(4)..(x + 5).min(31) {
                        c += p.is_dot()[yy * 31 + xx] as u16;
                    }
                }
                assert_eq!(p.window_dots()[y * 31 + x], c, "({x},{y})");
            }
        }
        assert_eq!(p, DotPattern::new(31, 20, 3, 9, 42));
        assert_ne!(p, DotPattern::new(31, 20, 3, 9, 43));
    }
}
