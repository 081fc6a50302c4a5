//! docs/model.md names the code item that computes each equation
//! (`potential::PairPotential::action`, `skein_core::energy::energy`): every
//! such name must still be declared in the source, so the page cannot drift
//! from the code when an item is renamed or removed.

use std::path::Path;

/// Every `.rs` file under `dir`, concatenated.
fn source_text(dir: &Path, out: &mut String) {
    for entry in std::fs::read_dir(dir).expect("the source folder reads") {
        let path = entry.expect("an entry").path();
        if path.is_dir() {
            source_text(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push_str(&std::fs::read_to_string(&path).expect("a source file reads"));
            out.push('\n');
        }
    }
}

/// Whether `name` is declared in `src` (an item, a field or an enum variant).
fn declared(src: &str, name: &str) -> bool {
    let items = ["fn ", "struct ", "enum ", "const ", "mod ", "type ", "trait ", "static "];
    let ends = ["(", " ", "<", ";", ":"];
    let item = items.iter().any(|k| ends.iter().any(|e| src.contains(&format!("{k}{name}{e}"))));
    item || src.lines().any(|l| {
        let l = l.trim_start().trim_start_matches("pub ").trim_start_matches("pub(crate) ");
        ["", ",", " {", "("]
            .iter()
            .any(|e| l.starts_with(&format!("{name}{e}")) && (!e.is_empty() || l.len() == name.len()))
            || l.starts_with(&format!("{name}:"))
    })
}

#[test]
fn every_code_item_that_docs_model_names_exists() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let doc = std::fs::read_to_string(root.join("docs/model.md")).expect("docs/model.md reads");
    let mut src = String::new();
    for krate in ["skein-core", "skein-scenario", "skein-cli"] {
        source_text(&root.join("crates").join(krate).join("src"), &mut src);
    }
    let mut checked = 0;
    let mut missing = Vec::new();
    for span in doc.split('`').skip(1).step_by(2) {
        let path = span.trim_end_matches("()");
        let ok = path.contains("::") && path.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == ':');
        // `module::Type::method` is the page's own example of the form.
        if !ok || path == "module::Type::method" {
            continue;
        }
        let last = path.rsplit("::").next().expect("a segment");
        checked += 1;
        if !declared(&src, last) {
            missing.push(path.to_string());
        }
    }
    assert!(checked > 50, "only {checked} code items found in docs/model.md");
    assert!(missing.is_empty(), "docs/model.md names items the source does not declare: {missing:?}");
}
