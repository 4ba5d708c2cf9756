//! Which integers a node branches on, and its children.
//!
//! With one-hot groups ([`ConeProgram::groups`]) the search branches on a whole group: the
//! most fractional group (`1 - max_i x_i` largest; ties: the earliest time step), one
//! child per free face with that face's binary fixed to 1 and the group's other free binaries
//! to 0; a group with more than [`FACE_CHILDREN_MAX`] free faces is split SOS1-style into two
//! halves instead (one child fixes the first half to 0, the other the second). Otherwise it
//! branches on a fractional integer, `x <= floor(v)` and `x >= floor(v) + 1`: with
//! [`BranchingRule::Auto`] the one reliability branching picks (node evaluation, from the
//! pseudo-costs of [`pseudocost`](super::pseudocost) and strong branching), with the other
//! rules the most fractional (ties: the lowest index).
//!
//! The rows each binary switches ([`OneHotGroup::rows`](riskcone_dsl::OneHotGroup): Big-M
//! nonnegative rows, or second-order cones with the binary in the head, as the risk rows of
//! Theorem 1 are; for the convex hull, below) tell more: a fractional group is *repairable*
//! at a point when one of its faces' rows holds there with that face's binary set to 1 (the
//! point already avoids the obstacle by that face; the most satisfied face is the repair).
//! Groups that are not repairable are branched on first, then fractional integers outside
//! groups, and repairable groups last; when every fractional group is repairable and every
//! other integer integral, node evaluation tries the repaired rounding at once
//! ([`Branching::classify`]), which usually settles the node without branching on obstacles
//! that do not matter there.
//!
//! A convex-hull group is read the same way at its aggregate point: its face `f`'s cone on the
//! copy `q_f = [p_f; c z_f]`, with `z_f` at 1 and `p_f` replaced by `p = sum_h p_h`
//! ([`OneHotGroup::copies`](riskcone_dsl::OneHotGroup) says which columns those are). When
//! it holds, moving all of `p` into copy `f` satisfies the group
//! ([`Branching::move_hull_copies`], which node evaluation applies to the repaired point).
//! Without this reading, T = 8, J = 6, seed 2 took 405 nodes and 5.3 s with the hull (Big-M:
//! 8 nodes); with it, 14 nodes and 0.12 s (`riskcone solve` on its export).
//!
//! A group is used only when the program states that exactly one of its binaries is 1 (an
//! equality row `c * sum x = c`, or the two inequalities `sum x <= 1` and `sum x >= 1`, over
//! exactly the group's columns): the children partition the node only then. Groups without
//! such a row are left to variable branching.
//!
//! Children are returned least preferred first, so that the preferred child is processed
//! first: the face whose rows are least violated at the node's point with its binary at 1
//! (when the rows are known; else the face with the largest value), the half holding more of
//! the mass, the nearer rounding. On scene 1 ordering by slack rather than by the binary's
//! value took the four planners from 25/25/29/53 nodes to 26/28/29/34.

use super::node::{BoundChange, Node};
use super::prepare::Prepared;
use riskcone_dsl::{Cone, ConeProgram, Disjunction};

/// Groups with at most this many free faces get one child per face; larger ones are halved.
pub const FACE_CHILDREN_MAX: usize = 4;

/// How branch and bound chooses what to branch on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BranchingRule {
    /// Branch on one-hot groups when the program has verified ones (most fractional first),
    /// otherwise on an integer chosen by reliability branching: the best product-rule score
    /// of its pseudo-costs (the average bound gain per unit of fractionality each way), where
    /// integers with too few observations are scored by strong branching (their two
    /// children's relaxations solved) first.
    #[default]
    Auto,
    /// Always branch on the most fractional integer, ignoring groups.
    MostFractional,
    /// Groups as [`Auto`](Self::Auto), then the most fractional integer instead of
    /// pseudo-costs (the rule before reliability branching, kept for comparison).
    GroupsMostFractional,
}

/// Distance of `v` to the nearest integer.
pub(crate) fn fractionality(v: f64) -> f64 {
    let f = v - v.floor();
    f.min(1.0 - f)
}

/// Slack below which a switched row counts as violated (relative to `max(1, |b|)`).
const ROW_TOL: f64 = 1e-7;

/// One row a face's binary switches, read at the face's repair: `s = b - sum a_j x_j >= 0`,
/// or the head of a second-order cone `s_0 >= ||s_1..||` with the tail rows in `tail`.
///
/// Reading at the repair folds the binary's entry into `b` (the binary at 1); in a
/// convex-hull group it also replaces each column of the face's copy `p_f` by the sum of the
/// same entry's copies over the group's faces (the aggregate `p`, which the repair moves
/// into this face's copy).
#[derive(Clone, Debug, PartialEq)]
struct SwitchedRow {
    /// `(column, coefficient)` of the row read at the repair (the binary's entry left out).
    entries: Vec<(usize, f64)>,
    /// The row's `b` with the binary at 1.
    b: f64,
    /// What the slack is measured against: `max(1, |b|)` of the row as written.
    scale: f64,
    /// The cone's tail rows `(entries, b)`, read the same way (empty for a nonnegative row).
    tail: Vec<(Vec<(usize, f64)>, f64)>,
}

impl SwitchedRow {
    /// The row's slack at `x` with the face repaired (for a cone, `s_0 - ||s_1..||`).
    fn slack(&self, x: &[f64]) -> f64 {
        let head = self.b - self.entries.iter().map(|&(j, a)| a * x[j]).sum::<f64>();
        if self.tail.is_empty() {
            return head;
        }
        let norm = self
            .tail
            .iter()
            .map(|(entries, b)| {
                let s = b - entries.iter().map(|&(j, a)| a * x[j]).sum::<f64>();
                s * s
            })
            .sum::<f64>()
            .sqrt();
        head - norm
    }
}

/// How a face's rows are read at its repair: the binary's column (set to 1) and, for a
/// convex-hull face, each copy column with the columns whose sum replaces it.
struct RepairReading<'a> {
    z: usize,
    /// `(copy column, the same entry's copies over the group's faces)`.
    copies: Vec<(usize, Vec<usize>)>,
    /// For a convex-hull face, every column its rows may hold: `z` and the copy.
    only: Option<&'a [usize]>,
}

