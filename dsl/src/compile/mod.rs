//! The compiler: a chain of passes from a [`Model`] to a [`ConeProgram`], each able to map a
//! solution back (the cvxpy reduction chain and the MathOptInterface bridges are the models).
//!
//! Every pass lives in its own file, does one job, and is tested on its own (model in, the
//! rows it emits out, as a text snapshot, [`snapshot`]). In order:
//!
//! 1. [`canonicalize`]: convex constraints and dynamics become blocks of cone rows
//!    `s = f(x)`, `s in K`;
//! 2. [`prove_bounds`]: the convex part (those rows and the variable bounds, integrality
//!    relaxed) is assembled once and a [`reachability::BoundOracle`] proves a box on every
//!    `q(x_t)` of the avoidance events; later passes read the boxes (no second propagation);
//! 3. [`moments`]: every face (and every mode of a single risk constraint) gets its mean, a
//!    factor of its covariance and its sample count, independent of eps;
//! 4. [`allocate`]: the risk of every statement is split over its events and modes (Boole's
//!    inequality, the GMM decomposition);
//! 5. [`reformulate`]: every face's cone data at its eps (Lemma 1, Theorem 1);
//! 6. [`lower_risk`]: single chance and CVaR constraints become second-order cone rows;
//! 7. [`presolve`]: per avoidance group (event, mode) the range of every face over the box,
//!    which faces can matter, and how the group is written (Big-M, or the convex hull when
//!    its box is finite);
//! 8. [`big_m`] and [`hull`]: the groups' rows, one-hot binaries and groups;
//! 9. [`variable_bounds`]: finite variable bounds become `Nonnegative` rows, recorded per
//!    variable so branch and bound can change them through `b` alone;
//! 10. [`objective`]: the objective becomes `1/2 x'Px + q'x + c` with convexity checked;
//! 11. [`assemble`]: blocks are ordered by cone (zero, nonnegative, second-order) into sparse
//!     `A`, `b`, with the provenance of every row.
//!
//! The analysis passes (2-5, 7) only record facts; the emission passes append rows and
//! columns. Passes only append columns (auxiliary binaries, hull copies, epigraph variables),
//! so a solution of the program restricted to the first [`Model::num_vars`] columns is a
//! solution of the model; [`Compilation::invert`] maps a point back, with the face every
//! avoidance group chose.
//!
//! [`Compilation`] keeps the facts, so that a changed risk allocation re-runs the chain from
//! [`allocate`] on ([`Compilation::reallocate`], what iterative risk allocation needs) and the
//! elastic variant of the risk rows is one more run of the emission passes
//! ([`Compilation::elastic`]).

pub mod allocate;
pub mod assemble;
pub mod big_m;
pub mod canonicalize;
pub mod hull;
pub mod lower_risk;
pub mod moments;
pub mod objective;
pub mod presolve;
pub mod prove_bounds;
pub mod reachability;
pub mod reformulate;
pub mod risk_rows;
pub mod simplex;
pub mod snapshot;
pub mod variable_bounds;

use crate::error::ModelError;
use crate::expr::AffExpr;
use crate::model::{Model, StatementId};
use crate::options::{CompileOptions, Disjunction};
use crate::program::{ConeProgram, RowTags, StatementInfo};
use crate::risk::statement::JointAllocation;
use crate::var::{Var, VarKind, VariableInfo};
use std::time::{Duration, Instant};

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
    /// The face each binary selects.
    pub faces: Vec<usize>,
    /// The statement.
    pub statement: usize,
    /// The event within the statement.
    pub event: usize,
    /// Time step.
    pub step: usize,
    /// Obstacle.
    pub obstacle: usize,
    /// Mode.
    pub mode: usize,
    /// For each binary, the blocks it switches (for the convex hull: its face's cone on the
    /// copy).
    pub blocks: Vec<Vec<usize>>,
    /// How the group is written.
    pub disjunction: Disjunction,
    /// For the convex hull, per binary: the columns of its face's copy (empty for Big-M).
    pub copies: Vec<Vec<usize>>,
}

