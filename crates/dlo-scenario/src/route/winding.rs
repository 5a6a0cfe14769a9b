//! The cable's winding about each obstacle, seen from above: which way round the
//! obstacles it goes, the part of a shape the MSE sees least when the cable must be
//! carried around a peg.

/// The winding angle (radians) of the polyline `points` about the vertical axis
/// through `(cx, cy)`: the sum of the signed angles each segment sweeps, seen from
/// above (positive anticlockwise). A segment through the axis itself adds 0.
pub(super) fn winding(points: &[[f64; 3]], centre: [f64; 2]) -> f64 {
    points
        .windows(2)
        .map(|w| {
            let (ax, ay) = (w[0][0] - centre[0], w[0][1] - centre[1]);
            let (bx, by) = (w[1][0] - centre[0], w[1][1] - centre[1]);
            let cross = ax * by - ay * bx;
            let dot = ax * bx + ay * by;
            if cross == 0.0 && dot <= 0.0 {
                0.0
            } else {
                cross.atan2(dot)
            }
        })
        .sum()
}

/// The windings of `points` about each of `centres`.
pub(super) fn windings(points: &[[f64; 3]], centres: &[[f64; 2]]) -> Vec<f64> {
    centres.iter().map(|c| winding(points, *c)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn arc(from: f64, to: f64, n: usize) -> Vec<[f64; 3]> {
        (0..=n)
            .map(|k| {
                let t = from + (to - from) * k as f64 / n as f64;
                [1.0 + 2.0 * t.cos(), -1.0 + 2.0 * t.sin(), 5.0]
            })
            .collect()
    }

    #[test]
    fn a_half_turn_anticlockwise_is_pi_and_clockwise_minus_pi() {
        assert!((winding(&arc(0.0, PI, 40), [1.0, -1.0]) - PI).abs() < 1e-12);
        assert!((winding(&arc(PI, 0.0, 40), [1.0, -1.0]) + PI).abs() < 1e-12);
        assert!((winding(&arc(0.0, 3.0 * PI, 90), [1.0, -1.0]) - 3.0 * PI).abs() < 1e-12);
    }

    #[test]
    fn a_line_past_the_axis_sweeps_less_than_pi_and_the_side_gives_the_sign() {
        let line = |y: f64| vec![[-100.0, y, 0.0], [100.0, y, 0.0]];
        let above = winding(&line(1.0), [0.0, 0.0]);
        let below = winding(&line(-1.0), [0.0, 0.0]);
        assert!(above < 0.0 && above > -PI, "{above}");
        assert!((above + below).abs() < 1e-12);
        assert!(above + PI < 0.05);
        assert_eq!(windings(&line(1.0), &[[0.0, 0.0], [0.0, 2.0]]).len(), 2);
    }

    #[test]
    fn a_point_on_the_axis_adds_nothing() {
        let through = vec![[-1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
        assert!(winding(&through, [0.0, 0.0]).is_finite());
        assert_eq!(
            winding(&[[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]], [0.0, 0.0]),
            0.0
        );
    }
}