impl RepairReading<'_> {
    /// A row `(entries, b)` read at the repair; `None` when it holds a column the reading
    /// does not know (a hull face's rows must hold only its binary and its copy).
    fn read(&self, entries: &[(usize, f64)], b: f64) -> Option<(Vec<(usize, f64)>, f64)> {
        let mut out = Vec::with_capacity(entries.len());
        let mut b = b;
        for &(j, a) in entries {
            if j == self.z {
                b -= a;
            } else if let Some((_, sum)) = self.copies.iter().find(|(c, _)| *c == j) {
                out.extend(sum.iter().map(|&h| (h, a)));
            } else if self.only.is_some_and(|only| !only.contains(&j)) {
                return None;
            } else {
                out.push((j, a));
            }
        }
        Some((out, b))
    }
}

/// A verified one-hot group, by integer indices.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct FaceGroup {
    /// Integer indices `k` of the binaries, in face order.
    pub vars: Vec<u32>,
    /// Time step (`usize::MAX` when the group has none, so it comes last).
    pub step: usize,
    /// The rows each face switches, read at its repair, when all are known (see
    /// [`switched_rows`]).
    faces: Option<Vec<Vec<SwitchedRow>>>,
    /// For a convex-hull group whose faces are known, each face's copy columns (see
    /// [`OneHotGroup::copies`](riskcone_dsl::OneHotGroup)); empty otherwise.
    copies: Vec<Vec<usize>>,
}

/// The branching rule with the groups it may use.
#[derive(Clone, Debug)]
pub(crate) struct Branching {
    /// Verified groups, by step (stable, so program order breaks ties).
    pub groups: Vec<FaceGroup>,
    /// Integer `k` belongs to a verified group.
    in_group: Vec<bool>,
    /// The rule.
    pub rule: BranchingRule,
}

/// What a node with a fractional point branches on.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Target {
    /// The group of this index.
    Group(usize),
    /// One of these fractional integers (in index order).
    Variable(Vec<usize>),
    /// Nothing is fractional.
    None,
}

/// The cone a row belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum RowCone {
    Zero,
    Nonnegative,
    /// The head of a second-order cone of this dimension.
    SocHead(usize),
    SocTail,
    /// A row of an exponential, power or PSD cone (never a switched or group row).
    Other,
}

/// The [`RowCone`] of every row.
pub(crate) fn row_cones(program: &ConeProgram) -> Vec<RowCone> {
    let mut kind = Vec::with_capacity(program.m());
    for cone in &program.cones {
        match cone {
            Cone::Zero(d) => kind.extend(std::iter::repeat(RowCone::Zero).take(*d)),
            Cone::Nonnegative(d) => kind.extend(std::iter::repeat(RowCone::Nonnegative).take(*d)),
            Cone::SecondOrder(d) => {
                kind.push(RowCone::SocHead(*d));
                kind.extend(std::iter::repeat(RowCone::SocTail).take(d.saturating_sub(1)));
            }
            Cone::Exponential | Cone::Power(_) | Cone::PsdTriangle(_) => {
                kind.extend(std::iter::repeat(RowCone::Other).take(cone.dim()))
            }
        }
    }
    kind
}

/// The integer indices of a group when the program says exactly one of its binaries is 1.
fn verify_group(
    program: &ConeProgram,
    prep: &Prepared<'_>,
    rows: &[Vec<(usize, f64)>],
    cones: &[RowCone],
    vars: &[usize],
) -> Option<Vec<u32>> {
    if vars.len() < 2 {
        return None;
    }
    let mut ks = Vec::with_capacity(vars.len());
    for &j in vars {
        let k = (*prep.integer_of.get(j)?)?;
        if prep.lower[k] < 0.0 || prep.upper[k] > 1.0 || ks.contains(&(k as u32)) {
            return None;
        }
        ks.push(k as u32);
    }
    let a = &program.a;
    let first = vars[0];
    let (mut equal, mut at_most, mut at_least) = (false, false, false);
    for idx in a.colptr[first]..a.colptr[first + 1] {
        let r = a.rowval[idx];
        let c = a.nzval[idx];
        let row = &rows[r];
        let same_support =
            row.len() == vars.len() && row.iter().all(|&(j, v)| v == c && vars.contains(&j));
        if !same_support || c == 0.0 {
            continue;
        }
        // The row is s = b - c * sum x; the sum equals, or is bounded by, b / c.
        if (program.b[r] / c - 1.0).abs() > 1e-12 {
            continue;
        }
        match (cones[r], c > 0.0) {
            (RowCone::Zero, _) => equal = true,
            (RowCone::Nonnegative, true) => at_most = true,
            (RowCone::Nonnegative, false) => at_least = true,
            _ => {}
        }
    }
    (equal || (at_most && at_least)).then_some(ks)
}

/// The switched rows of each face of `group`, read at the face's repair, when all are
/// nonnegative rows holding the face's binary or whole second-order cones with the binary in
/// the head (Big-M; the binary must not enter the tail), or, in a convex-hull group, the
/// face's cones on its copy (rows over the binary and the copy only).
fn switched_rows(
    program: &ConeProgram,
    rows: &[Vec<(usize, f64)>],
    cones: &[RowCone],
    group: &riskcone_dsl::OneHotGroup,
) -> Option<Vec<Vec<SwitchedRow>>> {
    if group.rows.len() != group.vars.len() || group.rows.iter().all(Vec::is_empty) {
        return None;
    }
    let hull = group.disjunction == Disjunction::Hull;
    if hull && !hull_copies_fit(program, group) {
        return None;
    }
    let mut faces = Vec::with_capacity(group.vars.len());
    for (f, face_rows) in group.rows.iter().enumerate() {
        let zcol = group.vars[f];
        let own: Vec<usize> = if hull {
            std::iter::once(zcol)
                .chain(group.copies[f].iter().copied())
                .collect()
        } else {
            Vec::new()
        };
        let reading = RepairReading {
            z: zcol,
            copies: if hull {
                group.copies[f]
                    .iter()
                    .enumerate()
                    .map(|(k, &c)| (c, group.copies.iter().map(|copy| copy[k]).collect()))
                    .collect()
            } else {
                Vec::new()
            },
            only: hull.then_some(own.as_slice()),
        };
        let mut out = Vec::with_capacity(face_rows.len());
        for &r in face_rows {
            let tail = match cones.get(r)? {
                RowCone::Nonnegative => Vec::new(),
                RowCone::SocHead(d) => (r + 1..r + d)
                    .map(|t| {
                        let entries = rows.get(t)?;
                        // In Big-M the binary switches the head only.
                        if !hull && entries.iter().any(|&(j, _)| j == zcol) {
                            return None;
                        }
                        reading.read(entries, program.b[t])
                    })
                    .collect::<Option<Vec<_>>>()?,
                // Read with its head.
                RowCone::SocTail => continue,
                RowCone::Zero | RowCone::Other => return None,
            };
            if !hull && !rows[r].iter().any(|&(j, _)| j == zcol) {
                return None;
            }
            let (entries, b) = reading.read(&rows[r], program.b[r])?;
            out.push(SwitchedRow {
                entries,
                b,
                scale: program.b[r].abs().max(1.0),
                tail,
            });
        }
        faces.push(out);
    }
    Some(faces)
}

