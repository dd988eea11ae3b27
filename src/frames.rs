//! Frames and rotations (theory §1, §2, §7): quaternions, rotation matrices, planar angles,
//! and the contact frame built from a normal alone.
//!
//! Planar frames are embedded in 3-D (a 2×2 rotation in the top-left block, R₃₃ = 1), so
//! that one grasp-map routine serves both spaces. Rotations given as matrices are kept as
//! written (checked, not re-orthonormalised), so G is built from the user's own numbers.

use nalgebra::{Matrix2, Matrix3, Quaternion, Rotation2, Rotation3, UnitQuaternion, Vector3};

use crate::vector;

/// Why a rotation or direction was refused; the input layer adds the key path.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameError {
    #[error("must not be the zero quaternion ([w, x, y, z], normalised on read)")]
    ZeroQuaternion,
    #[error("must be a non-zero vector")]
    ZeroVector,
    #[error("must be orthonormal (RᵀR = I within {tolerance:e}); it is off by {off:.3e}")]
    NotOrthonormal { tolerance: f64, off: f64 },
    #[error("must be a proper rotation (det = +1); its determinant is {det:.6}")]
    NotProper { det: f64 },
}

type Result<T> = std::result::Result<T, FrameError>;

/// A quaternion `[w, x, y, z]`, normalised without overflow; zero is refused.
pub fn from_quaternion(q: [f64; 4]) -> Result<Rotation3<f64>> {
    let u = vector::try_unit(&q).ok_or(FrameError::ZeroQuaternion)?;
    let quat = Quaternion::new(u[0], u[1], u[2], u[3]);
    Ok(UnitQuaternion::new_unchecked(quat).to_rotation_matrix())
}

/// A 3×3 rotation written row by row; must be proper orthonormal within `tol`.
pub fn from_rows3(rows: [[f64; 3]; 3], tol: f64) -> Result<Rotation3<f64>> {
    let r = Matrix3::from_fn(|i, j| rows[i][j]);
    check_rotation(
        r.iter().copied(),
        r.transpose() * r - Matrix3::identity(),
        tol,
    )?;
    check_det(r.determinant(), tol)?;
    Ok(Rotation3::from_matrix_unchecked(r))
}

/// A 2×2 planar rotation written row by row, embedded in 3-D.
pub fn from_rows2(rows: [[f64; 2]; 2], tol: f64) -> Result<Rotation3<f64>> {
    let r = Matrix2::from_fn(|i, j| rows[i][j]);
    check_rotation(
        r.iter().copied(),
        r.transpose() * r - Matrix2::identity(),
        tol,
    )?;
    check_det(r.determinant(), tol)?;
    Ok(embed(Rotation2::from_matrix_unchecked(r)))
}

/// RᵀR = I within `tol`. Entries far above 1 are refused before any product could overflow.
fn check_rotation<D: nalgebra::Dim, S: nalgebra::storage::Storage<f64, D, D>>(
    entries: impl Iterator<Item = f64>,
    deviation: nalgebra::Matrix<f64, D, D, S>,
    tolerance: f64,
) -> Result<()> {
    let biggest = entries.fold(0.0_f64, |m, v| m.max(v.abs()));
    let off = if biggest > 2.0 {
        biggest * biggest
    } else {
        deviation.iter().fold(0.0_f64, |m, v| m.max(v.abs()))
    };
    if off > tolerance {
        return Err(FrameError::NotOrthonormal { tolerance, off });
    }
    Ok(())
}

fn check_det(det: f64, tol: f64) -> Result<()> {
    if (det - 1.0).abs() > tol {
        return Err(FrameError::NotProper { det });
    }
    Ok(())
}

/// Counter-clockwise planar rotation by `angle` radians, embedded in 3-D.
pub fn from_angle(angle: f64) -> Rotation3<f64> {
    embed(Rotation2::new(angle))
}

