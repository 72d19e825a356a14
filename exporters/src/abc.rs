//! Alembic (`NAME.abc`), in the Ogawa layout every current reader takes (Maya, Houdini, Blender,
//! Cinema 4D, Unreal, Marvelous Designer): one `PolyMesh` per cloth with its topology, its
//! face-varying `uv` (indexed) when the input OBJ or glTF has texture coordinates, `P` and `.selfBnds`
//! sampled at every frame, and, where the input had normals, vertex normals `N` recomputed at
//! every frame (area-weighted, shared by the copies along a seam) on a uniform time sampling at the bake's fps; each rigid
//! body an `Xform` with an animated matrix. Frames go to the file as they come (nothing is held
//! but the offsets of what was written); `finish` writes the hierarchy and renames the file into
//! place.
//!
//! The layout follows the Alembic project's `Ogawa` and `AbcCoreOgawa` sources (Alembic 1.8):
//! - **Ogawa.** A 16-byte header (`Ogawa`, a byte that becomes 0xff once the file is complete,
//!   the format version 0x0001, the offset of the root group). A *data* block is a u64 size and
//!   its bytes; a *group* is a u64 count and that many u64 children: a group's offset, or a data
//!   block's with the top bit set (0 is the empty group, the top bit alone the empty data).
//! - **The archive** is the root group: [file version (i32 0), library version (i32), the top
//!   object, the archive's metadata, the time samplings, the indexed metadata].
//! - **An object** is a group: [its properties (a compound), its child objects…, the children's
//!   headers followed by two 128-bit hashes].
//! - **A compound property** is a group: [each property…, the properties' headers]. A header
//!   packs the property's kind, POD, extent, sample counts and metadata into a u32 and sizes.
//! - **A scalar property** holds one data block a sample; **an array property** two (the data,
//!   its dimensions, empty for a plain list). Each sample's data starts with its 16-byte key,
//!   MurmurHash3 x64-128 of its bytes, as the library computes it. A property whose samples are
//!   all the same (the faces) stores one and says so.
//!
//! Alembic's polygons wind clockwise: each face's corners are written in reverse, and the
//! readers reverse them back. The object and property hashes in the headers (which the library
//! computes with SpookyHash V2 and no reader checks) are MurmurHash3 of the same content here.

use std::collections::HashMap;
use std::io::{self, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::atomic::AtomicFile;
use crate::{check_frame, BodyTrack, CacheHeader, CacheWriter, ExportError, Placement, Sample};

/// The child entry of a data block (its offset with the top bit set); alone, the empty data.
const DATA_BIT: u64 = 1 << 63;
/// The library version the layout is that of (Alembic 1.8.12, as XXYYZZ).
const LIBRARY_VERSION: i32 = 10812;
const MESH_SCHEMA: &str = "schema=AbcGeom_PolyMesh_v1;schemaBaseType=AbcGeom_GeomBase_v1";
const XFORM_SCHEMA: &str = "schema=AbcGeom_Xform_v3";

/// Plain old data types, numbered as Alembic numbers them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Pod {
    Bool = 0,
    U8 = 1,
    U32 = 5,
    I32 = 6,
    F32 = 10,
    F64 = 11,
}

fn key(bytes: &[u8]) -> [u8; 16] {
    let h = murmur3::murmur3_x64_128(&mut io::Cursor::new(bytes), 0)
        .expect("hashing bytes in memory cannot fail");
    h.to_le_bytes()
}

/// The Ogawa stream: data appended as it comes, groups once their children are known.
struct Ogawa {
    file: AtomicFile,
    /// Bytes written so far (the next block's offset).
    end: u64,
}

impl Ogawa {
    /// Leaves `n` bytes unwritten (a hole in a sparse file): a test of offsets past 4 GiB
    /// without writing gigabytes.
    #[cfg(test)]
    fn skip(&mut self, n: u64) -> Result<(), ExportError> {
        self.file
            .fill(|w| w.seek(SeekFrom::Current(n as i64)).map(|_| ()))?;
        self.end += n;
        Ok(())
    }

    /// A data block of `parts` one after the other; its child entry.
    fn data(&mut self, parts: &[&[u8]]) -> Result<u64, ExportError> {
        let size: u64 = parts.iter().map(|p| p.len() as u64).sum();
        if size == 0 {
            return Ok(DATA_BIT);
        }
        let at = self.end;
        self.file.write_all(&size.to_le_bytes())?;
        for p in parts {
            self.file.write_all(p)?;
        }
        self.end += 8 + size;
        Ok(at | DATA_BIT)
    }

    /// A group of `children` (child entries); its own entry (0 when empty).
    fn group(&mut self, children: &[u64]) -> Result<u64, ExportError> {
        if children.is_empty() {
            return Ok(0);
        }
        let at = self.end;
        let mut bytes = Vec::with_capacity(8 * (children.len() + 1));
        bytes.extend_from_slice(&(children.len() as u64).to_le_bytes());
        for c in children {
            bytes.extend_from_slice(&c.to_le_bytes());
        }
        self.file.write_all(&bytes)?;
        self.end += bytes.len() as u64;
        Ok(at)
    }
}

/// A scalar or array property being written: its header and the entries of its samples.
struct Property {
    name: String,
    array: bool,
    pod: Pod,
    extent: u8,
    metadata: String,
    time_sampling: u32,
    /// Child entries: a data block a sample (scalar), or the data and its dimensions (array).
    entries: Vec<u64>,
    /// Samples the property has (a constant one stores one of them).
    samples: u32,
    constant: bool,
    /// Whether every sample has as many points, and whether that is one ("scalar like").
    homogeneous: bool,
    scalar_like: bool,
    points: Option<usize>,
    /// The keys of the samples stored, for the property's hash.
    keys: Vec<u8>,
}

impl Property {
    fn new(name: &str, array: bool, pod: Pod, extent: u8, metadata: &str) -> Property {
        Property {
            name: name.into(),
            array,
            pod,
            extent,
            metadata: metadata.into(),
            time_sampling: 1,
            entries: Vec::new(),
            samples: 0,
            constant: false,
            homogeneous: true,
            scalar_like: true,
            points: None,
            keys: Vec::new(),
        }
    }

    /// Stores a sample's bytes.
    fn store(&mut self, ogawa: &mut Ogawa, bytes: &[u8]) -> Result<(), ExportError> {
        let k = key(bytes);
        self.entries.push(ogawa.data(&[&k, bytes])?);
        let pod_bytes = match self.pod {
            Pod::Bool | Pod::U8 => 1,
            Pod::U32 | Pod::I32 | Pod::F32 => 4,
            Pod::F64 => 8,
        };
        let points = bytes.len() / (pod_bytes * self.extent as usize);
        self.homogeneous &= self.points.is_none_or(|n| n == points);
        self.scalar_like &= points == 1;
        self.points = Some(points);
        if self.array {
            // A plain list's dimensions follow from its size: the empty data.
            self.entries.push(DATA_BIT);
        }
        self.keys.extend_from_slice(&k);
        self.samples += 1;
        Ok(())
    }

