//! End-to-end tests of the reader: plain files, records, malformed input, fuzzing.
use super::lexer::KEYWORDS;
use super::*;
use proptest::prelude::*;
use riskcone_dsl::program::{BoundRows, Cone, StatementKind};
use riskcone_dsl::var::VarKind;

fn plain_options() -> CbfReadOptions {
    CbfReadOptions {
        riskcone_comments: false,
    }
}

/// A file with every supported section and cone, as another tool might write it.
const HAND_WRITTEN: &str = "\
# maximise x0 + 2 x1 - 1.5
VER
2

OBJSENSE
MAX

VAR
5 3
L+ 2
F 1
L- 2

INT
1
2

CON
7 4
L- 1
L= 1
Q 3
F 2

OBJACOORD
2
0 1.0
1 2.0

OBJBCOORD
-1.5

ACOORD
7
0 0 1.0
0 1 1.0
1 0 1.0
1 2 -1.0
3 0 1.0
4 1 1.0
5 4 9.0

BCOORD
3
0 -4.0
2 3.0
6 5.0
";

#[test]
fn a_plain_file_is_read_in_riskcone_terms() {
    let p = read_cbf(HAND_WRITTEN).unwrap();
    assert_eq!(p.n, 5);
    assert_eq!(p.objective_sign, -1.0);
    // The stored data is the minimisation of the negated objective.
    assert_eq!(p.q, vec![-1.0, -2.0, 0.0, 0.0, 0.0]);
    assert_eq!(p.objective_constant, 1.5);
    // Zero: the L= row; nonnegative: the L- row, then x0, x1 >= 0 and x3, x4 <= 0; then Q.
    // The free rows 5 and 6 are dropped.
    assert_eq!(
        p.cones,
        vec![Cone::Zero(1), Cone::Nonnegative(5), Cone::SecondOrder(3)]
    );
    let rows = p.a.rows();
    // x0 - x2 = 0 as s = -(x0 - x2).
    assert_eq!(rows[0], vec![(0, -1.0), (2, 1.0)]);
    assert_eq!(p.b[0], 0.0);
    // x0 + x1 - 4 <= 0 as s = 4 - x0 - x1 >= 0.
    assert_eq!(rows[1], vec![(0, 1.0), (1, 1.0)]);
    assert_eq!(p.b[1], 4.0);
    assert_eq!(rows[2], vec![(0, -1.0)]);
    assert_eq!(rows[4], vec![(3, 1.0)]);
    // (3, x0, x1) in Q.
    assert_eq!(p.b[6..], [3.0, 0.0, 0.0]);
    assert_eq!(rows[7], vec![(0, -1.0)]);
    assert_eq!(p.integers, vec![2]);
    assert_eq!(p.variables[2].kind, VarKind::Integer);
    assert_eq!(
        (p.variables[0].lower, p.variables[0].upper),
        (0.0, f64::INFINITY)
    );
    assert_eq!(
        (p.variables[3].lower, p.variables[3].upper),
        (f64::NEG_INFINITY, 0.0)
    );
    assert_eq!(
        p.bound_rows[0],
        BoundRows {
            lower: Some(2),
            upper: None
        }
    );
    assert_eq!(
        p.bound_rows[4],
        BoundRows {
            lower: None,
            upper: Some(5)
        }
    );
    assert_eq!(p.bound_rows[2], BoundRows::default());
    assert_eq!(p.statements[2].label, "cbf constraint 2");
    assert_eq!(p.statements[4].label, "cbf variable cone 0");
    assert_eq!(p.statements[4].kind, StatementKind::VariableBound);
    assert_eq!(p.rows[0].statement, 1);
    assert_eq!(p.rows[8].statement, 2);
    assert_eq!(p.rows[8].index, 2);
    assert_eq!(p.rows[3].tags.role.as_deref(), Some("x[1] >= 0"));

    // Semantics, checked by hand: x = (1, 1, 1, -0.5, 0) satisfies every constraint and
    // has objective 1 + 2 - 1.5 = 1.5.
    let x = [1.0, 1.0, 1.0, -0.5, 0.0];
    assert_eq!(p.max_violation(&x), 0.0);
    assert_eq!(p.objective_value(&x), 1.5);
    // x0 + x1 = 4.5 > 4 and ||(2.5, 2)|| > 3.
    assert!(p.max_violation(&[2.5, 2.0, 2.5, 0.0, 0.0]) >= 0.5);
    // x3 = 1 breaks x3 <= 0.
    assert_eq!(p.max_violation(&[1.0, 1.0, 1.0, 1.0, 0.0]), 1.0);
}

