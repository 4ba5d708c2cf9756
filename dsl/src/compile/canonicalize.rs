//! Pass `canonicalize`: convex constraints and dynamics become blocks of cone rows.
//!
//! - `expr <= 0` becomes `s = -expr`, `s >= 0`;
//! - `expr == 0` becomes `s = -expr`, `s = 0`;
//! - `||x|| <= t` becomes `s = (t, x)`, `s` in the second-order cone;
//! - dynamics become one zero block per step, tagged with the step.
//!
//! Every model statement is listed here, in order, so later passes can refer to it; risk
//! statements are left to [`super::lower_risk`] and [`super::big_m`].

use super::{BlockCone, Lowering, Pass, RowBlock};
use crate::constraint::{Constraint, Sense};
use crate::error::ModelError;
use crate::model::{Model, StatementBody};
use crate::program::{RowTags, StatementInfo, StatementKind};
use crate::risk::statement::RiskStatement;

/// See the module documentation.
pub struct Canonicalize;

impl Pass for Canonicalize {
    fn name(&self) -> &'static str {
        "canonicalize"
    }

    fn apply(&self, model: &Model, work: &mut Lowering) -> Result<(), ModelError> {
        for (id, st) in model.statements.iter().enumerate() {
            let kind = match &st.body {
                StatementBody::Constraint(c) => {
                    work.push_block(constraint_block(c, id));
                    StatementKind::Constraint
                }
                StatementBody::Dynamics { steps } => {
                    let mut index = 0;
                    for (t, rows) in steps.iter().enumerate() {
                        work.push_block(RowBlock {
                            cone: BlockCone::Zero,
                            entries: rows.iter().map(|e| -e).collect(),
                            statement: id,
                            first_index: index,
                            tags: RowTags {
                                step: Some(t),
                                ..RowTags::default()
                            },
                        });
                        index += rows.len();
                    }
                    StatementKind::Dynamics
                }
                StatementBody::Risk(r) => match **r {
                    RiskStatement::Single { .. } => StatementKind::Risk,
                    RiskStatement::Avoid { .. } => StatementKind::Avoid,
                },
            };
            work.statements.push(StatementInfo {
                label: st.label.clone(),
                kind,
            });
        }
        Ok(())
    }
}

/// The block of one convex constraint.
pub(crate) fn constraint_block(c: &Constraint, statement: usize) -> RowBlock {
    match c {
        Constraint::Linear { rows, sense, .. } => RowBlock {
            cone: match sense {
                Sense::Eq => BlockCone::Zero,
                Sense::Le => BlockCone::Nonnegative,
            },
            entries: rows.iter().map(|e| -e).collect(),
            statement,
            first_index: 0,
            tags: RowTags::default(),
        },
        Constraint::SecondOrderCone { t, x } => {
            let mut entries = Vec::with_capacity(x.len() + 1);
            entries.push(t.clone());
            entries.extend(x.iter().cloned());
            RowBlock {
                cone: BlockCone::SecondOrder,
                entries,
                statement,
                first_index: 0,
                tags: RowTags::default(),
            }
        }
    }
}
