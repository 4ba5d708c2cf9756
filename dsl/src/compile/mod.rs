//! The compiler: a chain of named passes from a [`Model`] to a [`ConeProgram`].
//!
//! Each pass lives in its own file and does one job (the cvxpy reduction chain and the
//! MathOptInterface bridges are the models):
//!
//! 1. [`canonicalize`]: convex constraints and dynamics become blocks of cone rows
//!    `s = f(x)`, `s in K`;
//! 2. [`lower_risk`]: single chance and CVaR constraints become second-order cone rows, per
//!    mode (Lemma 1, Theorem 1);
//! 3. [`big_m`]: avoidance events become Big-M disjunctions with one-hot binaries, M derived
//!    from bounds proven by a [`reachability::BoundOracle`], with presolve;
//! 4. [`variable_bounds`]: finite variable bounds become `Nonnegative` rows, recorded per
//!    variable so branch and bound can change them through `b` alone;
//! 5. [`objective`]: the objective becomes `1/2 x'Px + q'x + c` with convexity checked;
//! 6. [`assemble`]: blocks are ordered by cone (zero, nonnegative, second-order) into sparse
//!    `A`, `b`, with the provenance of every row.
//!
//! Passes only append variables (auxiliary binaries, epigraph variables), so a solution of
//! the program restricted to the first [`Model::num_vars`] columns is a solution of the
//! model: mapping back is the identity on the model's own variables.

pub mod assemble;
pub mod big_m;
pub mod canonicalize;
pub mod lower_risk;
pub mod objective;
pub mod reachability;
pub mod variable_bounds;

use crate::error::ModelError;
use crate::expr::AffExpr;
use crate::model::Model;
use crate::program::{ConeProgram, RowTags, StatementInfo};
use crate::var::{Var, VarKind, VariableInfo};

/// The cone of a block of rows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BlockCone {
    /// `s = 0`.
    Zero,
    /// `s >= 0`.
    Nonnegative,
    /// `s_0 >= ||s_1..||`.
    SecondOrder,
}

/// Rows `s_i = entries_i(x)` with `s` in one cone, from one statement.
#[derive(Clone, Debug, PartialEq)]
pub struct RowBlock {
    /// The cone `s` must lie in.
    pub cone: BlockCone,
    /// The affine functions giving `s` (so `A` row = `-coefficients`, `b` = constant).
    pub entries: Vec<AffExpr>,
    /// Index into the statement list.
    pub statement: usize,
    /// Row number within the statement of the first entry.
    pub first_index: usize,
    /// Step, obstacle, mode, face, Big-M of the block's rows.
    pub tags: RowTags,
}

/// A one-hot group awaiting its final row numbers.
#[derive(Clone, Debug, PartialEq)]
pub struct PendingGroup {
    /// The binaries, in face order.
    pub vars: Vec<usize>,
    /// Step, obstacle, mode.
    pub step: Option<usize>,
    /// Obstacle.
    pub obstacle: Option<usize>,
    /// Mode.
    pub mode: Option<usize>,
    /// For each binary, the blocks it switches.
    pub blocks: Vec<Vec<usize>>,
}

/// The state passed from pass to pass.
#[derive(Clone, Debug, Default)]
pub struct Lowering {
    /// Variables: the model's, then auxiliary ones appended by passes.
    pub vars: Vec<VariableInfo>,
    /// Rows so far.
    pub blocks: Vec<RowBlock>,
    /// Statement list (the model's, plus synthetic ones such as "variable bounds").
    pub statements: Vec<StatementInfo>,
    /// One-hot groups.
    pub groups: Vec<PendingGroup>,
    /// Upper-triangular `P` triplets.
    pub p: Vec<(usize, usize, f64)>,
    /// Dense `q`.
    pub q: Vec<f64>,
    /// Objective constant.
    pub objective_constant: f64,
    /// `+1` or `-1`.
    pub objective_sign: f64,
    /// Indices of blocks holding each variable's lower and upper bound row.
    pub bound_blocks: Vec<(Option<usize>, Option<usize>)>,
    pub(crate) model_id: Option<crate::var::ModelId>,
}

impl Lowering {
    /// Append an auxiliary variable and return its handle.
    pub fn add_var(&mut self, name: String, kind: VarKind, lower: f64, upper: f64) -> Var {
        self.vars.push(VariableInfo {
            name,
            kind,
            lower,
            upper,
        });
        Var {
            model: self.model_id.unwrap_or(crate::var::ModelId(0)),
            index: self.vars.len() - 1,
        }
    }

    /// Append a block and return its index.
    pub fn push_block(&mut self, block: RowBlock) -> usize {
        self.blocks.push(block);
        self.blocks.len() - 1
    }
}

/// One step of the compiler.
pub trait Pass {
    /// The pass's name, for messages and timing.
    fn name(&self) -> &'static str;
    /// Transform the lowering state.
    fn apply(&self, model: &Model, work: &mut Lowering) -> Result<(), ModelError>;
}

impl Model {
    /// Compile to a [`ConeProgram`], proving Big-M bounds by interval propagation
    /// ([`IntervalBounds`](reachability::IntervalBounds)).
    pub fn compile(&self) -> Result<ConeProgram, ModelError> {
        self.compile_with(&reachability::IntervalBounds)
    }

    /// Compile with a given source of proven bounds for Big-M and presolve.
    ///
    /// The passes run in order: `canonicalize`, `lower_risk`, `big_m` (with an oracle built
    /// from the convex part: everything but the risk statements, integrality relaxed),
    /// `variable_bounds`, `objective`, `assemble`.
    pub fn compile_with(
        &self,
        bounds: &dyn reachability::BoundOracleFactory,
    ) -> Result<ConeProgram, ModelError> {
        let mut work = Lowering {
            vars: self.vars.clone(),
            statements: Vec::new(),
            objective_sign: 1.0,
            model_id: Some(self.id),
            ..Lowering::default()
        };
        canonicalize::Canonicalize.apply(self, &mut work)?;
        let oracle = self.convex_oracle(&work, bounds)?;
        let passes: [&dyn Pass; 4] = [
            &lower_risk::LowerRisk,
            &big_m::BigMPass { oracle: &*oracle },
            &variable_bounds::VariableBounds,
            &objective::Objective,
        ];
        for pass in passes {
            pass.apply(self, &mut work)?;
        }
        Ok(assemble::assemble(work))
    }

    /// The oracle over the convex part (built only when an avoidance statement needs it).
    fn convex_oracle(
        &self,
        work: &Lowering,
        bounds: &dyn reachability::BoundOracleFactory,
    ) -> Result<Box<dyn reachability::BoundOracle>, ModelError> {
        let needs = self.statements.iter().any(|s| {
            matches!(&s.body, crate::StatementBody::Risk(r)
                if matches!(**r, crate::risk::RiskStatement::Avoid { .. }))
        });
        if !needs {
            return Ok(Box::new(reachability::VariableIntervals {
                lower: vec![f64::NEG_INFINITY; work.vars.len()],
                upper: vec![f64::INFINITY; work.vars.len()],
            }));
        }
        let mut convex = work.clone();
        variable_bounds::VariableBounds.apply(self, &mut convex)?;
        convex.q = vec![0.0; convex.vars.len()];
        bounds.build(&assemble::assemble(convex))
    }
}