    /// A property with one sample, held for `samples` samples.
    fn constant(
        mut self,
        ogawa: &mut Ogawa,
        bytes: &[u8],
        samples: u32,
    ) -> Result<Property, ExportError> {
        self.store(ogawa, bytes)?;
        self.samples = samples.max(1);
        self.constant = true;
        Ok(self)
    }
}

enum Node {
    Leaf(Property),
    Compound {
        name: String,
        metadata: String,
        children: Vec<Node>,
    },
}

/// Metadata strings under 256 bytes go once into the archive's table and are named by index
/// (1 to 254; 0 is none, 255 written in place).
#[derive(Default)]
struct MetadataTable {
    index: HashMap<String, u32>,
    order: Vec<String>,
}

impl MetadataTable {
    fn index(&mut self, s: &str) -> u32 {
        if s.is_empty() {
            return 0;
        }
        if s.len() >= 256 {
            return 255;
        }
        if let Some(&i) = self.index.get(s) {
            return i + 1;
        }
        if self.order.len() >= 254 {
            return 255;
        }
        let i = self.order.len() as u32;
        self.index.insert(s.to_string(), i);
        self.order.push(s.to_string());
        i + 1
    }

    fn bytes(&self) -> Vec<u8> {
        let mut out = Vec::new();
        for s in &self.order {
            out.push(s.len() as u8);
            out.extend_from_slice(s.as_bytes());
        }
        out
    }
}

/// `value` in 1, 2 or 4 bytes (hint 0, 1, 2).
fn push_sized(out: &mut Vec<u8>, value: u32, hint: u32) {
    let bytes = value.to_le_bytes();
    out.extend_from_slice(&bytes[..[1, 2, 4][hint as usize]]);
}

/// A property's header, as `AbcCoreOgawa` packs it.
fn property_header(out: &mut Vec<u8>, node: &Node, table: &mut MetadataTable) {
    let (name, metadata) = match node {
        Node::Leaf(p) => (&p.name, &p.metadata),
        Node::Compound { name, metadata, .. } => (name, metadata),
    };
    let mut longest = metadata.len().max(name.len()) as u32;
    if let Node::Leaf(p) = node {
        longest = longest.max(p.samples).max(p.time_sampling);
    }
    let hint = match longest {
        0..=255 => 0,
        256..=65535 => 1,
        _ => 2,
    };
    let md_index = table.index(metadata);
    let mut info: u32 = (hint << 2) | ((md_index & 0xff) << 20);
    match node {
        Node::Leaf(p) => {
            info |= if p.array { 2 } else { 1 };
            // An array of one point a sample is "scalar like" (the library's low bit).
            info |= u32::from(p.scalar_like);
            info |= ((p.pod as u32) & 0xf) << 4;
            if p.time_sampling != 0 {
                info |= 0x100;
            }
            if p.constant {
                info |= 0x800;
            }
            if p.homogeneous {
                info |= 0x400;
            }
            info |= (p.extent as u32) << 12;
            push_sized(out, info, 2);
            push_sized(out, p.samples, hint);
            if p.time_sampling != 0 {
                push_sized(out, p.time_sampling, hint);
            }
        }
        Node::Compound { .. } => push_sized(out, info, 2),
    }
    push_sized(out, name.len() as u32, hint);
    out.extend_from_slice(name.as_bytes());
    if md_index == 255 {
        push_sized(out, metadata.len() as u32, hint);
        out.extend_from_slice(metadata.as_bytes());
    }
}

/// Writes a property's group (a compound's after its children's); its entry and hash.
fn write_node(
    ogawa: &mut Ogawa,
    node: &Node,
    table: &mut MetadataTable,
) -> Result<(u64, [u8; 16]), ExportError> {
    match node {
        Node::Leaf(p) => {
            let mut h = Vec::new();
            property_header(&mut h, node, table);
            h.extend_from_slice(&p.keys);
            Ok((ogawa.group(&p.entries)?, key(&h)))
        }
        Node::Compound { children, .. } => compound(ogawa, children, table),
    }
}

/// A compound property's group: its children's groups, then their headers.
fn compound(
    ogawa: &mut Ogawa,
    children: &[Node],
    table: &mut MetadataTable,
) -> Result<(u64, [u8; 16]), ExportError> {
    let mut entries = Vec::new();
    let mut hashes = Vec::new();
    let mut headers = Vec::new();
    for c in children {
        let (entry, hash) = write_node(ogawa, c, table)?;
        entries.push(entry);
        hashes.extend_from_slice(&hash);
        property_header(&mut headers, c, table);
    }
    if !headers.is_empty() {
        entries.push(ogawa.data(&[&headers])?);
    }
    Ok((ogawa.group(&entries)?, key(&hashes)))
}

struct Object {
    name: String,
    metadata: String,
    properties: Vec<Node>,
    children: Vec<Object>,
}

/// An object's group: its properties, its children, then their headers and the hashes.
fn write_object(
    ogawa: &mut Ogawa,
    object: &Object,
    table: &mut MetadataTable,
) -> Result<(u64, [u8; 16]), ExportError> {
    let (properties, properties_hash) = compound(ogawa, &object.properties, table)?;
    let mut entries = vec![properties];
    let mut headers = Vec::new();
    let mut child_hashes = Vec::new();
    for c in &object.children {
        let (entry, hash) = write_object(ogawa, c, table)?;
        entries.push(entry);
        child_hashes.extend_from_slice(&hash);
        push_sized(&mut headers, c.name.len() as u32, 2);
        headers.extend_from_slice(c.name.as_bytes());
        let md = table.index(&c.metadata);
        push_sized(&mut headers, md, 0);
        if md == 255 {
            push_sized(&mut headers, c.metadata.len() as u32, 2);
            headers.extend_from_slice(c.metadata.as_bytes());
        }
    }
    let children_hash = if child_hashes.is_empty() {
        [0; 16]
    } else {
        key(&child_hashes)
    };
    headers.extend_from_slice(&properties_hash);
    headers.extend_from_slice(&children_hash);
    entries.push(ogawa.data(&[&headers])?);
    let hash = key(&[properties_hash, children_hash].concat());
    Ok((ogawa.group(&entries)?, hash))
}

/// A rotation `r` and translation `t` as Alembic's 4 × 4 matrix for row vectors (p' = p M):
/// the rows are the columns of `r`, then `t`.
fn row_matrix(r: &nalgebra::Matrix3<f64>, t: [f64; 3]) -> [f64; 16] {
    let mut m = IDENTITY;
    for i in 0..3 {
        for j in 0..3 {
            m[i * 4 + j] = r[(j, i)];
        }
        m[12 + i] = t[i];
    }
    m
}