/// `(x1, x2, x3..) in QR`: `2 x1 x2 >= ||x3..||^2`, `x1, x2 >= 0`, with its margin (positive
/// inside, negative outside).
fn qr_margin(x: &[f64]) -> f64 {
    let tail: f64 = x[2..].iter().map(|v| v * v).sum();
    (2.0 * x[0] * x[1] - tail).min(x[0]).min(x[1])
}

#[test]
fn rotated_cones_become_second_order_cones_with_the_same_points() {
    let on_rows = "VER\n3\nOBJSENSE\nMIN\nVAR\n4 1\nF 4\nCON\n4 1\nQR 4\n\
                   ACOORD\n4\n0 0 1\n1 1 1\n2 2 1\n3 3 1\n";
    let on_vars = "VER\n3\nOBJSENSE\nMIN\nVAR\n4 1\nQR 4\n";
    let vals = [-2.0, -0.5, 0.0, 0.7, 1.5, 3.0];
    for text in [on_rows, on_vars] {
        let p = read_cbf(text).unwrap();
        assert_eq!(p.cones, vec![Cone::SecondOrder(4)]);
        let (mut inside, mut outside) = (0, 0);
        for &x1 in &vals {
            for &x2 in &vals {
                for s in [0.0, 0.5, 1.0, 2.0] {
                    let x = [x1, x2, s, -0.5 * s];
                    let margin = qr_margin(&x);
                    if margin > 1e-9 {
                        inside += 1;
                        assert!(p.max_violation(&x) < 1e-12, "{x:?} is in QR");
                    } else if margin < -1e-9 {
                        outside += 1;
                        assert!(p.max_violation(&x) > 1e-12, "{x:?} is not in QR");
                    }
                }
            }
        }
        assert!(inside > 10 && outside > 10, "{inside} {outside}");
    }
}

fn err(text: &str) -> CbfError {
    match read_cbf(text) {
        Ok(p) => panic!("expected an error, read {p:?}"),
        Err(e) => e,
    }
}

const START: &str = "VER\n3\nOBJSENSE\nMIN\n";

