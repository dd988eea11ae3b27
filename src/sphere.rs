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
/// and a point w of the set with w·u = h(u). The set must contain the origin (h ≥ 0, as
/// every grasp wrench set does): the corner bounds rest on w·x − L‖x‖ being concave, which
/// needs L ≥ 0.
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
    heap: Queue,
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
        let mut heap = Queue::default();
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
        let waiting = self.heap.least().unwrap_or(f64::INFINITY);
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

/// The cells waiting to be split, least bound first. The heap orders small keys; the cells
/// themselves stay put in a slab, since a heap moves its entries at every push and pop.
#[derive(Default)]
struct Queue {
    heap: BinaryHeap<Waiting>,
    slab: Vec<Cell>,
    /// Slab slots free for reuse.
    free: Vec<usize>,
}

impl Queue {
    fn push(&mut self, cell: Cell) {
        let lower = cell.lower;
        let slot = match self.free.pop() {
            Some(slot) => {
                self.slab[slot] = cell;
                slot
            }
            None => {
                self.slab.push(cell);
                self.slab.len() - 1
            }
        };
        self.heap.push(Waiting { lower, slot });
    }

    fn pop(&mut self) -> Option<Cell> {
        let Waiting { slot, .. } = self.heap.pop()?;
        self.free.push(slot);
        Some(self.slab[slot].clone())
    }

    /// The least bound waiting.
    fn least(&self) -> Option<f64> {
        self.heap.peek().map(|w| w.lower)
    }
}

/// A waiting cell's bound and slot. Ordered by the bound alone, so the heap does the same
/// comparisons, and pops in the same order, as one of the cells themselves would.
struct Waiting {
    lower: f64,
    slot: usize,
}

impl PartialEq for Waiting {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Waiting {}
impl PartialOrd for Waiting {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Waiting {
    /// Reversed, so the max-heap pops the least lower bound first.
    fn cmp(&self, other: &Self) -> Ordering {
        other.lower.total_cmp(&self.lower)
    }
}

impl Cell {
    /// The centre of the box, as a point of the cube face in R^p.
    fn centre(&self, p: usize) -> [f64; MAX_DIM] {
        self.face_point(p, |j| 0.5 * (self.lo[j] + self.hi[j]))
    }

    /// The direction of the box's centre, a unit vector: where the cell is queried.
    fn unit_centre(&self, p: usize) -> [f64; MAX_DIM] {
        let mut u = self.centre(p);
        let len = u[..p].iter().map(|v| v * v).sum::<f64>().sqrt();
        u[..p].iter_mut().for_each(|v| *v /= len);
        u
    }

    /// The point of the cell's cube face in R^p whose j-th free coordinate is `free(j)`.
    fn face_point(&self, p: usize, free: impl Fn(usize) -> f64) -> [f64; MAX_DIM] {
        let mut x = [0.0; MAX_DIM];
        let mut j = 0;
        for (i, xi) in x.iter_mut().enumerate().take(p) {
            if i == self.axis {
                *xi = self.sign;
            } else {
                *xi = free(j);
                j += 1;
            }
        }
        x
    }

    /// For each w in `lines`, min over the box's corners v of w·v/‖v‖: a lower bound of
    /// h(x)/‖x‖ on the cell when w ∈ W. Corner c has free coordinate j at `hi` when bit j of
    /// c is set, so the corners with bit j set are those without it plus one step: each
    /// value is the lowest corner's plus at most p − 1 steps (the rounding is far below the
    /// allowance in [`SphereSearch::bracket`]), and the passes have no branches.
    fn corner_mins<const L: usize>(&self, p: usize, lines: &[[f64; MAX_DIM]; L]) -> [f64; L] {
        // With the free dimension fixed at compile time every loop below unrolls.
        match p {
            6 => self.corner_mins_in::<L, 5, 32>(lines),
            5 => self.corner_mins_in::<L, 4, 16>(lines),
            4 => self.corner_mins_in::<L, 3, 8>(lines),
            3 => self.corner_mins_in::<L, 2, 4>(lines),
            _ => self.corner_mins_in::<L, 1, 2>(lines),
        }
    }

