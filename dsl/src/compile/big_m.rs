//! Pass `big_m`: the avoidance groups [`super::presolve`] gave to Big-M become Big-M
//! disjunctions (SPEC.md section 3).
//!
//! For event `e` (obstacle `j`, step `t`), mode `k` and kept face `i`, a binary `z_ijkt`
//! enforces the face when it is 1:
//!
//! ```text
//! mu^T q + c ||L^T q|| <= M_ijkt (1 - z_ijkt),       sum_i z_ijkt = 1
//! ```
//!
//! (the paper prints `<= M z`, which would relax all faces but one; SPEC.md fixes it). Each
//! mode chooses its own face.
//!
//! `M` per row: the user's, or the maximum of the face's cone function over the proven box
//! (presolve's range; valid because the function is convex and every feasible `q` lies in the
//! box), a hair above it; [`BigM::Tightest`] takes the smaller. The source is kept in the row's
//! provenance. A row with neither is an error that says how to give one.
//!
//! Groups presolve settled (a face that always holds, a single possible face) are written here
//! too when they are Big-M groups: no rows, or the face's row without a binary.

use super::presolve::{GroupPlan, Outcome};
use super::risk_rows::risk_cone;
use super::{BlockCone, FaceSource, GroupOutcome, Inverse, Pass, PendingGroup, Work};
use crate::error::ModelError;
use crate::expr::AffExpr;
use crate::model::StatementBody;
use crate::options::Disjunction;
use crate::program::{BigMSource, RowKind, RowTags};
use crate::risk::reformulation::ModeCone;
use crate::risk::statement::{AvoidEvent, AvoidSpec, BigM, RiskStatement};
use crate::var::VarKind;

/// See the module documentation.
pub struct BigMRows;

/// The provenance of a face's rows.
pub(crate) fn face_tags(g: &GroupPlan, face: Option<usize>) -> RowTags {
    RowTags {
        obstacle: Some(g.obstacle),
        mode: Some(g.mode),
        step: Some(g.step),
        face,
        event: Some(g.event),
        ..RowTags::default()
    }
}

/// The name of a face's rows, for errors and auxiliary columns.
pub(crate) fn face_name(label: &str, g: &GroupPlan, i: usize) -> String {
    format!(
        "'{label}' obstacle {}, mode {}, step {}, face {i}",
        g.obstacle, g.mode, g.step
    )
}

/// The name of a face's binary.
pub(crate) fn binary_name(g: &GroupPlan, i: usize) -> String {
    format!(
        "z[s{},j{},k{},t{},f{i}]",
        g.statement, g.obstacle, g.mode, g.step
    )
}

/// The one-hot row `sum_i z_i = 1` of a group.
pub(crate) fn one_hot(work: &mut Work<'_>, g: &GroupPlan, z: &[crate::Var]) {
    let mut sum = AffExpr::constant_expr(-1.0);
    for &v in z {
        sum += AffExpr::from(v);
    }
    work.lowering.push_numbered(
        BlockCone::Zero,
        vec![-sum],
        g.statement,
        RowTags {
            role: Some("one-hot: sum_i z_i = 1".into()),
            kind: RowKind::OneHot,
            ..face_tags(g, None)
        },
    );
}

/// Close the group of binaries `z` (face `kept[i]` for `z[i]`), for both formulations: its
/// one-hot row, and the group recorded with the event, mode and faces it stands for, so that
/// solutions map back through it.
pub(crate) fn finish_group(
    work: &mut Work<'_>,
    g: &GroupPlan,
    z: &[crate::Var],
    kept: &[usize],
    blocks: Vec<Vec<usize>>,
    disjunction: Disjunction,
    copies: Vec<Vec<usize>>,
) -> GroupOutcome {
    one_hot(work, g, z);
    work.lowering.groups.push(PendingGroup {
        vars: z.iter().map(|v| v.index()).collect(),
        faces: kept.to_vec(),
        statement: g.statement,
        event: g.event,
        step: g.step,
        obstacle: g.obstacle,
        mode: g.mode,
        blocks,
        disjunction,
        copies,
    });
    GroupOutcome {
        statement: g.statement,
        event: g.event,
        mode: g.mode,
        face: FaceSource::Binaries(z.iter().zip(kept).map(|(v, &f)| (v.index(), f)).collect()),
    }
}

/// The statement's events and spec, and the group's cones.
pub(crate) fn group_data<'m>(
    work: &Work<'m>,
    g: &GroupPlan,
) -> Result<(&'m str, &'m AvoidEvent, &'m AvoidSpec), ModelError> {
    let st = &work.model.statements[g.statement];
    match &st.body {
        StatementBody::Risk(r) => match &**r {
            RiskStatement::Avoid { events, spec } => Ok((&st.label, &events[g.event], spec)),
            RiskStatement::Single { .. } => Err(chain_error("big_m")),
        },
        _ => Err(chain_error("big_m")),
    }
}

