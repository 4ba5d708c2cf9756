use riskcone::backends::{BranchAndBound, Solver};
use riskcone::planners::{self, Method, PlannerOptions};
use riskcone::scene::Scene;
use std::time::Instant;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let what = args.get(1).map(|s| s.as_str()).unwrap_or("compile");
    let reps: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(20);
    let scene = Scene::load(Scene::scene1_path()).unwrap();
    if what == "cbf" {
        let p = planners::build(&scene, Method::Cvarr, &PlannerOptions::default()).unwrap();
        let text = riskcone::dsl::cbf::to_cbf_string(&p.program).unwrap();
        let back = riskcone::dsl::cbf::read_cbf(&text).unwrap();
        println!("equal {}", back == p.program);
        println!(
            "n {} {} m {} {} groups {} {}",
            p.program.n,
            back.n,
            p.program.m(),
            back.m(),
            p.program.groups.len(),
            back.groups.len()
        );
        for (g, h) in p.program.groups.iter().zip(&back.groups) {
            if g != h {
                println!("group differs {:?}\n vs {:?}", g, h);
                break;
            }
        }
        println!(
            "a equal {} b equal {} cones {} q {} p {}",
            p.program.a == back.a,
            p.program.b == back.b,
            p.program.cones == back.cones,
            p.program.q == back.q,
            p.program.p == back.p
        );
        return;
    }
    let only = std::env::var("M").ok();
    for m in [Method::Mta, Method::Mra, Method::Cvar, Method::Cvarr] {
        if only
            .as_ref()
            .is_some_and(|o| !format!("{m:?}").eq_ignore_ascii_case(o))
        {
            continue;
        }
        let mut tc = vec![];
        let mut ts = vec![];
        let mut nodes = 0;
        let mut obj = 0.0;
        let mut it = 0;
        for _ in 0..reps {
            let t = Instant::now();
            let p = planners::build(&scene, m, &PlannerOptions::default()).unwrap();
            tc.push(t.elapsed().as_secs_f64());
            if what == "solve" {
                let mut o = planners::default_solve_options(1e-6, None);
                o.verbose = std::env::var("V").is_ok();
                if let Some(t) = env("TH") {
                    o.threads = t as usize;
                }
                let t = Instant::now();
                let s = BranchAndBound::with_relaxation(
                    riskcone::backends::bnb::ClarabelRelaxation::tuned(tune),
                )
                .solve(&p.program, &o)
                .unwrap();
                ts.push(t.elapsed().as_secs_f64());
                nodes = s.stats.nodes;
                obj = s.objective.unwrap();
                it = s.stats.iterations;
            }
        }
        tc.sort_by(|a, b| a.partial_cmp(b).unwrap());
        ts.sort_by(|a, b| a.partial_cmp(b).unwrap());
        println!(
            "{:?} compile {:.2} ms solve {:.2} ms nodes {} iters {} obj {:.8}",
            m,
            tc[reps / 2] * 1e3,
            ts.get(reps / 2).map_or(0.0, |v| v * 1e3),
            nodes,
            it,
            obj
        );
    }
}
fn env(k: &str) -> Option<f64> {
    std::env::var(k).ok().and_then(|v| v.parse().ok())
}
fn tune(s: &mut clarabel::solver::DefaultSettings<f64>) {
    if let Some(v) = env("RI") {
        s.iterative_refinement_max_iter = v as u32;
    }
    if let Some(v) = env("RTOL") {
        s.iterative_refinement_reltol = v;
        s.iterative_refinement_abstol = v;
    }
    if let Some(v) = env("TOL") {
        s.tol_feas = v;
        s.tol_gap_abs = v;
        s.tol_gap_rel = v;
    }
    if let Some(v) = env("EQ") {
        s.equilibrate_max_iter = v as u32;
    }
    if let Some(v) = env("EQOFF") {
        s.equilibrate_enable = v == 0.0;
    }
    if let Some(v) = env("REG") {
        s.static_regularization_constant = v;
    }
    if let Some(v) = env("STEP") {
        s.max_step_fraction = v;
    }
    if let Some(v) = env("RATIO") {
        s.iterative_refinement_stop_ratio = v;
    }
}
