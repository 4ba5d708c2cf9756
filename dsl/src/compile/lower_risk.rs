//! Pass `lower_risk`: a single chance or CVaR constraint `P(delta^T q <= 0) >= 1 - eps`
//! becomes, for every mode `k` of `delta` (GMM decomposition, eq. 2 of the paper, with the
//! spec's allocation `eps_k`), the second-order cone row of Lemma 1 / Theorem 1:
//!
//! ```text
//! s = ( -mu_k^T q ,  (c_k L_k)^T q )  in SOC          // mu^T q + c ||L^T q|| <= 0
//! ```
//!
//! With the n-dimensional mean bound an auxiliary `w >= c_nd ||q||` is added:
//! `(w, c_nd q) in SOC` and `(-mu^T q - w, (cL)^T q) in SOC`.

use super::{BlockCone, Lowering, Pass, RowBlock};
use crate::error::ModelError;
use crate::expr::{AffExpr, VecExpr};
use crate::model::{Model, StatementBody};
use crate::program::RowTags;
use crate::risk::reformulation::ModeCone;
use crate::risk::statement::{mode_eps, RiskStatement};
use crate::var::VarKind;

/// See the module documentation.
pub struct LowerRisk;

impl Pass for LowerRisk {
    fn name(&self) -> &'static str {
        "lower_risk"
    }

    fn apply(&self, model: &Model, work: &mut Lowering) -> Result<(), ModelError> {
        for (id, st) in model.statements.iter().enumerate() {
            let StatementBody::Risk(r) = &st.body else {
                continue;
            };
            let RiskStatement::Single { q, delta, spec } = &**r else {
                continue;
            };
            let modes = delta.modes();
            let weights: Vec<f64> = modes.iter().map(|m| m.0).collect();
            let eps = mode_eps(&st.label, spec.eps, &weights, &spec.allocation)?;
            let mut index = 0;
            for (k, (_, gaussian, n)) in modes.iter().enumerate() {
                let what = format!("{} (mode {k})", st.label);
                let cone = ModeCone::new(&what, gaussian, *n, spec.kind, eps[k], &spec.moments)?;
                let tags = RowTags {
                    mode: Some(k),
                    ..RowTags::default()
                };
                cone_blocks(work, &cone, q, AffExpr::zero(), id, &mut index, tags, &what)?;
            }
        }
        Ok(())
    }
}

/// Emit `mu^T q + ||(cL)^T q|| (+ c_nd ||q||) <= rhs` as second-order cone blocks; returns the
/// indices of the blocks made.
#[allow(clippy::too_many_arguments)]
pub(crate) fn cone_blocks(
    work: &mut Lowering,
    cone: &ModeCone,
    q: &VecExpr,
    rhs: AffExpr,
    statement: usize,
    index: &mut usize,
    tags: RowTags,
    name: &str,
) -> Result<Vec<usize>, ModelError> {
    let mut blocks = Vec::new();
    let mut head = rhs - q.dot(&cone.mu);
    if let Some(c_nd) = cone.nd {
        let w = work.add_var(
            format!("w[{name}]"),
            VarKind::Continuous,
            f64::NEG_INFINITY,
            f64::INFINITY,
        );
        let mut entries = vec![AffExpr::from(w)];
        entries.extend(q.iter().map(|e| e * c_nd));
        let len = entries.len();
        blocks.push(work.push_block(RowBlock {
            cone: BlockCone::SecondOrder,
            entries,
            statement,
            first_index: *index,
            tags: RowTags {
                role: Some("n-dim mean bound".into()),
                ..tags.clone()
            },
        }));
        *index += len;
        head = head - w;
    }
    let tail = VecExpr::mul_matrix(&cone.scaled_factor.transpose(), q)?;
    let mut entries = Vec::with_capacity(tail.len() + 1);
    entries.push(head);
    entries.extend(tail.0);
    let len = entries.len();
    blocks.push(work.push_block(RowBlock {
        cone: BlockCone::SecondOrder,
        entries,
        statement,
        first_index: *index,
        tags: RowTags {
            role: Some(format!(
                "risk cone, Gamma = {}, c = {}",
                cone.gamma, cone.coefficient
            )),
            ..tags
        },
    }));
    *index += len;
    Ok(blocks)
}
