//! How much memory this process may use: the machine's physical memory and
//! the address-space limit (`ulimit -v`) it runs under, the smaller of the
//! two being what a network's tensors must fit in.

/// The soft address-space limit in bytes, `None` when unlimited or unknown.
pub fn address_space_limit() -> Option<u64> {
    #[cfg(unix)]
    {
        let mut l = libc::rlimit {
            rlim_cur: 0,
            rlim_max: 0,
        };
        // SAFETY: getrlimit writes one rlimit.
        if unsafe { libc::getrlimit(libc::RLIMIT_AS, &mut l) } == 0
            && l.rlim_cur != libc::RLIM_INFINITY
        {
            // rlim_t is 32 bits on some targets.
            #[allow(clippy::unnecessary_cast)]
            return Some(l.rlim_cur as u64);
        }
    }
    None
}

/// The machine's physical memory in bytes (`MemTotal`), `None` if unknown.
pub fn physical_memory() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let kib: u64 = info
        .lines()
        .find_map(|l| l.strip_prefix("MemTotal:"))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kib * 1024)
}

/// The memory this process may use and what bounds it, e.g.
/// `(8 GiB, "the address-space limit (ulimit -v)")`; `None` if neither is known.
pub fn usable_memory() -> Option<(u64, &'static str)> {
    match (address_space_limit(), physical_memory()) {
        (Some(a), Some(p)) if a < p => Some((a, "the address-space limit (ulimit -v)")),
        (_, Some(p)) => Some((p, "this machine's memory (MemTotal)")),
        (Some(a), None) => Some((a, "the address-space limit (ulimit -v)")),
        (None, None) => None,
    }
}

/// Bytes as the user reads them: `23.4 GB`, `200 MB`.
pub fn format_bytes(bytes: f64) -> String {
    const UNITS: [&str; 6] = ["bytes", "kB", "MB", "GB", "TB", "PB"];
    let mut v = bytes;
    let mut unit = 0;
    while v >= 1000.0 && unit + 1 < UNITS.len() {
        v /= 1000.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{v:.0} {}", UNITS[0])
    } else {
        format!("{v:.1} {}", UNITS[unit])
    }
}