fn f32_bytes(values: impl IntoIterator<Item = f32>) -> Vec<u8> {
    values.into_iter().flat_map(f32::to_le_bytes).collect()
}

fn f64_bytes(values: impl IntoIterator<Item = f64>) -> Vec<u8> {
    values.into_iter().flat_map(f64::to_le_bytes).collect()
}

fn u32_bytes(values: impl IntoIterator<Item = u32>) -> Vec<u8> {
    values.into_iter().flat_map(u32::to_le_bytes).collect()
}

/// Per-frame vertex normals `N`, where the input had normals: the property, the rest mesh's
/// faces and the weld map (copies along a seam share a normal).
type Normals = (Property, Vec<Vec<u32>>, Option<Vec<u32>>);

pub struct AbcWriter {
    ogawa: Ogawa,
    name: String,
    vertices: usize,
    placement: Placement,
    /// Seconds between samples, and the first sample's time.
    step: f64,
    start: f64,
    /// `.faceIndices`, `.faceCounts` and `uv`, written at the start; held as one sample.
    faces: Vec<Node>,
    points: Property,
    bounds: Property,
    normals: Option<Normals>,
    placed: Vec<[f32; 3]>,
    bytes: Vec<u8>,
}

impl AbcWriter {
    /// Starts the archive with the mesh's faces (corners reversed: Alembic winds clockwise) and,
    /// from an input OBJ with a texture coordinate at every corner, its `uv`.
    pub fn create(path: &Path, header: &CacheHeader) -> Result<Self, ExportError> {
        let faces = header.faces_for(path, "an Alembic archive")?;
        let mut ogawa = Ogawa {
            file: AtomicFile::create(path)?,
            end: 0,
        };
        // The header; its frozen byte and the root's offset are set by `finish`.
        ogawa.file.write_all(&[
            b'O', b'g', b'a', b'w', b'a', 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0,
        ])?;
        ogawa.end = 16;
        let corners = u32_bytes(faces.iter().flat_map(|f| f.iter().rev().copied()));
        let counts = u32_bytes(faces.iter().map(|f| f.len() as u32));
        let mut face_props = vec![
            Node::Leaf(
                Property::new(".faceIndices", true, Pod::I32, 1, "")
                    .constant(&mut ogawa, &corners, 0)?,
            ),
            Node::Leaf(
                Property::new(".faceCounts", true, Pod::I32, 1, "")
                    .constant(&mut ogawa, &counts, 0)?,
            ),
        ];
        // An OBJ's texture coordinates by its corners' own indices; a glTF's, one per vertex,
        // by the corners' vertex indices.
        let from_obj = header.obj.and_then(|l| {
            let corners = l
                .face_texcoords
                .iter()
                .map(|f| f.iter().rev().copied().collect::<Option<Vec<u32>>>())
                .collect::<Option<Vec<_>>>()?;
            let flat: Vec<u32> = corners.into_iter().flatten().collect();
            let fits = !flat.is_empty() && flat.iter().all(|&i| (i as usize) < l.texcoords.len());
            fits.then(|| (l.texcoords.clone(), flat))
        });
        let from_gltf = header.gltf.and_then(|g| g.uvs.as_ref()).and_then(|uvs| {
            let flat: Vec<u32> = faces.iter().flat_map(|f| f.iter().rev().copied()).collect();
            flat.iter()
                .all(|&i| (i as usize) < uvs.len())
                .then(|| (uvs.clone(), flat))
        });
        if let Some((values, indices)) = from_obj.or(from_gltf) {
            let md = "arrayExtent=1;geoScope=fvr;interpretation=vector;isGeomParam=true;podExtent=2;podName=float32_t";
            let vals = f32_bytes(values.iter().flat_map(|t| [t[0] as f32, t[1] as f32]));
            let vals =
                Property::new(".vals", true, Pod::F32, 2, md).constant(&mut ogawa, &vals, 0)?;
            let indices = Property::new(".indices", true, Pod::U32, 1, "").constant(
                &mut ogawa,
                &u32_bytes(indices),
                0,
            )?;
            face_props.push(Node::Compound {
                name: "uv".into(),
                metadata: md.into(),
                children: vec![Node::Leaf(vals), Node::Leaf(indices)],
            });
        }
        let had_normals = header.obj.is_some_and(|l| l.normals)
            || header
                .gltf
                .is_some_and(|g| g.parts.iter().any(|p| p.normals.is_some()));
        Ok(AbcWriter {
            ogawa,
            name: crate::usd::prim_name(header.name),
            vertices: header.vertices,
            placement: header.placement,
            step: header.step / header.fps,
            start: header.start / header.fps,
            faces: face_props,
            points: Property::new("P", true, Pod::F32, 3, "geoScope=vtx;interpretation=point"),
            bounds: Property::new(".selfBnds", false, Pod::F64, 6, "interpretation=box"),
            normals: had_normals.then(|| {
                (
                    Property::new(
                        "N",
                        true,
                        Pod::F32,
                        3,
                        "arrayExtent=1;geoScope=vtx;interpretation=normal;isGeomParam=true;podExtent=3;podName=float32_t",
                    ),
                    faces.to_vec(),
                    header.weld.map(|w| w.to_vec()),
                )
            }),
            placed: Vec::new(),
            bytes: Vec::new(),
        })
    }

    /// The archive's metadata: the application and the layout it follows.
    fn metadata() -> String {
        format!(
            "_ai_AlembicVersion=Alembic 1.8.12 layout, written by weft's own Ogawa writer;_ai_Application=weft {};_ai_Description=a cloth bake",
            env!("CARGO_PKG_VERSION")
        )
    }
}

/// A body's pose as Alembic's 4 × 4 matrix (row vectors: rotation rows, then translation).
fn matrix(t: [f32; 3], q: [f32; 4]) -> [f64; 16] {
    let q = nalgebra::UnitQuaternion::new_normalize(nalgebra::Quaternion::new(
        q[3] as f64,
        q[0] as f64,
        q[1] as f64,
        q[2] as f64,
    ));
    row_matrix(
        q.to_rotation_matrix().matrix(),
        [t[0] as f64, t[1] as f64, t[2] as f64],
    )
}

impl CacheWriter for AbcWriter {
    fn files(&self) -> Vec<PathBuf> {
        vec![self.ogawa.file.path().to_path_buf()]
    }

