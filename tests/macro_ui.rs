//! Compile-fail tests of `model!`: each file of `tests/ui/` is one kind of mistake, and its
//! `.stderr` snapshot is the exact message (cause and fix) the user sees.
//! Refresh the snapshots after a deliberate change with `TRYBUILD=overwrite`.

#[test]
fn model_macro_mistakes() {
    let t = trybuild::TestCases::new();
    t.compile_fail("tests/ui/*.rs");
}
