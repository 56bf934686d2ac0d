//! Checkpoints: the parameters as safetensors (readable by Python's `safetensors`), each
//! weight matrix as `[out, in]` in row-major order like a PyTorch `Linear`, plus a JSON
//! metadata record beside it (`<file>.json`: config, vocabulary, training stats,
//! schema_version). Both are written atomically (temporary file, fsync, rename).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::model::{Model, ModelConfig, ModelError};

pub const SCHEMA_VERSION: u32 = 1;

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a valid safetensors file: {reason}")]
    Format { path: PathBuf, reason: String },
    #[error("{path}: invalid metadata: {reason}")]
    Meta { path: PathBuf, reason: String },
    #[error("{path}: schema_version {found} is not supported (this build reads {SCHEMA_VERSION})")]
    Schema { path: PathBuf, found: u32 },
    #[error("{path}: tensor `{name}` {problem}")]
    Tensor {
        path: PathBuf,
        name: String,
        problem: String,
    },
    #[error(transparent)]
    Model(#[from] ModelError),
}

/// What is known about how a checkpoint came to be.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMeta {
    pub schema_version: u32,
    pub model: ModelConfig,
    /// The world it was trained on (`synth:7`).
    pub world: String,
    /// Words of the training instructions (the text encoder covers any word).
    pub vocabulary: Vec<String>,
    /// How it was pretrained (the learner's `PretrainConfig`), as plain data: a checkpoint
    /// is read without knowing the trainer that wrote it.
    pub pretrain: Option<serde_json::Value>,
    /// What pretraining reported (`PretrainReport`: epochs, val-seen/unseen metrics).
    pub report: Option<serde_json::Value>,
    /// [`digest`] of the parameters.
    pub param_digest: String,
}

impl CheckpointMeta {
    /// The record for `params` of `model` trained on `world`: current schema, the parameters'
    /// digest, no vocabulary or training record (set those fields when there are any).
    pub fn new(model: &Model, params: &[f32], world: &str) -> Self {
        CheckpointMeta {
            schema_version: SCHEMA_VERSION,
            model: model.config.clone(),
            world: world.to_string(),
            vocabulary: Vec::new(),
            pretrain: None,
            report: None,
            param_digest: digest(params),
        }
    }
}

pub use crate::io::digest_bytes;

/// A stable digest of a parameter buffer: FNV-1a 64 over the little-endian f32 bytes.
pub fn digest(params: &[f32]) -> String {
    digest_bytes(params.iter().flat_map(|x| x.to_le_bytes()))
}

/// The metadata file that goes with a checkpoint.
pub fn meta_path(path: &Path) -> PathBuf {
    let mut p = path.as_os_str().to_owned();
    p.push(".json");
    PathBuf::from(p)
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CheckpointError + '_ {
    move |source| CheckpointError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `bytes` to `path` atomically ([`crate::io::write_atomic`]).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), CheckpointError> {
    crate::io::write_atomic(path, bytes).map_err(|e| CheckpointError::Io {
        path: e.path,
        source: e.source,
    })
}

#[derive(Serialize, Deserialize)]
struct TensorInfo {
    dtype: String,
    shape: Vec<usize>,
    data_offsets: [usize; 2],
}

