#!/usr/bin/env python3
"""The layering figures of the workspace (docs/architecture.md), measured from the source.

    tools/layers.py            # every figure, as text
    tools/layers.py --json     # the same as JSON (for comparing two checkouts)

It reads the production source of each crate (`src/` of model, wire, shared, plant, controller,
bridge and the launcher; `#[cfg(test)]` modules, comments and string literals are left out)
and prints:

(a) file-level import circles per crate: a file depends on another when it names a path into
    it (`crate::a::b`, `super::x`, in a `use` or inline). Edges between a module and one of its
    own ancestors (a child naming its parent's items, a parent re-exporting its child) are left
    out: they are the module tree itself. A circle is a strongly connected set of two or more
    files; each is listed with the edges that close it.
(b) hand-written matches on the model enum: `match` expressions with a `System::Car`,
    `System::FiveBar`, `System::Tree5` or `System::Tree3` arm outside the one dispatch (the
    `with_system!` macro), and the single-variant tests (`let System::X {..} = .. else`, `if let`, `matches!`) listed apart.
(c) the layer arrows: which of serde, toml, iceoryx2, clap (and zenoh, libc) appear under each
    crate in `cargo tree -p CRATE -e normal`.
(d) production lines per crate (non-blank lines that are not only a comment, outside
    `#[cfg(test)]` modules) and the 10 longest functions (lines from `fn` to its closing brace).
(e) code comments that cite a file outside the repository (`style.md` of the project brief,
    `shared/spec/`, `/work/`, `../shared`).

Exits 0; the figures are what it measured, not a verdict.
"""

import argparse
import json
import pathlib
import re
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
CRATES = {
    "funnelrt-model": "shared/model/src",
    "funnelrt-wire": "shared/wire/src",
    "funnelrt-runtime": "shared/runtime/src",
    "funnelrt-shared": "shared/src",
    "funnelrt-plant": "plant/src",
    "funnelrt-plant-process": "plant/process/src",
    "funnelrt-controller": "controller/src",
    "funnelrt-bridge": "bridge/src",
    "funnelrt": "src",
}
WATCHED_DEPENDENCIES = ["serde", "toml", "iceoryx2", "clap", "zenoh", "libc"]
OUTSIDE_CITATION = re.compile(r"\bstyle\.md|shared/spec/|/work/|\.\./shared")


def lex(text: str):
    """The code of a Rust file with comments and string/char literals blanked (same length,
    newlines kept), and the comments as (line, text) pairs."""
    out = list(text)
    comments = []
    i, n = 0, len(text)

    def blank(a, b):
        for k in range(a, b):
            if out[k] != "\n":
                out[k] = " "

    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            comments.append((text.count("\n", 0, i) + 1, text[i:j]))
            blank(i, j)
            i = j
        elif text.startswith("/*", i):
            depth, j = 1, i + 2
            while j < n and depth:
                if text.startswith("/*", j):
                    depth, j = depth + 1, j + 2
                elif text.startswith("*/", j):
                    depth, j = depth - 1, j + 2
                else:
                    j += 1
            comments.append((text.count("\n", 0, i) + 1, text[i:j]))
            blank(i, j)
            i = j
        elif (m := re.match(r'b?r(#*)"', text[i:])) and (i == 0 or not text[i - 1].isalnum()
                                                          and text[i - 1] != "_"):
            end = text.find('"' + m.group(1), i + m.end())
            j = n if end < 0 else end + 1 + len(m.group(1))
            blank(i + 1, j - 1)
            i = j
        elif c == '"':
            j = i + 1
            while j < n and text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            blank(i + 1, j)
            i = j + 1
        elif c == "'":
            # A char literal ('a', '\n', '\u{..}'), not a lifetime ('a without a closing quote).
            m = re.match(r"'(\\[^']*|[^'\\\n])'", text[i:])
            if m:
                blank(i + 1, i + m.end() - 1)
                i += m.end()
            else:
                i += 1
        else:
            i += 1
    return "".join(out), comments


