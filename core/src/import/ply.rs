//! A small PLY reader for triangle meshes: the vertex positions and the faces, from ASCII or
//! binary little-endian files (MHR ships its LOD1 topology this way). Other properties
//! (colours, normals) are skipped; faces that are not triangles are an error.

use std::path::Path;

use super::ImportError;

/// Vertices and triangles of a PLY mesh.
#[derive(Clone, Debug, PartialEq)]
pub struct PlyMesh {
    pub vertices: Vec<[f32; 3]>,
    pub faces: Vec<[u32; 3]>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Scalar {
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
    fn read_le(self, b: &[u8]) -> f64 {
        match self {
            Scalar::I8 => f64::from(b[0] as i8),
            Scalar::U8 => f64::from(b[0]),
            Scalar::I16 => f64::from(i16::from_le_bytes([b[0], b[1]])),
            Scalar::U16 => f64::from(u16::from_le_bytes([b[0], b[1]])),
            Scalar::I32 => f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Scalar::U32 => f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Scalar::F32 => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Scalar::F64 => f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]),
        }
    }
}

#[derive(Clone, Debug)]
enum Property {
    Scalar(String, Scalar),
    List(String, Scalar, Scalar),
}

#[derive(Clone, Debug)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

/// Reads the vertices and triangles of a PLY file.
pub fn read_ply(path: &Path) -> Result<PlyMesh, ImportError> {
    let bytes = std::fs::read(path).map_err(|source| ImportError::Io {
        op: "read",
        path: path.to_path_buf(),
        source,
    })?;
    parse_ply(&bytes).map_err(|message| ImportError::Invalid {
        path: path.to_path_buf(),
        message,
    })
}

/// Parses PLY bytes; the error says what was expected and what was found.
pub fn parse_ply(bytes: &[u8]) -> Result<PlyMesh, String> {
    const END: &[u8] = b"end_header";
    let end = bytes
        .windows(END.len())
        .position(|w| w == END)
        .ok_or("no \"end_header\" line: not a PLY file")?;
    let header = std::str::from_utf8(&bytes[..end]).map_err(|_| "PLY header is not text")?;
    let mut body = end + END.len();
    // The header ends with a newline (LF or CRLF).
    if bytes.get(body) == Some(&b'\r') {
        body += 1;
    }
    if bytes.get(body) == Some(&b'\n') {
        body += 1;
    }
    let mut lines = header.lines();
    if lines.next().map(str::trim) != Some("ply") {
        return Err("expected \"ply\" on the first line".into());
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    for line in lines {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            ["format", f, _] => format = Some((*f).to_string()),
            ["element", name, count] => elements.push(Element {
                name: (*name).to_string(),
                count: count
                    .parse()
                    .map_err(|_| format!("element {name}: count \"{count}\" is not a number"))?,
                properties: Vec::new(),
            }),
            ["property", "list", n, t, name] => {
                let (Some(n), Some(t)) = (Scalar::parse(n), Scalar::parse(t)) else {
                    return Err(format!("property list {name}: unknown type in \"{line}\""));
                };
                let el = elements.last_mut().ok_or("a property before any element")?;
                el.properties
                    .push(Property::List((*name).to_string(), n, t));
            }
            ["property", t, name] => {
                let t = Scalar::parse(t)
                    .ok_or_else(|| format!("property {name}: unknown type \"{t}\""))?;
                let el = elements.last_mut().ok_or("a property before any element")?;
                el.properties.push(Property::Scalar((*name).to_string(), t));
            }
            _ => {}
        }
    }
    let format = format.ok_or("no \"format\" line in the header")?;
    let mut reader: Box<dyn ValueReader> = match format.as_str() {
        "ascii" => Box::new(AsciiReader::new(&bytes[body..])?),
        "binary_little_endian" => Box::new(BinaryReader {
            bytes: &bytes[body..],
            at: 0,
        }),
        other => {
            return Err(format!(
                "format {other}: expected ascii or binary_little_endian"
            ));
        }
    };
    let mut mesh = PlyMesh {
        vertices: Vec::new(),
        faces: Vec::new(),
    };
    for el in &elements {
        let xyz: [Option<usize>; 3] = ["x", "y", "z"].map(|axis| {
            el.properties
                .iter()
                .position(|p| matches!(p, Property::Scalar(n, _) if n == axis))
        });
        if el.name == "vertex" && xyz.iter().any(Option::is_none) {
            return Err("element vertex: expected properties x, y and z".into());
        }
        // A declared count is only believed as far as the bytes go.
        let cap = el.count.min(bytes.len() / 4);
        if el.name == "vertex" {
            mesh.vertices.reserve(cap);
        } else if el.name == "face" {
            mesh.faces.reserve(cap);
        }
        for i in 0..el.count {
            let mut point = [0.0f32; 3];
            for (pi, prop) in el.properties.iter().enumerate() {
                match prop {
                    Property::Scalar(_, t) => {
                        let v = reader.value(*t)?;
                        if let Some(axis) = xyz.iter().position(|&a| a == Some(pi)) {
                            point[axis] = v as f32;
                        }
                    }
                    Property::List(name, n, t) => {
                        let len = reader.value(*n)?;
                        let is_face = el.name == "face"
                            && (name == "vertex_indices" || name == "vertex_index");
                        if is_face && len != 3.0 {
                            return Err(format!(
                                "face {i}: expected a triangle (3 indices), found {len}"
                            ));
                        }
                        let len = len as usize;
                        let mut idx = Vec::with_capacity(3);
                        for _ in 0..len {
                            let v = reader.value(*t)?;
                            if is_face {
                                if !(0.0..f64::from(u32::MAX)).contains(&v) || v.fract() != 0.0 {
                                    return Err(format!(
                                        "face {i}: index {v} is not a vertex index"
                                    ));
                                }
                                idx.push(v as u32);
                            }
                        }
                        if is_face {
                            mesh.faces.push([idx[0], idx[1], idx[2]]);
                        }
                    }
                }
            }
            if el.name == "vertex" {
                mesh.vertices.push(point);
            }
        }
    }
    let n = mesh.vertices.len();
    if let Some((i, f)) = mesh
        .faces
        .iter()
        .enumerate()
        .find(|(_, f)| f.iter().any(|&v| v as usize >= n))
    {
        return Err(format!("face {i} {f:?}: an index past the {n} vertices"));
    }
    Ok(mesh)
}

