//! Exponential, power and PSD cones end to end: CBF text in each cone's convention, read into
//! riskcone's (Clarabel's) conventions, solved by Clarabel, branch and bound and `Enumerate`,
//! against answers worked out by hand; the three public instances with these cones against
//! their published references; and the round trips through the writer.
//!
//! The public instances live in `../shared/cblib/` (override with `RISKCONE_CBLIB`); when the
//! folder is absent the instance tests pass with a note, except under `CI=true`.

mod common;
use nalgebra::DMatrix;
use riskcone_backends::{BranchAndBound, Clarabel, Enumerate, SolveOptions, Solver, Status};
use riskcone_cbf::{read_cbf, read_cbf_with, to_cbf_string, CbfReadOptions};
use riskcone_dsl::compile::reachability::propagate;
use riskcone_dsl::program::BoundRows;
use riskcone_dsl::var::{VarKind, VariableInfo};
use riskcone_dsl::{Cone, ConeProgram, CscMatrix};
use std::f64::consts::{E, SQRT_2};
use std::path::PathBuf;

fn plain() -> CbfReadOptions {
    CbfReadOptions {
        riskcone_comments: false,
    }
}

/// Solve with Clarabel and with branch and bound; both must agree on an optimal objective.
fn solve_both(program: &ConeProgram) -> (f64, Vec<f64>) {
    let options = SolveOptions::default();
    let c = Clarabel.solve(program, &options).expect("Clarabel");
    assert_eq!(c.status, Status::Optimal);
    let b = BranchAndBound::new()
        .solve(program, &options)
        .expect("branch and bound");
    assert_eq!(b.status, Status::Optimal);
    let (vc, vb) = (c.objective.unwrap(), b.objective.unwrap());
    assert!((vc - vb).abs() <= 1e-7 * (1.0 + vc.abs()), "{vc} vs {vb}");
    (vc, c.x)
}

fn assert_close(found: f64, expected: f64, rel: f64, what: &str) {
    assert!(
        (found - expected).abs() <= rel * expected.abs().max(1.0),
        "{what}: found {found}, expected {expected}"
    );
}

/// Every file here reads, writes and reads back to the same program, with and without the
/// records.
fn assert_round_trips(program: &ConeProgram) {
    let text = to_cbf_string(program).expect("write");
    assert_eq!(&read_cbf(&text).expect("read back"), program, "{text}");
    let again = read_cbf_with(&text, &plain()).expect("read back plain");
    assert_eq!(again.cones, program.cones);
    assert_eq!(again.a, program.a);
    assert_eq!(again.b, program.b);
}

const HEAD: &str = "VER\n3\n";

