//! Restart state: a small versioned binary container written atomically into
//! `OUTDIR/checkpoint/state.bin`.
//!
//! Layout: magic `PMFLOWCK`, format version (u32 LE), case hash (u64 LE), metadata length
//! (u64 LE) and metadata (JSON), then the named `f64` blocks (name length u32, name, value count
//! u64, values LE), and finally an FNV-1a 64 checksum (u64 LE) of everything before it. A
//! truncated or corrupted file fails the length or checksum test and is refused.

use super::AppError;
use crate::io;
use std::path::Path;

const MAGIC: &[u8; 8] = b"PMFLOWCK";
/// Format version written by this build.
pub const FORMAT_VERSION: u32 = 1;

/// FNV-1a 64 of `bytes`.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Metadata and named numeric blocks of a checkpoint.
#[derive(Clone, Debug, Default)]
pub struct Checkpoint {
    /// Hash of the case (without `time.t_end` and `[output]`).
    pub case_hash: u64,
    /// JSON metadata (step, time, sizes, ...).
    pub meta: serde_json::Value,
    /// Named `f64` arrays.
    pub blocks: Vec<(String, Vec<f64>)>,
}

impl Checkpoint {
    /// The block called `name`.
    pub fn block(&self, name: &str) -> Result<&[f64], AppError> {
        self.blocks
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
            .ok_or_else(|| AppError::Input(format!("checkpoint has no block `{name}`")))
    }

    /// The one-value block `name` (stored bit for bit, unlike JSON metadata).
    pub fn scalar(&self, name: &str) -> Result<f64, AppError> {
        match self.block(name)? {
            [v] => Ok(*v),
            _ => Err(AppError::Input(format!(
                "checkpoint block `{name}` is not a single value"
            ))),
        }
    }

    /// Writes `dir/checkpoint/state.bin` atomically.
    pub fn write(&self, dir: &Path) -> Result<(), AppError> {
        let cdir = dir.join("checkpoint");
        io::create_dir_all(&cdir)?;
        let meta = serde_json::to_vec(&self.meta).expect("serialisable");
        let total: usize = self
            .blocks
            .iter()
            .map(|(n, v)| 12 + n.len() + 8 * v.len())
            .sum();
        let mut buf = Vec::with_capacity(36 + meta.len() + total);
        buf.extend_from_slice(MAGIC);
        buf.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        buf.extend_from_slice(&self.case_hash.to_le_bytes());
        buf.extend_from_slice(&(meta.len() as u64).to_le_bytes());
        buf.extend_from_slice(&meta);
        for (name, values) in &self.blocks {
            buf.extend_from_slice(&(name.len() as u32).to_le_bytes());
            buf.extend_from_slice(name.as_bytes());
            buf.extend_from_slice(&(values.len() as u64).to_le_bytes());
            for v in values {
                buf.extend_from_slice(&v.to_le_bytes());
            }
        }
        let h = fnv1a(&buf);
        buf.extend_from_slice(&h.to_le_bytes());
        io::atomic_write(&cdir.join("state.bin"), &buf)?;
        Ok(())
    }

    /// Reads and verifies `dir/checkpoint/state.bin`.
    pub fn read(dir: &Path) -> Result<Checkpoint, AppError> {
        let path = dir.join("checkpoint").join("state.bin");
        let bad = |why: &str| AppError::Input(format!("checkpoint {}: {why}", path.display()));
        let buf = std::fs::read(&path).map_err(|e| {
            AppError::Input(format!(
                "cannot resume from {}: no readable checkpoint ({e})",
                dir.display()
            ))
        })?;
        if buf.len() < 36 || &buf[..8] != MAGIC {
            return Err(bad("not a pmflow checkpoint"));
        }
        let (body, tail) = buf.split_at(buf.len() - 8);
        if fnv1a(body) != u64::from_le_bytes(tail.try_into().expect("8 bytes")) {
            return Err(bad("checksum mismatch (truncated or corrupted)"));
        }
        let version = u32::from_le_bytes(body[8..12].try_into().expect("4 bytes"));
        if version != FORMAT_VERSION {
            return Err(bad(&format!(
                "format version {version}, this build reads {FORMAT_VERSION}"
            )));
        }
        let case_hash = u64::from_le_bytes(body[12..20].try_into().expect("8 bytes"));
        let mut pos = 20;
        // every length read from the file is checked against what is left of it before use
        let take = |pos: &mut usize, n: u64| -> Result<&[u8], AppError> {
            let n = usize::try_from(n).map_err(|_| bad("truncated"))?;
            let end = pos
                .checked_add(n)
                .filter(|&e| e <= body.len())
                .ok_or_else(|| bad("truncated"))?;
            let start = *pos;
            *pos = end;
            Ok(&body[start..end])
        };
        let mlen = u64::from_le_bytes(take(&mut pos, 8)?.try_into().expect("8"));
        let meta: serde_json::Value = serde_json::from_slice(take(&mut pos, mlen)?)
            .map_err(|e| bad(&format!("metadata: {e}")))?;
        let mut blocks = Vec::new();
        while pos < body.len() {
            let nlen = u64::from(u32::from_le_bytes(
                take(&mut pos, 4)?.try_into().expect("4"),
            ));
            let name =
                String::from_utf8(take(&mut pos, nlen)?.to_vec()).map_err(|_| bad("block name"))?;
            let count = u64::from_le_bytes(take(&mut pos, 8)?.try_into().expect("8"));
            let size = count.checked_mul(8).ok_or_else(|| bad("block size"))?;
            let bytes = take(&mut pos, size)?;
            let values = bytes
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().expect("8")))
                .collect();
            blocks.push((name, values));
        }
        Ok(Checkpoint {
            case_hash,
            meta,
            blocks,
        })
    }
}

