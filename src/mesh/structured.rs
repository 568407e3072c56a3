//! Structured rectangle meshes with DOLFIN's diagonal conventions (docs/method.md#mesh-and-notation).

use super::{box_translations, side_tags, Mesh, MeshData, MeshError, Side};

/// How each rectangle of a structured mesh is split into triangles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Diagonal {
    /// Diagonal from lower-left to upper-right (2 triangles per rectangle).
    #[serde(rename = "right")]
    Right,
    /// Diagonal from lower-right to upper-left (2 triangles per rectangle).
    #[serde(rename = "left")]
    Left,
    /// Alternating: `left` where `ix + iy` is even, `right` where it is odd.
    #[serde(rename = "left/right")]
    LeftRight,
    /// Both diagonals: 4 triangles per rectangle around a centre vertex.
    #[serde(rename = "crossed")]
    Crossed,
}

impl Diagonal {
    /// Triangles per rectangle.
    pub fn triangles_per_rectangle(self) -> usize {
        match self {
            Diagonal::Crossed => 4,
            _ => 2,
        }
    }
}

/// The `nx × ny` rectangle mesh of `domain = [[x0, y0], [x1, y1]]`, split by `diagonal`,
/// with periodic identification in the directions flagged in `periodic`.
///
/// Vertex `(i, j)` of the grid has index `j (nx+1) + i`; crossed centre vertices follow.
pub fn rectangle(
    domain: [[f64; 2]; 2],
    cells: [usize; 2],
    diagonal: Diagonal,
    periodic: [bool; 2],
) -> Result<Mesh, MeshError> {
    let [nx, ny] = cells;
    if nx == 0 || ny == 0 {
        return Err(MeshError::Invalid(format!(
            "mesh needs at least one cell per direction, got {nx} × {ny}"
        )));
    }
    let [[x0, y0], [x1, y1]] = domain;
    if !(x1 > x0 && y1 > y0) || ![x0, y0, x1, y1].iter().all(|v| v.is_finite()) {
        return Err(MeshError::Invalid(format!(
            "domain must satisfy x0 < x1 and y0 < y1, got {domain:?}"
        )));
    }
    // Vertex and triangle indices are u32: refuse sizes whose counts overflow (checked, so
    // that no product wraps).
    let rectangles = nx.checked_mul(ny);
    let num_vertices = (nx.checked_add(1))
        .zip(ny.checked_add(1))
        .and_then(|(a, b)| a.checked_mul(b))
        .zip(rectangles)
        .and_then(|(v, r)| v.checked_add(if diagonal == Diagonal::Crossed { r } else { 0 }));
    let num_triangles = rectangles.and_then(|r| r.checked_mul(diagonal.triangles_per_rectangle()));
    // (facets, up to 1.5 per triangle, are indexed by u32 as well)
    let fits = |n: Option<usize>, limit: u32| n.is_some_and(|n| n <= limit as usize);
    if !fits(num_vertices, u32::MAX) || !fits(num_triangles, u32::MAX / 2) {
        return Err(MeshError::Invalid(format!(
            "{nx} × {ny} cells exceed the 2^31 triangles a mesh can index"
        )));
    }
    let hx = (x1 - x0) / nx as f64;
    let hy = (y1 - y0) / ny as f64;
    let coord = |i: usize, n: usize, a: f64, b: f64, h: f64| {
        if i == n {
            b
        } else {
            a + i as f64 * h
        }
    };
    let mut vertices = Vec::with_capacity(num_vertices.unwrap_or(0));
    for j in 0..=ny {
        for i in 0..=nx {
            vertices.push([coord(i, nx, x0, x1, hx), coord(j, ny, y0, y1, hy)]);
        }
    }
    let centre0 = vertices.len() as u32;
    if diagonal == Diagonal::Crossed {
        for j in 0..ny {
            for i in 0..nx {
                vertices.push([x0 + (i as f64 + 0.5) * hx, y0 + (j as f64 + 0.5) * hy]);
            }
        }
    }
    let mut tris = Vec::with_capacity(num_triangles.unwrap_or(0));
    for j in 0..ny {
        for i in 0..nx {
            let v0 = (j * (nx + 1) + i) as u32;
            let v1 = v0 + 1;
            let v2 = v0 + (nx + 1) as u32;
            let v3 = v2 + 1;
            let local = match diagonal {
                Diagonal::LeftRight if (i + j) % 2 == 0 => Diagonal::Left,
                Diagonal::LeftRight => Diagonal::Right,
                d => d,
            };
            match local {
                Diagonal::Right => {
                    tris.push([v0, v1, v3]);
                    tris.push([v0, v3, v2]);
                }
                Diagonal::Left => {
                    tris.push([v0, v1, v2]);
                    tris.push([v1, v3, v2]);
                }
                Diagonal::Crossed => {
                    let vm = centre0 + (j * nx + i) as u32;
                    tris.push([v0, v1, vm]);
                    tris.push([v1, v3, vm]);
                    tris.push([v3, v2, vm]);
                    tris.push([v2, v0, vm]);
                }
                Diagonal::LeftRight => unreachable!(),
            }
        }
    }
    // the sides' facets, tagged left, right, bottom, top
    let grid = |i: usize, j: usize| (j * (nx + 1) + i) as u32;
    let mut tagged_facets = Vec::with_capacity(2 * (nx + ny));
    for j in 0..ny {
        tagged_facets.push(([grid(0, j), grid(0, j + 1)], Side::Left.index() as u32));
        tagged_facets.push(([grid(nx, j), grid(nx, j + 1)], Side::Right.index() as u32));
    }
    for i in 0..nx {
        tagged_facets.push(([grid(i, 0), grid(i + 1, 0)], Side::Bottom.index() as u32));
        tagged_facets.push(([grid(i, ny), grid(i + 1, ny)], Side::Top.index() as u32));
    }
    Mesh::new(MeshData {
        vertices,
        cells: tris,
        tagged_facets,
        facet_tags: side_tags(),
        periodic: box_translations(domain, periodic),
        ..MeshData::default()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_beyond_u32_indices_are_refused_before_allocating() {
        let domain = [[0.0, 0.0], [1.0, 1.0]];
        for cells in [[1 << 32, 1 << 32], [usize::MAX, 2], [40_000, 40_000]] {
            let e = rectangle(domain, cells, Diagonal::Crossed, [false; 2]);
            assert!(matches!(e, Err(MeshError::Invalid(_))), "{cells:?}");
        }
        assert!(rectangle(domain, [3, 2], Diagonal::Crossed, [false; 2]).is_ok());
    }
}
