//! PLY files: ground-truth meshes with a part label per triangle, and point clouds with
//! normals, colours and named per-point float properties (`uncertainty`, `variation`,
//! `score`, ...). Not part of the paper; it is how surfaces leave the program for MeshLab,
//! Open3D or a person.
//!
//! Writing is always `binary_little_endian 1.0` with `float` coordinates (what MeshLab and
//! Open3D read fastest and most reliably). Reading accepts ASCII, binary little- and
//! big-endian, any scalar type for coordinates, and polygons (fan-triangulated).
//!
//! Part labels: PLY has no string type, so a face carries an `int part` property and the
//! header maps each index to its name in `comment keygrasp-part <index> <name>` lines.
//! Viewers ignore the comments and show `part` as a plain scalar; a file whose faces carry
//! `part` without the comments is read with the number as the label.

use super::{MeshError, Point3, TriMesh, Vector3};
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

mod parse;

use parse::{read_ply, Element, Kind, Value};

const PART_COMMENT: &str = "keygrasp-part";

/// Why a PLY file could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum PlyError {
    /// The file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The file is not a PLY this reader understands, or its contents are inconsistent.
    #[error("{path}: {why}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
    /// The faces and vertices parse but do not make a valid mesh.
    #[error("{path}: {source}")]
    Mesh {
        /// The file.
        path: PathBuf,
        /// Why the mesh is invalid.
        source: MeshError,
    },
    /// The caller passed arrays or names that cannot be written.
    #[error("cannot write {path}: {why}")]
    BadInput {
        /// The file that was to be written.
        path: PathBuf,
        /// What is wrong with the input.
        why: String,
    },
}

/// A named per-point float property to write with a point cloud (one value per point).
#[derive(Debug, Clone, Copy)]
pub struct PointProperty<'a> {
    /// Property name in the PLY header, `[A-Za-z0-9_]+`.
    pub name: &'a str,
    /// One value per point.
    pub values: &'a [f64],
}

/// Writes a triangle mesh, optionally with a part label per triangle.
pub fn write_mesh(
    path: &Path,
    mesh: &TriMesh,
    face_labels: Option<&[String]>,
) -> Result<(), PlyError> {
    let bad = |why: String| PlyError::BadInput {
        path: path.to_path_buf(),
        why,
    };
    let mut label_ids: Vec<&str> = Vec::new();
    let mut face_ids: Vec<i32> = Vec::new();
    if let Some(labels) = face_labels {
        if labels.len() != mesh.triangles.len() {
            return Err(bad(format!(
                "{} face labels for {} triangles",
                labels.len(),
                mesh.triangles.len()
            )));
        }
        let mut index: HashMap<&str, i32> = HashMap::new();
        for label in labels {
            if label.is_empty() || label.chars().any(|c| c.is_whitespace()) {
                return Err(bad(format!(
                    "part label {label:?} is empty or contains whitespace"
                )));
            }
            let id = *index.entry(label.as_str()).or_insert_with(|| {
                label_ids.push(label.as_str());
                label_ids.len() as i32 - 1
            });
            face_ids.push(id);
        }
    }
    let mut header = String::from("ply\nformat binary_little_endian 1.0\ncomment keygrasp mesh\n");
    for (id, name) in label_ids.iter().enumerate() {
        header.push_str(&format!("comment {PART_COMMENT} {id} {name}\n"));
    }
    header.push_str(&format!(
        "element vertex {}\nproperty float x\nproperty float y\nproperty float z\n",
        mesh.vertices.len()
    ));
    header.push_str(&format!(
        "element face {}\nproperty list uchar int vertex_indices\n",
        mesh.triangles.len()
    ));
    if face_labels.is_some() {
        header.push_str("property int part\n");
    }
    header.push_str("end_header\n");

    let mut body = Vec::with_capacity(mesh.vertices.len() * 12 + mesh.triangles.len() * 17);
    for v in &mesh.vertices {
        for c in v.coords.iter() {
            body.extend_from_slice(&(*c as f32).to_le_bytes());
        }
    }
    for (t, tri) in mesh.triangles.iter().enumerate() {
        body.push(3u8);
        for &i in tri {
            let i = i32::try_from(i).map_err(|_| bad(format!("vertex index {i} too large")))?;
            body.extend_from_slice(&i.to_le_bytes());
        }
        if let Some(&id) = face_ids.get(t) {
            body.extend_from_slice(&id.to_le_bytes());
        }
    }
    write_file(path, header.as_bytes(), &body)
}

