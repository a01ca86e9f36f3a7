//! File helpers shared by every writer: atomic replacement and JSON.

use crate::error::{MadError, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Write `bytes` to `path` atomically: into a temporary file beside it, flushed and synced,
/// then renamed over `path`. A crash leaves either the old file or the new one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let io_err = |action, source| MadError::Io {
        action,
        path: path.to_path_buf(),
        source,
    };
    let tmp = temporary_beside(path)?;
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(io_err("writing", e));
    }
    Ok(())
}

/// A file written a piece at a time and put in place atomically: its bytes go into a
/// temporary file beside `path`, which [`AtomicFile::commit`] flushes, syncs and renames
/// over `path`. Dropped without a commit (an error on the way, a panic), the temporary
/// file is removed and `path` is untouched.
pub struct AtomicFile {
    path: PathBuf,
    tmp: PathBuf,
    file: Option<std::io::BufWriter<std::fs::File>>,
}

impl AtomicFile {
    /// Start writing `path`.
    pub fn create(path: &Path) -> Result<Self> {
        let tmp = temporary_beside(path)?;
        let file = std::fs::File::create(&tmp).map_err(|source| MadError::Io {
            action: "creating",
            path: tmp.clone(),
            source,
        })?;
        Ok(AtomicFile {
            path: path.to_path_buf(),
            tmp,
            file: Some(std::io::BufWriter::with_capacity(1 << 20, file)),
        })
    }

    /// The writer (an error on it names no file: map it with [`AtomicFile::io_error`]).
    pub fn writer(&mut self) -> &mut impl Write {
        self.file.as_mut().expect("not committed")
    }

    /// A write error, naming the file.
    pub fn io_error(&self, source: std::io::Error) -> MadError {
        MadError::Io {
            action: "writing",
            path: self.path.clone(),
            source,
        }
    }

    /// Flush, sync and rename the file into place.
    pub fn commit(mut self) -> Result<()> {
        let w = self.file.take().expect("committed once");
        let result = (|| {
            let f = w.into_inner().map_err(|e| e.into_error())?;
            f.sync_all()?;
            std::fs::rename(&self.tmp, &self.path)
        })();
        result.map_err(|e| self.io_error(e))
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// The temporary file an atomic write of `path` goes through: hidden, beside it, named by
/// this process.
fn temporary_beside(path: &Path) -> Result<PathBuf> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| MadError::input(format!("`{}`", path.display()), "names no file"))?;
    Ok(dir.join(format!(
        ".{}.{}.tmp",
        name.to_string_lossy(),
        std::process::id()
    )))
}

/// Read a whole file, naming it in the error.
pub fn read(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|source| MadError::Io {
        action: "reading",
        path: path.to_path_buf(),
        source,
    })
}

/// Serialize `value` as pretty JSON and write it atomically. A value JSON cannot hold is
/// an error naming the file, and nothing is written: settings carry the caller's paths,
/// and a path that is not UTF-8 (a shaping φ's directory, say) has no JSON form.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    let mut text = serde_json::to_string_pretty(value).map_err(|e| {
        MadError::input(
            format!("what is written to `{}`", path.display()),
            format!("cannot be written as JSON: {e}"),
        )
    })?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
}

/// Read JSON written by [`write_json`] (unknown fields rejected where the type says so).
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let bytes = read(path)?;
    serde_json::from_slice(&bytes).map_err(|e| MadError::BadFile {
        path: path.to_path_buf(),
        reason: format!("not valid JSON for this file: {e}"),
    })
}

/// Build the network a model spec describes and load its weights from `path`, checking
/// first that the file's header holds every tensor the spec implies (`expected`: names
/// and shapes) and no other, so nothing is allocated for a spec the weights do not back.
pub fn load_network<T: mad_nn::Scalar, N: mad_nn::Parameters<T>>(
    path: &Path,
    expected: &[(String, Vec<usize>)],
    build: impl FnOnce() -> N,
) -> Result<N> {
    let bytes = read(path)?;
    mad_nn::tensor_file::check_header::<T>(&bytes, expected)
        .map_err(|e| MadError::bad_file(path, e.to_string()))?;
    let mut net = build();
    mad_nn::tensor_file::load_weights_from_bytes(&bytes, &mut net)
        .map_err(|e| MadError::bad_file(path, e.to_string()))?;
    Ok(net)
}