    /// Adds the positions and their bounds as the next sample.
    fn write_frame(&mut self, _: Sample, positions: &[[f32; 3]]) -> Result<(), ExportError> {
        check_frame(self.ogawa.file.path(), positions, self.vertices)?;
        let placed = self.placement.apply(positions, &mut self.placed);
        self.bytes.clear();
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for p in placed {
            for k in 0..3 {
                self.bytes.extend_from_slice(&p[k].to_le_bytes());
                lo[k] = lo[k].min(p[k] as f64);
                hi[k] = hi[k].max(p[k] as f64);
            }
        }
        self.points.store(&mut self.ogawa, &self.bytes)?;
        if let Some((n, faces, weld)) = &mut self.normals {
            let normals = crate::obj::welded_vertex_normals(placed, faces, weld.as_deref());
            n.store(&mut self.ogawa, &f32_bytes(normals.into_iter().flatten()))?;
        }
        self.bounds
            .store(&mut self.ogawa, &f64_bytes(lo.into_iter().chain(hi)))?;
        Ok(())
    }

    /// Writes the hierarchy (the mesh, then each body as an `Xform` with its placed track), the
    /// time samplings and the metadata, marks the archive complete and renames it into place.
    fn finish(self: Box<Self>, bodies: &[BodyTrack]) -> Result<(), ExportError> {
        let AbcWriter {
            mut ogawa,
            name,
            placement,
            step,
            start,
            faces,
            mut points,
            mut bounds,
            normals,
            ..
        } = *self;
        let samples = points.samples;
        let held = |node: Node| match node {
            Node::Leaf(mut p) => {
                p.samples = samples.max(1);
                Node::Leaf(p)
            }
            Node::Compound {
                name,
                metadata,
                children,
            } => Node::Compound {
                name,
                metadata,
                children: children
                    .into_iter()
                    .map(|c| match c {
                        Node::Leaf(mut p) => {
                            p.samples = samples.max(1);
                            Node::Leaf(p)
                        }
                        other => other,
                    })
                    .collect(),
            },
        };
        points.constant = samples <= 1;
        bounds.constant = samples <= 1;
        let mut geom = vec![Node::Leaf(bounds), Node::Leaf(points)];
        if let Some((mut n, _, _)) = normals {
            n.constant = samples <= 1;
            geom.push(Node::Leaf(n));
        }
        geom.extend(faces.into_iter().map(held));
        let mut top = vec![Object {
            name,
            metadata: format!("{MESH_SCHEMA};schemaObjTitle=AbcGeom_PolyMesh_v1:.geom"),
            properties: vec![Node::Compound {
                name: ".geom".into(),
                metadata: MESH_SCHEMA.into(),
                children: geom,
            }],
            children: Vec::new(),
        }];
        for b in bodies {
            let track = b.placed(&placement);
            let frames = track.translations.len() as u32;
            let mut vals = Property::new(".vals", false, Pod::F64, 16, "");
            for (t, q) in track.translations.iter().zip(&track.rotations) {
                vals.store(&mut ogawa, &f64_bytes(matrix(*t, *q)))?;
            }
            vals.constant = frames <= 1;
            let mut ops = Property::new(".ops", false, Pod::U8, 1, "");
            ops.time_sampling = 0;
            // A 4 × 4 matrix operation (type 3), no hint.
            let ops = ops.constant(&mut ogawa, &[3 << 4], frames)?;
            let inherits = Property::new(".inherits", false, Pod::Bool, 1, "").constant(
                &mut ogawa,
                &[1],
                frames,
            )?;
            let mut not_identity = Property::new("isNotConstantIdentity", false, Pod::Bool, 1, "");
            not_identity.time_sampling = 0;
            let not_identity = not_identity.constant(&mut ogawa, &[1], 1)?;
            let channels = Property::new(".animChans", true, Pod::U32, 1, "").constant(
                &mut ogawa,
                &u32_bytes(0..16),
                1,
            )?;
            top.push(Object {
                name: crate::usd::prim_name(&b.name),
                metadata: format!("{XFORM_SCHEMA};schemaObjTitle=AbcGeom_Xform_v3:.xform"),
                properties: vec![Node::Compound {
                    name: ".xform".into(),
                    metadata: XFORM_SCHEMA.into(),
                    children: [inherits, ops, vals, not_identity, channels]
                        .into_iter()
                        .map(Node::Leaf)
                        .collect(),
                }],
                children: Vec::new(),
            });
        }
        let mut table = MetadataTable::default();
        let version = ogawa.data(&[&0i32.to_le_bytes()])?;
        let library = ogawa.data(&[&LIBRARY_VERSION.to_le_bytes()])?;
        let root_object = Object {
            name: "ABC".into(),
            metadata: String::new(),
            properties: Vec::new(),
            children: top,
        };
        let (top_entry, _) = write_object(&mut ogawa, &root_object, &mut table)?;
        let metadata = ogawa.data(&[AbcWriter::metadata().as_bytes()])?;
        // Time sampling 0 is the identity (one sample at 0 s, 1 s a cycle); 1 is the bake's.
        let mut times = Vec::new();
        for (max, per_cycle, first) in [(1u32, 1.0f64, 0.0f64), (samples.max(1), step, start)] {
            times.extend_from_slice(&max.to_le_bytes());
            times.extend_from_slice(&per_cycle.to_le_bytes());
            times.extend_from_slice(&1u32.to_le_bytes());
            times.extend_from_slice(&first.to_le_bytes());
        }
        let times = ogawa.data(&[&times])?;
        let table = ogawa.data(&[&table.bytes()])?;
        let root = ogawa.group(&[version, library, top_entry, metadata, times, table])?;
        ogawa.file.commit_with(|f| {
            f.seek(SeekFrom::Start(8))?;
            f.write_all(&root.to_le_bytes())?;
            f.seek(SeekFrom::Start(5))?;
            f.write_all(&[0xff])
        })
    }
}

// ---------------------------------------------------------------------------------------------
// The reader.

/// A mesh read from an archive: its path in the hierarchy, faces (corners counter-clockwise,
/// as weft and OBJ wind them), and its points at each sample's time, placed by the `Xform`s
/// above it (world space).
#[derive(Clone, Debug, PartialEq)]
pub struct AbcMesh {
    pub path: String,
    pub faces: Vec<Vec<u32>>,
    pub times: Vec<f64>,
    pub samples: Vec<Vec<[f32; 3]>>,
}

/// A compound property as read: its children's entries and their headers.
type Compound = (Vec<u64>, Vec<Header>);

/// What a property header says.
#[derive(Clone, Debug)]
struct Header {
    name: String,
    kind: u32,
    pod: u32,
    extent: u32,
    samples: u32,
    first_changed: u32,
    last_changed: u32,
    time_sampling: u32,
    metadata: String,
}

/// Where an archive's bytes come from: a file read block by block (a cache of many gigabytes
/// is not read whole), or bytes in memory.
enum Source<'a> {
    File(std::cell::RefCell<std::fs::File>),
    Bytes(&'a [u8]),
}

/// Hierarchies deeper than this are refused (a group that contains itself would never end).
const MAX_DEPTH: usize = 256;

