//! Byte-level golden files, written by hand from the formats' specifications (not by weft's own
//! code), so that a writer and its reader cannot agree on a wrong layout and still pass: each
//! writer's bytes must equal the golden bytes exactly, and each reader must read the golden bytes.
//!
//! The values are exact in float32: 1.0 = 3F800000, 2.0 = 40000000, −1.0 = BF800000,
//! 0.5 = 3F000000, 0.25 = 3E800000, −2.5 = C0200000, 0.0 = 00000000, 4.0 = 40800000.

use weft_exporters::{mdd, pc2, CacheHeader, Format, Sample};

/// Frame `frame` at 2 fps (the MDD golden file's times are 0 and 0.5 s).
fn at(frame: usize) -> Sample {
    Sample {
        frame,
        time: frame as f32 * 0.5,
    }
}

/// Two frames of two vertices: (1, 2, −1), (0.5, 0.25, −2.5), then (2, 4, 0), (−1, 1, 0.5).
const FRAMES: [[[f32; 3]; 2]; 2] = [
    [[1.0, 2.0, -1.0], [0.5, 0.25, -2.5]],
    [[2.0, 4.0, 0.0], [-1.0, 1.0, 0.5]],
];

fn hex(words: &[&str]) -> Vec<u8> {
    words
        .iter()
        .flat_map(|w| {
            (0..w.len())
                .step_by(2)
                .map(|i| u8::from_str_radix(&w[i..i + 2], 16).unwrap())
                .collect::<Vec<_>>()
        })
        .collect()
}

/// PC2 (3ds Max's point cache 2): "POINTCACHE2\0", then little-endian i32 version 1, i32
/// points, f32 start frame, f32 sample rate, i32 samples, then the samples' floats.
fn pc2_golden() -> Vec<u8> {
    let mut bytes = b"POINTCACHE2\0".to_vec();
    bytes.extend(hex(&[
        "01000000", // version 1
        "02000000", // 2 points
        "00000000", // start frame 0.0
        "0000803F", // sample rate 1.0
        "02000000", // 2 samples
        // sample 0
        "0000803F", "00000040", "000080BF", "0000003F", "0000803E", "000020C0",
        // sample 1
        "00000040", "00008040", "00000000", "000080BF", "0000803F", "0000003F",
    ]));
    bytes
}

/// MDD (LightWave's Motion Designer): big-endian i32 frames, i32 points, an f32 time per
/// frame, then the frames' floats, big-endian.
fn mdd_golden() -> Vec<u8> {
    hex(&[
        "00000002", // 2 frames
        "00000002", // 2 points
        "00000000", // time 0.0 s
        "3F000000", // time 0.5 s
        "3F800000", "40000000", "BF800000", "3F000000", "3E800000", "C0200000", "40000000",
        "40800000", "00000000", "BF800000", "3F800000", "3F000000",
    ])
}

#[test]
fn the_pc2_writer_writes_the_golden_bytes_and_the_reader_reads_them() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("golden.pc2");
    let mut w = Format::Pc2
        .create(&path, &CacheHeader::new("golden", 2, 2.0))
        .unwrap();
    for (k, f) in FRAMES.iter().enumerate() {
        w.write_frame(at(k), f).unwrap();
    }
    w.finish(&[]).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), pc2_golden());
    let golden = dir.path().join("by_hand.pc2");
    std::fs::write(&golden, pc2_golden()).unwrap();
    let read = pc2::read(&golden).unwrap();
    assert_eq!(read.frames, FRAMES.map(|f| f.to_vec()).to_vec());
}

#[test]
fn the_mdd_writer_writes_the_golden_bytes_and_the_reader_reads_them() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("golden.mdd");
    let mut w = Format::Mdd
        .create(&path, &CacheHeader::new("golden", 2, 2.0))
        .unwrap();
    w.write_frame(at(0), &FRAMES[0]).unwrap();
    w.write_frame(at(1), &FRAMES[1]).unwrap();
    w.finish(&[]).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), mdd_golden());
    let golden = dir.path().join("by_hand.mdd");
    std::fs::write(&golden, mdd_golden()).unwrap();
    let read = mdd::read(&golden).unwrap();
    assert_eq!(read.times, vec![0.0, 0.5]);
    assert_eq!(read.frames, FRAMES.map(|f| f.to_vec()).to_vec());
}

/// Headers whose counts multiply past 64 bits (2³¹ − 1 vertices × 2³¹ − 1 frames × 12 bytes):
/// refused as not fitting the file, without an overflow (a panic in checked builds, a wrong
/// size in others) and without allocating for them.
#[test]
fn headers_whose_counts_overflow_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let mut pc2_bytes = b"POINTCACHE2\0".to_vec();
    pc2_bytes.extend(hex(&[
        "01000000", "FFFFFF7F", "00000000", "0000803F", "FFFFFF7F",
    ]));
    pc2_bytes.extend([0u8; 24]);
    let path = dir.path().join("huge.pc2");
    std::fs::write(&path, &pc2_bytes).unwrap();
    let err = pc2::read(&path).unwrap_err().to_string();
    assert!(err.contains("huge.pc2") && err.contains("bytes"), "{err}");
    let path = dir.path().join("huge.mdd");
    std::fs::write(
        &path,
        hex(&["7FFFFFFF", "7FFFFFFF", "00000000", "00000000"]),
    )
    .unwrap();
    let err = mdd::read(&path).unwrap_err().to_string();
    assert!(err.contains("huge.mdd") && err.contains("bytes"), "{err}");
}
