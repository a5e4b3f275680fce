//! The marker element of each shape, shared by the series and their legend
//! glyphs. The macro's names resolve where it is used.

/// Runs `$body` with `$mk` bound to a closure mapping a position to the
/// marker element of the given shape (each shape has its own element type).
macro_rules! for_marker {
    ($shape:expr, $r:expr, $c:expr, $lw:expr, |$mk:ident| $body:expr) => {{
        let (r, c, lw): (i32, RGBColor, u32) = ($r, $c, $lw);
        match $shape {
            Shape::Circle => {
                let $mk = move |pt| Circle::new(pt, r, c.filled());
                $body
            }
            Shape::Square => {
                let s = (r as f64 * 0.9).round() as i32;
                let $mk =
                    move |pt| EmptyElement::at(pt) + Rectangle::new([(-s, -s), (s, s)], c.filled());
                $body
            }
            Shape::Triangle => {
                let t = (r as f64 * 1.25).round() as i32;
                let $mk = move |pt| TriangleMarker::new(pt, t, c.filled());
                $body
            }
            Shape::Cross => {
                let $mk = move |pt| Cross::new(pt, r, c.stroke_width(lw.max(2)));
                $body
            }
        }
    }};
}

pub(super) use for_marker;