struct Archive<'a> {
    path: &'a Path,
    source: Source<'a>,
    len: u64,
    table: Vec<String>,
    times: Vec<(f64, Vec<f64>)>,
    /// Bytes of points decoded so far, and the most that may be (a constant mesh is repeated
    /// for each of its samples: a few bytes could claim terabytes).
    decoded: std::cell::Cell<u64>,
    budget: u64,
}

impl<'a> Archive<'a> {
    fn read_at(&self, at: u64, n: u64) -> Result<Vec<u8>, ExportError> {
        use std::io::Read;
        if at.checked_add(n).is_none_or(|end| end > self.len) {
            return Err(self.bad(format!(
                "{n} bytes at {at}, past the end ({} bytes)",
                self.len
            )));
        }
        match &self.source {
            Source::Bytes(b) => Ok(b[at as usize..(at + n) as usize].to_vec()),
            Source::File(file) => {
                let mut out = vec![0; n as usize];
                let mut f = file.borrow_mut();
                f.seek(SeekFrom::Start(at))
                    .and_then(|_| f.read_exact(&mut out))
                    .map_err(|e| ExportError::io(self.path, e))?;
                Ok(out)
            }
        }
    }

    fn bad(&self, what: impl Into<String>) -> ExportError {
        ExportError::format(
            self.path,
            format!("not a valid Alembic archive: {}", what.into()),
        )
    }

    fn u64_at(&self, at: u64) -> Result<u64, ExportError> {
        let b = self.read_at(at, 8)?;
        Ok(u64::from_le_bytes(b.try_into().expect("eight bytes")))
    }

    fn group(&self, entry: u64) -> Result<Vec<u64>, ExportError> {
        if entry == 0 {
            return Ok(Vec::new());
        }
        if entry & DATA_BIT != 0 {
            return Err(self.bad("data where a group should be"));
        }
        let n = self.u64_at(entry)?;
        if n > self.len / 8 {
            return Err(self.bad(format!("a group of {n} children")));
        }
        let b = self.read_at(entry + 8, 8 * n)?;
        Ok(b.chunks_exact(8)
            .map(|c| u64::from_le_bytes(c.try_into().expect("eight bytes")))
            .collect())
    }

    fn data(&self, entry: u64) -> Result<Vec<u8>, ExportError> {
        if entry & DATA_BIT == 0 {
            return Err(self.bad("a group where data should be"));
        }
        let at = entry & !DATA_BIT;
        if at == 0 {
            return Ok(Vec::new());
        }
        let n = self.u64_at(at)?;
        self.read_at(at + 8, n)
    }

    fn metadata(
        &self,
        index: u32,
        bytes: &[u8],
        at: &mut usize,
        hint: u32,
    ) -> Result<String, ExportError> {
        Ok(match index {
            0 => String::new(),
            255 => {
                let n = self.sized(bytes, at, hint)? as usize;
                self.text(bytes, at, n)?
            }
            i => self
                .table
                .get(i as usize - 1)
                .cloned()
                .ok_or_else(|| self.bad(format!("metadata index {i} past the table")))?,
        })
    }

    fn sized(&self, bytes: &[u8], at: &mut usize, hint: u32) -> Result<u32, ExportError> {
        let n = [1, 2, 4][hint.min(2) as usize];
        let b = bytes
            .get(*at..*at + n)
            .ok_or_else(|| self.bad("a header cut short"))?;
        *at += n;
        let mut v = [0u8; 4];
        v[..n].copy_from_slice(b);
        Ok(u32::from_le_bytes(v))
    }

    fn text(&self, bytes: &[u8], at: &mut usize, n: usize) -> Result<String, ExportError> {
        let b = bytes
            .get(*at..*at + n)
            .ok_or_else(|| self.bad("a name cut short"))?;
        *at += n;
        Ok(String::from_utf8_lossy(b).into_owned())
    }

    /// The headers of a compound's properties.
    fn property_headers(&self, compound: &[u64]) -> Result<Vec<Header>, ExportError> {
        let Some(&last) = compound.last() else {
            return Ok(Vec::new());
        };
        let bytes = self.data(last)?;
        let bytes = &bytes[..];
        let mut at = 0;
        let mut out = Vec::new();
        while at < bytes.len() {
            let info = self.sized(bytes, &mut at, 2)?;
            let kind = info & 3;
            let hint = (info >> 2) & 3;
            let md_index = (info >> 20) & 0xff;
            let mut h = Header {
                name: String::new(),
                kind,
                pod: (info >> 4) & 0xf,
                extent: (info >> 12) & 0xff,
                samples: 0,
                first_changed: 0,
                last_changed: 0,
                time_sampling: 0,
                metadata: String::new(),
            };
            if kind != 0 {
                h.samples = self.sized(bytes, &mut at, hint)?;
                h.first_changed = 1;
                h.last_changed = h.samples.saturating_sub(1);
                if info & 0x200 != 0 {
                    h.first_changed = self.sized(bytes, &mut at, hint)?;
                    h.last_changed = self.sized(bytes, &mut at, hint)?;
                }
                if info & 0x800 != 0 {
                    h.first_changed = 0;
                    h.last_changed = 0;
                }
                if info & 0x100 != 0 {
                    h.time_sampling = self.sized(bytes, &mut at, hint)?;
                }
            }
            let n = self.sized(bytes, &mut at, hint)? as usize;
            h.name = self.text(bytes, &mut at, n)?;
            h.metadata = self.metadata(md_index, bytes, &mut at, hint)?;
            out.push(h);
        }
        Ok(out)
    }

    /// Sample `i` of an array property: its bytes after the key.
    fn array_sample(&self, group: &[u64], h: &Header, i: u32) -> Result<Vec<u8>, ExportError> {
        self.sample(group, h, i, 2)
    }

    /// Sample `i` of a property whose samples take `per` entries each (2 for an array: the
    /// data and its dimensions; 1 for a scalar).
    fn sample(
        &self,
        group: &[u64],
        h: &Header,
        i: u32,
        per: usize,
    ) -> Result<Vec<u8>, ExportError> {
        // Samples before the first change are the first; after the last change, the last.
        let stored = if i < h.first_changed || h.last_changed == 0 {
            0
        } else {
            (i.min(h.last_changed) as usize).saturating_sub(h.first_changed as usize) + 1
        };
        let entry = group
            .get(per.saturating_mul(stored))
            .ok_or_else(|| self.bad(format!("`{}` has no sample {i}", h.name)))?;
        let mut d = self.data(*entry)?;
        d.drain(..d.len().min(16));
        Ok(d)
    }

