//! What each fuzz target does with one input: read it as a file of its format, for a cloth and
//! for a collider where that differs. Every input must end in a result or an error, never a
//! panic or a hang. Shared by the fuzz targets (`fuzz/fuzz_targets/`) and the corpus replay
//! that runs on stable (`tests/fuzz_corpus.rs`).

use std::path::Path;

/// The targets, each with its corpus folder `fuzz/corpus/NAME`.
pub const TARGETS: &[&str] = &["obj", "gltf", "pc2", "mdd", "mcc", "usd", "abc", "scene"];

/// Reads `data` as target `target`'s format; the result is dropped, only a panic matters.
pub fn run(target: &str, data: &[u8]) {
    // A name for errors; a glTF's external buffers resolve beside it (none exist there).
    let path = Path::new("fuzz-input/input");
    match target {
        "obj" => {
            if let Ok(text) = std::str::from_utf8(data) {
                use weft_importers::Role;
                let _ = weft_importers::obj::parse_as(path, text, Role::Cloth);
                let _ = weft_importers::obj::parse_as(path, text, Role::Collider);
            }
        }
        "gltf" => {
            let _ = weft_importers::gltf::parse(path, data);
        }
        "pc2" => {
            let _ = weft_exporters::pc2::parse(path, data);
        }
        "mdd" => {
            let _ = weft_exporters::mdd::parse(path, data);
        }
        "mcc" => {
            let _ = weft_exporters::mcc::parse_data(path, data, "cloth", 250);
        }
        "usd" => {
            if let Ok(text) = std::str::from_utf8(data) {
                let _ = weft_exporters::usd::parse_points(path, text);
            }
        }
        "abc" => {
            let _ = weft_exporters::abc::parse_meshes(path, data);
        }
        "scene" => {
            if let Ok(text) = std::str::from_utf8(data) {
                let _ = weft_bake::scene::Scene::parse(path, text);
            }
        }
        other => panic!("no fuzz target `{other}`"),
    }
}