/// The rows and columns made so far, passed from pass to pass.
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
    /// Next row number within each statement (so that several passes number one statement's
    /// rows consecutively).
    pub next_index: Vec<usize>,
    pub(crate) model_id: Option<crate::var::ModelId>,
}

impl Lowering {
    /// The state a compile of `model` starts from: its variables, no rows.
    pub fn of(model: &Model) -> Self {
        Lowering {
            vars: model.vars.clone(),
            objective_sign: 1.0,
            model_id: Some(model.id),
            ..Lowering::default()
        }
    }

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

    /// Reserve `rows` row numbers in `statement` and return the first.
    pub fn take_index(&mut self, statement: usize, rows: usize) -> usize {
        if self.next_index.len() <= statement {
            self.next_index.resize(statement + 1, 0);
        }
        let first = self.next_index[statement];
        self.next_index[statement] += rows;
        first
    }

    /// Append a block numbered after the statement's earlier rows; returns its index.
    pub fn push_numbered(
        &mut self,
        cone: BlockCone,
        entries: Vec<AffExpr>,
        statement: usize,
        tags: RowTags,
    ) -> usize {
        let first_index = self.take_index(statement, entries.len());
        self.push_block(RowBlock {
            cone,
            entries,
            statement,
            first_index,
            tags,
        })
    }
}

/// What the analysis passes found, read by later passes.
#[derive(Clone, Debug, Default)]
pub struct Facts {
    /// From [`prove_bounds`].
    pub bounds: Option<prove_bounds::ProvenBounds>,
    /// From [`moments`].
    pub moments: Option<moments::MomentTable>,
    /// From [`allocate`].
    pub allocation: Option<allocate::Allocation>,
    /// From [`reformulate`].
    pub cones: Option<reformulate::ConeTable>,
    /// From [`presolve`].
    pub presolve: Option<presolve::Presolved>,
}

/// Everything a pass reads and writes.
pub struct Work<'a> {
    /// The model being compiled.
    pub model: &'a Model,
    /// Its compile options.
    pub options: CompileOptions,
    /// Source of proven bounds for [`prove_bounds`].
    pub bounds: &'a dyn reachability::BoundOracleFactory,
    /// Rows and columns so far.
    pub lowering: Lowering,
    /// Facts of the analysis passes so far.
    pub facts: Facts,
    /// Give every risk cone a slack `sigma >= 0` on its head and minimise their sum
    /// ([`Compilation::elastic`]).
    pub elastic: bool,
    /// The slacks made when elastic.
    pub slacks: Vec<ElasticSlack>,
}

/// One reduction of the chain (cvxpy's `accepts` / `apply` / `invert`).
pub trait Pass: Sync {
    /// The pass's name, for messages and timing.
    fn name(&self) -> &'static str;
    /// Whether the pass can take the work in its present form (the facts it reads are
    /// there); the chain refuses to run a pass that does not accept.
    fn accepts(&self, work: &Work<'_>) -> bool;
    /// Transform the work; returns what [`Pass::invert`] needs.
    fn apply(&self, work: &mut Work<'_>) -> Result<Inverse, ModelError>;
    /// Map a point of this pass's output back to its input (reads off what it added). The
    /// default drops the columns the pass appended.
    fn invert(&self, inverse: &Inverse, point: &mut ModelPoint) {
        point.values.truncate(inverse.columns.start);
    }
}

/// What a pass needs to map a solution back: the columns it appended, and the avoidance
/// groups it wrote.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Inverse {
    /// The columns the pass appended (`start..end`).
    pub columns: std::ops::Range<usize>,
    /// The avoidance groups the pass wrote.
    pub groups: Vec<GroupOutcome>,
}

impl Inverse {
    /// A pass that appended nothing to a program of `n` columns.
    pub fn identity(n: usize) -> Self {
        Inverse {
            columns: n..n,
            groups: Vec::new(),
        }
    }
}

/// How one avoidance group (statement, event, mode) was written, to read its face back.
#[derive(Clone, Debug, PartialEq)]
pub struct GroupOutcome {
    /// Statement index.
    pub statement: usize,
    /// Event within the statement.
    pub event: usize,
    /// Mode.
    pub mode: usize,
    /// How its face is known.
    pub face: FaceSource,
}

/// Where an avoidance group's face comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum FaceSource {
    /// A face holds over the whole proven box: no rows were written (presolve).
    Holds(usize),
    /// Only one face could ever hold: it is enforced without a binary (presolve).
    Only(usize),
    /// One binary per face: `(column, face)`.
    Binaries(Vec<(usize, usize)>),
}

