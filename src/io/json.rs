//! JSON files of a run (`summary.json`, `bench.json`, checkpoint metadata): pretty-printed,
//! written atomically.

use std::path::Path;

use serde::de::DeserializeOwned;
use serde::Serialize;

use super::{atomic_write, IoError};

/// Serialises `value` as pretty-printed JSON (plus a final newline) and writes it to `path`
/// atomically.
///
/// # Errors
/// [`IoError::Json`] if `value` cannot be serialised (e.g. a map with non-string keys; note
/// that serde_json writes non-finite floats as `null`), [`IoError::Write`] naming `path`.
pub fn write_json_atomic<T: Serialize + ?Sized>(path: &Path, value: &T) -> Result<(), IoError> {
    let mut bytes = serde_json::to_vec_pretty(value).map_err(|source| IoError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    bytes.push(b'\n');
    atomic_write(path, &bytes)
}

/// Reads and deserialises the JSON file at `path`.
///
/// # Errors
/// [`IoError::Read`] if the file cannot be read, [`IoError::Json`] (with line and column) if
/// it is not valid JSON of type `T`.
pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T, IoError> {
    let bytes = std::fs::read(path).map_err(|e| IoError::read(path, e))?;
    serde_json::from_slice(&bytes).map_err(|source| IoError::Json {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::test_util::temp_dir;
    use serde::Deserialize;
    use std::collections::BTreeMap;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Summary {
        case: String,
        steps: u64,
        mass_rel_change: f64,
        phases: BTreeMap<String, f64>,
    }

    #[test]
    fn round_trip_is_exact() {
        let dir = temp_dir("json");
        let path = dir.join("summary.json");
        let summary = Summary {
            case: "rayleigh_taylor".into(),
            steps: 1234,
            mass_rel_change: -3.3306690738754696e-16,
            phases: [
                ("advect".to_string(), 0.1),
                ("stokes_solve".to_string(), 1.0 / 3.0),
            ]
            .into(),
        };
        write_json_atomic(&path, &summary).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(
            text.starts_with("{\n  \"case\": \"rayleigh_taylor\""),
            "{text}"
        );
        assert!(text.ends_with("}\n"));
        assert_eq!(read_json::<Summary>(&path).unwrap(), summary);
        std::fs::write(&path, "{\"case\": 1}").unwrap();
        let err = read_json::<Summary>(&path).unwrap_err();
        assert!(matches!(err, IoError::Json { .. }));
        assert!(err.to_string().contains("summary.json"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
