//! ParaView collection files (`.pvd`): the time series of snapshot files of one output.
//!
//! ```xml
//! <?xml version="1.0"?>
//! <VTKFile type="Collection" version="0.1" byte_order="LittleEndian">
//!   <Collection>
//!     <DataSet timestep="1.000000e-1" group="" part="0" file="fields/fields_000010.vtu"/>
//!   </Collection>
//! </VTKFile>
//! ```
//! Times are written with `{:.6e}` (7 significant digits). File names are relative to the
//! folder of the `.pvd`. The whole collection is rewritten atomically after every added
//! snapshot, so the `.pvd` on disk always lists complete files only (write the `.vtu` first).

use std::path::{Path, PathBuf};

use super::{atomic_write, xml_escape_into, IoError};

/// One snapshot of a collection.
#[derive(Clone, Debug, PartialEq)]
pub struct PvdEntry {
    /// Simulated time of the snapshot.
    pub time: f64,
    /// Path of the snapshot file relative to the `.pvd`'s folder, with `/` separators.
    pub file: String,
}

/// Keeps the list of snapshots of one collection and rewrites the `.pvd` after each addition.
#[derive(Clone, Debug)]
pub struct PvdWriter {
    path: PathBuf,
    entries: Vec<PvdEntry>,
}

impl PvdWriter {
    /// Starts a new, empty collection at `path` and writes it (replacing any existing file).
    ///
    /// # Errors
    /// [`IoError::Write`] naming `path`.
    pub fn create(path: &Path) -> Result<Self, IoError> {
        let writer = PvdWriter {
            path: path.to_path_buf(),
            entries: Vec::new(),
        };
        writer.write()?;
        Ok(writer)
    }

    /// Reloads an existing collection (for a restart: later snapshots are appended to it).
    /// Reads every `<DataSet .../>` element's `timestep` and `file` attributes, in file order.
    ///
    /// # Errors
    /// [`IoError::Read`] if the file cannot be read, [`IoError::Parse`] (with the line) for a
    /// `DataSet` without a numeric `timestep` or without a `file`, or a file that is not a
    /// `Collection`.
    pub fn open_existing(path: &Path) -> Result<Self, IoError> {
        let text = std::fs::read_to_string(path).map_err(|e| IoError::read(path, e))?;
        let entries = parse_collection(path, &text)?;
        Ok(PvdWriter {
            path: path.to_path_buf(),
            entries,
        })
    }

    /// Appends a snapshot and rewrites the `.pvd` atomically. `file` is relative to the
    /// `.pvd`'s folder (e.g. `"fields/fields_000010.vtu"`).
    ///
    /// # Errors
    /// [`IoError::Write`] naming the `.pvd`; the entry is kept in memory either way, so the
    /// next successful write lists it.
    pub fn add(&mut self, time: f64, file: &str) -> Result<(), IoError> {
        self.entries.push(PvdEntry {
            time,
            file: file.to_string(),
        });
        self.write()
    }

    /// Keeps only the entries for which `keep` is true and rewrites the `.pvd` (for a restart
    /// from a checkpoint older than the last snapshot).
    ///
    /// # Errors
    /// [`IoError::Write`] naming the `.pvd`.
    pub fn retain<F: FnMut(&PvdEntry) -> bool>(&mut self, keep: F) -> Result<(), IoError> {
        self.entries.retain(keep);
        self.write()
    }

    /// Drops the entries later than `time`, allowing for the `{:.6e}` rounding of times read
    /// back from a file (relative 1e-6), and rewrites the `.pvd`.
    ///
    /// # Errors
    /// [`IoError::Write`] naming the `.pvd`.
    pub fn truncate_after(&mut self, time: f64) -> Result<(), IoError> {
        let limit = time + 1e-6 * time.abs().max(f64::MIN_POSITIVE);
        self.retain(|e| e.time <= limit)
    }

    /// The snapshots, in the order they were added.
    pub fn entries(&self) -> &[PvdEntry] {
        &self.entries
    }

    /// Path of the `.pvd` file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes the current list to disk atomically.
    fn write(&self) -> Result<(), IoError> {
        atomic_write(&self.path, render_collection(&self.entries).as_bytes())
    }
}

