//! The documentation stays true: every fenced shell block (```sh, ```bash,
//! ```shell, ```console) in `README.md` and `docs/*.md` is either run here
//! or marked as not run with its reason, and every relative link between
//! those pages resolves.
//!
//! The line just above a block's opening fence (blank lines skipped) says
//! what to do with it:
//!
//! - `<!-- docs-check: run -->`: the block is run as written;
//! - `<!-- docs-check: COMMAND -->`: COMMAND is run instead, a short variant
//!   of a long run (`{tmp}` is the run's temporary directory);
//! - `<!-- not run: REASON -->`: the block is not run, for REASON (a robot
//!   on the network, a `cargo` command of its own, a synopsis).
//!
//! A block without one of these fails the check, naming its file and line,
//! and so does a run block that exits non-zero or outlives
//! [`BLOCK_TIMEOUT`]. A run block is a `sh -e` script: the block's text (in
//! a `console` block, the `$ ` lines and their continuations), with
//! `cargo run --release --` and `target/release/puma-mpc` read as
//! `puma-mpc`, which is this build's binary on `PATH`. It runs in a fresh
//! temporary directory that holds copies of the repository's inputs
//! (`data/`, `experiments/`, `examples/`, `tests/fixtures/`), so that the
//! documented relative paths resolve and whatever a command writes
//! (`runs/…`, `experiments/results/…`) is thrown away.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::parallel::map_in_parallel;

const BIN: &str = env!("CARGO_BIN_EXE_puma-mpc");

/// The longest a documented block may run. The variants run here are
/// sub-second to a few seconds; a block that needs longer should be given a
/// shorter variant, so that the whole check stays within about a minute of
/// CI's 10.
const BLOCK_TIMEOUT: Duration = Duration::from_secs(60);

/// Blocks run at once: the runs are CPU-bound and CI has two cores, so two
/// halve the check's 15 s (one block at a time) without one run slowing
/// another past its timeout.
const RUNNERS: usize = 2;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// What the marker above a shell block asks for.
#[derive(Debug, Clone, PartialEq)]
enum Mark {
    /// Run the block as written.
    Run,
    /// Run this command instead (a short variant).
    Variant(String),
    /// Not run, for this reason.
    NotRun(String),
    /// No marker, or a marker without its command or reason.
    Unmarked,
}

/// One fenced shell block of a page.
#[derive(Debug, Clone)]
struct Block {
    /// The page, as reported (relative to the repository).
    file: String,
    /// The line of the opening fence, from 1.
    line: usize,
    /// The fence's language (`sh`, `bash`, `shell`, `console`).
    lang: String,
    /// The lines between the fences.
    body: String,
    mark: Mark,
}

const SHELL_LANGS: [&str; 4] = ["sh", "bash", "shell", "console"];

/// Reads a marker comment (`<!-- … -->`), or `Unmarked`.
fn parse_mark(line: &str) -> Mark {
    let Some(inner) = line
        .trim()
        .strip_prefix("<!--")
        .and_then(|s| s.strip_suffix("-->"))
    else {
        return Mark::Unmarked;
    };
    let inner = inner.trim();
    if let Some(cmd) = inner.strip_prefix("docs-check:") {
        let cmd = cmd.trim();
        return match cmd {
            "" => Mark::Unmarked,
            "run" => Mark::Run,
            _ => Mark::Variant(cmd.to_string()),
        };
    }
    if let Some(reason) = inner.strip_prefix("not run:") {
        let reason = reason.trim();
        if !reason.is_empty() {
            return Mark::NotRun(reason.to_string());
        }
    }
    Mark::Unmarked
}

/// The shell blocks of one page's text, each with its marker.
fn shell_blocks(file: &str, text: &str) -> Vec<Block> {
    let lines: Vec<&str> = text.lines().collect();
    let mut blocks = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let trimmed = lines[i].trim_start();
        let Some(info) = trimmed.strip_prefix("```") else {
            i += 1;
            continue;
        };
        let lang = info.split_whitespace().next().unwrap_or("").to_string();
        let open = i;
        let mut close = open + 1;
        while close < lines.len() && lines[close].trim() != "```" {
            close += 1;
        }
        if SHELL_LANGS.contains(&lang.as_str()) {
            let mark = lines[..open]
                .iter()
                .rev()
                .find(|l| !l.trim().is_empty())
                .map_or(Mark::Unmarked, |l| parse_mark(l));
            let body = lines[open + 1..close.min(lines.len())].join("\n");
            blocks.push(Block {
                file: file.to_string(),
                line: open + 1,
                lang,
                body,
                mark,
            });
        }
        i = close + 1;
    }
    blocks
}