/// Whether a convex-hull group's copy columns are one list per binary, all of one length,
/// within the program.
fn hull_copies_fit(program: &ConeProgram, group: &riskcone_dsl::OneHotGroup) -> bool {
    let copies = &group.copies;
    copies.len() == group.vars.len()
        && copies
            .iter()
            .all(|c| c.len() == copies[0].len() && c.iter().all(|&j| j < program.n))
}

impl Branching {
    /// The rule's groups: the program's one-hot groups that pass verification, or none.
    pub fn new(program: &ConeProgram, prep: &Prepared<'_>, rule: BranchingRule) -> Self {
        let mut groups = Vec::new();
        let mut in_group = vec![false; prep.rows.len()];
        let with_groups = matches!(
            rule,
            BranchingRule::Auto | BranchingRule::GroupsMostFractional
        );
        if with_groups && !program.groups.is_empty() {
            let rows = program.a.rows();
            let cones = row_cones(program);
            for g in &program.groups {
                if let Some(vars) = verify_group(program, prep, &rows, &cones, &g.vars) {
                    let faces = switched_rows(program, &rows, &cones, g);
                    // Known hull faces imply copies that fit (`switched_rows` checked them).
                    let copies = match (&faces, g.disjunction) {
                        (Some(_), Disjunction::Hull) => g.copies.clone(),
                        _ => Vec::new(),
                    };
                    for &k in &vars {
                        in_group[k as usize] = true;
                    }
                    groups.push(FaceGroup {
                        vars,
                        step: g.step.unwrap_or(usize::MAX),
                        faces,
                        copies,
                    });
                }
            }
            groups.sort_by_key(|g| g.step);
        }
        Branching {
            groups,
            in_group,
            rule,
        }
    }

    /// The same groups under another rule (the variable rule only: groups are kept).
    pub fn with_rule(&self, rule: BranchingRule) -> Branching {
        Branching {
            rule,
            ..self.clone()
        }
    }

    /// True when every integer is in a verified one-hot group (and there is one) whose faces'
    /// rows are known (Big-M rows, or a convex-hull face's cone on its copy), so that a point
    /// can be repaired face by face.
    pub fn all_in_repairable_groups(&self) -> bool {
        !self.groups.is_empty()
            && self.in_group.iter().all(|&g| g)
            && self.groups.iter().all(|g| g.faces.is_some())
    }

    /// True when variable branching uses pseudo-costs and strong branching.
    pub fn reliability(&self) -> bool {
        self.rule == BranchingRule::Auto
    }

    /// True when group `g` has two free faces and a fractional binary.
    fn fractional_group(
        &self,
        g: &FaceGroup,
        xint: &[f64],
        lower: &[f64],
        upper: &[f64],
        int_tol: f64,
    ) -> bool {
        let mut free = 0;
        let mut fractional = false;
        for &k in &g.vars {
            let k = k as usize;
            if lower[k] < upper[k] {
                free += 1;
                fractional |= fractionality(xint[k]) > int_tol;
            }
        }
        free >= 2 && fractional
    }

    /// For each fractional group, its repair at the point `x` (the free face whose switched
    /// rows hold with the most slack when its binary is 1), written to `repairs` (one entry
    /// per group, `None` otherwise). True when the point is repairable: every fractional group
    /// has a repair and every integer outside the groups is integral.
    ///
    /// `order` (one entry per integer, preset by the caller to `xint`) gets, for the free
    /// faces of fractional groups with known rows, the face's slack at `x` with its binary at
    /// 1: the least violated face is the one the search tries first, a better guide than the
    /// relaxation's value of the binary, which Big-M rows spread over the faces.
    #[allow(clippy::too_many_arguments)]
    pub fn classify(
        &self,
        x: &[f64],
        xint: &[f64],
        lower: &[f64],
        upper: &[f64],
        int_tol: f64,
        repairs: &mut [Option<u32>],
        order: &mut [f64],
    ) -> bool {
        let mut repairable = (0..xint.len())
            .all(|k| self.in_group[k] || lower[k] == upper[k] || fractionality(xint[k]) <= int_tol);
        for (gi, g) in self.groups.iter().enumerate() {
            repairs[gi] = None;
            if !self.fractional_group(g, xint, lower, upper, int_tol) {
                continue;
            }
            if let Some(faces) = &g.faces {
                let mut best: Option<(u32, f64)> = None;
                for (f, rows) in faces.iter().enumerate() {
                    let k = g.vars[f] as usize;
                    if upper[k] < 1.0 {
                        continue;
                    }
                    let slack = rows
                        .iter()
                        .fold(f64::INFINITY, |m, r| m.min(r.slack(x) / r.scale));
                    order[k] = slack;
                    if slack >= -ROW_TOL && best.map_or(true, |(_, s)| slack > s) {
                        best = Some((f as u32, slack));
                    }
                }
                repairs[gi] = best.map(|(f, _)| f);
            }
            repairable &= repairs[gi].is_some();
        }
        repairable
    }

