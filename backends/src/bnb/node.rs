//! Nodes of the search tree and the set of open nodes.
//!
//! A node stores only the integers' bounds that differ from the root (a short list: one entry
//! per integer branched on along its path), never a copy of the program or of all bounds.

use super::pseudocost::Side;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// New bounds of integer `k`: `lower <= x_k <= upper`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct BoundChange {
    /// Index into the program's integers.
    pub k: u32,
    /// New lower bound (integral).
    pub lower: f64,
    /// New upper bound (integral).
    pub upper: f64,
}

/// An open node.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Node {
    /// Bounds that differ from the root's, at most one entry per integer.
    pub changes: Vec<BoundChange>,
    /// The parent's relaxation bound (minimisation sense); `-inf` at the root.
    pub bound: f64,
    /// Depth in the tree (root 0).
    pub depth: u32,
    /// Creation order, for deterministic tie-breaks (set when the node is queued).
    pub id: u64,
    /// The variable branching that made this node, when its relaxation bound should update
    /// the pseudo-costs.
    pub origin: Option<Origin>,
    /// The node's relaxation when strong branching at its parent already solved it (boxed:
    /// most nodes have none).
    pub known: Option<Box<KnownRelaxation>>,
}

/// A child's relaxation solved by strong branching at its parent, at the parent's
/// (propagated) integer bounds with the child's branching change applied: a relaxation of a
/// superset of the child's region, so its checked bound holds for the child whatever the
/// child's own propagation adds. Evaluating the child uses it instead of solving again when
/// the point lies in the child's integer bounds (then it is also optimal for the child's
/// relaxation, which lies inside the one solved). The point is checked like any solve's: the
/// candidates it gives pass [`Candidate::checked`](super::evaluate::Candidate::checked).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct KnownRelaxation {
    /// The relaxation's checked lower bound (minimisation sense; the solver's at full
    /// accuracy, the certified dual bound otherwise).
    pub bound: f64,
    /// Whether the bound is settled (`Relaxed::Point::exact`).
    pub exact: bool,
    /// Whether the point is a full-accuracy solve's (see `Worker::relaxed_vouched`).
    pub vouched: bool,
    /// Its primal point, one value per column of the prepared program.
    pub x: Vec<f64>,
}

/// How a child of variable branching came about: its relaxation bound minus `parent_bound`
/// over `distance` is one pseudo-cost observation of integer `k`'s `side`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Origin {
    /// Index into the program's integers.
    pub k: u32,
    /// Which child.
    pub side: Side,
    /// The fractionality the branching removed.
    pub distance: f64,
    /// The parent's relaxation bound.
    pub parent_bound: f64,
}

impl Node {
    /// The root node.
    pub fn root() -> Self {
        Node {
            changes: Vec::new(),
            bound: f64::NEG_INFINITY,
            depth: 0,
            id: 0,
            origin: None,
            known: None,
        }
    }

    /// A child with `extra` applied on top of this node's changes, inheriting `bound`.
    pub fn child(&self, extra: impl IntoIterator<Item = BoundChange>, bound: f64) -> Node {
        let extra = extra.into_iter();
        let mut changes = Vec::with_capacity(self.changes.len() + extra.size_hint().0);
        changes.extend_from_slice(&self.changes);
        for c in extra {
            match changes.iter_mut().find(|old| old.k == c.k) {
                Some(old) => *old = c,
                None => changes.push(c),
            }
        }
        Node {
            changes,
            bound,
            depth: self.depth + 1,
            id: 0,
            origin: None,
            known: None,
        }
    }

    /// Write this node's bounds into `lower`/`upper` (which hold the root bounds).
    pub fn apply(&self, lower: &mut [f64], upper: &mut [f64]) {
        for c in &self.changes {
            lower[c.k as usize] = c.lower;
            upper[c.k as usize] = c.upper;
        }
    }

    /// Put the root bounds back where [`apply`](Self::apply) changed them.
    pub fn restore(&self, lower: &mut [f64], upper: &mut [f64], root_lo: &[f64], root_up: &[f64]) {
        for c in &self.changes {
            let k = c.k as usize;
            lower[k] = root_lo[k];
            upper[k] = root_up[k];
        }
    }
}

/// Best-bound order: lower bound first, then deeper (diving), then newer.
pub(crate) struct BestFirst(Node);