/// The `.pvd` text for `entries`.
fn render_collection(entries: &[PvdEntry]) -> String {
    let mut s = String::with_capacity(160 + 96 * entries.len());
    s.push_str("<?xml version=\"1.0\"?>\n");
    s.push_str("<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n");
    s.push_str("  <Collection>\n");
    for e in entries {
        s.push_str(&format!(
            "    <DataSet timestep=\"{:.6e}\" group=\"\" part=\"0\" file=\"",
            e.time
        ));
        xml_escape_into(&mut s, &e.file);
        s.push_str("\"/>\n");
    }
    s.push_str("  </Collection>\n</VTKFile>\n");
    s
}

/// Parses the `DataSet` elements of a collection (one element may span several lines).
fn parse_collection(path: &Path, text: &str) -> Result<Vec<PvdEntry>, IoError> {
    let parse_error = |line: usize, message: String| IoError::Parse {
        path: path.to_path_buf(),
        line,
        message,
    };
    if !text.contains("type=\"Collection\"") && !text.contains("type='Collection'") {
        return Err(parse_error(1, "not a VTK Collection file".into()));
    }
    let line_of = |byte: usize| text[..byte].matches('\n').count() + 1;
    let mut entries = Vec::new();
    let mut rest = 0;
    while let Some(found) = text[rest..].find("<DataSet") {
        let start = rest + found;
        let end = text[start..]
            .find('>')
            .map(|e| start + e)
            .ok_or_else(|| parse_error(line_of(start), "unterminated <DataSet> element".into()))?;
        let element = &text[start + "<DataSet".len()..end];
        let line = line_of(start);
        let time_text = attribute(element, "timestep")
            .ok_or_else(|| parse_error(line, "DataSet without a timestep attribute".into()))?;
        let time: f64 = time_text
            .trim()
            .parse()
            .map_err(|_| parse_error(line, format!("timestep `{time_text}` is not a number")))?;
        let file = attribute(element, "file")
            .ok_or_else(|| parse_error(line, "DataSet without a file attribute".into()))?;
        entries.push(PvdEntry {
            time,
            file: xml_unescape(&file),
        });
        rest = end;
    }
    Ok(entries)
}

/// The value of attribute `name` in the inside of one element's start tag (either quote).
fn attribute(element: &str, name: &str) -> Option<String> {
    let bytes = element.as_bytes();
    let mut from = 0;
    while let Some(found) = element[from..].find(name) {
        let at = from + found;
        from = at + name.len();
        let preceded_by_space = at == 0 || bytes[at - 1].is_ascii_whitespace();
        let after = element[from..].trim_start();
        if !preceded_by_space || !after.starts_with('=') {
            continue;
        }
        let value = after[1..].trim_start();
        let quote = value.chars().next()?;
        if quote != '"' && quote != '\'' {
            return None;
        }
        let close = value[1..].find(quote)?;
        return Some(value[1..1 + close].to_string());
    }
    None
}

