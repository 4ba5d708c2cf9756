//! The benchmark harness of examples/bench_planners.rs and examples/scaling.rs (their shared
//! module, included here) and benches/compare_solvers.py.
//!
//! - medians, relative differences, tables, ticks and the comparison rows, on hand-worked
//!   values;
//! - the clocks: the thread's CPU clock (clock_gettime) against the process's clock ticks in
//!   /proc/self/stat, two independent counters;
//! - one planner measured on a small synthetic scene: the reported optimum is the planner's
//!   (`planners::solve`), the root relaxation bounds it from below;
//! - compare_solvers.py on CBF files with optima worked out by hand (a second-order cone and a
//!   rotated cone), its `--root` bounds between the relaxation and the optimum worked out by
//!   hand (either sense, a constant term, an infeasible root), and on the small synthetic
//!   planner against riskcone's optimum. SCIP
//!   (pyscipopt) is required under `CI=true` (the CI script installs it), CPLEX is optional;
//!   otherwise a missing solver prints a note and the check passes.

#[path = "../examples/bench_util/mod.rs"]
mod bench_util;

use std::path::{Path, PathBuf};
use std::process::Command;

use bench_util::*;
use riskcone::backends::BranchAndBound;
use riskcone::cbf;
use riskcone::dsl::{norm2, AffExpr, ConeProgram, Disjunction, Model};
use riskcone::planners::{self, Method};
use riskcone::scene::synthetic::{self, SyntheticOptions};

#[test]
fn medians_of_odd_and_even_counts() {
    let s = summarize(&[3.0, 1.0, 2.0]).unwrap();
    assert_eq!((s.median, s.min, s.max), (2.0, 1.0, 3.0));
    // Even count: the mean of the middle two, as Python's statistics.median([4, 1, 3, 2]).
    assert_eq!(summarize(&[4.0, 1.0, 3.0, 2.0]).unwrap().median, 2.5);
    assert!(summarize(&[]).is_none());
    assert!(summarize(&[1.0, f64::NAN]).is_none());
}

#[test]
fn median_of_runs_stopped_by_a_limit() {
    // Two of three finished: the median is the slower finished one.
    assert_eq!(median_finished(&[Some(1.0), None, Some(3.0)]), Some(3.0));
    // Two of three stopped: the median run did not finish.
    assert_eq!(median_finished(&[Some(1.0), None, None]), None);
    // Even count with one unfinished middle value: unknown, so not a number.
    assert_eq!(median_finished(&[Some(1.0), None]), None);
    assert_eq!(median_finished(&[]), None);
}

#[test]
fn relative_differences_and_lists() {
    assert!((rel_diff(-11.0, -11.000011) - 1e-6).abs() < 1e-9);
    assert_eq!(rel_diff(0.0, 0.0), 0.0);
    assert_eq!(parse_list("0,1, 2").unwrap(), vec![0, 1, 2]);
    assert!(parse_list("none").unwrap().is_empty());
    assert!(parse_list("1,x").is_err());
}

#[test]
fn tables_are_aligned_markdown() {
    let t = table(&["a", "long"], &[vec!["xyz".into(), "1".into()]]);
    let lines: Vec<&str> = t.lines().collect();
    assert_eq!(lines[0], "| a   | long |");
    assert_eq!(lines[1], "| --- | ---- |");
    assert_eq!(lines[2], "| xyz | 1    |");
}

#[test]
fn decade_ticks_are_labelled_in_seconds() {
    let t = decade_ticks(-3, 1);
    let labels: Vec<&str> = t.iter().map(|(_, s)| s.as_str()).collect();
    assert_eq!(labels, ["1 ms", "10 ms", "100 ms", "1 s", "10 s"]);
    assert_eq!(t[0].0, -3.0);
    assert_eq!(log_clamped(0.05, -3.0, 1.0), 0.05f64.log10());
    assert_eq!(log_clamped(0.0, -3.0, 1.0), -3.0);
    assert_eq!(log_clamped(1e6, -3.0, 1.0), 1.0);
}

