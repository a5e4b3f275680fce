//! The shape of `src/`: no file is over 1,200 lines, no files import each
//! other in a loop, and the library's top-level modules are layers, each
//! importing only those below it ([`LAYERS`], as `lib.rs` and `DESIGN.md` list them).
//!
//! An import is a `crate::…`, `super::…` or `self::…` path in code (a `use`
//! line, `pub use` included, or a path in an expression or a type), resolved to
//! the file that defines the module it names; `mod` lines, comments (doc links
//! among them) and strings are not imports. `main.rs` and `cli/` are the
//! binary's crate, on top of every layer, and are left out of the graph.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The longest a file of `src/` may be; tests go to a sibling `tests.rs`.
const MAX_LINES: usize = 1200;

/// The library's top-level modules, from the bottom layer up.
const LAYERS: &[&str] = &[
    "math", "dem", "store", "error", "measure", "scene", "campaign", "schema", "export", "engine",
    "reduce", "figures",
];

/// Every `.rs` file under `dir`.
fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The module path of a file of the library (`src/a/b.rs` and `src/a/b/mod.rs`: `a::b`).
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let mut m: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if m.last().is_some_and(|l| l == "mod" || l == "lib") {
        m.pop();
    }
    m
}

/// The text with comments, strings and character literals blanked out.
fn code_only(text: &str) -> String {
    let b = text.as_bytes();
    let mut out = String::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let c = b[i];
        if c == b'/' && b.get(i + 1) == Some(&b'/') {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if c == b'/' && b.get(i + 1) == Some(&b'*') {
            let mut depth = 0;
            while i < b.len() {
                if b[i] == b'/' && b.get(i + 1) == Some(&b'*') {
                    depth += 1;
                    i += 2;
                } else if b[i] == b'*' && b.get(i + 1) == Some(&b'/') {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
            out.push(' ');
        } else if c == b'r' && matches!(b.get(i + 1), Some(b'"' | b'#')) && !ident_before(b, i) {
            // A raw string: r"…" or r#"…"#.
            let mut j = i + 1;
            let mut hashes = 0;
            while b.get(j) == Some(&b'#') {
                hashes += 1;
                j += 1;
            }
            if b.get(j) != Some(&b'"') {
                out.push(c as char);
                i += 1;
                continue;
            }
            j += 1;
            let close: Vec<u8> = std::iter::once(b'"')
                .chain(std::iter::repeat_n(b'#', hashes))
                .collect();
            while j < b.len() && !b[j..].starts_with(&close) {
                j += 1;
            }
            i = j + close.len();
            out.push_str("\"\"");
        } else if c == b'"' {
            i += 1;
            while i < b.len() && b[i] != b'"' {
                i += if b[i] == b'\\' { 2 } else { 1 };
            }
            i += 1;
            out.push_str("\"\"");
        } else if c == b'\'' {
            // A character literal ('x', '\n', '\u{..}') or a lifetime ('a).
            let end = if b.get(i + 1) == Some(&b'\\') {
                b[i + 2..]
                    .iter()
                    .position(|&x| x == b'\'')
                    .map(|p| i + 2 + p)
            } else if b.get(i + 2) == Some(&b'\'') {
                Some(i + 2)
            } else {
                None
            };
            match end {
                Some(e) => {
                    i = e + 1;
                    out.push_str("' '");
                }
                None => {
                    out.push('\'');
                    i += 1;
                }
            }
        } else {
            out.push(c as char);
            i += 1;
        }
    }
    out
}

fn ident_before(b: &[u8], i: usize) -> bool {
    i > 0 && (b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_')
}

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Ident(String),
    Path,
    Open,
    Close,
    Comma,
    Other(char),
}

fn tokens(code: &str) -> Vec<Tok> {
    let b = code.as_bytes();
    let mut v = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let c = b[i];
        if c.is_ascii_alphabetic() || c == b'_' {
            let s = i;
            while i < b.len() && (b[i].is_ascii_alphanumeric() || b[i] == b'_') {
                i += 1;
            }
            v.push(Tok::Ident(code[s..i].to_string()));
            continue;
        }
        match c {
            b':' if b.get(i + 1) == Some(&b':') => {
                v.push(Tok::Path);
                i += 1;
            }
            b'{' => v.push(Tok::Open),
            b'}' => v.push(Tok::Close),
            b',' => v.push(Tok::Comma),
            c if c.is_ascii_whitespace() => {}
            c => v.push(Tok::Other(c as char)),
        }
        i += 1;
    }
    v
}

/// Parse a path tree at `t[i]` (just after a `::`), pushing every full path
/// (prefix included) into `out`; returns the index after it.
fn tree(t: &[Tok], mut i: usize, prefix: &[String], out: &mut Vec<Vec<String>>) -> usize {
    let mut path = prefix.to_vec();
    loop {
        match t.get(i) {
            Some(Tok::Ident(s)) => {
                path.push(s.clone());
                i += 1;
                if t.get(i) == Some(&Tok::Path) {
                    i += 1;
                    continue;
                }
                out.push(path);
                return i;
            }
            Some(Tok::Open) => {
                i += 1;
                loop {
                    match t.get(i) {
                        Some(Tok::Close) => return i + 1,
                        Some(Tok::Comma) => i += 1,
                        None => return i,
                        _ => i = tree(t, i, &path, out),
                    }
                }
            }
            _ => {
                // `*` or a generic argument list: the path up to here.
                out.push(path);
                return i;
            }
        }
    }
}

struct Crate {
    /// Module path → its file.
    files: BTreeMap<Vec<String>, PathBuf>,
}

impl Crate {
    /// The file that defines the item or module `path` names (absolute, from the crate root).
    fn resolve(&self, path: &[String]) -> Option<&PathBuf> {
        (0..=path.len())
            .rev()
            .find_map(|n| self.files.get(&path[..n]))
    }

    /// The imports of one file: the files its `crate::`/`super::`/`self::` paths resolve to.
    fn imports(&self, module: &[String], text: &str) -> BTreeSet<PathBuf> {
        let t = tokens(&code_only(text));
        let mut found = BTreeSet::new();
        // Inline modules (`mod tests { … }`): their names and the brace depth they opened at.
        let mut inline: Vec<(String, usize)> = Vec::new();
        let mut depth = 0usize;
        let mut i = 0;
        while i < t.len() {
            match &t[i] {
                Tok::Open => depth += 1,
                Tok::Close => {
                    depth = depth.saturating_sub(1);
                    if inline.last().is_some_and(|(_, d)| *d == depth) {
                        inline.pop();
                    }
                }
                Tok::Ident(m)
                    if m == "mod"
                        && matches!(t.get(i + 1), Some(Tok::Ident(_)))
                        && t.get(i + 2) == Some(&Tok::Open) =>
                {
                    let Some(Tok::Ident(name)) = t.get(i + 1) else {
                        unreachable!()
                    };
                    inline.push((name.clone(), depth));
                    depth += 1;
                    i += 3;
                    continue;
                }
                Tok::Ident(root)
                    if matches!(root.as_str(), "crate" | "super" | "self")
                        && t.get(i + 1) == Some(&Tok::Path)
                        && !(i > 0 && t[i - 1] == Tok::Path) =>
                {
                    let mut here: Vec<String> = module.to_vec();
                    here.extend(inline.iter().map(|(n, _)| n.clone()));
                    let mut paths = Vec::new();
                    let end = tree(&t, i, &[], &mut paths);
                    for p in paths {
                        let mut abs = match p[0].as_str() {
                            "crate" => Vec::new(),
                            _ => here.clone(),
                        };
                        for seg in &p {
                            match seg.as_str() {
                                "crate" | "self" => {}
                                "super" => {
                                    abs.pop();
                                }
                                s => abs.push(s.to_string()),
                            }
                        }
                        if let Some(f) = self.resolve(&abs) {
                            found.insert(f.clone());
                        }
                    }
                    i = end;
                    continue;
                }
                _ => {}
            }
            i += 1;
        }
        found
    }
}

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

fn library_files() -> Vec<PathBuf> {
    let mut files = Vec::new();
    rust_files(&src(), &mut files);
    files.retain(|f| f != &src().join("main.rs") && !f.starts_with(src().join("cli")));
    files.sort();
    files
}

/// Every file's imports (other files of `src/`).
fn import_graph() -> BTreeMap<PathBuf, BTreeSet<PathBuf>> {
    let src = src();
    let files = library_files();
    let krate = Crate {
        files: files
            .iter()
            .map(|f| (module_of(&src, f), f.clone()))
            .collect(),
    };
    files
        .iter()
        .map(|f| {
            let text = std::fs::read_to_string(f).unwrap();
            let mut to = krate.imports(&module_of(&src, f), &text);
            to.remove(f);
            (f.clone(), to)
        })
        .collect()
}

/// The loops of a graph: its strongly connected components of more than one file.
fn loops(g: &BTreeMap<PathBuf, BTreeSet<PathBuf>>) -> Vec<Vec<PathBuf>> {
    // Tarjan's algorithm, recursive: the graph is a few hundred files at most.
    struct T<'a> {
        g: &'a BTreeMap<PathBuf, BTreeSet<PathBuf>>,
        index: BTreeMap<&'a PathBuf, usize>,
        low: BTreeMap<&'a PathBuf, usize>,
        stack: Vec<&'a PathBuf>,
        on: BTreeSet<&'a PathBuf>,
        out: Vec<Vec<PathBuf>>,
    }
    impl<'a> T<'a> {
        fn visit(&mut self, v: &'a PathBuf) {
            let n = self.index.len();
            self.index.insert(v, n);
            self.low.insert(v, n);
            self.stack.push(v);
            self.on.insert(v);
            for w in self.g.get(v).into_iter().flatten() {
                if !self.index.contains_key(w) {
                    self.visit(w);
                    let lw = self.low[w];
                    let lv = self.low.get_mut(v).unwrap();
                    *lv = (*lv).min(lw);
                } else if self.on.contains(w) {
                    let iw = self.index[w];
                    let lv = self.low.get_mut(v).unwrap();
                    *lv = (*lv).min(iw);
                }
            }
            if self.low[v] == self.index[v] {
                let mut c = Vec::new();
                loop {
                    let w = self.stack.pop().unwrap();
                    self.on.remove(w);
                    c.push(w.clone());
                    if w == v {
                        break;
                    }
                }
                if c.len() > 1 {
                    c.sort();
                    self.out.push(c);
                }
            }
        }
    }
    let mut t = T {
        g,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        out: Vec::new(),
    };
    for v in g.keys() {
        if !t.index.contains_key(v) {
            t.visit(v);
        }
    }
    t.out
}

