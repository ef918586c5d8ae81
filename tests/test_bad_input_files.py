"""Bad input files, generated from seeds: each is answered by one error line and exit code 2, quickly.

One generator per family of bad input: encodings, nesting depth, size and YAML bombs, inputs that
used to be accepted silently, and includes (cycles through symlinks, confinement, parameters in
paths). Every case runs the ``vexm`` command line in-process; the bombs run in a forked child whose
memory is capped, so a regression fails the test instead of eating the machine.
"""

from __future__ import annotations

import codecs
import contextlib
import gzip
import io
import multiprocessing
import os
import random
import re
import resource
import time
from pathlib import Path

import pytest

from vexm_bt import trees
from vexm_bt.cli import EXIT_BAD_INPUT, EXIT_OK, main
from vexm_bt.errors import VexmError
from vexm_bt.planning import pddl
from vexm_bt.planning.language import load_language
from vexm_bt.planning.session import PlanningSession

ROOT = Path(__file__).resolve().parents[1]
LAB = ROOT / "domains" / "pddl" / "lab"
DOMAIN = LAB / "domain.pddl"
PROBLEM = LAB / "problems" / "bring-cup-table.pddl"
SHIPPED_TREES = sorted((ROOT / "trees").glob("*.yaml"))
HEADER = f"domain: {DOMAIN}\nproblem: {PROBLEM}\n"
CHECK = "check: {atoms: '(on cup table)'}"
SECONDS = 10.0  # per case; the cases below take well under a second each once the PDDL is read

_SESSIONS: dict[tuple, PlanningSession] = {}
_PROBLEMS: dict[tuple, object] = {}
_real_read_problem = pddl.read_problem


@pytest.fixture(autouse=True)
def read_pddl_once(monkeypatch):
    """Parse each PDDL pair once for the module (about a second each): these tests are about the files around it."""

    def session(domain, problem, **kwargs):
        key = (str(domain), str(problem), tuple(sorted(kwargs.items())))
        if key not in _SESSIONS:
            _SESSIONS[key] = PlanningSession(domain, problem, **kwargs)
        return _SESSIONS[key]

    def read_problem(domain, problem):  # keyed by content: the language cases copy the same domain around
        key = (Path(domain).read_bytes(), Path(problem).read_bytes())
        if key not in _PROBLEMS:
            _PROBLEMS[key] = _real_read_problem(domain, problem)
        return _PROBLEMS[key]

    monkeypatch.setattr(trees, "PlanningSession", session)
    monkeypatch.setattr(pddl, "read_problem", read_problem)
    for name in ("VEXM_MAX_FILE_BYTES", "VEXM_MAX_YAML_NODES", "VEXM_MAX_DEPTH"):
        monkeypatch.delenv(name, raising=False)


def vexm(capsys, *argv: str) -> tuple[int, str, float]:
    start = time.monotonic()
    code = main([str(a) for a in argv])
    seconds = time.monotonic() - start
    _, err = capsys.readouterr()
    return code, err, seconds


def assert_bad(capsys, argv, *words: str, line: int | None = None, any_of: tuple[str, ...] = ()) -> str:
    """``vexm ARGV`` exits 2 with one error line holding ``words`` (and ``file:line:`` when given)."""
    code, err, seconds = vexm(capsys, *argv)
    assert "Traceback" not in err
    assert code == EXIT_BAD_INPUT, err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("vexm: error: "), err
    assert seconds < SECONDS, (seconds, lines[0])
    for word in words:
        assert str(word) in lines[0], (word, lines[0])
    if any_of:
        assert any(word in lines[0] for word in any_of), (any_of, lines[0])
    if line is not None:
        assert f":{line}: " in lines[0], (line, lines[0])
    return lines[0]


def lab_tree(tree: Path) -> str:
    """A shipped tree's text with its PDDL paths made absolute, so a copy anywhere still finds them."""
    return tree.read_text(encoding="utf-8").replace("../domains", str(ROOT / "domains"))


def cases(seed: int, n: int) -> list[random.Random]:
    """``n`` generators, one per case, each seeded from ``seed`` and its index (a failure names its case)."""
    return [random.Random(seed * 1000 + i) for i in range(n)]