#[test]
fn comparison_rows_give_ratios_and_flag_differing_optima() {
    let json = r#"[{"file": "a.cbf", "notes": ["cplex: skipped"],
        "scip_s": 2.0, "scip_cpu_s": 0.5, "scip_obj": -11.0000001, "scip_status": "optimal",
        "cplex_s": null, "cplex_cpu_s": null, "cplex_obj": null, "cplex_status": null}]"#;
    let others = parse_compare_json(json).unwrap();
    assert_eq!(others.len(), 1);
    assert_eq!(others[0].notes, ["cplex: skipped"]);
    let row = CompareRow::new("scene 1 MTA", 0.025, Some(-11.0), &others[0], true);
    assert_eq!(row.scip_s, Some(0.5));
    assert!(!row.flagged(), "1e-8 relative is within 1e-6");
    let cells = row.cells();
    assert_eq!(cells[5], "20.0x"); // 0.5 s / 25 ms
    assert_eq!(cells[4], "n/a");
    let wall = CompareRow::new("scene 1 MTA", 0.025, Some(-11.0), &others[0], false);
    assert_eq!(wall.cells()[5], "80.0x");
    let off = CompareRow::new("x", 0.025, Some(-10.9999), &others[0], true);
    assert!(off.flagged());
    assert!(off.cells()[7].ends_with("(!)"));
}

#[test]
fn bar_chart_draws_each_bar_to_its_height_with_its_notes() {
    // Two categories, two series, y from 0 to 100 (ticks every 50); one bar missing. The plot
    // area of a 760 x 460 chart with 60 px margins and a 190 px legend panel: x 60..510,
    // y 400 (value 0) up to 60 (value 100), so a bar of 25 spans 85 px (400 - 0.25 * 340).
    let svg = bar_chart(
        "t",
        "gap %",
        &["A".to_string(), "B".to_string()],
        &[
            Bars {
                label: "one".into(),
                colour: COLOURS[0],
                values: vec![
                    Some((25.0, "25%\n8 nodes".into())),
                    Some((100.0, "x".into())),
                ],
            },
            Bars {
                label: "two".into(),
                colour: COLOURS[1],
                values: vec![None, Some((50.0, "y".into()))],
            },
        ],
        100.0,
        50.0,
    );
    let bars: Vec<&str> = svg.lines().filter(|l| l.starts_with("<polygon")).collect();
    assert_eq!(bars.len(), 3, "{svg}");
    // Group A, series one: x from 0.1 to 0.5 of the first group (450 px / 2 groups).
    assert!(
        bars[0].contains("82.5,400.0 172.5,400.0 172.5,315.0 82.5,315.0"),
        "{}",
        bars[0]
    );
    for text in ["25%", "8 nodes", ">A<", ">B<", ">one<", ">two<", ">gap %<"] {
        assert!(svg.contains(text), "missing {text}");
    }
    // The two lines of a note: the first above the second.
    let y_of = |t: &str| -> f64 {
        let line = svg.lines().find(|l| l.contains(t)).unwrap();
        let y = line.split("y=\"").nth(1).unwrap();
        y[..y.find('"').unwrap()].parse().unwrap()
    };
    assert!(y_of(">25%<") < y_of(">8 nodes<"));
}

#[test]
fn thread_and_process_cpu_clocks_agree() {
    // The process clock is read first and last, so its interval holds the thread's: it
    // then advances at least as much (read after the thread clock, it missed the spin's
    // first instants: 0.29993 s for 0.3 s).
    let Some(pc0) = process_cpu_s() else {
        eprintln!("note: no process CPU clock here; skipping");
        return;
    };
    let (Some(t0), Some(p0)) = (thread_cpu_s(), process_cpu_ticks_s()) else {
        eprintln!("note: no /proc CPU clocks here (not Linux); skipping");
        return;
    };
    // Spin until the thread clock has advanced 0.3 s.
    let mut x = 0u64;
    while thread_cpu_s().unwrap() - t0 < 0.3 {
        for i in 0..10_000u64 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(i);
        }
    }
    std::hint::black_box(x);
    let dp = process_cpu_ticks_s().unwrap() - p0;
    // The process clock counts 10 ms ticks and every thread of the test binary (other tests
    // run in parallel): at least the 0.3 s of this thread, less a tick or two.
    assert!(
        dp >= 0.28,
        "process CPU advanced {dp} s for 0.3 s of thread CPU"
    );
    let dpc = process_cpu_s().unwrap() - pc0;
    assert!(
        dpc >= 0.3,
        "process clock advanced {dpc} s for 0.3 s of thread CPU"
    );
    let (_, t) = timed(|| std::thread::sleep(std::time::Duration::from_millis(50)));
    assert!(t.wall_s >= 0.05);
    assert!(t.cpu_s < 0.03, "sleeping used {} s of CPU", t.cpu_s);
}

