//! Rounding without libm calls: on baseline x86-64 (no SSE4.1) `f64::floor`
//! and `f64::round` are function calls, and the simulator does several per
//! pixel. Valid for |x| < 2⁶², far beyond any pixel coordinate or
//! disparity step count here.

/// ⌊x⌋ as an integer.
#[inline(always)]
pub fn floor_i64(x: f64) -> i64 {
    let i = x as i64;
    i - ((i as f64) > x) as i64
}

/// ⌈x⌉ as an integer.
#[inline(always)]
pub fn ceil_i64(x: f64) -> i64 {
    let i = x as i64;
    i + ((i as f64) < x) as i64
}

/// x rounded to the nearest integer (halves away from zero, as
/// `f64::round`), as an integer.
#[inline(always)]
pub fn round_i64(x: f64) -> i64 {
    if x >= 0.0 {
        floor_i64(x + 0.5)
    } else {
        -floor_i64(-x + 0.5)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_std() {
        for i in -4000..4000 {
            for x in [
                i as f64 / 8.0,
                i as f64 * 0.37 + 0.001,
                i as f64 - 0.5,
                i as f64 + 0.5,
            ] {
                assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
                assert_eq!(ceil_i64(x), x.ceil() as i64, "{x}");
                assert_eq!(round_i64(x), x.round() as i64, "{x}");
            }
        }
    }
}
