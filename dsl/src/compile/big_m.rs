//! Pass `big_m`: avoidance events become Big-M disjunctions (SPEC.md section 3).
//!
//! For event `e` (obstacle `j`, step `t`), mode `k` and face `i`, a binary `z_ijkt` enforces
//! the face when it is 1:
//!
//! ```text
//! mu^T q + c ||L^T q|| <= M_ijkt (1 - z_ijkt),       sum_i z_ijkt = 1
//! ```
//!
//! (the paper prints `<= M z`, which would relax all faces but one; SPEC.md fixes it). Each
//! mode chooses its own face.
//!
//! `M` per row: the user's, or derived from an interval box on `q(x_t)` that the
//! [`BoundOracle`] proves: the cone function is convex, so its maximum over the box is at a
//! vertex, and that maximum is a valid `M`. The source is kept in the row's provenance.
//!
//! Presolve (on by default, [`CompileOptions`](crate::CompileOptions)): a face whose linear
//! part is positive over the whole box can never be enforced and is dropped; a group with a
//! face that holds over the whole box needs no rows at all; a group left with one face
//! enforces it without a binary. None of this changes the feasible set.

use super::lower_risk::cone_blocks;
use super::reachability::BoundOracle;
use super::{BlockCone, Lowering, Pass, PendingGroup, RowBlock};
use crate::error::ModelError;
use crate::expr::{AffExpr, VecExpr};
use crate::model::{Model, StatementBody};
use crate::program::{BigMSource, RowTags};
use crate::risk::reformulation::ModeCone;
use crate::risk::statement::{BigM, RiskStatement};
use crate::var::VarKind;
use nalgebra::DVector;

/// Most non-constant entries of `q` for which the box's vertices are enumerated.
const MAX_VERTEX_DIM: usize = 12;

/// See the module documentation.
pub struct BigMPass<'a> {
    /// Proves the box on `q(x_t)`.
    pub oracle: &'a dyn BoundOracle,
}

