//! Expanding a scene into variants: `--vary KEY=V1,V2,…` lists, combined as their product or
//! zipped, each variant the scene file's own TOML with those keys set.
//!
//! A key is a dotted path into the scene file: `frames`, `solver.substeps`,
//! `cloth.preset`, `cloth.material.density`, `collider.tabletop.translation`. In a list of
//! tables (`[[cloth]]`, `[[collider]]`, `[[body]]`, `[[wind]]`) the next part picks one by its
//! `name` or its index from 0 (`collider.0.friction`), and may be left out where the list has
//! one table. Values are TOML (`0.2`, `true`, `[0.0, 0.9, 0.0]`, `"a b"`), and a bare word is a
//! string (`denim`); commas inside brackets or quotes do not split. Every variant is read back
//! as `weft bake` reads it, so an unknown key, a value of the wrong type, a value out of range
//! or an unknown preset is refused here, naming the `--vary` it came from.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use weft_bake::scene::{Scene, ShapeSpec};

use crate::{Manifest, Task, VERSION, WORK_SECONDS};

/// One `--vary`: a key and its values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Vary {
    pub key: String,
    pub values: Vec<toml::Value>,
}

/// How the lists combine.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Combine {
    /// Every combination (the first key varies slowest).
    #[default]
    Product,
    /// The k-th values of every list together (the lists must be as long).
    Zip,
}

impl std::str::FromStr for Vary {
    type Err = anyhow::Error;

    /// `KEY=V1,V2,…`.
    fn from_str(arg: &str) -> Result<Vary> {
        let Some((key, list)) = arg.split_once('=') else {
            bail!("--vary {arg}: expected KEY=V1,V2,… (for example cloth.preset=cotton,denim)");
        };
        let key = key.trim();
        if key.is_empty() || key.split('.').any(str::is_empty) {
            bail!("--vary {arg}: `{key}` is not a key (parts joined by dots: solver.substeps)");
        }
        let values: Vec<toml::Value> = split_list(list)
            .with_context(|| format!("--vary {arg}"))?
            .iter()
            .map(|v| parse_value(v))
            .collect();
        if values.is_empty() {
            bail!("--vary {arg}: no values");
        }
        Ok(Vary {
            key: key.to_string(),
            values,
        })
    }
}

/// Splits at commas outside brackets, braces and quotes.
fn split_list(list: &str) -> Result<Vec<String>> {
    let (mut items, mut item, mut depth, mut quote) = (Vec::new(), String::new(), 0i32, None);
    for c in list.chars() {
        match (c, quote) {
            ('"' | '\'', None) => quote = Some(c),
            (q, Some(open)) if q == open => quote = None,
            ('[' | '{', None) => depth += 1,
            (']' | '}', None) => depth -= 1,
            (',', None) if depth == 0 => {
                items.push(std::mem::take(&mut item));
                continue;
            }
            _ => {}
        }
        item.push(c);
    }
    if quote.is_some() || depth != 0 {
        bail!("unbalanced quotes or brackets in `{list}`");
    }
    items.push(item);
    let items: Vec<String> = items.into_iter().map(|s| s.trim().to_string()).collect();
    if let Some(k) = items.iter().position(String::is_empty) {
        bail!("value {} of `{list}` is empty", k + 1);
    }
    Ok(items)
}