pub(crate) fn chain_error(pass: &str) -> ModelError {
    ModelError::InvalidRisk {
        what: format!("compiler pass '{pass}'"),
        why: "presolve and the cones must come first".into(),
    }
}

/// Write a group presolve settled (no rows, or its one face without a binary); returns its
/// outcome, or `None` when it is a disjunction.
pub(crate) fn settled(
    work: &mut Work<'_>,
    g: &GroupPlan,
    cones: &[ModeCone],
) -> Result<Option<GroupOutcome>, ModelError> {
    let face = match g.outcome {
        Outcome::Holds(f) => FaceSource::Holds(f),
        Outcome::Only(f) => {
            let (label, event, _) = group_data(work, g)?;
            let name = || face_name(label, g, f);
            risk_cone(
                work,
                &cones[f],
                &event.q,
                AffExpr::zero(),
                g.statement,
                face_tags(g, Some(f)),
                &name,
            )?;
            FaceSource::Only(f)
        }
        Outcome::Faces(_) => return Ok(None),
    };
    Ok(Some(GroupOutcome {
        statement: g.statement,
        event: g.event,
        mode: g.mode,
        face,
    }))
}

/// Emit the groups of `disjunction` with `write` for the disjunctions; shared by the Big-M and
/// hull passes.
pub(crate) fn emit_groups(
    work: &mut Work<'_>,
    disjunction: Disjunction,
    pass: &str,
    mut write: impl FnMut(
        &mut Work<'_>,
        &GroupPlan,
        &[ModeCone],
        &[usize],
    ) -> Result<GroupOutcome, ModelError>,
) -> Result<Inverse, ModelError> {
    let start = work.lowering.vars.len();
    let (Some(plans), Some(cones)) = (work.facts.presolve.take(), work.facts.cones.take()) else {
        return Err(chain_error(pass));
    };
    let mut outcomes = Vec::new();
    let result = (|| {
        for g in plans.groups.iter().filter(|g| g.disjunction == disjunction) {
            let faces = cones
                .faces(g.statement, g.event, g.mode)
                .ok_or_else(|| chain_error(pass))?;
            let outcome = match settled(work, g, faces)? {
                Some(o) => o,
                None => {
                    let Outcome::Faces(kept) = &g.outcome else {
                        return Err(chain_error(pass));
                    };
                    write(work, g, faces, kept)?
                }
            };
            outcomes.push(outcome);
        }
        Ok(())
    })();
    work.facts.presolve = Some(plans);
    work.facts.cones = Some(cones);
    result?;
    Ok(Inverse {
        columns: start..work.lowering.vars.len(),
        groups: outcomes,
    })
}

/// The Big-M disjunction of one group over its kept faces.
fn write_big_m(
    work: &mut Work<'_>,
    g: &GroupPlan,
    cones: &[ModeCone],
    kept: &[usize],
) -> Result<GroupOutcome, ModelError> {
    let (label, event, spec) = group_data(work, g)?;
    let mut vars = Vec::with_capacity(kept.len());
    let mut blocks = Vec::with_capacity(kept.len());
    for &i in kept {
        let m = choose_m(
            spec.big_m,
            g.ranges[i],
            || face_name(label, g, i),
            || unbounded_vars(work, g, &event.q),
        )?;
        let z = work
            .lowering
            .add_var(binary_name(g, i), VarKind::Binary, 0.0, 1.0);
        let rhs = AffExpr::constant_expr(m.0) - z * m.0;
        let mut tags = face_tags(g, Some(i));
        tags.big_m = Some(m);
        let name = || face_name(label, g, i);
        blocks.push(risk_cone(
            work,
            &cones[i],
            &event.q,
            rhs,
            g.statement,
            tags,
            &name,
        )?);
        vars.push(z);
    }
    Ok(finish_group(
        work,
        g,
        &vars,
        kept,
        blocks,
        Disjunction::BigM,
        Vec::new(),
    ))
}

impl Pass for BigMRows {
    fn name(&self) -> &'static str {
        "big_m"
    }

    fn accepts(&self, work: &Work<'_>) -> bool {
        work.facts.presolve.is_some() && work.facts.cones.is_some()
    }

    fn apply(&self, work: &mut Work<'_>) -> Result<Inverse, ModelError> {
        emit_groups(work, Disjunction::BigM, "big_m", write_big_m)
    }
}

