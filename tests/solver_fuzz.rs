//! Mutation fuzzing of the solvers (issue #13): small seed programs (the small CBLIB
//! instances and random mixed-integer SOCPs) are mutated (rows and columns rescaled, extreme
//! coefficients, integer bounds widened, narrowed, flipped, fixed or made infinite, far bound
//! rows, rows dropped or duplicated, the objective negated, empty and zero-size cones, every
//! variable removed, redundant equalities) and solved by branch and bound (and by Clarabel when
//! no integer is left) under a time and node limit. Every answer is checked here, by code that
//! shares nothing with the solvers:
//!
//! - no panic, and the solve returns within its time limit (plus a margin);
//! - an `Optimal` or `AlmostOptimal` point satisfies the mutated program (rows, cones,
//!   integrality) to the documented relative tolerance per row, and its objective is the one
//!   reported;
//! - the bound lies on the right side of the reported objective and of every value known to
//!   be attained: the seed's reference optimum (CBLIB's published value, or `Enumerate` on a
//!   random seed) when the mutation keeps or enlarges the feasible set and keeps the
//!   objective;
//! - `Infeasible` only where the seed is infeasible or the mutation may have emptied the set;
//!   `Unbounded` only with a point and a ray that pass the checks here;
//! - decided statuses agree with `Enumerate` on the mutated program where the integer box is
//!   small.
//!
//! The CBLIB files live in `../shared/cblib/` (override with `RISKCONE_CBLIB`); without them the
//! random seeds alone are fuzzed (with a note), except under `CI=true`, which requires them.
//! `fuzz_mutated_programs` runs 300 cases in well under a minute; the heavier
//! `fuzz_mutated_programs_long` (3000 cases, other seeds) is `#[ignore]`d: run it with
//! `cargo test --test solver_fuzz -- --ignored`.

mod common;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed, TestCaseError, TestRunner};
use riskcone::backends::{BranchAndBound, Clarabel, Enumerate, SolveOptions, Solver, Status};
use riskcone::cbf::{read_cbf_with, CbfReadOptions};
use riskcone::prelude::{norm2, AffExpr, Model, QuadExpr};
use riskcone_dsl::program::{BoundRows, RowOrigin, RowTags};
use riskcone_dsl::{Cone, ConeProgram, CscMatrix};
use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Mutex;
use std::time::Instant;

/// Relative feasibility tolerance of an accepted point: the documented 1e-6
/// (`certificate::FEASIBILITY_TOL`) with 1 % headroom for the different rounding of this
/// independent evaluation.
const POINT_TOL: f64 = 1.01e-6;
/// The same for `AlmostOptimal` (`certificate::ALMOST_FEASIBILITY_TOL`).
const ALMOST_TOL: f64 = 1.01e-4;
/// Time limit of each solve (seconds) and the margin allowed past it.
const TIME_LIMIT: f64 = 4.0;
const TIME_MARGIN: f64 = 3.0;
/// Node limit of each branch-and-bound solve.
const NODE_LIMIT: u64 = 400;
/// Largest number of integer assignments for which `Enumerate` is asked.
const ENUMERATE_LIMIT: u64 = 512;
/// Print the mutant and the answers (set by `FUZZ_ONE`).
static VERBOSE: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

// ---------------------------------------------------------------------------------------------
// Seeds

/// A seed program and what is known about it independently of the solver under test.
#[derive(Clone, Debug)]
struct Seed {
    name: String,
    program: ConeProgram,
    /// Decided status and optimum (user's sense) from an independent source.
    reference: Option<(Status, Option<f64>)>,
}

/// The small CBLIB instances the brief names (all second-order cone programs).
const CBLIB_SEEDS: &[&str] = &[
    "pajtest_maximize",
    "pajtest_soc_equality",
    "pajtest_soc_infeas_bin",
    "pajtest_soc_infeasible",
    "pajtest_soc_optimal",
    "pajtest_soc_unbounded",
    "pajtest_soc_zero",
    "pajtest_socrot_infeasible",
    "pajtest_socrot_optimal",
    "sambal",
    "estein4_A",
    "tls2",
    "pp-n10-d10",
];

fn status_named(name: &str) -> Option<Status> {
    match name {
        "optimal" => Some(Status::Optimal),
        "infeasible" => Some(Status::Infeasible),
        "unbounded" => Some(Status::Unbounded),
        _ => None,
    }
}

fn cblib_seeds() -> Vec<Seed> {
    let Some(dir) = common::cblib_dir("fuzzing random seeds only") else {
        return Vec::new();
    };
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap();
    CBLIB_SEEDS
        .iter()
        .map(|name| {
            let text = std::fs::read_to_string(dir.join(format!("{name}.cbf"))).unwrap();
            let program = read_cbf_with(
                &text,
                &CbfReadOptions {
                    riskcone_comments: false,
                },
            )
            .unwrap();
            let entry = &manifest[*name];
            let status = entry["status"].as_str().and_then(status_named);
            Seed {
                name: (*name).to_string(),
                program,
                reference: status.map(|s| (s, entry["objective"].as_f64())),
            }
        })
        .collect()
}

/// A deterministic stream of numbers in `[0, 1)` (a 64-bit LCG).
struct Lcg(u64);