    fn meshes(
        &self,
        object: u64,
        path: &str,
        depth: usize,
        parents: &mut Vec<Xform>,
        out: &mut Vec<AbcMesh>,
    ) -> Result<(), ExportError> {
        if depth > MAX_DEPTH {
            return Err(self.bad(format!("a hierarchy deeper than {MAX_DEPTH} objects")));
        }
        let children = self.group(object)?;
        let Some((&last, rest)) = children.split_last() else {
            return Ok(());
        };
        let headers = self.data(last)?;
        let headers = &headers[..];
        let mut at = 0;
        let mut index = 1;
        while at + 32 < headers.len() && index < rest.len() {
            let n = self.sized(headers, &mut at, 2)? as usize;
            let name = self.text(headers, &mut at, n)?;
            let md = self.sized(headers, &mut at, 0)?;
            let metadata = self.metadata(md, headers, &mut at, 2)?;
            let child_path = format!("{path}/{name}");
            let child = rest[index];
            let xform = metadata.contains("schema=AbcGeom_Xform_v3");
            if xform {
                parents.push(self.xform(child, &child_path)?);
            }
            if metadata.contains("schema=AbcGeom_PolyMesh_v1") {
                let mut mesh = self.mesh(child, &child_path)?;
                place(&mut mesh, parents);
                out.push(mesh);
            }
            self.meshes(child, &child_path, depth + 1, parents, out)?;
            if xform {
                parents.pop();
            }
            index += 1;
        }
        Ok(())
    }

    /// An object's schema compound (`.geom`, `.xform`): its property group entries and their
    /// headers; `None` when the object has none of that name.
    fn schema(&self, object: u64, name: &str) -> Result<Option<Compound>, ExportError> {
        let children = self.group(object)?;
        let first = children
            .first()
            .ok_or_else(|| self.bad("an empty object"))?;
        let top = self.group(*first)?;
        let Some(at) = self
            .property_headers(&top)?
            .iter()
            .position(|h| h.name == name)
        else {
            return Ok(None);
        };
        let group = self.group(top[at])?;
        let headers = self.property_headers(&group)?;
        Ok(Some((group, headers)))
    }

    /// An `Xform`'s matrices at its samples' times, and whether it inherits its parent's.
    fn xform(&self, object: u64, path: &str) -> Result<Xform, ExportError> {
        let identity = Xform {
            inherits: true,
            samples: Vec::new(),
        };
        let Some((group, headers)) = self.schema(object, ".xform")? else {
            return Ok(identity);
        };
        let find = |name: &str| headers.iter().position(|h| h.name == name && h.kind == 1);
        let inherits = match find(".inherits") {
            Some(i) => {
                self.sample(&self.group(group[i])?, &headers[i], 0, 1)?
                    .first()
                    != Some(&0)
            }
            None => true,
        };
        let (Some(ops_at), Some(vals_at)) = (find(".ops"), find(".vals")) else {
            // No values: the constant identity.
            return Ok(Xform {
                inherits,
                ..identity
            });
        };
        let ops = self.sample(&self.group(group[ops_at])?, &headers[ops_at], 0, 1)?;
        let vh = &headers[vals_at];
        if vh.pod != Pod::F64 as u32 {
            return Err(self.bad(format!("{path}: `.vals` of another type than float64")));
        }
        let vals_group = self.group(group[vals_at])?;
        let (per_cycle, stored) = self.time_sampling(vh.time_sampling, path)?;
        let mut samples = Vec::new();
        for i in 0..vh.samples.max(1) {
            let b = self.sample(&vals_group, vh, i, 1)?;
            self.decoded.set(self.decoded.get() + b.len() as u64 + 16);
            if self.decoded.get() > self.budget {
                return Err(self.bad(format!(
                    "{path}: {} transform samples, more than the file can hold",
                    vh.samples
                )));
            }
            let channels: Vec<f64> = b
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().expect("eight bytes")))
                .collect();
            let m = xform_matrix(&ops, &channels).ok_or_else(|| {
                self.bad(format!(
                    "{path}: operations that need more channels than `.vals` has"
                ))
            })?;
            samples.push((sample_time(per_cycle, &stored, i as usize), m));
        }
        Ok(Xform { inherits, samples })
    }

    fn time_sampling(&self, index: u32, path: &str) -> Result<(f64, Vec<f64>), ExportError> {
        self.times
            .get(index as usize)
            .cloned()
            .ok_or_else(|| self.bad(format!("{path}: time sampling {index} missing")))
    }

    fn mesh(&self, object: u64, path: &str) -> Result<AbcMesh, ExportError> {
        let (geom, headers) = self
            .schema(object, ".geom")?
            .ok_or_else(|| self.bad(format!("{path} has no .geom")))?;
        let find = |name: &str, pod: u32| -> Result<(Vec<u64>, &Header), ExportError> {
            let i = headers
                .iter()
                .position(|h| h.name == name && h.kind >= 2 && h.pod == pod)
                .ok_or_else(|| self.bad(format!("{path} has no `{name}` array")))?;
            Ok((self.group(geom[i])?, &headers[i]))
        };
        let (counts_group, counts_header) = find(".faceCounts", Pod::I32 as u32)?;
        let (indices_group, indices_header) = find(".faceIndices", Pod::I32 as u32)?;
        let (p_group, p_header) = find("P", Pod::F32 as u32)?;
        if p_header.extent != 3 {
            return Err(self.bad(format!("{path}: `P` of {} components", p_header.extent)));
        }
        let ints = |b: &[u8]| -> Vec<u32> {
            b.chunks_exact(4)
                .map(|c| u32::from_le_bytes(c.try_into().expect("four bytes")))
                .collect()
        };
        let counts = ints(&self.array_sample(&counts_group, counts_header, 0)?);
        let indices = ints(&self.array_sample(&indices_group, indices_header, 0)?);
        let mut faces = Vec::with_capacity(counts.len());
        let mut at = 0usize;
        for c in counts {
            let end = at
                .checked_add(c as usize)
                .filter(|&e| e <= indices.len())
                .ok_or_else(|| self.bad(format!("{path}: face counts past its indices")))?;
            faces.push(indices[at..end].iter().rev().copied().collect());
            at = end;
        }
        let mut samples = Vec::new();
        for i in 0..p_header.samples {
            let b = self.array_sample(&p_group, p_header, i)?;
            self.decoded.set(self.decoded.get() + b.len() as u64);
            if self.decoded.get() > self.budget {
                return Err(self.bad(format!(
                    "{path}: {} samples of `P` decode to more than {} MB",
                    p_header.samples,
                    self.budget >> 20
                )));
            }
            samples.push(
                b.chunks_exact(12)
                    .map(|c| {
                        let f = |k: usize| {
                            f32::from_le_bytes(c[k..k + 4].try_into().expect("four bytes"))
                        };
                        [f(0), f(4), f(8)]
                    })
                    .collect(),
            );
        }
        let (per_cycle, stored) = self.time_sampling(p_header.time_sampling, path)?;
        let times = (0..p_header.samples as usize)
            .map(|i| sample_time(per_cycle, &stored, i))
            .collect();
        Ok(AbcMesh {
            path: path.to_string(),
            faces,
            times,
            samples,
        })
    }
}