/// The names of the variables in the entries of `q` without a proven bound (each once, in
/// order), for [`ModelError::NoBigM`]; every variable of `q` when no box was proven.
fn unbounded_vars(work: &Work<'_>, g: &GroupPlan, q: &crate::VecExpr) -> Vec<String> {
    let qbox = work
        .facts
        .bounds
        .as_ref()
        .and_then(|b| b.of(g.statement, g.event));
    let mut names: Vec<String> = Vec::new();
    for (i, e) in q.iter().enumerate() {
        let bounded = qbox.is_some_and(|b| b.lo[i].is_finite() && b.hi[i].is_finite());
        if bounded {
            continue;
        }
        for (v, _) in e.terms() {
            // A variable of another model was refused when the statement was added.
            let name = work
                .model
                .variable(*v)
                .map(|info| info.name.clone())
                .unwrap_or_else(|_| format!("variable #{}", v.index()));
            if !names.contains(&name) {
                names.push(name);
            }
        }
    }
    names
}

/// The M of one row from the user's choice and the derived range; `unbounded` names the
/// variables to bound when there is neither.
pub(crate) fn choose_m(
    big_m: BigM,
    range: Option<(f64, f64)>,
    row: impl Fn() -> String,
    unbounded: impl Fn() -> Vec<String>,
) -> Result<(f64, BigMSource), ModelError> {
    // A hair above the vertex maximum so that round-off in the solver cannot cut it off.
    let derived = range.map(|(_, hi)| hi.max(0.0) + 1e-6 * (1.0 + hi.abs()));
    match (big_m, derived) {
        (BigM::User(m), _) => Ok((m, BigMSource::User)),
        (BigM::Derived, Some(d)) => Ok((d, BigMSource::Derived)),
        (BigM::Derived, None) => {
            let unbounded = unbounded();
            let why = if unbounded.is_empty() {
                format!(
                    "q(x_t) is bounded, but its box has more than {} free entries to search for \
                     the largest value of the row",
                    super::presolve::MAX_VERTEX_DIM
                )
            } else {
                "no finite bound on q(x_t) could be proven from the variable bounds and the \
                 linear constraints"
                    .into()
            };
            Err(ModelError::NoBigM {
                row: row(),
                why,
                unbounded,
            })
        }
        (BigM::Tightest(m), Some(d)) if d < m => Ok((d, BigMSource::DerivedTighterThanUser)),
        (BigM::Tightest(m), _) => Ok((m, BigMSource::User)),
    }
}

#[cfg(test)]
mod tests {
    use crate::compile::snapshot::pass_rows;
    use crate::risk::{
        AvoidEvent, AvoidSpec, BigM, FaceDelta, PolytopeMode, RiskSpec, UncertainPolytope,
    };
    use crate::uncertainty::Gaussian;
    use crate::{CompileOptions, Model, ModelError, VecExpr};
    use nalgebra::{dmatrix, dvector, DVector};

    fn face(mean: DVector<f64>, var: f64) -> FaceDelta {
        let cov = nalgebra::DMatrix::from_diagonal(&DVector::from_element(mean.len(), var));
        FaceDelta::Known(Gaussian::new(mean, cov).unwrap())
    }

    /// x in [-5, 5], q = (x, 1), faces x <= 1 (delta = (1, -1)) and x >= -2 (delta =
    /// (-1, -2)), variance 1e-2 on both coefficients.
    fn slab(big_m: BigM, presolve: bool) -> Model {
        let mut m = Model::new();
        m.set_compile_options(CompileOptions {
            presolve,
            ..CompileOptions::default()
        });
        let x = m.add_bounded("x", -5.0, 5.0).unwrap();
        let event = AvoidEvent {
            obstacle: 0,
            step: 1,
            q: VecExpr::from(vec![x.into(), 1.0.into()]),
            polytope: UncertainPolytope {
                modes: vec![PolytopeMode {
                    weight: 1.0,
                    faces: vec![
                        face(dvector![1.0, -1.0], 1e-2),
                        face(dvector![-1.0, -2.0], 1e-2),
                    ],
                }],
            },
        };
        m.avoid("obstacle", event, RiskSpec::chance(0.05), big_m)
            .unwrap();
        m
    }

