// A model without an objective.
fn main() {
    let _ = riskcone::model! {
        var y in [0, 1];
        constraint y >= 0.5;
    };
}
