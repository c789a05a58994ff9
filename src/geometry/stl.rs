//! STL files (binary, and ASCII), the format the YCB object scans ship in. Not part of the
//! paper: the paper grasped real objects, and these scans stand in for them in simulation.
//!
//! STL stores every triangle with its own three corners, so a loaded soup has no
//! connectivity. [`read_stl`] welds corners that coincide (exactly, or within a tolerance)
//! into shared vertices, which is what closedness tests, per-vertex labels and the solid
//! splitting of `sim::ycb` need. The facet normals in the file are ignored: the winding
//! order is the orientation, as everywhere else in the crate. Triangles that weld to fewer
//! than three distinct corners are dropped (they have no area and no orientation).

use super::{MeshError, Point3, TriMesh};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Bytes of a binary STL header, before the triangle count.
const HEADER_BYTES: usize = 80;
/// Bytes of one binary STL triangle: normal, three corners (12 f32) and a 2-byte attribute.
const TRIANGLE_BYTES: usize = 50;
/// Largest triangle count accepted: a bound on memory that no scan comes near.
const MAX_TRIANGLES: usize = 50_000_000;

/// Why an STL file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum StlError {
    /// The file could not be opened or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The binary file is shorter or longer than its triangle count says.
    #[error("binary STL says {declared} triangles ({expected_bytes} bytes) but has {actual_bytes} bytes")]
    WrongLength {
        /// Triangle count in the header.
        declared: usize,
        /// Size that count implies.
        expected_bytes: usize,
        /// Size of the data.
        actual_bytes: usize,
    },
    /// The data is too short to hold even the header.
    #[error("STL data of {0} bytes is shorter than the 84-byte binary header")]
    Truncated(usize),
    /// A corner is NaN or infinite.
    #[error("triangle {triangle} has a corner that is not finite")]
    NotFinite {
        /// Triangle number in the file.
        triangle: usize,
    },
    /// An ASCII file does not follow the grammar.
    #[error("ASCII STL line {line}: {why}")]
    Ascii {
        /// 1-based line number.
        line: usize,
        /// What was expected.
        why: String,
    },
    /// A declared count is beyond what the reader accepts.
    #[error("STL declares {0} triangles, more than the {MAX_TRIANGLES} accepted")]
    TooLarge(usize),
    /// The triangles do not make a mesh (none left after welding).
    #[error("mesh: {0}")]
    Mesh(#[from] MeshError),
}