def test_module_spans(code: str):
    """Character spans of `#[cfg(test)]` items (the test modules), to leave out."""
    spans = []
    for m in re.finditer(r"#\[cfg\(test\)\]\s*(pub\s+)?mod\s+\w+\s*\{", code):
        start, depth, j = m.start(), 1, m.end()
        while j < len(code) and depth:
            depth += {"{": 1, "}": -1}.get(code[j], 0)
            j += 1
        spans.append((start, j))
    return spans


def strip_spans(code: str, spans):
    out = list(code)
    for a, b in spans:
        for k in range(a, b):
            if out[k] != "\n":
                out[k] = " "
    return "".join(out)


def module_of(path: pathlib.Path, src: pathlib.Path):
    """The module path of a file: lib.rs/main.rs the root, a/mod.rs `a`, a/b.rs `a::b`."""
    rel = path.relative_to(src).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "mod" or (len(parts) == 1 and parts[0] in ("lib", "main")):
        parts = parts[:-1]
    return tuple(parts)


def crate_files(src: pathlib.Path):
    """The files of a crate's library (and binary root), keyed by module path; `src/bin/*` and
    `main.rs` are other crates that use the library by name, so they are left out of (a)."""
    files = {}
    for path in sorted(src.rglob("*.rs")):
        rel = path.relative_to(src)
        if rel.parts[0] == "bin" or rel.as_posix() == "main.rs" and (src / "lib.rs").exists():
            continue
        files[module_of(path, src)] = path
    return files


def resolve(segments, here, modules):
    """The file module named by a path that starts at `here` (the longest known prefix)."""
    best = None
    for k in range(len(segments) + 1):
        cand = tuple(segments[:k])
        if cand in modules:
            best = cand
    return best


PATH = re.compile(r"\b(crate|super|self)((?:\s*::\s*(?:\w+|\{))+)")


def use_paths(code: str):
    """Every path that starts with crate::, super:: or self:: (use trees expanded)."""
    out = []
    for m in re.finditer(r"\buse\s+((?:crate|super|self)\b[^;]*);", code):
        out.extend(expand_use(re.sub(r"\s+", "", m.group(1))))
    without_uses = re.sub(r"\buse\s+[^;]*;", " ", code)
    for m in re.finditer(r"\b(?:crate|super|self)(?:::\w+)+", re.sub(r"\s*::\s*", "::",
                                                                       without_uses)):
        out.append(m.group(0).split("::"))
    return out


def expand_use(tree: str, prefix=()):
    """`a::{b::C, d}` -> [[a, b, C], [a, d]]."""
    brace = tree.find("{")
    if brace < 0:
        return [list(prefix) + [s for s in tree.split("::") if s]]
    head = [s for s in tree[:brace].split("::") if s]
    inner = tree[brace + 1: tree.rfind("}")]
    parts, depth, cur = [], 0, ""
    for ch in inner:
        if ch == "," and depth == 0:
            parts.append(cur)
            cur = ""
            continue
        depth += {"{": 1, "}": -1}.get(ch, 0)
        cur += ch
    parts.append(cur)
    out = []
    for p in parts:
        if p.strip():
            out.extend(expand_use(p.strip(), tuple(prefix) + tuple(head)))
    return out


def absolute(segments, here, is_dir_module):
    """The path from the crate root of `segments` written in module `here`."""
    base = list(here)
    segs = list(segments)
    if segs[0] == "crate":
        return segs[1:]
    if segs[0] == "self":
        return base + segs[1:]
    while segs and segs[0] == "super":
        base = base[:-1]
        segs = segs[1:]
    return base + segs


def is_ancestor(a, b):
    return len(a) < len(b) and b[: len(a)] == a


def strongly_connected(nodes, edges):
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in nodes:
        if v not in index:
            visit(v)
    return out


