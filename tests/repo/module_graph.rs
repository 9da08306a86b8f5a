//! No import cycles between the library's files: reads `src/`, builds the
//! graph of which file uses which, and fails naming the files of every
//! cycle.
//!
//! A file is a module (`src/a/mod.rs` and `src/a.rs` are `crate::a`,
//! `src/a/b.rs` is `crate::a::b`). It uses another when one of its `use`
//! declarations or inline `crate::`/`super::`/`self::` paths names an item
//! that is defined there. Paths are followed through re-exports (`pub use
//! child::Item` in a `mod.rs` is not where `Item` lives), so a parent that
//! re-exports its children and a child that uses a sibling through the
//! parent do not make a false cycle. What only tests or docs see is left
//! out: `#[cfg(test)]` items and `#[cfg(doc)]` imports, and comments and
//! string literals. The binary (`src/bin/`) is outside the library's graph.
//!
//! What it does not see, by choice or as a known limit:
//! - a module's use of its own descendants (a `mod.rs` dispatching to its
//!   children, `self::child::f()`): a parent and its children are one unit,
//!   so a child using its parent's helpers is not a cycle (the definition
//!   the five cycles were found with);
//! - paths through an imported module name (`use crate::b; b::y::Y` counts
//!   as a use of `b`, not `b/y.rs`) and names brought in by a glob (charged
//!   to the glob's module);
//! - `#[macro_export]` macros (`crate::m!` resolves to the crate root),
//!   inline `mod m { }` scopes, `#[path]`, and raw byte strings.
//!
//! None of the last three occurs in `src/` today.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// A module path, `["crate", "robot", "arm"]` as `crate::robot::arm`.
type ModPath = Vec<String>;

/// One file as the graph sees it.
struct Module {
    file: String,
    /// Its source without comments, literals and test-only items.
    src: String,
    /// Names bound by `use` here (re-exported or not): name → full path.
    imports: BTreeMap<String, Vec<String>>,
    /// Modules glob-imported here (`use x::*`).
    globs: Vec<ModPath>,
    /// Every path this file names (absolute, `crate::…`).
    uses: Vec<Vec<String>>,
}

/// The library's modules, by path.
pub struct ModuleGraph {
    modules: BTreeMap<ModPath, Module>,
}

/// Blanks comments, string and char literals (keeping line breaks), so that
/// a path in a doc comment or a message is not read as a use.
pub(crate) fn strip(src: &str) -> String {
    let b = src.as_bytes();
    let mut out = String::with_capacity(src.len());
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
                    if b[i] == b'\n' {
                        out.push('\n');
                    }
                    i += 1;
                }
            }
        } else if c == b'r' && matches!(b.get(i + 1), Some(b'"') | Some(b'#')) && {
            let mut j = i + 1;
            while b.get(j) == Some(&b'#') {
                j += 1;
            }
            b.get(j) == Some(&b'"')
                && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_'))
        } {
            let mut j = i + 1;
            let mut hashes = 0;
            while b[j] == b'#' {
                hashes += 1;
                j += 1;
            }
            j += 1;
            loop {
                if j >= b.len() {
                    break;
                }
                if b[j] == b'"'
                    && b[j + 1..]
                        .iter()
                        .take(hashes)
                        .filter(|&&h| h == b'#')
                        .count()
                        == hashes
                {
                    j += 1 + hashes;
                    break;
                }
                if b[j] == b'\n' {
                    out.push('\n');
                }
                j += 1;
            }
            out.push_str("\"\"");
            i = j;
        } else if c == b'"' {
            i += 1;
            while i < b.len() && b[i] != b'"' {
                if b[i] == b'\\' {
                    i += 1;
                }
                if i < b.len() && b[i] == b'\n' {
                    out.push('\n');
                }
                i += 1;
            }
            i += 1;
            out.push_str("\"\"");
        } else if c == b'\'' {
            // A char literal ('x', '\n', '\u{..}') or a lifetime ('a).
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
                    out.push_str("' '");
                    i = e + 1;
                }
                None => {
                    out.push('\'');
                    i += 1;
                }
            }
        } else {
            // Multi-byte UTF-8 goes through whole.
            let len = match c {
                0x00..=0x7f => 1,
                0xc0..=0xdf => 2,
                0xe0..=0xef => 3,
                _ => 4,
            };
            out.push_str(&src[i..i + len]);
            i += len;
        }
    }
    out
}