    /// [`Cell::corner_mins`] with M = p − 1 free coordinates and C = 2^M corners.
    fn corner_mins_in<const L: usize, const M: usize, const C: usize>(
        &self,
        lines: &[[f64; MAX_DIM]; L],
    ) -> [f64; L] {
        let mut free = [0; M];
        let mut j = 0;
        for i in 0..=M {
            if i != self.axis {
                free[j] = i;
                j += 1;
            }
        }
        // 1/‖v‖² at every corner.
        let mut inv = [0.0; C];
        inv[0] = 1.0 + (0..M).map(|j| self.lo[j] * self.lo[j]).sum::<f64>();
        for j in 0..M {
            let step = self.hi[j] * self.hi[j] - self.lo[j] * self.lo[j];
            for c in 0..1 << j {
                inv[c + (1 << j)] = inv[c] + step;
            }
        }
        for v in &mut inv {
            *v = 1.0 / *v;
        }
        let mut out = [0.0; L];
        for (o, w) in out.iter_mut().zip(lines) {
            let mut value = [0.0; C];
            value[0] =
                w[self.axis] * self.sign + (0..M).map(|j| w[free[j]] * self.lo[j]).sum::<f64>();
            for j in 0..M {
                let step = w[free[j]] * (self.hi[j] - self.lo[j]);
                for c in 0..1 << j {
                    value[c + (1 << j)] = value[c] + step;
                }
            }
            // v/‖v‖ is ordered like v·|v|/‖v‖², which needs no square root per corner.
            let mut best = f64::INFINITY;
            for (v, i) in value.iter().zip(&inv) {
                let t = v * v.abs() * i;
                if t < best {
                    best = t;
                }
            }
            *o = best.signum() * best.abs().sqrt();
        }
        out
    }