/// Undoes [`xml_escape_into`] (and numeric character references).
fn xml_unescape(s: &str) -> String {
    if !s.contains('&') {
        return s.to_string();
    }
    let mut out = String::with_capacity(s.len());
    let mut rest = s;
    while let Some(amp) = rest.find('&') {
        out.push_str(&rest[..amp]);
        rest = &rest[amp..];
        let Some(semi) = rest.find(';') else { break };
        let entity = &rest[1..semi];
        let decoded = match entity {
            "amp" => Some('&'),
            "lt" => Some('<'),
            "gt" => Some('>'),
            "quot" => Some('"'),
            "apos" => Some('\''),
            _ => entity
                .strip_prefix("#x")
                .and_then(|h| u32::from_str_radix(h, 16).ok())
                .or_else(|| entity.strip_prefix('#').and_then(|d| d.parse().ok()))
                .and_then(char::from_u32),
        };
        match decoded {
            Some(c) => {
                out.push(c);
                rest = &rest[semi + 1..];
            }
            None => {
                out.push('&');
                rest = &rest[1..];
            }
        }
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::test_util::temp_dir;
    use std::fs;

    #[test]
    fn writes_the_documented_format() {
        let dir = temp_dir("pvd-format");
        let path = dir.join("fields.pvd");
        let mut pvd = PvdWriter::create(&path).unwrap();
        assert!(fs::read_to_string(&path)
            .unwrap()
            .contains("<Collection>\n  </Collection>"));
        pvd.add(0.0, "fields/fields_000000.vtu").unwrap();
        pvd.add(0.1, "fields/fields_000010.vtu").unwrap();
        let expected = "<?xml version=\"1.0\"?>\n\
            <VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n  <Collection>\n    \
            <DataSet timestep=\"0.000000e0\" group=\"\" part=\"0\" file=\"fields/fields_000000.vtu\"/>\n    \
            <DataSet timestep=\"1.000000e-1\" group=\"\" part=\"0\" file=\"fields/fields_000010.vtu\"/>\n  \
            </Collection>\n</VTKFile>\n";
        assert_eq!(fs::read_to_string(&path).unwrap(), expected);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn reload_appends_to_the_existing_collection() {
        let dir = temp_dir("pvd-reload");
        let path = dir.join("particles.pvd");
        let mut pvd = PvdWriter::create(&path).unwrap();
        for (k, t) in [0.0, 0.25, 1.0 / 3.0, 12.5].iter().enumerate() {
            pvd.add(*t, &format!("particles/p & q_{k:06}.vtu")).unwrap();
        }
        let mut again = PvdWriter::open_existing(&path).unwrap();
        assert_eq!(again.entries().len(), 4);
        assert_eq!(again.entries()[2].file, "particles/p & q_000002.vtu");
        assert_eq!(again.entries()[2].time, 3.333333e-1);
        assert_eq!(again.entries()[3].time, 12.5);
        // Restart from t = 1/3: the 12.5 snapshot goes, 1/3 (rounded on disk) stays.
        again.truncate_after(1.0 / 3.0).unwrap();
        assert_eq!(again.entries().len(), 3);
        again.add(0.5, "particles/p & q_000004.vtu").unwrap();
        let back = PvdWriter::open_existing(&path).unwrap();
        let times: Vec<f64> = back.entries().iter().map(|e| e.time).collect();
        assert_eq!(times, [0.0, 0.25, 3.333333e-1, 0.5]);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn parses_foreign_layouts_and_reports_bad_lines() {
        let dir = temp_dir("pvd-parse");
        let path = dir.join("x.pvd");
        fs::write(
            &path,
            "<?xml version='1.0'?>\n<VTKFile type='Collection'>\n<Collection>\n\
             <DataSet part='0' file='a.vtu'\n   timestep='2'/>\n\
             <DataSet timestep=\"3.5\" file=\"b&amp;c.vtu\" />\n</Collection></VTKFile>\n",
        )
        .unwrap();
        let pvd = PvdWriter::open_existing(&path).unwrap();
        assert_eq!(
            pvd.entries(),
            [
                PvdEntry {
                    time: 2.0,
                    file: "a.vtu".into()
                },
                PvdEntry {
                    time: 3.5,
                    file: "b&c.vtu".into()
                }
            ]
        );
        fs::write(
            &path,
            "<VTKFile type=\"Collection\">\n<Collection>\n<DataSet timestep=\"x\" file=\"a.vtu\"/>\n",
        )
        .unwrap();
        let err = PvdWriter::open_existing(&path).unwrap_err();
        assert!(matches!(err, IoError::Parse { line: 3, .. }), "{err}");
        assert!(err.to_string().contains("x.pvd:3"), "{err}");
        fs::write(
            &path,
            "<VTKFile type=\"Collection\"><DataSet timestep=\"1\"/>",
        )
        .unwrap();
        assert!(matches!(
            PvdWriter::open_existing(&path),
            Err(IoError::Parse { .. })
        ));
        fs::write(&path, "<VTKFile type=\"UnstructuredGrid\">").unwrap();
        assert!(matches!(
            PvdWriter::open_existing(&path),
            Err(IoError::Parse { line: 1, .. })
        ));
        assert!(matches!(
            PvdWriter::open_existing(&dir.join("missing.pvd")),
            Err(IoError::Read { .. })
        ));
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn attribute_needs_a_word_boundary() {
        assert_eq!(
            attribute(r#" mytimestep="1" timestep="2""#, "timestep").as_deref(),
            Some("2")
        );
        assert_eq!(
            attribute(r#" file = 'a b.vtu'"#, "file").as_deref(),
            Some("a b.vtu")
        );
        assert_eq!(attribute(r#" files="x""#, "file"), None);
        assert_eq!(xml_unescape("a&#38;b&#x3C;&bogus;"), "a&b<&bogus;");
    }
}
