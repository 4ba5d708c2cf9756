//! Pass `hull`: the avoidance groups [`super::presolve`] gave to the convex hull become its
//! extended formulation (Balas 1979; Ceria and Soares 1999, the perspective form).
//!
//! # The formulation
//!
//! Write `q(x) = Q x + q0` with the entries split in two: the non-constant ones, `p(x)` (affine
//! in `x`), and the constant ones `c`. Every face row riskcone writes (Lemma 1, Theorem 1's
//! robust rows, CVaR, the n-dimensional bound, deterministic scenario faces) is
//! `g_f(q) = mu_f^T q + c_f ||L_f^T q|| (+ c_nd,f ||q||) <= 0` with `g_f` convex and positively
//! homogeneous: `g_f(lambda q) = lambda g_f(q)` for `lambda >= 0`. With `[l, u]` the proven box of
//! `p` ([`super::prove_bounds`]) and the kept faces `F` of the group:
//!
//! ```text
//! p(x) = sum_f p_f                                   (one copy p_f of p per face)
//! g_f(q_f) <= 0,  q_f = [p_f; c z_f]                 (the face row on its copy)
//! l z_f <= p_f <= u z_f                              (the box, scaled)
//! sum_f z_f = 1,  z_f in {0, 1}
//! ```
//!
//! # Why it is exact
//!
//! Let `S_f = { p in [l, u] : g_f([p; c]) <= 0 }`, a compact convex set, and `S = U_f S_f` the
//! points of the box that avoid the obstacle by some face. Every feasible `x` of the model has
//! `p(x)` in the box (the box is proven over the convex part, which contains the feasible set),
//! so restricting the disjunction to the box changes nothing.
//!
//! *Binary `z`.* If `z_f = 1` then the others are 0, and for `h != f` the box rows give
//! `0 <= p_h <= 0`, so `p(x) = p_f`, and `g_f([p_f; c]) <= 0` with `p_f` in `[l, u]`: `p(x)` is
//! in `S_f`. Conversely `p(x)` in `S_f` is reached with `p_f = p(x)` and the other copies 0
//! (`g_h(0) = 0` by homogeneity). So the projection onto `x` is exactly the disjunction.
//!
//! *Relaxed `z` in [0, 1].* For `z_f = lambda_f > 0`, the rows on copy `f` say
//! `g_f(q_f) = lambda_f g_f([p_f / lambda_f; c]) <= 0` and `p_f / lambda_f` in `[l, u]`, i.e.
//! `p_f` in `lambda_f S_f`; for `lambda_f = 0` the box forces `p_f = 0`. So the relaxation
//! projects to `{ sum_f lambda_f s_f : s_f in S_f, lambda >= 0, sum lambda = 1 }`, the convex
//! hull of `S` (the perspective of a compact convex set is closed at `lambda = 0` exactly
//! because of the box). No formulation over `p` has a tighter relaxation; Big-M's contains it.
//!
//! # An unbounded box
//!
//! Without the box, `lambda_f = 0` would leave `p_f` free in the recession cone
//! `{ d : g_f([d; 0]) <= 0 }` and the binary formulation would no longer be exact (a half-plane
//! face lets `p_f` run off and carry `p(x)` anywhere). So the hull is written only for groups
//! whose every non-constant entry of `q` has a finite proven bound; [`super::presolve`] gives
//! any other group to Big-M (and Big-M then needs a user M or an error says which row lacks
//! one). The program's [`OneHotGroup::disjunction`](crate::OneHotGroup::disjunction) records
//! what each group got.
//!
//! # Size
//!
//! Per group with `|F|` faces and `d` non-constant entries of `q`: `|F|` binaries and `|F| d`
//! copies; rows: `|F|` face cones, `2 |F| d` box rows, `d` sums and the one-hot row. Groups
//! presolve settled (one face, or one that always holds) are written as in Big-M: no binary.

use super::big_m::{binary_name, emit_groups, face_name, face_tags, finish_group, group_data};
use super::presolve::GroupPlan;
use super::risk_rows::risk_cone;
use super::{BlockCone, GroupOutcome, Inverse, Pass, Work};
use crate::error::ModelError;
use crate::expr::{AffExpr, VecExpr};
use crate::options::Disjunction;
use crate::program::{RowKind, RowTags};
use crate::risk::reformulation::ModeCone;
use crate::var::VarKind;

/// See the module documentation.
pub struct HullRows;