    /// At least [`Cell::corner_mins`] of w past its rounding, when that is positive:
    /// w·u at the cell's unit centre u. (The corner bound is the least of w·x/‖x‖ over the
    /// whole cell when it is positive, see the module's comment.) A line whose probe is
    /// below a positive bound already found cannot raise it, and its pass over the corners
    /// is skipped.
    fn probe(&self, p: usize, w: &[f64; MAX_DIM]) -> f64 {
        probe(w, &self.unit_centre(p))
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

/// w·u plus a margin past the corner bound's rounding: a pass rounds by a few dozen ulps of
/// ‖w‖₁ (the corners lie in [−1, 1]^p and ‖v‖ ≥ 1); the margin is thousands of times that.
fn probe(w: &[f64; MAX_DIM], u: &[f64; MAX_DIM]) -> f64 {
    let wu: f64 = w.iter().zip(u).map(|(a, b)| a * b).sum();
    let size: f64 = w.iter().map(|v| v.abs()).sum();
    wu + 1e-12 * size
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
                let lines = [*a, mean(a, &cell.w)];
                let hopeless =
                    cell.lower > 0.0 && lines.iter().all(|w| cell.probe(self.p, w) < cell.lower);
                if !hopeless {
                    let [anchored, mixed] = cell.corner_mins(self.p, &lines);
                    cell.lower = cell.lower.max(anchored).max(mixed);
                }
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
        let u = cell.unit_centre(p);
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
        // too; midpoints help where W has a vertex or an edge.
        let [own, inherited, mixed] = cell.corner_mins(p, &[w, *pw, mean(&w, pw)]);
        let found = own.max(inherited).max(mixed);
        // The anchor (see `offer`) and its midpoint with the cell's point only bound, and
        // children do not inherit them. They seldom beat the cell's own lines, so they get
        // their pass only when a probe says they might.
        let [anchored, anchor_mixed] = match self.anchor {
            Some(a) => {
                let lines = [a, mean(&a, &w)];
                if found > 0.0 && lines.iter().all(|l| probe(l, &u) < found) {
                    [f64::NEG_INFINITY; 2]
                } else {
                    cell.corner_mins(p, &lines)
                }
            }
            None => [own; 2],
        };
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

    /// Random cells of every face for wrench dimension p, and random points of W's kind:
    /// `lift` added along the face's axis makes most bounds positive.
    fn random_cells(p: usize, n: usize, lift: f64) -> Vec<(Cell, [f64; MAX_DIM])> {
        use rand_chacha::rand_core::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(p as u64);
        let mut normal = move || -> f64 { StandardNormal.sample(&mut rng) };
        (0..n)
            .map(|k| {
                let (axis, sign) = (k % p, if (k / p).is_multiple_of(2) { 1.0 } else { -1.0 });
                let mut cell = Cell {
                    lower: 0.0,
                    axis,
                    sign,
                    lo: [0.0; MAX_DIM - 1],
                    hi: [0.0; MAX_DIM - 1],
                    w: [0.0; MAX_DIM],
                    anchor_round: 0,
                };
                for j in 0..p - 1 {
                    let (a, b) = (normal().tanh(), normal().tanh());
                    (cell.lo[j], cell.hi[j]) = (a.min(b), a.max(b));
                }
                let mut w = [0.0; MAX_DIM];
                for (i, x) in w.iter_mut().enumerate().take(p) {
                    *x = normal() + if i == axis { lift * sign } else { 0.0 };
                }
                (cell, w)
            })
            .collect()
    }

    /// The point of the cell's face with free coordinates `y`, and w·x/‖x‖ there.
    fn ratio(cell: &Cell, p: usize, w: &[f64; MAX_DIM], y: &[f64]) -> f64 {
        let x = cell.face_point(p, |j| y[j]);
        let wx: f64 = w.iter().zip(&x).map(|(a, b)| a * b).sum();
        wx / x.iter().map(|v| v * v).sum::<f64>().sqrt()
    }

    #[test]
    fn corner_bounds_are_the_least_ratio_over_the_corners() {
        for p in 2..=MAX_DIM {
            for (cell, w) in random_cells(p, 300, 0.0) {
                let lines = [w, mean(&w, &[1.0; MAX_DIM]), [0.5; MAX_DIM]];
                let got = cell.corner_mins(p, &lines);
                for (line, got) in lines.iter().zip(got) {
                    let want = (0..1usize << (p - 1))
                        .map(|c| {
                            let y: Vec<f64> = (0..p - 1)
                                .map(|j| {
                                    if c >> j & 1 == 1 {
                                        cell.hi[j]
                                    } else {
                                        cell.lo[j]
                                    }
                                })
                                .collect();
                            ratio(&cell, p, line, &y)
                        })
                        .fold(f64::INFINITY, f64::min);
                    let size: f64 = line.iter().map(|v| v.abs()).sum();
                    assert!(
                        (got - want).abs() <= 1e-14 * size,
                        "{p}: {got} against {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_positive_corner_bound_holds_inside_the_cell_and_under_the_probe() {
        use rand_chacha::rand_core::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut positive = 0;
        for p in 2..=MAX_DIM {
            for (cell, w) in random_cells(p, 300, 3.0) {
                let [bound] = cell.corner_mins(p, &[w]);
                if bound <= 0.0 {
                    continue;
                }
                positive += 1;
                // Inside the cell (what the search relies on): never below the bound.
                for _ in 0..20 {
                    let y: Vec<f64> = (0..p - 1)
                        .map(|j| {
                            let t = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
                            cell.lo[j] + t * (cell.hi[j] - cell.lo[j])
                        })
                        .collect();
                    assert!(ratio(&cell, p, &w, &y) >= bound - 1e-14, "{p}");
                }
                // The probe, at the centre, is never below it: a skipped line cannot win.
                assert!(cell.probe(p, &w) >= bound, "{p}");
            }
        }
        assert!(positive > 1000, "{positive}");
    }

    #[test]
    fn the_queue_gives_the_least_bound_first_and_every_cell_back() {
        let mut queue = Queue::default();
        let mut popped = Vec::new();
        for (k, (mut cell, _)) in random_cells(6, 200, 0.0).into_iter().enumerate() {
            // Ties included; pops interleaved with pushes, so slots are reused.
            cell.lower = ((k * 37) % 50) as f64;
            queue.push(cell);
            if k % 3 == 0 {
                popped.push(queue.pop().expect("one was pushed").lower);
            }
        }
        let mut rest = Vec::new();
        while let Some(cell) = queue.pop() {
            rest.push(cell.lower);
        }
        assert!(queue.least().is_none());
        assert_eq!(popped.len() + rest.len(), 200);
        assert!(rest.windows(2).all(|w| w[0] <= w[1]), "{rest:?}");
    }
}