fn small_scene() -> riskcone::scene::Scene {
    synthetic::generate(
        3,
        &SyntheticOptions {
            vehicles: 2,
            horizon: 5,
            max_modes: 2,
            samples_per_vehicle: 200,
            ..SyntheticOptions::default()
        },
    )
    .unwrap()
}

#[test]
fn measured_optimum_is_the_planners_and_the_root_bounds_it() {
    let scene = small_scene();
    let figs = measure_planner("small", &scene, Method::Mta, Disjunction::BigM, 1).unwrap();
    assert_eq!(figs.bnb.len(), 1);
    assert_eq!(figs.build.len(), 1);
    assert!(figs.build[0].wall_s > 0.0 && figs.root[0].wall_s > 0.0);
    let optimum = figs.optimum().expect("proven optimal");
    // The planner solved on its own, as `riskcone plan` does.
    let planner = planners::Planner::builder(&scene, Method::Mta)
        .build()
        .unwrap();
    let alone = planners::solve(&planner, &BranchAndBound::new(), &bnb_options(None)).unwrap();
    assert_eq!(alone.status, riskcone::backends::Status::Optimal);
    let want = alone.cost.unwrap();
    assert!(
        rel_diff(optimum, want) <= 1e-9,
        "measured {optimum}, planner {want}"
    );
    // A minimisation: the continuous relaxation is a lower bound.
    let root = figs.root_objective.expect("relaxation solved");
    assert!(
        root <= optimum + 1e-7 * optimum.abs().max(1.0),
        "{root} > {optimum}"
    );
    assert_eq!(figs.planner.binaries, planner.binaries);
}