/// A program's solution mapped back to the model ([`Compilation::invert`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ModelPoint {
    /// The value of every model variable (the first [`Model::num_vars`] columns).
    pub values: Vec<f64>,
    /// The face of every avoidance group: `(statement, event, mode, face)`; `None` when the
    /// point's binaries do not pick one (a fractional point).
    pub faces: Vec<(usize, usize, usize, Option<usize>)>,
}

/// The face of one group at `x`.
fn chosen(outcome: &GroupOutcome, x: &[f64]) -> Option<usize> {
    match &outcome.face {
        FaceSource::Holds(f) | FaceSource::Only(f) => Some(*f),
        FaceSource::Binaries(b) => b
            .iter()
            .find(|(c, _)| x.get(*c).is_some_and(|v| *v > 0.5))
            .map(|(_, f)| *f),
    }
}

/// A slack of the elastic variant ([`Compilation::elastic`]).
#[derive(Clone, Debug, PartialEq)]
pub struct ElasticSlack {
    /// Its column in the elastic program.
    pub column: usize,
    /// The block of the risk cone it relaxes, in the lowering.
    pub block: usize,
    /// The head row of that cone in the elastic program.
    pub head_row: usize,
    /// That row's provenance (obstacle, mode, step, face, Big-M).
    pub tags: RowTags,
}

/// The elastic variant of a program: every risk cone `mu^T q + c ||L^T q|| <= rhs + sigma`
/// with a slack `sigma >= 0`, minimising `sum sigma` (with `q = [p; 1]` and unit face normals,
/// a slack is the room a face lacks, in the units of `p`).
#[derive(Clone, Debug, PartialEq)]
pub struct ElasticProgram {
    /// The program: the original's columns first, the same rows, the slacks.
    pub program: ConeProgram,
    /// One per risk cone.
    pub slacks: Vec<ElasticSlack>,
}

/// The passes from [`allocate`] on, in order (the ones a reallocation re-runs).
pub(crate) fn from_allocation() -> [&'static dyn Pass; 8] {
    [
        &allocate::Allocate,
        &reformulate::Reformulate,
        &lower_risk::LowerRisk,
        &presolve::Presolve,
        &big_m::BigMRows,
        &hull::HullRows,
        &variable_bounds::VariableBounds,
        &objective::Objective,
    ]
}

/// The passes before [`allocate`].
pub(crate) fn before_allocation() -> [&'static dyn Pass; 3] {
    [
        &canonicalize::Canonicalize,
        &prove_bounds::ProveBounds,
        &moments::Moments,
    ]
}

