//! Weights files (`mad::io::save_weights` / `load_weights`): a network survives the round
//! trip through a file, the file is the engine's safetensors bytes, and every error names
//! the file. (What the bytes hold, and how a mismatch is worded, is the engine's:
//! `crates/nn/tests/engine.rs`.)

use mad::io::{load_weights, save_weights};
use mad::nn::tensor_file::weights_to_bytes;
use mad::nn::{Activation, Init, Mlp, MlpConfig, Rng};
use mad::MadError;
use rand::SeedableRng;
use std::path::PathBuf;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mad-weights-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn config() -> MlpConfig {
    MlpConfig {
        sizes: vec![4, 32, 32, 8],
        hidden_activation: Activation::Selu,
        output_activation: Activation::Identity,
        bias: true,
        init: Init::LecunNormal,
        name_prefix: String::new(),
    }
}

#[test]
fn weights_round_trip_through_a_file() {
    let net = Mlp::<f32>::new(&config(), &mut Rng::seed_from_u64(1));
    let path = tmp("phi.safetensors");
    save_weights(&path, &net).unwrap();
    assert_eq!(
        std::fs::read(&path).unwrap(),
        weights_to_bytes(&net, None).unwrap()
    );
    let mut other = Mlp::<f32>::new(&config(), &mut Rng::seed_from_u64(2));
    assert_ne!(other.params(), net.params());
    load_weights(&path, &mut other).unwrap();
    assert_eq!(other.params(), net.params());
}

#[test]
fn file_errors_name_the_file() {
    let mut rng = Rng::seed_from_u64(1);
    let mut net = Mlp::<f32>::new(&config(), &mut rng);
    let path = tmp("mismatch.safetensors");
    save_weights(&path, &net).unwrap();
    let wider = MlpConfig {
        sizes: vec![4, 16, 32, 8],
        ..config()
    };
    let err = load_weights(&path, &mut Mlp::<f32>::new(&wider, &mut rng)).unwrap_err();
    assert!(matches!(err, MadError::BadFile { .. }), "{err}");
    let err = err.to_string();
    assert!(
        err.contains("mismatch.safetensors") && err.contains("has shape [32, 4], expected [16, 4]"),
        "{err}"
    );

    let garbage = tmp("garbage.safetensors");
    std::fs::write(&garbage, b"not a tensor file").unwrap();
    let err = load_weights(&garbage, &mut net).unwrap_err().to_string();
    assert!(
        err.contains("not a safetensors file") && err.contains("garbage.safetensors"),
        "{err}"
    );

    let err = load_weights(&tmp("absent.safetensors"), &mut net).unwrap_err();
    assert!(matches!(err, MadError::Io { .. }), "{err}");
    let err = err.to_string();
    assert!(
        err.contains("reading") && err.contains("absent.safetensors"),
        "{err}"
    );

    // A write into a directory that does not exist fails and names the file.
    let nowhere = tmp("no-such-dir").join("phi.safetensors");
    let err = save_weights(&nowhere, &net).unwrap_err().to_string();
    assert!(
        err.contains("writing") && err.contains("phi.safetensors"),
        "{err}"
    );
}