    #[test]
    fn user_m_rows_binaries_and_one_hot() {
        // Per face i: s = (10 - 10 z_i - mu_i^T q, 0.1 Gamma q_1, 0.1 Gamma q_2), Gamma =
        // 1.6448536269514722 (a printed normal table), 0.1 Gamma = 0.1644853627; the L columns
        // are (0.1, 0) and (0, 0.1); one-hot z_0 + z_1 - 1 = 0.
        let rows = pass_rows(&slab(BigM::User(10.0), false), "big_m").unwrap();
        assert_eq!(
            rows,
            "\
column z[s0,j0,k0,t1,f0] Binary [0, 1]
column z[s0,j0,k0,t1,f1] Binary [0, 1]
soc 'obstacle' #0..2 [event 0, obstacle 0, mode 0, step 1, face 0, M = 10 (User), RiskCone, \
risk cone, Gamma = 1.644853627, c = 1.644853627]: -x - 10 z[s0,j0,k0,t1,f0] + 11 \
>= ||(0.1644853627 x, 0.1644853627)||
soc 'obstacle' #3..5 [event 0, obstacle 0, mode 0, step 1, face 1, M = 10 (User), RiskCone, \
risk cone, Gamma = 1.644853627, c = 1.644853627]: x - 10 z[s0,j0,k0,t1,f1] + 12 \
>= ||(0.1644853627 x, 0.1644853627)||
zero 'obstacle' #6 [event 0, obstacle 0, mode 0, step 1, OneHot, one-hot: sum_i z_i = 1]: \
-z[s0,j0,k0,t1,f0] - z[s0,j0,k0,t1,f1] + 1
group BigM statement 0 event 0 (obstacle 0, step 1) mode 0: z[s0,j0,k0,t1,f0] (face 0), \
z[s0,j0,k0,t1,f1] (face 1); 2 switched blocks
"
        );
    }

    #[test]
    fn derived_m_is_the_vertex_maximum() {
        // Face 0 at x = 5: 5 - 1 + Gamma * 0.1 * sqrt(26) = 4.838702..., plus the margin
        // 1e-6 (1 + 4.8387) = 5.8387e-6: M_0 = 4.838708. Face 1 at x = -5: 5 - 2 + Gamma 0.1
        // sqrt(26) = 3.838702..., M_1 = 3.838707.
        let gamma = 1.6448536269514722f64;
        let hi0 = 4.0 + gamma * 0.1 * 26f64.sqrt();
        let hi1 = 3.0 + gamma * 0.1 * 26f64.sqrt();
        let p = slab(BigM::Derived, false).compile().unwrap();
        let ms: Vec<f64> = p
            .rows
            .iter()
            .filter_map(|r| r.tags.big_m.map(|m| m.0))
            .collect();
        assert_eq!(ms.len(), 6);
        assert!((ms[0] - (hi0 + 1e-6 * (1.0 + hi0))).abs() < 1e-12, "{ms:?}");
        assert!((ms[3] - (hi1 + 1e-6 * (1.0 + hi1))).abs() < 1e-12, "{ms:?}");
    }

    #[test]
    fn a_row_without_m_says_how_to_give_one() {
        let mut m = Model::new();
        let x = m.add_var("x").unwrap();
        let event = AvoidEvent {
            obstacle: 0,
            step: 1,
            q: VecExpr::from(vec![x.into(), 1.0.into()]),
            polytope: UncertainPolytope {
                modes: vec![PolytopeMode {
                    weight: 1.0,
                    faces: vec![
                        face(dvector![1.0, -1.0], 0.0),
                        face(dvector![-1.0, -2.0], 0.0),
                    ],
                }],
            },
        };
        m.add_avoid("wall", vec![event], AvoidSpec::chance(0.05))
            .unwrap();
        let err = m.compile().unwrap_err();
        assert!(matches!(err, ModelError::NoBigM { .. }), "{err}");
        let text = err.to_string();
        assert!(
            text.contains("'wall' obstacle 0, mode 0, step 1, face 0"),
            "{text}"
        );
        assert!(text.contains("BigM::User"), "{text}");
        // The free x is named, and every method the message names exists (this compiles).
        assert!(
            text.contains("No bound is proven on x, which q(x_t) depends on"),
            "{text}"
        );
        assert!(
            matches!(&err, ModelError::NoBigM { unbounded, .. } if unbounded == &["x".to_string()]),
            "{err:?}"
        );
        for method in [
            "Model::add_bounded",
            "Model::add_vector_bounded",
            "Model::add,",
            "Constraint::boxed",
            "Model::compile_with",
            "AvoidSpec::big_m",
            "Model::avoid",
        ] {
            assert!(text.contains(method), "{method}: {text}");
        }
        let _ = (
            Model::add_bounded,
            Model::add_vector_bounded,
            Model::add,
            crate::Constraint::boxed,
            Model::compile_with,
            AvoidSpec::big_m,
            Model::avoid,
        );
        let _ = dmatrix![0.0];
    }
}
