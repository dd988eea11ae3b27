//! The views of a picture: an orthographic projection of the object frame onto a screen
//! (right, up), with `toward` pointing at the viewer (right × up = toward).
//!
//! Spatial grasps have four views, laid out as a third-angle sheet (top above front, side to
//! the right of front, isometric in the free corner); planar grasps have one, the plane.

use nalgebra::{Vector2, Vector3};

/// A point or direction on the screen, in the file's length units (y up).
pub type P2 = Vector2<f64>;
pub type V3 = Vector3<f64>;

/// Which views `grasp draw --view` asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ViewChoice {
    Iso,
    Front,
    Top,
    Side,
    /// The 2×2 sheet: top, iso / front, side.
    #[default]
    All,
}

/// One orthographic view.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// `data-view` of its group: `iso`, `front`, `top`, `side` or `plane`.
    pub name: &'static str,
    /// Its caption in the picture.
    pub caption: &'static str,
    pub right: V3,
    pub up: V3,
    /// Toward the viewer.
    pub toward: V3,
}

impl View {
    /// Looking at the origin from (1, −1, 1): x runs right and down, y right and up, z up.
    pub fn iso() -> View {
        let s2 = std::f64::consts::SQRT_2;
        let s3 = 3f64.sqrt();
        let s6 = 6f64.sqrt();
        View {
            name: "iso",
            caption: "iso, from (1, -1, 1)",
            right: V3::new(1.0 / s2, 1.0 / s2, 0.0),
            up: V3::new(-1.0 / s6, 1.0 / s6, 2.0 / s6),
            toward: V3::new(1.0 / s3, -1.0 / s3, 1.0 / s3),
        }
    }

    /// From −y, looking along +y: x right, z up.
    pub fn front() -> View {
        View {
            name: "front",
            caption: "front, from -y: x right, z up",
            right: V3::x(),
            up: V3::z(),
            toward: -V3::y(),
        }
    }

    /// From +z, looking down: x right, y up.
    pub fn top() -> View {
        View {
            name: "top",
            caption: "top, from +z: x right, y up",
            right: V3::x(),
            up: V3::y(),
            toward: V3::z(),
        }
    }

    /// From +x, looking along −x: y right, z up.
    pub fn side() -> View {
        View {
            name: "side",
            caption: "side, from +x: y right, z up",
            right: V3::y(),
            up: V3::z(),
            toward: V3::x(),
        }
    }

    /// The plane of a planar grasp: x right, y up.
    pub fn plane() -> View {
        View {
            name: "plane",
            caption: "plane: x right, y up",
            ..View::top()
        }
    }

    /// The views of a spatial grasp, in the sheet's reading order (rows of two).
    pub fn spatial(choice: ViewChoice) -> Vec<View> {
        match choice {
            ViewChoice::Iso => vec![View::iso()],
            ViewChoice::Front => vec![View::front()],
            ViewChoice::Top => vec![View::top()],
            ViewChoice::Side => vec![View::side()],
            ViewChoice::All => vec![View::top(), View::iso(), View::front(), View::side()],
        }
    }

    /// A point (or direction) on the screen.
    pub fn project(&self, x: &V3) -> P2 {
        P2::new(x.dot(&self.right), x.dot(&self.up))
    }

    /// How much of a direction points at the viewer.
    pub fn depth(&self, d: &V3) -> f64 {
        d.dot(&self.toward)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_view_is_a_right_handed_orthonormal_frame() {
        for v in [
            View::iso(),
            View::front(),
            View::top(),
            View::side(),
            View::plane(),
        ] {
            let m = nalgebra::Matrix3::from_columns(&[v.right, v.up, v.toward]);
            assert!((m.transpose() * m - nalgebra::Matrix3::identity()).norm() < 1e-12);
            assert!((m.determinant() - 1.0).abs() < 1e-12, "{}", v.name);
        }
    }
}