/// The script a block runs: its text, or in a `console` block the commands
/// after `$ ` with their continuation lines (the rest is output).
fn script_of(block: &Block) -> String {
    let text = match &block.mark {
        Mark::Variant(cmd) => cmd.clone(),
        _ if block.lang == "console" => {
            let mut out = Vec::new();
            let mut continuing = false;
            for l in block.body.lines() {
                if let Some(cmd) = l.strip_prefix("$ ") {
                    out.push(cmd.to_string());
                    continuing = cmd.trim_end().ends_with('\\');
                } else if continuing {
                    out.push(l.to_string());
                    continuing = l.trim_end().ends_with('\\');
                }
            }
            out.join("\n")
        }
        _ => block.body.clone(),
    };
    text.replace("cargo run --release --", "puma-mpc")
        .replace("target/release/puma-mpc", "puma-mpc")
}

/// Problems of the blocks that cannot be run as they stand: unmarked ones.
fn unmarked(blocks: &[Block]) -> Vec<String> {
    blocks
        .iter()
        .filter(|b| b.mark == Mark::Unmarked)
        .map(|b| {
            format!(
                "{}:{}: a ```{} block with neither `<!-- docs-check: … -->` nor `<!-- not run: REASON -->` above it",
                b.file, b.line, b.lang
            )
        })
        .collect()
}

/// A scratch directory for one block: copies of the repository's inputs
/// (`data/`, `experiments/`, `examples/`, `tests/fixtures/`, 4 MB), so
/// that a documented command that writes beside its inputs (`study` into
/// `experiments/results/`) cannot touch the checkout, and `bin/puma-mpc`,
/// a link to this build's binary.
fn scratch_dir(root: &Path) -> tempfile::TempDir {
    let tmp = tempfile::tempdir().unwrap();
    for dir in ["data", "experiments", "examples", "tests/fixtures"] {
        copy_tree(&root.join(dir), &tmp.path().join(dir));
    }
    std::fs::create_dir(tmp.path().join("bin")).unwrap();
    std::os::unix::fs::symlink(BIN, tmp.path().join("bin/puma-mpc")).unwrap();
    tmp
}

fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_tree(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// Runs one block; `Err` says why it failed, naming its file and line.
fn run_block(block: &Block, root: &Path) -> Result<Duration, String> {
    let tmp = scratch_dir(root);
    let script = script_of(block).replace("{tmp}", tmp.path().to_str().unwrap());
    let path = format!(
        "{}:{}",
        tmp.path().join("bin").display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let started = Instant::now();
    let mut child = Command::new("sh")
        .args(["-e", "-c", &script])
        .current_dir(tmp.path())
        .env("PATH", path)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("{}:{}: cannot start sh: {e}", block.file, block.line))?;
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > BLOCK_TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            return Err(format!(
                "{}:{}: still running after {} s: give it a shorter `<!-- docs-check: … -->` variant",
                block.file,
                block.line,
                BLOCK_TIMEOUT.as_secs()
            ));
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    if status.success() {
        return Ok(started.elapsed());
    }
    let mut stderr = String::new();
    use std::io::Read;
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    let tail: Vec<&str> = stderr.lines().rev().take(3).collect();
    let tail: Vec<&str> = tail.into_iter().rev().collect();
    Err(format!(
        "{}:{}: `{}` exited with {status}: {}",
        block.file,
        block.line,
        script.lines().next().unwrap_or(""),
        tail.join(" | ")
    ))
}

/// `README.md` and `docs/*.md`, as (name relative to the repository, path).
fn pages(root: &Path) -> Vec<(String, PathBuf)> {
    let mut pages = vec![("README.md".to_string(), root.join("README.md"))];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(root.join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    docs.sort();
    for p in docs {
        let name = format!("docs/{}", p.file_name().unwrap().to_str().unwrap());
        pages.push((name, p));
    }
    pages
}

/// The relative links of a page (`[text](target)`, `![alt](target)`) that
/// do not resolve to a file or directory beside it, as problems naming the
/// file and line. Web links, mail links and in-page anchors are not
/// followed; a `#fragment` after a path is dropped. Fenced code is skipped.
fn broken_links(file: &str, text: &str, dir: &Path) -> Vec<String> {
    let mut problems = Vec::new();
    let mut in_fence = false;
    for (n, line) in text.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            in_fence = !in_fence;
            continue;
        }
        if in_fence {
            continue;
        }
        let mut rest = line;
        while let Some(at) = rest.find("](") {
            let after = &rest[at + 2..];
            let Some(end) = after.find(')') else { break };
            let target = after[..end].split_whitespace().next().unwrap_or("");
            rest = &after[end..];
            let skip = ["http://", "https://", "mailto:", "#"];
            if target.is_empty() || skip.iter().any(|s| target.starts_with(s)) {
                continue;
            }
            let path = target.split('#').next().unwrap();
            if !dir.join(path).exists() {
                problems.push(format!(
                    "{file}:{}: link to `{target}`, which does not exist",
                    n + 1
                ));
            }
        }
    }
    problems
}