/// A named per-point 8-bit property (a flag, a label id), one value per point.
#[derive(Debug, Clone, Copy)]
pub struct ByteProperty<'a> {
    /// Property name in the PLY header, `[A-Za-z0-9_]+`.
    pub name: &'a str,
    /// One value per point.
    pub values: &'a [u8],
}

/// The `completed` vertex property of a surface: 1 where a point was completed, 0 where
/// it was observed (`PointOrigin::as_flag`).
pub fn origin_flags(origin: &[crate::geometry::PointOrigin]) -> Vec<u8> {
    origin.iter().map(|o| o.as_flag()).collect()
}

/// Writes a point cloud with optional normals, 8-bit RGB colours and named float
/// properties to a file. Every array must have one entry per point.
pub fn write_points(
    path: &Path,
    points: &[Point3],
    normals: Option<&[Vector3]>,
    colors: Option<&[[u8; 3]]>,
    properties: &[PointProperty],
) -> Result<(), PlyError> {
    let io = |source| PlyError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut out = BufWriter::new(File::create(path).map_err(io)?);
    write_points_to(&mut out, path, points, normals, colors, properties, &[])?;
    out.flush().map_err(io)
}

/// [`write_points`] to any writer, with 8-bit properties after the float ones; `label`
/// names the destination in errors.
#[allow(clippy::too_many_arguments)]
pub fn write_points_to<W: Write>(
    out: &mut W,
    label: &Path,
    points: &[Point3],
    normals: Option<&[Vector3]>,
    colors: Option<&[[u8; 3]]>,
    properties: &[PointProperty],
    byte_properties: &[ByteProperty],
) -> Result<(), PlyError> {
    let n = points.len();
    let bad = |why: String| PlyError::BadInput {
        path: label.to_path_buf(),
        why,
    };
    if let Some(normals) = normals {
        if normals.len() != n {
            return Err(bad(format!("{} normals for {n} points", normals.len())));
        }
    }
    if let Some(colors) = colors {
        if colors.len() != n {
            return Err(bad(format!("{} colours for {n} points", colors.len())));
        }
    }
    let reserved = ["x", "y", "z", "nx", "ny", "nz", "red", "green", "blue"];
    let names: Vec<(&str, usize)> = properties
        .iter()
        .map(|p| (p.name, p.values.len()))
        .chain(byte_properties.iter().map(|p| (p.name, p.values.len())))
        .collect();
    for (k, &(name, len)) in names.iter().enumerate() {
        if len != n {
            return Err(bad(format!(
                "property {name:?} has {len} values for {n} points"
            )));
        }
        let valid_name =
            !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !valid_name || reserved.contains(&name) {
            return Err(bad(format!("property name {name:?} is not allowed")));
        }
        if names[..k].iter().any(|q| q.0 == name) {
            return Err(bad(format!("property {name:?} given twice")));
        }
    }
    let mut header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment keygrasp points\nelement vertex {n}\n\
         property float x\nproperty float y\nproperty float z\n"
    );
    if normals.is_some() {
        header.push_str("property float nx\nproperty float ny\nproperty float nz\n");
    }
    if colors.is_some() {
        header.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
    }
    for p in properties {
        header.push_str(&format!("property float {}\n", p.name));
    }
    for p in byte_properties {
        header.push_str(&format!("property uchar {}\n", p.name));
    }
    header.push_str("end_header\n");

    let mut body =
        Vec::with_capacity(n * (12 + 12 + 3 + 4 * properties.len() + byte_properties.len()));
    for i in 0..n {
        for c in points[i].coords.iter() {
            body.extend_from_slice(&(*c as f32).to_le_bytes());
        }
        if let Some(normals) = normals {
            for c in normals[i].iter() {
                body.extend_from_slice(&(*c as f32).to_le_bytes());
            }
        }
        if let Some(colors) = colors {
            body.extend_from_slice(&colors[i]);
        }
        for p in properties {
            body.extend_from_slice(&(p.values[i] as f32).to_le_bytes());
        }
        for p in byte_properties {
            body.push(p.values[i]);
        }
    }
    let io = |source| PlyError::Io {
        path: label.to_path_buf(),
        source,
    };
    out.write_all(header.as_bytes()).map_err(io)?;
    out.write_all(&body).map_err(io)
}