/// Reads a binary or ASCII STL file and welds corners closer than `weld_tolerance_m`
/// (0 welds only identical corners).
pub fn read_stl(path: &Path, weld_tolerance_m: f64) -> Result<TriMesh, StlError> {
    let bytes = std::fs::read(path).map_err(|source| StlError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_stl(&bytes, weld_tolerance_m)
}

/// Parses STL bytes (binary or ASCII) into a welded mesh; see [`read_stl`].
pub fn parse_stl(bytes: &[u8], weld_tolerance_m: f64) -> Result<TriMesh, StlError> {
    let soup = if looks_ascii(bytes) {
        parse_ascii(bytes)?
    } else {
        parse_binary(bytes)?
    };
    Ok(weld(&soup, weld_tolerance_m)?)
}

/// A binary file may begin with "solid" too, so ASCII is recognised by its grammar: the
/// keyword, and a `facet` keyword early on, and no byte that text would not hold.
fn looks_ascii(bytes: &[u8]) -> bool {
    let head = &bytes[..bytes.len().min(512)];
    let text = head.trim_ascii_start();
    text.starts_with(b"solid")
        && head.windows(5).any(|w| w == b"facet" || w == b"endso")
        && head.iter().all(|&b| b.is_ascii())
}

fn parse_binary(bytes: &[u8]) -> Result<Vec<[Point3; 3]>, StlError> {
    if bytes.len() < HEADER_BYTES + 4 {
        return Err(StlError::Truncated(bytes.len()));
    }
    let count_bytes: [u8; 4] = bytes[HEADER_BYTES..HEADER_BYTES + 4]
        .try_into()
        .map_err(|_| StlError::Truncated(bytes.len()))?;
    let declared = u32::from_le_bytes(count_bytes) as usize;
    if declared > MAX_TRIANGLES {
        return Err(StlError::TooLarge(declared));
    }
    let expected_bytes = HEADER_BYTES + 4 + declared * TRIANGLE_BYTES;
    if bytes.len() != expected_bytes {
        return Err(StlError::WrongLength {
            declared,
            expected_bytes,
            actual_bytes: bytes.len(),
        });
    }
    let data = &bytes[HEADER_BYTES + 4..];
    let float = |offset: usize| {
        let b = [
            data[offset],
            data[offset + 1],
            data[offset + 2],
            data[offset + 3],
        ];
        f32::from_le_bytes(b) as f64
    };
    (0..declared)
        .map(|t| {
            let base = t * TRIANGLE_BYTES + 12; // skip the facet normal
            let corner = |k: usize| {
                let o = base + 12 * k;
                Point3::new(float(o), float(o + 4), float(o + 8))
            };
            let tri = [corner(0), corner(1), corner(2)];
            if tri.iter().all(|p| p.coords.iter().all(|c| c.is_finite())) {
                Ok(tri)
            } else {
                Err(StlError::NotFinite { triangle: t })
            }
        })
        .collect()
}

fn parse_ascii(bytes: &[u8]) -> Result<Vec<[Point3; 3]>, StlError> {
    let text = String::from_utf8_lossy(bytes);
    let mut soup = Vec::new();
    let mut corners: Vec<Point3> = Vec::with_capacity(3);
    let mut in_facet = false;
    for (index, raw) in text.lines().enumerate() {
        let line = index + 1;
        let mut words = raw.split_whitespace();
        let err = |why: &str| StlError::Ascii {
            line,
            why: why.to_string(),
        };
        match words.next() {
            None | Some("solid") | Some("endsolid") | Some("outer") | Some("endloop") => {}
            Some("facet") => {
                if in_facet {
                    return Err(err("`facet` inside a facet"));
                }
                in_facet = true;
                corners.clear();
            }
            Some("vertex") => {
                if !in_facet || corners.len() == 3 {
                    return Err(err("`vertex` outside a facet, or a fourth vertex"));
                }
                let mut xyz = [0.0; 3];
                for c in &mut xyz {
                    *c = words
                        .next()
                        .and_then(|w| w.parse::<f64>().ok())
                        .ok_or_else(|| err("a vertex needs three numbers"))?;
                }
                if !xyz.iter().all(|c| c.is_finite()) {
                    return Err(StlError::NotFinite {
                        triangle: soup.len(),
                    });
                }
                corners.push(Point3::new(xyz[0], xyz[1], xyz[2]));
            }
            Some("endfacet") => {
                if corners.len() != 3 {
                    return Err(err("a facet needs exactly three vertices"));
                }
                soup.push([corners[0], corners[1], corners[2]]);
                in_facet = false;
                if soup.len() > MAX_TRIANGLES {
                    return Err(StlError::TooLarge(soup.len()));
                }
            }
            Some(other) => return Err(err(&format!("unexpected keyword {other:?}"))),
        }
    }
    if in_facet {
        return Err(StlError::Ascii {
            line: text.lines().count(),
            why: "the file ends inside a facet".into(),
        });
    }
    Ok(soup)
}

/// Merges corners into shared vertices: corners are bucketed on a grid of the tolerance's
/// size and merged with a vertex within the tolerance in their own or a neighbouring cell.
fn weld(soup: &[[Point3; 3]], tolerance_m: f64) -> Result<TriMesh, MeshError> {
    let tolerance_m = if tolerance_m.is_finite() && tolerance_m > 0.0 {
        tolerance_m
    } else {
        0.0
    };
    let cell_m = if tolerance_m > 0.0 { tolerance_m } else { 1.0 };
    let key = |p: &Point3| {
        [
            (p.x / cell_m).floor() as i64,
            (p.y / cell_m).floor() as i64,
            (p.z / cell_m).floor() as i64,
        ]
    };
    let mut exact: HashMap<[u64; 3], u32> = HashMap::new();
    let mut cells: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
    let mut vertices: Vec<Point3> = Vec::new();
    let mut triangles = Vec::with_capacity(soup.len());
    let mut index_of = |p: &Point3, vertices: &mut Vec<Point3>| -> u32 {
        let bits = [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
        if let Some(&i) = exact.get(&bits) {
            return i;
        }
        if tolerance_m > 0.0 {
            let k = key(p);
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        let neighbour = [k[0] + dx, k[1] + dy, k[2] + dz];
                        if let Some(list) = cells.get(&neighbour) {
                            if let Some(&i) = list
                                .iter()
                                .find(|&&i| (vertices[i as usize] - p).norm() <= tolerance_m)
                            {
                                exact.insert(bits, i);
                                return i;
                            }
                        }
                    }
                }
            }
        }
        let i = vertices.len() as u32;
        vertices.push(*p);
        exact.insert(bits, i);
        if tolerance_m > 0.0 {
            cells.entry(key(p)).or_default().push(i);
        }
        i
    };
    for tri in soup {
        let idx = [
            index_of(&tri[0], &mut vertices),
            index_of(&tri[1], &mut vertices),
            index_of(&tri[2], &mut vertices),
        ];
        if idx[0] != idx[1] && idx[1] != idx[2] && idx[0] != idx[2] {
            triangles.push(idx);
        }
    }
    TriMesh::new(vertices, triangles)
}