/// Each case: a CBF file whose optimum follows from the definition of its cone, so that a
/// wrong order, sign or scaling in the reader gives a different number.
fn closed_form_cases() -> Vec<(&'static str, String, f64)> {
    vec![
        // CBF's EXP is (x1, x2, x3) with x1 >= x2 exp(x3 / x2): min x0 over (x0, 1, 1) is e.
        // (Read in Clarabel's order, 1 * e^x0 <= 1 would make it unbounded below.)
        (
            "EXP rows",
            format!(
                "{HEAD}OBJSENSE\nMIN\nVAR\n1 1\nF 1\nCON\n3 1\nEXP 3\nOBJACOORD\n1\n0 1.0\n\
                 ACOORD\n1\n0 0 1.0\nBCOORD\n2\n1 1.0\n2 1.0\n"
            ),
            E,
        ),
        // EXP on variables: (x0, x1, x2) in EXP with x1 = 1, x2 = 2: min x0 = e^2.
        (
            "EXP variables",
            format!(
                "{HEAD}OBJSENSE\nMIN\nVAR\n3 1\nEXP 3\nCON\n2 1\nL= 2\nOBJACOORD\n1\n0 1.0\n\
                 ACOORD\n2\n0 1 1.0\n1 2 1.0\nBCOORD\n2\n0 -1.0\n1 -2.0\n"
            ),
            E * E,
        ),
        // EXP* is (x1, x2, x3) with x1 >= -x3 e^-1 exp(x2 / x3), x3 <= 0: over (x0, 2, -1),
        // min x0 = e^-1 e^-2 = e^-3.
        (
            "EXP* rows",
            format!(
                "{HEAD}OBJSENSE\nMIN\nVAR\n1 1\nF 1\nCON\n3 1\nEXP* 3\nOBJACOORD\n1\n0 1.0\n\
                 ACOORD\n1\n0 0 1.0\nBCOORD\n2\n1 2.0\n2 -1.0\n"
            ),
            (-3.0f64).exp(),
        ),
        // POWCONES (1, 3): alpha = 1/4, x1^(1/4) x2^(3/4) >= |x3|. Over (16, 1, x0), max x0 is
        // 16^(1/4) = 2 (with the parameters swapped it would be 16^(3/4) = 8).
        (
            "POW rows",
            format!(
                "{HEAD}POWCONES\n1 2\n2\n1.0\n3.0\nOBJSENSE\nMAX\nVAR\n1 1\nF 1\nCON\n3 1\n\
                 @0:POW 3\nOBJACOORD\n1\n0 1.0\nACOORD\n1\n2 0 1.0\nBCOORD\n2\n0 16.0\n1 1.0\n"
            ),
            2.0,
        ),
        // POW* with the same parameters: (x1 / a)^a (x2 / (1 - a))^(1 - a) >= |x3|; over
        // (4, 0.75, x0), max x0 = 16^(1/4) 1^(3/4) = 2.
        (
            "POW* rows",
            format!(
                "{HEAD}POW*CONES\n1 2\n2\n1.0\n3.0\nOBJSENSE\nMAX\nVAR\n1 1\nF 1\nCON\n3 1\n\
                 @0:POW* 3\nOBJACOORD\n1\n0 1.0\nACOORD\n1\n2 0 1.0\nBCOORD\n2\n0 4.0\n1 0.75\n"
            ),
            2.0,
        ),
        // PSDCON [[1, y], [y, 1]] >= 0: max y = 1 (a wrong off-diagonal scaling gives sqrt2 or
        // 1/sqrt2).
        (
            "PSDCON off-diagonal",
            format!(
                "{HEAD}OBJSENSE\nMAX\nVAR\n1 1\nF 1\nPSDCON\n1\n2\nOBJACOORD\n1\n0 1.0\n\
                 HCOORD\n1\n0 0 1 0 1.0\nDCOORD\n2\n0 0 0 1.0\n0 1 1 1.0\n"
            ),
            1.0,
        ),
        // PSDCON t I - A >= 0 with A = [[2, 1, 0], [1, 2, 1], [0, 1, 2]]: min t = lambda_max(A)
        // = 2 + sqrt2 (the eigenvalues of this tridiagonal matrix are 2 - sqrt2, 2, 2 + sqrt2);
        // the entries are given in the upper triangle, as Pajarito's files do.
        (
            "PSDCON eigenvalue",
            format!(
                "{HEAD}OBJSENSE\nMIN\nVAR\n1 1\nF 1\nPSDCON\n1\n3\nOBJACOORD\n1\n0 1.0\n\
                 HCOORD\n3\n0 0 0 0 1.0\n0 0 1 1 1.0\n0 0 2 2 1.0\nDCOORD\n5\n0 0 0 -2.0\n\
                 0 1 1 -2.0\n0 2 2 -2.0\n0 0 1 -1.0\n0 1 2 -1.0\n"
            ),
            2.0 + SQRT_2,
        ),
        // PSDVAR X (2 x 2), trace X = 1, max <C, X> with C = [[1, 2], [2, 1]]: lambda_max(C) = 3.
        // OBJFCOORD lists C_10 = 2 once, which counts twice in <C, X>; FCOORD gives the trace.
        (
            "PSDVAR",
            format!(
                "{HEAD}OBJSENSE\nMAX\nPSDVAR\n1\n2\nCON\n1 1\nL= 1\nOBJFCOORD\n3\n0 0 0 1.0\n\
                 0 1 1 1.0\n0 1 0 2.0\nFCOORD\n2\n0 0 0 0 1.0\n0 0 1 1 1.0\nBCOORD\n1\n0 -1.0\n"
            ),
            3.0,
        ),
        // PSDVAR and scalars together: X (2 x 2) with X_00 = x0, X_11 = 1, max 2 X_10 - x0:
        // [[x0, y], [y, 1]] >= 0 is y^2 <= x0; max 2y - y^2 = 1 at y = 1.
        (
            "PSDVAR with scalars",
            format!(
                "{HEAD}OBJSENSE\nMAX\nPSDVAR\n1\n2\nVAR\n1 1\nF 1\nCON\n2 1\nL= 2\n\
                 OBJFCOORD\n1\n0 1 0 1.0\nOBJACOORD\n1\n0 -1.0\nFCOORD\n2\n0 0 0 0 1.0\n\
                 1 0 1 1 1.0\nACOORD\n1\n0 0 -1.0\nBCOORD\n1\n1 -1.0\n"
            ),
            1.0,
        ),
        // QR: 2 x1 x2 >= x3^2. min x0 + x1 with (x0, x1, 1) in QR: x0 = x1 = 1/sqrt2, sqrt2.
        (
            "QR rows",
            format!(
                "{HEAD}OBJSENSE\nMIN\nVAR\n2 1\nF 2\nCON\n3 1\nQR 3\nOBJACOORD\n2\n0 1.0\n\
                 1 1.0\nACOORD\n2\n0 0 1.0\n1 1 1.0\nBCOORD\n1\n2 1.0\n"
            ),
            SQRT_2,
        ),
        // QR on variables, x2 = 1.
        (
            "QR variables",
            format!(
                "{HEAD}OBJSENSE\nMIN\nVAR\n3 1\nQR 3\nCON\n1 1\nL= 1\nOBJACOORD\n2\n0 1.0\n\
                 1 1.0\nACOORD\n1\n0 2 1.0\nBCOORD\n1\n0 -1.0\n"
            ),
            SQRT_2,
        ),
    ]
}

