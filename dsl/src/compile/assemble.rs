//! Pass `assemble`: order the blocks by cone and build the sparse program.
//!
//! Clarabel takes a list of cones, each covering consecutive rows. All zero blocks are merged
//! into one `Zero` cone, all nonnegative blocks into one `Nonnegative` cone, and each
//! second-order block is its own cone, in that order. A row `s = f(x)` with
//! `f(x) = a'x + c` becomes `A` row `-a` and `b = c`, so that `A x + s = b`.

use super::{BlockCone, Lowering};
use crate::program::{BoundRows, ConeProgram, CscMatrix, OneHotGroup, RowOrigin};
use crate::var::VarKind;

/// Build the [`ConeProgram`] from the final lowering state.
pub fn assemble(work: Lowering) -> ConeProgram {
    let n = work.vars.len();
    let order_of = |c: BlockCone| match c {
        BlockCone::Zero => 0,
        BlockCone::Nonnegative => 1,
        BlockCone::SecondOrder => 2,
    };
    let mut order: Vec<usize> = (0..work.blocks.len()).collect();
    order.sort_by_key(|&i| order_of(work.blocks[i].cone));

    let mut triplets = Vec::new();
    let mut b = Vec::new();
    let mut rows = Vec::new();
    let mut cones = Vec::new();
    let mut first_row = vec![0usize; work.blocks.len()];
    let (mut zero, mut nonneg) = (0usize, 0usize);
    for &bi in &order {
        let block = &work.blocks[bi];
        first_row[bi] = b.len();
        for (k, entry) in block.entries.iter().enumerate() {
            let r = b.len();
            for &(v, c) in &entry.terms {
                triplets.push((r, v.index, -c));
            }
            b.push(entry.constant);
            rows.push(RowOrigin {
                statement: block.statement,
                index: block.first_index + k,
                tags: block.tags.clone(),
            });
        }
        match block.cone {
            BlockCone::Zero => zero += block.entries.len(),
            BlockCone::Nonnegative => nonneg += block.entries.len(),
            BlockCone::SecondOrder => cones.push(crate::Cone::SecondOrder(block.entries.len())),
        }
    }
    let mut all_cones = Vec::with_capacity(cones.len() + 2);
    if zero > 0 {
        all_cones.push(crate::Cone::Zero(zero));
    }
    if nonneg > 0 {
        all_cones.push(crate::Cone::Nonnegative(nonneg));
    }
    all_cones.extend(cones);

    let bound_rows = work
        .bound_blocks
        .iter()
        .map(|&(lo, up)| BoundRows {
            lower: lo.map(|bi| first_row[bi]),
            upper: up.map(|bi| first_row[bi]),
        })
        .collect();
    let groups = work
        .groups
        .iter()
        .map(|g| OneHotGroup {
            vars: g.vars.clone(),
            step: g.step,
            obstacle: g.obstacle,
            mode: g.mode,
            rows: g
                .blocks
                .iter()
                .map(|bs| {
                    bs.iter()
                        .flat_map(|&bi| {
                            let r = first_row[bi];
                            r..r + work.blocks[bi].entries.len()
                        })
                        .collect()
                })
                .collect(),
        })
        .collect();
    let integers = (0..n)
        .filter(|&i| work.vars[i].kind != VarKind::Continuous)
        .collect();
    let m = b.len();
    let mut q = work.q;
    q.resize(n, 0.0);
    ConeProgram {
        n,
        p: CscMatrix::from_triplets(n, n, work.p),
        q,
        objective_constant: work.objective_constant,
        objective_sign: work.objective_sign,
        a: CscMatrix::from_triplets(m, n, triplets),
        b,
        cones: all_cones,
        variables: work.vars,
        integers,
        bound_rows,
        groups,
        statements: work.statements,
        rows,
    }
}