#[test]
fn malformed_files_give_the_line_and_what_was_expected() {
    let cases: &[(String, usize, &str)] = &[
        (String::new(), 1, "expected VER"),
        (
            "OBJSENSE\nMIN\n".into(),
            1,
            "expected VER (the first keyword",
        ),
        (
            "# comment\n\nVER\nthree\n".into(),
            4,
            "format version (a non-negative",
        ),
        (
            "VER\n3\nOBJSENSE\nMEDIAN\n".into(),
            4,
            "expected MIN or MAX, found 'MEDIAN'",
        ),
        (
            "VER\n3\n".into(),
            3,
            "expected an OBJSENSE section, found end of file",
        ),
        (
            format!("{START}VAR\n2 1\nF 3\n"),
            7,
            "cover more than the 2 variables",
        ),
        (
            format!("{START}VAR\n3 1\nF 2\n"),
            6,
            "declares 3 variables but its cones cover 2",
        ),
        (
            format!("{START}VAR\n2 1\nF 2 extra\n"),
            7,
            "found 'F 2 extra'",
        ),
        (format!("{START}VAR\n2 1\nR 2\n"), 7, "a cone name"),
        (
            format!("{START}VAR\n2 1\nQ 0\nQ 2\n"),
            7,
            "cone Q needs dimension at least 1",
        ),
        (
            format!("{START}CON\n1 1\nQR 1\n"),
            7,
            "cone QR needs dimension at least 2",
        ),
        (
            format!("{START}VAR\n2 1\nF 2\nACOORD\n1\n0 0 1.0\n"),
            10,
            "row index 0 out of range (CON declares 0)",
        ),
        (
            format!("{START}VAR\n2 1\nF 2\nCON\n1 1\nL+ 1\nACOORD\n2\n0 1 1.0\n0 1 2.0\n"),
            14,
            "duplicate ACOORD entry (first given on line 13)",
        ),
        (
            format!("{START}VAR\n1 1\nF 1\nCON\n1 1\nL+ 1\nACOORD\n2\n0 0 1.0\n"),
            14,
            "found end of file",
        ),
        (
            format!("{START}VAR\n1 1\nF 1\nCON\n1 1\nL+ 1\nACOORD\n1\n\n0 0 1.0\n"),
            13,
            "found an empty line",
        ),
        (
            format!("{START}VAR\n1 1\nF 1\nOBJACOORD\n1\n0 abc\n"),
            10,
            "a finite number",
        ),
        (
            format!("{START}VAR\n1 1\nF 1\nOBJACOORD\n1\n0 nan\n"),
            10,
            "a finite number",
        ),
        (
            format!("{START}VAR\n1 1\nF 1\nOBJACOORD\n1\n0 1e999\n"),
            10,
            "found '1e999'",
        ),
        (
            format!("{START}VAR\n1 1\nF 1\nOBJACOORD\n1\n-1 2.0\n"),
            10,
            "non-negative",
        ),
        (
            format!("{START}VAR\n1 1\nF 1\nINT\n1\n1\n"),
            10,
            "variable index 1 out of range",
        ),
        (format!("{START}FOO\n"), 5, "a CBF keyword"),
        (
            format!("{START}VAR 2\n"),
            5,
            "a CBF keyword alone on its line",
        ),
        (
            format!("{START}OBJSENSE\nMAX\n"),
            5,
            "section OBJSENSE given twice (first on line 3)",
        ),
        (
            format!("{START}VAR\n1 1\nF 1\nACOORD\n0\nCON\n1 1\nL+ 1\n"),
            10,
            "CON must come before ACOORD (line 8)",
        ),
        (
            format!("{START}INT\n0\nVAR\n0 0\n"),
            7,
            "VAR must come before INT",
        ),
    ];
    for (text, line, message) in cases {
        let e = err(text);
        assert_eq!(e.line(), *line, "{text:?}: {e}");
        assert!(
            e.to_string().contains(message),
            "{text:?}: '{e}' lacks '{message}'"
        );
    }
}

#[test]
fn what_riskcone_cannot_hold_is_named() {
    let pow = |params: &str| format!("VER\n3\nPOWCONES\n1 {params}\nOBJSENSE\nMIN\n");
    let cases: &[(String, usize, &str)] = &[
        // Generalized power cones: three parameters, or two with a longer norm part.
        (
            format!("{}CON\n4 1\n@0:POW 4\n", pow("3\n3\n1.0\n1.0\n1.0")),
            13,
            "cone @0:POW",
        ),
        (
            format!("{}CON\n4 1\n@0:POW 4\n", pow("2\n2\n1.0\n1.0")),
            12,
            "cone @0:POW",
        ),
        (format!("{START}CON\n3 1\nSVECPSD 3\n"), 7, "cone SVECPSD"),
    ];
    for (text, line, section) in cases {
        match err(text) {
            CbfError::Unsupported {
                line: l,
                section: s,
                ..
            } => {
                assert_eq!((l, s.as_str()), (*line, *section), "{text:?}");
            }
            other => panic!("{text:?}: expected Unsupported, got {other}"),
        }
    }
    assert_eq!(
        err("VER\n4\n"),
        CbfError::Version {
            line: 2,
            version: 4
        }
    );
    // Empty sections of the matrix kinds are fine.
    let empty = format!("{START}PSDVAR\n0\nVAR\n1 1\nF 1\nPSDCON\n0\nHCOORD\n0\n");
    assert_eq!(read_cbf(&empty).unwrap().n, 1);
}