/// Reads a mesh and, if its faces carry a `part` property, the label of each triangle.
pub fn read_mesh(path: &Path) -> Result<(TriMesh, Option<Vec<String>>), PlyError> {
    let ply = read_ply(path)?;
    let fail = |why: String| PlyError::Format {
        path: path.to_path_buf(),
        why,
    };
    let vertex = ply
        .element("vertex")
        .ok_or_else(|| fail("no `vertex` element".into()))?;
    let vertices = vertex_positions(vertex).map_err(fail)?;
    let face = ply
        .element("face")
        .ok_or_else(|| fail("no `face` element".into()))?;
    let list_index = ["vertex_indices", "vertex_index"]
        .iter()
        .find_map(|name| face.property_index(name))
        .ok_or_else(|| fail("faces have no `vertex_indices` list".into()))?;
    let part_index = face.property_index("part");
    let mut triangles = Vec::with_capacity(face.rows.len());
    let mut labels = part_index.map(|_| Vec::with_capacity(face.rows.len()));
    for (f, row) in face.rows.iter().enumerate() {
        let Value::List(indices) = &row[list_index] else {
            return Err(fail("`vertex_indices` is not a list".into()));
        };
        if indices.len() < 3 {
            return Err(fail(format!("face {f} has {} vertices", indices.len())));
        }
        let mut corners = Vec::with_capacity(indices.len());
        for &i in indices {
            if !(i >= 0.0 && i <= u32::MAX as f64 && i.fract() == 0.0) {
                return Err(fail(format!("face {f} has vertex index {i}")));
            }
            corners.push(i as u32);
        }
        let label = match part_index.map(|p| &row[p]) {
            Some(Value::Scalar(id)) => {
                let id = *id as i64;
                Some(
                    ply.part_names
                        .get(&id)
                        .cloned()
                        .unwrap_or_else(|| id.to_string()),
                )
            }
            Some(Value::List(_)) => return Err(fail("face `part` is a list".into())),
            None => None,
        };
        for k in 1..corners.len() - 1 {
            triangles.push([corners[0], corners[k], corners[k + 1]]);
            if let (Some(labels), Some(label)) = (labels.as_mut(), label.as_ref()) {
                labels.push(label.clone());
            }
        }
    }
    let mesh = TriMesh::new(vertices, triangles).map_err(|source| PlyError::Mesh {
        path: path.to_path_buf(),
        source,
    })?;
    Ok((mesh, labels))
}

/// Reads every scalar vertex property of a PLY (points or mesh) by name, e.g.
/// `x`, `nx`, `red`, `uncertainty`. Meant for tests and tools that check written clouds.
pub fn read_vertex_properties(path: &Path) -> Result<BTreeMap<String, Vec<f64>>, PlyError> {
    let ply = read_ply(path)?;
    let vertex = ply.element("vertex").ok_or_else(|| PlyError::Format {
        path: path.to_path_buf(),
        why: "no `vertex` element".into(),
    })?;
    let mut out = BTreeMap::new();
    for (k, prop) in vertex.properties.iter().enumerate() {
        if let Kind::Scalar(_) = prop.kind {
            let values = vertex
                .rows
                .iter()
                .map(|row| match row[k] {
                    Value::Scalar(v) => v,
                    Value::List(_) => f64::NAN,
                })
                .collect();
            out.insert(prop.name.clone(), values);
        }
    }
    Ok(out)
}

fn write_file(path: &Path, header: &[u8], body: &[u8]) -> Result<(), PlyError> {
    let io = |source| PlyError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut out = BufWriter::new(File::create(path).map_err(io)?);
    out.write_all(header).map_err(io)?;
    out.write_all(body).map_err(io)?;
    out.flush().map_err(io)
}