/// A value as TOML, or a bare word as a string.
fn parse_value(text: &str) -> toml::Value {
    toml::from_str::<toml::Table>(&format!("v = {text}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(text.to_string()))
}

/// A value as a label shows it (strings without quotes).
pub fn show(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        v => v.to_string(),
    }
}

/// The lists of tables a scene file has, each table with a `name`.
const NAMED_LISTS: [&str; 4] = ["cloth", "collider", "body", "wind"];

/// Sets `key` to `value` in the scene document. A value given as an integer where the scene has
/// a float, or as anything where it has a string, takes the scene's type.
fn set(doc: &mut toml::Table, key: &str, value: &toml::Value) -> Result<()> {
    let parts: Vec<&str> = key.split('.').collect();
    let mut table = doc;
    let mut k = 0;
    while k + 1 < parts.len() {
        let part = parts[k];
        let entry = table
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        let is_list = matches!(entry, toml::Value::Array(list)
            if NAMED_LISTS.contains(&part) || list.iter().all(|v| v.is_table()));
        if !entry.is_table() && !is_list {
            bail!(
                "`{key}`: `{}` is {entry}, not a table",
                parts[..=k].join(".")
            );
        }
        table = match entry {
            toml::Value::Table(t) => {
                k += 1;
                t
            }
            toml::Value::Array(list) => {
                let names: Vec<String> = list
                    .iter()
                    .enumerate()
                    .map(|(i, t)| {
                        t.get("name")
                            .and_then(|n| n.as_str())
                            .map_or(i.to_string(), str::to_string)
                    })
                    .collect();
                let pick = parts[k + 1];
                let at = match pick.parse::<usize>() {
                    Ok(i) if i < list.len() => Some((i, 2)),
                    Ok(i) => bail!(
                        "`{key}`: the scene has {} [[{part}]], so there is no {part} {i}",
                        list.len()
                    ),
                    Err(_) => names.iter().position(|n| n == pick).map(|i| (i, 2)),
                };
                let (i, used) = match at {
                    Some(found) => found,
                    None if list.len() == 1 => (0, 1),
                    None if list.is_empty() => {
                        bail!("`{key}`: the scene has no [[{part}]]")
                    }
                    None => bail!(
                        "`{key}`: the scene has {} [[{part}]]: say which, {part}.NAME.… or {part}.INDEX.… (names: {})",
                        list.len(),
                        names.join(", ")
                    ),
                };
                if k + used >= parts.len() {
                    bail!("`{key}` names a whole [[{part}]], not one of its keys");
                }
                k += used;
                match &mut list[i] {
                    toml::Value::Table(t) => t,
                    _ => unreachable!("checked to be tables"),
                }
            }
            _ => unreachable!("checked to be a table or a list of tables"),
        };
    }
    let last = parts[parts.len() - 1];
    let value = match (table.get(last), value) {
        (Some(toml::Value::Float(_)), toml::Value::Integer(i)) => toml::Value::Float(*i as f64),
        (Some(toml::Value::String(_)), v) if !v.is_str() => toml::Value::String(show(v)),
        (_, v) => v.clone(),
    };
    table.insert(last.to_string(), value);
    Ok(())
}

/// The variants' values: the product of the lists (the first varying slowest) or their zip.
fn combinations(vary: &[Vary], combine: Combine) -> Result<Vec<Vec<toml::Value>>> {
    match combine {
        Combine::Zip => {
            let n = vary.first().map_or(0, |v| v.values.len());
            if let Some(v) = vary.iter().find(|v| v.values.len() != n) {
                bail!(
                    "--zip pairs lists of one length: `{}` has {} values, `{}` {}",
                    vary[0].key,
                    n,
                    v.key,
                    v.values.len()
                );
            }
            Ok((0..n)
                .map(|k| vary.iter().map(|v| v.values[k].clone()).collect())
                .collect())
        }
        Combine::Product => Ok(vary.iter().fold(vec![Vec::new()], |acc, v| {
            acc.iter()
                .flat_map(|prefix| {
                    v.values.iter().map(move |value| {
                        let mut next = prefix.clone();
                        next.push(value.clone());
                        next
                    })
                })
                .collect()
        })),
    }
}

/// Makes every relative path in the scene document absolute (against `base`, the scene file's
/// folder), so a variant reads the same files from its own folder.
fn absolute_paths(doc: &mut toml::Table, base: &Path) {
    let fix = |v: &mut toml::Value| {
        if let toml::Value::String(s) = v {
            if Path::new(s.as_str()).is_relative() {
                *s = base.join(&*s).to_string_lossy().into_owned();
            }
        }
    };
    if let Some(toml::Value::Array(dirs)) = doc.get_mut("presets") {
        dirs.iter_mut().for_each(fix);
    }
    for (list, keys) in [
        ("cloth", &["mesh"][..]),
        ("collider", &["mesh", "animation"][..]),
    ] {
        if let Some(toml::Value::Array(tables)) = doc.get_mut(list) {
            for t in tables.iter_mut().filter_map(|t| t.as_table_mut()) {
                for k in keys {
                    if let Some(v) = t.get_mut(*k) {
                        fix(v);
                    }
                }
            }
        }
    }
}

/// The files a scene reads (meshes, animations, preset folders), absolute.
fn inputs(scene: &Scene) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = scene.cloths.iter().map(|c| c.mesh.clone()).collect();
    for c in &scene.colliders {
        if let ShapeSpec::Mesh {
            mesh, animation, ..
        } = &c.shape
        {
            files.push(mesh.clone());
            files.extend(animation.clone());
        }
    }
    files.extend(scene.presets.iter().cloned());
    files.dedup();
    files
}

/// Options of the bakes a wedge's tasks run.
#[derive(Clone, Debug, Default)]
pub struct BakeOptions {
    /// `--checkpoint-every N` for every bake (None: weft's default, every 30 s).
    pub checkpoint_every: Option<usize>,
}

