//! Frames and rotations (theory §1, §2, §7): quaternions, rotation matrices, planar angles,
//! and the contact frame built from a normal alone.
//!
//! Planar frames are embedded in 3-D: a 2×2 rotation sits in the top-left block of a 3×3
//! matrix with R₃₃ = 1, so that one grasp-map routine serves both spaces.

use nalgebra::{Matrix2, Matrix3, Quaternion, UnitQuaternion, Vector2, Vector3};

/// Why a rotation was refused; turned into a keyed [`crate::InputError`] by the caller.
pub type FrameResult<T> = Result<T, String>;

/// A quaternion `[w, x, y, z]`, normalised; zero is refused.
pub fn from_quaternion(q: [f64; 4]) -> FrameResult<Matrix3<f64>> {
    let quat = Quaternion::new(q[0], q[1], q[2], q[3]);
    let norm = quat.norm();
    if norm.is_nan() || norm <= 1e-12 {
        return Err("must not be the zero quaternion ([w, x, y, z], normalised on read)".into());
    }
    Ok(UnitQuaternion::from_quaternion(quat)
        .to_rotation_matrix()
        .into_inner())
}

/// A 3×3 rotation written row by row; must be proper orthonormal within `tol`.
pub fn from_rows3(rows: [[f64; 3]; 3], tol: f64) -> FrameResult<Matrix3<f64>> {
    let r = Matrix3::from_fn(|i, j| rows[i][j]);
    check_rotation(
        r.transpose() * r - Matrix3::identity(),
        r.determinant(),
        tol,
    )?;
    Ok(r)
}

/// A 2×2 planar rotation written row by row, embedded in 3-D.
pub fn from_rows2(rows: [[f64; 2]; 2], tol: f64) -> FrameResult<Matrix3<f64>> {
    let r = Matrix2::from_fn(|i, j| rows[i][j]);
    check_rotation(
        r.transpose() * r - Matrix2::identity(),
        r.determinant(),
        tol,
    )?;
    Ok(embed2(r))
}

fn check_rotation<D: nalgebra::Dim, S: nalgebra::storage::Storage<f64, D, D>>(
    deviation: nalgebra::Matrix<f64, D, D, S>,
    det: f64,
    tol: f64,
) -> FrameResult<()> {
    let worst = deviation.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    if worst > tol {
        return Err(format!(
            "must be orthonormal (RᵀR = I within {tol:e}); it is off by {worst:.3}"
        ));
    }
    if (det - 1.0).abs() > tol {
        return Err(format!(
            "must be a proper rotation (det = +1); its determinant is {det:.6}"
        ));
    }
    Ok(())
}

/// Counter-clockwise planar rotation by `angle` radians, embedded in 3-D.
pub fn from_angle(angle: f64) -> Matrix3<f64> {
    let (s, c) = angle.sin_cos();
    embed2(Matrix2::new(c, -s, s, c))
}

fn embed2(r: Matrix2<f64>) -> Matrix3<f64> {
    Matrix3::new(
        r[(0, 0)],
        r[(0, 1)],
        0.0,
        r[(1, 0)],
        r[(1, 1)],
        0.0,
        0.0,
        0.0,
        1.0,
    )
}

/// Spatial contact frame from an inward normal (theory §2): z = n/|n|; e = the coordinate
/// axis with the smallest |n_j| (first such j); x = normalize(n × e); y = z × x.
pub fn frame_from_normal3(n: [f64; 3]) -> FrameResult<Matrix3<f64>> {
    let n = Vector3::from(n);
    let norm = n.norm();
    if norm.is_nan() || norm <= 1e-12 || !norm.is_finite() {
        return Err("must be a non-zero vector".into());
    }
    let z = n / norm;
    let mut j = 0;
    for k in 1..3 {
        if z[k].abs() < z[j].abs() {
            j = k;
        }
    }
    let x = z.cross(&Vector3::ith(j, 1.0)).normalize();
    let y = z.cross(&x);
    Ok(Matrix3::from_columns(&[x, y, z]))
}

/// Planar contact frame from an inward normal: y = n/|n|, x = (n_y, −n_x).
pub fn frame_from_normal2(n: [f64; 2]) -> FrameResult<Matrix3<f64>> {
    let n = Vector2::from(n);
    let norm = n.norm();
    if norm.is_nan() || norm <= 1e-12 || !norm.is_finite() {
        return Err("must be a non-zero vector".into());
    }
    let y = n / norm;
    Ok(embed2(Matrix2::new(y[1], y[0], -y[0], y[1])))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_frame_is_right_handed_with_z_normal() {
        let r = frame_from_normal3([0.0, 2.0, 0.0]).unwrap();
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        assert_eq!(r.column(2), Vector3::new(0.0, 1.0, 0.0));
        // smallest |n_j| is j = 0 (first of the ties): x = y × e1 = (0, 0, -1)
        assert_eq!(r.column(0), Vector3::new(0.0, 0.0, -1.0));
    }

    #[test]
    fn planar_normal_frame() {
        let r = frame_from_normal2([1.0, 0.0]).unwrap();
        // y = (1, 0), x = (0, -1)
        assert_eq!(r.column(1).xy(), Vector2::new(1.0, 0.0));
        assert_eq!(r.column(0).xy(), Vector2::new(0.0, -1.0));
        assert!((r.determinant() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn quaternion_half_turn_about_z() {
        let r = from_quaternion([0.0, 0.0, 0.0, 2.0]).unwrap();
        assert!((r - Matrix3::new(-1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0)).norm() < 1e-12);
        assert!(from_quaternion([0.0; 4]).is_err());
    }

    #[test]
    fn rotation_checks() {
        assert!(from_rows3([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 1.0]], 1e-6).is_err());
        // a reflection is orthonormal but not proper
        assert!(from_rows3([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]], 1e-6).is_err());
        assert!(from_rows2([[0.0, -1.0], [1.0, 0.0]], 1e-6).is_ok());
        let a = from_angle(std::f64::consts::FRAC_PI_2);
        assert!((a[(1, 0)] - 1.0).abs() < 1e-15 && (a[(0, 1)] + 1.0).abs() < 1e-15);
    }
}
