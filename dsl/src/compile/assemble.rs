//! The last step: order the blocks by cone and build the sparse program.
//!
//! Clarabel takes a list of cones, each covering consecutive rows. All zero blocks are merged
//! into one `Zero` cone, all nonnegative blocks into one `Nonnegative` cone, and each
//! second-order block is its own cone, in that order. A row `s = f(x)` with
//! `f(x) = a'x + c` becomes `A` row `-a` and `b = c`, so that `A x + s = b`.
//!
//! [`convex_part`] assembles the convex part of a lowering (its rows so far and the variable
//! bounds, no objective) without copying its blocks, for the bound oracles of
//! [`super::prove_bounds`].

use super::{variable_bounds, BlockCone, Lowering, PendingGroup, RowBlock};
use crate::program::{BoundRows, ConeProgram, CscMatrix, OneHotGroup, RowOrigin, StatementInfo};
use crate::var::{VarKind, VariableInfo};

/// Build the [`ConeProgram`] from the final lowering state.
pub fn assemble(work: Lowering) -> ConeProgram {
    assemble_with_rows(work).0
}

/// [`assemble`], and the first row of every block of `work` in the program.
pub fn assemble_with_rows(work: Lowering) -> (ConeProgram, Vec<usize>) {
    let blocks: Vec<&RowBlock> = work.blocks.iter().collect();
    let parts = Parts {
        vars: &work.vars,
        blocks: &blocks,
        bound_blocks: &work.bound_blocks,
        groups: &work.groups,
        statements: &work.statements,
    };
    let (mut program, first_row) = parts.build();
    program.p = CscMatrix::from_triplets(program.n, program.n, work.p);
    let mut q = work.q;
    q.resize(program.n, 0.0);
    program.q = q;
    program.objective_constant = work.objective_constant;
    program.objective_sign = work.objective_sign;
    (program, first_row)
}

/// The convex part of `work`: its blocks and the bounds of its variables, integrality
/// relaxed, objective zero (what a bound oracle optimises over).
pub fn convex_part(work: &Lowering) -> ConeProgram {
    let mut statements = work.statements.clone();
    let (bound, bound_blocks) =
        variable_bounds::bound_blocks(work, statements.len(), work.blocks.len());
    statements.push(variable_bounds::statement_info());
    let blocks: Vec<&RowBlock> = work.blocks.iter().chain(&bound).collect();
    let parts = Parts {
        vars: &work.vars,
        blocks: &blocks,
        bound_blocks: &bound_blocks,
        groups: &[],
        statements: &statements,
    };
    let (mut program, _) = parts.build();
    program.q = vec![0.0; program.n];
    program
}

/// What a program is built from.
struct Parts<'a> {
    vars: &'a [VariableInfo],
    blocks: &'a [&'a RowBlock],
    bound_blocks: &'a [(Option<usize>, Option<usize>)],
    groups: &'a [PendingGroup],
    statements: &'a [StatementInfo],
}

impl Parts<'_> {
    /// The program (objective zero) and the first row of every block.
    fn build(&self) -> (ConeProgram, Vec<usize>) {
        let n = self.vars.len();
        let order_of = |c: BlockCone| match c {
            BlockCone::Zero => 0,
            BlockCone::Nonnegative => 1,
            BlockCone::SecondOrder => 2,
        };
        let mut order: Vec<usize> = (0..self.blocks.len()).collect();
        order.sort_by_key(|&i| order_of(self.blocks[i].cone));

        let rows_total: usize = self.blocks.iter().map(|b| b.entries.len()).sum();
        let mut triplets = Vec::new();
        let mut b = Vec::with_capacity(rows_total);
        let mut rows = Vec::with_capacity(rows_total);
        let mut cones = Vec::new();
        let mut first_row = vec![0usize; self.blocks.len()];
        let (mut zero, mut nonneg) = (0usize, 0usize);
        for &bi in &order {
            let block = self.blocks[bi];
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

        let bound_rows = self
            .bound_blocks
            .iter()
            .map(|&(lo, up)| BoundRows {
                lower: lo.map(|bi| first_row[bi]),
                upper: up.map(|bi| first_row[bi]),
            })
            .collect();
        let groups = self
            .groups
            .iter()
            .map(|g| OneHotGroup {
                vars: g.vars.clone(),
                step: Some(g.step),
                obstacle: Some(g.obstacle),
                mode: Some(g.mode),
                rows: g
                    .blocks
                    .iter()
                    .map(|bs| {
                        bs.iter()
                            .flat_map(|&bi| {
                                let r = first_row[bi];
                                r..r + self.blocks[bi].entries.len()
                            })
                            .collect()
                    })
                    .collect(),
                statement: Some(g.statement),
                event: Some(g.event),
                faces: g.faces.clone(),
                disjunction: g.disjunction,
                copies: g.copies.clone(),
            })
            .collect();
        let integers = (0..n)
            .filter(|&i| self.vars[i].kind != VarKind::Continuous)
            .collect();
        let m = b.len();
        let program = ConeProgram {
            n,
            p: CscMatrix::zeros(n, n),
            q: Vec::new(),
            objective_constant: 0.0,
            objective_sign: 1.0,
            a: CscMatrix::from_triplets(m, n, triplets),
            b,
            cones: all_cones,
            variables: self.vars.to_vec(),
            integers,
            bound_rows,
            groups,
            statements: self.statements.to_vec(),
            rows,
        };
        (program, first_row)
    }
}
