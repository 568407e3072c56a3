//! XML `UnstructuredGrid` (`.vtu`) output of 2D and 3D data, with appended binary arrays.
//!
//! Layout written (ParaView / VTK ≥ 5 / pyvista read it):
//! `<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" header_type="UInt64">`,
//! one `<Piece>` whose `PointData`, `CellData`, `Points` and `Cells` arrays are all
//! `format="appended"`, then one `<AppendedData>` block holding, per array, a UInt64 byte count
//! followed by the little-endian values. Each `offset` attribute is where that array's header
//! starts within the appended block.
//!
//! Types: points and data arrays are `Float64` (2D points get z = 0), connectivity and offsets
//! `Int64`, cell types `UInt8` (5 = triangle, 10 = tetrahedron, 1 = vertex). Data arrays with 2
//! components are padded to 3 (z = 0) on write, so VTK sees proper vectors; the caller passes
//! 2D vectors as is.
//!
//! The dimension is the const parameter of [`VtuPiece<D>`] (`D = 2` by default, or 3): the
//! points are `[f64; D]`, so a tetrahedral mesh is written from its vertices and cells as they
//! are (`points: &mesh.vertices`, `cells: CellBlock::Tetrahedra(&mesh.cells)`), and 3D
//! particles from their positions. A 2D piece writes the same bytes as before the 3D pieces
//! came.
//! Float32 for particle vectors was not worth it: the file is ~15% smaller and the write time
//! is dominated by the fsync either way.
//!
//! Two encodings of the appended block ([`VtuEncoding`]):
//! - `RawAppended` (default, [`write_vtu`]): raw bytes. Fastest and smallest, read by VTK,
//!   ParaView and pyvista; not well-formed XML, and vtkio 0.7.0-rc2 cannot read it.
//! - `Base64Appended`: the same arrays base64-encoded (header and values as one stream per
//!   array). About a third larger and slower, but plain XML that vtkio can read.
//!
//! Nothing is built in memory: arrays are streamed through a buffered writer into `path.tmp`,
//! which is then synced and renamed ([`super::atomic_write_with`]).
//!
//! Why not vtkio (0.7.0-rc2, the project card's VTK crate)? Its XML writer builds the whole
//! file as a model and then as base64 text in memory. Measured with `examples/vtu_writers.rs`
//! on the sizes of cases/rayleigh_taylor.toml (2 cores, 15 December 2026, synced files, 5 runs each): the
//! particle file (1 152 000 particles, density + velocity) takes 0.09–0.21 s, 84.1 MB and
//! 2 MB of memory beyond the input arrays here, 0.79–1.03 s, 112.1 MB and 390 MB through
//! vtkio; the field file (57 600 triangles, 172 800 discontinuous points, density, velocity,
//! pressure) 0.018–0.027 s, 13.0 MB, 3 MB here and 0.14–0.18 s, 17.3 MB, 70 MB through vtkio. That
//! is 4–10× the time (the bar for switching was 1.5×), so vtkio is a dev-dependency only: the
//! tests read the written files back with its XML reader.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use super::{atomic_write_with, xml_escape_into, IoError};

/// VTK cell type code of a triangle.
const VTK_TRIANGLE: u8 = 5;
/// VTK cell type code of a tetrahedron.
const VTK_TETRA: u8 = 10;
/// VTK cell type code of a single vertex.
const VTK_VERTEX: u8 = 1;
/// Write buffer size: large enough to keep syscalls rare for ~100 MB particle files.
const BUFFER_BYTES: usize = 1 << 20;

/// One unstructured-grid piece of data in dimension `D` (2 or 3): points, cells and named
/// arrays on both.
#[derive(Clone, Debug)]
pub struct VtuPiece<'a, const D: usize = 2> {
    /// Point coordinates (x, y), written with z = 0, or (x, y, z).
    pub points: &'a [[f64; D]],
    /// The cells over those points.
    pub cells: CellBlock<'a>,
    /// Arrays with one tuple per point.
    pub point_data: Vec<DataArray<'a>>,
    /// Arrays with one tuple per cell.
    pub cell_data: Vec<DataArray<'a>>,
}

