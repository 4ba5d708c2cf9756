//! Nodes of the search tree and the set of open nodes.
//!
//! A node stores only the integers' bounds that differ from the root (a short list: one entry
//! per integer branched on along its path), never a copy of the program or of all bounds.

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
}

impl Node {
    /// The root node.
    pub fn root() -> Self {
        Node {
            changes: Vec::new(),
            bound: f64::NEG_INFINITY,
            depth: 0,
            id: 0,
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

/// The open nodes: a stack (depth first) until the first incumbent, then a heap (best bound
/// first, deeper nodes first among equal bounds).
pub(crate) enum OpenNodes {
    /// Depth first: the last pushed is processed next.
    Depth(Vec<Node>),
    /// Best bound first.
    Best(BinaryHeap<BestFirst>),
}

impl OpenNodes {
    /// A depth-first set holding `root`.
    pub fn new(root: Node) -> Self {
        OpenNodes::Depth(vec![root])
    }

    /// Switch to best-bound order (when the first incumbent is found).
    pub fn switch_to_best_bound(&mut self) {
        if let OpenNodes::Depth(stack) = self {
            let heap = std::mem::take(stack).into_iter().map(BestFirst).collect();
            *self = OpenNodes::Best(heap);
        }
    }

    /// Queue a node.
    pub fn push(&mut self, node: Node) {
        match self {
            OpenNodes::Depth(stack) => stack.push(node),
            OpenNodes::Best(heap) => heap.push(BestFirst(node)),
        }
    }

    /// The next node to process.
    pub fn pop(&mut self) -> Option<Node> {
        match self {
            OpenNodes::Depth(stack) => stack.pop(),
            OpenNodes::Best(heap) => heap.pop().map(|b| b.0),
        }
    }

    /// The bound of the node [`pop`](Self::pop) would return.
    pub fn peek_bound(&self) -> Option<f64> {
        match self {
            OpenNodes::Depth(stack) => stack.last().map(|n| n.bound),
            OpenNodes::Best(heap) => heap.peek().map(|b| b.0.bound),
        }
    }

    /// The smallest bound of an open node (`+inf` when none).
    pub fn min_bound(&self) -> f64 {
        match self {
            OpenNodes::Depth(stack) => stack.iter().map(|n| n.bound).fold(f64::INFINITY, f64::min),
            OpenNodes::Best(heap) => heap.peek().map_or(f64::INFINITY, |b| b.0.bound),
        }
    }

    /// Number of open nodes.
    pub fn len(&self) -> usize {
        match self {
            OpenNodes::Depth(stack) => stack.len(),
            OpenNodes::Best(heap) => heap.len(),
        }
    }

    /// True when no node is open.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// True in best-bound mode.
    pub fn is_best_bound(&self) -> bool {
        matches!(self, OpenNodes::Best(_))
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

    #[test]
    fn depth_first_then_best_bound_with_deepest_and_newest_first_on_ties() {
        let node = |bound: f64, depth: u32, id: u64| Node {
            changes: Vec::new(),
            bound,
            depth,
            id,
        };
        let mut open = OpenNodes::new(node(3.0, 1, 1));
        open.push(node(1.0, 1, 2));
        open.push(node(2.0, 2, 3));
        assert_eq!(open.pop().map(|n| n.id), Some(3));
        open.push(node(1.0, 4, 4));
        open.push(node(1.0, 4, 5));
        open.switch_to_best_bound();
        assert_eq!(open.min_bound(), 1.0);
        let order: Vec<u64> = std::iter::from_fn(|| open.pop().map(|n| n.id)).collect();
        assert_eq!(order, vec![5, 4, 2, 1]);
    }
}