fn bad_checkpoint(what: &str) -> AppError {
    AppError::Input(format!("checkpoint does not fit this case: {what}"))
}

/// Copies checkpoint block `name` into `target`, which must have its length.
pub fn restore_block(ck: &Checkpoint, name: &str, target: &mut [f64]) -> Result<(), AppError> {
    let b = ck.block(name)?;
    if b.len() != target.len() {
        return Err(bad_checkpoint(name));
    }
    target.copy_from_slice(b);
    Ok(())
}

/// Particle positions and host cells as checkpoint blocks.
pub fn particle_blocks<const D: usize>(
    p: &crate::particles::Particles<D>,
) -> Vec<(String, Vec<f64>)> {
    let xs: Vec<f64> = p.x.iter().flat_map(|x| *x).collect();
    let cells: Vec<f64> = p.cell.iter().map(|c| *c as f64).collect();
    vec![("particles.x".into(), xs), ("particles.cell".into(), cells)]
}

/// Particles rebuilt from the checkpoint in the checkpointed array order (grouped by cell
/// through the index only, so the run goes on exactly as the original did), with properties
/// `(block name, dimension)` in that order.
pub fn restore_particles<const D: usize>(
    ck: &Checkpoint,
    num_cells: usize,
    properties: &[(&str, usize)],
) -> Result<
    (
        crate::particles::Particles<D>,
        Vec<crate::particles::PropertyId>,
    ),
    AppError,
> {
    let xs = ck.block("particles.x")?;
    let cells = ck.block("particles.cell")?;
    let n = cells.len();
    if Some(xs.len()) != n.checked_mul(D) {
        return Err(bad_checkpoint("particles.x"));
    }
    if cells
        .iter()
        .any(|c| !(*c >= 0.0 && (*c as usize) < num_cells))
    {
        return Err(bad_checkpoint("particles.cell"));
    }
    let mut p = crate::particles::Particles::new(num_cells);
    let ids: Vec<_> = properties.iter().map(|(_, d)| p.add_property(*d)).collect();
    for q in 0..n {
        p.push(std::array::from_fn(|d| xs[D * q + d]), cells[q] as usize);
    }
    for (id, (name, _)) in ids.iter().zip(properties) {
        restore_block(ck, name, p.property_mut(*id))?;
    }
    p.group_by_cell();
    Ok((p, ids))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_corruption() {
        let dir = std::env::temp_dir().join(format!("pmflow-ck-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let ck = Checkpoint {
            case_hash: 42,
            meta: serde_json::json!({"step": 3}),
            blocks: vec![("a".into(), vec![1.0, 2.5]), ("b".into(), vec![])],
        };
        ck.write(&dir).unwrap();
        let r = Checkpoint::read(&dir).unwrap();
        assert_eq!(r.case_hash, 42);
        assert_eq!(r.block("a").unwrap(), &[1.0, 2.5]);
        assert_eq!(r.meta["step"], 3);
        let path = dir.join("checkpoint/state.bin");
        let mut bytes = std::fs::read(&path).unwrap();
        bytes[40] ^= 1;
        std::fs::write(&path, &bytes).unwrap();
        assert!(Checkpoint::read(&dir)
            .unwrap_err()
            .to_string()
            .contains("checksum"));
        std::fs::write(&path, &bytes[..30]).unwrap();
        assert!(Checkpoint::read(&dir).is_err());
        // length fields that overflow any size: refused, no panic, no huge allocation
        for (offset, field) in [(20usize, u64::MAX), (20, u64::MAX / 2 + 7)] {
            let mut b = std::fs::read(&path).unwrap_or_default();
            b.clear();
            b.extend_from_slice(MAGIC);
            b.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
            b.extend_from_slice(&42u64.to_le_bytes());
            assert_eq!(b.len(), offset);
            b.extend_from_slice(&field.to_le_bytes());
            b.extend_from_slice(&[0u8; 16]);
            let h = fnv1a(&b);
            b.extend_from_slice(&h.to_le_bytes());
            std::fs::write(&path, &b).unwrap();
            let err = Checkpoint::read(&dir).unwrap_err().to_string();
            assert!(err.contains("truncated"), "{err}");
        }
        // a block whose value count overflows when multiplied by 8
        let mut b = Vec::new();
        b.extend_from_slice(MAGIC);
        b.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        b.extend_from_slice(&42u64.to_le_bytes());
        b.extend_from_slice(&2u64.to_le_bytes());
        b.extend_from_slice(b"{}");
        b.extend_from_slice(&1u32.to_le_bytes());
        b.push(b'a');
        b.extend_from_slice(&(u64::MAX / 4).to_le_bytes());
        let h = fnv1a(&b);
        b.extend_from_slice(&h.to_le_bytes());
        std::fs::write(&path, &b).unwrap();
        assert!(Checkpoint::read(&dir).is_err());
    }
}
