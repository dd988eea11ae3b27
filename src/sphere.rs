//! A certified minimum of a support function over the unit sphere, by branch and bound.
//!
//! ε = min over unit u of h_W(u) (theory §5), where h_W is convex and positively homogeneous
//! and each query also returns a support point w ∈ W. The sphere is covered by the 2p faces
//! of the cube [−1, 1]^p, each a (p−1)-box that is halved into cells. On a cell, h_W(x) ≥ w·x
//! for any known w ∈ W, and w·x − L‖x‖ is concave, so its minimum over the box is at a
//! corner: the cell's lower bound is min over corners v of w·v/‖v‖. Every query is an upper
//! bound. Splitting the cell with the least lower bound closes the gap, and cells far from
//! the minimum stay large. Nothing here grows with a polytope's facet count, which is what
//! makes round wrench sets (ε_L∞ with many contacts) tractable in 6-D.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Largest wrench dimension (spatial grasps).
pub const MAX_DIM: usize = 6;

/// A bracket on min over the unit sphere of h.
#[derive(Debug, Clone, PartialEq)]
pub struct Bracket {
    /// Proven lower bound, less an allowance for rounding (a fraction of the largest ‖w‖₁).
    pub lower: f64,
    /// The least h(u) found.
    pub upper: f64,
    /// The unit direction where `upper` was found.
    pub argmin: Vec<f64>,
    /// Queries of h made.
    pub queries: usize,
}

/// Brackets min over the unit sphere of the support function `h` (dimension 2 ≤ p ≤ 6)
/// until upper − lower ≤ tol · upper, or until `max_queries` queries. `h(u)` returns h(u)
/// and a point w of the set with w·u = h(u).
pub fn min_on_sphere(
    p: usize,
    mut h: impl FnMut(&[f64]) -> (f64, [f64; MAX_DIM]),
    tol: f64,
    max_queries: usize,
) -> Bracket {
    let rounding = crate::settings::EpsilonSettings::default().rounding;
    let mut search = SphereSearch::new(p, tol, rounding, &mut h);
    search.run(&mut h, max_queries);
    search.bracket()
}

/// The search as a resumable state, so that another method can run beside it and offer
/// what it finds ([`SphereSearch::offer`]).
pub struct SphereSearch {
    state: Incumbent,
    heap: BinaryHeap<Cell>,
    /// The least bound among cells already finished (their bound meets the tolerance). The
    /// target only falls as `upper` falls, so a finished cell stays finished.
    finished: f64,
    /// Bumped when a new anchor arrives, so that waiting cells get bounded with it too.
    anchor_round: u32,
}

impl SphereSearch {
    /// Queries the centres of the 2p cube faces. `rounding` is the allowance for rounding in
    /// the corner bounds, relative to the largest ‖w‖₁ seen.
    pub fn new(
        p: usize,
        tol: f64,
        rounding: f64,
        h: &mut impl FnMut(&[f64]) -> (f64, [f64; MAX_DIM]),
    ) -> SphereSearch {
        assert!((2..=MAX_DIM).contains(&p), "wrench dimension {p}");
        let mut state = Incumbent {
            p,
            upper: f64::INFINITY,
            argmin: vec![0.0; p],
            queries: 0,
            reach: 0.0,
            tol,
            rounding,
            anchor: None,
        };
        let mut heap = BinaryHeap::new();
        for axis in 0..p {
            for sign in [1.0, -1.0] {
                let mut cell = Cell {
                    lower: f64::NEG_INFINITY,
                    axis,
                    sign,
                    lo: [-1.0; MAX_DIM - 1],
                    hi: [1.0; MAX_DIM - 1],
                    w: [0.0; MAX_DIM],
                    anchor_round: 0,
                };
                state.evaluate(h, &mut cell, None);
                heap.push(cell);
            }
        }
        SphereSearch {
            state,
            heap,
            finished: f64::INFINITY,
            anchor_round: 0,
        }
    }

    /// Another method's least value with its direction, and a point of the set that every
    /// cell may use for its bound (e.g. the foot of an inner polytope's nearest facet).
    pub fn offer(&mut self, upper: f64, argmin: &[f64], anchor: Option<[f64; MAX_DIM]>) {
        if upper < self.state.upper {
            self.state.upper = upper;
            self.state.argmin = argmin.to_vec();
        }
        // A new anchor makes waiting cells worth bounding again; the same one does not.
        if let Some(a) = anchor.filter(|a| self.state.anchor != Some(*a)) {
            let reach = a.iter().map(|v| v.abs()).sum();
            self.state.reach = self.state.reach.max(reach);
            self.state.anchor = Some(a);
            self.anchor_round += 1;
        }
    }

