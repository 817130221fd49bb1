//! Bad g2o input: every kind gives a clear error naming the file and line,
//! never a panic; the command exits 1 and leaves existing outputs alone.

use std::path::Path;
use std::process::Command;
use uvo::posegraph::g2o::parse_g2o;
use uvo::posegraph::{InfoConvention, PoseGraph};

const V0: &str = "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1";
const V1: &str = "VERTEX_SE3:QUAT 1 1 0 0 0 0 0 1";
const V2: &str = "VERTEX_SE3:QUAT 2 2 0 0 0 0 0 1";
const INFO: &str = "1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1";

fn edge(i: i64, j: i64, info: &str) -> String {
    format!("EDGE_SE3:QUAT {i} {j} 1 0 0 0 0 0 1 {info}")
}

fn load(text: &str) -> anyhow::Result<PoseGraph> {
    let path = Path::new("bad.g2o");
    let file = parse_g2o(text, path)?;
    PoseGraph::from_g2o(&file, path, InfoConvention::G2o)
}

fn error_of(text: &str) -> String {
    format!("{:#}", load(text).expect_err("this input must be refused"))
}

fn assert_error(text: &str, location: &str, words: &str) {
    let msg = error_of(text);
    assert!(msg.contains(location), "error must name {location}: {msg}");
    assert!(msg.contains(words), "error must say {words:?}: {msg}");
}

#[test]
fn a_good_file_loads() {
    let text = format!(
        "# comment\n{V0}\n{V1}\n\n{V2}\n{}\n{}\nFIX 0\n",
        edge(0, 1, INFO),
        edge(1, 2, INFO)
    );
    let g = load(&text).unwrap();
    assert_eq!((g.poses.len(), g.edges.len()), (3, 2));
    assert_eq!(g.edges[1].line, 7);
}

#[test]
fn unknown_vertex_id_names_the_edge_line() {
    assert_error(
        &format!("{V0}\n{V1}\n{}\n", edge(0, 7, INFO)),
        "bad.g2o:3",
        "vertex 7",
    );
}

#[test]
fn duplicate_vertex_id_names_both_lines() {
    assert_error(
        &format!(
            "{V0}\n{V1}\nVERTEX_SE3:QUAT 1 5 5 5 0 0 0 1\n{}\n",
            edge(0, 1, INFO)
        ),
        "bad.g2o:3",
        "line 2",
    );
}

#[test]
fn malformed_lines_name_the_line_and_field() {
    assert_error(
        &format!("{V0}\nVERTEX_SE3:QUAT 1 1 0 0 0 0 1\n"),
        "bad.g2o:2",
        "needs 8 fields",
    );
    assert_error(
        &format!("{V0}\nVERTEX_SE3:QUAT 1 1 0 zero 0 0 0 1\n"),
        "bad.g2o:2",
        "not a number",
    );
    assert_error(
        &format!("{V0}\nVERTEX_SE3:QUAT 1 1 0 nan 0 0 0 1\n"),
        "bad.g2o:2",
        "not finite",
    );
    assert_error(
        &format!("{V0}\nVERTEX_SE3:QUAT x 1 0 0 0 0 0 1\n"),
        "bad.g2o:2",
        "not an integer",
    );
    assert_error(
        &format!("{V0}\n{V1}\nEDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1 1 0 0\n"),
        "bad.g2o:3",
        "needs 30 fields",
    );
    assert_error(
        &format!("{V0}\nVERTEX_SE2 1 0 0 0\n"),
        "bad.g2o:2",
        "unsupported record type",
    );
    assert_error(&format!("{V0}\nFIX\n"), "bad.g2o:2", "at least one");
    assert_error(
        &format!("{V0}\n{V1}\nFIX 4\n{}\n", edge(0, 1, INFO)),
        "bad.g2o:3",
        "vertex 4",
    );
    assert_error(
        &format!("{V0}\nVERTEX_SE3:QUAT 1 1 0 0 0 0 0 0\n"),
        "bad.g2o:2",
        "zero (or overflowing) quaternion",
    );
    assert_error(
        &format!("{V0}\nVERTEX_SE3:QUAT 1 1 0 0 1e300 1e300 0 1\n"),
        "bad.g2o:2",
        "zero (or overflowing) quaternion",
    );
    assert_error(
        &format!("{V0}\n{V1}\n{}\n", edge(1, 1, INFO)),
        "bad.g2o:3",
        "itself",
    );
    assert_error("# nothing here\n", "bad.g2o", "no VERTEX_SE3:QUAT");
}

