//! The fuzz corpus (`fuzz/corpus/TARGET/`), replayed on stable: every input the fuzzers keep,
//! and every crash they found (kept there as a regression input), must read to a result or an
//! error, never a panic, within a second. `cargo +nightly fuzz run TARGET` (in `fuzz/`) grows
//! the corpus; see `fuzz/Cargo.toml`.

#[path = "../fuzz/src/inputs.rs"]
mod inputs;

#[test]
fn every_corpus_input_reads_without_a_panic_or_a_hang() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus");
    for target in inputs::TARGETS {
        let dir = root.join(target);
        let mut count = 0;
        for entry in std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
            let path = entry.unwrap().path();
            let data = std::fs::read(&path).unwrap();
            let started = std::time::Instant::now();
            let outcome = std::panic::catch_unwind(|| inputs::run(target, &data));
            assert!(outcome.is_ok(), "{target}: {} panicked", path.display());
            let took = started.elapsed().as_secs_f64();
            assert!(took < 1.0, "{target}: {} took {took:.2} s", path.display());
            count += 1;
        }
        assert!(count > 0, "no corpus for {target}");
    }
}