#[test]
fn malformed_cone_sections_give_their_line() {
    let pc = "VER\n3\nPOWCONES\n1 2\n2\n0.3\n0.7\nOBJSENSE\nMIN\n";
    let cases: &[(String, usize, &str)] = &[
        (
            format!("{START}CON\n2 1\nEXP 2\n"),
            7,
            "cone EXP has dimension 3",
        ),
        (
            format!("{START}VAR\n4 1\nEXP* 4\n"),
            7,
            "cone EXP* has dimension 3",
        ),
        (
            format!("{START}CON\n3 1\n@0:POW 3\n"),
            7,
            "POWCONES entry of cone @0:POW 0 out of range (POWCONES declares 0)",
        ),
        (
            format!("{pc}CON\n3 1\n@1:POW 3\n"),
            12,
            "out of range (POWCONES declares 1)",
        ),
        (
            format!("{pc}CON\n3 1\n@0:POW* 3\n"),
            12,
            "POW*CONES declares 0",
        ),
        (
            format!("{pc}CON\n3 1\n@x:POW 3\n"),
            12,
            "non-negative integer",
        ),
        (
            "VER\n3\nPOWCONES\n1 2\n2\n0.3\n-0.7\n".into(),
            7,
            "parameter -0.7 must be positive",
        ),
        (
            "VER\n3\nPOWCONES\n1 3\n2\n0.3\n0.7\n".into(),
            4,
            "declares 3 parameters but lists 2",
        ),
        (
            "VER\n3\nPOWCONES\n1 1\n2\n0.3\n0.7\n".into(),
            5,
            "more than the 1 parameters",
        ),
        (
            format!("{START}VAR\n3 1\nF 3\nPOWCONES\n0 0\n"),
            8,
            "POWCONES must come before VAR (line 5)",
        ),
        (
            format!("{START}PSDVAR\n1\n-2\n"),
            7,
            "matrix side (a non-negative integer)",
        ),
        (
            format!("{START}PSDVAR\n1\n2\nOBJFCOORD\n1\n0 2 0 1.0\n"),
            10,
            "matrix row 2 out of range (the matrix has side 2)",
        ),
        (
            format!("{START}PSDVAR\n1\n2\nOBJFCOORD\n1\n1 0 0 1.0\n"),
            10,
            "PSDVAR matrix 1 out of range",
        ),
        (
            format!("{START}PSDVAR\n1\n2\nOBJFCOORD\n2\n0 0 1 1.0\n0 1 0 2.0\n"),
            11,
            "duplicate OBJFCOORD entry (first given on line 10)",
        ),
        (
            format!("{START}PSDVAR\n1\n2\nCON\n1 1\nL+ 1\nFCOORD\n1\n1 0 0 0 1.0\n"),
            13,
            "row index 1 out of range (CON declares 1)",
        ),
        (
            format!("{START}VAR\n1 1\nF 1\nPSDCON\n1\n2\nHCOORD\n1\n0 1 0 0 1.0\n"),
            13,
            "variable index 1 out of range",
        ),
        (
            format!("{START}PSDCON\n1\n2\nDCOORD\n1\n0 0 0 nan\n"),
            10,
            "a finite number",
        ),
        (
            format!("{START}PSDCON\n1\n2\nDCOORD\n2\n0 0 0 1.0\n"),
            11,
            "found end of file",
        ),
        (
            format!("{START}PSDCON\n1\n2\nHCOORD\n0\nPSDVAR\n0\nPSDCON\n0\n"),
            12,
            "section PSDCON given twice",
        ),
        (
            format!("{START}VAR\n1 1\nF 1\nPSDCON\n1\n2\nHCOORD\n0\nVAR\n0 0\n"),
            13,
            "section VAR given twice",
        ),
        (format!("{START}PSDCON\n1\n2 3\n"), 7, "found '2 3'"),
    ];
    for (text, line, message) in cases {
        let e = err(text);
        assert_eq!(e.line(), *line, "{text:?}: {e}");
        assert!(
            e.to_string().contains(message),
            "{text:?}: '{e}' lacks '{message}'"
        );
    }
}

