//! Maya geometry caches (nCache): an XML description (`NAME.xml`) and one data file for all
//! frames (`NAME.mcc`, or `NAME.mcx` past 2 GiB), which a Maya user attaches to their own mesh with
//! a geometry-cache node (Cache ▸ Geometry Cache ▸ Import Cache).
//!
//! The data file is an IFF: big-endian, chunks of `tag, size, data` padded to 4 bytes (`FOR4`,
//! `.mcc`) or with 8-byte sizes and tags and data padded to 8 (`FOR8`, `.mcx`). A `CACH` group
//! holds the version and the start and end times; then one `MYCH` group per frame holds its
//! `TIME`, and per channel its name (`CHNM`), point count (`SIZE`) and points (`FVCA`: three f32
//! each). Times are in Maya ticks, 6000 a second. The layout follows Autodesk's own reader
//! example (`cacheFileExample.py`, devkit), the only description of the format Autodesk gives.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::atomic::{patch_at, AtomicFile};
use crate::{
    check_frame, write_atomically, write_f32s, BodyTrack, CacheHeader, CacheWriter, ExportError,
    Placement, Sample,
};

/// Maya's time unit: 6000 ticks a second.
pub const TICKS_PER_SECOND: f64 = 6000.0;

/// Past this size Maya writes `.mcx` (64-bit chunks); so do we.
const MCC_LIMIT: u64 = 2 << 30;

/// Ticks per frame at `fps`, which must be a whole number for a regularly sampled cache.
pub fn ticks_per_frame(fps: f64) -> Option<i64> {
    let t = TICKS_PER_SECOND / fps;
    (fps > 0.0 && (t - t.round()).abs() < 1e-9 && t >= 1.0).then_some(t.round() as i64)
}

/// Chunk writer for one of the two widths.
struct Iff {
    wide: bool,
}

impl Iff {
    fn unit(&self) -> usize {
        if self.wide {
            8
        } else {
            4
        }
    }
    fn padded(&self, n: usize) -> usize {
        n.div_ceil(self.unit()) * self.unit()
    }
    fn tag(&self, out: &mut Vec<u8>, tag: &[u8; 4]) {
        out.extend_from_slice(tag);
        if self.wide {
            out.extend_from_slice(&[0; 4]);
        }
    }
    fn size(&self, out: &mut Vec<u8>, n: usize) {
        if self.wide {
            out.extend_from_slice(&(n as u64).to_be_bytes());
        } else {
            out.extend_from_slice(&(n as u32).to_be_bytes());
        }
    }
    /// A group header: `FOR4`/`FOR8`, the size of what follows (type included), the type.
    fn group(&self, out: &mut Vec<u8>, kind: &[u8; 4], content: usize) {
        out.extend_from_slice(if self.wide { b"FOR8" } else { b"FOR4" });
        if self.wide {
            out.extend_from_slice(&[0; 4]);
        }
        self.size(out, 4 + content);
        out.extend_from_slice(kind);
    }
    /// Bytes a chunk with `n` bytes of data takes.
    fn chunk_len(&self, n: usize) -> usize {
        2 * self.unit() + self.padded(n)
    }
    fn chunk(&self, out: &mut Vec<u8>, tag: &[u8; 4], data: &[u8]) {
        self.tag(out, tag);
        self.size(out, data.len());
        out.extend_from_slice(data);
        out.resize(out.len() + self.padded(data.len()) - data.len(), 0);
    }
    /// A time: a 4-byte int in `.mcc`, an 8-byte one in `.mcx`.
    fn time(&self, out: &mut Vec<u8>, tag: &[u8; 4], ticks: i64) {
        if self.wide {
            self.chunk(out, tag, &ticks.to_be_bytes());
        } else {
            self.chunk(out, tag, &(ticks as i32).to_be_bytes());
        }
    }
    fn time_len(&self) -> usize {
        self.chunk_len(self.unit())
    }
    fn header(&self, start: i64, end: i64) -> Vec<u8> {
        let content = self.chunk_len(4) + 2 * self.time_len();
        let mut out = Vec::new();
        self.group(&mut out, b"CACH", content);
        self.chunk(&mut out, b"VRSN", b"0.1\0");
        self.time(&mut out, b"STIM", start);
        self.time(&mut out, b"ETIM", end);
        out
    }
}