    /// Queries made so far.
    pub fn queries(&self) -> usize {
        self.state.queries
    }

    /// Splits cells until the tolerance is met or `max_queries` queries have been made in
    /// all; returns whether the tolerance is met.
    pub fn run(
        &mut self,
        h: &mut impl FnMut(&[f64]) -> (f64, [f64; MAX_DIM]),
        max_queries: usize,
    ) -> bool {
        let p = self.state.p;
        while let Some(mut cell) = self.heap.pop() {
            if cell.lower >= self.state.target() {
                self.finished = self.finished.min(cell.lower);
                continue;
            }
            if cell.anchor_round < self.anchor_round {
                // Bound it with the newest anchor before paying for a split.
                cell.anchor_round = self.anchor_round;
                let before = cell.lower;
                self.state.anchor_bound(&mut cell);
                if cell.lower > before {
                    self.heap.push(cell);
                    continue;
                }
            }
            if self.state.queries + 2 > max_queries {
                self.heap.push(cell);
                return false;
            }
            let j = cell.split_side(p);
            let mid = 0.5 * (cell.lo[j] + cell.hi[j]);
            let mut left = cell.clone();
            left.hi[j] = mid;
            let mut right = cell.clone();
            right.lo[j] = mid;
            for mut child in [left, right] {
                child.anchor_round = self.anchor_round;
                self.state.evaluate(h, &mut child, Some(&cell.w));
                if child.lower >= self.state.target() {
                    self.finished = self.finished.min(child.lower);
                } else {
                    self.heap.push(child);
                }
            }
        }
        true
    }

    /// The current bracket.
    pub fn bracket(&self) -> Bracket {
        let waiting = self.heap.peek().map_or(f64::INFINITY, |c| c.lower);
        let lower = waiting.min(self.finished) - self.state.rounding * self.state.reach;
        Bracket {
            lower: lower.min(self.state.upper),
            upper: self.state.upper,
            argmin: self.state.argmin.clone(),
            queries: self.state.queries,
        }
    }
}

/// One cube-face cell: x[axis] = sign, the other coordinates in [lo, hi].
#[derive(Clone)]
struct Cell {
    lower: f64,
    axis: usize,
    sign: f64,
    lo: [f64; MAX_DIM - 1],
    hi: [f64; MAX_DIM - 1],
    /// The support point behind `lower` (the cell's own or its parent's, or their mean).
    w: [f64; MAX_DIM],
    /// The anchor round its bound has seen.
    anchor_round: u32,
}

impl PartialEq for Cell {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Cell {}
impl PartialOrd for Cell {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Cell {
    /// Reversed, so the max-heap pops the least lower bound first.
    fn cmp(&self, other: &Self) -> Ordering {
        other.lower.total_cmp(&self.lower)
    }
}

impl Cell {
    /// The centre of the box, as a point of the cube face in R^p.
    fn centre(&self, p: usize) -> [f64; MAX_DIM] {
        let mut x = [0.0; MAX_DIM];
        let mut j = 0;
        for (i, xi) in x.iter_mut().enumerate().take(p) {
            if i == self.axis {
                *xi = self.sign;
            } else {
                *xi = 0.5 * (self.lo[j] + self.hi[j]);
                j += 1;
            }
        }
        x
    }