    /// Complete a repaired point for the convex-hull groups: in each group with a repair
    /// `f` (see [`classify`](Self::classify)), move the aggregate `p = sum_h p_h` into face
    /// `f`'s copy and set the other copies to 0. With the binaries rounded to the repair,
    /// the group's box and sum rows then hold, and its face's cone holds as `classify`
    /// read it.
    pub fn move_hull_copies(&self, repairs: &[Option<u32>], point: &mut [f64]) {
        for (g, repair) in self.groups.iter().zip(repairs) {
            let (Some(f), false) = (repair, g.copies.is_empty()) else {
                continue;
            };
            let f = *f as usize;
            for k in 0..g.copies[f].len() {
                let sum: f64 = g.copies.iter().map(|c| point[c[k]]).sum();
                for c in &g.copies {
                    point[c[k]] = 0.0;
                }
                point[g.copies[f][k]] = sum;
            }
        }
    }

    /// Children of a node whose point `xint` (one value per integer) has a fractional
    /// integer, given the node's bounds and the repairs and face order of
    /// [`classify`](Self::classify): groups without a repair first, then integers outside
    /// groups, then repairable groups; a group's faces in decreasing `order`.
    #[allow(clippy::too_many_arguments)]
    pub fn branch(
        &self,
        node: &Node,
        bound: f64,
        xint: &[f64],
        lower: &[f64],
        upper: &[f64],
        int_tol: f64,
        repairs: &[Option<u32>],
        order: &[f64],
    ) -> Vec<Node> {
        match self.target(xint, lower, upper, int_tol, repairs) {
            Target::Group(gi) => self.group_branch(node, bound, gi, order, lower, upper),
            Target::Variable(ks) => {
                let k = ks
                    .iter()
                    .copied()
                    .fold(None, |b: Option<usize>, k| match b {
                        Some(b) if fractionality(xint[k]) <= fractionality(xint[b]) => Some(b),
                        _ => Some(k),
                    })
                    .unwrap_or(ks[0]);
                variable_children(node, bound, k, xint[k], lower, upper)
            }
            Target::None => Vec::new(),
        }
    }

    /// What a node with point `xint` branches on, given the repairs of
    /// [`classify`](Self::classify): a fractional group without a repair, else the fractional
    /// integers outside groups, else a repairable group, else any fractional integer.
    pub fn target(
        &self,
        xint: &[f64],
        lower: &[f64],
        upper: &[f64],
        int_tol: f64,
        repairs: &[Option<u32>],
    ) -> Target {
        if let Some(gi) = self.pick_group(xint, lower, upper, int_tol, |gi| repairs[gi].is_none()) {
            return Target::Group(gi);
        }
        let fractional = |k: usize| lower[k] < upper[k] && fractionality(xint[k]) > int_tol;
        let outside: Vec<usize> = (0..xint.len())
            .filter(|&k| !self.in_group[k] && fractional(k))
            .collect();
        if !outside.is_empty() {
            return Target::Variable(outside);
        }
        if let Some(gi) = self.pick_group(xint, lower, upper, int_tol, |gi| repairs[gi].is_some()) {
            return Target::Group(gi);
        }
        let all: Vec<usize> = (0..xint.len()).filter(|&k| fractional(k)).collect();
        if all.is_empty() {
            Target::None
        } else {
            Target::Variable(all)
        }
    }

    /// The children over group `gi`'s free faces, in increasing `order` (see
    /// [`classify`](Self::classify)).
    pub fn group_branch(
        &self,
        node: &Node,
        bound: f64,
        gi: usize,
        order: &[f64],
        lower: &[f64],
        upper: &[f64],
    ) -> Vec<Node> {
        self.group_children(node, bound, &self.groups[gi], |k| order[k], lower, upper)
    }

    /// The most fractional group (`1 - max x` largest) among those `eligible` (ties: the
    /// earliest step, then program order). On scene 1's four planners this took the trees
    /// from 26/28/29/34 nodes (earliest step first) to 8 each.
    fn pick_group(
        &self,
        xint: &[f64],
        lower: &[f64],
        upper: &[f64],
        int_tol: f64,
        eligible: impl Fn(usize) -> bool,
    ) -> Option<usize> {
        let mut best: Option<(usize, f64)> = None;
        for (gi, g) in self.groups.iter().enumerate() {
            if !eligible(gi) || !self.fractional_group(g, xint, lower, upper, int_tol) {
                continue;
            }
            let max_x = g
                .vars
                .iter()
                .map(|&k| k as usize)
                .filter(|&k| lower[k] < upper[k])
                .fold(f64::NEG_INFINITY, |m, k| m.max(xint[k]));
            let score = 1.0 - max_x;
            if best.map_or(true, |(_, s)| score > s) {
                best = Some((gi, score));
            }
        }
        best.map(|(gi, _)| gi)
    }

    /// Children of a node whose point is integral within the tolerance but not settled by
    /// rounding: branch on the free integer farthest from integral (empty when all are fixed).
    pub fn branch_near_integral(
        &self,
        node: &Node,
        bound: f64,
        xint: &[f64],
        lower: &[f64],
        upper: &[f64],
    ) -> Vec<Node> {
        match most_fractional(xint, lower, upper, |_| true) {
            Some((k, _)) => variable_children(node, bound, k, xint[k], lower, upper),
            None => Vec::new(),
        }
    }

    /// Children of a node whose relaxation failed (no point to guide the choice): the first
    /// group with two free faces, else the first free integer halved (empty when all fixed).
    pub fn branch_blind(&self, node: &Node, lower: &[f64], upper: &[f64]) -> Vec<Node> {
        for g in &self.groups {
            let free = g
                .vars
                .iter()
                .filter(|&&k| lower[k as usize] < upper[k as usize])
                .count();
            if free >= 2 {
                return self.group_children(node, node.bound, g, |_| 0.0, lower, upper);
            }
        }
        // Only finite domains: halving an infinite one blindly need never end.
        let finite = |k: usize| lower[k].is_finite() && upper[k].is_finite();
        match (0..lower.len()).find(|&k| lower[k] < upper[k] && finite(k)) {
            Some(k) => {
                let mid = 0.5 * (lower[k] + upper[k]);
                variable_children(node, node.bound, k, mid, lower, upper)
            }
            None => Vec::new(),
        }
    }