#[test]
fn every_shell_block_in_the_docs_is_run_or_marked_not_run() {
    let root = repo();
    let mut blocks = Vec::new();
    for (name, path) in pages(&root) {
        blocks.extend(shell_blocks(&name, &std::fs::read_to_string(path).unwrap()));
    }
    assert!(
        blocks.len() >= 10,
        "found only {} shell blocks: is the parser reading the pages?",
        blocks.len()
    );
    let mut problems = unmarked(&blocks);
    let to_run: Vec<&Block> = blocks
        .iter()
        .filter(|b| matches!(b.mark, Mark::Run | Mark::Variant(_)))
        .collect();
    let mut ran = 0;
    // Each block in its own scratch directory, so none sees another's files.
    let outcomes = map_in_parallel(&to_run, RUNNERS, |block| run_block(block, &root));
    for (block, outcome) in to_run.iter().zip(outcomes) {
        match outcome {
            Ok(took) => {
                ran += 1;
                eprintln!(
                    "{}:{}: ran in {:.2} s",
                    block.file,
                    block.line,
                    took.as_secs_f64()
                );
            }
            Err(problem) => problems.push(problem),
        }
    }
    eprintln!("docs check: {} shell blocks, {ran} run", blocks.len());
    assert!(problems.is_empty(), "\n{}", problems.join("\n"));
}

#[test]
fn every_relative_link_in_the_docs_resolves() {
    let root = repo();
    let mut problems = Vec::new();
    for (name, path) in pages(&root) {
        let text = std::fs::read_to_string(&path).unwrap();
        problems.extend(broken_links(&name, &text, path.parent().unwrap()));
    }
    assert!(problems.is_empty(), "\n{}", problems.join("\n"));
}

/// The checker itself: an unmarked block is reported with its line, a
/// marked one is not, and a marker without its command or reason counts as
/// none.
#[test]
fn an_unmarked_block_is_reported_and_a_marked_one_is_not() {
    let page = "\
# Title

```sh
puma-mpc simulate --ref data/steps.csv
```

<!-- not run: needs a robot on the network -->
```bash
puma-mpc run-hw --robot udp://robot:50560 --ref data/steps.csv
```

<!-- docs-check: puma-mpc --help -->

```console
$ puma-mpc simulate --ref data/steps.csv
RMS error ...
```

<!-- not run: -->
```sh
true
```

```rust
let not_a_shell_block = 1;
```
";
    let blocks = shell_blocks("synthetic.md", page);
    assert_eq!(blocks.len(), 4);
    assert_eq!(blocks[0].mark, Mark::Unmarked);
    assert_eq!(
        blocks[1].mark,
        Mark::NotRun("needs a robot on the network".into())
    );
    assert_eq!(blocks[2].mark, Mark::Variant("puma-mpc --help".into()));
    assert_eq!(blocks[3].mark, Mark::Unmarked);
    let problems = unmarked(&blocks);
    assert_eq!(problems.len(), 2, "{problems:?}");
    assert!(
        problems[0].starts_with("synthetic.md:3: "),
        "{}",
        problems[0]
    );
    assert!(
        problems[1].starts_with("synthetic.md:20: "),
        "{}",
        problems[1]
    );
}

/// A console block runs its `$ ` lines, not its output; `cargo run` is the
/// built binary.
#[test]
fn a_console_block_runs_its_commands_only() {
    let page = "<!-- docs-check: run -->\n```console\n$ cargo run --release -- simulate \\\n    --ref data/steps.csv\nRMS error [mrad]  0.96\n$ puma-mpc --help\nUsage: ...\n```\n";
    let blocks = shell_blocks("synthetic.md", page);
    assert_eq!(
        script_of(&blocks[0]),
        "puma-mpc simulate \\\n    --ref data/steps.csv\npuma-mpc --help"
    );
}

/// A run block that exits non-zero is reported with its file and line, and
/// one that succeeds is not.
#[test]
fn a_failing_run_block_is_reported() {
    let page = "<!-- docs-check: puma-mpc simulate --no-such-flag -->\n```sh\npuma-mpc simulate\n```\n\n<!-- docs-check: run -->\n```sh\npuma-mpc --help\n```\n";
    let blocks = shell_blocks("synthetic.md", page);
    let failed = run_block(&blocks[0], &repo()).unwrap_err();
    assert!(failed.starts_with("synthetic.md:2: "), "{failed}");
    assert!(failed.contains("--no-such-flag"), "{failed}");
    run_block(&blocks[1], &repo()).unwrap();
}

/// A relative link to a missing file is reported; web links, anchors and
/// links inside code blocks are not followed.
#[test]
fn a_link_to_a_missing_file_is_reported() {
    let root = repo();
    let page = "[ok](docs/protocol.md) [anchor](#top) [web](https://example.org/x)\n\
                ![img](docs/img/tracking.png) and [gone](docs/no-such-page.md#part)\n\
                ```sh\n[not](a-link.md)\n```\n";
    let problems = broken_links("synthetic.md", page, &root);
    assert_eq!(
        problems,
        vec!["synthetic.md:2: link to `docs/no-such-page.md#part`, which does not exist"]
    );
}
