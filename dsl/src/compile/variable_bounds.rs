//! Pass `variable_bounds`: every finite variable bound becomes one `Nonnegative` row,
//! `s = u - x >= 0` or `s = x - l >= 0`.
//!
//! The rows are recorded per variable ([`BoundRows`](crate::BoundRows)), so that branch and
//! bound can tighten an integer's bounds by changing `b` alone. Binaries always get both rows.

use super::{BlockCone, Lowering, Pass, RowBlock};
use crate::error::ModelError;
use crate::expr::AffExpr;
use crate::model::Model;
use crate::program::{RowTags, StatementInfo, StatementKind};
use crate::var::Var;

/// See the module documentation.
pub struct VariableBounds;

impl Pass for VariableBounds {
    fn name(&self) -> &'static str {
        "variable_bounds"
    }

    fn apply(&self, model: &Model, work: &mut Lowering) -> Result<(), ModelError> {
        let statement = work.statements.len();
        work.statements.push(StatementInfo {
            label: "variable bounds".into(),
            kind: StatementKind::VariableBound,
        });
        let mut index = 0;
        work.bound_blocks = vec![(None, None); work.vars.len()];
        for i in 0..work.vars.len() {
            let info = work.vars[i].clone();
            let x = AffExpr::from(Var {
                model: model.id,
                index: i,
            });
            let mut block = |entry: AffExpr, role: String, work: &mut Lowering| {
                let b = work.push_block(RowBlock {
                    cone: BlockCone::Nonnegative,
                    entries: vec![entry],
                    statement,
                    first_index: index,
                    tags: RowTags {
                        role: Some(role),
                        ..RowTags::default()
                    },
                });
                index += 1;
                b
            };
            let lower = info.lower.is_finite().then(|| {
                block(
                    &x - info.lower,
                    format!("{} >= {}", info.name, info.lower),
                    work,
                )
            });
            let upper = info.upper.is_finite().then(|| {
                block(
                    info.upper - &x,
                    format!("{} <= {}", info.name, info.upper),
                    work,
                )
            });
            work.bound_blocks[i] = (lower, upper);
        }
        Ok(())
    }
}