    /// A rounding of `xint` within the bounds, written to `out`: each group's repair (when
    /// `repairs` has one) or else its free face of largest `order` (see
    /// [`classify`](Self::classify)) set to 1 and the others to 0, every other integer to its
    /// nearest value.
    pub fn rounding(
        &self,
        xint: &[f64],
        lower: &[f64],
        upper: &[f64],
        repairs: &[Option<u32>],
        order: &[f64],
        out: &mut [f64],
    ) {
        for k in 0..xint.len() {
            out[k] = xint[k].round().clamp(lower[k], upper[k]);
        }
        for (gi, g) in self.groups.iter().enumerate() {
            let mut pick: Option<usize> = repairs[gi].map(|f| g.vars[f as usize] as usize);
            if pick.is_none() {
                for &k in &g.vars {
                    let k = k as usize;
                    if lower[k] >= 1.0 {
                        pick = Some(k);
                        break;
                    }
                    if upper[k] >= 1.0 && pick.map_or(true, |p| order[k] > order[p]) {
                        pick = Some(k);
                    }
                }
            }
            for &k in &g.vars {
                let k = k as usize;
                out[k] = if Some(k) == pick { 1.0 } else { 0.0 };
            }
        }
    }

    /// Children over a group's free faces; `weight(k)` orders them (larger first).
    fn group_children(
        &self,
        node: &Node,
        bound: f64,
        group: &FaceGroup,
        weight: impl Fn(usize) -> f64,
        lower: &[f64],
        upper: &[f64],
    ) -> Vec<Node> {
        let free: Vec<usize> = group
            .vars
            .iter()
            .map(|&k| k as usize)
            .filter(|&k| lower[k] < upper[k])
            .collect();
        let fix = |k: usize, v: f64| BoundChange {
            k: k as u32,
            lower: v,
            upper: v,
        };
        if free.len() <= FACE_CHILDREN_MAX {
            // Least preferred first: smallest weight, later face on ties.
            let mut order: Vec<usize> = (0..free.len()).collect();
            order.sort_by(|&a, &b| weight(free[a]).total_cmp(&weight(free[b])).then(b.cmp(&a)));
            return order
                .into_iter()
                .map(|chosen| {
                    let changes = free
                        .iter()
                        .enumerate()
                        .map(|(i, &k)| fix(k, if i == chosen { 1.0 } else { 0.0 }));
                    node.child(changes, bound)
                })
                .collect();
        }
        // SOS1 split where the cumulative weight reaches half the total.
        let total: f64 = free.iter().map(|&k| weight(k).max(0.0)).sum();
        let mut split = free.len() / 2;
        if total > 0.0 {
            let mut acc = 0.0;
            for (i, &k) in free.iter().enumerate() {
                acc += weight(k).max(0.0);
                if acc >= 0.5 * total {
                    split = i + 1;
                    break;
                }
            }
        }
        let split = split.clamp(1, free.len() - 1);
        let (first, second) = free.split_at(split);
        let first_mass: f64 = first.iter().map(|&k| weight(k).max(0.0)).sum();
        let keep_first = node.child(second.iter().map(|&k| fix(k, 0.0)), bound);
        let keep_second = node.child(first.iter().map(|&k| fix(k, 0.0)), bound);
        if first_mass >= total - first_mass {
            vec![keep_second, keep_first]
        } else {
            vec![keep_first, keep_second]
        }
    }
}

/// The free integer among those `eligible` farthest from integral (ties: lowest index), with
/// its fractionality.
fn most_fractional(
    xint: &[f64],
    lower: &[f64],
    upper: &[f64],
    eligible: impl Fn(usize) -> bool,
) -> Option<(usize, f64)> {
    let mut best: Option<(usize, f64)> = None;
    for k in 0..xint.len() {
        if lower[k] < upper[k] && eligible(k) {
            let f = fractionality(xint[k]);
            if best.map_or(true, |(_, bf)| f > bf) {
                best = Some((k, f));
            }
        }
    }
    best
}

/// `x_k <= s` and `x_k >= s + 1` with `s = floor(v)` kept inside `[lower, upper - 1]`; the
/// nearer side of `v` is preferred. Each child's domain is strictly smaller (an infinite side
/// stays infinite); none when `s` is beyond `2^52`, where `s + 1` may round back to `s`.
pub(crate) fn variable_children(
    node: &Node,
    bound: f64,
    k: usize,
    v: f64,
    lower: &[f64],
    upper: &[f64],
) -> Vec<Node> {
    let s = v.floor().clamp(lower[k], upper[k] - 1.0);
    if !(s.abs() <= 4_503_599_627_370_496.0) {
        return Vec::new();
    }
    let kk = k as u32;
    let down = node.child(
        [BoundChange {
            k: kk,
            lower: lower[k],
            upper: s,
        }],
        bound,
    );
    let up = node.child(
        [BoundChange {
            k: kk,
            lower: s + 1.0,
            upper: upper[k],
        }],
        bound,
    );
    if v - s <= 0.5 {
        vec![up, down]
    } else {
        vec![down, up]
    }
}

#[cfg(test)]
mod tests {
    use super::super::prepare::prepare;
    use super::*;
    use riskcone_dsl::{norm2, AffExpr, Model, OneHotGroup};

    /// Four binaries with `sum = 1` (or only `sum >= 1` when `exact` is false), as one group.
    fn grouped(exact: bool, step: usize) -> ConeProgram {
        let mut m = Model::new();
        let z = m.add_binary_vector("z", 4).unwrap();
        let sum = z.expr().sum();
        if exact {
            m.add(sum.eq_to(1.0)).unwrap();
        } else {
            m.add(sum.geq(1.0)).unwrap();
        }
        m.minimize(z[0] * 1.0);
        let mut p = m.compile().unwrap();
        p.groups = vec![OneHotGroup {
            vars: z.iter().map(|v| v.index()).collect(),
            step: Some(step),
            obstacle: None,
            mode: None,
            rows: vec![Vec::new(); 4],
            ..Default::default()
        }];
        p
    }

    fn branching_of(p: &ConeProgram, rule: BranchingRule) -> Branching {
        let prep = prepare(p, 1e-6).unwrap().expect("feasible");
        Branching::new(p, &prep, rule)
    }

    #[test]
    fn groups_need_an_exactly_one_row() {
        assert_eq!(
            branching_of(&grouped(true, 0), BranchingRule::Auto)
                .groups
                .len(),
            1
        );
        assert!(branching_of(&grouped(false, 0), BranchingRule::Auto)
            .groups
            .is_empty());
        assert!(
            branching_of(&grouped(true, 0), BranchingRule::MostFractional)
                .groups
                .is_empty()
        );
    }