/// The cells of a piece, all of one kind.
#[derive(Clone, Copy, Debug)]
pub enum CellBlock<'a> {
    /// Triangles as three point indices each (any orientation).
    Triangles(&'a [[u32; 3]]),
    /// Tetrahedra as four point indices each (VTK_TETRA; positively oriented ones, as in a
    /// `Mesh<3, Tetrahedron>`, show with outward faces).
    Tetrahedra(&'a [[u32; 4]]),
    /// One VTK_VERTEX per point, in point order (particles). Costs no input memory.
    Vertices,
}

/// A named Float64 array: `values.len() = n · components`, tuples contiguous
/// (`[x0, y0, x1, y1, ...]` for `components = 2`).
#[derive(Clone, Copy, Debug)]
pub struct DataArray<'a> {
    /// Array name as it appears in ParaView / pyvista.
    pub name: &'a str,
    /// 1 (scalar), 2 (2D vector, padded to 3 on write) or 3.
    pub components: usize,
    /// The values, tuple by tuple.
    pub values: &'a [f64],
}

impl<'a> DataArray<'a> {
    /// A scalar array (one value per point or cell).
    pub fn scalars(name: &'a str, values: &'a [f64]) -> Self {
        DataArray {
            name,
            components: 1,
            values,
        }
    }

    /// A vector array with `components` (2 or 3) values per tuple.
    pub fn vectors(name: &'a str, components: usize, values: &'a [f64]) -> Self {
        DataArray {
            name,
            components,
            values,
        }
    }

    /// Components as written to the file (2D vectors become 3D).
    fn written_components(&self) -> usize {
        if self.components == 2 {
            3
        } else {
            self.components
        }
    }
}

impl<'a> CellBlock<'a> {
    fn num_cells(&self, num_points: usize) -> usize {
        match self {
            CellBlock::Triangles(t) => t.len(),
            CellBlock::Tetrahedra(t) => t.len(),
            CellBlock::Vertices => num_points,
        }
    }

    fn points_per_cell(&self) -> usize {
        match self {
            CellBlock::Triangles(_) => 3,
            CellBlock::Tetrahedra(_) => 4,
            CellBlock::Vertices => 1,
        }
    }

    fn type_code(&self) -> u8 {
        match self {
            CellBlock::Triangles(_) => VTK_TRIANGLE,
            CellBlock::Tetrahedra(_) => VTK_TETRA,
            CellBlock::Vertices => VTK_VERTEX,
        }
    }

    /// The point indices of the cells, cell after cell (`None`: one vertex per point).
    fn connectivity(&self) -> Option<&'a [u32]> {
        match *self {
            CellBlock::Triangles(t) => Some(t.as_flattened()),
            CellBlock::Tetrahedra(t) => Some(t.as_flattened()),
            CellBlock::Vertices => None,
        }
    }
}

/// How the appended arrays are encoded; see the module docs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum VtuEncoding {
    /// Raw little-endian bytes (fast; VTK, ParaView, pyvista).
    #[default]
    RawAppended,
    /// Base64 of the same bytes (plain XML; also readable by vtkio).
    Base64Appended,
}

/// Writes `piece` to `path` as a raw-appended `.vtu`, atomically.
///
/// # Errors
/// [`IoError::Length`] / [`IoError::Components`] for a data array whose shape does not match
/// the piece, [`IoError::PointIndex`] for a cell with an out-of-range point, and
/// [`IoError::Write`] when the file cannot be written. Nothing is written on a shape error.
pub fn write_vtu<const D: usize>(path: &Path, piece: &VtuPiece<D>) -> Result<(), IoError> {
    write_vtu_with(path, piece, VtuEncoding::RawAppended)
}

/// Writes `piece` to `path` with the given appended-data encoding, atomically.
///
/// # Errors
/// As [`write_vtu`].
pub fn write_vtu_with<const D: usize>(
    path: &Path,
    piece: &VtuPiece<D>,
    encoding: VtuEncoding,
) -> Result<(), IoError> {
    const { assert!(D == 2 || D == 3, "VTU pieces are 2D or 3D") };
    let blocks = plan_blocks(path, piece)?;
    let header = xml_header(piece, &blocks, encoding);
    atomic_write_with(path, |file| write_body(file, &header, &blocks, encoding))
}