impl PartialEq for BestFirst {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for BestFirst {}
impl PartialOrd for BestFirst {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for BestFirst {
    // BinaryHeap pops the greatest: the smallest bound, then the largest depth and id.
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .0
            .bound
            .total_cmp(&self.0.bound)
            .then(self.0.depth.cmp(&other.0.depth))
            .then(self.0.id.cmp(&other.0.id))
    }
}

/// A plunge goes on with a child or sibling whose bound is within this fraction of the gap
/// between the best open bound and the incumbent. SCIP's `maxplungequot` is 0.25, but there a
/// child's LP is warm started from its parent's; here every relaxation is solved cold, so a
/// plunge saves nothing per node and only its incumbents help. Measured on CBLIB
/// (sssd-strong-20-4, classical_40_0, shortfall_40_0): 0.25 took 490, 301, 360 nodes, 0.1
/// 286, 239, 281, and 0.02 253, 147, 176 (as many as pure best bound, which took 248, 147,
/// 176) while moving tls4's bound slightly further in 20 s (6.4 against 6.33).
pub(crate) const PLUNGE_QUOT: f64 = 0.02;

/// Once there is an incumbent, a plunge takes at most this many nodes before the best-bound
/// leaf is taken anyway (a plunge that keeps finding children near the best bound would
/// otherwise become depth first again).
pub(crate) const PLUNGE_MAX: u32 = 20;

/// Open nodes that are not the current plunge's.
enum Leaves {
    /// Depth first (no incumbent yet): the last pushed is processed next.
    Depth(Vec<Node>),
    /// Best bound first.
    Best(BinaryHeap<BestFirst>),
}

/// The open nodes, selected best bound first with plunging (SCIP's scheme, Achterberg's
/// thesis, section 6.1): after a node is branched the search goes on with one of its
/// children (the preferred, queued last), else a sibling, while that node's bound is within
/// [`PLUNGE_QUOT`] of the gap between the best open bound and the incumbent and the plunge
/// is shorter than [`PLUNGE_MAX`]; otherwise the plunge ends and the leaf of smallest bound
/// (deeper, then newer, on ties) is next. Plunging finds incumbents and keeps consecutive
/// relaxations alike; taking the best bound between plunges moves the proven bound.
///
/// Until the first incumbent every node is a plunge and the leaves are a stack: the search is
/// depth first, which finds a first incumbent soonest.
pub(crate) struct OpenNodes {
    leaves: Leaves,
    /// Children of the nodes last branched (least preferred first).
    children: Vec<Node>,
    /// The other children of the node the plunge last took from `children`.
    siblings: Vec<Node>,
    /// Nodes taken by the current plunge.
    plunged: u32,
}

impl OpenNodes {
    /// A depth-first set holding `root`.
    pub fn new(root: Node) -> Self {
        OpenNodes {
            leaves: Leaves::Depth(vec![root]),
            children: Vec::new(),
            siblings: Vec::new(),
            plunged: 0,
        }
    }

    /// Switch to best-bound order with plunging (when the first incumbent is found).
    pub fn switch_to_best_bound(&mut self) {
        if let Leaves::Depth(stack) = &mut self.leaves {
            let heap = std::mem::take(stack).into_iter().map(BestFirst).collect();
            self.leaves = Leaves::Best(heap);
        }
    }

    /// Queue a child of the node just evaluated (the preferred child last).
    pub fn push(&mut self, node: Node) {
        self.children.push(node);
    }

    /// Queue a node outside the plunge (a node put back unevaluated).
    pub fn push_leaf(&mut self, node: Node) {
        match &mut self.leaves {
            Leaves::Depth(stack) => stack.push(node),
            Leaves::Best(heap) => heap.push(BestFirst(node)),
        }
    }

    /// Move `nodes` to the leaves, in order.
    fn flush(&mut self, nodes: Vec<Node>) {
        for n in nodes {
            self.push_leaf(n);
        }
    }

    /// The next node to process; `incumbent` is the incumbent's value (minimisation), which
    /// bounds how far a plunge may stray from the best bound.
    pub fn pop(&mut self, incumbent: Option<f64>) -> Option<Node> {
        // `(best, limit)`: a node may plunge when its bound is at most either (a bound equal
        // to the best one always may, even at -inf; NaN once the plunge is long enough);
        // without an incumbent every node may.
        let limit = match (&self.leaves, incumbent) {
            (Leaves::Best(_), Some(inc)) if self.plunged < PLUNGE_MAX => {
                let best = self.min_bound();
                Some((best, best + PLUNGE_QUOT * (inc - best)))
            }
            (Leaves::Best(_), Some(_)) => Some((f64::NAN, f64::NAN)),
            _ => None,
        };
        let ok = |n: &Node| limit.map_or(true, |(best, l)| n.bound <= best || n.bound <= l);
        if let Some(i) = self.children.iter().rposition(ok) {
            let node = self.children.remove(i);
            let siblings =
                std::mem::replace(&mut self.siblings, std::mem::take(&mut self.children));
            self.flush(siblings);
            self.plunged += 1;
            return Some(node);
        }
        let children = std::mem::take(&mut self.children);
        self.flush(children);
        if let Some(i) = self.siblings.iter().rposition(ok) {
            self.plunged += 1;
            return Some(self.siblings.remove(i));
        }
        let siblings = std::mem::take(&mut self.siblings);
        self.flush(siblings);
        self.plunged = 0;
        self.pop_leaf()
    }

    /// The bound of the best-bound leaf, in best-bound mode (what the search prunes first).
    pub fn peek_leaf_bound(&self) -> Option<f64> {
        match &self.leaves {
            Leaves::Depth(_) => None,
            Leaves::Best(heap) => heap.peek().map(|b| b.0.bound),
        }
    }

    /// Take the next leaf (outside the plunge).
    pub fn pop_leaf(&mut self) -> Option<Node> {
        match &mut self.leaves {
            Leaves::Depth(stack) => stack.pop(),
            Leaves::Best(heap) => heap.pop().map(|b| b.0),
        }
    }