    #[test]
    fn face_children_fix_the_group_largest_face_last() {
        let br = branching_of(&grouped(true, 0), BranchingRule::Auto);
        let (lo, up) = (vec![0.0; 4], vec![1.0; 4]);
        let x = [0.1, 0.5, 0.0, 0.4];
        let kids = br.branch(&Node::root(), 2.0, &x, &lo, &up, 1e-6, &[None], &x);
        assert_eq!(kids.len(), 4);
        // Processed last-to-first: faces 1, 3, 0, 2.
        let chosen: Vec<u32> = kids
            .iter()
            .rev()
            .map(|n| n.changes.iter().find(|c| c.lower == 1.0).unwrap().k)
            .collect();
        assert_eq!(chosen, vec![1, 3, 0, 2]);
        assert!(kids.iter().all(|n| n.changes.len() == 4 && n.bound == 2.0));
    }

    #[test]
    fn most_fractional_group_wins_then_earliest_step() {
        let mut m = Model::new();
        let z = m.add_binary_vector("z", 6).unwrap();
        for g in 0..3 {
            let e = (z[2 * g] + z[2 * g + 1]).eq_to(1.0);
            m.add(e).unwrap();
        }
        m.minimize(z[0] * 1.0);
        let mut p = m.compile().unwrap();
        let group = |a: usize, step: usize| OneHotGroup {
            vars: vec![z[a].index(), z[a + 1].index()],
            step: Some(step),
            obstacle: None,
            mode: None,
            rows: vec![Vec::new(); 2],
            ..Default::default()
        };
        // Steps 3, 1, 1. The most fractional group wins whatever its step: the step-3 group
        // (1 - max x = 0.5) over 0.2 and 0.4.
        p.groups = vec![group(0, 3), group(2, 1), group(4, 1)];
        let br = branching_of(&p, BranchingRule::Auto);
        let (lo, up) = (vec![0.0; 6], vec![1.0; 6]);
        let chosen = |x: [f64; 6]| -> Vec<u32> {
            let kids = br.branch(&Node::root(), 0.0, &x, &lo, &up, 1e-6, &[None; 3], &x);
            kids[0].changes.iter().map(|c| c.k).collect()
        };
        assert_eq!(chosen([0.5, 0.5, 0.2, 0.8, 0.4, 0.6]), vec![0, 1]);
        // A tie (0.5 each for the step-3 and the third group): the earlier step wins.
        assert_eq!(chosen([0.5, 0.5, 0.2, 0.8, 0.5, 0.5]), vec![4, 5]);
    }

    #[test]
    fn variable_branching_splits_at_the_floor_and_prefers_the_nearer_side() {
        let mut m = Model::new();
        let k = m.add_integer("k", 0.0, 5.0).unwrap();
        let z = m.add_binary("z").unwrap();
        m.minimize(k + z);
        let p = m.compile().unwrap();
        let br = branching_of(&p, BranchingRule::Auto);
        let (lo, up) = (vec![0.0, 0.0], vec![5.0, 1.0]);
        let kids = br.branch(
            &Node::root(),
            0.0,
            &[2.7, 0.1],
            &lo,
            &up,
            1e-6,
            &[],
            &[2.7, 0.1],
        );
        // k is most fractional (0.3 > 0.1); 2.7 is nearer 3, so "k >= 3" comes last.
        assert_eq!(
            kids[0].changes[0],
            BoundChange {
                k: 0,
                lower: 0.0,
                upper: 2.0
            }
        );
        assert_eq!(
            kids[1].changes[0],
            BoundChange {
                k: 0,
                lower: 3.0,
                upper: 5.0
            }
        );
        // An integral value at the upper bound still splits the domain in two.
        let kids = br.branch_near_integral(&Node::root(), 0.0, &[5.0, 0.0], &lo, &up);
        assert_eq!(
            kids[1].changes[0],
            BoundChange {
                k: 0,
                lower: 5.0,
                upper: 5.0
            }
        );
        assert!(br
            .branch_near_integral(&Node::root(), 0.0, &[1.0, 0.0], &[1.0, 0.0], &[1.0, 0.0])
            .is_empty());
    }

    #[test]
    fn large_groups_split_in_two_halves_by_mass() {
        let mut m = Model::new();
        let z = m.add_binary_vector("z", 6).unwrap();
        m.add(z.expr().sum().eq_to(1.0)).unwrap();
        m.minimize(z[0] * 1.0);
        let mut p = m.compile().unwrap();
        p.groups = vec![OneHotGroup {
            vars: z.iter().map(|v| v.index()).collect(),
            step: None,
            obstacle: None,
            mode: None,
            rows: vec![Vec::new(); 6],
            ..Default::default()
        }];
        let br = branching_of(&p, BranchingRule::Auto);
        let (lo, up) = (vec![0.0; 6], vec![1.0; 6]);
        let x = [0.05, 0.05, 0.1, 0.2, 0.3, 0.3];
        let kids = br.branch(&Node::root(), 0.0, &x, &lo, &up, 1e-6, &[None], &x);
        // Half the mass (0.5) is reached at face 4: halves {0..4} and {5}.
        assert_eq!(kids.len(), 2);
        let zeros = |n: &Node| n.changes.iter().map(|c| c.k).collect::<Vec<_>>();
        assert_eq!(zeros(&kids[1]), vec![5]);
        assert_eq!(zeros(&kids[0]), vec![0, 1, 2, 3, 4]);
    }

    #[test]
    fn rounding_sets_one_face_per_group() {
        let br = branching_of(&grouped(true, 0), BranchingRule::Auto);
        let mut out = vec![0.0; 4];
        br.rounding(
            &[0.3, 0.3, 0.4, 0.0],
            &[0.0; 4],
            &[1.0; 4],
            &[None],
            &[0.3, 0.3, 0.4, 0.0],
            &mut out,
        );
        assert_eq!(out, vec![0.0, 0.0, 1.0, 0.0]);
    }