/// A Maya cache written frame by frame. Frame k is at tick `(start_frame + k) × 6000 / fps`.
pub struct MayaCacheWriter {
    xml: PathBuf,
    file: AtomicFile,
    iff: Iff,
    channel: String,
    /// The channel's name as `CHNM` holds it: NUL-terminated.
    channel_name: Vec<u8>,
    vertices: usize,
    ticks_per_frame: i64,
    start: i64,
    frames: usize,
    placement: Placement,
    placed: Vec<[f32; 3]>,
    /// The frame's chunk headers and points, built in place (no allocation per frame).
    chunk: Vec<u8>,
}

impl MayaCacheWriter {
    /// `xml` is the description's path; the data file goes beside it (`.mcc`, or `.mcx` when
    /// the header's samples would pass 2 GiB). The header's name is the channel Maya matches to
    /// a shape; its start, rounded, the first frame.
    pub fn create(xml: &Path, header: &CacheHeader) -> Result<Self, ExportError> {
        let fps = header.fps;
        let ticks = ticks_per_frame(fps).ok_or_else(|| {
            ExportError::format(
                xml,
                format!("{fps} fps is not a whole number of Maya ticks (6000/s) a frame: use 24, 25, 30, 48, 50 or 60"),
            )
        })?;
        let (vertices, expected_frames) = (header.vertices, header.samples);
        let wide = 12 * vertices as u128 * expected_frames as u128 > MCC_LIMIT as u128;
        let data = xml.with_extension(if wide { "mcx" } else { "mcc" });
        let iff = Iff { wide };
        let start = header.frame_range().0 * ticks;
        let mut file = AtomicFile::create(&data)?;
        file.write_all(&iff.header(start, start))?;
        Ok(MayaCacheWriter {
            xml: xml.to_path_buf(),
            file,
            iff,
            channel: header.name.to_string(),
            channel_name: [header.name.as_bytes(), b"\0"].concat(),
            vertices,
            ticks_per_frame: ticks,
            start,
            frames: 0,
            placement: header.placement,
            placed: Vec::new(),
            chunk: Vec::new(),
        })
    }

    /// The data file's path (`.mcc` or `.mcx`).
    pub fn data_path(&self) -> &Path {
        self.file.path()
    }

    fn end(&self) -> i64 {
        self.start + self.frames.saturating_sub(1) as i64 * self.ticks_per_frame
    }
}

impl CacheWriter for MayaCacheWriter {
    fn files(&self) -> Vec<PathBuf> {
        vec![self.xml.clone(), self.data_path().to_path_buf()]
    }

    fn write_frame(&mut self, _: Sample, positions: &[[f32; 3]]) -> Result<(), ExportError> {
        check_frame(self.file.path(), positions, self.vertices)?;
        let positions = self.placement.apply(positions, &mut self.placed);
        let iff = &self.iff;
        let name = &self.channel_name;
        let points = 12 * self.vertices;
        let content =
            iff.time_len() + iff.chunk_len(name.len()) + iff.chunk_len(4) + iff.chunk_len(points);
        let head = &mut self.chunk;
        head.clear();
        iff.group(head, b"MYCH", content);
        let tick = self.start + self.frames as i64 * self.ticks_per_frame;
        iff.time(head, b"TIME", tick);
        iff.chunk(head, b"CHNM", name);
        iff.chunk(head, b"SIZE", &(self.vertices as u32).to_be_bytes());
        iff.tag(head, b"FVCA");
        iff.size(head, points);
        write_f32s(head, positions, true).expect("a Vec takes every write");
        let pad = iff.padded(points) - points;
        head.extend_from_slice(&[0u8; 8][..pad]);
        self.file.write_all(head)?;
        self.frames += 1;
        Ok(())
    }