def read_crate(src: pathlib.Path):
    """Per file: the production code (comments, literals and test modules blanked) and its
    comments."""
    files = {}
    for path in sorted(src.rglob("*.rs")):
        code, comments = lex(path.read_text())
        files[path] = (strip_spans(code, test_module_spans(code)), comments)
    return files


def circles(src: pathlib.Path, parsed):
    modules = crate_files(src)
    edges = {}
    for mod, path in modules.items():
        code = parsed[path][0]
        for segs in use_paths(code):
            target = resolve(absolute(segs, mod, path.name == "mod.rs"), mod, modules)
            if target is None or target == mod or is_ancestor(target, mod) or is_ancestor(mod, target):
                continue
            edges.setdefault(mod, set()).add(target)
    name = {m: modules[m].relative_to(ROOT).as_posix() for m in modules}
    out = []
    for comp in strongly_connected(list(modules), edges):
        inside = set(comp)
        arrows = sorted(f"{name[a]} -> {name[b]}" for a in comp for b in edges.get(a, ()) if b in inside)
        out.append({"files": [name[m] for m in comp], "edges": arrows})
    return out


ARM = re.compile(r"(\$crate::(?:\w+::)*)?\bSystem::(Car|FiveBar|Tree5|Tree3)\b")


def skip_balanced(code: str, j: int) -> int:
    """The index after the balanced group that starts at code[j] (or j if none starts there)."""
    while j < len(code) and code[j].isspace():
        j += 1
    if j < len(code) and code[j] in "({":
        close = {"(": ")", "{": "}"}[code[j]]
        open_, depth = code[j], 0
        while j < len(code):
            if code[j] == open_:
                depth += 1
            elif code[j] == close:
                depth -= 1
                if depth == 0:
                    return j + 1
            j += 1
    return j


def enclosing_brace(code: str, i: int) -> int:
    depth = 0
    for j in range(i - 1, -1, -1):
        if code[j] == "}":
            depth += 1
        elif code[j] == "{":
            if depth == 0:
                return j
            depth -= 1
    return -1


def model_matches(parsed):
    matches, tests = [], []
    for path, (code, _) in parsed.items():
        rel = path.relative_to(ROOT).as_posix()
        sites = {}
        for m in ARM.finditer(code):
            if m.group(1):
                continue  # the dispatch itself
            after = code[skip_balanced(code, m.end()):].lstrip()
            line = code.count("\n", 0, m.start()) + 1
            before = code[max(0, m.start() - 200): m.start()]
            if after.startswith("=>") or after.startswith("|"):
                brace = enclosing_brace(code, m.start())
                head = code[max(0, brace - 300): brace]
                if re.search(r"\bmatch\b[^{};]*$", head):
                    sites.setdefault(brace, line)
            elif re.search(r"(\blet|\bif\s+let|matches!\s*\([^;]*,)\s*\(?[^;=]*$", before) and (
                    after.startswith("=") or after.startswith(")") or after.startswith(",")):
                tests.append(f"{rel}:{line}")
        matches.extend(f"{rel}:{line}" for line in sorted(sites.values()))
    return sorted(matches), sorted(tests)


def dependency_arrows():
    out = {}
    for crate in CRATES:
        done = subprocess.run(["cargo", "tree", "-p", crate, "-e", "normal", "--prefix", "none",
                               "--offline"], cwd=ROOT, capture_output=True, text=True)
        if done.returncode != 0:
            out[crate] = f"cargo tree failed: {done.stderr.strip().splitlines()[-1:]}"
            continue
        names = {line.split(" ")[0] for line in done.stdout.splitlines() if line.strip()}
        out[crate] = [d for d in WATCHED_DEPENDENCIES if d in names]
    return out