/// Binary STL bytes of a mesh (facet normals from the winding), for tests and tools.
pub fn stl_bytes(mesh: &TriMesh) -> Vec<u8> {
    let mut out = vec![0u8; HEADER_BYTES];
    out.extend_from_slice(&(mesh.triangles.len() as u32).to_le_bytes());
    for t in 0..mesh.triangles.len() {
        let n = mesh.triangle_normal(t);
        let mut put = |v: f64| out.extend_from_slice(&(v as f32).to_le_bytes());
        n.iter().for_each(|&c| put(c));
        for p in mesh.corners(t) {
            p.coords.iter().for_each(|&c| put(c));
        }
        out.extend_from_slice(&[0, 0]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit cube as twelve triangles, outward wound.
    fn cube() -> TriMesh {
        let v: Vec<Point3> = (0..8)
            .map(|i| Point3::new((i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64))
            .collect();
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        let triangles = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        TriMesh::new(v, triangles).expect("cube")
    }

    #[test]
    fn binary_round_trip_welds_a_closed_cube() {
        let bytes = stl_bytes(&cube());
        assert_eq!(bytes.len(), 84 + 12 * 50);
        let mesh = parse_stl(&bytes, 0.0).expect("parse");
        assert_eq!(mesh.vertices.len(), 8, "36 corners weld into 8 vertices");
        assert_eq!(mesh.triangles.len(), 12);
        assert!(mesh.is_closed());
        assert!((mesh.signed_volume_m3() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn tolerance_welds_nearly_equal_corners() {
        let mut bytes = stl_bytes(&cube());
        // Move one corner of the first triangle by ~1e-6 m (a float's last bits).
        let offset = 84 + 12;
        let x = f32::from_le_bytes(bytes[offset..offset + 4].try_into().unwrap()) + 1e-6;
        bytes[offset..offset + 4].copy_from_slice(&x.to_le_bytes());
        assert_eq!(parse_stl(&bytes, 0.0).unwrap().vertices.len(), 9);
        let welded = parse_stl(&bytes, 1e-5).unwrap();
        assert_eq!(welded.vertices.len(), 8);
        assert!(welded.is_closed());
    }

    #[test]
    fn truncated_and_miscounted_files_are_errors() {
        let bytes = stl_bytes(&cube());
        assert!(matches!(
            parse_stl(&bytes[..40], 0.0),
            Err(StlError::Truncated(40))
        ));
        let err = parse_stl(&bytes[..bytes.len() - 10], 0.0).unwrap_err();
        assert!(
            matches!(err, StlError::WrongLength { declared: 12, .. }),
            "{err}"
        );
        let mut more = bytes.clone();
        more[80..84].copy_from_slice(&13u32.to_le_bytes());
        assert!(matches!(
            parse_stl(&more, 0.0),
            Err(StlError::WrongLength { declared: 13, .. })
        ));
        let mut zero = bytes[..84].to_vec();
        zero[80..84].copy_from_slice(&0u32.to_le_bytes());
        assert!(matches!(
            parse_stl(&zero, 0.0),
            Err(StlError::Mesh(MeshError::Empty))
        ));
    }

    #[test]
    fn nan_corner_is_an_error() {
        let mut bytes = stl_bytes(&cube());
        let offset = 84 + 3 * 50 + 12 + 4; // triangle 3, first corner, y
        bytes[offset..offset + 4].copy_from_slice(&f32::NAN.to_le_bytes());
        assert!(matches!(
            parse_stl(&bytes, 0.0),
            Err(StlError::NotFinite { triangle: 3 })
        ));
    }

    #[test]
    fn ascii_file_parses_and_bad_ascii_is_an_error() {
        let text = "solid t\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n   vertex 0 1 0\n  endloop\n endfacet\nendsolid t\n";
        let mesh = parse_stl(text.as_bytes(), 0.0).expect("ascii");
        assert_eq!(mesh.triangles, vec![[0, 1, 2]]);
        assert!((mesh.area_m2() - 0.5).abs() < 1e-12);
        let bad = text.replace("vertex 1 0 0", "vertex 1 zero 0");
        assert!(matches!(
            parse_stl(bad.as_bytes(), 0.0),
            Err(StlError::Ascii { line: 5, .. })
        ));
        let short = text.replace("   vertex 0 1 0\n", "");
        assert!(parse_stl(short.as_bytes(), 0.0).is_err());
    }
}