    /// Sets the end time in the header, renames the data file into place and writes the XML.
    fn finish(self: Box<Self>, _: &[BodyTrack]) -> Result<(), ExportError> {
        let end = self.end();
        let MayaCacheWriter {
            xml,
            file,
            iff,
            channel,
            ticks_per_frame,
            start,
            ..
        } = *self;
        file.commit_with(|f| patch_at(f, 0, &iff.header(start, end)))?;
        let format = if iff.wide { "mcx" } else { "mcc" };
        let channel = xml_escape(&channel);
        let text = format!(
            r#"<?xml version="1.0"?>
<Autodesk_Cache_File>
  <cacheType Type="OneFile" Format="{format}"/>
  <time Range="{start}-{end}"/>
  <cacheTimePerFrame TimePerFrame="{ticks_per_frame}"/>
  <cacheVersion Version="2.0"/>
  <extra>weft cloth cache; positions in the units of the bake (--scale 100 for Maya's centimetres)</extra>
  <Channels>
    <channel0 ChannelName="{channel}" ChannelType="FloatVectorArray" ChannelInterpretation="positions" SamplingType="Regular" SamplingRate="{ticks_per_frame}" StartTime="{start}" EndTime="{end}"/>
  </Channels>
</Autodesk_Cache_File>
"#
        );
        write_atomically(&xml, |w| w.write_all(text.as_bytes()))
    }
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A Maya cache read back: its positions channel.
#[derive(Clone, Debug, PartialEq)]
pub struct MayaCache {
    pub channel: String,
    pub vertices: usize,
    /// Ticks per frame (6000 / fps).
    pub ticks_per_frame: i64,
    /// Time of each frame, in ticks.
    pub ticks: Vec<i64>,
    pub frames: Vec<Vec<[f32; 3]>>,
}

/// The value of `attr` on the first `<tag ...>` element of a (Maya-written) XML description.
fn attribute(xml: &str, tag: &str, attr: &str) -> Option<String> {
    let at = xml.find(&format!("<{tag} "))?;
    let element = &xml[at..at + xml[at..].find('>')?];
    let key = format!(" {attr}=\"");
    let from = element.find(&key)? + key.len();
    let to = element[from..].find('"')? + from;
    Some(
        element[from..to]
            .replace("&quot;", "\"")
            .replace("&lt;", "<")
            .replace("&gt;", ">")
            .replace("&amp;", "&"),
    )
}

/// Reads a Maya cache from its XML description (OneFile caches, `.mcc` or `.mcx`, float or
/// double vector positions).
pub fn read(xml: &Path) -> Result<MayaCache, ExportError> {
    let fail = |m: String| ExportError::format(xml, m);
    let text = std::fs::read_to_string(xml).map_err(|e| ExportError::io(xml, e))?;
    if !text.contains("<Autodesk_Cache_File") {
        return Err(fail(
            "not a Maya cache description (no <Autodesk_Cache_File>)".into(),
        ));
    }
    let kind = attribute(&text, "cacheType", "Type").unwrap_or_default();
    if kind != "OneFile" {
        return Err(fail(format!(
            "cache type `{kind}`: weft reads OneFile caches (one data file for all frames)"
        )));
    }
    let format = attribute(&text, "cacheType", "Format").unwrap_or_else(|| "mcc".into());
    let ticks_per_frame: i64 = attribute(&text, "cacheTimePerFrame", "TimePerFrame")
        .and_then(|t| t.parse().ok())
        .ok_or_else(|| fail("no cacheTimePerFrame".into()))?;
    // The positions channel (else the first).
    let mut channel = None;
    for k in 0.. {
        let Some(name) = attribute(&text, &format!("channel{k}"), "ChannelName") else {
            break;
        };
        let interpretation =
            attribute(&text, &format!("channel{k}"), "ChannelInterpretation").unwrap_or_default();
        if channel.is_none() || interpretation == "positions" {
            let positions = interpretation == "positions";
            channel = Some(name);
            if positions {
                break;
            }
        }
    }
    let channel = channel.ok_or_else(|| fail("no channels".into()))?;
    let data_path = xml.with_extension(&format);
    let bytes = std::fs::read(&data_path).map_err(|e| ExportError::io(&data_path, e))?;
    parse_data(&data_path, &bytes, &channel, ticks_per_frame)
}

/// A Maya cache's data file (`.mcc` or `.mcx`) with its positions channel `channel`, as the
/// description names them (`data_path` names it in errors).
pub fn parse_data(
    data_path: &Path,
    bytes: &[u8],
    channel: &str,
    ticks_per_frame: i64,
) -> Result<MayaCache, ExportError> {
    let fail = |m: String| ExportError::format(data_path, m);
    let mut r = Reader {
        bytes,
        at: 0,
        wide: bytes.starts_with(b"FOR8"),
    };
    let truncated = || fail("truncated".into());
    let (kind, end) = r.group().ok_or_else(truncated)?;
    if &kind != b"CACH" {
        return Err(fail("does not start with a CACH header".into()));
    }
    r.at = end;
    let (mut ticks, mut frames, mut vertices) = (Vec::new(), Vec::new(), None);
    while r.at < bytes.len() {
        let (kind, end) = r.group().ok_or_else(truncated)?;
        if &kind != b"MYCH" {
            return Err(fail(format!(
                "a `{}` group where frames were expected",
                String::from_utf8_lossy(&kind)
            )));
        }
        let mut time = None;
        let mut name = String::new();
        while r.at < end {
            let (tag, data) = r.chunk().ok_or_else(truncated)?;
            match &tag {
                b"TIME" => time = Some(be_int(data)),
                b"CHNM" => {
                    name = String::from_utf8_lossy(data.split(|&b| b == 0).next().unwrap_or(&[]))
                        .into_owned()
                }
                b"FVCA" | b"DVCA" if name == channel => {
                    let width = if &tag == b"FVCA" { 4 } else { 8 };
                    let n = data.len() / (3 * width);
                    if *vertices.get_or_insert(n) != n {
                        return Err(fail(format!(
                            "frame {} has {n} points, the first had {}",
                            frames.len(),
                            vertices.unwrap()
                        )));
                    }
                    let value = |o: usize| -> f32 {
                        if width == 4 {
                            f32::from_be_bytes(data[o..o + 4].try_into().unwrap())
                        } else {
                            f64::from_be_bytes(data[o..o + 8].try_into().unwrap()) as f32
                        }
                    };
                    frames.push(
                        (0..n)
                            .map(|v| {
                                let o = v * 3 * width;
                                [value(o), value(o + width), value(o + 2 * width)]
                            })
                            .collect(),
                    );
                    ticks.push(time.ok_or_else(|| fail("a frame without TIME".into()))?);
                }
                _ => {}
            }
        }
        r.at = end;
    }
    Ok(MayaCache {
        channel: channel.to_string(),
        vertices: vertices.unwrap_or(0),
        ticks_per_frame,
        ticks,
        frames,
    })
}

fn be_int(data: &[u8]) -> i64 {
    match data.len() {
        4 => i32::from_be_bytes(data.try_into().unwrap()) as i64,
        8 => i64::from_be_bytes(data.try_into().unwrap()),
        _ => 0,
    }
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
    wide: bool,
}

impl Reader<'_> {
    fn unit(&self) -> usize {
        if self.wide {
            8
        } else {
            4
        }
    }
    fn take(&mut self, n: usize) -> Option<&[u8]> {
        let s = self.bytes.get(self.at..self.at.checked_add(n)?)?;
        self.at += n;
        Some(s)
    }
    fn tag(&mut self) -> Option<[u8; 4]> {
        let t: [u8; 4] = self.take(4)?.try_into().unwrap();
        if self.wide {
            self.take(4)?;
        }
        Some(t)
    }
    fn size(&mut self) -> Option<usize> {
        Some(if self.wide {
            u64::from_be_bytes(self.take(8)?.try_into().unwrap()) as usize
        } else {
            u32::from_be_bytes(self.take(4)?.try_into().unwrap()) as usize
        })
    }
    /// A group: returns its type and where it ends.
    fn group(&mut self) -> Option<([u8; 4], usize)> {
        let tag = self.tag()?;
        if &tag != b"FOR4" && &tag != b"FOR8" {
            return None;
        }
        let size = self.size()?;
        let end = self.at.checked_add(size)?;
        let kind: [u8; 4] = self.take(4)?.try_into().unwrap();
        (end <= self.bytes.len()).then_some((kind, end))
    }
    fn chunk(&mut self) -> Option<([u8; 4], &[u8])> {
        let tag = self.tag()?;
        let size = self.size()?;
        let start = self.at;
        let padded = size.checked_next_multiple_of(self.unit())?;
        self.take(padded.min(self.bytes.len().saturating_sub(start)))?;
        let data = self.bytes.get(start..start + size)?;
        Some((tag, data))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames(n: usize, v: usize) -> Vec<Vec<[f32; 3]>> {
        (0..n)
            .map(|f| {
                (0..v)
                    .map(|i| [i as f32 * 0.5, f as f32 * 0.25 - 1.0, 1e-3 * (i * f) as f32])
                    .collect()
            })
            .collect()
    }

    /// A Maya cache of `vertices` points named `channel` at `fps`, from frame `start`, with
    /// `samples` announced.
    fn writer(
        xml: &Path,
        channel: &str,
        vertices: usize,
        fps: f64,
        start: f64,
        samples: usize,
    ) -> Result<Box<MayaCacheWriter>, ExportError> {
        let header = CacheHeader {
            start,
            samples,
            ..CacheHeader::new(channel, vertices, fps)
        };
        MayaCacheWriter::create(xml, &header).map(Box::new)
    }

    fn round_trip(wide_threshold_frames: usize) {
        let dir = tempfile::tempdir().unwrap();
        let xml = dir.path().join("cloth.xml");
        let data = frames(5, 7);
        let mut w = writer(&xml, "clothShape", 7, 25.0, 1.0, wide_threshold_frames).unwrap();
        for f in &data {
            w.write_frame(crate::cache::tests::sample(0), f).unwrap();
        }
        let wide = w.data_path().extension().unwrap() == "mcx";
        w.finish(&[]).unwrap();
        let c = read(&xml).unwrap();
        assert_eq!(c.channel, "clothShape");
        assert_eq!(c.vertices, 7);
        assert_eq!(c.ticks_per_frame, 240);
        assert_eq!(c.ticks, vec![240, 480, 720, 960, 1200]);
        assert_eq!(c.frames, data);
        let text = std::fs::read_to_string(&xml).unwrap();
        assert!(text.contains(r#"<time Range="240-1200"/>"#), "{text}");
        assert!(text.contains(if wide {
            "Format=\"mcx\""
        } else {
            "Format=\"mcc\""
        }));
    }

    #[test]
    fn mcc_round_trips() {
        round_trip(5);
    }

    #[test]
    fn mcx_round_trips() {
        // Pretend the cache will be huge, to get the 64-bit layout.
        round_trip(usize::MAX / 64);
    }

    #[test]
    fn the_layout_is_autodesks() {
        // One frame of one point, byte for byte as Autodesk's reader example walks it.
        let dir = tempfile::tempdir().unwrap();
        let xml = dir.path().join("c.xml");
        let mut w = writer(&xml, "s", 1, 24.0, 0.0, 1).unwrap();
        w.write_frame(crate::cache::tests::sample(0), &[[1.0, 2.0, 3.0]])
            .unwrap();
        w.finish(&[]).unwrap();
        let b = std::fs::read(dir.path().join("c.mcc")).unwrap();
        let mut expect: Vec<u8> = Vec::new();
        expect.extend(b"FOR4");
        expect.extend(40u32.to_be_bytes());
        expect.extend(b"CACHVRSN");
        expect.extend(4u32.to_be_bytes());
        expect.extend(b"0.1\0STIM");
        expect.extend(4u32.to_be_bytes());
        expect.extend(0i32.to_be_bytes());
        expect.extend(b"ETIM");
        expect.extend(4u32.to_be_bytes());
        expect.extend(0i32.to_be_bytes());
        expect.extend(b"FOR4");
        expect.extend((4u32 + 12 + 12 + 12 + 8 + 12).to_be_bytes());
        expect.extend(b"MYCHTIME");
        expect.extend(4u32.to_be_bytes());
        expect.extend(0i32.to_be_bytes());
        expect.extend(b"CHNM");
        expect.extend(2u32.to_be_bytes());
        expect.extend(b"s\0\0\0SIZE");
        expect.extend(4u32.to_be_bytes());
        expect.extend(1u32.to_be_bytes());
        expect.extend(b"FVCA");
        expect.extend(12u32.to_be_bytes());
        for v in [1.0f32, 2.0, 3.0] {
            expect.extend(v.to_be_bytes());
        }
        assert_eq!(b, expect);
    }

    #[test]
    fn bad_input_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let xml = dir.path().join("c.xml");
        assert!(writer(&xml, "s", 1, 29.97, 0.0, 1)
            .err()
            .unwrap()
            .to_string()
            .contains("29.97 fps"));
        let mut w = writer(&xml, "s", 2, 24.0, 0.0, 3).unwrap();
        for f in frames(3, 2) {
            w.write_frame(crate::cache::tests::sample(0), &f).unwrap();
        }
        w.finish(&[]).unwrap();
        let mcc = dir.path().join("c.mcc");
        let bytes = std::fs::read(&mcc).unwrap();
        std::fs::write(&mcc, &bytes[..bytes.len() - 5]).unwrap();
        let e = read(&xml).unwrap_err().to_string();
        assert!(e.contains("c.mcc") && e.contains("truncated"), "{e}");
    }
}