# ---------------------------------------------------------------- 1. encodings and truncations

LATIN_WORDS = ["café", "Größe", "naïve", "señal", "déjà", "Ærø", "façade", "½ tasse"]
# Each encodes a text to bytes that are not UTF-8 and says what the error line must contain.
ENCODINGS = {
    "latin-1": lambda text: (text.encode("latin-1"), "UTF-8"),
    "cp1252": lambda text: ((text.replace("é", "é “quoted”")).encode("cp1252"), "UTF-8"),
    "utf-16": lambda text: (text.encode("utf-16"), "UTF-16"),
    "utf-16-be-bom": lambda text: (codecs.BOM_UTF16_BE + text.encode("utf-16-be"), "UTF-16"),
    "utf-32": lambda text: (text.encode("utf-32"), "UTF-32"),
    "utf-16-le-no-bom": lambda text: (text.encode("utf-16-le"), "NUL byte"),
    "gzip": lambda text: (gzip.compress(text.encode("utf-8")), "gzip"),
}


def with_non_ascii_comment(text: str, rng: random.Random) -> tuple[str, int]:
    """``text`` with a comment of accented words on a random line; the text and that line's number."""
    lines = text.splitlines(keepends=True)
    at = rng.randrange(len(lines) + 1)
    comment = "# " + " ".join(rng.sample(LATIN_WORDS, 2)) + "\n"  # never parsed: the bytes fail first
    return "".join(lines[:at] + [comment] + lines[at:]), at + 1


def corrupt(data: bytes, rng: random.Random) -> tuple[bytes, int, int]:
    """One byte 0x80-0xff put at a random place between ASCII bytes: never UTF-8 there. Bytes, offset, line."""
    at = rng.randrange(len(data) + 1)
    bad = bytes([rng.randrange(0x80, 0x100)])
    out = data[:at] + bad + data[at:]
    return out, at, out.count(b"\n", 0, at) + 1


def bad_bytes(text: str, rng: random.Random) -> tuple[bytes, tuple[str, ...], int | None]:
    """The file's bytes, words one of which the error must hold, and the line it must name (or None)."""
    kind = rng.choice([*ENCODINGS, "byte", "byte", "cut-multibyte", "binary"])
    if kind in ("latin-1", "cp1252"):
        text, line = with_non_ascii_comment(text, rng)
        data, word = ENCODINGS[kind](text)
        return data, (word,), line
    if kind in ENCODINGS:
        data, word = ENCODINGS[kind](text)
        return data, (word,), 1
    if kind == "byte":
        data, at, line = corrupt(text.encode("utf-8"), rng)
        return data, (f"byte offset {at}",), line
    if kind == "cut-multibyte":  # a UTF-8 file cut inside a character (a copy that stopped short)
        text, line = with_non_ascii_comment(text, rng)
        data = text.encode("utf-8")
        starts = [i for i, b in enumerate(data) if b >= 0xC0]
        cut = rng.choice(starts)
        return data[: cut + 1], (f"byte offset {cut}",), data.count(b"\n", 0, cut) + 1
    data = rng.randbytes(rng.randrange(64, 4096))
    return data, ("UTF-8", "not text"), None


def test_tree_files_that_are_not_utf8(capsys, tmp_path):
    for i, rng in enumerate(cases(1, 30)):
        source = rng.choice(SHIPPED_TREES)
        data, words, line = bad_bytes(lab_tree(source), rng)
        path = tmp_path / f"case{i}.yaml"
        path.write_bytes(data)
        command = rng.choice([["tree", path], ["run", path, "--rate", "0", "--quiet", "--log", tmp_path / f"log{i}"]])
        assert_bad(capsys, command, f"{path}:", any_of=words, line=line)


def test_included_tree_files_that_are_not_utf8(capsys, tmp_path):
    for i, rng in enumerate(cases(2, 8)):
        inner = tmp_path / f"inner{i}.yaml"
        data, words, line = bad_bytes(f"root:\n  {CHECK}\n", rng)
        inner.write_bytes(data)
        outer = tmp_path / f"outer{i}.yaml"
        outer.write_text(HEADER + f"root:\n  sequence:\n    children:\n      - include: {{file: {inner.name}}}\n")
        assert_bad(capsys, ["tree", outer], f"{inner}:", any_of=words, line=line)


