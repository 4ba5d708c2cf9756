// Names that are not variables of the model.
fn main() {
    let a = nalgebra::dmatrix![1.0, 1.0; 0.0, 1.0];
    let b = nalgebra::dmatrix![0.0; 1.0];
    let x0 = nalgebra::dvector![0.0, 0.0];
    let _ = riskcone::model! {
        horizon T = 3;
        state x[2] = x0;
        input u[1];
        var y;
        dynamics x[t+1] == a * x[t] + b * v[t];
        for t in 0..T {
            constraint w[t] <= 1.0;
        }
        minimize yy;
    };
}