#[test]
fn every_cone_convention_reads_to_the_closed_form_optimum() {
    for (name, text, optimum) in closed_form_cases() {
        let program = read_cbf(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        let (value, _) = solve_both(&program);
        assert_close(value, optimum, 1e-7, name);
        assert_round_trips(&program);
    }
}

#[test]
fn the_cone_kinds_land_where_clarabel_expects_them() {
    let cases = closed_form_cases();
    let kinds: Vec<Vec<Cone>> = cases
        .iter()
        .map(|(_, text, _)| read_cbf(text).unwrap().cones)
        .collect();
    assert_eq!(kinds[0], vec![Cone::Exponential]);
    assert_eq!(kinds[3], vec![Cone::Power(0.25)]);
    assert_eq!(kinds[4], vec![Cone::Power(0.25)]);
    assert_eq!(kinds[5], vec![Cone::PsdTriangle(2)]);
    assert_eq!(kinds[7], vec![Cone::Zero(1), Cone::PsdTriangle(2)]);
    // EXP rows (x0, 1, 1) become Clarabel's (x, y, z) = (1, 1, x0): s = b - A x.
    let p = read_cbf(&cases[0].1).unwrap();
    assert_eq!(p.b, vec![1.0, 1.0, 0.0]);
    assert_eq!(p.a.rows()[2], vec![(0, -1.0)]);
    // The matrix variable's columns hold svec(X): X_00, sqrt2 X_01, X_11.
    let p = read_cbf(&cases[7].1).unwrap();
    assert_eq!(p.variables[1].name, "sqrt2*X0[0,1]");
    assert_eq!(p.q[1], -2.0 * SQRT_2);
}

/// The instance file, or `None` with a note (a failure under `CI=true`).
fn cblib(name: &str) -> Option<String> {
    let dir = std::env::var_os("RISKCONE_CBLIB")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/cblib"));
    let path = dir.join(format!("{name}.cbf"));
    match std::fs::read_to_string(&path) {
        Ok(text) => Some(text),
        Err(e) => {
            let message = format!("{} is not readable: {e}", path.display());
            if std::env::var("CI").as_deref() == Ok("true") {
                panic!("{message}; CI requires the CBLIB instances");
            }
            eprintln!("note: skipping {name}: {message}");
            None
        }
    }
}

/// Integer variables whose bounds the linear rows imply, given those bounds (branch and bound
/// and `Enumerate` need finite integer bounds; Pajarito's programs leave them implicit).
fn with_implied_integer_bounds(mut program: ConeProgram) -> ConeProgram {
    let intervals = propagate(&program, 30);
    for &j in &program.integers.clone() {
        let v = &mut program.variables[j];
        v.lower = v.lower.max((intervals.lower[j] - 1e-9).ceil());
        v.upper = v.upper.min((intervals.upper[j] + 1e-9).floor());
    }
    program
}

#[test]
fn gptest_solves_to_its_reference() {
    // Reference: SCIP 10 (pyscipopt, the exponential cones as nonlinear constraints, through
    // tests/scip_cbf.py) gives -4.4142886; the published objective of CBLIB's rijc781 (the
    // same 24 x 17 geometric program) is -4.41429 in the Clarabel benchmark tables.
    let Some(text) = cblib("gptest") else { return };
    let program = read_cbf(&text).unwrap();
    assert_eq!(
        program
            .cones
            .iter()
            .filter(|c| **c == Cone::Exponential)
            .count(),
        5
    );
    let (value, _) = solve_both(&program);
    assert_close(value, -4.41429, 1e-5, "gptest");
    assert_round_trips(&program);
}

#[test]
fn pajarito_gatesizing_solves_to_its_reference() {
    // Reference: Pajarito.jl test/conictest.jl, "Exp large (gatesizing)": objective 8.33333,
    // exp.(sol[1:7]) = [2, 3, 3, 3, 2, 3, 3]; SCIP 10 through tests/scip_cbf.py: 8.3333331
    // (25/3).
    let Some(text) = cblib("pajtest_exp_gatesizing") else {
        return;
    };
    let program = read_cbf(&text).unwrap();
    assert_eq!(program.integers.len(), 21);
    assert_round_trips(&program);
    // The integers are binaries only implicitly (x >= 0 and one-hot rows).
    let program = with_implied_integer_bounds(program);
    assert!(program
        .integers
        .iter()
        .all(|&j| program.variables[j].lower == 0.0 && program.variables[j].upper == 1.0));
    let options = SolveOptions {
        rel_gap: 1e-7,
        ..SolveOptions::default()
    };
    let sol = BranchAndBound::new().solve(&program, &options).unwrap();
    assert_eq!(sol.status, Status::Optimal);
    assert_close(sol.objective.unwrap(), 25.0 / 3.0, 1e-5, "gatesizing");
    let sizes: Vec<f64> = sol.x[..7].iter().map(|v| v.exp()).collect();
    for (s, want) in sizes.iter().zip([2.0, 3.0, 3.0, 3.0, 2.0, 3.0, 3.0]) {
        assert!((s - want).abs() < 1e-4, "{sizes:?}");
    }
}

/// The optimum of Pajarito's cardinality-constrained least squares, independently: the PSD
/// constraint is `[[M(z), c], [c', t]] >= 0` with `M(z) = I + sum_j z_j H_j` and `t` the
/// objective, so by the Schur complement the best `t` for binaries `z` is `c' M(z)^-1 c`;
/// minimised over the `z` with at most 3 ones (the file's cardinality row).
fn cardls_by_schur_complement(program: &ConeProgram) -> (f64, Vec<f64>) {
    // Rows of the PSD cone: s = b - A x = svec(G).
    let start: usize = program
        .cones
        .iter()
        .take_while(|c| !matches!(c, Cone::PsdTriangle(_)))
        .map(Cone::dim)
        .sum();
    let rows = program.a.rows();
    let g = |z: &[f64]| -> DMatrix<f64> {
        let mut s: Vec<f64> = program.b[start..start + 231].to_vec();
        for (k, row) in rows[start..start + 231].iter().enumerate() {
            for &(j, v) in row {
                if j < 6 {
                    s[k] -= v * z[j];
                }
            }
        }
        riskcone_dsl::cones::svec_to_mat(21, &s)
    };
    let mut best = (f64::INFINITY, Vec::new());
    for bits in 0u32..64 {
        if bits.count_ones() > 3 {
            continue;
        }
        let z: Vec<f64> = (0..6).map(|j| f64::from((bits >> j) & 1)).collect();
        let m = g(&z);
        let top = m.view((0, 0), (20, 20)).into_owned();
        let c = m.view((0, 20), (20, 1)).into_owned();
        let Some(chol) = top.cholesky() else { continue };
        // G_20,20 holds t with coefficient 1 (its entry of A is -1) and constant g(z).
        let t = (c.transpose() * chol.solve(&c))[(0, 0)] - m[(20, 20)];
        if t < best.0 {
            best = (t, z);
        }
    }
    best
}

#[test]
fn pajarito_sdp_cardls_solves_to_its_reference() {
    // Reference: Pajarito.jl test/conictest.jl, "Suboptimal MIP solves (cardls)": objective
    // 16.045564, sol[1:6] = [0, 1, 1, 1, 0, 0]; and the Schur-complement optimum above.
    let Some(text) = cblib("pajtest_sdp_cardls") else {
        return;
    };
    let program = read_cbf(&text).unwrap();
    assert!(program.cones.contains(&Cone::PsdTriangle(21)));
    assert_round_trips(&program);
    let (schur, z) = cardls_by_schur_complement(&program);
    assert_eq!(z, vec![0.0, 1.0, 1.0, 1.0, 0.0, 0.0]);
    assert_close(schur, 16.045564, 1e-5, "Schur complement vs Pajarito");
    let options = SolveOptions {
        rel_gap: 1e-7,
        ..SolveOptions::default()
    };
    let sol = BranchAndBound::new().solve(&program, &options).unwrap();
    assert_eq!(sol.status, Status::Optimal);
    assert_close(sol.objective.unwrap(), schur, 1e-6, "cardls");
    for (x, want) in sol.x[..6].iter().zip(&z) {
        assert!((x - want).abs() < 1e-6, "{:?}", &sol.x[..6]);
    }
}

/// A program built by hand with every cone kind and awkward numbers, written by riskcone and
/// read back exactly through its records.
#[test]
fn a_riskcone_written_file_with_every_cone_reads_back_exactly() {
    let cones = vec![
        Cone::Zero(1),
        Cone::Nonnegative(2),
        Cone::SecondOrder(3),
        Cone::Exponential,
        Cone::Power(0.1),
        Cone::PsdTriangle(3),
        Cone::Power(1.0 / 3.0),
        Cone::Exponential,
        Cone::Power(0.1),
    ];
    let m: usize = cones.iter().map(Cone::dim).sum();
    let n = 4;
    let mut triplets = Vec::new();
    let mut state = 7u64;
    let mut next = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        // Values with full mantissas, most of which no float times sqrt2 reproduces.
        (f64::from_bits((state >> 12) | 0x3ff0_0000_0000_0000) - 1.5) * 3.7
    };
    for r in 0..m {
        for j in 0..n {
            if (r + j) % 3 != 1 {
                triplets.push((r, j, next()));
            }
        }
    }
    let b: Vec<f64> = (0..m).map(|_| next()).collect();
    let provenance = common::one_statement("by hand", m);
    let program = ConeProgram {
        n,
        p: CscMatrix::zeros(n, n),
        q: (0..n).map(|_| next()).collect(),
        objective_constant: 0.25,
        objective_sign: -1.0,
        a: CscMatrix::from_triplets(m, n, triplets),
        b,
        cones,
        variables: (0..n)
            .map(|j| VariableInfo {
                name: format!("v{j}"),
                kind: if j == 0 {
                    VarKind::Integer
                } else {
                    VarKind::Continuous
                },
                lower: f64::NEG_INFINITY,
                upper: f64::INFINITY,
            })
            .collect(),
        integers: vec![0],
        bound_rows: vec![BoundRows::default(); n],
        groups: Vec::new(),
        statements: provenance.0,
        rows: provenance.1,
    };
    program.check().unwrap();
    let text = to_cbf_string(&program).unwrap();
    assert!(text.contains("EXP 3") && text.contains("@1:POW 3") && text.contains("PSDCON"));
    // Some off-diagonal PSD entries need their exact record.
    assert!(text.contains("#riskcone psd_entry 0 "), "{text}");
    assert_eq!(read_cbf(&text).unwrap(), program);
    // Read as plain CBF, the same cones and the same numbers to rounding.
    let plain_read = read_cbf_with(&text, &plain()).unwrap();
    let mut kinds = plain_read.cones.clone();
    kinds.sort_by_key(|c| format!("{c:?}"));
    let mut expected = program.cones.clone();
    // The plain reader merges its zero and nonnegative rows into one cone each, first.
    expected.sort_by_key(|c| format!("{c:?}"));
    assert_eq!(kinds, expected);
    // Writing the plain reading and reading it again is exact.
    assert_round_trips(&plain_read);
}

