//! AB2's exact energy factor per step on an undamped contact, shared by
//! the physics tests and the long-run energy bench.

/// `|ζ|²` of the principal root of AB2's characteristic polynomial
/// `ζ² − (1 + 3z/2) ζ + z/2 = 0` at `z = iθ`: the exact energy factor per step.
pub fn energy_factor(theta: f64) -> f64 {
    // Complex arithmetic by hand: b = −(1 + 1.5 iθ), c = 0.5 iθ, ζ = (−b + √(b² − 4c))/2.
    let (br, bi) = (-1.0, -1.5 * theta);
    let (dr, di) = (br * br - bi * bi, 2.0 * br * bi - 2.0 * theta);
    let m = (dr * dr + di * di).sqrt();
    let (sr, si) = (
        ((m + dr) / 2.0).sqrt(),
        di.signum() * ((m - dr) / 2.0).sqrt(),
    );
    let (zr, zi) = ((-br + sr) / 2.0, (-bi + si) / 2.0);
    zr * zr + zi * zi
}
