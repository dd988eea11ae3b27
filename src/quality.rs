//! Grasp quality (theory §5).

use serde::Serialize;

/// The report's `quality` object.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Quality {
    pub characteristic_length: f64,
}