#[test]
fn no_files_of_src_import_each_other_in_a_loop() {
    let g = import_graph();
    let src = &src();
    let found: Vec<String> = loops(&g)
        .iter()
        .map(|c| {
            let names: Vec<String> = c
                .iter()
                .map(|f| f.strip_prefix(src).unwrap().display().to_string())
                .collect();
            let ties: Vec<String> = c
                .iter()
                .flat_map(|a| {
                    g[a].iter().filter(|b| c.contains(b)).map(move |b| {
                        format!(
                            "{} -> {}",
                            a.strip_prefix(src).unwrap().display(),
                            b.strip_prefix(src).unwrap().display()
                        )
                    })
                })
                .collect();
            format!("{} ({})", names.join(", "), ties.join("; "))
        })
        .collect();
    assert!(
        found.is_empty(),
        "import loops in src/:\n{}",
        found.join("\n")
    );
}

#[test]
fn each_module_imports_only_the_layers_below_it() {
    let src = &src();
    let layer = |f: &Path| -> (String, Option<usize>) {
        let m = module_of(src, f);
        let top = m.first().cloned().unwrap_or_else(|| "lib".into());
        let at = LAYERS.iter().position(|l| *l == top);
        (top, at)
    };
    let mut wrong = Vec::new();
    for (a, to) in import_graph() {
        let (ta, la) = layer(&a);
        for b in to {
            let (tb, lb) = layer(&b);
            match (la, lb) {
                (Some(x), Some(y)) if y > x => wrong.push(format!(
                    "{} imports {} ({ta} is below {tb})",
                    a.strip_prefix(src).unwrap().display(),
                    b.strip_prefix(src).unwrap().display()
                )),
                (None, _) if ta != "lib" => wrong.push(format!("{ta}: not in LAYERS")),
                _ => {}
            }
        }
    }
    wrong.dedup();
    assert!(
        wrong.is_empty(),
        "imports against the layers:\n{}",
        wrong.join("\n")
    );
}

