//! The grasp file format written back: a grasp as a plain file, every contact explicit
//! (position, frame, type, coefficients, limit) and nothing derived from a shape or a
//! gripper, for `grasp contacts`. Analysing what it writes gives the same report.
//!
//! Frames are written as `rotation` rows, not as normals, so that they come back bit for
//! bit (a normal would be normalised again); a contact's inward normal is its third column
//! (planar: second). Numbers are written in the shortest form that reads back exactly.

use std::fmt::Write;

use crate::model::{Grasp, Space};

/// A TOML string literal, escaped.
fn string(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

/// A number in the shortest form that reads back exactly, as a TOML float: plain decimals
/// for ordinary magnitudes, an exponent for the very small and very large.
fn num(x: f64) -> String {
    if x == 0.0 {
        return if x.is_sign_negative() { "-0.0" } else { "0.0" }.into();
    }
    if (1e-5..1e16).contains(&x.abs()) {
        let s = format!("{x}");
        if s.contains('.') {
            s
        } else {
            s + ".0"
        }
    } else {
        format!("{x:e}")
    }
}

fn list(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|&x| num(x)).collect();
    format!("[{}]", items.join(", "))
}

fn rows(m: &nalgebra::Matrix3<f64>, d: usize) -> String {
    let rows: Vec<String> = (0..d)
        .map(|r| list(&(0..d).map(|c| m[(r, c)]).collect::<Vec<_>>()))
        .collect();
    format!("[{}]", rows.join(", "))
}

/// The grasp as a plain grasp file; `source` names where it came from (a comment).
pub fn plain(grasp: &Grasp, source: &str) -> String {
    let d = grasp.space.dim();
    let mut out = String::new();
    let w = &mut out;
    let _ = writeln!(
        w,
        "# From {source} by `grasp contacts`: every contact written out, nothing derived."
    );
    if let Some(name) = &grasp.name {
        let _ = writeln!(w, "name = {}", string(name));
    }
    if grasp.space == Space::Planar {
        let _ = writeln!(w, "space = \"planar\"");
    }
    let pose = &grasp.object_pose;
    let _ = writeln!(w, "\n[object]");
    let _ = writeln!(
        w,
        "position = {}",
        list(&pose.translation.vector.as_slice()[..d])
    );
    let _ = writeln!(w, "rotation = {}", rows(pose.rotation.matrix(), d));
    if let Some(l) = grasp.characteristic_length {
        let _ = writeln!(w, "characteristic_length = {}", num(l));
    }
    for c in &grasp.contacts {
        let _ = writeln!(w, "\n[[contact]]");
        if let Some(name) = &c.name {
            let _ = writeln!(w, "name = {}", string(name));
        }
        let _ = writeln!(w, "type = \"{}\"", c.model.kind().as_str());
        let _ = writeln!(w, "position = {}", list(&c.position().as_slice()[..d]));
        let _ = writeln!(w, "rotation = {}", rows(c.pose.rotation.matrix(), d));
        if let Some(mu) = c.model.mu() {
            let _ = writeln!(w, "mu = {}", num(mu));
        }
        if let Some(gamma) = c.model.gamma() {
            let _ = writeln!(w, "gamma = {}", num(gamma));
        }
        if let Some(limit) = c.max_normal_force {
            let _ = writeln!(w, "max_normal_force = {}", num(limit));
        }
    }
    for l in &grasp.loads {
        let _ = writeln!(w, "\n[[load]]");
        if let Some(name) = &l.name {
            let _ = writeln!(w, "name = {}", string(name));
        }
        match (&l.mass, &l.point) {
            (Some((mass, gravity)), Some(c)) => {
                let _ = writeln!(w, "mass = {}", num(*mass));
                let _ = writeln!(w, "gravity = {}", list(&gravity.as_slice()[..d]));
                let _ = writeln!(w, "center_of_mass = {}", list(&c.as_slice()[..d]));
            }
            _ => {
                let _ = writeln!(w, "wrench = {}", list(&l.wrench));
            }
        }
    }
    if let Some(u) = &grasp.uncertainty {
        let _ = writeln!(w, "\n[uncertainty]");
        let _ = writeln!(w, "position = {}", num(u.position));
        let _ = writeln!(w, "normal = {}", num(u.normal));
        let _ = writeln!(w, "mu = {}", num(u.mu));
        let _ = writeln!(w, "samples = {}", u.samples);
        let _ = writeln!(w, "seed = {}", u.seed);
    }
    let e = &grasp.expect;
    if e.present {
        let _ = writeln!(w, "\n[expect]");
        if let Some(x) = e.force_closure {
            let _ = writeln!(w, "force_closure = {x}");
        }
        if let Some(x) = e.rank {
            let _ = writeln!(w, "rank = {x}");
        }
        if let Some(x) = e.min_margin {
            let _ = writeln!(w, "min_margin = {}", num(x));
        }
        if let Some(x) = e.min_epsilon {
            let _ = writeln!(w, "min_epsilon = {}", num(x));
        }
        if let Some(x) = e.holds {
            let _ = writeln!(w, "holds = {x}");
        }
        if let Some(x) = e.max_friction_scale {
            let _ = writeln!(w, "max_friction_scale = {}", num(x));
        }
        if let Some(x) = e.min_force_closure_probability {
            let _ = writeln!(w, "min_force_closure_probability = {}", num(x));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn numbers_read_back_bit_for_bit_as_toml_floats() {
        let values = [
            0.0,
            -0.0,
            0.1,
            -2.5,
            1e-5,
            9.99e-6,
            5e-324,
            1e-300,
            1e300,
            f64::MAX,
            123456789.125,
            9.999999999999998e15,
            1e16,
            1.0 / 3.0,
        ];
        for x in values {
            let text = format!("x = {}", super::num(x));
            let v: toml::Table = text.parse().unwrap_or_else(|e| panic!("{text}: {e}"));
            let y = v["x"]
                .as_float()
                .unwrap_or_else(|| panic!("{text}: not a float"));
            assert_eq!(x.to_bits(), y.to_bits(), "{text}");
        }
    }
}