#[test]
fn a_huge_matrix_side_is_refused_before_allocating() {
    // One line claiming a 10^9 x 10^9 matrix variable: 5e17 columns.
    for keyword in ["PSDVAR", "PSDCON"] {
        let text = format!("{START}{keyword}\n1\n1000000000\n");
        match err(&text) {
            CbfError::TooLarge { line, .. } => assert_eq!(line, 7, "{keyword}"),
            other => panic!("{keyword}: {other}"),
        }
        let text = format!("{START}{keyword}\n1\n18446744073709551615\n");
        assert!(matches!(err(&text), CbfError::TooLarge { line: 7, .. }));
    }
    // Matrices and scalars share the limit (the file's bytes plus 4096): two 30 x 30 matrices
    // are 930 columns, with 1000 scalars within it, with 4000 beyond.
    let text = format!("{START}PSDVAR\n2\n30\n30\nVAR\n1000 1\nF 1000\n");
    assert_eq!(read_cbf(&text).unwrap().n, 1930);
    let text = format!("{START}PSDVAR\n2\n30\n30\nVAR\n4000 1\nF 4000\n");
    assert!(matches!(err(&text), CbfError::TooLarge { line: 10, .. }));
}

#[test]
fn declared_sizes_beyond_the_file_are_refused_before_allocating() {
    // A few bytes claiming 10^12 variables: refused from the header alone.
    let text = format!("{START}VAR\n1000000000000 1\nF 1000000000000\n");
    match err(&text) {
        CbfError::TooLarge { line, count, .. } => assert_eq!((line, count), (6, 1e12 as u64)),
        other => panic!("{other}"),
    }
    let text = format!("{START}CON\n18446744073709551615 1\nL+ 18446744073709551615\n");
    assert!(matches!(err(&text), CbfError::TooLarge { line: 6, .. }));
    // Entry counts are never reserved: the entries must be there.
    let text = format!("{START}VAR\n1 1\nF 1\nOBJACOORD\n1000000000000\n0 1.0\n");
    assert_eq!(err(&text).line(), 11);
    // A size within the allowance is fine.
    let text = format!("{START}VAR\n4000 1\nF 4000\n");
    assert_eq!(read_cbf(&text).unwrap().n, 4000);
}

#[test]
fn crlf_comments_and_indentation_are_accepted() {
    let text = "# c\r\nVER\r\n3\r\n\r\n  # indented comment\r\nOBJSENSE\r\n  MIN \r\n\
                VAR\r\n1 1\r\n# comment inside a section\r\nF 1\r\n";
    assert_eq!(read_cbf(text).unwrap().n, 1);
}

#[test]
fn broken_records_are_metadata_errors_with_their_line() {
    let base = format!("{START}VAR\n0 0\n");
    let cases: &[(&str, usize)] = &[
        ("#riskcone+ x\n", 1),
        ("#riskcone header {\n", 1),
        ("#riskcone row x {}\n", 1),
        ("#riskcone row 0 {}\n", 1),
    ];
    for (record, line) in cases {
        let text = format!("{record}{base}");
        match err(&text) {
            CbfError::Metadata { line: l, .. } => assert_eq!(l, *line, "{text:?}"),
            other => panic!("{text:?}: {other}"),
        }
        // Without records the same file reads as plain CBF.
        assert!(read_cbf_with(&text, &plain_options()).is_ok());
    }
}

