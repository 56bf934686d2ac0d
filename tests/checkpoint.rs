//! Checkpoints are readable by Python's `safetensors`, each weight `[out, in]` row-major.
//! Needs python3 with safetensors and numpy; `.ci/run` installs them and sets
//! FEEDTTA_REQUIRE_PYTHON=1 so that CI fails rather than skips.

mod common;
use common::succeeded;

use std::process::Command;

use feedtta::policy::checkpoint::{CheckpointMeta, digest, save};
use feedtta::policy::{Model, ModelConfig};
use rand::SeedableRng;

fn python_has_safetensors() -> bool {
    Command::new("python3")
        .args(["-c", "import safetensors, numpy"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

#[test]
fn python_safetensors_reads_our_checkpoints() {
    if !python_has_safetensors() {
        assert!(
            std::env::var_os("FEEDTTA_REQUIRE_PYTHON").is_none(),
            "python3 with safetensors and numpy is required (pip install safetensors numpy)"
        );
        eprintln!("skipped: python3 with safetensors/numpy not found");
        return;
    }
    let dir = std::env::temp_dir().join(format!("feedtta-py-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("p.safetensors");
    let model = Model::new(ModelConfig {
        hidden: 8,
        ..Default::default()
    })
    .unwrap();
    let params = model.init_params(&mut rand_chacha::ChaCha8Rng::seed_from_u64(7));
    let meta = CheckpointMeta::new(&model, &params, "synth:7");
    save(&path, &model, &params, &meta).unwrap();
    let script = "import sys\nfrom safetensors import safe_open\nf = safe_open(sys.argv[1], 'np')\nw = f.get_tensor('act.w')\nprint(len(list(f.keys())), w.shape[0], w.shape[1], repr(float(w[1, 2])), f.metadata()['param_digest'])";
    let out = Command::new("python3")
        .args(["-c", script])
        .arg(&path)
        .output()
        .unwrap();
    succeeded(&out);
    let text = String::from_utf8(out.stdout).unwrap();
    let fields: Vec<&str> = text.split_whitespace().collect();
    let e = model.layout.get("act.w").unwrap();
    let [rows, _] = e.shape;
    // Column-major in memory: element (1, 2) sits at 2 * rows + 1.
    let expected = params[e.offset + 2 * rows + 1] as f64;
    assert_eq!(fields[0], model.layout.entries.len().to_string());
    assert_eq!((fields[1], fields[2]), ("8", "24"));
    assert_eq!(fields[3].parse::<f64>().unwrap(), expected);
    assert_eq!(fields[4], digest(&params));
}