/// The content of one appended array.
#[derive(Clone, Copy)]
enum Payload<'a> {
    /// `values` in tuples of `components`, padded with zeros to `written` components.
    Floats {
        values: &'a [f64],
        components: usize,
        written: usize,
    },
    /// Point coordinates, `dim` per point, padded with zeros to (x, y, z).
    Points { coords: &'a [f64], dim: usize },
    /// Cell connectivity (point indices) as Int64.
    Connectivity(&'a [u32]),
    /// 0, 1, ..., n-1 as Int64 (vertex connectivity).
    Iota(usize),
    /// End offsets k·stride, k = 1..=n, as Int64.
    EndOffsets { cells: usize, stride: usize },
    /// `cells` copies of one UInt8 type code.
    Types { cells: usize, code: u8 },
}

impl Payload<'_> {
    fn num_bytes(&self) -> usize {
        match *self {
            Payload::Floats {
                values,
                components,
                written,
            } => values.len() / components * written * 8,
            Payload::Points { coords, dim } => coords.len() / dim * 3 * 8,
            Payload::Connectivity(c) => c.len() * 8,
            Payload::Iota(n) => n * 8,
            Payload::EndOffsets { cells, .. } => cells * 8,
            Payload::Types { cells, .. } => cells,
        }
    }

    fn write_to<S: ByteSink>(&self, sink: &mut S) -> std::io::Result<()> {
        match *self {
            Payload::Floats {
                values,
                components,
                written,
            } => {
                for tuple in values.chunks_exact(components) {
                    for &v in tuple {
                        sink.put(&v.to_le_bytes())?;
                    }
                    for _ in components..written {
                        sink.put(&0f64.to_le_bytes())?;
                    }
                }
            }
            Payload::Points { coords, dim } => {
                for p in coords.chunks_exact(dim) {
                    for &x in p {
                        sink.put(&x.to_le_bytes())?;
                    }
                    for _ in dim..3 {
                        sink.put(&0f64.to_le_bytes())?;
                    }
                }
            }
            Payload::Connectivity(connectivity) => {
                for &v in connectivity {
                    sink.put(&i64::from(v).to_le_bytes())?;
                }
            }
            Payload::Iota(n) => {
                for k in 0..n as i64 {
                    sink.put(&k.to_le_bytes())?;
                }
            }
            Payload::EndOffsets { cells, stride } => {
                for k in 1..=cells as i64 {
                    sink.put(&(k * stride as i64).to_le_bytes())?;
                }
            }
            Payload::Types { cells, code } => {
                let chunk = [code; 4096];
                let mut left = cells;
                while left > 0 {
                    let m = left.min(chunk.len());
                    sink.put(&chunk[..m])?;
                    left -= m;
                }
            }
        }
        Ok(())
    }
}

/// One `<DataArray>` element and its appended payload.
struct Block<'a> {
    /// Section the element goes in.
    section: Section,
    name: &'a str,
    vtk_type: &'static str,
    components: usize,
    payload: Payload<'a>,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Section {
    PointData,
    CellData,
    Points,
    Cells,
}

/// Checks the shapes and lists the arrays in file order.
fn plan_blocks<'a, const D: usize>(
    path: &Path,
    piece: &VtuPiece<'a, D>,
) -> Result<Vec<Block<'a>>, IoError> {
    let num_points = piece.points.len();
    let num_cells = piece.cells.num_cells(num_points);
    let stride = piece.cells.points_per_cell();
    if let Some(connectivity) = piece.cells.connectivity() {
        if let Some(k) = connectivity.iter().position(|&v| v as usize >= num_points) {
            return Err(IoError::PointIndex {
                path: path.to_path_buf(),
                cell: k / stride,
                index: connectivity[k],
                points: num_points,
            });
        }
    }
    let mut blocks = Vec::new();
    for (section, arrays, count) in [
        (Section::PointData, &piece.point_data, num_points),
        (Section::CellData, &piece.cell_data, num_cells),
    ] {
        for array in arrays {
            if !(1..=3).contains(&array.components) {
                return Err(IoError::Components {
                    path: path.to_path_buf(),
                    name: array.name.to_string(),
                    components: array.components,
                });
            }
            if array.values.len() != count * array.components {
                return Err(IoError::Length {
                    path: path.to_path_buf(),
                    name: array.name.to_string(),
                    expected: count * array.components,
                    found: array.values.len(),
                });
            }
            blocks.push(Block {
                section,
                name: array.name,
                vtk_type: "Float64",
                components: array.written_components(),
                payload: Payload::Floats {
                    values: array.values,
                    components: array.components,
                    written: array.written_components(),
                },
            });
        }
    }
    blocks.push(Block {
        section: Section::Points,
        name: "Points",
        vtk_type: "Float64",
        components: 3,
        payload: Payload::Points {
            coords: piece.points.as_flattened(),
            dim: D,
        },
    });
    let connectivity = match piece.cells.connectivity() {
        Some(c) => Payload::Connectivity(c),
        None => Payload::Iota(num_points),
    };
    let code = piece.cells.type_code();
    for (name, vtk_type, payload) in [
        ("connectivity", "Int64", connectivity),
        (
            "offsets",
            "Int64",
            Payload::EndOffsets {
                cells: num_cells,
                stride,
            },
        ),
        (
            "types",
            "UInt8",
            Payload::Types {
                cells: num_cells,
                code,
            },
        ),
    ] {
        blocks.push(Block {
            section: Section::Cells,
            name,
            vtk_type,
            components: 1,
            payload,
        });
    }
    Ok(blocks)
}

