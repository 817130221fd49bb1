//! The `uvo eval --json` object: the figures as they serialise, except that
//! a KITTI figure over no segment is null rather than 0.0 (which would read
//! as a perfect score), with a `notes` entry saying why.

use super::evaluate::EvalFigures;
use super::text_table::no_segment_note;
use anyhow::Result;
use serde_json::Value;

/// Nulls `t_rel_pct` and `r_deg_per_100m` of an object whose `count` field is 0.
fn null_when_empty(v: &mut Value, count: &str) {
    let empty = v.get(count).and_then(Value::as_u64) == Some(0);
    if let (true, Some(o)) = (empty, v.as_object_mut()) {
        for key in ["t_rel_pct", "r_deg_per_100m"] {
            if o.contains_key(key) {
                o.insert(key.to_string(), Value::Null);
            }
        }
    }
}

pub fn figures_json(f: &EvalFigures) -> Result<Value> {
    let mut v = serde_json::to_value(f)?;
    if let Some(seqs) = v.get_mut("sequences").and_then(Value::as_array_mut) {
        for s in seqs {
            null_when_empty(s, "segments");
            if let Some(lengths) = s.get_mut("per_length").and_then(Value::as_array_mut) {
                for l in lengths {
                    null_when_empty(l, "segments");
                }
            }
        }
    }
    if let Some(p) = v.get_mut("pooled") {
        null_when_empty(p, "segments");
    }
    if let Some(m) = v.get_mut("mean_of_sequences") {
        null_when_empty(m, "scored_sequences");
    }
    if let (Some(note), Some(o)) = (no_segment_note(f), v.as_object_mut()) {
        o.insert("notes".into(), Value::from(vec![note]));
    }
    Ok(v)
}