/// A random small mixed-integer program with an exponential, a power and a 2 x 2 PSD cone,
/// feasible by construction at a chosen point, with boxed variables.
fn random_program(seed: u64, alpha: f64) -> ConeProgram {
    let mut state = seed
        .wrapping_mul(2862933555777941757)
        .wrapping_add(3037000493);
    let mut unit = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let n = 4; // x0, x1 integer in [-2, 2]; x2, x3 continuous in [-3, 3].
    let x0: Vec<f64> = vec![
        (unit() * 5.0).floor() - 2.0,
        (unit() * 5.0).floor() - 2.0,
        unit() * 2.0 - 1.0,
        unit() * 2.0 - 1.0,
    ];
    let cones = vec![
        Cone::Nonnegative(2 * n),
        Cone::Exponential,
        Cone::Power(alpha),
        Cone::PsdTriangle(2),
    ];
    let interior = [
        0.0,
        1.0,
        2.0, // exp: 1 e^0 < 2
        1.0,
        1.0,
        0.5, // power: 1 > 0.5
        2.0,
        0.5 * SQRT_2,
        2.0, // [[2, 0.5], [0.5, 2]]
    ];
    let mut triplets = Vec::new();
    let mut b = Vec::new();
    let bounds = [2.0, 2.0, 3.0, 3.0];
    for (j, &u) in bounds.iter().enumerate().take(n) {
        // -x_j <= u_j and x_j <= u_j.
        triplets.push((2 * j, j, -1.0));
        b.push(u);
        triplets.push((2 * j + 1, j, 1.0));
        b.push(u);
    }
    for (k, s0) in interior.iter().enumerate() {
        let r = 2 * n + k;
        let mut ax = 0.0;
        for (j, &x0j) in x0.iter().enumerate().take(n) {
            if unit() < 0.6 {
                let v = (unit() * 4.0).round() - 2.0;
                if v != 0.0 {
                    triplets.push((r, j, v * 0.5));
                    ax += v * 0.5 * x0j;
                }
            }
        }
        b.push(s0 + ax);
    }
    let m = b.len();
    let provenance = common::one_statement("random", m);
    ConeProgram {
        n,
        p: CscMatrix::zeros(n, n),
        q: (0..n).map(|_| unit() * 4.0 - 2.0).collect(),
        objective_constant: 0.0,
        objective_sign: 1.0,
        a: CscMatrix::from_triplets(m, n, triplets),
        b,
        cones,
        variables: (0..n)
            .map(|j| VariableInfo {
                name: format!("x{j}"),
                kind: if j < 2 {
                    VarKind::Integer
                } else {
                    VarKind::Continuous
                },
                lower: -bounds[j],
                upper: bounds[j],
            })
            .collect(),
        integers: vec![0, 1],
        bound_rows: (0..n)
            .map(|j| BoundRows {
                lower: Some(2 * j),
                upper: Some(2 * j + 1),
            })
            .collect(),
        groups: Vec::new(),
        statements: provenance.0,
        rows: provenance.1,
    }
}

