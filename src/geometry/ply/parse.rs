//! The PLY reader: header, then ASCII or binary (either endianness) bodies of any scalar and
//! list types, into generic elements the mesh and point readers pick fields from.

use super::{PlyError, PART_COMMENT};
use std::collections::HashMap;
use std::path::Path;

#[derive(Debug, Clone, Copy)]
pub(super) enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Scalar> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
}

#[derive(Debug, Clone, Copy)]
pub(super) enum Kind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug)]
pub(super) struct Property {
    pub name: String,
    pub kind: Kind,
}

#[derive(Debug)]
pub(super) enum Value {
    Scalar(f64),
    List(Vec<f64>),
}

#[derive(Debug)]
pub(super) struct Element {
    pub name: String,
    pub count: usize,
    pub properties: Vec<Property>,
    pub rows: Vec<Vec<Value>>,
}

impl Element {
    pub fn property_index(&self, name: &str) -> Option<usize> {
        self.properties.iter().position(|p| p.name == name)
    }
}

pub(super) struct Ply {
    pub elements: Vec<Element>,
    pub part_names: HashMap<i64, String>,
}

impl Ply {
    pub fn element(&self, name: &str) -> Option<&Element> {
        self.elements.iter().find(|e| e.name == name)
    }
}

#[derive(Clone, Copy, PartialEq)]
enum Encoding {
    Ascii,
    Little,
    Big,
}

/// Where the body is read from: whitespace tokens (ASCII) or raw bytes (binary).
enum Body<'a> {
    Ascii(std::str::SplitAsciiWhitespace<'a>),
    Binary {
        bytes: &'a [u8],
        pos: usize,
        big_endian: bool,
    },
}

impl Body<'_> {
    fn next(&mut self, kind: Scalar) -> Result<f64, String> {
        match self {
            Body::Ascii(tokens) => {
                let token = tokens.next().ok_or("file ends early")?;
                token
                    .parse::<f64>()
                    .map_err(|_| format!("{token:?} is not a number"))
            }
            Body::Binary {
                bytes,
                pos,
                big_endian,
            } => {
                let size = kind.size();
                let chunk = bytes.get(*pos..*pos + size).ok_or("file ends early")?;
                *pos += size;
                let mut raw = [0u8; 8];
                raw[..size].copy_from_slice(chunk);
                if *big_endian {
                    raw[..size].reverse();
                }
                Ok(match kind {
                    Scalar::I8 => raw[0] as i8 as f64,
                    Scalar::U8 => raw[0] as f64,
                    Scalar::I16 => i16::from_le_bytes([raw[0], raw[1]]) as f64,
                    Scalar::U16 => u16::from_le_bytes([raw[0], raw[1]]) as f64,
                    Scalar::I32 => i32::from_le_bytes([raw[0], raw[1], raw[2], raw[3]]) as f64,
                    Scalar::U32 => u32::from_le_bytes([raw[0], raw[1], raw[2], raw[3]]) as f64,
                    Scalar::F32 => f32::from_le_bytes([raw[0], raw[1], raw[2], raw[3]]) as f64,
                    Scalar::F64 => f64::from_le_bytes(raw),
                })
            }
        }
    }
}

pub(super) fn read_ply(path: &Path) -> Result<Ply, PlyError> {
    let bytes = std::fs::read(path).map_err(|source| PlyError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_ply(&bytes).map_err(|why| PlyError::Format {
        path: path.to_path_buf(),
        why,
    })
}

fn parse_ply(bytes: &[u8]) -> Result<Ply, String> {
    const END: &[u8] = b"end_header";
    let end = bytes
        .windows(END.len())
        .position(|w| w == END)
        .ok_or("not a PLY file: no `end_header`")?;
    let mut body_start = end + END.len();
    if bytes.get(body_start) == Some(&b'\r') {
        body_start += 1;
    }
    if bytes.get(body_start) == Some(&b'\n') {
        body_start += 1;
    }
    let header = std::str::from_utf8(&bytes[..end]).map_err(|_| "header is not text")?;
    let mut lines = header.lines().map(str::trim);
    if lines.next() != Some("ply") {
        return Err("not a PLY file: first line is not `ply`".into());
    }
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut part_names = HashMap::new();
    for line in lines {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            [] => {}
            ["format", kind, _version] => {
                encoding = Some(match *kind {
                    "ascii" => Encoding::Ascii,
                    "binary_little_endian" => Encoding::Little,
                    "binary_big_endian" => Encoding::Big,
                    other => return Err(format!("unknown format {other:?}")),
                });
            }
            ["comment", PART_COMMENT, id, name] => {
                let id: i64 = id
                    .parse()
                    .map_err(|_| format!("bad part comment {line:?}"))?;
                part_names.insert(id, name.to_string());
            }
            ["comment", ..] | ["obj_info", ..] => {}
            ["element", name, count] => elements.push(Element {
                name: name.to_string(),
                count: count
                    .parse()
                    .map_err(|_| format!("bad element count in {line:?}"))?,
                properties: Vec::new(),
                rows: Vec::new(),
            }),
            ["property", "list", count, item, name] => {
                let kind = Kind::List {
                    count: Scalar::parse(count).ok_or(format!("bad type in {line:?}"))?,
                    item: Scalar::parse(item).ok_or(format!("bad type in {line:?}"))?,
                };
                push_property(&mut elements, name, kind, line)?;
            }
            ["property", kind, name] => {
                let kind =
                    Kind::Scalar(Scalar::parse(kind).ok_or(format!("bad type in {line:?}"))?);
                push_property(&mut elements, name, kind, line)?;
            }
            _ => return Err(format!("unexpected header line {line:?}")),
        }
    }
    let encoding = encoding.ok_or("header has no `format` line")?;
    let body_bytes = &bytes[body_start.min(bytes.len())..];
    let mut body = match encoding {
        Encoding::Ascii => Body::Ascii(
            std::str::from_utf8(body_bytes)
                .map_err(|_| "ASCII body is not text")?
                .split_ascii_whitespace(),
        ),
        Encoding::Little | Encoding::Big => Body::Binary {
            bytes: body_bytes,
            pos: 0,
            big_endian: encoding == Encoding::Big,
        },
    };
    for element in &mut elements {
        // A lying count must not allocate gigabytes before the body runs out.
        element.rows.reserve(element.count.min(body_bytes.len()));
        for row_index in 0..element.count {
            let mut row = Vec::with_capacity(element.properties.len());
            for prop in &element.properties {
                let at = |e: String| format!("{} {row_index}, {}: {e}", element.name, prop.name);
                row.push(match prop.kind {
                    Kind::Scalar(s) => Value::Scalar(body.next(s).map_err(at)?),
                    Kind::List { count, item } => {
                        let n = body.next(count).map_err(at)?;
                        if !(0.0..=1024.0).contains(&n) {
                            return Err(at(format!("list length {n}")));
                        }
                        let list = (0..n as usize)
                            .map(|_| body.next(item))
                            .collect::<Result<Vec<_>, _>>()
                            .map_err(at)?;
                        Value::List(list)
                    }
                });
            }
            element.rows.push(row);
        }
    }
    Ok(Ply {
        elements,
        part_names,
    })
}

fn push_property(
    elements: &mut [Element],
    name: &str,
    kind: Kind,
    line: &str,
) -> Result<(), String> {
    let element = elements
        .last_mut()
        .ok_or(format!("property before any element: {line:?}"))?;
    element.properties.push(Property {
        name: name.to_string(),
        kind,
    });
    Ok(())
}
