// `disjunction` on a risk statement (it belongs to avoid statements), and a value that is not
// a `Disjunction`: the errors point at the clause and at the value.
// Built against the modelling core alone (see ../ui.rs): `riskcone` is this crate.
extern crate self as riskcone;
use {riskcone_dsl as dsl, riskcone_macros::model};
use riskcone::dsl::risk::{Delta, UncertainPolytope};

pub fn plan(delta: Delta, obstacles: Vec<UncertainPolytope>) {
    let _ = riskcone::model! {
        var p[2] in [-10, 10];
        risk "level" with chance(eps = 0.05), disjunction = hull {
            q = [p[0], p[1], 1], delta = delta.clone()
        };
        minimize p[0];
    };
    let _ = riskcone::model! {
        var p[2] in [-10, 10];
        avoid "square" with chance(eps = 0.05), disjunction = 3.0
            for j in 0..1, t in 1..2 { q = [p[0], p[1], 1], polytope = obstacles[j] };
        minimize p[0];
    };
}

fn main() {}