/// An `Xform`'s matrices (row vectors, as Alembic's: p' = p M) at its samples' times.
struct Xform {
    inherits: bool,
    samples: Vec<(f64, [f64; 16])>,
}

impl Xform {
    /// The matrix at time `t`: the sample nearest it (none: the identity).
    fn at(&self, t: f64) -> Option<[f64; 16]> {
        self.samples
            .iter()
            .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
            .map(|s| s.1)
    }
}

/// The time of sample `i` of a sampling with `stored` times a cycle of `per_cycle` s (uniform:
/// one stored time; cyclic: several; acyclic: all of them, the cycle unused).
fn sample_time(per_cycle: f64, stored: &[f64], i: usize) -> f64 {
    let n = stored.len().max(1);
    stored.get(i % n).copied().unwrap_or(0.0) + (i / n) as f64 * per_cycle
}

/// `a b` for 4 × 4 row-major matrices.
fn multiply(a: &[f64; 16], b: &[f64; 16]) -> [f64; 16] {
    let mut m = [0.0; 16];
    for r in 0..4 {
        for c in 0..4 {
            m[r * 4 + c] = (0..4).map(|k| a[r * 4 + k] * b[k * 4 + c]).sum();
        }
    }
    m
}

const IDENTITY: [f64; 16] = [
    1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1.,
];

/// An Alembic transform stack as one matrix: each operation (its type in the high nibble of
/// its byte) takes its channels in turn, and the stack is m = op_n … op_1 (row vectors, so the
/// last operation listed acts first); rotations in degrees. `None` when the channels run out.
fn xform_matrix(ops: &[u8], channels: &[f64]) -> Option<[f64; 16]> {
    let mut m = IDENTITY;
    let mut at = 0;
    for &op in ops {
        let (kind, n) = match op >> 4 {
            k @ (0 | 1) => (k, 3),
            2 => (2, 4),
            3 => (3, 16),
            k @ 4..=6 => (k, 1),
            _ => return None,
        };
        let c = channels.get(at..at + n)?;
        at += n;
        let rotation = |axis: [f64; 3], degrees: f64| {
            let Some(axis) = nalgebra::Unit::try_new(nalgebra::Vector3::from(axis), 1e-12) else {
                return IDENTITY;
            };
            let r = nalgebra::Rotation3::from_axis_angle(&axis, degrees.to_radians());
            row_matrix(r.matrix(), [0.0; 3])
        };
        let op_matrix = match kind {
            0 => [
                c[0], 0., 0., 0., 0., c[1], 0., 0., 0., 0., c[2], 0., 0., 0., 0., 1.,
            ],
            1 => [
                1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0., c[0], c[1], c[2], 1.,
            ],
            2 => rotation([c[0], c[1], c[2]], c[3]),
            3 => c.try_into().ok()?,
            4 => rotation([1., 0., 0.], c[0]),
            5 => rotation([0., 1., 0.], c[0]),
            _ => rotation([0., 0., 1.], c[0]),
        };
        m = multiply(&op_matrix, &m);
    }
    Some(m)
}

/// Puts a mesh's points where its `Xform`s place them (the innermost first, up to one that
/// does not inherit); points under identity transforms are left exactly as stored.
fn place(mesh: &mut AbcMesh, parents: &[Xform]) {
    for (t, points) in mesh.times.iter().zip(&mut mesh.samples) {
        let mut m = IDENTITY;
        for x in parents.iter().rev() {
            if let Some(local) = x.at(*t) {
                m = multiply(&m, &local);
            }
            if !x.inherits {
                break;
            }
        }
        if m == IDENTITY {
            continue;
        }
        for p in points.iter_mut() {
            let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
            *p = [0, 1, 2].map(|c| (x * m[c] + y * m[4 + c] + z * m[8 + c] + m[12 + c]) as f32);
        }
    }
}

/// Every `PolyMesh` in an Alembic archive (Ogawa), with its faces and sampled points. A file
/// that is not Ogawa, or not complete, or breaks the layout is an error naming it.
pub fn read_meshes(path: &Path) -> Result<Vec<AbcMesh>, ExportError> {
    use std::io::Read;
    let mut file = std::fs::File::open(path).map_err(|e| ExportError::io(path, e))?;
    let len = file.metadata().map_err(|e| ExportError::io(path, e))?.len();
    let mut head = [0u8; 16];
    let head = match file.read_exact(&mut head) {
        Ok(()) => &head[..],
        Err(_) => &[][..],
    };
    check_head(path, head)?;
    archive_meshes(Archive::new(
        path,
        Source::File(std::cell::RefCell::new(file)),
        len,
    ))
}

/// [`read_meshes`] on an archive's bytes (`path` names it in errors).
pub fn parse_meshes(path: &Path, bytes: &[u8]) -> Result<Vec<AbcMesh>, ExportError> {
    check_head(path, &bytes[..bytes.len().min(16)])?;
    archive_meshes(Archive::new(path, Source::Bytes(bytes), bytes.len() as u64))
}

fn check_head(path: &Path, head: &[u8]) -> Result<(), ExportError> {
    if head.len() < 16 || &head[..5] != b"Ogawa" {
        return Err(ExportError::format(
            path,
            "not an Alembic archive in the Ogawa layout (HDF5 archives are not read)",
        ));
    }
    if head[5] != 0xff {
        return Err(ExportError::format(
            path,
            "an Alembic archive that was never completed (its writer stopped)",
        ));
    }
    Ok(())
}

impl<'a> Archive<'a> {
    fn new(path: &'a Path, source: Source<'a>, len: u64) -> Self {
        Archive {
            path,
            source,
            len,
            table: Vec::new(),
            times: Vec::new(),
            decoded: std::cell::Cell::new(0),
            budget: len.saturating_mul(64).saturating_add(256 << 20),
        }
    }
}