trait ValueReader {
    fn value(&mut self, t: Scalar) -> Result<f64, String>;
}

struct BinaryReader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl ValueReader for BinaryReader<'_> {
    fn value(&mut self, t: Scalar) -> Result<f64, String> {
        let n = t.size();
        let b = self
            .bytes
            .get(self.at..self.at + n)
            .ok_or("the data ends before the elements the header declares")?;
        self.at += n;
        Ok(t.read_le(b))
    }
}

struct AsciiReader<'a> {
    words: std::str::SplitAsciiWhitespace<'a>,
}

impl<'a> AsciiReader<'a> {
    fn new(bytes: &'a [u8]) -> Result<Self, String> {
        let text = std::str::from_utf8(bytes).map_err(|_| "ASCII PLY data is not text")?;
        Ok(AsciiReader {
            words: text.split_ascii_whitespace(),
        })
    }
}

impl ValueReader for AsciiReader<'_> {
    fn value(&mut self, _: Scalar) -> Result<f64, String> {
        let w = self
            .words
            .next()
            .ok_or("the data ends before the elements the header declares")?;
        w.parse().map_err(|_| format!("\"{w}\" is not a number"))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn binary_tetra() -> Vec<u8> {
        let mut b = b"ply\nformat binary_little_endian 1.0\ncomment test\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nelement face 4\nproperty list uchar int vertex_indices\nend_header\n".to_vec();
        let pts = [
            [0.0f32, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        for p in pts {
            for c in p {
                b.extend_from_slice(&c.to_le_bytes());
            }
            b.push(200);
        }
        for f in [[0i32, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]] {
            b.push(3);
            for i in f {
                b.extend_from_slice(&i.to_le_bytes());
            }
        }
        b
    }

    #[test]
    fn binary_and_ascii_read_the_same_mesh() {
        let bin = parse_ply(&binary_tetra()).unwrap();
        let ascii = parse_ply(b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nelement face 4\nproperty list uchar int vertex_indices\nend_header\n0 0 0 200\n1 0 0 200\n0 1 0 200\n0 0 1 200\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n").unwrap();
        assert_eq!(bin, ascii);
        assert_eq!(bin.vertices[1], [1.0, 0.0, 0.0]);
        assert_eq!(bin.faces[3], [1, 2, 3]);
    }

    #[test]
    fn truncated_quads_and_bad_indices_are_errors() {
        let b = binary_tetra();
        let e = parse_ply(&b[..b.len() - 3]).unwrap_err();
        assert!(e.contains("ends before"), "{e}");
        let quad = b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n4 0 1 2 3\n";
        let e = parse_ply(quad).unwrap_err();
        assert!(e.contains("expected a triangle"), "{e}");
        let past = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n";
        let e = parse_ply(past).unwrap_err();
        assert!(e.contains("past the 3 vertices"), "{e}");
        assert!(parse_ply(b"not a ply").is_err());
    }
}
