//! The crate's example, compiled and run as a test.

#[path = "../examples/paper.rs"]
mod paper;

#[test]
fn the_paper_example_runs() {
    paper::main().unwrap();
}