fn python_has(module: &str) -> bool {
    Command::new("python3")
        .args(["-c", &format!("import {module}")])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

/// SCIP and CPLEX availability, or None (after a note) when the check is to be skipped.
fn solvers() -> Option<(bool, bool)> {
    let (scip, cplex) = (python_has("pyscipopt"), python_has("cplex"));
    if !scip {
        let message = "python3 with pyscipopt is not available (pip install pyscipopt)";
        if std::env::var("CI").as_deref() == Ok("true") {
            panic!("{message}; CI requires it");
        }
        eprintln!("note: skipping the compare_solvers.py check: {message}");
        return None;
    }
    if !cplex {
        eprintln!("note: cplex is not installed (pip install cplex): SCIP only");
    }
    Some((scip, cplex))
}

fn write_temp(name: &str, program: &ConeProgram) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("riskcone-bench-harness-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join(name);
    std::fs::write(&file, cbf::to_cbf_string(program).unwrap()).unwrap();
    file
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn close(a: Option<f64>, want: f64, tol: f64) -> bool {
    a.is_some_and(|a| (a - want).abs() <= tol * (1.0 + want.abs()))
}

#[test]
fn compare_script_finds_hand_worked_optima() {
    let Some((_, cplex)) = solvers() else { return };
    // min -(x + y), ||(x, y)|| <= 2.5, x, y integer in [-5, 5]: the integer points of the disc
    // with the largest x + y are (2, 1) and (1, 2) (|(2, 2)| = 2.83 > 2.5): optimum -3 (the
    // relaxation gives -2.5 sqrt 2 = -3.54).
    let mut m = Model::new();
    let x = m.add_integer("x", -5.0, 5.0).unwrap();
    let y = m.add_integer("y", -5.0, 5.0).unwrap();
    m.add(norm2(vec![AffExpr::from(x), AffExpr::from(y)]).leq(2.5))
        .unwrap();
    m.minimize(-(x + y));
    let soc = write_temp("soc.cbf", &m.compile().unwrap());
    // min (k - 2.6)^2 + z, k integer in [0, 5], z >= 0: k = 3, optimum 0.4^2 = 0.16; the
    // squared objective is written as an epigraph in a rotated cone (CBF's QR).
    let mut m = Model::new();
    let k = m.add_integer("k", 0.0, 5.0).unwrap();
    let z = m.add_bounded("z", 0.0, f64::INFINITY).unwrap();
    m.minimize((k - 2.6).square() + z);
    let qr = write_temp("qr.cbf", &m.compile().unwrap());
    let others = run_compare_script(root(), &[soc.clone(), qr.clone()], 1).unwrap();
    assert_eq!(others.len(), 2);
    for (o, want) in others.iter().zip([-3.0, 0.16]) {
        assert!(
            close(o.scip.objective, want, 1e-6),
            "SCIP on {}: {o:?}",
            o.file
        );
        assert!(o.scip.wall_s.is_some_and(|t| t > 0.0));
        assert!(o.scip.cpu_s.is_some());
        if cplex {
            assert!(
                close(o.cplex.objective, want, 1e-6),
                "CPLEX on {}: {o:?}",
                o.file
            );
        } else {
            assert!(o.cplex.objective.is_none());
            assert!(o.notes.iter().any(|n| n.contains("cplex")), "{:?}", o.notes);
        }
    }
    std::fs::remove_file(soc).ok();
    std::fs::remove_file(qr).ok();
}

#[test]
fn compare_script_skips_cplex_beyond_the_community_edition() {
    let Some((_, cplex)) = solvers() else { return };
    if !cplex {
        eprintln!("note: cplex is not installed: skipping the size-limit check");
        return;
    }
    // 1001 variables in [1, 2], minimise their sum: too big for the Community Edition.
    let mut m = Model::new();
    let v: Vec<_> = (0..1001)
        .map(|i| m.add_bounded(&format!("v{i}"), 1.0, 2.0).unwrap())
        .collect();
    let sum = v.iter().fold(AffExpr::from(0.0), |acc, x| acc + *x);
    m.minimize(sum);
    let file = write_temp("big.cbf", &m.compile().unwrap());
    let out = compare_script_output(
        std::slice::from_ref(&file),
        &["--solvers", "cplex", "--repeat", "1", "--json"],
    );
    let others = parse_compare_json(&out).unwrap();
    assert!(others[0].cplex.objective.is_none());
    assert!(
        others[0]
            .notes
            .iter()
            .any(|n| n.contains("Community Edition")),
        "{:?}",
        others[0].notes
    );
    std::fs::remove_file(file).ok();
}

#[test]
fn compare_script_agrees_with_the_planners_optimum() {
    let Some((_, cplex)) = solvers() else { return };
    let scene = small_scene();
    let planner = planners::Planner::builder(&scene, Method::Cvar)
        .build()
        .unwrap();
    let ours = planners::solve(&planner, &BranchAndBound::new(), &bnb_options(None))
        .unwrap()
        .cost
        .unwrap();
    let file = write_temp("small_cvar.cbf", &planner.program);
    let others = run_compare_script(root(), std::slice::from_ref(&file), 1).unwrap();
    // Both solve to relative gap 1e-6, SCIP with feasibility tolerance 1e-6 on the cones.
    assert!(
        close(others[0].scip.objective, ours, 1e-5),
        "{:?} vs {ours}",
        others[0]
    );
    if cplex {
        assert!(
            close(others[0].cplex.objective, ours, 1e-5),
            "{:?} vs {ours}",
            others[0]
        );
    }
    std::fs::remove_file(file).ok();
}

/// The standard output of `benches/compare_solvers.py` on `files` with `args`, which must
/// succeed.
fn compare_script_output(files: &[PathBuf], args: &[&str]) -> String {
    let out = Command::new("python3")
        .arg(root().join("benches/compare_solvers.py"))
        .args(files)
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// `compare_solvers.py --root --json` on `files`: per file, the SCIP and CPLEX root bounds
/// and the notes.
fn root_bounds(files: &[PathBuf]) -> Vec<(Option<f64>, Option<f64>, Vec<String>)> {
    let out = compare_script_output(files, &["--root", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| {
            let notes = r["notes"]
                .as_array()
                .unwrap()
                .iter()
                .map(|n| n.as_str().unwrap().to_string())
                .collect();
            (r["scip_root"].as_f64(), r["cplex_root"].as_f64(), notes)
        })
        .collect()
}

#[test]
fn compare_script_root_bounds_lie_between_the_relaxation_and_the_optimum() {
    let Some((_, cplex)) = solvers() else { return };
    // min -(x + y) over the disc ||(x, y)|| <= 2.5: with x, y integer the optimum is -3 and the
    // relaxation -2.5 sqrt 2 (by hand, as above); continuous, both are -2.5 sqrt 2. A root
    // bound is at least the relaxation and at most the optimum. Maximising x + y + 10 instead
    // (the file's sense and constant): optimum 13, relaxation 10 + 2.5 sqrt 2, the root bound
    // between them.
    let disc = |integer: bool, maximize: bool| {
        let mut m = Model::new();
        let (x, y) = if integer {
            (
                m.add_integer("x", -5.0, 5.0).unwrap(),
                m.add_integer("y", -5.0, 5.0).unwrap(),
            )
        } else {
            (
                m.add_bounded("x", -5.0, 5.0).unwrap(),
                m.add_bounded("y", -5.0, 5.0).unwrap(),
            )
        };
        m.add(norm2(vec![AffExpr::from(x), AffExpr::from(y)]).leq(2.5))
            .unwrap();
        if maximize {
            m.maximize(x + y + 10.0);
        } else {
            m.minimize(-(x + y));
        }
        m.compile().unwrap()
    };
    // x >= 1 and x <= 0 with x integer: no root bound at all.
    let mut m = Model::new();
    let x = m.add_integer("x", -5.0, 5.0).unwrap();
    m.add((1.0 * x).geq(1.0)).unwrap();
    m.add((1.0 * x).leq(0.0)).unwrap();
    m.minimize(1.0 * x);
    let files = [
        write_temp("root_int.cbf", &disc(true, false)),
        write_temp("root_cont.cbf", &disc(false, false)),
        write_temp("root_infeasible.cbf", &m.compile().unwrap()),
        write_temp("root_max.cbf", &disc(true, true)),
    ];
    let relaxation = -2.5 * 2f64.sqrt();
    let rows = root_bounds(&files);
    assert_eq!(rows.len(), 4);
    let within = |b: Option<f64>, lo: f64, hi: f64| {
        b.is_some_and(|b| b >= lo - 1e-6 * (1.0 + lo.abs()) && b <= hi + 1e-6 * (1.0 + hi.abs()))
    };
    let mut solvers_run = vec![0];
    if cplex {
        solvers_run.push(1);
    }
    for &s in &solvers_run {
        let pick = |r: &(Option<f64>, Option<f64>, Vec<String>)| if s == 0 { r.0 } else { r.1 };
        assert!(within(pick(&rows[0]), relaxation, -3.0), "{:?}", rows[0]);
        assert!(
            within(pick(&rows[1]), relaxation, relaxation),
            "{:?}",
            rows[1]
        );
        assert!(pick(&rows[2]).is_none(), "{:?}", rows[2]);
        assert!(
            within(pick(&rows[3]), 13.0, 10.0 - relaxation),
            "{:?}",
            rows[3]
        );
    }
    assert!(
        rows[2].2.iter().any(|n| n.contains("no finite root bound")),
        "{:?}",
        rows[2].2
    );
    for f in files {
        std::fs::remove_file(f).ok();
    }
}