def test_pddl_and_language_files_that_are_not_utf8(capsys, tmp_path):
    for i, rng in enumerate(cases(3, 24)):
        folder = tmp_path / f"case{i}"
        (folder / "problems").mkdir(parents=True)
        files = {"domain": folder / "domain.pddl", "problem": folder / "problems" / PROBLEM.name,
                 "language": folder / "language.yaml"}
        for name, path in files.items():
            path.write_bytes({"domain": DOMAIN, "problem": PROBLEM, "language": LAB / "language.yaml"}[name].read_bytes())
        target = rng.choice(["domain", "problem", "language"])
        data, words, line = bad_bytes(files[target].read_text(encoding="utf-8"), rng)
        files[target].write_bytes(data)
        if target != "language" and rng.random() < 0.5:
            command = ["run", "--domain", files["domain"], "--problem", files["problem"], "--rate", "0", "--quiet",
                       "--log", tmp_path / f"log{i}"]
        else:
            command = ["plan", files["domain"], files["problem"]]
        assert_bad(capsys, command, f"{files[target]}:", any_of=words, line=line)


def test_truncated_trees(capsys, tmp_path):
    """Any cut of a shipped tree short of its end is an error, and never a traceback."""
    for i, rng in enumerate(cases(4, 30)):
        text = lab_tree(rng.choice(SHIPPED_TREES))
        cut = rng.randrange(0, text.rindex('"'))  # past the last quote the tree is whole
        path = tmp_path / f"case{i}.yaml"
        path.write_text(text[:cut])
        assert_bad(capsys, ["tree", path], f"{path}")


def test_truncated_pddl(capsys, tmp_path):
    for i, rng in enumerate(cases(5, 2)):  # two: each costs the PDDL reader a second or two
        target = rng.choice([DOMAIN, PROBLEM])
        text = target.read_text(encoding="utf-8")
        path = tmp_path / f"case{i}.pddl"
        path.write_text(text[: rng.randrange(text.index("(define") + 1, text.rindex(")"))])
        domain, problem = (path, PROBLEM) if target == DOMAIN else (DOMAIN, path)
        assert_bad(capsys, ["plan", domain, problem], f"{path}")


def test_corrupted_language_files(tmp_path):
    """Cut, holed or shuffled, a language file loads or is one error line: never an AttributeError."""
    session = trees.PlanningSession(DOMAIN, PROBLEM)
    actions = {a.name: [f"?{p.name}" for p in a.parameters] for a in session.actions.values()}
    text = (LAB / "language.yaml").read_text(encoding="utf-8")
    errors = 0
    for i, rng in enumerate(cases(16, 60)):
        at, length = rng.randrange(len(text)), rng.randint(1, 30)
        corrupted = rng.choice([text[:at], text[:at] + text[at + length :], text[:at] + text[at + length :] + text[at : at + length]])
        folder = tmp_path / f"case{i}"
        folder.mkdir()
        (folder / "language.yaml").write_text(corrupted)
        try:
            load_language(folder / "domain.pddl", set(session.fluents), actions)
        except VexmError as exc:
            errors += 1
            assert "\n" not in str(exc) and str(exc).startswith(str(folder / "language.yaml")), str(exc)
    assert errors > 10  # the generator does make bad files


def test_a_utf8_byte_order_mark_is_accepted(capsys, tmp_path):
    path = tmp_path / "bom.yaml"
    path.write_bytes(codecs.BOM_UTF8 + (HEADER + f"root:\n  {CHECK}\n").encode("utf-8"))
    code, err, _ = vexm(capsys, "tree", path)
    assert code == EXIT_OK, err


# ---------------------------------------------------------------- 2. nesting depth


def nested_flow(depth: int, rng: random.Random) -> str:
    wrappers = [("{sequence: {children: [", "]}}"), ("{selector: {children: [", "]}}"),
                ("{retry: {attempts: 2, child: ", "}}"), ("{timeout: {seconds: 5, child: ", "}}")]
    chosen = [rng.choice(wrappers) for _ in range(depth)]
    return "root: " + "".join(o for o, _ in chosen) + "{" + CHECK + "}" + "".join(c for _, c in reversed(chosen)) + "\n"