#[test]
fn information_not_positive_definite_names_the_line() {
    let singular = "1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 0";
    assert_error(
        &format!("{V0}\n{V1}\n{}\n", edge(0, 1, singular)),
        "bad.g2o:3",
        "not positive definite",
    );
    let indefinite = "1 2 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1";
    assert_error(
        &format!("{V0}\n{V1}\n{}\n", edge(0, 1, indefinite)),
        "bad.g2o:3",
        "not positive definite",
    );
}

#[test]
fn disconnected_graph_names_a_vertex_line() {
    let text = format!("{V0}\n{V1}\n{V2}\n{}\n", edge(0, 1, INFO));
    assert_error(&text, "bad.g2o:3", "not connected");
    // Fixing a vertex of the other part makes the same graph solvable.
    let mut g = load(&format!("{text}FIX 0 2\n")).unwrap();
    uvo::posegraph::optimize(&mut g, &Default::default()).unwrap();
    // All vertices fixed: nothing to solve, and no failure.
    let mut g = load(&format!("{text}FIX 0 1 2\n")).unwrap();
    let report = uvo::posegraph::optimize(&mut g, &Default::default()).unwrap();
    assert_eq!(report.iterations, 0);
}

#[test]
fn the_command_exits_1_with_a_message_and_keeps_existing_outputs() {
    let dir = std::env::temp_dir().join(format!("uvo-posegraph-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.g2o");
    std::fs::write(&bad, format!("{V0}\n{V1}\n{}\n", edge(0, 9, INFO))).unwrap();
    let out = dir.join("out.txt");
    std::fs::write(&out, "keep me\n").unwrap();
    let run = Command::new(env!("CARGO_BIN_EXE_uvo"))
        .args(["posegraph", "--in"])
        .arg(&bad)
        .arg("--out-poses")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "stderr: {stderr}");
    assert!(
        stderr.contains("uvo: error:") && stderr.contains("bad.g2o:3"),
        "stderr: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "stderr: {stderr}");
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "keep me\n");

    // A good file solves and writes both outputs.
    let good = dir.join("good.g2o");
    std::fs::write(
        &good,
        format!(
            "{V0}\n{V1}\n{V2}\n{}\n{}\n",
            edge(0, 1, INFO),
            edge(1, 2, INFO)
        ),
    )
    .unwrap();
    let out_g2o = dir.join("solved.g2o");
    let run = Command::new(env!("CARGO_BIN_EXE_uvo"))
        .args(["posegraph", "--robust", "huber", "--in"])
        .arg(&good)
        .arg("--out-poses")
        .arg(&out)
        .arg("--out-g2o")
        .arg(&out_g2o)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(
        stdout.contains("initial cost:")
            && stdout.contains("final cost:")
            && stdout.contains("iterations:")
    );
    let poses = uvo::lie::pose_file::read_poses(&out).unwrap();
    assert_eq!(poses.len(), 3);
    assert!(
        (poses[2].t.x - 2.0).abs() < 1e-9,
        "consistent edges: vertex 2 at x = 2, got {}",
        poses[2].t.x
    );
    let solved = uvo::posegraph::g2o::read_g2o(&out_g2o).unwrap();
    assert_eq!((solved.vertices.len(), solved.edges.len()), (3, 2));
    std::fs::remove_dir_all(&dir).ok();
}