/// Removes the items under `#[cfg(test)]` and the declarations under
/// `#[cfg(doc)]` (an attribute, then the item up to its `;` or its matching
/// `}`).
fn drop_cfg_items(src: &str) -> String {
    let mut out = String::with_capacity(src.len());
    let mut rest = src;
    loop {
        let next = ["#[cfg(test)]", "#[cfg(doc)]"]
            .iter()
            .filter_map(|a| rest.find(a).map(|p| (p, a.len())))
            .min();
        let Some((p, len)) = next else {
            out.push_str(rest);
            return out;
        };
        out.push_str(&rest[..p]);
        let item = &rest[p + len..];
        let mut depth = 0usize;
        let mut end = item.len();
        for (k, ch) in item.char_indices() {
            match ch {
                '{' => depth += 1,
                '}' => {
                    depth -= 1;
                    if depth == 0 {
                        end = k + 1;
                        break;
                    }
                }
                ';' if depth == 0 => {
                    end = k + 1;
                    break;
                }
                _ => {}
            }
        }
        out.extend(item[..end].chars().filter(|&c| c == '\n'));
        rest = &item[end..];
    }
}

/// The `use` trees of a stripped source: each `use …;` with its `pub`-ness
/// dropped, as the text between `use` and `;`.
fn use_trees(src: &str) -> Vec<String> {
    let mut trees = Vec::new();
    let b = src.as_bytes();
    let mut i = 0;
    while let Some(p) = src[i..].find("use ") {
        let at = i + p;
        let before_ok = at == 0 || !(b[at - 1].is_ascii_alphanumeric() || b[at - 1] == b'_');
        if before_ok {
            if let Some(end) = src[at..].find(';') {
                trees.push(
                    src[at + 4..at + end]
                        .split_whitespace()
                        .collect::<Vec<_>>()
                        .join(" "),
                );
                i = at + end;
                continue;
            }
        }
        i = at + 4;
    }
    trees
}

/// Expands a use tree (`a::{b, c::{d, e as f}, self}`) into (path, bound
/// name) pairs; a glob gives the name `*`.
fn expand(tree: &str, prefix: &[String], out: &mut Vec<(Vec<String>, String)>) {
    let tree = tree.trim().trim_start_matches("::");
    if let Some(open) = tree.find('{') {
        let head: Vec<String> = tree[..open]
            .split("::")
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(String::from)
            .collect();
        let mut base = prefix.to_vec();
        base.extend(head);
        let inner = &tree[open + 1..tree.rfind('}').unwrap_or(tree.len())];
        let mut depth = 0;
        let mut start = 0;
        for (k, ch) in inner.char_indices() {
            match ch {
                '{' => depth += 1,
                '}' => depth -= 1,
                ',' if depth == 0 => {
                    expand(&inner[start..k], &base, out);
                    start = k + 1;
                }
                _ => {}
            }
        }
        expand(&inner[start..], &base, out);
        return;
    }
    let tree = tree.trim();
    if tree.is_empty() {
        return;
    }
    let (path, alias) = match tree.split_once(" as ") {
        Some((p, a)) => (p, Some(a.trim().to_string())),
        None => (tree, None),
    };
    let mut full = prefix.to_vec();
    full.extend(
        path.split("::")
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(String::from),
    );
    if full.last().map(String::as_str) == Some("self") {
        full.pop();
    }
    let name = alias.unwrap_or_else(|| full.last().cloned().unwrap_or_default());
    out.push((full, name));
}

/// Inline absolute or relative paths: `crate::a::b`, `super::x`, `self::y`.
fn inline_paths(src: &str) -> Vec<Vec<String>> {
    let mut paths = Vec::new();
    let b = src.as_bytes();
    for head in ["crate::", "super::", "self::"] {
        let mut i = 0;
        while let Some(p) = src[i..].find(head) {
            let at = i + p;
            i = at + head.len();
            if at > 0
                && (b[at - 1].is_ascii_alphanumeric() || b[at - 1] == b'_' || b[at - 1] == b':')
            {
                continue;
            }
            let mut end = at;
            while end < b.len()
                && (b[end].is_ascii_alphanumeric() || b[end] == b'_' || b[end] == b':')
            {
                end += 1;
            }
            let path: Vec<String> = src[at..end]
                .split("::")
                .filter(|s| !s.is_empty())
                .map(String::from)
                .collect();
            if path.len() > 1 {
                paths.push(path);
            }
        }
    }
    paths
}