/// Branch and bound agrees with `Enumerate` (every integer assignment solved by Clarabel) on
/// 150 small programs with exponential, power and PSD cones. The seeds are fixed: on random
/// ones Clarabel now and then stops short on one assignment (`AlmostOptimal`, or "solved" a
/// little above that assignment's optimum), with the system OpenBLAS as with riskcone-lapack,
/// which would make the oracle, not branch and bound, fail. On these 150 both give `Optimal`
/// everywhere, and the two BLAS builds' objectives agree within 2e-6.
#[test]
fn branch_and_bound_matches_enumeration_on_the_new_cones() {
    let options = SolveOptions {
        rel_gap: 1e-8,
        abs_gap: 1e-9,
        ..SolveOptions::default()
    };
    for s in 0..150u64 {
        let alpha = 0.15 + 0.7 * ((s * 37 % 100) as f64 / 100.0);
        let program = random_program(s.wrapping_mul(0x9E37_79B9_7F4A_7C15), alpha);
        program.check().unwrap();
        let e = Enumerate::default().solve(&program, &options).unwrap();
        let b = BranchAndBound::new().solve(&program, &options).unwrap();
        assert_eq!(e.status, Status::Optimal, "seed {s}");
        assert_eq!(b.status, Status::Optimal, "seed {s}");
        let (ve, vb) = (e.objective.unwrap(), b.objective.unwrap());
        assert!(
            (ve - vb).abs() <= 1e-5 * (1.0 + ve.abs()),
            "seed {s}: enumerate {ve} bnb {vb}"
        );
        // The point branch and bound reports is integral and in every cone.
        assert!(program.max_violation(&b.x) <= 1e-6, "seed {s}");
        assert!(
            b.x[..2].iter().all(|v| (v - v.round()).abs() <= 1e-6),
            "seed {s}"
        );
    }
}