#[test]
fn no_file_of_src_is_over_the_limit() {
    let mut files = Vec::new();
    rust_files(&src(), &mut files);
    let long: Vec<String> = files
        .iter()
        .filter_map(|f| {
            let n = std::fs::read_to_string(f).unwrap().lines().count();
            (n > MAX_LINES).then(|| format!("{} ({n} lines)", f.display()))
        })
        .collect();
    assert!(
        long.is_empty(),
        "files over {MAX_LINES} lines (move tests to a sibling tests.rs, split by concept): {}",
        long.join(", ")
    );
}

/// The checker finds what it is meant to find: a loop through `super::`, grouped
/// `crate::` imports, and nothing inside comments, strings or inline modules' own paths.
#[test]
fn the_import_reader_sees_paths_in_code_only() {
    let krate = Crate {
        files: [
            (vec![], PathBuf::from("lib.rs")),
            (vec!["a".into()], PathBuf::from("a/mod.rs")),
            (vec!["a".into(), "b".into()], PathBuf::from("a/b.rs")),
            (vec!["c".into()], PathBuf::from("c.rs")),
            (vec!["d".into()], PathBuf::from("d.rs")),
        ]
        .into_iter()
        .collect(),
    };
    let b = "use super::X;\nuse crate::{c::Y, d};\n// crate::e::Z\nlet s = \"crate::e\";\n";
    let got = krate.imports(&["a".into(), "b".into()], b);
    let want: BTreeSet<PathBuf> = ["a/mod.rs", "c.rs", "d.rs"]
        .iter()
        .map(PathBuf::from)
        .collect();
    assert_eq!(got, want);
    // `super` inside an inline `mod tests` names the file itself.
    let c = "fn f() {}\n#[cfg(test)]\nmod tests {\n    use super::f;\n}\nuse crate::d::Q;\n";
    let got = krate.imports(&["c".into()], c);
    let want: BTreeSet<PathBuf> = ["c.rs", "d.rs"].iter().map(PathBuf::from).collect();
    assert_eq!(got, want);
    let g: BTreeMap<PathBuf, BTreeSet<PathBuf>> = [
        ("x", vec!["y"]),
        ("y", vec!["z"]),
        ("z", vec!["x"]),
        ("w", vec!["x"]),
    ]
    .into_iter()
    .map(|(a, to)| {
        (
            PathBuf::from(a),
            to.into_iter().map(PathBuf::from).collect(),
        )
    })
    .collect();
    assert_eq!(
        loops(&g),
        vec![vec![
            PathBuf::from("x"),
            PathBuf::from("y"),
            PathBuf::from("z")
        ]]
    );
}
