//! Branch and bound on public CBLIB instances, against the reference answers of
//! `../shared/cblib/manifest.json` (SCIP and CPLEX runs and the CBLIB library's own values; see
//! `SOURCES.md` there). The folder can be moved with `RISKCONE_CBLIB`; where it is absent the
//! test passes with a note, except under `CI=true`.
//!
//! Only the instances that solve in seconds in a test build are here; all of them, timed
//! against SCIP and CPLEX, are `python3 benches/cblib.py` (README, "Benchmarks").

mod common;

use riskcone::backends::{BranchAndBound, SolveOptions, Solver, Status};
use riskcone::cbf::{read_cbf_with, CbfReadOptions};

/// Instances solved here: small mixed-integer SOCPs of several families (Pajarito's unit
/// programs, with unbounded integers, infeasible and unbounded ones among them; Steiner trees;
/// turbine layouts; portfolio problems; a layout with Big-M rows).
const QUICK: &[&str] = &[
    "pajtest_maximize",
    "pajtest_soc_equality",
    "pajtest_soc_infeas_bin",
    "pajtest_soc_infeasible",
    "pajtest_soc_optimal",
    "pajtest_soc_unbounded",
    "pajtest_soc_zero",
    "pajtest_socrot_infeasible",
    "pajtest_socrot_optimal",
    "pp-n10-d10",
    "estein4_A",
    "estein5_A",
    "tls2",
    "classical_20_0",
    "robust_20_0",
    "shortfall_20_0",
    "clay0203m",
    "sambal",
];

#[test]
fn quick_cblib_instances_solve_to_their_references() {
    let Some(dir) = common::cblib_dir("skipping the CBLIB instances") else {
        return;
    };
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap();
    let options = SolveOptions {
        time_limit: Some(120.0),
        rel_gap: 1e-6,
        ..SolveOptions::default()
    };
    let mut failures = Vec::new();
    for name in QUICK {
        let reference = &manifest[*name];
        let want = reference["status"].as_str().unwrap();
        let text = std::fs::read_to_string(dir.join(format!("{name}.cbf"))).unwrap();
        let program = read_cbf_with(
            &text,
            &CbfReadOptions {
                riskcone_comments: false,
            },
        )
        .unwrap();
        let start = std::time::Instant::now();
        let sol = BranchAndBound::new().solve(&program, &options).unwrap();
        let took = start.elapsed().as_secs_f64();
        eprintln!(
            "{name}: {} {:?} in {took:.2} s, {} nodes (reference {want} {})",
            sol.status.as_str(),
            sol.objective,
            sol.stats.nodes,
            reference["objective"]
        );
        let verdict = match (want, sol.status) {
            ("optimal", Status::Optimal) => {
                let r = reference["objective"].as_f64().unwrap();
                let found = sol.objective.unwrap();
                // A reported optimum is a point checked on the file's program (objective in the
                // file's own sense) and a bound within the gap.
                let feasible = program.relative_violation(&sol.x).relative <= 1e-6;
                if (found - r).abs() <= 1e-5 * r.abs().max(1.0) && feasible {
                    None
                } else {
                    Some(format!(
                        "objective {found} (feasible: {feasible}), reference {r}"
                    ))
                }
            }
            ("infeasible", Status::Infeasible) | ("unbounded", Status::Unbounded) => None,
            (want, got) => Some(format!("status {}, reference {want}", got.as_str())),
        };
        if let Some(v) = verdict {
            failures.push(format!("{name}: {v}"));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
