//! `riskcone solve FILE.cbf` end to end: JSON keys and values, statuses, and unreadable input.

use riskcone::cbf::to_cbf_string;
use riskcone::prelude::*;
use std::process::Command;

fn write(name: &str, p: &ConeProgram) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("riskcone-cli-solve-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, to_cbf_string(p).unwrap()).unwrap();
    path
}

fn solve(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_riskcone"))
        .arg("solve")
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn solves_a_misocp_and_prints_the_json_report() {
    // min -x - y  s.t. ||(x, y)|| <= 2.5 z + 1, x, y integer in [0, 3], z binary, z <= 0.6:
    // z = 0 so ||(x, y)|| <= 1 with integers: best -1 (x = 1, y = 0 or x = 0, y = 1).
    let mut m = Model::new();
    let x = m.add_integer("x", 0.0, 3.0).unwrap();
    let y = m.add_integer("y", 0.0, 3.0).unwrap();
    let z = m.add_binary("z").unwrap();
    m.add(norm2(VecExpr::from(vec![x.into(), y.into()])).leq(z * 2.5 + 1.0))
        .unwrap();
    m.add(z.leq(0.6)).unwrap();
    m.minimize(-1.0 * x - y);
    let path = write("misocp.cbf", &m.compile().unwrap());
    let out = solve(&[path.to_str().unwrap(), "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "status",
        "objective",
        "bound",
        "gap",
        "nodes",
        "iterations",
        "solve_time_s",
        "x",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    // At least the root relaxation's interior-point iterations were spent.
    assert!(v["iterations"].as_u64().unwrap() > 0);
    assert_eq!(v["status"], "optimal");
    assert!((v["objective"].as_f64().unwrap() + 1.0).abs() < 1e-6);
    assert_eq!(v["x"].as_array().unwrap().len(), 3);
}

#[test]
fn infeasible_program_exits_zero_with_its_status() {
    let mut m = Model::new();
    let z = m.add_binary("z").unwrap();
    m.add(z.geq(0.3)).unwrap();
    m.add(z.leq(0.7)).unwrap();
    m.minimize(z);
    let path = write("infeasible.cbf", &m.compile().unwrap());
    let out = solve(&[path.to_str().unwrap(), "--json"]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["status"], "infeasible");
    assert!(v["objective"].is_null());
    // Clarabel refuses integers with a clear message.
    let out = solve(&[path.to_str().unwrap(), "--backend", "clarabel"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("integer"));
}

#[test]
fn unreadable_input_exits_non_zero_with_a_message() {
    let dir = std::env::temp_dir().join(format!("riskcone-cli-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.cbf");
    std::fs::write(&bad, "VER\n3\n\nVAR\nlots 1\n").unwrap();
    let out = solve(&[bad.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("line"), "{err}");
    let out = solve(&["/nonexistent/file.cbf"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot read"));
}

#[test]
fn riskcone_records_are_used_by_default_and_plain_ignores_them() {
    // min (x - 3)^2 + y  s.t. |x| <= y, x in [-5, 5]: 2.75 at x = y = 2.5 (by hand:
    // d/dx (x - 3)^2 + x = 2x - 5 = 0). The file holds the epigraph t >= 1/2 x'Px = x^2 as
    // its last variable; the records hold P itself.
    let mut m = Model::new();
    let x = m.add_bounded("x", -5.0, 5.0).unwrap();
    let y = m.add_var("y").unwrap();
    m.add(norm2(vec![AffExpr::from(x)]).leq(y)).unwrap();
    m.minimize((x - 3.0).square() + y);
    let path = write("quadratic.cbf", &m.compile().unwrap());
    for flags in [
        &["--json", "--gap", "1e-9"][..],
        &["--json", "--gap", "1e-9", "--plain"][..],
    ] {
        let mut args = vec![path.to_str().unwrap()];
        args.extend_from_slice(flags);
        let out = solve(&args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["status"], "optimal", "{flags:?}");
        assert!(
            (v["objective"].as_f64().unwrap() - 2.75).abs() < 1e-5,
            "{flags:?}"
        );
        // x in the file's variable order either way: x, y, then t = x^2 = 6.25.
        let x: Vec<f64> = v["x"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e.as_f64().unwrap())
            .collect();
        assert_eq!(x.len(), 3, "{flags:?}");
        // The objective is flat at the optimum (second order), so the point is known less
        // precisely than its value.
        for (got, want) in x.iter().zip([2.5, 2.5, 6.25]) {
            assert!((got - want).abs() < 1e-3, "{flags:?}: {x:?}");
        }
    }
}