    /// The smallest bound of an open node (`+inf` when none).
    pub fn min_bound(&self) -> f64 {
        let leaves = match &self.leaves {
            Leaves::Depth(stack) => stack.iter().map(|n| n.bound).fold(f64::INFINITY, f64::min),
            Leaves::Best(heap) => heap.peek().map_or(f64::INFINITY, |b| b.0.bound),
        };
        self.children
            .iter()
            .chain(&self.siblings)
            .map(|n| n.bound)
            .fold(leaves, f64::min)
    }

    /// Number of open nodes.
    pub fn len(&self) -> usize {
        let leaves = match &self.leaves {
            Leaves::Depth(stack) => stack.len(),
            Leaves::Best(heap) => heap.len(),
        };
        leaves + self.children.len() + self.siblings.len()
    }

    /// True when no node is open.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn change(k: u32, lower: f64, upper: f64) -> BoundChange {
        BoundChange { k, lower, upper }
    }

    #[test]
    fn child_overrides_parent_changes_and_apply_restore_round_trip() {
        let root = Node::root();
        let a = root.child([change(2, 1.0, 3.0)], 5.0);
        let b = a.child([change(2, 2.0, 3.0), change(0, 0.0, 0.0)], 6.0);
        assert_eq!(b.changes, vec![change(2, 2.0, 3.0), change(0, 0.0, 0.0)]);
        assert_eq!((b.depth, b.bound), (2, 6.0));
        let (root_lo, root_up) = (vec![0.0, 0.0, 0.0], vec![1.0, 1.0, 5.0]);
        let (mut lo, mut up) = (root_lo.clone(), root_up.clone());
        b.apply(&mut lo, &mut up);
        assert_eq!(
            (lo.clone(), up.clone()),
            (vec![0.0, 0.0, 2.0], vec![0.0, 1.0, 3.0])
        );
        b.restore(&mut lo, &mut up, &root_lo, &root_up);
        assert_eq!((lo, up), (root_lo, root_up));
    }

    fn node(bound: f64, depth: u32, id: u64) -> Node {
        Node {
            changes: Vec::new(),
            bound,
            depth,
            id,
            origin: None,
            known: None,
        }
    }

    fn ids(open: &mut OpenNodes, incumbent: Option<f64>) -> Vec<u64> {
        std::iter::from_fn(|| open.pop(incumbent).map(|n| n.id)).collect()
    }

    #[test]
    fn depth_first_until_an_incumbent() {
        // Without an incumbent the order is a plain stack's: pushes 1..5 with 3 popped after
        // the first three leave 5, 4, 2, 1.
        let mut open = OpenNodes::new(node(3.0, 1, 1));
        open.push(node(1.0, 1, 2));
        open.push(node(2.0, 2, 3));
        assert_eq!(open.pop(None).map(|n| n.id), Some(3));
        open.push(node(1.0, 4, 4));
        open.push(node(1.0, 4, 5));
        assert_eq!(open.min_bound(), 1.0);
        assert_eq!(open.len(), 4);
        assert_eq!(ids(&mut open, None), vec![5, 4, 2, 1]);
    }

    #[test]
    fn plunges_near_the_best_bound_then_takes_the_best_leaf() {
        let mut open = OpenNodes::new(node(0.0, 0, 1));
        open.switch_to_best_bound();
        assert_eq!(open.pop(Some(10.0)).map(|n| n.id), Some(1));
        open.push(node(0.6, 1, 2));
        open.push(node(0.6, 1, 3));
        open.push_leaf(node(0.5, 3, 4));
        // Best bound 0.5, incumbent 10: a plunge may take bounds up to 0.5 + 0.02 * 9.5 =
        // 0.69, so the preferred child 3 (bound 0.6) is next, not the best leaf 4.
        assert_eq!(open.pop(Some(10.0)).map(|n| n.id), Some(3));
        // Its children (bound 4 > 0.69) may not plunge; its sibling 2 (bound 0.6) may.
        open.push(node(4.0, 2, 5));
        open.push(node(4.0, 2, 6));
        assert_eq!(open.pop(Some(10.0)).map(|n| n.id), Some(2));
        // The plunge is over: best bound first, the newer on ties of bound and depth.
        assert_eq!(ids(&mut open, Some(10.0)), vec![4, 6, 5]);
    }

    #[test]
    fn a_plunge_ends_after_plunge_max_nodes() {
        let mut open = OpenNodes::new(node(0.0, 0, 1));
        open.switch_to_best_bound();
        assert_eq!(open.pop(Some(10.0)).map(|n| n.id), Some(1));
        open.push_leaf(node(0.0, 1, 2));
        for i in 0..u64::from(PLUNGE_MAX) {
            open.push(node(0.1, 2 + i as u32, 100 + i));
            assert_eq!(open.pop(Some(10.0)).map(|n| n.id), Some(100 + i));
        }
        open.push(node(0.1, 30, 999));
        assert_eq!(ids(&mut open, Some(10.0)), vec![2, 999]);
    }
}
