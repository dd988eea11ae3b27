//! Norms and unit vectors that neither overflow nor underflow (theory §7): a quaternion of
//! norm 1e200 or a position of 1e200 must normalise like any other.

/// The Euclidean norm, scaled by the largest magnitude first so that squares cannot overflow
/// (or underflow to zero). Infinite only if an entry is.
pub fn norm(v: &[f64]) -> f64 {
    let big = v.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    if big == 0.0 || !big.is_finite() {
        return big;
    }
    let s: f64 = v.iter().map(|x| (x / big) * (x / big)).sum();
    big * s.sqrt()
}

/// `v / |v|`, computed without overflow; `None` for the zero vector (or a non-finite one).
pub fn try_unit(v: &[f64]) -> Option<Vec<f64>> {
    let big = v.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    if big == 0.0 || !big.is_finite() {
        return None;
    }
    let scaled: Vec<f64> = v.iter().map(|x| x / big).collect();
    let n = scaled.iter().map(|x| x * x).sum::<f64>().sqrt();
    Some(scaled.into_iter().map(|x| x / n).collect())
}

/// A certificate direction as printed: `v / |v|` with entries below `snap` (rounding noise
/// of an exact zero) set to 0 and the result normalised again; zero stays zero.
pub fn unit_snapped(v: &[f64], snap: f64) -> Vec<f64> {
    let Some(u) = try_unit(v) else {
        return vec![0.0; v.len()];
    };
    let snapped: Vec<f64> = u
        .iter()
        .map(|&x| if x.abs() < snap { 0.0 } else { x })
        .collect();
    try_unit(&snapped).unwrap_or(u)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn huge_and_tiny_vectors_normalise() {
        assert!((norm(&[3e200, 4e200]) / 5e200 - 1.0).abs() < 1e-15);
        assert!((norm(&[3e-200, 4e-200]) / 5e-200 - 1.0).abs() < 1e-15);
        let u = try_unit(&[0.0, 1e300, 1e300]).unwrap();
        assert!((u[1] - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-15);
        assert!(try_unit(&[0.0, 0.0]).is_none());
        assert!(try_unit(&[f64::INFINITY, 0.0]).is_none());
    }

    #[test]
    fn snapping_keeps_a_unit_vector() {
        let u = unit_snapped(&[1e-17, 2.0, 0.0], 1e-14);
        assert_eq!(u, vec![0.0, 1.0, 0.0]);
    }
}
