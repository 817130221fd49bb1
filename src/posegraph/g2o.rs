//! The g2o text format, record by record, for 3D pose graphs:
//!
//! ```text
//! VERTEX_SE3:QUAT id x y z qx qy qz qw
//! EDGE_SE3:QUAT   i j x y z qx qy qz qw  I11 I12 .. I16 I22 .. I66   (21 numbers)
//! FIX id [id ...]
//! ```
//!
//! This layer keeps the numbers exactly as written (quaternions are not
//! normalised here), so that read -> write -> read is exact. Meaning (poses,
//! information in `[rho; phi]`) is given to them by [`super::graph`].
//! Errors name the file and the 1-based line.

use anyhow::{bail, Context, Result};
use std::fmt::Write as _;
use std::path::Path;

pub const VERTEX_TAG: &str = "VERTEX_SE3:QUAT";
pub const EDGE_TAG: &str = "EDGE_SE3:QUAT";
pub const FIX_TAG: &str = "FIX";

/// Translation `x y z` then quaternion `qx qy qz qw`, as in the file.
pub type PoseNumbers = [f64; 7];

#[derive(Clone, Debug, PartialEq)]
pub struct VertexRecord {
    pub id: i64,
    pub pose: PoseNumbers,
    pub line: usize,
}

#[derive(Clone, Debug, PartialEq)]
pub struct EdgeRecord {
    pub from: i64,
    pub to: i64,
    /// The measured pose of `to` in the frame of `from`: `T_from^-1 T_to`.
    pub measurement: PoseNumbers,
    /// Upper triangle of the 6x6 information, row by row, order x y z then
    /// the quaternion's vector part.
    pub information: [f64; 21],
    pub line: usize,
}

#[derive(Clone, Debug, PartialEq)]
pub struct FixRecord {
    pub id: i64,
    pub line: usize,
}

/// The records of one g2o file, in file order within each kind.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct G2oFile {
    pub vertices: Vec<VertexRecord>,
    pub edges: Vec<EdgeRecord>,
    pub fixed: Vec<FixRecord>,
}

/// Index of entry `(r, c)` of a symmetric 6x6 in the 21-number upper triangle.
pub fn upper_triangle_index(r: usize, c: usize) -> usize {
    let (r, c) = if r <= c { (r, c) } else { (c, r) };
    // Rows 0..r hold 6 + 5 + ... + (6 - r + 1) numbers.
    6 * r - r * r.saturating_sub(1) / 2 + (c - r)
}

fn parse_id(tok: &str, path: &Path, line: usize, what: &str) -> Result<i64> {
    tok.parse::<i64>().map_err(|_| {
        anyhow::anyhow!(
            "{}:{}: {} is not an integer id: {:?}",
            path.display(),
            line,
            what,
            tok
        )
    })
}

fn parse_f64(tok: &str, path: &Path, line: usize, field: usize) -> Result<f64> {
    let v: f64 = tok.parse().map_err(|_| {
        anyhow::anyhow!(
            "{}:{}: field {} is not a number: {:?}",
            path.display(),
            line,
            field,
            tok
        )
    })?;
    if !v.is_finite() {
        bail!(
            "{}:{}: field {} is not finite ({})",
            path.display(),
            line,
            field,
            tok
        );
    }
    Ok(v)
}

fn expect_fields(
    fields: &[&str],
    n: usize,
    tag: &str,
    layout: &str,
    path: &Path,
    line: usize,
) -> Result<()> {
    if fields.len() != n {
        bail!(
            "{}:{}: {} needs {} fields after the tag ({}), found {}",
            path.display(),
            line,
            tag,
            n,
            layout,
            fields.len()
        );
    }
    Ok(())
}

/// Parses g2o text. Blank lines and lines starting with `#` are skipped; any
/// other record type is refused (this tool solves 3D pose graphs only).
pub fn parse_g2o(text: &str, path: &Path) -> Result<G2oFile> {
    let mut file = G2oFile::default();
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let trimmed = raw.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let mut tokens = trimmed.split_whitespace();
        let tag = tokens.next().expect("non-empty line has a token");
        let fields: Vec<&str> = tokens.collect();
        match tag {
            VERTEX_TAG => {
                expect_fields(&fields, 8, tag, "id x y z qx qy qz qw", path, line)?;
                let id = parse_id(fields[0], path, line, "vertex id")?;
                let mut pose = [0.0; 7];
                for (n, v) in pose.iter_mut().enumerate() {
                    *v = parse_f64(fields[1 + n], path, line, 3 + n)?;
                }
                file.vertices.push(VertexRecord { id, pose, line });
            }
            EDGE_TAG => {
                expect_fields(
                    &fields,
                    30,
                    tag,
                    "i j x y z qx qy qz qw and 21 information numbers",
                    path,
                    line,
                )?;
                let from = parse_id(fields[0], path, line, "first vertex id")?;
                let to = parse_id(fields[1], path, line, "second vertex id")?;
                let mut measurement = [0.0; 7];
                for (n, v) in measurement.iter_mut().enumerate() {
                    *v = parse_f64(fields[2 + n], path, line, 4 + n)?;
                }
                let mut information = [0.0; 21];
                for (n, v) in information.iter_mut().enumerate() {
                    *v = parse_f64(fields[9 + n], path, line, 11 + n)?;
                }
                file.edges.push(EdgeRecord {
                    from,
                    to,
                    measurement,
                    information,
                    line,
                });
            }
            FIX_TAG => {
                if fields.is_empty() {
                    bail!(
                        "{}:{}: FIX needs at least one vertex id",
                        path.display(),
                        line
                    );
                }
                for f in fields {
                    let id = parse_id(f, path, line, "fixed vertex id")?;
                    file.fixed.push(FixRecord { id, line });
                }
            }
            other => bail!(
                "{}:{}: unsupported record type {:?} (this tool reads {}, {} and {})",
                path.display(),
                line,
                other,
                VERTEX_TAG,
                EDGE_TAG,
                FIX_TAG
            ),
        }
    }
    if file.vertices.is_empty() {
        bail!("{}: no {} vertex in the file", path.display(), VERTEX_TAG);
    }
    Ok(file)
}

pub fn read_g2o(path: &Path) -> Result<G2oFile> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read g2o file", path.display()))?;
    parse_g2o(&text, path)
}

/// Formats the records: vertices, then FIX, then edges. Numbers are written
/// in Rust's shortest form that parses back to the same `f64`, which is what
/// makes the round trip exact.
pub fn format_g2o(file: &G2oFile) -> String {
    let mut s = String::with_capacity(file.vertices.len() * 100 + file.edges.len() * 300);
    for v in &file.vertices {
        write!(s, "{} {}", VERTEX_TAG, v.id).expect("write to String");
        for x in &v.pose {
            write!(s, " {}", x).expect("write to String");
        }
        s.push('\n');
    }
    if !file.fixed.is_empty() {
        s.push_str(FIX_TAG);
        for f in &file.fixed {
            write!(s, " {}", f.id).expect("write to String");
        }
        s.push('\n');
    }
    for e in &file.edges {
        write!(s, "{} {} {}", EDGE_TAG, e.from, e.to).expect("write to String");
        for x in e.measurement.iter().chain(e.information.iter()) {
            write!(s, " {}", x).expect("write to String");
        }
        s.push('\n');
    }
    s
}

pub fn write_g2o(path: &Path, file: &G2oFile) -> Result<()> {
    crate::files::write_atomic(path, format_g2o(file).as_bytes())
}