/// One F32 tensor of a safetensors file, its data in the file's (row-major) order.
#[derive(Debug, Clone, PartialEq)]
pub struct Tensor {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

/// Tensors by name.
pub type Tensors = BTreeMap<String, Tensor>;

/// Writes F32 tensors and string metadata as one safetensors file, atomically.
pub fn write_safetensors(
    path: &Path,
    tensors: &BTreeMap<String, Tensor>,
    metadata: &BTreeMap<String, String>,
) -> Result<(), CheckpointError> {
    let meta_err = |e: serde_json::Error| CheckpointError::Meta {
        path: path.to_path_buf(),
        reason: e.to_string(),
    };
    let mut header: BTreeMap<String, serde_json::Value> = BTreeMap::new();
    let mut data: Vec<u8> = Vec::new();
    for (name, t) in tensors {
        let begin = data.len();
        for x in &t.data {
            data.extend_from_slice(&x.to_le_bytes());
        }
        let info = TensorInfo {
            dtype: "F32".into(),
            shape: t.shape.clone(),
            data_offsets: [begin, data.len()],
        };
        header.insert(name.clone(), serde_json::to_value(info).map_err(meta_err)?);
    }
    header.insert(
        "__metadata__".into(),
        serde_json::to_value(metadata).map_err(meta_err)?,
    );
    let mut h = serde_json::to_vec(&header).map_err(meta_err)?;
    while h.len() % 8 != 0 {
        h.push(b' ');
    }
    let mut out = Vec::with_capacity(8 + h.len() + data.len());
    out.extend_from_slice(&(h.len() as u64).to_le_bytes());
    out.extend_from_slice(&h);
    out.extend_from_slice(&data);
    write_atomic(path, &out)
}

/// Reads every F32 tensor and the string metadata of a safetensors file, checking that each
/// tensor's data lies inside the file and matches its shape.
pub fn read_safetensors(
    path: &Path,
) -> Result<(Tensors, BTreeMap<String, String>), CheckpointError> {
    let bytes = std::fs::read(path).map_err(io(path))?;
    let bad = |reason: String| CheckpointError::Format {
        path: path.to_path_buf(),
        reason,
    };
    if bytes.len() < 8 {
        return Err(bad("shorter than its 8-byte header length".into()));
    }
    let mut len = [0u8; 8];
    len.copy_from_slice(&bytes[..8]);
    let n = u64::from_le_bytes(len) as usize;
    let data_start = 8usize
        .checked_add(n)
        .filter(|&e| e <= bytes.len())
        .ok_or_else(|| bad("header runs past the end of the file".into()))?;
    let mut header: BTreeMap<String, serde_json::Value> =
        serde_json::from_slice(&bytes[8..data_start])
            .map_err(|e| bad(format!("header JSON: {e}")))?;
    let metadata: BTreeMap<String, String> = match header.remove("__metadata__") {
        Some(v) => serde_json::from_value(v).map_err(|e| bad(format!("metadata: {e}")))?,
        None => BTreeMap::new(),
    };
    let data = &bytes[data_start..];
    let mut tensors = BTreeMap::new();
    for (name, v) in header {
        let tensor_err = |problem: String| CheckpointError::Tensor {
            path: path.to_path_buf(),
            name: name.clone(),
            problem,
        };
        let info: TensorInfo =
            serde_json::from_value(v).map_err(|x| tensor_err(format!("has a bad entry: {x}")))?;
        if info.dtype != "F32" {
            return Err(tensor_err(format!("is {}, not F32", info.dtype)));
        }
        let count: usize = info.shape.iter().product();
        let [b, end] = info.data_offsets;
        if end < b || end > data.len() || end - b != count * 4 {
            return Err(tensor_err(
                "has data offsets outside the file or of the wrong size".into(),
            ));
        }
        let values = data[b..end]
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        tensors.insert(
            name.clone(),
            Tensor {
                shape: info.shape,
                data: values,
            },
        );
    }
    Ok((tensors, metadata))
}

/// Saves `params` of `model` to `path` (safetensors) and its metadata to `<path>.json`.
pub fn save(
    path: &Path,
    model: &Model,
    params: &[f32],
    meta: &CheckpointMeta,
) -> Result<(), CheckpointError> {
    let mut tensors = BTreeMap::new();
    for e in &model.layout.entries {
        let [rows, cols] = e.shape;
        let w = &params[e.range()];
        // Column-major rows×cols in memory; row-major [rows, cols] on disk.
        let mut data = Vec::with_capacity(rows * cols);
        for r in 0..rows {
            for c in 0..cols {
                data.push(w[c * rows + r]);
            }
        }
        let shape = if cols == 1 {
            vec![rows]
        } else {
            vec![rows, cols]
        };
        tensors.insert(e.name.clone(), Tensor { shape, data });
    }
    let metadata = BTreeMap::from([
        ("format".to_string(), "feedtta".to_string()),
        ("schema_version".to_string(), SCHEMA_VERSION.to_string()),
        ("param_digest".to_string(), meta.param_digest.clone()),
    ]);
    write_safetensors(path, &tensors, &metadata)?;
    let meta_file = meta_path(path);
    let text = serde_json::to_vec_pretty(meta).map_err(|e| CheckpointError::Meta {
        path: meta_file.clone(),
        reason: e.to_string(),
    })?;
    write_atomic(&meta_file, &text)
}

/// Loads a checkpoint saved by [`save`], checking every tensor's name, shape and size against
/// the model its metadata describes, and the parameter digest.
pub fn load(path: &Path) -> Result<(Model, Vec<f32>, CheckpointMeta), CheckpointError> {
    let meta_file = meta_path(path);
    let text = std::fs::read(&meta_file).map_err(io(&meta_file))?;
    let meta: CheckpointMeta =
        serde_json::from_slice(&text).map_err(|e| CheckpointError::Meta {
            path: meta_file.clone(),
            reason: e.to_string(),
        })?;
    if meta.schema_version != SCHEMA_VERSION {
        return Err(CheckpointError::Schema {
            path: meta_file,
            found: meta.schema_version,
        });
    }
    let model = Model::new(meta.model.clone())?;
    let (tensors, _) = read_safetensors(path)?;
    let mut params = vec![0f32; model.num_params()];
    for e in &model.layout.entries {
        let tensor_err = |problem: String| CheckpointError::Tensor {
            path: path.to_path_buf(),
            name: e.name.clone(),
            problem,
        };
        let t = tensors
            .get(&e.name)
            .ok_or_else(|| tensor_err("is missing".into()))?;
        let [rows, cols] = e.shape;
        let want = if cols == 1 {
            vec![rows]
        } else {
            vec![rows, cols]
        };
        if t.shape != want {
            return Err(tensor_err(format!(
                "is {:?}, the model needs {want:?}",
                t.shape
            )));
        }
        let w = &mut params[e.range()];
        for (i, &x) in t.data.iter().enumerate() {
            let (r, c) = (i / cols, i % cols);
            w[c * rows + r] = x;
        }
    }
    if digest(&params) != meta.param_digest {
        return Err(CheckpointError::Format {
            path: path.to_path_buf(),
            reason: "parameters do not match the digest in the metadata".into(),
        });
    }
    Ok((model, params, meta))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn save_load_round_trips_and_rejects_damage() {
        let dir = std::env::temp_dir().join(format!("feedtta-ckpt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("p.safetensors");
        let model = Model::new(ModelConfig {
            hidden: 8,
            ..Default::default()
        })
        .unwrap();
        let params = model.init_params(&mut rand_chacha::ChaCha8Rng::seed_from_u64(1));
        let meta = CheckpointMeta {
            vocabulary: vec!["go".into()],
            ..CheckpointMeta::new(&model, &params, "synth:1")
        };
        save(&path, &model, &params, &meta).unwrap();
        let (m2, p2, meta2) = load(&path).unwrap();
        assert_eq!(p2, params);
        assert_eq!(meta2, meta);
        assert_eq!(m2.layout, model.layout);
        // A truncated file is refused with a message naming it.
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap();
        let err = load(&path).unwrap_err().to_string();
        assert!(err.contains("p.safetensors"), "{err}");
        // A flipped bit in the data breaks the digest.
        let mut flipped = bytes.clone();
        let last = flipped.len() - 1;
        flipped[last] ^= 1;
        std::fs::write(&path, &flipped).unwrap();
        assert!(load(&path).unwrap_err().to_string().contains("digest"));
    }
}
