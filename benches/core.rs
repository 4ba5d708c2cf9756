//! Median time to build and compile an 8-step double-integrator model, and to solve it with
//! Clarabel: `cargo bench --bench core`.

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{dmatrix, dvector};
use riskcone::prelude::*;
use std::hint::black_box;

fn double_integrator() -> Model {
    let dt = 0.5;
    let a = dmatrix![1.0, 0.0, dt, 0.0; 0.0, 1.0, 0.0, dt; 0.0, 0.0, 1.0, 0.0; 0.0, 0.0, 0.0, 1.0];
    let b = dmatrix![dt * dt / 2.0, 0.0; 0.0, dt * dt / 2.0; dt, 0.0; 0.0, dt];
    let mut m = Model::new();
    let dynamics = Dynamics::lti(a, b).expect("valid dynamics");
    let traj = m
        .add_dynamics("x", "u", &dynamics, &dvector![0.0, 0.0, 1.0, 0.0], 8)
        .expect("valid trajectory");
    for t in 0..8 {
        let u = traj.u(t).expr();
        m.add(Constraint::boxed(&u, &dvector![-3.0, -3.0], &dvector![3.0, 3.0]).expect("box"))
            .expect("added");
        m.add(norm2(traj.x(t + 1).slice(2..4)).leq(10.0))
            .expect("added");
    }
    let xt = traj.x(8);
    m.minimize(xt[1].square() + xt[2].square() + xt[3].square() - &xt[0]);
    m
}

fn bench(c: &mut Criterion) {
    c.bench_function("build+compile double integrator T=8", |b| {
        b.iter(|| black_box(double_integrator().compile().expect("compiles")))
    });
    let program = double_integrator().compile().expect("compiles");
    c.bench_function("clarabel solve double integrator T=8", |b| {
        b.iter(|| {
            black_box(
                Clarabel
                    .solve(&program, &SolveOptions::default())
                    .expect("solves"),
            )
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
