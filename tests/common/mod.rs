//! Helpers shared by the integration tests (a `tests/common/` module is not a test target).
// Each test crate uses some of these helpers, not all.
#![allow(dead_code)]

use riskcone::scene::Scene;

/// The paper's scene 1 from `RISKCONE_SCENE1` (or the default path); `None` with a printed
/// note when the file is absent, a failure under `CI=true`, where it must be there.
pub fn scene1() -> Option<Scene> {
    let path = Scene::scene1_path();
    if path.exists() {
        return Some(Scene::load(&path).unwrap());
    }
    if std::env::var("CI").as_deref() == Ok("true") {
        panic!("scene 1 data missing at {} under CI=true", path.display());
    }
    eprintln!(
        "note: {} not found; set RISKCONE_SCENE1 to run the scene-1 tests",
        path.display()
    );
    None
}

/// Run the `riskcone` binary with `args`.
pub fn riskcone(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_riskcone"))
        .args(args)
        .output()
        .expect("runs")
}
