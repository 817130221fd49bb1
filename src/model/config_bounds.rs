//! Upper bounds on a network config, checked before anything is allocated:
//! a config that cannot fit is refused naming its field, the limit and the
//! largest value that would fit, instead of aborting on an allocation
//! (`conv_widths` of 4e9) or filling the machine until the kernel kills it
//! (`lstm_layers` of 1e6).
//!
//! Two limits: this machine's memory (or `ulimit -v` where smaller) must
//! hold every parameter four times over (the weights, their gradients and
//! Adam's two moments, f32), and each parameter tensor must fit one buffer
//! of the adapter (when one is open: [`check_adapter`]).

use super::config::{NetworkConfig, CONV_LAYERS, OUTPUT_WIDTH};
use anyhow::{bail, Result};
use uvo_engine::host_memory::{format_bytes, usable_memory};

/// Most LSTM layers: each adds kernels per time step to every plan, and the
/// plan of a thousand-layer network would take longer to record than to
/// train (DeepVO and the paper use 2).
pub const MAX_LSTM_LAYERS: usize = 64;

/// Copies of every parameter a training run holds (weights, gradients, Adam's m and v).
const COPIES: f64 = 4.0;

/// The parameter tensors' element counts, as f64 so that no width overflows.
fn tensor_sizes(cfg: &NetworkConfig) -> Vec<(&'static str, f64)> {
    let mut out = Vec::new();
    let mut cin = super::config::INPUT_CHANNELS as f64;
    for (i, &(_, k, _)) in CONV_LAYERS.iter().enumerate() {
        let cout = cfg.conv_widths[i] as f64;
        out.push(("conv_widths", cout * cin * (k * k) as f64));
        out.push(("conv_widths", 2.0 * cout));
        cin = cout;
    }
    let (h, layers) = (cfg.lstm_hidden as f64, cfg.lstm_layers as f64);
    let feature = *cfg.conv_widths.last().unwrap_or(&1) as f64;
    out.push(("lstm_hidden", 4.0 * h * (feature + h + 2.0)));
    out.push((
        "lstm_layers",
        (layers - 1.0).max(0.0) * 4.0 * h * (2.0 * h + 2.0),
    ));
    let fc = cfg.fc_width as f64;
    out.push((
        "fc_width",
        fc * (h + 1.0) + OUTPUT_WIDTH as f64 * (fc + 1.0),
    ));
    out
}

/// The bytes a training run keeps for the parameters of `cfg`.
pub fn parameter_bytes(cfg: &NetworkConfig) -> f64 {
    4.0 * COPIES * tensor_sizes(cfg).iter().map(|(_, n)| n).sum::<f64>()
}

/// The config's fields that the bounds search over, each with a setter.
fn fields(cfg: &NetworkConfig) -> Vec<(String, usize, Box<dyn Fn(&mut NetworkConfig, usize)>)> {
    let mut out: Vec<(String, usize, Box<dyn Fn(&mut NetworkConfig, usize)>)> = Vec::new();
    for (i, (layer, _, _)) in CONV_LAYERS.iter().enumerate() {
        out.push((
            format!("conv_widths[{i}] ({layer})"),
            cfg.conv_widths[i],
            Box::new(move |c, v| c.conv_widths[i] = v),
        ));
    }
    out.push((
        "lstm_hidden".into(),
        cfg.lstm_hidden,
        Box::new(|c, v| c.lstm_hidden = v),
    ));
    out.push((
        "lstm_layers".into(),
        cfg.lstm_layers,
        Box::new(|c, v| c.lstm_layers = v),
    ));
    out.push((
        "fc_width".into(),
        cfg.fc_width,
        Box::new(|c, v| c.fc_width = v),
    ));
    out
}

/// The largest value of one field for which `fits` holds, the others as they are (0 if none).
fn largest_fitting(
    cfg: &NetworkConfig,
    set: &dyn Fn(&mut NetworkConfig, usize),
    current: usize,
    fits: &dyn Fn(&NetworkConfig) -> bool,
) -> usize {
    let (mut lo, mut hi) = (0usize, current);
    let mut c = cfg.clone();
    while lo < hi {
        let mid = lo + (hi - lo).div_ceil(2);
        set(&mut c, mid.max(1));
        if fits(&c) {
            lo = mid;
        } else {
            hi = mid - 1;
        }
    }
    lo
}