/// The module path of `file` (relative to `src/`), or None for the binary.
fn module_path(file: &str) -> Option<ModPath> {
    if file.starts_with("bin/") || file.starts_with("main.rs") {
        return None;
    }
    let mut parts: Vec<String> = vec!["crate".into()];
    let stem = file.strip_suffix(".rs")?;
    for seg in stem.split('/') {
        parts.push(seg.to_string());
    }
    if matches!(parts.last().map(String::as_str), Some("mod") | Some("lib")) {
        parts.pop();
    }
    Some(parts)
}

impl ModuleGraph {
    /// The graph of the files given as (path relative to `src/`, contents).
    pub fn from_sources<'a>(files: impl IntoIterator<Item = (&'a str, &'a str)>) -> ModuleGraph {
        let mut modules = BTreeMap::new();
        for (file, text) in files {
            let Some(me) = module_path(file) else {
                continue;
            };
            let src = drop_cfg_items(&strip(text));
            let absolute = |p: &[String]| -> Vec<String> {
                let mut base = me.clone();
                let mut rest = p;
                match rest.first().map(String::as_str) {
                    Some("crate") => return p.to_vec(),
                    Some("self") => rest = &rest[1..],
                    Some("super") => {
                        while rest.first().map(String::as_str) == Some("super") {
                            base.pop();
                            rest = &rest[1..];
                        }
                    }
                    // A relative path into a child module (2018 paths), or
                    // an external crate: told apart when resolved.
                    _ => {}
                }
                base.extend(rest.iter().cloned());
                base
            };
            let mut imports = BTreeMap::new();
            let mut globs = Vec::new();
            let mut uses = Vec::new();
            for tree in use_trees(&src) {
                let mut pairs = Vec::new();
                expand(&tree, &[], &mut pairs);
                for (path, name) in pairs {
                    let full = absolute(&path);
                    if name == "*" {
                        let mut m = full.clone();
                        m.pop();
                        globs.push(m.clone());
                        uses.push(m);
                    } else {
                        imports.insert(name, full.clone());
                        uses.push(full);
                    }
                }
            }
            for p in inline_paths(&src) {
                uses.push(absolute(&p));
            }
            modules.insert(
                me,
                Module {
                    file: file.to_string(),
                    src,
                    imports,
                    globs,
                    uses,
                },
            );
        }
        ModuleGraph { modules }
    }

    /// The graph of the `.rs` files under `src`.
    pub fn from_dir(src: &Path) -> ModuleGraph {
        let mut files = Vec::new();
        let mut stack = vec![src.to_path_buf()];
        while let Some(dir) = stack.pop() {
            for entry in std::fs::read_dir(&dir).unwrap() {
                let path: PathBuf = entry.unwrap().path();
                if path.is_dir() {
                    stack.push(path);
                } else if path.extension().is_some_and(|e| e == "rs") {
                    let rel = path
                        .strip_prefix(src)
                        .unwrap()
                        .to_string_lossy()
                        .replace('\\', "/");
                    files.push((rel, std::fs::read_to_string(&path).unwrap()));
                }
            }
        }
        ModuleGraph::from_sources(files.iter().map(|(f, t)| (f.as_str(), t.as_str())))
    }

    /// The module (file) where the item `path` is defined, following
    /// re-exports; None for what is outside the crate.
    fn resolve(&self, path: &[String], depth: usize) -> Option<ModPath> {
        if depth > 16 || path.first().map(String::as_str) != Some("crate") {
            return None;
        }
        // The longest prefix that is a module of ours.
        let mut k = path.len();
        while k > 0 && !self.modules.contains_key(&path[..k]) {
            k -= 1;
        }
        if k == 0 {
            return None;
        }
        let module = &path[..k];
        let Some(name) = path.get(k) else {
            return Some(module.to_vec());
        };
        let m = &self.modules[module];
        if let Some(target) = m.imports.get(name) {
            let mut t = target.clone();
            t.extend(path[k + 1..].iter().cloned());
            return self
                .resolve(&t, depth + 1)
                .or_else(|| Some(module.to_vec()));
        }
        for g in &m.globs {
            let mut t = g.clone();
            t.extend(path[k..].iter().cloned());
            if let Some(r) = self.resolve(&t, depth + 1) {
                if r != *g || self.defines(g, name) {
                    return Some(r);
                }
            }
        }
        Some(module.to_vec())
    }

    /// Whether the file of `module` defines `name`.
    fn defines(&self, module: &[String], name: &str) -> bool {
        let Some(m) = self.modules.get(module) else {
            return false;
        };
        ["fn", "struct", "enum", "trait", "const", "static", "type"]
            .iter()
            .any(|kw| {
                m.src.match_indices(&format!("{kw} {name}")).any(|(at, t)| {
                    let after = m.src[at + t.len()..].chars().next();
                    !after.is_some_and(|c| c.is_alphanumeric() || c == '_')
                })
            })
    }

    /// Each file's files that it uses (edges), by file name.
    pub fn edges(&self) -> BTreeMap<String, BTreeSet<String>> {
        let mut edges: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        for (me, m) in &self.modules {
            let set = edges.entry(m.file.clone()).or_default();
            for u in &m.uses {
                if let Some(target) = self.resolve(u, 0) {
                    // A module naming its own descendants is its own
                    // business (`mod` declarations, re-exports): only a
                    // use of something outside, or of an ancestor or
                    // sibling, is a dependency.
                    if target != *me && !target.starts_with(me) {
                        set.insert(self.modules[&target].file.clone());
                    }
                }
            }
        }
        edges
    }

    /// Every cycle: the strongly connected components of more than one
    /// file, each as one cycle through its files (`a → b → a`).
    pub fn cycles(&self) -> Vec<Vec<String>> {
        let edges = self.edges();
        let names: Vec<&String> = edges.keys().collect();
        let index: BTreeMap<&String, usize> =
            names.iter().enumerate().map(|(i, n)| (*n, i)).collect();
        let adj: Vec<Vec<usize>> = names
            .iter()
            .map(|n| {
                edges[*n]
                    .iter()
                    .filter_map(|t| index.get(t).copied())
                    .collect()
            })
            .collect();
        // Tarjan's strongly connected components.
        struct State {
            index: Vec<Option<usize>>,
            low: Vec<usize>,
            on: Vec<bool>,
            stack: Vec<usize>,
            next: usize,
            sccs: Vec<Vec<usize>>,
        }
        fn visit(v: usize, adj: &[Vec<usize>], s: &mut State) {
            s.index[v] = Some(s.next);
            s.low[v] = s.next;
            s.next += 1;
            s.stack.push(v);
            s.on[v] = true;
            for &w in &adj[v] {
                match s.index[w] {
                    None => {
                        visit(w, adj, s);
                        s.low[v] = s.low[v].min(s.low[w]);
                    }
                    Some(iw) if s.on[w] => s.low[v] = s.low[v].min(iw),
                    _ => {}
                }
            }
            if Some(s.low[v]) == s.index[v] {
                let mut scc = Vec::new();
                while let Some(w) = s.stack.pop() {
                    s.on[w] = false;
                    scc.push(w);
                    if w == v {
                        break;
                    }
                }
                if scc.len() > 1 {
                    s.sccs.push(scc);
                }
            }
        }
        let n = names.len();
        let mut s = State {
            index: vec![None; n],
            low: vec![0; n],
            on: vec![false; n],
            stack: Vec::new(),
            next: 0,
            sccs: Vec::new(),
        };
        for v in 0..n {
            if s.index[v].is_none() {
                visit(v, &adj, &mut s);
            }
        }
        // One cycle through each component: a shortest way back to its
        // first file, by breadth-first search inside the component.
        let cycle = |scc: &Vec<usize>| -> Vec<String> {
            let inside: BTreeSet<usize> = scc.iter().copied().collect();
            let start = *inside.iter().next().unwrap();
            let mut prev = vec![usize::MAX; n];
            let mut queue = std::collections::VecDeque::from([start]);
            let mut last = start;
            'search: while let Some(v) = queue.pop_front() {
                for &w in &adj[v] {
                    if w == start {
                        last = v;
                        break 'search;
                    }
                    if inside.contains(&w) && prev[w] == usize::MAX {
                        prev[w] = v;
                        queue.push_back(w);
                    }
                }
            }
            let mut path = vec![start];
            let mut v = last;
            while v != start {
                path.push(v);
                v = prev[v];
            }
            let k = path.len();
            path[1..k].reverse();
            path.push(start);
            path.iter().map(|&i| names[i].clone()).collect()
        };
        s.sccs.iter().map(cycle).collect()
    }
}

