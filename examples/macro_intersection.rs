//! A small intersection with the `model!` macro: the ego (a planar double integrator) drives
//! east through a crossing while two other cars, seen as uncertain boxes, cross its path. Each
//! car's face moments are estimated from generated samples of its position (one car may go on
//! or brake: two modes), and the ego keeps the joint collision probability over all cars and
//! steps below 5 % (Boole's inequality, trusted moments: the paper's MTA planner). Solved with
//! riskcone's branch and bound.
//!
//! `cargo run --release --example macro_intersection`

use nalgebra::{dmatrix, dvector, DVector};
use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use riskcone::backends::BranchAndBound;
use riskcone::dsl::risk::{FaceDelta, PolytopeMode, UncertainPolytope};
use riskcone::dsl::uncertainty::EstimatedMode;
use riskcone::prelude::*;

const STEPS: usize = 6;
const DT: f64 = 0.5;
/// Samples per mode and step (the paper's scene has about 1750 per mode).
const SAMPLES: usize = 400;

/// One mode of a car at one step: its four faces, inflated by the ego's radius, with moments
/// estimated from noisy samples of the car's centre. Outside the face with outward normal n:
/// `delta^T [p; 1] = -n^T p + n^T c + half = 0` on the face, `<= 0` outside.
fn car_mode(
    weight: f64,
    centre: [f64; 2],
    half: [f64; 2],
    sigma: f64,
    rng: &mut StdRng,
) -> Result<PolytopeMode, Box<dyn std::error::Error>> {
    let noise = Normal::new(0.0, sigma)?;
    let centres: Vec<[f64; 2]> = (0..SAMPLES)
        .map(|_| [centre[0] + noise.sample(rng), centre[1] + noise.sample(rng)])
        .collect();
    let normals = [
        ([1.0, 0.0], half[0]),
        ([-1.0, 0.0], half[0]),
        ([0.0, 1.0], half[1]),
        ([0.0, -1.0], half[1]),
    ];
    let faces = normals
        .iter()
        .map(|&(n, h): &([f64; 2], f64)| {
            let rows: Vec<[f64; 3]> = centres
                .iter()
                .map(|c| [-n[0], -n[1], n[0] * c[0] + n[1] * c[1] + h])
                .collect();
            EstimatedMode::from_arrays(&rows).map(FaceDelta::Estimated)
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(PolytopeMode { weight, faces })
}

/// `cars[j][t]`: car j at step t = 0..=STEPS.
fn cars(rng: &mut StdRng) -> Result<Vec<Vec<UncertainPolytope>>, Box<dyn std::error::Error>> {
    let ego_radius = 0.3;
    let half = [0.5 + ego_radius, 0.25 + ego_radius];
    let mut northbound = Vec::new();
    let mut southbound = Vec::new();
    for t in 0..=STEPS {
        let s = t as f64 * DT;
        // Car 0 drives north across the ego's lane; it goes on (70 %) or brakes (30 %).
        northbound.push(UncertainPolytope {
            modes: vec![
                car_mode(0.7, [3.0, -2.0 + 1.5 * s], [half[1], half[0]], 0.1, rng)?,
                car_mode(0.3, [3.0, -2.0 + 0.5 * s], [half[1], half[0]], 0.1, rng)?,
            ],
        });
        // Car 1 drives south, further east.
        southbound.push(UncertainPolytope {
            modes: vec![car_mode(
                1.0,
                [5.5, 2.5 - 1.2 * s],
                [half[1], half[0]],
                0.15,
                rng,
            )?],
        });
    }
    Ok(vec![northbound, southbound])
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut rng = StdRng::seed_from_u64(2023);
    let cars = cars(&mut rng)?;
    let a = dmatrix![1.0, 0.0, DT, 0.0; 0.0, 1.0, 0.0, DT; 0.0, 0.0, 1.0, 0.0; 0.0, 0.0, 0.0, 1.0];
    let b = dmatrix![DT * DT / 2.0, 0.0; 0.0, DT * DT / 2.0; DT, 0.0; 0.0, DT];
    let x0: DVector<f64> = dvector![0.0, 0.0, 2.0, 0.0];
    let (umax, vmax, lane) = (3.0, 4.0, 1.5);

    let planner = riskcone::model! {
        horizon T = 6;
        state x[4] = x0;
        input u[2];
        dynamics x[t+1] == a * x[t] + b * u[t];
        for t in 0..T {
            constraint "acceleration": norm2(u[t]) <= umax;
        }
        for t in 1..=T {
            constraint "speed": norm2(x[t][2..4]) <= vmax;
            constraint "lane": -lane <= x[t][1];
            constraint "lane": x[t][1] <= lane;
        }
        avoid "cars" with chance(eps = 0.05), big_m = 100
            for j in 0..2, t in 1..=T {
                q = [x[t][0], x[t][1], 1],
                polytope = cars[j][t]
            };
        // Go far east, end in the lane's centre and slow.
        minimize x[T][1]^2 + 0.1 * x[T][2]^2 + x[T][3]^2 - x[T][0];
    }?;

    let program = planner.model.compile()?;
    println!(
        "cone program: {} variables ({} binary), {} rows",
        program.n,
        program.num_binaries(),
        program.a.m
    );
    let sol = BranchAndBound::new().solve(&program, &SolveOptions::default())?;
    println!(
        "status {}, objective {:.4}",
        sol.status,
        sol.objective.unwrap_or(f64::NAN)
    );
    for t in 0..=STEPS {
        let x = sol.eval_vec(planner.trajectory.x(t));
        println!(
            "t = {t}: p = ({:6.3}, {:6.3}), v = ({:6.3}, {:6.3})",
            x[0], x[1], x[2], x[3]
        );
    }
    Ok(())
}