/// A box on `q`: per entry `[lo, hi]`.
struct QBox {
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl QBox {
    fn of(q: &VecExpr, oracle: &dyn BoundOracle) -> QBox {
        let (mut lo, mut hi) = (Vec::with_capacity(q.len()), Vec::with_capacity(q.len()));
        for e in q.iter() {
            let (l, h) = if e.is_constant() {
                (e.constant(), e.constant())
            } else {
                oracle.bounds(e)
            };
            lo.push(l);
            hi.push(h);
        }
        QBox { lo, hi }
    }

    fn is_finite(&self) -> bool {
        self.lo.iter().chain(&self.hi).all(|v| v.is_finite())
    }

    /// Maximum of the convex cone function over the box (at a vertex), and a lower bound of it
    /// (the minimum of its linear part, also at a vertex).
    fn range(&self, cone: &ModeCone) -> Option<(f64, f64)> {
        if !self.is_finite() {
            return None;
        }
        let free: Vec<usize> = (0..self.lo.len())
            .filter(|&i| self.lo[i] < self.hi[i])
            .collect();
        if free.len() > MAX_VERTEX_DIM {
            return None;
        }
        let mut q = DVector::from_vec(self.lo.clone());
        let (mut max, mut min_lin) = (f64::NEG_INFINITY, f64::INFINITY);
        for mask in 0u32..(1u32 << free.len()) {
            for (b, &i) in free.iter().enumerate() {
                q[i] = if mask & (1 << b) != 0 {
                    self.hi[i]
                } else {
                    self.lo[i]
                };
            }
            max = max.max(cone.value(&q));
            min_lin = min_lin.min(cone.mu.dot(&q));
        }
        Some((min_lin, max))
    }
}

impl Pass for BigMPass<'_> {
    fn name(&self) -> &'static str {
        "big_m"
    }

    fn apply(&self, model: &Model, work: &mut Lowering) -> Result<(), ModelError> {
        let presolve = model.options.presolve;
        for (id, st) in model.statements.iter().enumerate() {
            let StatementBody::Risk(r) = &st.body else {
                continue;
            };
            let RiskStatement::Avoid {
                events,
                eps,
                kind,
                moments,
                big_m,
            } = &**r
            else {
                continue;
            };
            let mut index = 0;
            for (e, event) in events.iter().enumerate() {
                let qbox = QBox::of(&event.q, self.oracle);
                for (k, mode) in event.polytope.modes.iter().enumerate() {
                    let (j, t) = (event.obstacle, event.step);
                    let name = |i: usize| {
                        format!("'{}' obstacle {j}, mode {k}, step {t}, face {i}", st.label)
                    };
                    let mut cones = Vec::with_capacity(mode.faces.len());
                    let mut ranges = Vec::with_capacity(mode.faces.len());
                    for (i, face) in mode.faces.iter().enumerate() {
                        let (g, n) = face.moments();
                        let cone = ModeCone::new(&name(i), &g, n, *kind, eps[e][k], moments)?;
                        ranges.push(qbox.range(&cone));
                        cones.push(cone);
                    }
                    let mut kept: Vec<usize> = (0..cones.len()).collect();
                    if presolve {
                        // A face that holds over the whole box: the group is always satisfied.
                        if ranges
                            .iter()
                            .any(|r| matches!(r, Some((_, hi)) if *hi <= 0.0))
                        {
                            continue;
                        }
                        let possible: Vec<usize> = kept
                            .iter()
                            .copied()
                            .filter(|&i| !matches!(ranges[i], Some((lo, _)) if lo > 0.0))
                            .collect();
                        if !possible.is_empty() {
                            kept = possible;
                        }
                    }
                    let tags = |i: usize| RowTags {
                        obstacle: Some(j),
                        mode: Some(k),
                        step: Some(t),
                        face: Some(i),
                        ..RowTags::default()
                    };
                    if kept.len() == 1 {
                        let i = kept[0];
                        cone_blocks(
                            work,
                            &cones[i],
                            &event.q,
                            AffExpr::zero(),
                            id,
                            &mut index,
                            tags(i),
                            &name(i),
                        )?;
                        continue;
                    }
                    let mut vars = Vec::with_capacity(kept.len());
                    let mut blocks = Vec::with_capacity(kept.len());
                    let mut one_hot = AffExpr::constant_expr(-1.0);
                    for &i in &kept {
                        let m = choose_m(*big_m, ranges[i], &name(i))?;
                        let z = work.add_var(
                            format!("z[s{id},j{j},k{k},t{t},f{i}]"),
                            VarKind::Binary,
                            0.0,
                            1.0,
                        );
                        one_hot += AffExpr::from(z);
                        let rhs = AffExpr::constant_expr(m.0) - z * m.0;
                        let mut tg = tags(i);
                        tg.big_m = Some(m);
                        blocks.push(cone_blocks(
                            work,
                            &cones[i],
                            &event.q,
                            rhs,
                            id,
                            &mut index,
                            tg,
                            &name(i),
                        )?);
                        vars.push(z.index());
                    }
                    work.push_block(RowBlock {
                        cone: BlockCone::Zero,
                        entries: vec![-one_hot],
                        statement: id,
                        first_index: index,
                        tags: RowTags {
                            role: Some("one-hot: sum_i z_i = 1".into()),
                            face: None,
                            ..tags(0)
                        },
                    });
                    index += 1;
                    work.groups.push(PendingGroup {
                        vars,
                        step: Some(t),
                        obstacle: Some(j),
                        mode: Some(k),
                        blocks,
                    });
                }
            }
        }
        Ok(())
    }
}

/// The M of one row from the user's choice and the derived range.
fn choose_m(
    big_m: BigM,
    range: Option<(f64, f64)>,
    row: &str,
) -> Result<(f64, BigMSource), ModelError> {
    // A hair above the vertex maximum so that round-off in the solver cannot cut it off.
    let derived = range.map(|(_, hi)| hi.max(0.0) + 1e-6 * (1.0 + hi.abs()));
    match (big_m, derived) {
        (BigM::User(m), _) => Ok((m, BigMSource::User)),
        (BigM::Derived, Some(d)) => Ok((d, BigMSource::Derived)),
        (BigM::Derived, None) => Err(ModelError::NoBigM {
            row: row.into(),
            why: "no finite bound on q(x_t) could be proven from the variable bounds and the \
                  linear constraints"
                .into(),
        }),
        (BigM::Tightest(m), Some(d)) if d < m => Ok((d, BigMSource::DerivedTighterThanUser)),
        (BigM::Tightest(m), _) => Ok((m, BigMSource::User)),
    }
}