fn describe(cycles: &[Vec<String>]) -> String {
    cycles
        .iter()
        .map(|c| format!("  src/{}", c.join(" → src/")))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn the_library_has_no_import_cycles() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let graph = ModuleGraph::from_dir(&src);
    // The graph saw the library: its files and some of their uses.
    let edges = graph.edges();
    assert!(edges.len() > 50, "only {} files read", edges.len());
    assert!(
        edges["control/mpc.rs"].contains("qp/mod.rs"),
        "{:?}",
        edges["control/mpc.rs"]
    );
    let cycles = graph.cycles();
    assert!(
        cycles.is_empty(),
        "{} import cycle(s) between the library's files:\n{}",
        cycles.len(),
        describe(&cycles)
    );
}

#[test]
fn an_injected_cycle_is_found_and_named() {
    let files = [
        ("lib.rs", "pub mod a;\npub mod b;\npub mod c;\n"),
        ("a/mod.rs", "pub mod x;\npub use x::Thing;\n"),
        (
            "a/x.rs",
            "use crate::b::Other;\npub struct Thing(Other);\n",
        ),
        ("b.rs", "pub struct Other;\nimpl Other { fn f() -> crate::c::C { todo!() } }\n"),
        (
            "c.rs",
            "//! Uses crate::b::Other only in this comment.\nuse super::a::Thing;\npub struct C(Thing);\n",
        ),
    ];
    let graph = ModuleGraph::from_sources(files);
    let cycles = graph.cycles();
    assert_eq!(cycles.len(), 1, "{}", describe(&cycles));
    let mut files: Vec<&str> = cycles[0][..cycles[0].len() - 1]
        .iter()
        .map(String::as_str)
        .collect();
    files.sort();
    // Through the re-export to where Thing lives, not a/mod.rs.
    assert_eq!(files, ["a/x.rs", "b.rs", "c.rs"]);
    let text = describe(&cycles);
    assert!(
        text.contains("src/a/x.rs → src/b.rs → src/c.rs → src/a/x.rs"),
        "{text}"
    );
}