/// Bytes one array occupies in the appended block (header included).
fn encoded_len(payload_bytes: usize, encoding: VtuEncoding) -> usize {
    let raw = 8 + payload_bytes;
    match encoding {
        VtuEncoding::RawAppended => raw,
        VtuEncoding::Base64Appended => raw.div_ceil(3) * 4,
    }
}

/// The XML part up to and including the `_` that starts the appended data.
fn xml_header<const D: usize>(
    piece: &VtuPiece<D>,
    blocks: &[Block],
    encoding: VtuEncoding,
) -> String {
    use std::fmt::Write as _;
    let num_points = piece.points.len();
    let num_cells = piece.cells.num_cells(num_points);
    let mut s = String::with_capacity(2048);
    s.push_str("<?xml version=\"1.0\"?>\n");
    s.push_str(
        "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" \
         header_type=\"UInt64\">\n  <UnstructuredGrid>\n",
    );
    let _ = writeln!(
        s,
        "    <Piece NumberOfPoints=\"{num_points}\" NumberOfCells=\"{num_cells}\">"
    );
    let mut offset = 0usize;
    let mut open: Option<Section> = None;
    for block in blocks {
        if open != Some(block.section) {
            if let Some(prev) = open {
                let _ = writeln!(s, "      </{}>", section_tag(prev));
            }
            let _ = writeln!(s, "      <{}>", section_tag(block.section));
            open = Some(block.section);
        }
        s.push_str("        <DataArray type=\"");
        s.push_str(block.vtk_type);
        s.push_str("\" Name=\"");
        xml_escape_into(&mut s, block.name);
        let _ = writeln!(
            s,
            "\" NumberOfComponents=\"{}\" format=\"appended\" offset=\"{offset}\"/>",
            block.components
        );
        offset += encoded_len(block.payload.num_bytes(), encoding);
    }
    if let Some(prev) = open {
        let _ = writeln!(s, "      </{}>", section_tag(prev));
    }
    s.push_str("    </Piece>\n  </UnstructuredGrid>\n");
    let name = match encoding {
        VtuEncoding::RawAppended => "raw",
        VtuEncoding::Base64Appended => "base64",
    };
    let _ = write!(s, "  <AppendedData encoding=\"{name}\">\n   _");
    s
}

fn section_tag(section: Section) -> &'static str {
    match section {
        Section::PointData => "PointData",
        Section::CellData => "CellData",
        Section::Points => "Points",
        Section::Cells => "Cells",
    }
}

/// Streams the XML header, every appended array and the closing tags into `file`.
fn write_body(
    file: &mut File,
    header: &str,
    blocks: &[Block],
    encoding: VtuEncoding,
) -> std::io::Result<()> {
    let mut out = BufWriter::with_capacity(BUFFER_BYTES, file);
    out.write_all(header.as_bytes())?;
    for block in blocks {
        let bytes = block.payload.num_bytes() as u64;
        match encoding {
            VtuEncoding::RawAppended => {
                let mut sink = RawSink(&mut out);
                sink.put(&bytes.to_le_bytes())?;
                block.payload.write_to(&mut sink)?;
            }
            VtuEncoding::Base64Appended => {
                let mut sink = Base64Sink::new(&mut out);
                sink.put(&bytes.to_le_bytes())?;
                block.payload.write_to(&mut sink)?;
                sink.finish()?;
            }
        }
    }
    out.write_all(b"\n  </AppendedData>\n</VTKFile>\n")?;
    out.flush()
}

/// Where payload bytes go.
trait ByteSink {
    fn put(&mut self, bytes: &[u8]) -> std::io::Result<()>;
}

/// Bytes straight into the buffered file.
struct RawSink<'w, W: Write>(&'w mut W);

impl<W: Write> ByteSink for RawSink<'_, W> {
    #[inline]
    fn put(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.0.write_all(bytes)
    }
}

/// Streaming standard base64 (with `=` padding at `finish`).
struct Base64Sink<'w, W: Write> {
    out: &'w mut W,
    pending: [u8; 3],
    num_pending: usize,
    encoded: Vec<u8>,
}

