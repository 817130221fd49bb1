//! Buffer planning by liveness: each virtual buffer lives over an inclusive
//! interval of steps; buffers whose intervals are disjoint share one
//! physical buffer. Greedy by size (largest first, first slot that is free
//! over the whole interval), as in ratchet's planner. Buffers used by the
//! same step always overlap there, so one dispatch never sees two of its
//! operands in one buffer.

/// A virtual buffer to place.
#[derive(Clone, Copy, Debug)]
pub struct Lifetime {
    pub bytes: u64,
    pub first: usize,
    pub last: usize,
}

/// Where each virtual buffer went and what the physical buffers cost.
#[derive(Clone, Debug)]
pub struct Assignment {
    /// Physical slot of each virtual buffer.
    pub slot_of: Vec<usize>,
    /// Size of each physical slot (its largest member).
    pub slot_bytes: Vec<u64>,
}

impl Assignment {
    pub fn planned_bytes(&self) -> u64 {
        self.slot_bytes.iter().sum()
    }
}

pub fn assign(lifetimes: &[Lifetime]) -> Assignment {
    let mut order: Vec<usize> = (0..lifetimes.len()).collect();
    // Largest first; ties by start so the result does not depend on sort stability.
    order.sort_by(|&a, &b| {
        lifetimes[b]
            .bytes
            .cmp(&lifetimes[a].bytes)
            .then(lifetimes[a].first.cmp(&lifetimes[b].first))
            .then(a.cmp(&b))
    });
    let mut slot_of = vec![usize::MAX; lifetimes.len()];
    let mut slot_bytes: Vec<u64> = Vec::new();
    let mut slot_members: Vec<Vec<usize>> = Vec::new();
    for v in order {
        let l = lifetimes[v];
        let free = slot_members.iter().position(|members| {
            members.iter().all(|&m| {
                let o = lifetimes[m];
                o.last < l.first || l.last < o.first
            })
        });
        let slot = match free {
            Some(s) => s,
            None => {
                slot_bytes.push(l.bytes);
                slot_members.push(Vec::new());
                slot_bytes.len() - 1
            }
        };
        slot_members[slot].push(v);
        slot_of[v] = slot;
    }
    Assignment {
        slot_of,
        slot_bytes,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disjoint_lifetimes_share_and_overlapping_do_not() {
        let l = |bytes, first, last| Lifetime { bytes, first, last };
        let lts = [l(100, 0, 1), l(80, 2, 3), l(60, 1, 2), l(100, 4, 4)];
        let a = assign(&lts);
        assert_eq!(a.slot_of[0], a.slot_of[1], "0 and 1 are disjoint");
        assert_eq!(a.slot_of[0], a.slot_of[3]);
        assert_ne!(a.slot_of[2], a.slot_of[0], "2 overlaps 0 and 1");
        assert_eq!(a.planned_bytes(), 160);
        for (i, x) in lts.iter().enumerate() {
            for (j, y) in lts.iter().enumerate() {
                if i != j && a.slot_of[i] == a.slot_of[j] {
                    assert!(
                        x.last < y.first || y.last < x.first,
                        "{i} and {j} overlap but share"
                    );
                }
            }
            assert!(a.slot_bytes[a.slot_of[i]] >= x.bytes);
        }
    }
}