/// The hull of one group over its kept faces.
fn write_hull(
    work: &mut Work<'_>,
    g: &GroupPlan,
    cones: &[ModeCone],
    kept: &[usize],
) -> Result<GroupOutcome, ModelError> {
    let (label, event, _) = group_data(work, g)?;
    let qbox = work
        .facts
        .bounds
        .as_ref()
        .and_then(|b| b.of(g.statement, g.event))
        .cloned()
        .ok_or_else(|| super::big_m::chain_error("hull"))?;
    let free: Vec<usize> = (0..event.q.len()).filter(|&i| !qbox.constant[i]).collect();
    let mut vars = Vec::with_capacity(kept.len());
    let mut copies: Vec<Vec<AffExpr>> = Vec::with_capacity(kept.len());
    let mut copy_columns: Vec<Vec<usize>> = Vec::with_capacity(kept.len());
    let mut blocks: Vec<Vec<usize>> = Vec::with_capacity(kept.len());
    for &f in kept {
        let z = work
            .lowering
            .add_var(binary_name(g, f), VarKind::Binary, 0.0, 1.0);
        let copy_vars: Vec<crate::Var> = free
            .iter()
            .map(|&i| {
                work.lowering.add_var(
                    format!(
                        "p[s{},j{},k{},t{},f{f}][{i}]",
                        g.statement, g.obstacle, g.mode, g.step
                    ),
                    VarKind::Continuous,
                    f64::NEG_INFINITY,
                    f64::INFINITY,
                )
            })
            .collect();
        copy_columns.push(copy_vars.iter().map(|v| v.index()).collect());
        let copy: Vec<AffExpr> = copy_vars.into_iter().map(AffExpr::from).collect();
        // q_f: the copy at the non-constant entries, c z_f at the constant ones.
        let mut next = copy.iter();
        let q_f = VecExpr::from(
            (0..event.q.len())
                .map(|i| {
                    if qbox.constant[i] {
                        z * qbox.lo[i]
                    } else {
                        next.next().cloned().unwrap_or_default()
                    }
                })
                .collect::<Vec<AffExpr>>(),
        );
        let name = || format!("{} (hull copy)", face_name(label, g, f));
        let tags = RowTags {
            face: Some(f),
            ..face_tags(g, Some(f))
        };
        blocks.push(risk_cone(
            work,
            &cones[f],
            &q_f,
            AffExpr::zero(),
            g.statement,
            tags,
            &name,
        )?);
        // l z_f <= p_f <= u z_f.
        let mut rows = Vec::with_capacity(2 * free.len());
        for (c, &i) in copy.iter().zip(&free) {
            rows.push(c - z * qbox.lo[i]);
            rows.push(z * qbox.hi[i] - c);
        }
        work.lowering.push_numbered(
            BlockCone::Nonnegative,
            rows,
            g.statement,
            RowTags {
                role: Some("hull box: l z_f <= p_f <= u z_f".into()),
                kind: RowKind::HullBox,
                ..face_tags(g, Some(f))
            },
        );
        vars.push(z);
        copies.push(copy);
    }
    // p(x) = sum_f p_f, one row per non-constant entry.
    let sums: Vec<AffExpr> = free
        .iter()
        .enumerate()
        .map(|(r, &i)| {
            let mut s = event.q[i].clone();
            for copy in &copies {
                s -= copy[r].clone();
            }
            s
        })
        .collect();
    work.lowering.push_numbered(
        BlockCone::Zero,
        sums,
        g.statement,
        RowTags {
            role: Some("hull: p = sum_f p_f".into()),
            kind: RowKind::HullSum,
            ..face_tags(g, None)
        },
    );
    Ok(finish_group(
        work,
        g,
        &vars,
        kept,
        blocks,
        Disjunction::Hull,
        copy_columns,
    ))
}

impl Pass for HullRows {
    fn name(&self) -> &'static str {
        "hull"
    }

    fn accepts(&self, work: &Work<'_>) -> bool {
        work.facts.presolve.is_some() && work.facts.cones.is_some() && work.facts.bounds.is_some()
    }

    fn apply(&self, work: &mut Work<'_>) -> Result<Inverse, ModelError> {
        emit_groups(work, Disjunction::Hull, "hull", write_hull)
    }
}

#[cfg(test)]
mod tests {
    use crate::compile::snapshot::pass_rows;
    use crate::risk::{AvoidEvent, AvoidSpec, FaceDelta, PolytopeMode, UncertainPolytope};
    use crate::uncertainty::Gaussian;
    use crate::{CompileOptions, Disjunction, Model, VecExpr};
    use nalgebra::{dmatrix, dvector};

