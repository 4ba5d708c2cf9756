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

/// The CBLIB folder (`RISKCONE_CBLIB`, default `../shared/cblib`) when it has its
/// `manifest.json`; `None` with a printed note (`without` says what the test does instead)
/// when it is absent, a failure under `CI=true`, where it must be there.
pub fn cblib_dir(without: &str) -> Option<std::path::PathBuf> {
    let dir = std::env::var_os("RISKCONE_CBLIB")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| {
            std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/cblib")
        });
    if dir.join("manifest.json").is_file() {
        return Some(dir);
    }
    let message = format!("{} has no manifest.json", dir.display());
    if std::env::var("CI").as_deref() == Ok("true") {
        panic!("{message}; CI requires the CBLIB instances");
    }
    eprintln!("note: {without}: {message}");
    None
}

/// The provenance of a program written by hand: one constraint statement `label` that owns
/// all `m` rows (the `statements` and `rows` fields of a `ConeProgram` literal).
pub fn one_statement(
    label: &str,
    m: usize,
) -> (
    Vec<riskcone::dsl::program::StatementInfo>,
    Vec<riskcone::dsl::program::RowOrigin>,
) {
    use riskcone::dsl::program::{RowOrigin, RowTags, StatementInfo, StatementKind};
    let statements = vec![StatementInfo {
        label: label.into(),
        kind: StatementKind::Constraint,
    }];
    let rows = (0..m)
        .map(|index| RowOrigin {
            statement: 0,
            index,
            tags: RowTags::default(),
        })
        .collect();
    (statements, rows)
}

/// Run the `riskcone` binary with `args` (built only with the default `cli` feature).
#[cfg(feature = "cli")]
pub fn riskcone(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_riskcone"))
        .args(args)
        .output()
        .expect("runs")
}

/// A fresh directory under the system's temporary directory for one test (`name` keeps tests
/// apart, the process id keeps runs apart).
pub fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("riskcone-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A small synthetic scene as JSON (seed 0, 2 vehicles, horizon 4, 60 samples per vehicle, at
/// most 2 modes): quick to plan, for command-line tests.
pub fn small_scene_json() -> serde_json::Value {
    let scene = riskcone::scene::synthetic::generate(
        0,
        &riskcone::scene::synthetic::SyntheticOptions {
            vehicles: 2,
            horizon: 4,
            samples_per_vehicle: 60,
            max_modes: 2,
            ..Default::default()
        },
    )
    .unwrap();
    serde_json::from_str(&scene.to_json_string().unwrap()).unwrap()
}

/// Writes `text` to `dir/name` and returns the path as a string.
pub fn write_text(dir: &std::path::Path, name: &str, text: &str) -> String {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_string()
}

/// The process's standard error as text.
pub fn stderr(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}