def nested_block(depth: int) -> str:
    lines, indent = ["root:"], 1
    for _ in range(depth):
        lines += ["  " * indent + "retry:", "  " * (indent + 1) + "attempts: 1", "  " * (indent + 1) + "child:"]
        indent += 2
    return "\n".join([*lines, "  " * indent + CHECK]) + "\n"


def test_deep_nesting(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("VEXM_MAX_YAML_NODES", "1000000")  # the alias chains would hit the node bound first
    for i, rng in enumerate(cases(6, 30)):
        style = rng.choice(["flow", "block", "aliases", "recursive-alias"])
        path = tmp_path / f"case{i}.yaml"
        line = None
        if style == "flow":
            path.write_text(HEADER + nested_flow(rng.randint(100, 3000), rng))
            line = 3
        elif style == "block":  # block YAML grows with the square of its depth: 100-500 stays under the size bound
            depth = rng.choice([rng.randint(100, 126), rng.randint(127, 500)])  # below 127 YAML's own bound is not hit
            path.write_text(HEADER + nested_block(depth))
            line = 3 + 1 + 3 * 64 if 2 * depth + 4 <= 256 else None  # the 65th retry, when YAML's own bound is not first
        elif style == "aliases":  # each alias wraps the previous one: shallow text, deep tree
            depth = rng.randint(100, 3000)
            chain = "".join(f"  - &l{k} {{retry: {{attempts: 1, child: *l{k - 1}}}}}\n" for k in range(1, depth))
            path.write_text(HEADER + f"description:\n  - &l0 {{{CHECK}}}\n{chain}root: *l{depth - 1}\n")
        else:  # an alias inside the node it names: a cycle, as deep as you walk it
            depth = rng.randint(0, 40)
            body = "{sequence: {children: [" * depth + "*top" + "]}}" * depth
            path.write_text(HEADER + f"root: &top {{sequence: {{children: [{{{CHECK}}}, {body}]}}}}\n")
        words = ("recursive alias",) if style == "recursive-alias" else ("nested more than",)
        assert_bad(capsys, ["tree", path], f"{path}:", *words, line=line)


def test_deep_include_chains(capsys, tmp_path):
    for i, rng in enumerate(cases(7, 6)):
        length = rng.randint(65, 200)
        folder = tmp_path / f"case{i}"
        folder.mkdir()
        for k in range(length):
            nxt = f"root:\n  include: {{file: c{k + 1}.yaml}}\n" if k + 1 < length else f"root:\n  {CHECK}\n"
            (folder / f"c{k}.yaml").write_text((HEADER if k == 0 else "") + nxt)
        # depth counts across files: the 65th behaviour is the include at the root of c64.yaml
        assert_bad(capsys, ["tree", folder / "c0.yaml"], f"{folder / 'c64.yaml'}:2: ", "nested more than 64")


def test_the_depth_bound_can_be_raised_to_its_ceiling(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("VEXM_MAX_DEPTH", "150")
    path = tmp_path / "deep.yaml"
    path.write_text(HEADER + nested_flow(149, random.Random(8)))
    code, err, _ = vexm(capsys, "tree", path)
    assert code == EXIT_OK, err
    monkeypatch.setenv("VEXM_MAX_DEPTH", "151")
    assert_bad(capsys, ["tree", path], "VEXM_MAX_DEPTH='151'")


# ---------------------------------------------------------------- 3. size and YAML bombs (child process)

MEMORY_HEADROOM = 1 << 30  # address space the child may add: the bombs used to take 1 to 2.4 GB
RSS_GROWTH_BOUND_KB = 200 << 10  # what the child may add to the memory it was forked with


def _status_kb(field: str) -> int:
    return int(next(line for line in Path("/proc/self/status").read_text().splitlines() if line.startswith(field)).split()[1])


def _run_capped(argvs: list[list[str]], pipe) -> None:
    """In a forked child (the imports and the read PDDL come along): every case under a memory cap."""
    cap = (_status_kb("VmSize:") << 10) + MEMORY_HEADROOM
    resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    rss_start = _status_kb("VmRSS:")
    out = []
    for argv in argvs:
        err = io.StringIO()
        start = time.monotonic()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                code = main(argv)
            except BaseException as exc:  # a MemoryError is the failure this test looks for
                code = repr(exc)
        out.append({"argv": argv, "code": code, "err": err.getvalue(), "s": time.monotonic() - start})
    growth = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss_start
    pipe.send({"cases": out, "rss_growth_kb": growth})


def billion_laughs(rng: random.Random) -> str:
    width, levels = rng.randint(5, 12), rng.randint(7, 12)  # 5**7 nodes and up: far past the node bound
    lines = [f"l0: &l0 [{', '.join(['lol'] * width)}]"]
    for k in range(1, levels):
        lines.append(f"l{k}: &l{k} [{', '.join([f'*l{k - 1}'] * width)}]")
    return HEADER + "description:\n" + "".join(f"  {line}\n" for line in lines) + f"root: {{sequence: {{children: *l{levels - 1}}}}}\n"


def big_text(rng: random.Random, size: int) -> str:
    kind = rng.choice(["comments", "string", "list"])
    if kind == "comments":
        return HEADER + f"root: {{{CHECK}}}\n" + ("# " + "x" * 77 + "\n") * (size // 80)
    if kind == "string":
        return HEADER + "name: " + "y" * size + f"\nroot: {{{CHECK}}}\n"
    return HEADER + "description: [" + "1, " * (size // 3) + f"1]\nroot: {{{CHECK}}}\n"


def test_size_and_bombs_bounded_in_time_and_memory(tmp_path):
    argvs, expected = [], []
    kinds = ["laughs", "big-tree", "many-nodes", "include-bomb", "big-pddl", "big-language"] * 2 + ["laughs", "big-tree"]
    random.Random(9).shuffle(kinds)
    for i, (rng, kind) in enumerate(zip(cases(9, len(kinds)), kinds, strict=True)):
        path = tmp_path / f"case{i}.yaml"
        if kind == "laughs":
            path.write_text(billion_laughs(rng))
            argv, words = ["tree", path], "expands to more than"
        elif kind == "big-tree":
            path.write_text(big_text(rng, rng.randint(2_100_000, 6_000_000)))
            argv, words = ["run", path, "--quiet", "--log", tmp_path / f"log{i}"], "larger than 2000000 bytes"
        elif kind == "many-nodes":  # under the size bound, past the node bound
            path.write_text(HEADER + "description: [" + "1, " * rng.randint(30_000, 600_000) + f"1]\nroot: {{{CHECK}}}\n")
            argv, words = ["tree", path], "expands to more than 20000 nodes"
        elif kind == "include-bomb":  # each file small, together too many nodes
            inner = tmp_path / f"inner{i}.yaml"
            inner.write_text("root:\n  sequence:\n    children:\n" + f"      - {{{CHECK}}}\n" * rng.randint(300, 900))
            children = f"      - include: {{file: {inner.name}}}\n" * rng.randint(100, 400)
            path.write_text(HEADER + "root:\n  sequence:\n    children:\n" + children)
            argv, words, path = ["tree", path], "expands to more than", inner  # where the budget runs out
        elif kind == "big-pddl":
            path = tmp_path / f"case{i}.pddl"
            path.write_text(PROBLEM.read_text() + ";" + "z" * rng.randint(2_100_000, 6_000_000) + "\n")
            argv, words = ["plan", DOMAIN, path], "larger than"
        else:  # a language file that is a bomb beside a good domain
            folder = tmp_path / f"case{i}"
            folder.mkdir()
            (folder / "domain.pddl").write_bytes(DOMAIN.read_bytes())
            (folder / "language.yaml").write_text(billion_laughs(rng).replace(HEADER, ""))
            path = folder / "language.yaml"
            argv, words = ["plan", folder / "domain.pddl", PROBLEM], "expands to more than"
        argvs.append([str(a) for a in argv])
        expected.append((path, words))
    context = multiprocessing.get_context("fork")
    receive, send = context.Pipe(duplex=False)
    child = context.Process(target=_run_capped, args=(argvs, send))
    child.start()
    try:
        deadline = time.monotonic() + 180
        while not receive.poll(0.2):
            assert child.is_alive(), f"the child died, exit code {child.exitcode}"
            assert time.monotonic() < deadline, "the bomb cases did not finish in 180 s"
        report = receive.recv()
    finally:
        child.kill()
        child.join()
    for case, (path, words) in zip(report["cases"], expected, strict=True):
        assert case["code"] == EXIT_BAD_INPUT, case
        assert "Traceback" not in case["err"] and len(case["err"].splitlines()) == 1, case
        assert f"{path}" in case["err"] and words in case["err"], case
        assert case["s"] < SECONDS, case
    assert report["rss_growth_kb"] < RSS_GROWTH_BOUND_KB, report["rss_growth_kb"]


def test_the_size_bound_names_its_variable_and_can_be_raised(capsys, tmp_path, monkeypatch):
    path = tmp_path / "tree.yaml"
    path.write_text(HEADER + f"root: {{{CHECK}}}\n" + "# padding\n" * 300)
    monkeypatch.setenv("VEXM_MAX_FILE_BYTES", "1000")
    assert_bad(capsys, ["tree", path], "larger than 1000 bytes", "VEXM_MAX_FILE_BYTES=4000")
    monkeypatch.setenv("VEXM_MAX_FILE_BYTES", "10000")
    code, err, _ = vexm(capsys, "tree", path)
    assert code == EXIT_OK, err


# ---------------------------------------------------------------- 4. what used to be accepted silently


def misspell(word: str, rng: random.Random) -> str:
    while True:
        i = rng.randrange(len(word))
        edit = rng.choice(["drop", "swap", "insert", "replace"])
        if edit == "drop":
            out = word[:i] + word[i + 1 :]
        elif edit == "swap" and i + 1 < len(word):
            out = word[:i] + word[i + 1] + word[i] + word[i + 2 :]
        else:
            letter = rng.choice("abcdefghijklmnopqrstuvwxyz_")
            out = word[:i] + letter + word[i + (edit == "replace") :]
        if out not in ("default", "choices"):
            return out


def test_misspelt_or_extra_parameter_fields(capsys, tmp_path):
    for i, rng in enumerate(cases(10, 24)):
        lines = lab_tree(rng.choice(SHIPPED_TREES)).splitlines()
        at = rng.choice([n for n, text in enumerate(lines) if "{default:" in text])
        if rng.random() < 0.6:
            field = rng.choice(["default", "choices"])
            key = misspell(field, rng)
            lines[at] = lines[at].replace(f"{field}:", f"{key}:", 1)
        else:
            key = "".join(rng.choice("abcdefghij") for _ in range(rng.randint(2, 9)))
            lines[at] = lines[at].replace("{default:", f"{{{key}: 1, default:", 1)
        path = tmp_path / f"case{i}.yaml"
        path.write_text("\n".join(lines) + "\n")
        assert_bad(capsys, ["tree", path], f"has no field '{key}'", line=at + 1)


BAD_NUMBERS = ["nan", "NaN", "inf", "-inf", "Infinity", "1e999", "-1e999", "-1", "-0.5", "0", "0.0", "-0"]


def test_non_finite_or_non_positive_timeouts_and_attempts(capsys, tmp_path):
    for i, rng in enumerate(cases(11, 24)):
        value = rng.choice(BAD_NUMBERS)
        if rng.random() < 0.25:
            value = f"'{value}'" if rng.random() < 0.5 else f'"{value}"'  # quoted: the same text to float()
        kind, field = rng.choice([("timeout", "seconds"), ("retry", "attempts")])
        path = tmp_path / f"case{i}.yaml"
        path.write_text(HEADER + f"root:\n  sequence:\n    children:\n      - {kind}:\n          {field}: {value}\n"
                        f"          child: {{{CHECK}}}\n")
        assert_bad(capsys, ["tree", path], f"{path}:7: ", f"{field} must be a positive")


def test_a_problem_for_another_domain(capsys, tmp_path):
    text = PROBLEM.read_text(encoding="utf-8")
    for i, rng in enumerate(cases(12, 16)):
        name = "".join(rng.choice("abcdefghijklmnopqrstuvwxyz-") for _ in range(rng.randint(1, 12))).strip("-") or "x"
        if name == "lab":
            name = "lab2"
        path = tmp_path / f"case{i}.pddl"
        path.write_text(re.sub(r"\(:domain\s+\S+\)", f"(:domain {name})", text, count=1))
        line = next(n for n, row in enumerate(path.read_text().splitlines(), 1) if "(:domain" in row)
        if rng.random() < 0.5:
            assert_bad(capsys, ["plan", DOMAIN, path], f"{path}:{line}: ", f"for domain '{name}'", "defines domain 'lab'")
        else:
            tree = tmp_path / f"case{i}.yaml"
            tree.write_text(f"domain: {DOMAIN}\nproblem: {path}\nroot:\n  {CHECK}\n")
            assert_bad(capsys, ["tree", tree], f"{path}:{line}: ", f"for domain '{name}'")


# ---------------------------------------------------------------- 5. includes: symlink loops, confinement, paths


def test_symlink_loops(capsys, tmp_path):
    for i, rng in enumerate(cases(13, 12)):
        folder = tmp_path / f"case{i}"
        folder.mkdir()
        ring = [folder / f"link{k}.yaml" for k in range(rng.randint(1, 5))]
        for k, link in enumerate(ring):
            link.symlink_to(ring[(k + 1) % len(ring)].name)
        entry = rng.choice(ring)
        if rng.random() < 0.5:
            assert_bad(capsys, ["tree", entry], f"{entry}:", "symbolic links")
        else:
            tree = folder / "tree.yaml"
            tree.write_text(HEADER + f"root:\n  sequence:\n    children:\n      - include: {{file: {entry.name}}}\n")
            assert_bad(capsys, ["tree", tree], f"{entry}:", "symbolic links")


def outside_target(rng: random.Random, folder: Path, outside: Path) -> str:
    """An include path that leads out of ``folder``, written one of the ways people (or attackers) write it."""
    way = rng.choice(["absolute", "dotdot", "mixed", "symlink"])
    if way == "absolute":
        return rng.choice(["/etc/passwd", "/etc/hostname", str(outside / "other.yaml")])
    if way == "dotdot":
        return "../" * rng.randint(1, 12) + rng.choice(["etc/passwd", f"{outside.name}/other.yaml"])
    if way == "mixed":
        return f"sub/{'../' * rng.randint(2, 6)}{outside.name}/other.yaml"
    link = folder / f"link{rng.randrange(10**6)}.yaml"
    link.symlink_to(outside / "other.yaml")  # inside by name, outside in fact
    return link.name


def test_includes_stay_in_the_tree_folder_unless_allowed(capsys, tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "other.yaml").write_text(f"root:\n  {CHECK}\n")
    for i, rng in enumerate(cases(14, 20)):
        folder = tmp_path / f"case{i}"
        (folder / "sub").mkdir(parents=True)
        target = outside_target(rng, folder, outside)
        tree = folder / "tree.yaml"
        tree.write_text(HEADER + f"root:\n  sequence:\n    children:\n      - include: {{file: '{target}'}}\n")
        command = rng.choice([["tree", tree], ["run", tree, "--rate", "0", "--quiet", "--log", tmp_path / f"log{i}"]])
        assert_bad(capsys, command, f"{tree}:6: ", "lies outside", "--allow-include")
        if os.path.realpath(folder / target) == os.path.realpath(outside / "other.yaml"):  # allowed, the same include reads it
            code, err, _ = vexm(capsys, "tree", tree, "--allow-include", outside)
            assert code == EXIT_OK, err


def test_parameters_that_become_paths_must_be_plain_names(capsys, tmp_path):
    tree = tmp_path / "tree.yaml"
    tree.write_text(f"params:\n  name: {{default: bring-cup-table}}\ndomain: {DOMAIN}\nproblem: {LAB}/problems/{{name}}.pddl\n"
                    f"root:\n  {CHECK}\n")
    pieces = ["..", "../", "/", "etc", "passwd", ".", "bring-cup-table", "~", "a b", "\\", "..\\..", "%2e"]
    for rng in cases(15, 24):
        value = "".join(rng.choice(pieces) for _ in range(rng.randint(1, 6)))
        if re.fullmatch(r"[A-Za-z0-9_-][A-Za-z0-9_.-]*", value):
            value = "../" + value
        assert_bad(capsys, ["tree", tree, "--param", f"name={value}"], f"{tree}:4: ", "plain name")