/// The field furthest over its own largest fitting value, for the message.
fn worst_field(
    cfg: &NetworkConfig,
    fits: &dyn Fn(&NetworkConfig) -> bool,
) -> (String, usize, usize) {
    fields(cfg)
        .into_iter()
        .map(|(name, value, set)| {
            let max = largest_fitting(cfg, set.as_ref(), value, fits);
            (name, value, max)
        })
        .max_by(|a, b| {
            let over = |x: &(String, usize, usize)| x.1 as f64 / x.2.max(1) as f64;
            over(a).total_cmp(&over(b))
        })
        .expect("a config has fields")
}

/// Refuses a config whose parameters would not fit in `budget` bytes of memory.
pub fn check_memory(cfg: &NetworkConfig, budget: Option<(u64, &str)>) -> Result<()> {
    if cfg.lstm_layers > MAX_LSTM_LAYERS {
        bail!(
            "field lstm_layers ({}): at most {MAX_LSTM_LAYERS} (every layer adds kernels per time step to each plan)",
            cfg.lstm_layers
        );
    }
    let Some((budget, what)) = budget else {
        return Ok(());
    };
    let fits = |c: &NetworkConfig| parameter_bytes(c) <= budget as f64;
    if fits(cfg) {
        return Ok(());
    }
    let (name, value, max) = worst_field(cfg, &fits);
    bail!(
        "field {name} ({value}): the network's parameters would need {} (weights, gradients and Adam's two moments, f32), \
         over {what} of {}; at most {max} fits with the other fields as they are",
        format_bytes(parameter_bytes(cfg)),
        format_bytes(budget as f64)
    )
}

/// [`check_memory`] against the memory this process may use.
pub fn check_machine(cfg: &NetworkConfig) -> Result<()> {
    check_memory(cfg, usable_memory())
}

/// Refuses a config whose largest parameter tensor would not fit one buffer
/// of `max_buffer_bytes` (the adapter's limit).
pub fn check_adapter(cfg: &NetworkConfig, max_buffer_bytes: u64) -> Result<()> {
    let fits = |c: &NetworkConfig| {
        tensor_sizes(c)
            .iter()
            .all(|(_, n)| 4.0 * n <= max_buffer_bytes as f64)
    };
    if fits(cfg) {
        return Ok(());
    }
    let (name, value, max) = worst_field(cfg, &fits);
    bail!(
        "field {name} ({value}): a parameter tensor would exceed this adapter's limit of {} in one buffer; \
         at most {max} fits with the other fields as they are",
        format_bytes(max_buffer_bytes as f64)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_presets_fit_a_small_machine_and_huge_fields_are_named() {
        for name in NetworkConfig::PRESETS {
            let cfg = NetworkConfig::preset(name).unwrap();
            check_memory(&cfg, Some((2_000_000_000, "a 2 GB machine"))).unwrap();
            check_adapter(&cfg, 128 << 20).unwrap();
        }
        let mut cfg = NetworkConfig::micro();
        cfg.conv_widths[8] = 4_000_000_000;
        let e = check_memory(&cfg, Some((23_000_000_000, "this machine's memory"))).unwrap_err();
        let e = e.to_string();
        assert!(
            e.contains("conv_widths[8] (conv6) (4000000000)") && e.contains("23.0 GB"),
            "{e}"
        );
        // The value the message names as the most that fits does fit, and one more does not.
        let max: usize = e
            .rsplit("at most ")
            .next()
            .unwrap()
            .split(' ')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        let mut at = cfg.clone();
        at.conv_widths[8] = max;
        assert!(check_memory(&at, Some((23_000_000_000, "m"))).is_ok());
        at.conv_widths[8] = max + 1;
        assert!(check_memory(&at, Some((23_000_000_000, "m"))).is_err());
        let mut cfg = NetworkConfig::micro();
        cfg.lstm_layers = 1_000_000;
        let e = check_memory(&cfg, None).unwrap_err().to_string();
        assert!(
            e.contains("lstm_layers (1000000)") && e.contains("at most 64"),
            "{e}"
        );
        let mut cfg = NetworkConfig::micro();
        cfg.lstm_hidden = 100_000;
        let e = check_adapter(&cfg, 128 << 20).unwrap_err().to_string();
        assert!(
            e.contains("lstm_hidden (100000)") && e.contains("134.2 MB"),
            "{e}"
        );
    }
}