const BASE64_ALPHABET: &[u8; 64] =
    b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

impl<'w, W: Write> Base64Sink<'w, W> {
    fn new(out: &'w mut W) -> Self {
        Base64Sink {
            out,
            pending: [0; 3],
            num_pending: 0,
            encoded: Vec::with_capacity(8192),
        }
    }

    fn push_group(&mut self, g: [u8; 3], len: usize) {
        let n = (u32::from(g[0]) << 16) | (u32::from(g[1]) << 8) | u32::from(g[2]);
        let sextet = |shift: u32| BASE64_ALPHABET[((n >> shift) & 63) as usize];
        self.encoded.push(sextet(18));
        self.encoded.push(sextet(12));
        self.encoded.push(if len > 1 { sextet(6) } else { b'=' });
        self.encoded.push(if len > 2 { sextet(0) } else { b'=' });
    }

    fn drain(&mut self) -> std::io::Result<()> {
        self.out.write_all(&self.encoded)?;
        self.encoded.clear();
        Ok(())
    }

    /// Pads the last group and writes everything out.
    fn finish(mut self) -> std::io::Result<()> {
        if self.num_pending > 0 {
            let mut g = [0u8; 3];
            g[..self.num_pending].copy_from_slice(&self.pending[..self.num_pending]);
            self.push_group(g, self.num_pending);
        }
        self.drain()
    }
}