    #[test]
    fn one_dimensional_slab_rows() {
        // x in [-5, 5] outside (-1, 2): faces x <= -1 (delta = (1, 1)) and x >= 2
        // (delta = (-1, 2)), deterministic. Copies p_0, p_1 of x; rows
        // p_0 + z_0 <= 0 (face 0 on (p_0, z_0)), -p_1 + 2 z_1 <= 0, -5 z_f <= p_f <= 5 z_f,
        // x = p_0 + p_1, z_0 + z_1 = 1. (A zero covariance factors to one zero column.)
        let mut m = Model::new();
        m.set_compile_options(CompileOptions {
            presolve: false,
            disjunction: Disjunction::Hull,
        });
        let x = m.add_bounded("x", -5.0, 5.0).unwrap();
        let zero = dmatrix![0.0, 0.0; 0.0, 0.0];
        let face = |mu| FaceDelta::Known(Gaussian::new(mu, zero.clone()).unwrap());
        let event = AvoidEvent {
            obstacle: 0,
            step: 1,
            q: VecExpr::from(vec![x.into(), 1.0.into()]),
            polytope: UncertainPolytope {
                modes: vec![PolytopeMode {
                    weight: 1.0,
                    faces: vec![face(dvector![1.0, 1.0]), face(dvector![-1.0, 2.0])],
                }],
            },
        };
        m.add_avoid("slab", vec![event], AvoidSpec::chance(0.05))
            .unwrap();
        assert_eq!(
            pass_rows(&m, "hull").unwrap(),
            "\
column z[s0,j0,k0,t1,f0] Binary [0, 1]
column p[s0,j0,k0,t1,f0][0] Continuous [-inf, inf]
column z[s0,j0,k0,t1,f1] Binary [0, 1]
column p[s0,j0,k0,t1,f1][0] Continuous [-inf, inf]
soc 'slab' #0..1 [event 0, obstacle 0, mode 0, step 1, face 0, RiskCone, risk cone, Gamma = \
1.644853627, c = 1.644853627]: -z[s0,j0,k0,t1,f0] - p[s0,j0,k0,t1,f0][0] >= ||(0)||
nonnegative 'slab' #2 [event 0, obstacle 0, mode 0, step 1, face 0, HullBox, hull box: l z_f <= \
p_f <= u z_f]: 5 z[s0,j0,k0,t1,f0] + p[s0,j0,k0,t1,f0][0]
nonnegative 'slab' #3 [event 0, obstacle 0, mode 0, step 1, face 0, HullBox, hull box: l z_f <= \
p_f <= u z_f]: 5 z[s0,j0,k0,t1,f0] - p[s0,j0,k0,t1,f0][0]
soc 'slab' #4..5 [event 0, obstacle 0, mode 0, step 1, face 1, RiskCone, risk cone, Gamma = \
1.644853627, c = 1.644853627]: -2 z[s0,j0,k0,t1,f1] + p[s0,j0,k0,t1,f1][0] >= \
||(0)||
nonnegative 'slab' #6 [event 0, obstacle 0, mode 0, step 1, face 1, HullBox, hull box: l z_f <= \
p_f <= u z_f]: 5 z[s0,j0,k0,t1,f1] + p[s0,j0,k0,t1,f1][0]
nonnegative 'slab' #7 [event 0, obstacle 0, mode 0, step 1, face 1, HullBox, hull box: l z_f <= \
p_f <= u z_f]: 5 z[s0,j0,k0,t1,f1] - p[s0,j0,k0,t1,f1][0]
zero 'slab' #8 [event 0, obstacle 0, mode 0, step 1, HullSum, hull: p = sum_f p_f]: x - \
p[s0,j0,k0,t1,f0][0] - p[s0,j0,k0,t1,f1][0]
zero 'slab' #9 [event 0, obstacle 0, mode 0, step 1, OneHot, one-hot: sum_i z_i = 1]: \
-z[s0,j0,k0,t1,f0] - z[s0,j0,k0,t1,f1] + 1
group Hull statement 0 event 0 (obstacle 0, step 1) mode 0: z[s0,j0,k0,t1,f0] (face 0), \
z[s0,j0,k0,t1,f1] (face 1); 2 switched blocks
"
        );
        // The group says which rows are each face's cone and which columns its copy, so that
        // branch and bound can read a face at the aggregate point.
        let p = m.compile().unwrap();
        let g = &p.groups[0];
        let name = |j: usize| p.variables[j].name.as_str();
        let copies: Vec<Vec<&str>> = g
            .copies
            .iter()
            .map(|c| c.iter().map(|&j| name(j)).collect())
            .collect();
        assert_eq!(
            copies,
            vec![vec!["p[s0,j0,k0,t1,f0][0]"], vec!["p[s0,j0,k0,t1,f1][0]"]]
        );
        for (f, rows) in g.rows.iter().enumerate() {
            assert_eq!(rows.len(), 2, "face {f}: a cone of dimension 2");
            for &r in rows {
                assert_eq!(p.rows[r].tags.kind, crate::program::RowKind::RiskCone);
                assert_eq!(p.rows[r].tags.face, Some(f));
            }
        }
    }
}