def functions(code: str):
    """(name, first line, length in lines) of every `fn` with a body."""
    out = []
    for m in re.finditer(r"\bfn\s+(\w+)", code):
        j = m.end()
        depth = 0
        # The body's opening brace: the first `{` outside the signature's parentheses/brackets.
        while j < len(code):
            ch = code[j]
            if ch in "([<" and not (ch == "<" and code[j - 1] == "-"):
                depth += 1
            elif ch in ")]>" and not (ch == ">" and code[j - 1] in "-="):
                depth -= 1
            elif ch == ";" and depth <= 0:
                j = -1
                break
            elif ch == "{" and depth <= 0:
                break
            j += 1
        if j < 0 or j >= len(code):
            continue
        end = skip_balanced(code, j)
        first = code.count("\n", 0, m.start()) + 1
        last = code.count("\n", 0, end) + 1
        out.append((m.group(1), first, last - first + 1))
    return out


def lines_and_functions(parsed):
    lines, funcs = 0, []
    for path, (code, _) in parsed.items():
        lines += sum(1 for line in code.splitlines() if line.strip())
        rel = path.relative_to(ROOT).as_posix()
        funcs.extend((n, f"{rel}:{first}", length) for n, first, length in functions(code))
    return lines, funcs


def outside_citations(parsed):
    out = []
    for path, (_, comments) in parsed.items():
        rel = path.relative_to(ROOT).as_posix()
        for line, text in comments:
            for k, part in enumerate(text.splitlines()):
                if OUTSIDE_CITATION.search(part):
                    out.append(f"{rel}:{line + k}: {part.strip()}")
    return out


def measure():
    figures = {"circles": {}, "lines": {}, "longest_functions": [], "outside_citations": []}
    all_parsed, all_funcs = {}, []
    for crate, src in CRATES.items():
        parsed = read_crate(ROOT / src)
        all_parsed.update(parsed)
        figures["circles"][crate] = circles(ROOT / src, parsed)
        lines, funcs = lines_and_functions(parsed)
        figures["lines"][crate] = lines
        all_funcs.extend(funcs)
    figures["lines"]["total"] = sum(figures["lines"].values())
    all_funcs.sort(key=lambda f: (-f[2], f[1]))
    figures["longest_functions"] = [{"fn": n, "at": at, "lines": k} for n, at, k in all_funcs[:10]]
    figures["model_matches"], figures["model_variant_tests"] = model_matches(all_parsed)
    figures["outside_citations"] = outside_citations(all_parsed)
    figures["dependencies"] = dependency_arrows()
    return figures


def print_text(f):
    total = sum(len(c) for c in f["circles"].values())
    print(f"(a) file-level import circles: {total}")
    for crate, comps in f["circles"].items():
        for comp in comps:
            print(f"    {crate}: " + " <-> ".join(comp["files"]))
            for e in comp["edges"]:
                print(f"        {e}")
    print(f"(b) hand-written model matches outside with_system!: {len(f['model_matches'])}")
    for m in f["model_matches"]:
        print(f"    {m}")
    print(f"    single-variant tests (let-else, if let, matches!): {len(f['model_variant_tests'])}")
    for m in f["model_variant_tests"]:
        print(f"    {m}")
    print("(c) layer arrows (cargo tree -p CRATE -e normal):")
    for crate, deps in f["dependencies"].items():
        shown = deps if isinstance(deps, str) else (", ".join(deps) or "none of them")
        print(f"    {crate:22} {shown}")
    print("(d) production lines per crate:")
    for crate, n in f["lines"].items():
        print(f"    {crate:22} {n}")
    print("    10 longest functions:")
    for fn in f["longest_functions"]:
        print(f"    {fn['lines']:5}  {fn['fn']}  {fn['at']}")
    print(f"(e) code comments citing files outside the repository: {len(f['outside_citations'])}")
    for c in f["outside_citations"]:
        print(f"    {c}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()
    figures = measure()
    if args.json:
        print(json.dumps(figures, indent=2))
    else:
        print_text(figures)
    return 0


if __name__ == "__main__":
    sys.exit(main())