/// Lines from the CBF vocabulary with random numbers.
fn soup_line() -> impl Strategy<Value = String> {
    let keyword =
        prop::sample::select([KEYWORDS.as_slice(), &["CHANGE", "FOO", "VER 3", ""]].concat())
            .prop_map(String::from);
    let number = prop_oneof![
        (-3i64..12).prop_map(|v| v.to_string()),
        prop::sample::select(vec![
            "1000000000000",
            "18446744073709551616",
            "1.5",
            "-0.0",
            "nan",
            "inf",
            "1e400",
            "1e-400",
            "0x10",
            "1e308",
            "-1e308",
            "",
        ])
        .prop_map(String::from),
    ];
    let cone = prop::sample::select(vec![
        "F", "L+", "L-", "L=", "Q", "QR", "EXP", "EXP*", "@0:POW", "SVECPSD", "MIN", "MAX",
    ]);
    let record = prop::sample::select(vec![
        "#riskcone header {\"format\":1,\"n\":1,\"m\":1,\"objective_sign\":1.0,\
         \"cones\":[{\"Nonnegative\":1}],\"epigraph_rows\":0,\"statements\":1,\
         \"bound_rows\":1,\"groups\":0,\"p_nnz\":0}",
        "#riskcone header {\"format\":1,\"n\":1,\"m\":1,\"objective_sign\":-1.0,\
         \"cones\":[{\"Nonnegative\":1}],\"epigraph_rows\":3,\"statements\":1,\
         \"bound_rows\":0,\"groups\":1,\"p_nnz\":1}",
        "#riskcone statement 0 {\"label\":\"s\",\"kind\":\"Constraint\"}",
        "#riskcone variable 0 {\"name\":\"x\",\"kind\":\"Integer\",\"lower\":\"-inf\",\
         \"upper\":2.0}",
        "#riskcone bound_rows 0 {\"lower\":7,\"upper\":null}",
        "#riskcone row 0 {\"statement\":5,\"index\":0,\"tags\":{\"step\":null,\
         \"obstacle\":null,\"mode\":null,\"face\":null,\"big_m\":null,\"role\":null}}",
        "#riskcone group 0 {\"vars\":[9],\"step\":null,\"obstacle\":null,\"mode\":null,\
         \"rows\":[[3]]}",
        "#riskcone p 0 [0,0,1.0]",
        "#riskcone+ }",
        "# plain comment",
    ]);
    prop_oneof![
        3 => keyword,
        3 => prop::collection::vec(number, 1..4).prop_map(|v| v.join(" ")),
        2 => (cone, -1i64..6).prop_map(|(c, d)| format!("{c} {d}")),
        1 => record.prop_map(String::from),
    ]
}

/// A keyword with a header and body lines of small numbers, or a line of [`soup_line`].
fn soup_item() -> impl Strategy<Value = String> {
    let small = || (0u8..6).prop_map(|v| v.to_string());
    let value = prop_oneof![
        3 => (-4i32..5).prop_map(|v| format!("{}", f64::from(v) * 0.5)),
        1 => prop::sample::select(vec!["1e308", "-1e308", "nan", "x"]).prop_map(String::from),
    ];
    let cone = prop::sample::select(vec!["F", "L+", "L-", "L=", "Q", "QR", "EXP"]);
    let structure = (
        prop::sample::select(vec!["VAR", "CON"]),
        small(),
        prop::collection::vec((cone, 0u8..4), 0..4),
    )
        .prop_map(|(k, total, cones)| {
            let lines: Vec<String> = cones.iter().map(|(c, d)| format!("{c} {d}")).collect();
            format!("{k}\n{total} {}\n{}", lines.len(), lines.join("\n"))
        });
    let coords = (
        prop::sample::select(vec!["INT", "OBJACOORD", "ACOORD", "BCOORD"]),
        prop::collection::vec((small(), small(), value), 0..5),
    )
        .prop_map(|(k, entries)| {
            let lines: Vec<String> = entries
                .iter()
                .map(|(i, j, v)| match k {
                    "INT" => i.clone(),
                    "ACOORD" => format!("{i} {j} {v}"),
                    _ => format!("{i} {v}"),
                })
                .collect();
            format!("{k}\n{}\n{}", lines.len(), lines.join("\n"))
        });
    prop_oneof![
        3 => structure,
        3 => coords,
        1 => prop::sample::select(vec!["OBJSENSE\nMIN", "OBJSENSE\nMAX", "OBJBCOORD\n2.5"])
            .prop_map(String::from),
        2 => soup_line(),
    ]
}