#[test]
fn tests_docs_and_strings_do_not_make_a_cycle_and_parents_may_reexport() {
    let files = [
        ("lib.rs", "pub mod p;\n"),
        (
            "p/mod.rs",
            "pub mod k;\npub mod l;\npub use k::K;\npub use l::L;\npub struct P;\n",
        ),
        (
            "p/k.rs",
            "use super::L;\npub struct K(L);\n#[cfg(test)]\nmod tests { use crate::p::P; }\n",
        ),
        (
            "p/l.rs",
            "#[cfg(doc)]\nuse super::k::K;\npub struct L;\nconst S: &str = \"crate::p::k::K\";\n",
        ),
    ];
    let graph = ModuleGraph::from_sources(files);
    let edges = graph.edges();
    assert_eq!(
        edges["p/k.rs"].iter().collect::<Vec<_>>(),
        ["p/l.rs"],
        "k uses L, which lives in l"
    );
    assert!(edges["p/l.rs"].is_empty(), "{:?}", edges["p/l.rs"]);
    assert!(graph.cycles().is_empty());
    // The same files with a real use back from l to k make one.
    let mut files = files;
    files[3].1 = "use super::K;\npub struct L;\npub fn f(_: K) {}\n";
    let cycles = ModuleGraph::from_sources(files).cycles();
    assert_eq!(cycles.len(), 1, "{}", describe(&cycles));
}
