//! One small mixed-integer SOCP solved by every backend through `&dyn Solver`: swapping the
//! backend is one line. Clarabel solves the continuous relaxation (`relax_integers`), the two
//! integer backends the program itself, and they agree.
//!
//! `cargo run --example swap_backends`

use riskcone_backends::{BranchAndBound, Clarabel, Enumerate, SolveOptions, Solver, Status};
use riskcone_dsl::{norm2, AffExpr, Model};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // A point p near a target, served by exactly one of three depots (binaries z_i): p must lie
    // within 1.2 of the chosen depot (a cone relaxed by Big-M for the others), each depot has
    // a fixed cost, and k trucks (an integer in 0..=4) must cover the distance p_x + 2.
    let depots = [(-2.0, 0.0, 1.0), (1.5, 1.5, 2.5), (2.0, -1.5, 0.5)];
    let target = (1.0, 0.2);
    let mut m = Model::new();
    let p = m.add_vector_bounded(
        "p",
        &nalgebra::dvector![-5.0, -5.0],
        &nalgebra::dvector![5.0, 5.0],
    )?;
    let z = m.add_binary_vector("z", depots.len())?;
    let k = m.add_integer("k", 0.0, 4.0)?;
    m.add_named("one depot", z.expr().sum().eq_to(1.0))?;
    for (i, &(dx, dy, _)) in depots.iter().enumerate() {
        let offset = vec![AffExpr::from(p[0]) - dx, AffExpr::from(p[1]) - dy];
        let radius = 1.2 + 10.0 * (1.0 - AffExpr::from(z[i]));
        m.add_named(&format!("near depot {i}"), norm2(offset).leq(radius))?;
    }
    m.add_named("trucks", (AffExpr::from(p[0]) + 2.0).leq(1.0 * k))?;
    let fixed_cost: AffExpr = depots.iter().zip(z.iter()).map(|(d, &zi)| d.2 * zi).sum();
    m.minimize((p[0] - target.0).square() + (p[1] - target.1).square() + fixed_cost + 0.8 * k);
    let program = m.compile()?;

    let relaxed = SolveOptions {
        relax_integers: true,
        ..SolveOptions::default()
    };
    let exact = SolveOptions::default();
    let (clarabel, enumerate, bnb) = (Clarabel, Enumerate::default(), BranchAndBound::new());
    let backends: [(&dyn Solver, &SolveOptions); 3] =
        [(&clarabel, &relaxed), (&enumerate, &exact), (&bnb, &exact)];

    let mut integer_optima = Vec::new();
    for (solver, options) in backends {
        let sol = solver.solve(&program, options)?;
        let objective = sol.objective.ok_or("no objective")?;
        let zs: Vec<String> = z
            .iter()
            .map(|&v| format!("{:.3}", sol.value(v) + 0.0))
            .collect();
        println!(
            "{:<15} {:<8} objective {objective:>10.6}  z = [{}]  k = {:.3}  ({} nodes)",
            solver.name(),
            sol.status.as_str(),
            zs.join(", "),
            sol.value(k) + 0.0,
            sol.stats.nodes,
        );
        if sol.status != Status::Optimal {
            return Err(format!("{} ended with {}", solver.name(), sol.status).into());
        }
        if solver.capabilities().integers {
            integer_optima.push(objective);
        }
    }
    let (a, b) = (integer_optima[0], integer_optima[1]);
    if (a - b).abs() > 1e-6 * a.abs().max(1.0) {
        return Err(format!("integer backends disagree: {a} vs {b}").into());
    }
    println!("Enumerate and BranchAndBound agree: {a:.6} (the relaxation's bound is lower)");
    Ok(())
}
