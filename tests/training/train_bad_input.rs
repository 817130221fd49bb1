//! Bad input to training and inference gives a clear error naming the
//! problem: missing data folder, unknown sequence, checkpoint of another
//! network config, images of another size.

use crate::train_support;
use train_support::{micro_world, temp_dir};
use uvo::gpu::Gpu;
use uvo::model::NetworkConfig;
use uvo::train::{train, TrainOptions};

fn err_of(opts: &TrainOptions) -> String {
    let gpu = Gpu::shared().unwrap();
    format!("{:#}", train(&gpu, opts).unwrap_err())
}

fn micro_options(data: &std::path::Path, out: std::path::PathBuf) -> TrainOptions {
    let mut o = TrainOptions::new(data, vec!["00".into()], vec![], out);
    o.preset = "micro".into();
    o.steps = Some(1);
    o.batch = 1;
    o.seq_len = 3;
    o.window = 2;
    o
}

#[test]
fn bad_inputs_are_named() {
    let root = temp_dir("train-bad");
    let data = root.join("data");
    micro_world(&data, 1, 6, 2);

    let e = err_of(&micro_options(&root.join("nowhere"), root.join("r0")));
    assert!(e.contains("does not exist") && e.contains("nowhere"), "{e}");

    let mut o = micro_options(&data, root.join("r1"));
    o.train = vec!["07".into()];
    let e = err_of(&o);
    assert!(
        e.contains("unknown sequence \"07\"") && e.contains("00"),
        "{e}"
    );
    let mut o = micro_options(&data, root.join("r1"));
    o.val = vec!["3".into()];
    assert!(err_of(&o).contains("--val: unknown sequence"));

    let mut o = micro_options(&data, root.join("r1"));
    o.turn_balance = -1.0;
    let e = err_of(&o);
    assert!(e.contains("--turn-balance") && e.contains("-1"), "{e}");

    let mut o = micro_options(&data, root.join("r2"));
    o.preset = "tiny".into();
    let e = err_of(&o);
    assert!(e.contains("40x24") && e.contains("208x64"), "{e}");

    // A run of micro, resumed with a config of the same input size but another LSTM.
    let gpu = Gpu::shared().unwrap();
    train(&gpu, &micro_options(&data, root.join("run"))).unwrap();
    let mut other = NetworkConfig::micro();
    other.lstm_hidden = 7;
    let toml = root.join("other.toml");
    std::fs::write(&toml, other.to_toml_string()).unwrap();
    let mut o = micro_options(&data, root.join("run"));
    o.preset = toml.display().to_string();
    o.resume = true;
    let e = err_of(&o);
    assert!(
        e.contains("another network config") && e.contains("last.safetensors"),
        "{e}"
    );

    // The same path, the data rendered again: other poses, so other data.
    let mut o = micro_options(&data, root.join("run"));
    o.resume = true;
    let poses = data.join("poses/00.txt");
    let text = std::fs::read_to_string(&poses).unwrap();
    // Other bytes (a space at the end of the first line), the same numbers.
    std::fs::write(&poses, text.replacen('\n', " \n", 1)).unwrap();
    let e = err_of(&o);
    assert!(
        e.contains("--resume") && e.contains("fingerprint differs"),
        "{e}"
    );
    std::fs::write(&poses, &text).unwrap();
    // Put back, it resumes (the run is finished: nothing more to train).
    assert_eq!(train(&gpu, &o).unwrap().step, 1);

    // Resuming where there is no run.
    let mut o = micro_options(&data, root.join("empty"));
    o.resume = true;
    assert!(err_of(&o).contains("nothing to resume"));
}

/// The command line refuses what the options cannot hold (an unknown loss or
/// weighting, an empty sequence name) with clap's exit code 2, naming the
/// flag and what it accepts, before anything is written.
#[test]
fn the_command_line_names_bad_values() {
    let root = temp_dir("train-bad-cli");
    let out = root.join("run");
    let cases: [(&[&str], &[&str]); 3] = [
        (&["--loss", "l2"], &["--loss", "mse-composed"]),
        (
            &["--axis-weights", "flat"],
            &["--axis-weights", "standardised"],
        ),
        (&["--val", "01,,02"], &["--val", "empty sequence name"]),
    ];
    for (extra, expected) in cases {
        let mut args = vec!["train", "--data"];
        let data = root.display().to_string();
        let out_s = out.display().to_string();
        args.push(&data);
        args.extend(["--train", "00", "--steps", "1", "--out"]);
        args.push(&out_s);
        args.extend(extra);
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_uvo"))
            .args(&args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {stderr}");
        for e in expected {
            assert!(stderr.contains(e), "{args:?}: {e:?} not in {stderr}");
        }
        assert!(!out.exists(), "a refused command line writes nothing");
    }
}