/// A planar rotation as the 3-D rotation about z with the same top-left block.
fn embed(r: Rotation2<f64>) -> Rotation3<f64> {
    Rotation3::from_matrix_unchecked(r.to_homogeneous())
}

/// Spatial contact frame from an inward normal (theory §2): z = n/|n|; e = the coordinate
/// axis with the smallest |n_j| (first such j); x = normalize(n × e); y = z × x.
pub fn frame_from_normal3(n: [f64; 3]) -> Result<Rotation3<f64>> {
    let z = Vector3::from_vec(vector::try_unit(&n).ok_or(FrameError::ZeroVector)?);
    let mut j = 0;
    for k in 1..3 {
        if z[k].abs() < z[j].abs() {
            j = k;
        }
    }
    let x = z.cross(&Vector3::ith(j, 1.0)).normalize();
    let y = z.cross(&x);
    Ok(Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[
        x, y, z,
    ])))
}

/// Planar contact frame from an inward normal: y = n/|n|, x = (n_y, −n_x).
pub fn frame_from_normal2(n: [f64; 2]) -> Result<Rotation3<f64>> {
    let y = vector::try_unit(&n).ok_or(FrameError::ZeroVector)?;
    Ok(embed(Rotation2::from_matrix_unchecked(Matrix2::new(
        y[1], y[0], -y[0], y[1],
    ))))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    #[test]
    fn normal_frame_is_right_handed_with_z_normal() {
        let r = frame_from_normal3([0.0, 2.0, 0.0]).unwrap().into_inner();
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        assert_eq!(r.column(2), Vector3::new(0.0, 1.0, 0.0));
        // smallest |n_j| is j = 0 (first of the ties): x = y × e1 = (0, 0, -1)
        assert_eq!(r.column(0), Vector3::new(0.0, 0.0, -1.0));
    }

    #[test]
    fn planar_normal_frame() {
        let r = frame_from_normal2([1.0, 0.0]).unwrap().into_inner();
        // y = (1, 0), x = (0, -1)
        assert_eq!(r.column(1).xy(), Vector2::new(1.0, 0.0));
        assert_eq!(r.column(0).xy(), Vector2::new(0.0, -1.0));
        assert!((r.determinant() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn quaternion_half_turn_about_z() {
        let r = from_quaternion([0.0, 0.0, 0.0, 2.0]).unwrap().into_inner();
        assert!((r - Matrix3::new(-1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0)).norm() < 1e-12);
        assert_eq!(from_quaternion([0.0; 4]), Err(FrameError::ZeroQuaternion));
    }

    #[test]
    fn huge_and_tiny_quaternions_and_normals_normalise() {
        // 1e200 overflows a plain sum of squares; the rotation must still be a half turn.
        for s in [1e-300, 1e200, 1e300] {
            let r = from_quaternion([0.0, 0.0, 0.0, s]).unwrap().into_inner();
            assert!((r[(0, 0)] + 1.0).abs() < 1e-12 && (r[(2, 2)] - 1.0).abs() < 1e-12);
            let f = frame_from_normal3([0.0, s, 0.0]).unwrap().into_inner();
            assert_eq!(f.column(2), Vector3::new(0.0, 1.0, 0.0));
        }
    }

    #[test]
    fn rotation_checks() {
        assert!(from_rows3([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 1.0]], 1e-6).is_err());
        assert!(from_rows3([[1e200, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], 1e-6).is_err());
        // a reflection is orthonormal but not proper
        assert!(matches!(
            from_rows3([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]], 1e-6),
            Err(FrameError::NotProper { .. })
        ));
        assert!(from_rows2([[0.0, -1.0], [1.0, 0.0]], 1e-6).is_ok());
        let a = from_angle(std::f64::consts::FRAC_PI_2).into_inner();
        assert!((a[(1, 0)] - 1.0).abs() < 1e-15 && (a[(0, 1)] + 1.0).abs() < 1e-15);
        assert_eq!(a[(2, 2)], 1.0);
    }
}