/// Expands `scene_file` by `vary` into `root`: `tasks/NNN/scene.toml` per variant, and
/// `manifest.json`. Each variant is read back and built as `weft bake` would. Expanding again
/// into the same folder keeps the bakes of the variants that are unchanged and clears the rest.
pub fn expand(
    scene_file: &Path,
    vary: &[Vary],
    combine: Combine,
    root: &Path,
    options: &BakeOptions,
) -> Result<Manifest> {
    if vary.is_empty() {
        bail!("nothing to vary: give --vary KEY=V1,V2,… at least once");
    }
    for (i, v) in vary.iter().enumerate() {
        if vary[..i].iter().any(|w| w.key == v.key) {
            bail!("--vary {} is given twice", v.key);
        }
    }
    let scene_file = std::path::absolute(scene_file)
        .with_context(|| format!("cannot resolve {}", scene_file.display()))?;
    let text = std::fs::read_to_string(&scene_file)
        .with_context(|| format!("cannot read scene file {}", scene_file.display()))?;
    // The scene itself must be sound before its variants are.
    Scene::parse(&scene_file, &text)?;
    let mut doc: toml::Table =
        toml::from_str(&text).with_context(|| format!("{}: not TOML", scene_file.display()))?;
    absolute_paths(&mut doc, scene_file.parent().unwrap_or(Path::new("/")));
    let combos = combinations(vary, combine)?;
    let root =
        std::path::absolute(root).with_context(|| format!("cannot resolve {}", root.display()))?;
    std::fs::create_dir_all(&root)
        .with_context(|| format!("cannot create wedge folder {}", root.display()))?;
    let width = combos.len().saturating_sub(1).to_string().len().max(3);
    let mut tasks = Vec::new();
    for (index, values) in combos.iter().enumerate() {
        let mut variant = doc.clone();
        for (v, value) in vary.iter().zip(values) {
            set(&mut variant, &v.key, value).with_context(|| format!("--vary {}", v.key))?;
        }
        let id = format!("{index:0width$}");
        let dir = Path::new("tasks").join(&id);
        let scene_path = dir.join("scene.toml");
        let values: Vec<(String, toml::Value)> = vary
            .iter()
            .zip(values)
            .map(|(v, x)| (v.key.clone(), x.clone()))
            .collect();
        let label = crate::label(&values);
        let body = toml::to_string(&variant).context("cannot write the variant as TOML")?;
        let body = format!(
            "# Variant {id} of {}, written by `weft wedge`: {label}\n{body}",
            scene_file.display()
        );
        // Read back as the bake will read it: whatever is refused names the --vary it came from.
        let blame = || {
            format!(
                "variant {id} ({label}): --vary {}",
                vary.iter()
                    .map(|v| v.key.as_str())
                    .collect::<Vec<_>>()
                    .join(", --vary ")
            )
        };
        let parsed: Scene =
            toml::from_str(&body).map_err(|e| anyhow::anyhow!("{}: {}", blame(), e.message()))?;
        parsed
            .validate()
            .map_err(|e| anyhow::anyhow!("{}: {e}", blame()))?;
        // A task folder left by an earlier expansion keeps its bake only if it is the same
        // variant: else its outputs, log and records would pass for this one's.
        let folder = root.join(&dir);
        let same = std::fs::read_to_string(root.join(&scene_path)).is_ok_and(|t| t == body);
        if !same && folder.exists() {
            std::fs::remove_dir_all(&folder)
                .with_context(|| format!("cannot clear {} for a new variant", folder.display()))?;
        }
        std::fs::create_dir_all(&folder)
            .with_context(|| format!("cannot create {}", folder.display()))?;
        weft_exporters::write_atomically(&root.join(&scene_path), |w| {
            use std::io::Write;
            w.write_all(body.as_bytes())
        })?;
        let loaded = Scene::load(&root.join(&scene_path)).with_context(blame)?;
        let s = &loaded.scene;
        let particles: usize = loaded.cloths.iter().map(|c| c.model.particle_count()).sum();
        let work = particles as f64 * s.frames as f64 * s.solver.substeps as f64;
        let output = dir.join("out");
        let mut command: Vec<String> = ["weft", "bake"]
            .iter()
            .map(|s| s.to_string())
            .chain([
                scene_path.to_string_lossy().into_owned(),
                "-o".into(),
                output.to_string_lossy().into_owned(),
                "--progress".into(),
                "none".into(),
            ])
            .collect();
        if let Some(k) = options.checkpoint_every {
            command.extend(["--checkpoint-every".into(), k.to_string()]);
        }
        let mut files = vec![scene_path.clone()];
        files.extend(inputs(&parsed));
        tasks.push(Task {
            index,
            id,
            values,
            command,
            inputs: files,
            output,
            log: dir.join("log.txt"),
            exit: dir.join("exit.json"),
            work,
            estimate_s: work * WORK_SECONDS,
        });
    }
    let manifest = Manifest {
        weft_wedge: VERSION,
        scene: scene_file,
        combine,
        vary: vary.to_vec(),
        tasks,
        root,
    };
    manifest.write()?;
    Ok(manifest)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vary(s: &str) -> Vary {
        s.parse().unwrap()
    }

    #[test]
    fn values_are_toml_or_bare_words_and_commas_in_brackets_do_not_split() {
        let v = vary("collider.top.translation=[0, 0.8, 0],[0.1, 0.9, 0]");
        assert_eq!(v.key, "collider.top.translation");
        assert_eq!(v.values.len(), 2);
        assert!(v.values[0].is_array());
        let v = vary("cloth.preset=cotton, denim,\"a, b\"");
        assert_eq!(
            v.values,
            ["cotton", "denim", "a, b"].map(|s| toml::Value::String(s.into()))
        );
        let v = vary("solver.substeps=4,8");
        assert_eq!(v.values, [4, 8].map(toml::Value::Integer));
        for bad in ["cloth.preset", "=1,2", "a..b=1", "x=1,,2", "x=[1,2"] {
            assert!(bad.parse::<Vary>().is_err(), "{bad} was taken");
        }
    }

    #[test]
    fn product_varies_the_first_key_slowest_and_zip_pairs_equal_lengths() {
        let lists = [vary("a=1,2"), vary("b=x,y,z")];
        let p = combinations(&lists, Combine::Product).unwrap();
        assert_eq!(p.len(), 6);
        assert_eq!(
            p[1],
            vec![toml::Value::Integer(1), toml::Value::String("y".into())]
        );
        assert_eq!(p[3][0], toml::Value::Integer(2));
        assert!(combinations(&lists, Combine::Zip).is_err());
        let z = combinations(&[vary("a=1,2"), vary("b=x,y")], Combine::Zip).unwrap();
        assert_eq!(
            z,
            vec![
                vec![toml::Value::Integer(1), toml::Value::String("x".into())],
                vec![toml::Value::Integer(2), toml::Value::String("y".into())],
            ]
        );
    }

    #[test]
    fn keys_reach_into_lists_of_tables_by_name_index_or_the_only_one() {
        let mut doc: toml::Table = toml::from_str(
            "frames = 10\n[[cloth]]\nname = \"sheet\"\nmesh = \"m.obj\"\n[[collider]]\nname = \"a\"\nfriction = 0.5\n[[collider]]\nname = \"b\"\n",
        )
        .unwrap();
        set(
            &mut doc,
            "cloth.preset",
            &toml::Value::String("denim".into()),
        )
        .unwrap();
        set(&mut doc, "cloth.material.density", &toml::Value::Float(0.2)).unwrap();
        set(&mut doc, "collider.b.friction", &toml::Value::Float(0.1)).unwrap();
        set(&mut doc, "collider.0.friction", &toml::Value::Integer(1)).unwrap();
        set(&mut doc, "solver.substeps", &toml::Value::Integer(4)).unwrap();
        let cloth = doc["cloth"][0].as_table().unwrap();
        assert_eq!(cloth["preset"].as_str(), Some("denim"));
        assert_eq!(cloth["material"]["density"].as_float(), Some(0.2));
        assert_eq!(doc["collider"][1]["friction"].as_float(), Some(0.1));
        // An integer where the scene has a float stays a float.
        assert_eq!(doc["collider"][0]["friction"].as_float(), Some(1.0));
        assert_eq!(doc["solver"]["substeps"].as_integer(), Some(4));
        let err = set(&mut doc, "collider.friction", &toml::Value::Float(0.1)).unwrap_err();
        assert!(err.to_string().contains("names: a, b"), "{err}");
        let err = set(&mut doc, "collider.5.friction", &toml::Value::Float(0.1)).unwrap_err();
        assert!(err.to_string().contains("no collider 5"), "{err}");
        let err = set(&mut doc, "frames.x", &toml::Value::Integer(1)).unwrap_err();
        assert!(
            err.to_string().contains("`frames` is 10, not a table"),
            "{err}"
        );
    }
}