    /// Two points (steps 0 and 1) outside the box `[-1, 1]^2`, Big-M rows (M = 10) per face.
    fn two_step_disjunction() -> (ConeProgram, Vec<usize>) {
        let mut m = Model::new();
        let mut groups = Vec::new();
        let mut columns = Vec::new();
        for t in 0..2 {
            let p = m.add_vector(&format!("p{t}"), 2).unwrap();
            let z = m.add_binary_vector(&format!("z{t}"), 4).unwrap();
            let faces = [
                riskcone_dsl::AffExpr::from(p[0]),
                -p[0],
                riskcone_dsl::AffExpr::from(p[1]),
                -p[1],
            ];
            for (f, e) in faces.iter().enumerate() {
                let label = format!("t{t} f{f}");
                m.add_named(&label, e.geq(1.0 - 10.0 + 10.0 * z[f]))
                    .unwrap();
            }
            m.add(z.expr().sum().eq_to(1.0)).unwrap();
            columns.extend(p.iter().map(|v| v.index()));
            columns.extend(z.iter().map(|v| v.index()));
            groups.push((t, z));
        }
        m.minimize(riskcone_dsl::AffExpr::from(0.0));
        let mut p = m.compile().unwrap();
        p.groups = groups
            .iter()
            .map(|(t, z)| OneHotGroup {
                vars: z.iter().map(|v| v.index()).collect(),
                step: Some(*t),
                obstacle: None,
                mode: None,
                rows: (0..4)
                    .map(|f| {
                        let label = format!("t{t} f{f}");
                        (0..p.m())
                            .filter(|&r| p.statements[p.rows[r].statement].label == label)
                            .collect()
                    })
                    .collect(),
                ..Default::default()
            })
            .collect();
        (p, columns)
    }

    #[test]
    fn repairable_groups_are_found_and_branched_on_last() {
        let (p, cols) = two_step_disjunction();
        let br = branching_of(&p, BranchingRule::Auto);
        // Step 0: p = (2, 0) lies beyond face 0 (x >= 1); step 1: q = (0, 0) is inside.
        let values = [
            2.0, 0.0, 0.5, 0.5, 0.0, 0.0, // p0, z0
            0.0, 0.0, 0.25, 0.25, 0.25, 0.25, // p1, z1
        ];
        let mut x = vec![0.0; p.n];
        for (&c, &v) in cols.iter().zip(&values) {
            x[c] = v;
        }
        let xint: Vec<f64> = p.integers.iter().map(|&j| x[j]).collect();
        let (lo, up) = (vec![0.0; 8], vec![1.0; 8]);
        let mut repairs = vec![None; 2];
        let mut order = xint.clone();
        let repairable = br.classify(&x, &xint, &lo, &up, 1e-6, &mut repairs, &mut order);
        assert_eq!(repairs, vec![Some(0), None]);
        assert!(!repairable);
        // The unrepairable step-1 group is branched on although step 0 comes first.
        let kids = br.branch(&Node::root(), 0.0, &xint, &lo, &up, 1e-6, &repairs, &order);
        assert_eq!(kids.len(), 4);
        assert!(kids.iter().all(|n| n.changes.iter().all(|c| c.k >= 4)));
        // The rounding uses the repair for step 0.
        let mut out = vec![0.0; 8];
        br.rounding(&xint, &lo, &up, &repairs, &order, &mut out);
        assert_eq!(&out[..4], &[1.0, 0.0, 0.0, 0.0]);
        // With q = (0, -3) beyond face 3 (y <= -1), both groups are repairable.
        x[cols[7]] = -3.0;
        let mut order = xint.clone();
        assert!(br.classify(&x, &xint, &lo, &up, 1e-6, &mut repairs, &mut order));
        assert_eq!(repairs, vec![Some(0), Some(3)]);
    }

    #[test]
    fn faces_in_second_order_cones_are_repaired_and_ordered_by_slack() {
        // p outside the disc of radius 1 about (0, 0) by face 0 (x >= 1 + ||y|| / 4, a
        // second-order cone whose head carries the binary) or face 1 (x <= -1), M = 10.
        let mut m = Model::new();
        let p = m.add_vector("p", 2).unwrap();
        let z = m.add_binary_vector("z", 2).unwrap();
        let (x, y) = (AffExpr::from(p[0]), AffExpr::from(p[1]));
        m.add_named(
            "f0",
            norm2(vec![0.25 * y]).leq(x.clone() - 1.0 + 10.0 * (1.0 - z[0])),
        )
        .unwrap();
        m.add_named("f1", (x + 1.0).leq(10.0 * (1.0 - z[1])))
            .unwrap();
        m.add(z.expr().sum().eq_to(1.0)).unwrap();
        m.minimize(AffExpr::from(0.0));
        let mut prog = m.compile().unwrap();
        let rows = |label: &str| -> Vec<usize> {
            (0..prog.m())
                .filter(|&r| prog.statements[prog.rows[r].statement].label == label)
                .collect()
        };
        let group_rows = vec![rows("f0"), rows("f1")];
        prog.groups = vec![OneHotGroup {
            vars: z.iter().map(|v| v.index()).collect(),
            step: Some(0),
            obstacle: None,
            mode: None,
            rows: group_rows,
            ..Default::default()
        }];
        let br = branching_of(&prog, BranchingRule::Auto);
        let (lo, up) = (vec![0.0; 2], vec![1.0; 2]);
        let point = |px: f64, py: f64, z0: f64| {
            let mut v = vec![0.0; prog.n];
            v[p[0].index()] = px;
            v[p[1].index()] = py;
            v[z[0].index()] = z0;
            v[z[1].index()] = 1.0 - z0;
            v
        };
        let xint_of = |v: &[f64]| -> Vec<f64> { prog.integers.iter().map(|&j| v[j]).collect() };
        // (2, 2): face 0 holds with slack 2 - 1 - 0.5 = 0.5 (the cone), face 1 is violated by 3.
        let v = point(2.0, 2.0, 0.3);
        let xint = xint_of(&v);
        let mut repairs = vec![None];
        let mut order = xint.clone();
        assert!(br.classify(&v, &xint, &lo, &up, 1e-6, &mut repairs, &mut order));
        assert_eq!(repairs, vec![Some(0)]);
        let k0 = prog
            .integers
            .iter()
            .position(|&j| j == z[0].index())
            .unwrap();
        let k1 = 1 - k0;
        // Slacks are relative to max(1, |b|), here b = 9 for both rows (1 - 10 moved over).
        assert!((9.0 * order[k0] - 0.5).abs() < 1e-12, "{order:?}");
        assert!((9.0 * order[k1] + 3.0).abs() < 1e-12, "{order:?}");
        // (1.2, 4): the cone is violated (1.2 - 1 - 1 = -0.8), face 1 by 2.2: no repair, and
        // face 0 (least violated) is the preferred child, returned last, although z0 = 0.3.
        let v = point(1.2, 4.0, 0.3);
        let xint = xint_of(&v);
        let mut order = xint.clone();
        assert!(!br.classify(&v, &xint, &lo, &up, 1e-6, &mut repairs, &mut order));
        assert_eq!(repairs, vec![None]);
        let kids = br.branch(&Node::root(), 0.0, &xint, &lo, &up, 1e-6, &repairs, &order);
        let preferred = kids.last().unwrap();
        assert!(preferred
            .changes
            .iter()
            .any(|c| c.k as usize == k0 && c.lower == 1.0));
    }