impl<W: Write> ByteSink for Base64Sink<'_, W> {
    fn put(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        for &b in bytes {
            self.pending[self.num_pending] = b;
            self.num_pending += 1;
            if self.num_pending == 3 {
                self.push_group(self.pending, 3);
                self.num_pending = 0;
            }
        }
        if self.encoded.len() >= 8000 {
            self.drain()?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::test_util::temp_dir;
    use std::fs;
    use vtkio::model::{Attribute, CellType, DataSet, Piece, VertexNumbers};

    /// Two triangles on the unit square, with point and cell arrays.
    struct Square {
        points: Vec<[f64; 2]>,
        triangles: Vec<[u32; 3]>,
        density: Vec<f64>,
        velocity: Vec<f64>,
        cell_id: Vec<f64>,
    }

    fn square() -> Square {
        Square {
            points: vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            density: vec![1.0, 3.0, 1.0 / 3.0, -2.5e-300],
            velocity: vec![0.1, 0.2, 1.0, 2.0, 3.0, 4.0, f64::MAX, -0.0],
            cell_id: vec![7.0, 8.0],
        }
    }

    fn square_piece(s: &Square) -> VtuPiece<'_> {
        VtuPiece {
            points: &s.points,
            cells: CellBlock::Triangles(&s.triangles),
            point_data: vec![
                DataArray::scalars("density", &s.density),
                DataArray::vectors("velocity", 2, &s.velocity),
            ],
            cell_data: vec![DataArray::scalars("cell & id", &s.cell_id)],
        }
    }

    fn f64s(attr: &Attribute) -> (String, Vec<f64>) {
        match attr {
            Attribute::DataArray(a) => (a.name.clone(), a.data.clone().cast_into::<f64>().unwrap()),
            other => panic!("unexpected attribute {other:?}"),
        }
    }

    fn read_back(path: &Path) -> vtkio::model::UnstructuredGridPiece {
        let vtk = vtkio::Vtk::import(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        match vtk.data {
            DataSet::UnstructuredGrid { mut pieces, .. } => match pieces.remove(0) {
                Piece::Inline(p) => *p,
                other => panic!("unexpected piece {other:?}"),
            },
            other => panic!("unexpected data set {other:?}"),
        }
    }

    /// Index of the first byte after the `_` that opens the appended data.
    fn appended_start(bytes: &[u8]) -> usize {
        let tag = bytes
            .windows(13)
            .position(|w| w == b"<AppendedData")
            .unwrap();
        tag + bytes[tag..].iter().position(|&b| b == b'_').unwrap() + 1
    }

    /// Appended arrays of a file, decoded, without their UInt64 header, found by a tiny
    /// independent parser (it checks the raw encoding, which vtkio 0.7.0-rc2 cannot read).
    fn appended_arrays(bytes: &[u8], encoding: VtuEncoding) -> Vec<Vec<u8>> {
        let data_start = appended_start(bytes);
        let text = std::str::from_utf8(&bytes[..data_start]).unwrap();
        let offsets: Vec<usize> = text
            .split("offset=\"")
            .skip(1)
            .map(|s| s[..s.find('"').unwrap()].parse().unwrap())
            .collect();
        let data = &bytes[data_start..];
        let base64_end = data
            .iter()
            .position(|&b| !(b.is_ascii_alphanumeric() || b"+/=".contains(&b)))
            .unwrap();
        offsets
            .iter()
            .enumerate()
            .map(|(k, &o)| {
                let decoded = match encoding {
                    VtuEncoding::RawAppended => data[o..].to_vec(),
                    VtuEncoding::Base64Appended => {
                        let end = offsets.get(k + 1).copied().unwrap_or(base64_end);
                        decode_base64(&data[o..end])
                    }
                };
                let n = u64::from_le_bytes(decoded[..8].try_into().unwrap()) as usize;
                decoded[8..8 + n].to_vec()
            })
            .collect()
    }

    fn decode_base64(text: &[u8]) -> Vec<u8> {
        let value = |c: u8| BASE64_ALPHABET.iter().position(|&a| a == c).unwrap() as u32;
        let mut out = Vec::new();
        for group in text.chunks(4) {
            let pad = group.iter().filter(|&&c| c == b'=').count();
            let n = group.iter().fold(0u32, |acc, &c| {
                (acc << 6) | if c == b'=' { 0 } else { value(c) }
            });
            let bytes = [(n >> 16) as u8, (n >> 8) as u8, n as u8];
            out.extend_from_slice(&bytes[..3 - pad]);
        }
        out
    }

    #[test]
    fn base64_sink_matches_rfc4648_vectors() {
        for (input, expected) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            let mut out = Vec::new();
            let mut sink = Base64Sink::new(&mut out);
            // Feed byte by byte to exercise the pending-bytes path.
            for b in input.bytes() {
                sink.put(&[b]).unwrap();
            }
            sink.finish().unwrap();
            assert_eq!(String::from_utf8(out).unwrap(), expected);
            assert_eq!(decode_base64(expected.as_bytes()), input.as_bytes());
        }
    }

    #[test]
    fn triangles_round_trip_through_vtkio() {
        let dir = temp_dir("vtu-tri");
        let s = square();
        let path = dir.join("square.vtu");
        write_vtu_with(&path, &square_piece(&s), VtuEncoding::Base64Appended).unwrap();
        let piece = read_back(&path);

        let points = piece.points.cast_into::<f64>().unwrap();
        let expected: Vec<f64> = s.points.iter().flat_map(|p| [p[0], p[1], 0.0]).collect();
        assert_eq!(points, expected);

        match &piece.cells.cell_verts {
            VertexNumbers::XML {
                connectivity,
                offsets,
            } => {
                assert_eq!(connectivity, &[0, 1, 2, 0, 2, 3]);
                assert_eq!(offsets, &[3, 6]);
            }
            other => panic!("unexpected cell layout {other:?}"),
        }
        assert_eq!(piece.cells.types, vec![CellType::Triangle; 2]);

        assert_eq!(piece.data.point.len(), 2);
        let (name, density) = f64s(&piece.data.point[0]);
        assert_eq!(name, "density");
        // Bit-exact, including subnormal-range and negative values.
        assert_eq!(density, s.density);
        let (name, velocity) = f64s(&piece.data.point[1]);
        assert_eq!(name, "velocity");
        let padded: Vec<f64> = s
            .velocity
            .chunks(2)
            .flat_map(|v| [v[0], v[1], 0.0])
            .collect();
        assert_eq!(velocity.len(), 12);
        assert!(velocity
            .iter()
            .zip(&padded)
            .all(|(a, b)| a.to_bits() == b.to_bits()));
        assert_eq!(piece.data.cell.len(), 1);
        assert_eq!(
            f64s(&piece.data.cell[0]),
            ("cell & id".to_string(), s.cell_id.clone())
        );
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn tetrahedra_of_a_cuboid_round_trip_through_vtkio() {
        let dir = temp_dir("vtu-tet");
        let mesh = crate::mesh::cuboid([[0.0; 3], [2.0, 1.0, 0.5]], [2, 1, 1], [false; 3]).unwrap();
        let (np, nc) = (mesh.vertices.len(), mesh.num_cells());
        // a point scalar, a point vector and a cell scalar (the volume of each cell)
        let height: Vec<f64> = mesh.vertices.iter().map(|x| x[2] - 0.25).collect();
        let position: Vec<f64> = mesh.vertices.as_flattened().to_vec();
        let volume: Vec<f64> = (0..nc).map(|c| mesh.cell_geometry(c).measure()).collect();
        let piece = VtuPiece {
            points: &mesh.vertices,
            cells: CellBlock::Tetrahedra(&mesh.cells),
            point_data: vec![
                DataArray::scalars("height", &height),
                DataArray::vectors("position", 3, &position),
            ],
            cell_data: vec![DataArray::scalars("volume", &volume)],
        };
        let path = dir.join("cuboid.vtu");
        write_vtu_with(&path, &piece, VtuEncoding::Base64Appended).unwrap();
        let back = read_back(&path);
        assert_eq!(back.points.cast_into::<f64>().unwrap(), position);
        let VertexNumbers::XML {
            connectivity,
            offsets,
        } = &back.cells.cell_verts
        else {
            panic!("unexpected cell layout {:?}", back.cells.cell_verts);
        };
        let expected: Vec<u64> = mesh
            .cells
            .as_flattened()
            .iter()
            .map(|&v| v.into())
            .collect();
        assert_eq!(connectivity, &expected);
        assert_eq!(offsets, &(1..=nc as u64).map(|k| 4 * k).collect::<Vec<_>>());
        assert_eq!(back.cells.types, vec![CellType::Tetra; nc]);
        assert_eq!(
            f64s(&back.data.point[0]),
            ("height".to_string(), height.clone())
        );
        assert_eq!(f64s(&back.data.point[1]).1.len(), 3 * np);
        let (name, vols) = f64s(&back.data.cell[0]);
        assert_eq!(name, "volume");
        assert_eq!(vols, volume);
        assert!((vols.iter().sum::<f64>() - 1.0).abs() < 1e-14);
        // the raw encoding holds the same arrays, the cell types as VTK_TETRA
        let raw = dir.join("raw.vtu");
        write_vtu(&raw, &piece).unwrap();
        let from_raw = appended_arrays(&fs::read(&raw).unwrap(), VtuEncoding::RawAppended);
        let from_b64 = appended_arrays(&fs::read(&path).unwrap(), VtuEncoding::Base64Appended);
        assert_eq!(from_raw, from_b64);
        assert_eq!(from_raw.last().unwrap(), &vec![VTK_TETRA; nc]);
        // an out-of-range point names the tetrahedron
        let bad = [[0u32, 1, 2, 3], [0, 1, 2, np as u32]];
        let piece = VtuPiece {
            points: &mesh.vertices,
            cells: CellBlock::Tetrahedra(&bad),
            point_data: vec![],
            cell_data: vec![],
        };
        assert!(matches!(
            write_vtu(&dir.join("bad.vtu"), &piece),
            Err(IoError::PointIndex { cell: 1, .. })
        ));
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn particles_in_3d_keep_their_z() {
        let dir = temp_dir("vtu-3d-particles");
        let points: Vec<[f64; 3]> = (0..50).map(|i| [i as f64, 0.5, -1e-3 * i as f64]).collect();
        let mass: Vec<f64> = (0..50).map(|i| i as f64 * 0.25).collect();
        let piece = VtuPiece {
            points: &points,
            cells: CellBlock::Vertices,
            point_data: vec![DataArray::scalars("mass", &mass)],
            cell_data: vec![],
        };
        let path = dir.join("particles.vtu");
        write_vtu_with(&path, &piece, VtuEncoding::Base64Appended).unwrap();
        let back = read_back(&path);
        assert_eq!(
            back.points.cast_into::<f64>().unwrap(),
            points.as_flattened()
        );
        assert_eq!(back.cells.types, vec![CellType::Vertex; 50]);
        assert_eq!(f64s(&back.data.point[0]).1, mass);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn raw_and_base64_files_hold_the_same_arrays() {
        let dir = temp_dir("vtu-raw");
        let s = square();
        let raw = dir.join("raw.vtu");
        let b64 = dir.join("b64.vtu");
        write_vtu(&raw, &square_piece(&s)).unwrap();
        write_vtu_with(&b64, &square_piece(&s), VtuEncoding::Base64Appended).unwrap();
        let raw_bytes = fs::read(&raw).unwrap();
        let text = String::from_utf8_lossy(&raw_bytes);
        assert!(text.starts_with("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\""));
        assert!(text.contains("header_type=\"UInt64\""));
        assert!(text.contains("<AppendedData encoding=\"raw\">"));
        assert!(text.ends_with("</AppendedData>\n</VTKFile>\n"));
        // Raw offsets advance by 8 + nbytes: density 32 B, velocity 96 B, cell id 16 B,
        // points 96 B, connectivity 48 B, offsets 16 B, types 2 B.
        let offsets: Vec<&str> = text
            .split("offset=\"")
            .skip(1)
            .map(|s| &s[..s.find('"').unwrap()])
            .collect();
        assert_eq!(offsets, ["0", "40", "144", "168", "272", "328", "352"]);
        // Total appended length = last offset + 8 + 2.
        let data_start = appended_start(&raw_bytes);
        let tail = b"\n  </AppendedData>\n</VTKFile>\n".len();
        assert_eq!(raw_bytes.len() - data_start - tail, 352 + 8 + 2);

        let from_raw = appended_arrays(&raw_bytes, VtuEncoding::RawAppended);
        let from_b64 = appended_arrays(&fs::read(&b64).unwrap(), VtuEncoding::Base64Appended);
        assert_eq!(from_raw.len(), 7);
        assert_eq!(from_raw, from_b64);
        let density: Vec<f64> = from_raw[0]
            .chunks(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect();
        assert_eq!(density, s.density);
        assert_eq!(from_raw[6], [VTK_TRIANGLE, VTK_TRIANGLE]);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn vertices_block_gives_one_vertex_cell_per_point() {
        let dir = temp_dir("vtu-vert");
        let n = 1000;
        let points: Vec<[f64; 2]> = (0..n).map(|i| [i as f64 * 1e-3, 0.5]).collect();
        let density: Vec<f64> = (0..n).map(|i| if i % 2 == 0 { 1.0 } else { 3.0 }).collect();
        let velocity: Vec<f64> = (0..3 * n).map(|i| i as f64).collect();
        let piece = VtuPiece {
            points: &points,
            cells: CellBlock::Vertices,
            point_data: vec![
                DataArray::scalars("density", &density),
                DataArray::vectors("velocity", 3, &velocity),
            ],
            cell_data: vec![],
        };
        let path = dir.join("particles.vtu");
        write_vtu_with(&path, &piece, VtuEncoding::Base64Appended).unwrap();
        let back = read_back(&path);
        let xyz: Vec<f64> = points.iter().flat_map(|p| [p[0], p[1], 0.0]).collect();
        assert_eq!(back.points.cast_into::<f64>().unwrap(), xyz);
        match &back.cells.cell_verts {
            VertexNumbers::XML {
                connectivity,
                offsets,
            } => {
                assert_eq!(connectivity, &(0..n as u64).collect::<Vec<_>>());
                assert_eq!(offsets, &(1..=n as u64).collect::<Vec<_>>());
            }
            other => panic!("unexpected cell layout {other:?}"),
        }
        assert_eq!(back.cells.types, vec![CellType::Vertex; n]);
        assert_eq!(f64s(&back.data.point[0]).1, density);
        assert_eq!(f64s(&back.data.point[1]).1, velocity);
        assert!(back.data.cell.is_empty());
        assert!(!String::from_utf8_lossy(&fs::read(&path).unwrap()).contains("<CellData>"));
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn shape_errors_name_the_array_and_write_nothing() {
        let dir = temp_dir("vtu-err");
        let s = square();
        let path = dir.join("bad.vtu");
        let short = [1.0, 2.0, 3.0];
        let mut piece = square_piece(&s);
        piece.point_data.push(DataArray::scalars("short", &short));
        match write_vtu(&path, &piece).unwrap_err() {
            IoError::Length {
                name,
                expected,
                found,
                ..
            } => assert_eq!((name.as_str(), expected, found), ("short", 4, 3)),
            other => panic!("unexpected {other}"),
        }
        let mut piece = square_piece(&s);
        piece
            .cell_data
            .push(DataArray::vectors("tensor", 4, &[0.0; 8]));
        assert!(matches!(
            write_vtu(&path, &piece),
            Err(IoError::Components { components: 4, .. })
        ));
        let bad = [[0u32, 1, 9]];
        let piece = VtuPiece {
            points: &s.points,
            cells: CellBlock::Triangles(&bad),
            point_data: vec![],
            cell_data: vec![],
        };
        let err = write_vtu(&path, &piece).unwrap_err();
        assert!(matches!(
            err,
            IoError::PointIndex {
                cell: 0,
                index: 9,
                points: 4,
                ..
            }
        ));
        assert!(err.to_string().contains("bad.vtu"), "{err}");
        assert!(!path.exists());
        fs::remove_dir_all(&dir).unwrap();
    }
}