fn archive_meshes(mut archive: Archive) -> Result<Vec<AbcMesh>, ExportError> {
    let root = archive.group(archive.u64_at(8)?)?;
    if root.len() < 6 {
        return Err(archive.bad(format!("a root of {} children", root.len())));
    }
    let table = archive.data(root[5])?;
    let table = &table[..];
    let mut at = 0;
    while at < table.len() {
        let n = table[at] as usize;
        let s = archive.text(table, &mut { at + 1 }, n)?;
        archive.table.push(s);
        at += 1 + n;
    }
    let times = archive.data(root[4])?;
    let times = &times[..];
    let mut at = 0;
    while at + 16 <= times.len() {
        let _max = archive.sized(times, &mut at, 2)?;
        let f64_at = |at: &mut usize| -> Result<f64, ExportError> {
            let b = times
                .get(*at..*at + 8)
                .ok_or_else(|| archive.bad("time samplings cut short"))?;
            *at += 8;
            Ok(f64::from_le_bytes(b.try_into().expect("eight bytes")))
        };
        let per_cycle = f64_at(&mut at)?;
        let n = archive.sized(times, &mut at, 2)?;
        let stored = (0..n)
            .map(|_| f64_at(&mut at))
            .collect::<Result<Vec<_>, _>>()?;
        archive.times.push((per_cycle, stored));
    }
    let mut out = Vec::new();
    archive.meshes(root[2], "", 0, &mut Vec::new(), &mut out)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cache::tests::sample;
    use crate::Up;

    #[test]
    fn sample_keys_are_the_librarys_murmur3() {
        // A 4-point `P` sample written by the Alembic library (alembic3d 1.8.12), its key as
        // the file holds it.
        let p: Vec<f32> = vec![0., 0., 0., 1., 0., 0., 1., 0., 1., 0., 0., 1.];
        let bytes = f32_bytes(p);
        assert_eq!(
            key(&bytes),
            [
                0xe5, 0xf9, 0xe7, 0x31, 0xf9, 0x33, 0xc3, 0x10, 0x2e, 0x6d, 0x86, 0x01, 0x67, 0x34,
                0x97, 0x87
            ]
        );
    }

    /// A quad and a triangle; frame `k` lifted by k cm.
    fn frame(k: usize) -> Vec<[f32; 3]> {
        let y = k as f32 * 0.01;
        vec![
            [0.0, y, 0.0],
            [1.0, y, 0.0],
            [1.0, y, 1.0],
            [0.0, y, 1.0],
            [2.0, y, 0.5],
        ]
    }

    fn header<'a>(faces: &'a [Vec<u32>]) -> CacheHeader<'a> {
        CacheHeader {
            faces: Some(faces),
            samples: 3,
            start: 2.0,
            ..CacheHeader::new("sheet", 5, 25.0)
        }
    }

    #[test]
    fn an_archive_reads_back_its_faces_points_and_times() {
        let faces = vec![vec![0, 1, 2, 3], vec![1, 4, 2]];
        let dir = tempfile::tempdir().unwrap();
        for (up, scale) in [(Up::Y, 1.0), (Up::Z, 100.0)] {
            let path = dir.path().join(format!("sheet-{scale}.abc"));
            let mut h = header(&faces);
            h.placement = Placement { up, scale };
            let mut w = AbcWriter::create(&path, &h).unwrap();
            for k in 0..3 {
                w.write_frame(sample(k + 2), &frame(k)).unwrap();
            }
            assert!(!path.exists(), "nothing under the final name before finish");
            Box::new(w).finish(&[]).unwrap();
            let meshes = read_meshes(&path).unwrap();
            assert_eq!(meshes.len(), 1);
            let m = &meshes[0];
            assert_eq!(m.path, "/sheet");
            assert_eq!(
                m.faces, faces,
                "corners back in weft's (counter-clockwise) order"
            );
            // The first sample at frame 2 of 25 fps, then one a frame.
            assert_eq!(m.times, vec![0.08, 0.12, 0.16]);
            let mut placed = Vec::new();
            for k in 0..3 {
                let want = h.placement.apply(&frame(k), &mut placed).to_vec();
                assert_eq!(m.samples[k], want, "sample {k}, up {up:?}");
            }
        }
    }

    #[test]
    fn one_frame_is_a_constant_mesh_and_an_unfinished_or_foreign_file_is_refused() {
        let faces = vec![vec![0, 1, 2, 3], vec![1, 4, 2]];
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sheet.abc");
        let mut w = AbcWriter::create(&path, &header(&faces)).unwrap();
        w.write_frame(sample(0), &frame(0)).unwrap();
        Box::new(w).finish(&[]).unwrap();
        assert_eq!(read_meshes(&path).unwrap()[0].samples, vec![frame(0)]);

        let mut bytes = std::fs::read(&path).unwrap();
        bytes[5] = 0;
        std::fs::write(&path, &bytes).unwrap();
        let e = read_meshes(&path).unwrap_err().to_string();
        assert!(
            e.contains("sheet.abc") && e.contains("never completed"),
            "{e}"
        );
        std::fs::write(&path, b"\x89HDF\r\n\x1a\n and more").unwrap();
        let e = read_meshes(&path).unwrap_err().to_string();
        assert!(e.contains("sheet.abc") && e.contains("Ogawa"), "{e}");
        // Cut short: the root's offset points past the end.
        bytes[5] = 0xff;
        bytes.truncate(bytes.len() / 2);
        std::fs::write(&path, &bytes).unwrap();
        let e = read_meshes(&path).unwrap_err().to_string();
        assert!(e.contains("sheet.abc") && e.contains("past the end"), "{e}");
    }

    /// Offsets are u64 everywhere: samples written past 4 GiB (after a hole of 5 GiB in a
    /// sparse file) read back.
    #[test]
    fn samples_past_four_gigabytes_read_back() {
        let faces = vec![vec![0, 1, 2, 3], vec![1, 4, 2]];
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sheet.abc");
        let mut w = AbcWriter::create(&path, &header(&faces)).unwrap();
        w.write_frame(sample(2), &frame(0)).unwrap();
        w.ogawa.skip(5 << 30).unwrap();
        w.write_frame(sample(3), &frame(1)).unwrap();
        w.write_frame(sample(4), &frame(2)).unwrap();
        assert!(w.ogawa.end > 5 << 30);
        Box::new(w).finish(&[]).unwrap();
        let m = read_meshes(&path).unwrap().remove(0);
        assert_eq!(m.samples, vec![frame(0), frame(1), frame(2)]);
        assert_eq!(m.faces, faces);
    }

    /// An archive the Alembic library wrote (`tests/data/xforms.py`): a triangle under two
    /// nested `Xform`s of several operations, read in world space as the library composes
    /// them (its numbers, printed by the script).
    #[test]
    fn meshes_come_out_placed_by_their_xforms_as_the_library_places_them() {
        let bytes = include_bytes!("../tests/data/xforms.abc");
        let meshes = parse_meshes(Path::new("xforms.abc"), bytes).unwrap();
        assert_eq!(meshes.len(), 1);
        assert_eq!(meshes[0].path, "/outer/inner/m");
        let library = [
            [0.799038, 4.79904, 1.93934],
            [-0.933013, 3.06699, 3.35355],
            [1.22672, 4.22672, 4.30779],
        ];
        for (p, q) in meshes[0].samples[0].iter().zip(library) {
            for k in 0..3 {
                assert!(
                    (p[k] as f64 - q[k]).abs() < 1e-5,
                    "{p:?} against the library's {q:?}"
                );
            }
        }
    }
}