impl Lcg {
    fn unit(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn int(&mut self, lo: i32, hi: i32) -> i32 {
        lo + (self.unit() * f64::from(hi - lo + 1)).floor() as i32
    }
}

/// A random small MISOCP: continuous variables in `[-4, 4]`, binaries, small general
/// integers, linear rows, second-order cones, a linear objective plus squares.
fn random_program(seed: u64) -> ConeProgram {
    let mut rng = Lcg(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    let mut m = Model::new();
    let mut vars = Vec::new();
    for i in 0..rng.int(1, 3) {
        vars.push(m.add_bounded(&format!("x{i}"), -4.0, 4.0).unwrap());
    }
    for i in 0..rng.int(0, 3) {
        vars.push(m.add_binary(&format!("z{i}")).unwrap());
    }
    for i in 0..rng.int(0, 2) {
        let lo = f64::from(rng.int(-2, 1));
        let width = f64::from(rng.int(1, 3));
        vars.push(m.add_integer(&format!("k{i}"), lo, lo + width).unwrap());
    }
    let form = |rng: &mut Lcg, constant: f64| {
        let mut e = AffExpr::from(constant);
        for v in &vars {
            if rng.unit() < 0.6 {
                e += f64::from(rng.int(-3, 3)) * *v;
            }
        }
        e
    };
    for _ in 0..rng.int(1, 4) {
        let c = f64::from(rng.int(-6, 12)) * 0.5;
        let e = form(&mut rng, c);
        let constraint = match rng.int(0, 9) {
            0..=5 => e.leq(0.0),
            6..=8 => e.geq(0.0),
            _ => e.eq_to(0.0),
        };
        m.add(constraint).unwrap();
    }
    for _ in 0..rng.int(0, 2) {
        let c = f64::from(rng.int(0, 8));
        let t = form(&mut rng, c);
        let xs: Vec<AffExpr> = (0..rng.int(1, 2))
            .map(|_| {
                let c = f64::from(rng.int(-3, 3));
                form(&mut rng, c)
            })
            .collect();
        m.add(norm2(xs).leq(t)).unwrap();
    }
    let linear = form(&mut rng, 0.0);
    let mut squares = QuadExpr::default();
    for _ in 0..rng.int(0, 2) {
        let c = f64::from(rng.int(-3, 3));
        squares = squares + form(&mut rng, c).square();
    }
    if rng.unit() < 0.25 {
        m.maximize(QuadExpr::from(linear) - squares);
    } else {
        m.minimize(squares + linear);
    }
    m.compile().unwrap()
}

fn exact() -> SolveOptions {
    SolveOptions {
        rel_gap: 1e-9,
        abs_gap: 1e-9,
        ..SolveOptions::default()
    }
}

/// Random seeds, with `Enumerate` (every assignment solved by Clarabel: another method) as the
/// reference where it decides.
fn random_seeds(count: u64) -> Vec<Seed> {
    (0..count)
        .map(|s| {
            let program = random_program(s);
            let e = Enumerate::default().solve(&program, &exact()).unwrap();
            let reference = matches!(e.status, Status::Optimal | Status::Infeasible)
                .then_some((e.status, e.objective));
            Seed {
                name: format!("random{s}"),
                program,
                reference,
            }
        })
        .collect()
}

// ---------------------------------------------------------------------------------------------
// An editable program: cone blocks of rows

#[derive(Clone, Debug)]
struct Row {
    entries: Vec<(usize, f64)>,
    b: f64,
    origin: RowOrigin,
}

#[derive(Clone, Debug)]
struct Block {
    cone: Cone,
    rows: Vec<Row>,
}

#[derive(Clone, Debug)]
struct Editable {
    base: ConeProgram,
    blocks: Vec<Block>,
}

fn new_origin() -> RowOrigin {
    RowOrigin {
        statement: 0,
        index: 0,
        tags: RowTags::default(),
    }
}

impl Editable {
    fn from(program: &ConeProgram) -> Self {
        let rows = program.a.rows();
        let mut blocks = Vec::new();
        let mut start = 0;
        for cone in &program.cones {
            let d = cone.dim();
            blocks.push(Block {
                cone: *cone,
                rows: (start..start + d)
                    .map(|r| Row {
                        entries: rows[r].clone(),
                        b: program.b[r],
                        origin: program.rows[r].clone(),
                    })
                    .collect(),
            });
            start += d;
        }
        Editable {
            base: program.clone(),
            blocks,
        }
    }

    fn linear(cone: &Cone) -> bool {
        matches!(cone, Cone::Zero(_) | Cone::Nonnegative(_))
    }

    /// The program, with each variable's recorded bounds and bound rows read off its
    /// single-entry `+-x_j` inequality rows (as the CBF reader and the compiler record them),
    /// so that the records never say more than the rows.
    fn build(&self) -> ConeProgram {
        let n = self.base.n;
        let mut triplets = Vec::new();
        let mut b = Vec::new();
        let mut origins = Vec::new();
        let mut cones = Vec::new();
        let mut variables = self.base.variables.clone();
        for v in &mut variables {
            v.lower = f64::NEG_INFINITY;
            v.upper = f64::INFINITY;
        }
        let mut bound_rows = vec![BoundRows::default(); n];
        for block in &self.blocks {
            let nonnegative = matches!(block.cone, Cone::Nonnegative(_));
            for row in &block.rows {
                let r = b.len();
                triplets.extend(row.entries.iter().map(|&(j, v)| (r, j, v)));
                if nonnegative && row.entries.len() == 1 {
                    let (j, a) = row.entries[0];
                    if a == 1.0 && row.b < variables[j].upper {
                        variables[j].upper = row.b;
                        bound_rows[j].upper = Some(r);
                    } else if a == -1.0 && -row.b > variables[j].lower {
                        variables[j].lower = -row.b;
                        bound_rows[j].lower = Some(r);
                    }
                }
                b.push(row.b);
                origins.push(row.origin.clone());
            }
            cones.push(match block.cone {
                Cone::Zero(_) => Cone::Zero(block.rows.len()),
                Cone::Nonnegative(_) => Cone::Nonnegative(block.rows.len()),
                other => other,
            });
        }
        let mut statements = self.base.statements.clone();
        if statements.is_empty() {
            statements.push(riskcone_dsl::program::StatementInfo {
                label: "fuzz".into(),
                kind: riskcone_dsl::program::StatementKind::Constraint,
            });
        }
        for o in &mut origins {
            o.statement = o.statement.min(statements.len() - 1);
        }
        let p = ConeProgram {
            n,
            p: self.base.p.clone(),
            q: self.base.q.clone(),
            objective_constant: self.base.objective_constant,
            objective_sign: self.base.objective_sign,
            a: CscMatrix::from_triplets(b.len(), n, triplets),
            b,
            cones,
            variables,
            integers: self.base.integers.clone(),
            bound_rows,
            groups: Vec::new(),
            statements,
            rows: origins,
        };
        p.check().unwrap();
        p
    }

    /// `(block, row)` of every row.
    fn row_ids(&self) -> Vec<(usize, usize)> {
        self.blocks
            .iter()
            .enumerate()
            .flat_map(|(k, bl)| (0..bl.rows.len()).map(move |i| (k, i)))
            .collect()
    }

    fn push_linear(&mut self, equality: bool, entries: Vec<(usize, f64)>, b: f64) {
        let cone = if equality {
            Cone::Zero(1)
        } else {
            Cone::Nonnegative(1)
        };
        self.blocks.push(Block {
            cone,
            rows: vec![Row {
                entries,
                b,
                origin: new_origin(),
            }],
        });
    }

    /// Remove every single-entry bound row of column `j` on one side (`lower`), returning the
    /// tightest bound they held.
    fn remove_bound_rows(&mut self, j: usize, lower: bool) -> Option<f64> {
        let mut tightest: Option<f64> = None;
        for block in &mut self.blocks {
            if !matches!(block.cone, Cone::Nonnegative(_)) {
                continue;
            }
            block.rows.retain(|row| {
                let hit = row.entries.len() == 1
                    && row.entries[0].0 == j
                    && (row.entries[0].1 < 0.0) == lower;
                if hit {
                    // a x <= b: x <= b / a (a > 0) or x >= b / a (a < 0).
                    let v = row.b / row.entries[0].1;
                    tightest = Some(match tightest {
                        None => v,
                        Some(t) if lower => t.max(v),
                        Some(t) => t.min(v),
                    });
                }
                !hit
            });
        }
        tightest
    }

    fn set_bound(&mut self, j: usize, lower: bool, value: f64) {
        if lower {
            self.push_linear(false, vec![(j, -1.0)], -value);
        } else {
            self.push_linear(false, vec![(j, 1.0)], value);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Mutations

/// How a mutation changes the feasible set, as far as the mutation alone tells.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum SetChange {
    Same,
    /// Every feasible point of the seed stays feasible.
    Larger,
    /// Every feasible point of the mutant was feasible for the seed.
    Smaller,
    Unknown,
}

impl SetChange {
    fn then(self, next: SetChange) -> SetChange {
        use SetChange::*;
        match (self, next) {
            (Same, x) | (x, Same) => x,
            (Larger, Larger) => Larger,
            (Smaller, Smaller) => Smaller,
            _ => Unknown,
        }
    }
}

/// The effect of the mutations applied so far.
#[derive(Clone, Copy, Debug)]
struct Effect {
    set: SetChange,
    /// The objective is the seed's (on the points both programs share).
    same_objective: bool,
}

/// One mutation, decoded from `(kind, a, b, k)` with the indices taken modulo the sizes.
#[derive(Clone, Copy, Debug)]
struct Gene {
    kind: u8,
    a: u32,
    b: u32,
    k: i8,
}

const KINDS: u8 = 15;

fn kind_name(kind: u8) -> &'static str {
    [
        "scale_row",
        "scale_column",
        "extreme_coefficient",
        "widen_integer",
        "narrow_integer",
        "flip_integer",
        "infinite_integer_bound",
        "huge_bound_row",
        "drop_row",
        "duplicate_row",
        "negate_objective",
        "empty_or_zero_cone",
        "remove_all_variables",
        "fix_integers",
        "redundant_equality",
    ][usize::from(kind % KINDS)]
}

fn pick<T: Copy>(items: &[T], i: u32) -> Option<T> {
    (!items.is_empty()).then(|| items[i as usize % items.len()])
}

/// Apply one mutation to `e`; returns how it changes the feasible set and objective (`None`
/// when it did not apply, e.g. no integer to fix).
fn mutate(e: &mut Editable, g: Gene) -> Option<Effect> {
    let same = Effect {
        set: SetChange::Same,
        same_objective: true,
    };
    let n = e.base.n;
    let integers = e.base.integers.clone();
    let continuous: Vec<usize> = (0..n).filter(|j| !integers.contains(j)).collect();
    let power = |k: i8| 10f64.powi(i32::from(k.unsigned_abs() % 13) * i32::from(k.signum()));
    match g.kind % KINDS {
        0 => {
            // Scale a linear row (or a whole nonlinear cone block) by 10^k, k in -12..=12: the
            // feasible set is unchanged.
            let (k, i) = pick(&e.row_ids(), g.a)?;
            let c = power(g.k);
            let block = &mut e.blocks[k];
            let rows: Vec<usize> = if Editable::linear(&block.cone) {
                vec![i]
            } else {
                (0..block.rows.len()).collect()
            };
            // An equality row may be negated as well.
            let sign = if matches!(block.cone, Cone::Zero(_)) && g.b % 2 == 1 {
                -1.0
            } else {
                1.0
            };
            for r in rows {
                let row = &mut block.rows[r];
                row.entries.iter_mut().for_each(|(_, v)| *v *= sign * c);
                row.b *= sign * c;
            }
            Some(same)
        }
        1 => {
            // x_j = c y_j for a continuous column, c = 10^k with k in -12..=12: the same
            // optimum. (Until the solvers scaled such columns back, from 1e-9 down a `Solved`
            // Clarabel answer taken at its word gave wrong answers: `pajtest_soc_unbounded`
            // scaled by 1e-12 came back `optimal`.)
            let j = pick(&continuous, g.a)?;
            let c = 10f64.powi(i32::from(g.k % 13));
            for block in &mut e.blocks {
                for row in &mut block.rows {
                    for (col, v) in &mut row.entries {
                        if *col == j {
                            *v *= c;
                        }
                    }
                }
            }
            e.base.q[j] *= c;
            let mut p: Vec<(usize, usize, f64)> = e.base.p.triplets().collect();
            for (r, col, v) in &mut p {
                if *r == j {
                    *v *= c;
                }
                if *col == j {
                    *v *= c;
                }
            }
            e.base.p = CscMatrix::from_triplets(n, n, p);
            Some(same)
        }
        2 => {
            // One coefficient of A (or of b) set to an extreme value.
            let values = [1e12, 1e15, 1e-12, -1e12, -1e15, 1e9];
            let value = values[g.b as usize % values.len()];
            let (k, i) = pick(&e.row_ids(), g.a)?;
            let row = &mut e.blocks[k].rows[i];
            if n == 0 || g.k % 3 == 0 {
                row.b = value;
            } else {
                let j = (g.k.unsigned_abs() as usize) % n;
                match row.entries.iter_mut().find(|(c, _)| *c == j) {
                    Some((_, v)) => *v = value,
                    None => row.entries.push((j, value)),
                }
            }
            Some(Effect {
                set: SetChange::Unknown,
                same_objective: true,
            })
        }
        3..=6 | 13 => {
            let j = pick(&integers, g.a)?;
            let lo = e.remove_bound_rows(j, true);
            let hi = e.remove_bound_rows(j, false);
            let width = f64::from(g.b % 4);
            let set = match g.kind % KINDS {
                3 => {
                    // Widen each finite side by 1 to 1e6.
                    let by = [1.0, 3.0, 1e3, 1e6][g.b as usize % 4];
                    if let Some(l) = lo {
                        e.set_bound(j, true, (l - by).floor());
                    }
                    if let Some(u) = hi {
                        e.set_bound(j, false, (u + by).ceil());
                    }
                    SetChange::Larger
                }
                4 => {
                    // Narrow: an infinite side gets a finite bound, a finite one moves in.
                    // (An empty range stays empty: no clamping of `u` up to `l`.)
                    let l = lo.map_or(-f64::from(g.k.unsigned_abs() % 5), |l| l.ceil() + 1.0);
                    let u = hi.map_or(l + width, |u| u.floor() - 1.0);
                    e.set_bound(j, true, l);
                    e.set_bound(j, false, u);
                    SetChange::Smaller
                }
                5 => {
                    // Flip: lower above upper, nothing is feasible.
                    let l = lo.unwrap_or(0.0);
                    let u = hi.unwrap_or(l + width);
                    e.set_bound(j, true, u.max(l) + 1.0);
                    e.set_bound(j, false, l.min(u));
                    SetChange::Smaller
                }
                6 => {
                    // Make one side infinite (a relaxation).
                    if g.b % 2 == 0 {
                        if let Some(u) = hi {
                            e.set_bound(j, false, u);
                        }
                    } else if let Some(l) = lo {
                        e.set_bound(j, true, l);
                    }
                    SetChange::Larger
                }
                _ => {
                    // Fix every integer at a value in (or just outside) its range.
                    let mut all = vec![(j, lo, hi)];
                    for &i in integers.iter().filter(|&&i| i != j) {
                        all.push((
                            i,
                            e.remove_bound_rows(i, true),
                            e.remove_bound_rows(i, false),
                        ));
                    }
                    for (idx, (i, lo, hi)) in all.into_iter().enumerate() {
                        if let (Some(l), Some(u)) = (lo, hi) {
                            if l > u {
                                // Already empty: fixing inside would enlarge the set.
                                e.set_bound(i, true, l);
                                e.set_bound(i, false, u);
                                continue;
                            }
                        }
                        let base = lo.or(hi).unwrap_or(0.0).round();
                        let span = match (lo, hi) {
                            (Some(l), Some(u)) => (u - l).max(0.0),
                            _ => 3.0,
                        };
                        let step = ((g.b as usize + 7 * idx) % 5) as f64;
                        let v = if lo.is_some() {
                            base + step.min(span)
                        } else {
                            base - step.min(span)
                        };
                        e.set_bound(i, true, v);
                        e.set_bound(i, false, v);
                    }
                    SetChange::Smaller
                }
            };
            Some(Effect {
                set,
                same_objective: true,
            })
        }
        7 => {
            // x_j >= -5e10 or x_j <= 5e10 (a far bound, as a row with a coefficient).
            if n == 0 {
                return None;
            }
            let j = g.a as usize % n;
            let big = [5e10, 5e9, 1e12][g.b as usize % 3];
            let scale = [1.0, 2.0, 0.5][(g.k.unsigned_abs() % 3) as usize];
            if g.k >= 0 {
                e.push_linear(false, vec![(j, -scale)], big * scale);
            } else {
                e.push_linear(false, vec![(j, scale)], big * scale);
            }
            Some(Effect {
                set: SetChange::Smaller,
                same_objective: true,
            })
        }
        8 => {
            // Drop a linear row or a whole cone block: a relaxation.
            let (k, i) = pick(&e.row_ids(), g.a)?;
            if Editable::linear(&e.blocks[k].cone) {
                e.blocks[k].rows.remove(i);
            } else {
                e.blocks.remove(k);
            }
            Some(Effect {
                set: SetChange::Larger,
                same_objective: true,
            })
        }
        9 => {
            // Duplicate a linear row (into its own block, or into the same block) or a block.
            let (k, i) = pick(&e.row_ids(), g.a)?;
            let block = e.blocks[k].clone();
            if Editable::linear(&block.cone) {
                let row = block.rows[i].clone();
                if g.b % 2 == 0 {
                    e.blocks[k].rows.insert(i, row);
                } else {
                    e.blocks.push(Block {
                        cone: block.cone,
                        rows: vec![row],
                    });
                }
            } else {
                e.blocks.push(block);
            }
            Some(same)
        }
        10 => {
            // Negate the objective (only a linear one: a negated convex quadratic is not convex).
            if e.base.p.nnz() > 0 {
                return None;
            }
            e.base.q.iter_mut().for_each(|v| *v = -*v);
            e.base.objective_constant = -e.base.objective_constant;
            Some(Effect {
                set: SetChange::Same,
                same_objective: false,
            })
        }
        11 => {
            // A zero-size cone somewhere (nothing changes), or an empty constant cone
            // (nothing is feasible).
            let at = g.a as usize % (e.blocks.len() + 1);
            let (cone, rows) = match g.b % 5 {
                0 => (Cone::Zero(0), vec![]),
                1 => (Cone::Nonnegative(0), vec![]),
                2 => (Cone::SecondOrder(0), vec![]),
                3 => (Cone::SecondOrder(2), vec![-1.0, 0.0]),
                _ => (Cone::Nonnegative(1), vec![-1e-3]),
            };
            let empty = !rows.is_empty();
            e.blocks.insert(
                at,
                Block {
                    cone,
                    rows: rows
                        .into_iter()
                        .map(|b| Row {
                            entries: vec![],
                            b,
                            origin: new_origin(),
                        })
                        .collect(),
                },
            );
            Some(Effect {
                set: if empty {
                    SetChange::Smaller
                } else {
                    SetChange::Same
                },
                same_objective: true,
            })
        }
        12 => {
            // Remove every variable (each row keeps its right-hand side).
            for block in &mut e.blocks {
                for row in &mut block.rows {
                    row.entries.clear();
                }
            }
            e.base.n = 0;
            e.base.p = CscMatrix::zeros(0, 0);
            e.base.q.clear();
            e.base.variables.clear();
            e.base.integers.clear();
            e.base.bound_rows.clear();
            Some(Effect {
                set: SetChange::Unknown,
                same_objective: false,
            })
        }
        _ => {
            // A redundant equality: the sum of two equality rows, or an equality row again
            // with a multiple of another added; a redundant inequality (b loosened) without
            // equalities.
            let eqs: Vec<(usize, usize)> = e
                .row_ids()
                .into_iter()
                .filter(|&(k, _)| matches!(e.blocks[k].cone, Cone::Zero(_)))
                .collect();
            if let (Some(r1), Some(r2)) = (pick(&eqs, g.a), pick(&eqs, g.b)) {
                let c = f64::from(g.k) / 4.0;
                let (a1, a2) = (&e.blocks[r1.0].rows[r1.1], &e.blocks[r2.0].rows[r2.1]);
                let mut entries: BTreeMap<usize, f64> = BTreeMap::new();
                for &(j, v) in &a1.entries {
                    *entries.entry(j).or_default() += v;
                }
                for &(j, v) in &a2.entries {
                    *entries.entry(j).or_default() += c * v;
                }
                let b = a1.b + c * a2.b;
                e.push_linear(true, entries.into_iter().collect(), b);
            } else {
                let ineqs: Vec<(usize, usize)> = e
                    .row_ids()
                    .into_iter()
                    .filter(|&(k, _)| matches!(e.blocks[k].cone, Cone::Nonnegative(_)))
                    .collect();
                let (k, i) = pick(&ineqs, g.a)?;
                let row = e.blocks[k].rows[i].clone();
                e.push_linear(false, row.entries, row.b + 1.0 + row.b.abs());
            }
            Some(same)
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Independent checks

/// The largest relative violation of `x` on `p`'s rows and cones (integrality apart): per row
/// `violation / max(1, |b_r|, sum_j |A_rj x_j|)`, the largest over a cone block's rows for a
/// second-order block. Only the cones the seeds use are handled.
fn violation(p: &ConeProgram, x: &[f64]) -> f64 {
    if x.len() != p.n || x.iter().any(|v| !v.is_finite()) {
        return f64::INFINITY;
    }
    let mut ax = vec![0.0; p.m()];
    let mut size = vec![0.0; p.m()];
    for (r, c, v) in p.a.triplets() {
        ax[r] += v * x[c];
        size[r] += (v * x[c]).abs();
    }
    let s: Vec<f64> = (0..p.m()).map(|r| p.b[r] - ax[r]).collect();
    let scale: Vec<f64> = (0..p.m())
        .map(|r| 1f64.max(p.b[r].abs()).max(size[r]))
        .collect();
    let mut worst = 0.0f64;
    let mut start = 0;
    for cone in &p.cones {
        let rows = start..start + cone.dim();
        start = rows.end;
        match cone {
            Cone::Zero(_) => {
                for r in rows {
                    worst = worst.max(s[r].abs() / scale[r]);
                }
            }
            Cone::Nonnegative(_) => {
                for r in rows {
                    worst = worst.max(-s[r] / scale[r]);
                }
            }
            Cone::SecondOrder(d) => {
                if *d == 0 {
                    continue;
                }
                let head = s[rows.start];
                let tail = s[rows.start + 1..rows.end]
                    .iter()
                    .map(|v| v * v)
                    .sum::<f64>()
                    .sqrt();
                let block = rows.map(|r| scale[r]).fold(1.0f64, f64::max);
                worst = worst.max((tail - head) / block);
            }
            other => panic!("the fuzzer's seeds have no {other:?} cone"),
        }
    }
    worst
}

fn integral(p: &ConeProgram, x: &[f64], tol: f64) -> bool {
    p.integers
        .iter()
        .all(|&j| (x[j] - x[j].round()).abs() <= tol)
}

/// `sign * (1/2 x'Px + q'x + c)`.
fn objective(p: &ConeProgram, x: &[f64]) -> f64 {
    let mut value = p.objective_constant;
    for (r, c, v) in p.p.triplets() {
        value += if r == c { 0.5 } else { 1.0 } * v * x[r] * x[c];
    }
    value += p.q.iter().zip(x).map(|(a, b)| a * b).sum::<f64>();
    p.objective_sign * value
}

/// A checked improving ray: `-A d` in the recession cone of `K` (to `1e-6` of the terms),
/// `P d = 0`, `q'd < 0` in the minimisation data, integer entries integral.
fn ray_passes(p: &ConeProgram, d: &[f64]) -> bool {
    if d.len() != p.n || d.iter().any(|v| !v.is_finite()) {
        return false;
    }
    let largest = d.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if largest == 0.0 {
        return false;
    }
    let mut ad = vec![0.0; p.m()];
    let mut size = vec![0.0; p.m()];
    for (r, c, v) in p.a.triplets() {
        ad[r] -= v * d[c];
        size[r] += (v * d[c]).abs();
    }
    let tol = |r: usize| 1e-6 * size[r].max(1e-9 * largest);
    let mut start = 0;
    for cone in &p.cones {
        let rows = start..start + cone.dim();
        start = rows.end;
        let ok = match cone {
            Cone::Zero(_) => rows.clone().all(|r| ad[r].abs() <= tol(r)),
            Cone::Nonnegative(_) => rows.clone().all(|r| ad[r] >= -tol(r)),
            Cone::SecondOrder(0) => true,
            Cone::SecondOrder(_) => {
                let tail = ad[rows.start + 1..rows.end]
                    .iter()
                    .map(|v| v * v)
                    .sum::<f64>()
                    .sqrt();
                let t = rows.clone().map(tol).fold(0.0, f64::max);
                tail - ad[rows.start] <= t
            }
            _ => false,
        };
        if !ok {
            return false;
        }
    }
    let pd = {
        let mut y = vec![0.0; p.n];
        for (r, c, v) in p.p.triplets() {
            y[r] += v * d[c];
            if r != c {
                y[c] += v * d[r];
            }
        }
        y
    };
    let qd: f64 = p.q.iter().zip(d).map(|(a, b)| a * b).sum();
    let qsize: f64 = p.q.iter().zip(d).map(|(a, b)| (a * b).abs()).sum();
    pd.iter().all(|v| v.abs() <= 1e-6 * largest)
        && qd < -1e-9 * qsize.max(1e-12)
        && integral(p, d, 0.0)
}

/// Decided statuses.
fn decided(s: Status) -> bool {
    matches!(s, Status::Optimal | Status::Infeasible | Status::Unbounded)
}

/// Minimisation-sense value.
fn min_sense(p: &ConeProgram, v: f64) -> f64 {
    p.objective_sign * v
}

/// Tolerance on a comparison of optima around `v`.
fn slack(v: f64) -> f64 {
    1e-5 * v.abs().max(1.0)
}

/// What one solver said, checked on the mutant; returns its decided status and optimum.
fn check_solution(
    who: &str,
    p: &ConeProgram,
    sol: &riskcone::backends::Solution,
    seed: &Seed,
    effect: Effect,
) -> Result<(), String> {
    let fail = |msg: String| {
        Err(format!(
            "{who}: {msg} ({:?} obj {:?} bound {:?})",
            sol.status, sol.objective, sol.bound
        ))
    };
    match sol.status {
        Status::Optimal | Status::AlmostOptimal => {
            let tol = if sol.status == Status::Optimal {
                POINT_TOL
            } else {
                ALMOST_TOL
            };
            let v = violation(p, &sol.x);
            if v.is_nan() || v > tol {
                return fail(format!("point violates the program by {v:e} (relative)"));
            }
            if !integral(p, &sol.x, 1e-6) {
                return fail("point not integral".into());
            }
            let Some(obj) = sol.objective else {
                return fail("no objective".into());
            };
            let at = objective(p, &sol.x);
            if (obj - at).abs() > 1e-9 * at.abs().max(1.0) {
                return fail(format!("objective {obj} but the point gives {at}"));
            }
            if let Some(bound) = sol.bound {
                // A point feasible to the tolerance may lie a little below a bound proven for
                // exactly feasible points (seen at 1.6e-7 relative on a row scaled by 1e-12).
                if min_sense(p, bound) > min_sense(p, obj) + 1e-6 * obj.abs().max(1.0) {
                    return fail("bound beyond the objective".into());
                }
            }
        }
        Status::Unbounded => {
            if violation(p, &sol.x) > POINT_TOL || !integral(p, &sol.x, 1e-6) {
                return fail("unbounded without a feasible point".into());
            }
            if !ray_passes(p, &sol.ray) {
                return fail(format!("the ray does not pass: {:?}", sol.ray));
            }
        }
        _ => {
            if sol.has_point() && (violation(p, &sol.x) > ALMOST_TOL || !integral(p, &sol.x, 1e-6))
            {
                return fail("a limit status with an infeasible point".into());
            }
        }
    }
    // Against the seed's reference.
    let Some((ref_status, ref_obj)) = seed.reference else {
        return Ok(());
    };
    let set = effect.set;
    let seed_feasible = matches!(ref_status, Status::Optimal | Status::Unbounded);
    if sol.status == Status::Infeasible
        && seed_feasible
        && matches!(set, SetChange::Same | SetChange::Larger)
    {
        return fail(format!(
            "infeasible, but the seed is {ref_status:?} and the set only grew"
        ));
    }
    if matches!(sol.status, Status::Optimal | Status::Unbounded)
        && ref_status == Status::Infeasible
        && matches!(set, SetChange::Same | SetChange::Smaller)
    {
        return fail("feasible, but the seed is infeasible and the set only shrank".into());
    }
    if !effect.same_objective {
        return Ok(());
    }
    if sol.status == Status::Optimal
        && ref_status == Status::Unbounded
        && matches!(set, SetChange::Same | SetChange::Larger)
    {
        return fail("optimal, but the seed is unbounded and the set only grew".into());
    }
    if let (Status::Optimal, Some(r)) = (ref_status, ref_obj) {
        let r = min_sense(p, r);
        // Every point of the seed is feasible here: no proven bound may exceed its optimum.
        if matches!(set, SetChange::Same | SetChange::Larger) {
            if let Some(b) = sol.bound {
                if min_sense(p, b) > r + slack(r) {
                    return fail(format!("bound above the seed's optimum {r}"));
                }
            }
            if sol.status == Status::Unbounded && set == SetChange::Same {
                return fail(format!("unbounded, but the seed's optimum is {r}"));
            }
        }
        // Every point here was feasible for the seed: none may beat its optimum (to the
        // tolerance of points checked on a rescaled program).
        if matches!(set, SetChange::Same | SetChange::Smaller) && sol.status == Status::Optimal {
            let o = min_sense(p, sol.objective.unwrap_or(f64::NAN));
            if o < r - slack(r) && violation(&seed.program, &sol.x) <= POINT_TOL {
                return fail(format!("objective below the seed's optimum {r}"));
            }
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// The fuzzer

/// Counts per mutation kind and outcome, printed at the end.
#[derive(Default)]
struct Tally {
    by_kind: BTreeMap<&'static str, usize>,
    by_status: BTreeMap<String, usize>,
    enumerated: usize,
    continuous: usize,
}

fn options() -> SolveOptions {
    SolveOptions {
        time_limit: Some(TIME_LIMIT),
        node_limit: Some(NODE_LIMIT),
        rel_gap: 1e-6,
        ..SolveOptions::default()
    }
}

fn assignments(p: &ConeProgram) -> Option<u64> {
    let mut count: u64 = 1;
    for &j in &p.integers {
        let v = &p.variables[j];
        if !(v.lower.is_finite() && v.upper.is_finite()) {
            return None;
        }
        let size = (v.upper.floor() - v.lower.ceil() + 1.0).max(0.0);
        count = count.checked_mul(size.min(1e9) as u64)?;
    }
    Some(count)
}

/// Solve with a panic guard and the clock.
fn run(
    who: &str,
    solver: &dyn Solver,
    p: &ConeProgram,
) -> Result<Option<riskcone::backends::Solution>, String> {
    let start = Instant::now();
    let out = catch_unwind(AssertUnwindSafe(|| solver.solve(p, &options())));
    let took = start.elapsed().as_secs_f64();
    let result = out.map_err(|e| {
        let msg = e
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_default();
        format!("{who} panicked: {msg}")
    })?;
    if took > TIME_LIMIT + TIME_MARGIN {
        return Err(format!("{who} took {took:.1} s (limit {TIME_LIMIT} s)"));
    }
    // An error (a program it refuses) is an honest answer.
    Ok(result.ok())
}

fn check_case(
    seeds: &[Seed],
    which: usize,
    genes: &[Gene],
    tally: &Mutex<Tally>,
) -> Result<(), TestCaseError> {
    let seed = &seeds[which % seeds.len()];
    let mut e = Editable::from(&seed.program);
    let mut effect = Effect {
        set: SetChange::Same,
        same_objective: true,
    };
    let mut applied = Vec::new();
    for &g in genes {
        if let Some(x) = mutate(&mut e, g) {
            effect = Effect {
                set: effect.set.then(x.set),
                same_objective: effect.same_objective && x.same_objective,
            };
            applied.push(kind_name(g.kind));
        }
    }
    let p = e.build();
    if VERBOSE.load(std::sync::atomic::Ordering::Relaxed) {
        eprintln!("{}", riskcone::cbf::to_cbf_string(&p).unwrap());
    }
    let context = || format!("seed {} mutations {applied:?} effect {effect:?}", seed.name);
    let bnb = run("bnb", &BranchAndBound::new(), &p)
        .map_err(|m| TestCaseError::fail(format!("{m}; {}", context())))?;
    let mut statuses = Vec::new();
    if let Some(sol) = &bnb {
        if VERBOSE.load(std::sync::atomic::Ordering::Relaxed) {
            eprintln!("bnb: {sol:?}");
        }
        check_solution("bnb", &p, sol, seed, effect)
            .map_err(|m| TestCaseError::fail(format!("{m}; {}", context())))?;
        statuses.push(("bnb", sol.status, sol.objective));
    }
    let mut t = tally.lock().unwrap();
    for k in &applied {
        *t.by_kind.entry(k).or_default() += 1;
    }
    *t.by_status
        .entry(
            bnb.as_ref()
                .map_or("error".into(), |s| s.status.as_str().to_string()),
        )
        .or_default() += 1;
    drop(t);
    if p.integers.is_empty() {
        tally.lock().unwrap().continuous += 1;
        let c = run("clarabel", &Clarabel, &p)
            .map_err(|m| TestCaseError::fail(format!("{m}; {}", context())))?;
        if let Some(sol) = &c {
            check_solution("clarabel", &p, sol, seed, effect)
                .map_err(|m| TestCaseError::fail(format!("{m}; {}", context())))?;
            statuses.push(("clarabel", sol.status, sol.objective));
        }
    }
    if assignments(&p).is_some_and(|c| c <= ENUMERATE_LIMIT) {
        let en = Enumerate::default().solve(&p, &exact());
        if let Ok(en) = en {
            tally.lock().unwrap().enumerated += 1;
            if VERBOSE.load(std::sync::atomic::Ordering::Relaxed) {
                eprintln!("enumerate: {en:?}");
            }
            // The oracle's own point is checked too, so that a disagreement names the culprit.
            if en.status == Status::Optimal {
                check_solution("enumerate", &p, &en, seed, effect)
                    .map_err(|m| TestCaseError::fail(format!("{m}; {}", context())))?;
            }
            for &(who, status, obj) in &statuses {
                if decided(status) && decided(en.status) {
                    prop_assert_eq!(status, en.status, "{} vs Enumerate; {}", who, context());
                    if status == Status::Optimal {
                        let (a, b) = (obj.unwrap(), en.objective.unwrap());
                        prop_assert!(
                            (a - b).abs() <= slack(b),
                            "{} {} vs Enumerate {}; {}",
                            who,
                            a,
                            b,
                            context()
                        );
                    }
                }
            }
        }
    }
    Ok(())
}

fn gene() -> impl Strategy<Value = Gene> {
    (0..KINDS, any::<u32>(), any::<u32>(), any::<i8>()).prop_map(|(kind, a, b, k)| Gene {
        kind,
        a,
        b,
        k,
    })
}

fn fuzz(cases: u32, rng_seed: u64, random: u64) {
    let mut seeds = cblib_seeds();
    seeds.extend(random_seeds(random));
    let tally = Mutex::new(Tally::default());
    let mut runner = TestRunner::new(Config {
        cases,
        rng_seed: RngSeed::Fixed(rng_seed),
        failure_persistence: None,
        max_shrink_iters: 200,
        ..Config::default()
    });
    if let Ok(case) = std::env::var("FUZZ_ONE") {
        // FUZZ_ONE="seed:kind,a,b,k:kind,a,b,k" replays one case from a FUZZ_LIST line, verbosely.
        let mut parts = case.split(':');
        let which: usize = parts.next().unwrap().parse().unwrap();
        let genes: Vec<Gene> = parts
            .map(|g| {
                let v: Vec<i64> = g.split(',').map(|x| x.trim().parse().unwrap()).collect();
                Gene {
                    kind: v[0] as u8,
                    a: v[1] as u32,
                    b: v[2] as u32,
                    k: v[3] as i8,
                }
            })
            .collect();
        VERBOSE.store(true, std::sync::atomic::Ordering::Relaxed);
        let out = check_case(&seeds, which, &genes, &tally);
        panic!("replayed: {out:?}");
    }
    let start = Instant::now();
    let strategy = (0..seeds.len(), prop::collection::vec(gene(), 1..=3));
    // FUZZ_LIST=1 lists every failing case instead of stopping at (and shrinking) the first.
    let list = std::env::var_os("FUZZ_LIST").is_some();
    let result = runner.run(&strategy, |(which, genes)| {
        let out = check_case(&seeds, which, &genes, &tally);
        if list {
            if let Err(e) = &out {
                eprintln!("FAIL {which} {genes:?}: {e}");
            }
            return Ok(());
        }
        out
    });
    let t = tally.into_inner().unwrap();
    eprintln!(
        "{cases} cases on {} seeds in {:.1} s; {} continuous, {} also enumerated",
        seeds.len(),
        start.elapsed().as_secs_f64(),
        t.continuous,
        t.enumerated
    );
    eprintln!("mutations: {:?}", t.by_kind);
    eprintln!("bnb statuses: {:?}", t.by_status);
    if let Err(e) = result {
        panic!("{e}");
    }
}

#[test]
fn fuzz_mutated_programs() {
    fuzz(300, 0xf022_5eed, 8);
}

#[test]
#[ignore]
fn fuzz_mutated_programs_long() {
    fuzz(3000, 0xf022_1000, 24);
}