    /// For each w in `lines`, min over the box's corners v of w·v/‖v‖: a lower bound of
    /// h(x)/‖x‖ on the cell when w ∈ W. One pass over the corners in Gray-code order, so
    /// each step changes one coordinate (one add per line; the rounding this accumulates is
    /// far below the allowance in [`SphereSearch::bracket`]).
    fn corner_mins<const L: usize>(&self, p: usize, lines: &[[f64; MAX_DIM]; L]) -> [f64; L] {
        let m = p - 1;
        // The free coordinates' indices in R^p, and each line's step when one flips.
        let mut free = [0; MAX_DIM - 1];
        let mut j = 0;
        for i in 0..p {
            if i != self.axis {
                free[j] = i;
                j += 1;
            }
        }
        let mut value = [0.0; L];
        for (v, w) in value.iter_mut().zip(lines) {
            *v = w[self.axis] * self.sign + (0..m).map(|j| w[free[j]] * self.lo[j]).sum::<f64>();
        }
        let mut n2 = 1.0 + (0..m).map(|j| self.lo[j] * self.lo[j]).sum::<f64>();
        let mut at_hi = [false; MAX_DIM - 1];
        let mut best = [f64::INFINITY; L];
        for step in 0usize..(1 << m) {
            if step > 0 {
                let j = step.trailing_zeros() as usize;
                let (from, to) = if at_hi[j] {
                    (self.hi[j], self.lo[j])
                } else {
                    (self.lo[j], self.hi[j])
                };
                at_hi[j] = !at_hi[j];
                for (v, w) in value.iter_mut().zip(lines) {
                    *v += w[free[j]] * (to - from);
                }
                n2 += to * to - from * from;
            }
            // v/‖v‖ is ordered like v·|v|/‖v‖², which needs no square root per corner.
            let inv = 1.0 / n2;
            for (b, v) in best.iter_mut().zip(&value) {
                *b = b.min(v * v.abs() * inv);
            }
        }
        best.map(|t| t.signum() * t.abs().sqrt())
    }

    /// Which face coordinate to halve: among the widest sides, the one along which the
    /// bound's linear function w·x/‖x‖ is steepest at the centre (the corner bound loses
    /// slope × width there first).
    fn split_side(&self, p: usize) -> usize {
        let m = p - 1;
        let widest = (0..m).map(|j| self.hi[j] - self.lo[j]).fold(0.0, f64::max);
        let x = self.centre(p);
        let n2: f64 = x[..p].iter().map(|v| v * v).sum();
        let n = n2.sqrt();
        let wx: f64 = (0..p).map(|i| self.w[i] * x[i]).sum();
        let mut best = (f64::NEG_INFINITY, 0);
        let mut j = 0;
        for (i, (&wi, &xi)) in self.w.iter().zip(&x).enumerate().take(p) {
            if i == self.axis {
                continue;
            }
            if self.hi[j] - self.lo[j] >= widest {
                let slope = (wi / n - wx * xi / (n2 * n)).abs();
                if slope > best.0 {
                    best = (slope, j);
                }
            }
            j += 1;
        }
        best.1
    }
}

/// (a + b) / 2.
fn mean(a: &[f64; MAX_DIM], b: &[f64; MAX_DIM]) -> [f64; MAX_DIM] {
    std::array::from_fn(|i| 0.5 * (a[i] + b[i]))
}

/// The search's running state: the least query so far.
struct Incumbent {
    p: usize,
    upper: f64,
    argmin: Vec<f64>,
    queries: usize,
    /// The largest ‖w‖₁ seen: the scale of the rounding in the corner bounds.
    reach: f64,
    tol: f64,
    rounding: f64,
    /// A point of the set offered to every cell.
    anchor: Option<[f64; MAX_DIM]>,
}

impl Incumbent {
    /// Bounds at or above this already meet the tolerance.
    fn target(&self) -> f64 {
        self.upper * (1.0 - self.tol)
    }

    /// Raise a cell's bound with the anchor (and its mean with the cell's point) if that
    /// helps. The anchor does not pass to the cell's children: it only helps near the
    /// minimum, and the children have their own points.
    fn anchor_bound(&self, cell: &mut Cell) {
        if let Some(a) = &self.anchor {
            if cell.lower < self.target() {
                let [anchored, mixed] = cell.corner_mins(self.p, &[*a, mean(a, &cell.w)]);
                cell.lower = cell.lower.max(anchored).max(mixed);
            }
        }
    }