    #[test]
    fn hull_faces_are_read_at_the_aggregate_point() {
        // x in [-5, 5] outside (-1, 2) as the convex hull: face 0 is x <= -1 with the
        // constant entry of its normal uncertain (standard deviation 0.1), face 1 is x >= 2.
        // Face 0 read at the aggregate x with z_0 = 1 is -(x + 1) >= Gamma * 0.1 (Gamma the
        // 95 % normal quantile, 1.6448536269514722 from the table), face 1 is x - 2 >= 0.
        use nalgebra::{dmatrix, dvector};
        use riskcone_dsl::risk::{
            AvoidEvent, AvoidSpec, FaceDelta, PolytopeMode, UncertainPolytope,
        };
        use riskcone_dsl::uncertainty::Gaussian;
        use riskcone_dsl::{CompileOptions, VecExpr};
        let mut m = Model::new();
        m.set_compile_options(CompileOptions {
            presolve: false,
            disjunction: Disjunction::Hull,
        });
        let x = m.add_bounded("x", -5.0, 5.0).unwrap();
        let spread = dmatrix![0.0, 0.0; 0.0, 0.01];
        let known = dmatrix![0.0, 0.0; 0.0, 0.0];
        let face = |mu, cov| FaceDelta::Known(Gaussian::new(mu, cov).unwrap());
        let event = AvoidEvent {
            obstacle: 0,
            step: 1,
            q: VecExpr::from(vec![x.into(), 1.0.into()]),
            polytope: UncertainPolytope {
                modes: vec![PolytopeMode {
                    weight: 1.0,
                    faces: vec![
                        face(dvector![1.0, 1.0], spread),
                        face(dvector![-1.0, 2.0], known),
                    ],
                }],
            },
        };
        m.add_avoid("slab", vec![event], AvoidSpec::chance(0.05))
            .unwrap();
        m.minimize(AffExpr::from(x));
        let prog = m.compile().unwrap();
        assert_eq!(prog.groups.len(), 1);
        let g = &prog.groups[0];
        assert_eq!(g.disjunction, Disjunction::Hull);
        assert_eq!(g.copies.len(), 2);
        let br = branching_of(&prog, BranchingRule::Auto);
        assert_eq!(br.groups.len(), 1);
        assert!(br.groups[0].faces.is_some());
        // A point of the relaxation: x = -3 split unevenly, z = (0.9, 0.1), p_0 = -3.4,
        // p_1 = 0.4 (p_0 / z_0 = -3.8 and p_1 / z_1 = 4 lie in the box and satisfy their
        // faces). Read at the aggregate x = -3, face 0 holds with slack 2 - 0.1 Gamma and
        // face 1 is short by 5.
        let point = |p0: f64, p1: f64, z0: f64| {
            let mut v = vec![0.0; prog.n];
            v[x.index()] = p0 + p1;
            v[g.copies[0][0]] = p0;
            v[g.copies[1][0]] = p1;
            v[g.vars[0]] = z0;
            v[g.vars[1]] = 1.0 - z0;
            v
        };
        let mut v = point(-3.4, 0.4, 0.9);
        let xint: Vec<f64> = prog.integers.iter().map(|&j| v[j]).collect();
        let k_of = |f: usize| prog.integers.iter().position(|&j| j == g.vars[f]).unwrap();
        let (lo, up) = (vec![0.0; 2], vec![1.0; 2]);
        let mut repairs = vec![None];
        let mut order = xint.clone();
        assert!(br.classify(&v, &xint, &lo, &up, 1e-6, &mut repairs, &mut order));
        assert_eq!(repairs, vec![Some(0)]);
        let gamma = 1.6448536269514722;
        assert!(
            (order[k_of(0)] - (2.0 - 0.1 * gamma)).abs() < 1e-9,
            "{order:?}"
        );
        assert!((order[k_of(1)] + 5.0).abs() < 1e-9, "{order:?}");
        // The repaired point moves all of x into face 0's copy.
        br.move_hull_copies(&repairs, &mut v);
        assert_eq!((v[g.copies[0][0]], v[g.copies[1][0]]), (-3.4 + 0.4, 0.0));
        assert_eq!(v[x.index()], -3.4 + 0.4);
        // x = -0.5 (inside the slab) from p_0 = -1.5, p_1 = 1, z = (0.5, 0.5), again a point
        // of the relaxation: neither face holds at x, so there is no repair, and nothing
        // moves.
        let mut v = point(-1.5, 1.0, 0.5);
        let xint: Vec<f64> = prog.integers.iter().map(|&j| v[j]).collect();
        let mut order = xint.clone();
        assert!(!br.classify(&v, &xint, &lo, &up, 1e-6, &mut repairs, &mut order));
        assert_eq!(repairs, vec![None]);
        assert!(
            (order[k_of(0)] - (-0.5 - 0.1 * gamma)).abs() < 1e-9,
            "{order:?}"
        );
        assert!((order[k_of(1)] + 2.5).abs() < 1e-9, "{order:?}");
        let before = v.clone();
        br.move_hull_copies(&repairs, &mut v);
        assert_eq!(v, before);
        // Every integer is in a group that can be repaired face by face.
        assert!(br.all_in_repairable_groups());
    }
}