fn vertex_positions(vertex: &Element) -> Result<Vec<Point3>, String> {
    let axis = |name: &str| {
        vertex
            .property_index(name)
            .ok_or_else(|| format!("vertices have no `{name}` property"))
    };
    let (ix, iy, iz) = (axis("x")?, axis("y")?, axis("z")?);
    vertex
        .rows
        .iter()
        .map(|row| match (&row[ix], &row[iy], &row[iz]) {
            (Value::Scalar(x), Value::Scalar(y), Value::Scalar(z)) => Ok(Point3::new(*x, *y, *z)),
            _ => Err("vertex coordinates are lists".to_string()),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetrahedron() -> TriMesh {
        let v = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.1, 0.0, 0.0),
            Point3::new(0.0, 0.1, 0.0),
            Point3::new(0.0, 0.0, 0.1),
        ];
        TriMesh::new(v, vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]).unwrap()
    }

    #[test]
    fn mesh_round_trip_keeps_labels_and_geometry() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.ply");
        let mesh = tetrahedron();
        let labels: Vec<String> = ["base", "side", "side", "top"].map(String::from).to_vec();
        write_mesh(&path, &mesh, Some(&labels)).unwrap();
        let (back, back_labels) = read_mesh(&path).unwrap();
        assert_eq!(back.triangles, mesh.triangles);
        assert_eq!(back_labels, Some(labels));
        for (a, b) in back.vertices.iter().zip(&mesh.vertices) {
            assert!((a - b).norm() < 1e-8);
        }
        assert!(back.is_closed());
        assert!((back.signed_volume_m3() - 0.001 / 6.0).abs() < 1e-10);
    }

    #[test]
    fn reads_ascii_quads_by_fan_triangulation() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("q.ply");
        let text =
            "ply\nformat ascii 1.0\nelement vertex 4\nproperty double x\nproperty double y\n\
                    property double z\nelement face 1\nproperty list uchar uint vertex_index\n\
                    property uchar part\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3 7\n";
        std::fs::write(&path, text).unwrap();
        let (mesh, labels) = read_mesh(&path).unwrap();
        assert_eq!(mesh.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert!((mesh.area_m2() - 1.0).abs() < 1e-12);
        assert_eq!(labels, Some(vec!["7".to_string(), "7".to_string()]));
    }

    #[test]
    fn points_with_properties_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.ply");
        let points = [Point3::new(0.01, 0.02, 0.03), Point3::new(-0.5, 0.25, 1.0)];
        let normals = [Vector3::z(), Vector3::x()];
        let colors = [[255u8, 0, 10], [1, 2, 3]];
        let sigma = [0.001, 0.004];
        write_points(
            &path,
            &points,
            Some(&normals),
            Some(&colors),
            &[PointProperty {
                name: "uncertainty",
                values: &sigma,
            }],
        )
        .unwrap();
        let props = read_vertex_properties(&path).unwrap();
        assert!((props["y"][1] - 0.25).abs() < 1e-7);
        assert_eq!(props["nx"], vec![0.0, 1.0]);
        assert_eq!(props["red"], vec![255.0, 1.0]);
        assert!((props["uncertainty"][1] - 0.004).abs() < 1e-9);
    }

    #[test]
    fn a_writer_gets_the_completed_flag_as_a_byte_property() {
        use crate::geometry::PointOrigin;
        let points = [Point3::new(0.0, 0.0, 0.0), Point3::new(0.1, 0.0, 0.0)];
        let flags = origin_flags(&[PointOrigin::Observed, PointOrigin::Completed]);
        let mut bytes = Vec::new();
        write_points_to(
            &mut bytes,
            Path::new("<memory>"),
            &points,
            None,
            None,
            &[],
            &[ByteProperty {
                name: "completed",
                values: &flags,
            }],
        )
        .unwrap();
        assert!(String::from_utf8_lossy(&bytes).contains("property uchar completed\n"));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("flags.ply");
        std::fs::write(&path, &bytes).unwrap();
        let props = read_vertex_properties(&path).unwrap();
        assert_eq!(props["completed"], vec![0.0, 1.0]);
        let short = write_points_to(
            &mut Vec::new(),
            Path::new("<memory>"),
            &points,
            None,
            None,
            &[],
            &[ByteProperty {
                name: "completed",
                values: &flags[..1],
            }],
        );
        assert!(matches!(short, Err(PlyError::BadInput { .. })));
    }

    #[test]
    fn rejects_bad_files_and_inputs() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.ply");
        std::fs::write(&path, "not a ply").unwrap();
        assert!(matches!(read_mesh(&path), Err(PlyError::Format { .. })));
        std::fs::write(
            &path,
            "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
             property float z\nelement face 1\nproperty list uchar int vertex_indices\n\
             end_header\n0 0 0\n3 0 1 2\n",
        )
        .unwrap();
        assert!(matches!(read_mesh(&path), Err(PlyError::Mesh { .. })));
        std::fs::write(
            &path,
            "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nend_header\n\0\0",
        )
        .unwrap();
        let err = read_vertex_properties(&path).unwrap_err().to_string();
        assert!(err.contains("ends early"), "{err}");
        assert!(matches!(
            read_mesh(&dir.path().join("missing.ply")),
            Err(PlyError::Io { .. })
        ));
        let short = vec!["a".to_string()];
        assert!(matches!(
            write_mesh(&path, &tetrahedron(), Some(&short)),
            Err(PlyError::BadInput { .. })
        ));
        let p = [Point3::origin()];
        let bad_name = PointProperty {
            name: "two words",
            values: &[1.0],
        };
        assert!(write_points(&path, &p, None, None, &[bad_name]).is_err());
    }
}