    /// Query the centre of a cell; keep the better of its own and its parent's bound.
    fn evaluate(
        &mut self,
        h: &mut impl FnMut(&[f64]) -> (f64, [f64; MAX_DIM]),
        cell: &mut Cell,
        parent: Option<&[f64; MAX_DIM]>,
    ) {
        let p = self.p;
        let mut u = cell.centre(p);
        let len = u[..p].iter().map(|v| v * v).sum::<f64>().sqrt();
        u[..p].iter_mut().for_each(|v| *v /= len);
        let (value, w) = h(&u[..p]);
        self.queries += 1;
        self.reach = self.reach.max(w.iter().map(|v| v.abs()).sum());
        if value < self.upper {
            self.upper = value;
            self.argmin = u[..p].to_vec();
        }
        // With no parent, the cell's own point is bounded twice over; that costs nothing.
        let pw = parent.unwrap_or(&w);
        // Any convex combination of points of W is in W, so its linear function bounds h
        // too; midpoints help where W has a vertex or an edge. The anchor (see `offer`) and
        // its midpoint with the cell's point only bound: children do not inherit them.
        let anchor = self.anchor.unwrap_or(w);
        let [own, inherited, mixed, anchored, anchor_mixed] =
            cell.corner_mins(p, &[w, *pw, mean(&w, pw), anchor, mean(&anchor, &w)]);
        let mut best = (own, 0.0);
        for (v, l) in [(mixed, 0.5), (inherited, 1.0)] {
            if v > best.0 {
                best = (v, l);
            }
        }
        for i in 0..MAX_DIM {
            cell.w[i] = w[i] + best.1 * (pw[i] - w[i]);
        }
        cell.lower = best.0.max(anchored).max(anchor_mixed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// h of an axis-aligned box with half-widths r.
    fn boxed(r: [f64; MAX_DIM], p: usize) -> impl FnMut(&[f64]) -> (f64, [f64; MAX_DIM]) {
        move |u: &[f64]| {
            let mut w = [0.0; MAX_DIM];
            let mut v = 0.0;
            for i in 0..p {
                w[i] = r[i] * u[i].signum();
                v += r[i] * u[i].abs();
            }
            (v, w)
        }
    }

    #[test]
    fn boxes_bracket_their_smallest_half_width() {
        for p in 2..=MAX_DIM {
            let r = [3.0, 2.0, 0.5, 4.0, 1.5, 2.5];
            let b = min_on_sphere(p, boxed(r, p), 1e-6, 100_000);
            let want = r[..p].iter().copied().fold(f64::INFINITY, f64::min);
            assert!(b.lower <= want && want <= b.upper, "{p}: {b:?}");
            assert!(b.upper - b.lower <= 1e-6 * b.upper);
        }
    }

    #[test]
    fn a_ball_is_bracketed_everywhere_at_once() {
        // Radius 2 in 3-D: every direction is a minimiser, the hardest case for cells.
        let ball = |u: &[f64]| {
            let mut w = [0.0; MAX_DIM];
            for i in 0..3 {
                w[i] = 2.0 * u[i];
            }
            (2.0, w)
        };
        let b = min_on_sphere(3, ball, 1e-4, 1_000_000);
        assert!(b.lower <= 2.0 && b.upper == 2.0 && b.lower >= 2.0 * (1.0 - 1e-4));
    }

    #[test]
    fn an_off_centre_ball_has_its_nearest_point_found() {
        // Ball of radius 1 centred at c, |c| = 0.5: min over u of h = 1 − |c| = 0.5, in
        // direction −c/|c|.
        let c = [0.3, -0.2, 0.1, 0.2, -0.1, 0.3];
        let nc = c.iter().map(|v| v * v).sum::<f64>().sqrt();
        let c: Vec<f64> = c.iter().map(|v| v * 0.5 / nc).collect();
        let cc = c.clone();
        let ball = move |u: &[f64]| {
            let mut w = [0.0; MAX_DIM];
            let mut v = 0.0;
            for i in 0..6 {
                w[i] = cc[i] + u[i];
                v += w[i] * u[i];
            }
            (v, w)
        };
        let b = min_on_sphere(6, ball, 1e-3, 2_000_000);
        assert!(b.lower <= 0.5 && 0.5 <= b.upper && b.upper - b.lower <= 1e-3 * b.upper);
        let along: f64 = b.argmin.iter().zip(&c).map(|(u, c)| -u * c / 0.5).sum();
        assert!(along > 0.99, "{along}");
    }

    #[test]
    fn the_query_cap_still_gives_a_bracket() {
        let b = min_on_sphere(6, boxed([1.0, 2.0, 3.0, 1.5, 2.5, 1.2], 6), 1e-9, 500);
        assert!(b.queries <= 500);
        assert!(b.lower <= 1.0 && 1.0 <= b.upper);
    }
}