/// The case an earlier, random-seeded version of the test above shrank to (proptest's
/// `seed = 7082326568041887957, alpha = 0.813558019283704`). Not a wrong answer: branch and
/// bound solves it; the oracle `Enumerate` reports `numerical_error`, honestly, because the
/// assignment `x0 = 0, x1 = 2` leaves the power cone's `y = 2 - x1 = 0`, so its feasible set has
/// no interior and Clarabel cannot finish that one solve. The optimum by hand: the objective
/// `q'x` has `q0 < 0`, `q1, q3 > 0`, `q2 < 0`, so `x0 = 2`, `x1 = -2`, `x3 = -3` at their
/// bounds and `x2` as large as the 2 x 2 PSD block allows, the larger root of
/// `(b14 - x2)(b16 + x2 / 2) = (b15 + 1)^2 / 2` (its off-diagonal `(b15 - x1 / 2) / sqrt 2`).
/// Moving `x1` up to loosen that block costs `q1 = 1.87` per unit for at most about 1 more in
/// `x2` (worth 0.12), so the corner is optimal.
#[test]
fn the_shrunk_power_cone_case_is_solved_and_never_misreported() {
    let program = random_program(7082326568041887957, 0.813558019283704);
    let (b, q) = (&program.b, &program.q);
    let (a, c, k) = (b[14], b[16], (b[15] + 1.0).powi(2) / 2.0);
    let x2 = (-(2.0 * c - a) + ((2.0 * c - a).powi(2) + 8.0 * (a * c - k)).sqrt()) / 2.0;
    let want = 2.0 * q[0] - 2.0 * q[1] + x2 * q[2] - 3.0 * q[3];
    let options = SolveOptions {
        rel_gap: 1e-8,
        abs_gap: 1e-9,
        ..SolveOptions::default()
    };
    let bnb = BranchAndBound::new().solve(&program, &options).unwrap();
    assert_eq!(bnb.status, Status::Optimal);
    assert_close(bnb.objective.unwrap(), want, 1e-7, "branch and bound");
    assert!(bnb.bound.unwrap() <= want + 1e-7);
    assert!(program.max_violation(&bnb.x) <= 1e-6);
    // The oracle may fail on the assignment without interior, but never claims another value.
    let e = Enumerate::default().solve(&program, &options).unwrap();
    assert!(
        matches!(e.status, Status::Optimal | Status::NumericalError),
        "{:?}",
        e.status
    );
    if e.status == Status::Optimal {
        assert_close(e.objective.unwrap(), want, 1e-6, "enumerate");
    }
}
