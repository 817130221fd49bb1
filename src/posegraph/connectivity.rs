//! The gauge check: every vertex must be tied to a fixed vertex through
//! edges, or the normal equations are singular.

use super::graph::PoseGraph;

fn find(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}

/// The first vertex (in file order) whose connected part holds no fixed
/// vertex, if there is one.
pub fn unanchored_component(graph: &PoseGraph) -> Option<usize> {
    let n = graph.poses.len();
    let mut parent: Vec<usize> = (0..n).collect();
    for e in &graph.edges {
        let a = find(&mut parent, e.from);
        let b = find(&mut parent, e.to);
        if a != b {
            parent[a] = b;
        }
    }
    let mut anchored = vec![false; n];
    for k in 0..n {
        if graph.fixed[k] {
            let root = find(&mut parent, k);
            anchored[root] = true;
        }
    }
    (0..n).find(|&k| {
        let root = find(&mut parent, k);
        !anchored[root]
    })
}