/// Settings of type `T` from a JSON value, with an error that names the setting by its
/// path (`schedule.steps`, `optimizer.lr`) rather than a position in the text; `what`
/// names the whole (`embedding settings`) where the value itself is wrong.
pub fn settings_from_value<T: serde::Serialize + serde::de::DeserializeOwned>(
    value: serde_json::Value,
    what: &str,
) -> Result<T> {
    let settings: T = serde_path_to_error::deserialize(value.clone()).map_err(|e| {
        let path = e.path().to_string();
        let reason = e.into_inner().to_string();
        // Inside a tagged choice serde's path stops at the choice: name the field itself
        // (`input_encoding.width`, not `input_encoding`).
        let field = reason
            .strip_prefix("unknown field `")
            .and_then(|rest| rest.split('`').next());
        let setting = match (path.as_str(), field) {
            (".", Some(f)) => f.to_string(),
            (".", None) => what.to_string(),
            (p, Some(f)) if !p.ends_with(&format!(".{f}")) && p != f => format!("{p}.{f}"),
            (p, _) => p.to_string(),
        };
        MadError::setting(setting, reason)
    })?;
    // serde lets a field beside the `kind` of a variant without fields through
    // (`{"kind": "paper", "window": 5}`): what the settings do not write back is refused,
    // unless `T` reads it (a setting left out of the JSON at its default, given by name).
    let read = serde_json::to_value(&settings)
        .map_err(|e| MadError::setting(what, format!("cannot be written back: {e}")))?;
    let mut ignored = ignored_fields(&value, &read, "");
    ignored.retain(|path| !reads_field::<T>(&value, path));
    if let Some(first) = ignored.first() {
        let also = if ignored.len() > 1 {
            format!("; also {}", ignored[1..].join(", "))
        } else {
            String::new()
        };
        return Err(MadError::setting(
            first.clone(),
            format!("this kind of setting has no such field (unknown field `{first}`){also}"),
        ));
    }
    Ok(settings)
}

/// The fields of `given` that `read` (the settings it was deserialized into, serialized
/// again) does not have, as dotted paths: fields serde ignored.
fn ignored_fields(given: &serde_json::Value, read: &serde_json::Value, path: &str) -> Vec<String> {
    use serde_json::Value;
    let (Value::Object(g), Value::Object(r)) = (given, read) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for (k, v) in g {
        let at = if path.is_empty() {
            k.clone()
        } else {
            format!("{path}.{k}")
        };
        match r.get(k) {
            None => out.push(at),
            Some(rv) => out.extend(ignored_fields(v, rv, &at)),
        }
    }
    out
}

/// Whether `T` reads the field at the dotted `path` of `value`: with a value there that no
/// setting takes (an object of one key no setting has), reading fails at that very path;
/// a field serde ignores lets it through. Anything else counts as not read.
fn reads_field<T: serde::de::DeserializeOwned>(value: &serde_json::Value, path: &str) -> bool {
    let mut probe = value.clone();
    let mut at = &mut probe;
    for key in path.split('.') {
        match at.get_mut(key) {
            Some(v) => at = v,
            None => return false,
        }
    }
    *at = serde_json::json!({ "\u{0}not a setting": [] });
    match serde_path_to_error::deserialize::<_, T>(probe) {
        Ok(_) => false,
        Err(e) => e.path().to_string() == path,
    }
}

/// [`settings_from_value`] from JSON text; text that is not JSON at all is an error about
/// `what` with serde's position in it.
pub fn settings_from_json<T: serde::Serialize + serde::de::DeserializeOwned>(
    text: &str,
    what: &str,
) -> Result<T> {
    let value: serde_json::Value = serde_json::from_str(text)
        .map_err(|e| MadError::setting(what, format!("not valid JSON: {e}")))?;
    settings_from_value(value, what)
}

/// Create `dir` and its parents, naming it in the error.
pub fn create_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|source| MadError::Io {
        action: "creating",
        path: dir.to_path_buf(),
        source,
    })
}

/// Read the JSON spec `file` of a model directory of `kind` (`embedding`, `dynamics`),
/// failing with [`MadError::NoModel`] when the directory does not exist.
pub fn read_model_spec<T: serde::de::DeserializeOwned>(
    dir: &Path,
    file: &str,
    kind: &'static str,
) -> Result<T> {
    if !dir.is_dir() {
        return Err(MadError::NoModel {
            path: dir.to_path_buf(),
            kind,
        });
    }
    read_json(&dir.join(file))
}

/// Save every named tensor of `net` as a safetensors file, atomically.
pub fn save_weights<T: mad_nn::Scalar>(
    path: &Path,
    net: &(impl mad_nn::Parameters<T> + ?Sized),
) -> Result<()> {
    let bytes = mad_nn::tensor_file::weights_to_bytes(net, None)
        .map_err(|e| MadError::bad_file(path, e.to_string()))?;
    write_atomic(path, &bytes)
}

/// Load a safetensors file written by [`save_weights`] (or by PyTorch with the same
/// names) into `net`, naming the file in every error.
pub fn load_weights<T: mad_nn::Scalar>(
    path: &Path,
    net: &mut impl mad_nn::Parameters<T>,
) -> Result<()> {
    let bytes = read(path)?;
    mad_nn::tensor_file::load_weights_from_bytes(&bytes, net)
        .map_err(|e| MadError::bad_file(path, e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(unix)]
    #[test]
    fn write_json_of_a_non_utf8_path_is_an_error_not_a_panic() {
        use std::os::unix::ffi::OsStrExt as _;
        let dir = std::env::temp_dir().join(format!("mad-io-json-{}", std::process::id()));
        create_dir(&dir).unwrap();
        let file = dir.join("config.json");
        let phi = PathBuf::from(std::ffi::OsStr::from_bytes(b"phi\xfe"));
        let err = write_json(&file, &serde_json::json!({ "ok": 1 }))
            .and_then(|()| write_json(&file, &phi))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("config.json") && err.contains("UTF-8"),
            "{err}"
        );
        // The earlier contents stay, and no temporary file is left.
        assert_eq!(
            std::fs::read_to_string(&file).unwrap(),
            "{\n  \"ok\": 1\n}\n"
        );
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