/// Run `passes` in order, recording their inverses and times.
fn run(
    work: &mut Work<'_>,
    passes: &[&'static dyn Pass],
    log: &mut Vec<(&'static dyn Pass, Inverse, Duration)>,
) -> Result<(), ModelError> {
    for &pass in passes {
        if !pass.accepts(work) {
            return Err(ModelError::InvalidRisk {
                what: format!("compiler pass '{}'", pass.name()),
                why: "an earlier pass it reads did not run (a bug in the chain)".into(),
            });
        }
        let start = Instant::now();
        let inverse = pass.apply(work)?;
        log.push((pass, inverse, start.elapsed()));
    }
    Ok(())
}

/// A compiled model with the facts of its analysis passes, so that parts of the chain can run
/// again: the program, the inverse map of its solutions, a reallocation, the elastic variant.
///
/// ```
/// use riskcone_dsl::compile::{reachability::IntervalBounds, Compilation};
/// use riskcone_dsl::Model;
/// let mut m = Model::new();
/// let x = m.add_bounded("x", 0.0, 4.0).unwrap();
/// m.minimize(x);
/// let c = Compilation::new(m, &IntervalBounds).unwrap();
/// assert_eq!(c.program().n, 1);
/// assert_eq!(c.invert(&[2.5]).values, vec![2.5]);
/// ```
#[derive(Clone)]
pub struct Compilation {
    model: Model,
    /// The work after the passes before [`allocate`] (rows, columns and facts).
    base: Lowering,
    base_facts: Facts,
    base_log: Vec<(&'static dyn Pass, Inverse, Duration)>,
    /// The passes from [`allocate`] on of the last run.
    log: Vec<(&'static dyn Pass, Inverse, Duration)>,
    /// The facts of the last run.
    facts: Facts,
    program: ConeProgram,
}

impl std::fmt::Debug for Compilation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Compilation")
            .field("program", &self.program)
            .field("timings", &self.timings())
            .finish_non_exhaustive()
    }
}

impl Compilation {
    /// Compile `model`, proving bounds with `bounds`.
    ///
    /// Errors: those of the passes (invalid risk data, a Big-M that cannot be derived, a
    /// non-convex objective, ...).
    pub fn new(
        model: Model,
        bounds: &dyn reachability::BoundOracleFactory,
    ) -> Result<Self, ModelError> {
        let mut work = Work {
            model: &model,
            options: model.options,
            bounds,
            lowering: Lowering::of(&model),
            facts: Facts::default(),
            elastic: false,
            slacks: Vec::new(),
        };
        let mut base_log = Vec::new();
        run(&mut work, &before_allocation(), &mut base_log)?;
        let base = work.lowering.clone();
        let base_facts = work.facts.clone();
        let mut log = Vec::new();
        run(&mut work, &from_allocation(), &mut log)?;
        let program = assemble::assemble(std::mem::take(&mut work.lowering));
        let facts = std::mem::take(&mut work.facts);
        Ok(Compilation {
            model,
            base,
            base_facts,
            base_log,
            log,
            facts,
            program,
        })
    }

    /// `eps[e][k]` of avoidance statement `id` as the [`allocate`] pass split it.
    pub fn allocation(&self, id: StatementId) -> Option<&[Vec<f64>]> {
        self.facts.allocation.as_ref()?.avoid(id.0)
    }

    /// The moments of the faces of event `event`, mode `mode` of avoidance statement `id`
    /// (pass [`moments`]): what the rows were made from.
    pub fn face_moments(
        &self,
        id: StatementId,
        event: usize,
        mode: usize,
    ) -> Option<&[crate::risk::FaceMoments]> {
        self.facts.moments.as_ref()?.faces(id.0, event, mode)
    }

    /// The proven box of `q` of one event of avoidance statement `id` (pass
    /// [`prove_bounds`]).
    pub fn q_box(&self, id: StatementId, event: usize) -> Option<&prove_bounds::QBox> {
        self.facts.bounds.as_ref()?.of(id.0, event)
    }

    /// The model as compiled.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The program.
    pub fn program(&self) -> &ConeProgram {
        &self.program
    }

    /// The program, consuming the compilation.
    pub fn into_program(self) -> ConeProgram {
        self.program
    }

    /// Seconds per pass of the last run, in chain order.
    pub fn timings(&self) -> Vec<(&'static str, f64)> {
        self.base_log
            .iter()
            .chain(&self.log)
            .map(|(p, _, d)| (p.name(), d.as_secs_f64()))
            .collect()
    }

    /// The same model with statement `id`'s risk split by `allocation`, compiled again from
    /// [`allocate`] on: the canonical rows, the proven bounds and the face moments are reused
    /// (none of them depends on eps).
    ///
    /// Errors: `id` is not an avoidance statement, the allocation does not fit it, and the
    /// errors of the passes.
    pub fn reallocate(
        &self,
        id: StatementId,
        allocation: JointAllocation,
    ) -> Result<Compilation, ModelError> {
        let mut model = self.model.clone();
        model.set_allocation(id, allocation)?;
        let (lowering, log, _, facts) = self.rerun(&model, false)?;
        Ok(Compilation {
            program: assemble::assemble(lowering),
            model,
            base: self.base.clone(),
            base_facts: self.base_facts.clone(),
            base_log: self.base_log.clone(),
            log,
            facts,
        })
    }

    /// The elastic variant of the program ([`ElasticProgram`]): the same passes with a slack
    /// on every risk cone's head, the objective replaced by the sum of the slacks. The faces
    /// presolve dropped stay dropped (they cannot hold anywhere the model can be), so the
    /// minimum is over the faces that can.
    ///
    /// Errors: those of the passes.
    pub fn elastic(&self) -> Result<ElasticProgram, ModelError> {
        let (lowering, _, slacks, _) = self.rerun(&self.model, true)?;
        let (program, first_row) = assemble::assemble_with_rows(lowering);
        let slacks = slacks
            .into_iter()
            .map(|s| ElasticSlack {
                head_row: first_row[s.block],
                ..s
            })
            .collect();
        Ok(ElasticProgram { program, slacks })
    }

    /// The passes from [`allocate`] on, on `model` (the compiled one, or one whose only change
    /// is an allocation), from the stored base.
    #[allow(clippy::type_complexity)]
    fn rerun(
        &self,
        model: &Model,
        elastic: bool,
    ) -> Result<
        (
            Lowering,
            Vec<(&'static dyn Pass, Inverse, Duration)>,
            Vec<ElasticSlack>,
            Facts,
        ),
        ModelError,
    > {
        let mut work = Work {
            model,
            options: model.options,
            bounds: &reachability::IntervalBounds,
            lowering: self.base.clone(),
            facts: self.base_facts.clone(),
            elastic,
            slacks: Vec::new(),
        };
        let mut log = Vec::new();
        run(&mut work, &from_allocation(), &mut log)?;
        Ok((
            std::mem::take(&mut work.lowering),
            log,
            work.slacks,
            work.facts,
        ))
    }

    /// Map a point of the program (`x`, one value per column) back to the model: the model's
    /// variables, and the face every avoidance group chose (passes inverted in reverse order).
    pub fn invert(&self, x: &[f64]) -> ModelPoint {
        let mut point = ModelPoint {
            values: x.to_vec(),
            faces: Vec::new(),
        };
        for (pass, inverse, _) in self.base_log.iter().chain(&self.log).rev() {
            for g in &inverse.groups {
                point
                    .faces
                    .push((g.statement, g.event, g.mode, chosen(g, x)));
            }
            pass.invert(inverse, &mut point);
        }
        point.values.truncate(self.model.num_vars());
        point.faces.sort_by_key(|f| (f.0, f.1, f.2));
        point
    }
}

impl Model {
    /// Compile to a [`ConeProgram`], proving Big-M bounds by interval propagation
    /// ([`IntervalBounds`](reachability::IntervalBounds)).
    pub fn compile(&self) -> Result<ConeProgram, ModelError> {
        self.compile_with(&reachability::IntervalBounds)
    }

    /// Compile with a given source of proven bounds for Big-M, presolve and the convex hull's
    /// boxes: the passes of [`crate::compile`] in order.
    pub fn compile_with(
        &self,
        bounds: &dyn reachability::BoundOracleFactory,
    ) -> Result<ConeProgram, ModelError> {
        let mut work = Work {
            model: self,
            options: self.options,
            bounds,
            lowering: Lowering::of(self),
            facts: Facts::default(),
            elastic: false,
            slacks: Vec::new(),
        };
        let mut log = Vec::new();
        run(&mut work, &before_allocation(), &mut log)?;
        run(&mut work, &from_allocation(), &mut log)?;
        Ok(assemble::assemble(work.lowering))
    }
}