fn written_files() -> &'static [String] {
    static FILES: std::sync::OnceLock<Vec<String>> = std::sync::OnceLock::new();
    FILES.get_or_init(|| {
        let mut m = riskcone_dsl::Model::new();
        let x = m.add_bounded("x", -1.0, 2.0).unwrap();
        let k = m.add_integer("k", 0.0, 3.0).unwrap();
        let v = m.add_vector("v", 2).unwrap();
        m.add(riskcone_dsl::norm2(&v).leq(x + 1.0)).unwrap();
        m.add((x + k).eq_to(1.0)).unwrap();
        m.minimize(riskcone_dsl::AffExpr::from(v[0]).square() + k);
        let quadratic = m.compile().unwrap();
        m.maximize(x - k);
        let linear = m.compile().unwrap();
        [quadratic, linear]
            .iter()
            .map(|p| super::super::to_cbf_string(p).unwrap())
            .collect()
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 3000, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let text = String::from_utf8_lossy(&bytes);
        let _ = read_cbf(&text);
        let _ = read_cbf_with(&text, &plain_options());
    }

    #[test]
    fn token_soup_never_panics(
        head in prop_oneof![
            1 => Just(""),
            2 => Just("VER\n3\n"),
            6 => Just("VER\n3\nOBJSENSE\nMIN\n"),
        ],
        lines in prop::collection::vec(soup_item(), 0..16),
    ) {
        let text = format!("{head}{}", lines.join("\n"));
        let _ = read_cbf(&text);
        let _ = read_cbf_with(&text, &plain_options());
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1500, ..ProptestConfig::default() })]

    /// Damaged copies of files riskcone wrote: deleted, repeated and replaced lines.
    #[test]
    fn damaged_written_files_never_panic(
        which in 0usize..2,
        edits in prop::collection::vec((0usize..3, any::<prop::sample::Index>(), soup_line()), 1..4),
    ) {
        let mut lines: Vec<String> =
            written_files()[which].lines().map(String::from).collect();
        for (kind, at, new) in edits {
            if lines.is_empty() {
                break;
            }
            let i = at.index(lines.len());
            match kind {
                0 => { lines.remove(i); }
                1 => { let l = lines[i].clone(); lines.insert(i, l); }
                _ => lines[i] = new,
            }
        }
        let text = lines.join("\n");
        let _ = read_cbf(&text);
        let _ = read_cbf_with(&text, &plain_options());
    }
}

#[test]
fn hull_copies_round_trip_and_a_copy_past_the_columns_is_refused() {
    let mut m = riskcone_dsl::Model::new();
    let z = m.add_binary_vector("z", 2).unwrap();
    let p = m.add_vector("p", 2).unwrap();
    m.add(z.expr().sum().eq_to(1.0)).unwrap();
    m.minimize(riskcone_dsl::AffExpr::from(p[0]) + p[1]);
    let mut prog = m.compile().unwrap();
    prog.groups = vec![riskcone_dsl::OneHotGroup {
        vars: z.iter().map(|v| v.index()).collect(),
        rows: vec![Vec::new(), Vec::new()],
        disjunction: riskcone_dsl::Disjunction::Hull,
        copies: vec![vec![p[0].index()], vec![p[1].index()]],
        ..Default::default()
    }];
    let back = read_cbf(&super::super::to_cbf_string(&prog).unwrap()).unwrap();
    assert_eq!(back.groups, prog.groups);
    // A copy column beyond the program, or a copy list per binary missing, is an error
    // naming the group (branch and bound would index past the point).
    for copies in [
        vec![vec![p[0].index()], vec![prog.n]],
        vec![vec![p[0].index()]],
    ] {
        prog.groups[0].copies = copies;
        match read_cbf(&super::super::to_cbf_string(&prog).unwrap()) {
            Err(e) => assert!(e.to_string().contains("group 0"), "{e}"),
            Ok(_) => panic!("read a group with bad copies"),
        }
    }
}
