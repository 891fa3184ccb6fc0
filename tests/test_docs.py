"""The README's and docs/'s examples work, and everything they name exists.

Every fenced block of README.md and docs/*.md says its language. Its ```bash / ```sh / ```console and ```python
blocks run, one after another, against one live server (:func:`tests.live.live_server`): the address the pages
use, ``http://127.0.0.1:8000``, becomes that server's, ``$URL`` is set to it, the working folder holds
``robots/`` (the pages' examples run "from the repository's root"), and every ``curl`` must answer 2xx. Two
markers, an HTML comment on the line just before a block, change that:

* ``<!-- answers: 422 -->``: the block runs, and every ``curl`` in it must answer that status instead;
* ``<!-- not run: why -->``: the block cannot run in a test (it installs the project, needs Docker or a cluster,
  starts a server that runs until stopped, runs the test suite itself). Each of its commands is checked instead
  (:func:`check_command`: ``kinserve`` flags parse, scripts and their flags, pytest paths and markers, pip
  extras, Dockerfile ports and volumes, manifests and compose files exist), and :func:`test_census` lists and
  counts these blocks, so none is skipped silently.

Throughout the pages (prose and blocks), every ``KINSERVE_*`` setting must be one of ``app.config.Settings``
(or a test-only variable the tests read), every API path one of the OpenAPI document's (or a route served
outside it: the page, ``/docs``, ``/metrics``, the stream), every repository path must exist, every relative
link must reach a file and a heading, every command named in a code span must pass :func:`check_command`, and
the configuration table must list every setting with its default.
"""

from __future__ import annotations

import contextlib
import glob
import io
import json
import os
import re
import shlex
import subprocess
import sys
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest
from starlette.routing import Mount, Route, WebSocketRoute

from app.cli import parser as kinserve_parser
from app.config import Settings

from .live import LiveServer, live_server

ROOT = Path(__file__).resolve().parents[1]
PAGES = ["README.md", *sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "docs").glob("*.md"))]
DOCS_URL = "http://127.0.0.1:8000"  # the address the pages' examples use; replaced by the test server's
SHELL = {"bash", "sh", "console"}
PYTHON = {"python"}
SHOWN = {"text", "json"}  # shown, never run: diagrams, messages, answers
MARKER = re.compile(r"<!--\s*(not run|answers):\s*(.*?)\s*-->")
# The blocks marked `<!-- not run: … -->`, counted: a new one (or one fewer) is a change to look at.
NOT_RUN_BLOCKS = 10
# KINSERVE_* variables the pages name that are not settings of the service: the tests', CI's and the benches'
TEST_VARIABLES = {
    "KINSERVE_REQUIRE_BROWSER", "KINSERVE_REQUIRE_S3", "KINSERVE_REQUIRE_CORE", "KINSERVE_REQUIRE_NODE", "KINSERVE_RTB_PATH",
    "KINSERVE_ARTIFACTS", "KINSERVE_TEST_PORTS", "KINSERVE_SMOKE_IMAGE",
}
# Absolute paths the pages name that are folders of a container or a host, not HTTP paths
FILESYSTEM = ("/data", "/tmp", "/var/", "/srv/")
REPO_PREFIXES = ("app/", "kinserve/", "tests/", "bench/", "scripts/", "deploy/", "robots/", "src/", "docs/", ".ci/")
REPO_FILES = {"Dockerfile", "compose.yaml", "compose.scale.yaml", "setup.py", "pyproject.toml", "README.md"}
# Commands that need no check of their own (their arguments are not the project's)
GENERIC = {"cd", "echo", "export", "mkdir", "cat", "ls", "chown", "apt-get", "sleep", "true", "wrk"}
METHODS = {"GET", "POST", "PUT", "PATCH", "DELETE", "HEAD"}


@dataclass(frozen=True)
class Block:
    page: str
    line: int  # of the opening fence, 1-based
    lang: str
    code: str
    not_run: str | None  # why, for a block marked `<!-- not run: why -->`
    answers: int | None  # the status every curl must answer, for `<!-- answers: N -->`

    @property
    def id(self) -> str:
        return f"{self.page}:{self.line}"


def read(page: str) -> str:
    return (ROOT / page).read_text(encoding="utf-8")


@cache
def page_blocks(page: str) -> tuple[Block, ...]:
    lines = read(page).splitlines()
    found: list[Block] = []
    i = 0
    while i < len(lines):
        opening = re.match(r"^(`{3,}|~{3,})(.*)$", lines[i])
        if opening is None:
            i += 1
            continue
        fence, lang = opening.group(1), opening.group(2).strip()
        end = next((j for j in range(i + 1, len(lines)) if lines[j].startswith(fence)), None)
        assert end is not None, f"{page}:{i + 1}: a fenced block that is never closed"
        marker = MARKER.fullmatch(lines[i - 1].strip()) if i > 0 else None
        not_run = marker.group(2) if marker and marker.group(1) == "not run" else None
        answers = int(marker.group(2)) if marker and marker.group(1) == "answers" else None
        found.append(Block(page, i + 1, lang, "\n".join(lines[i + 1 : end]), not_run, answers))
        i = end + 1
    return tuple(found)


def all_blocks() -> list[Block]:
    return [b for page in PAGES for b in page_blocks(page)]


def prose(page: str) -> str:
    """The page without its fenced blocks and HTML comments."""
    text = read(page)
    text = re.sub(r"^(`{3,}|~{3,}).*?^\1[^\n]*$", "", text, flags=re.S | re.M)
    return re.sub(r"<!--.*?-->", "", text, flags=re.S)


def code_spans(page: str) -> list[str]:
    """The page's inline code spans (a span may wrap onto the next line, never over a blank one)."""
    return [" ".join(s.split()) for s in re.findall(r"`([^`]+?)`", prose(page)) if "\n\n" not in s]


RUN_SHELL = [b for b in all_blocks() if b.lang in SHELL and b.not_run is None]
RUN_PYTHON = [b for b in all_blocks() if b.lang in PYTHON and b.not_run is None]
NOT_RUN = [b for b in all_blocks() if b.not_run is not None]


# ---------------------------------------------------------------------------------------------- what exists


@cache
def settings_variables() -> set[str]:
    return {f"KINSERVE_{name.upper()}" for name in Settings.model_fields}


@cache
def pyproject() -> dict:
    return tomllib.loads(read("pyproject.toml"))


@cache
def markers() -> set[str]:
    return {m.split(":")[0].strip() for m in pyproject()["tool"]["pytest"]["ini_options"]["markers"]}


@cache
def routes() -> tuple[tuple[str, frozenset[str]], ...]:
    """Every path the service answers, with its methods: the OpenAPI document's, then those served outside it."""
    import tempfile

    from app.main import create_app

    app = create_app(Settings(data_dir=Path(tempfile.mkdtemp(prefix="kinserve-docs-"))))
    found = [(path, frozenset(m.upper() for m in ops)) for path, ops in app.openapi()["paths"].items()]

    def walk(items: list) -> Iterator[tuple[str, frozenset[str]]]:
        for r in items:
            inner = getattr(r, "original_router", None)
            if inner is not None:
                yield from walk(inner.routes)
            elif isinstance(r, Mount):
                yield f"{r.path}/{{path}}", frozenset({"GET", "HEAD"})
            elif isinstance(r, WebSocketRoute):
                yield r.path, frozenset({"GET"})
            elif isinstance(r, Route):
                yield r.path, frozenset(r.methods or ())

    known = {p for p, _ in found}
    found += [(p, m) for p, m in walk(app.routes) if p not in known]
    return tuple(found)


def is_param(segment: str) -> bool:
    return bool(re.fullmatch(r"\{[^}]*\}|<[^>]*>|\$\w+|\$\{\w+\}", segment))


def path_matches(doc: list[str], template: list[str]) -> bool:
    for k, t in enumerate(template):
        if k >= len(doc):
            return False
        if doc[k] in ("…", "*") or (t == "{path}" and k == len(template) - 1):
            return True  # the rest of the path
        if is_param(t):
            continue
        if is_param(doc[k]) or doc[k] != t:
            return False
    return len(doc) == len(template)


def api_path_problem(path: str, method: str | None) -> str | None:
    """None when ``path`` (as a page writes it: ``/robots/{id}/fk``, ``/robots/ur5/jacobian``, the short ``/ik``)
    is a path the service answers (with ``method``, when given), else what is wrong."""
    path = path.split("?")[0].split("#")[0]
    doc = [s for s in path.strip("/").split("/") if s]
    tops = {t.strip("/").split("/")[0] for t, _ in routes()}
    candidates = []
    for template, methods in routes():
        segments = [s for s in template.strip("/").split("/") if s]
        # a short form (`/fk`, `/ik`) is the literal end of a path
        if path_matches(doc, segments) or (doc and doc[0] not in tops and segments[-len(doc) :] == doc):
            candidates.append((template, methods))
    if not candidates:
        return f"{path}: no such path in the OpenAPI document or the app's routes"
    if method is not None:
        allowed = set().union(*(m for _, m in candidates))
        if "GET" in allowed:
            allowed.add("HEAD")
        if method not in allowed:
            return f"{method} {path}: the path answers {sorted(allowed)}"
    return None


def repo_path_problem(token: str) -> str | None:
    token = token.strip("(),;:'\"").rstrip(".")
    if not (token.startswith(REPO_PREFIXES) or token in REPO_FILES) or re.search(r"[<{…$]", token):
        return None
    if glob.glob(str(ROOT / token)) or (ROOT / token).exists():
        return None
    return f"{token}: no such file or folder in the repository"


# ---------------------------------------------------------------------------------------------- commands


def strip_comments(code: str) -> str:
    """``code`` without its comments: a ``#`` that starts a word outside quotes, to the end of its line (bash's rule;
    a comment may hold quotes and parentheses of its own)."""
    out: list[str] = []
    quote = None
    k = 0
    while k < len(code):
        c = code[k]
        if quote is None and c == "#" and (k == 0 or code[k - 1] in " \t\n;&|("):
            while k < len(code) and code[k] != "\n":
                k += 1
            continue
        if c == "\\" and quote != "'" and k + 1 < len(code):
            out.append(code[k : k + 2])
            k += 2
            continue
        if c in "'\"" and quote in (None, c):
            quote = None if quote else c
        out.append(c)
        k += 1
    return "".join(out)


def shell_commands(code: str, console: bool = False) -> list[list[str]]:
    """The simple commands of a shell text, each as its words: split at newlines, ``;``, ``&&``, ``||``, ``|``,
    ``&`` and parentheses (so ``$(…)`` is a command of its own), comments and redirection targets left out."""
    if console:
        code = "\n".join(line[2:] for line in code.splitlines() if line.startswith("$ "))
    lexer = shlex.shlex(strip_comments(code).replace("\\\n", " "), posix=True, punctuation_chars="();<>|&\n")
    lexer.whitespace = " \t\r"
    lexer.whitespace_split = True
    lexer.commenters = ""  # comments are gone already
    commands: list[list[str]] = [[]]
    redirect = False
    for token in lexer:
        if token and set(token) <= set("();<>|&\n"):
            if set(token) <= set("<>"):
                redirect = True
                continue
            commands.append([])
            continue
        if redirect:
            redirect = False
            continue
        commands[-1].append(token)
    return [c for c in commands if c]


def check_command(words: list[str]) -> list[str]:
    """What is wrong with one simple command of the pages (an empty list: nothing)."""
    problems: list[str] = []
    while words and re.match(r"^[A-Za-z_][A-Za-z0-9_]*=", words[0]):
        name = words.pop(0).split("=")[0]
        if name.startswith("KINSERVE_") and name not in settings_variables() | TEST_VARIABLES:
            problems.append(f"{name}: not a setting (app/config.py) nor a test variable")
    if not words:
        return problems
    command, args = words[0], words[1:]
    if command in GENERIC or words[0] in {".", "source"}:
        return problems
    if command == "kinserve":
        if "--help" in args or "-h" in args:
            return problems
        try:
            with contextlib.redirect_stderr(io.StringIO()):
                kinserve_parser().parse_args(args)
        except SystemExit:
            problems.append(f"kinserve {' '.join(args)}: not what `kinserve --help` accepts")
    elif command == "curl":
        problems += check_curl(args)
    elif command in ("python", "python3"):
        problems += check_python(args)
    elif command == "pip":
        problems += check_pip(args)
    elif command == "bash":
        if not args or not (ROOT / args[0]).is_file():
            problems.append(f"bash {' '.join(args)}: no such script")
    elif command in ("docker", "podman"):  # podman builds the same Dockerfile (with --format docker)
        problems += check_docker(args)
    elif command == "kubectl":
        if args[:2] != ["apply", "-f"] or len(args) != 3 or not (ROOT / args[2]).exists():
            problems.append(f"kubectl {' '.join(args)}: expected `kubectl apply -f <a folder or file of the repository>`")
    elif command == "kubernetes-validate":
        paths = [a for a in args if "/" in a]
        problems += [f"kubernetes-validate: {a} matches nothing" for a in paths if not glob.glob(str(ROOT / a))]
    else:
        problems.append(f"{command}: a command tests/test_docs.py does not know how to check (teach check_command)")
    return problems


def check_curl(args: list[str]) -> list[str]:
    method = None
    sends = False
    problems = []
    for k, a in enumerate(args):
        if a in ("-X", "--request") and k + 1 < len(args):
            method = args[k + 1].upper()
        if a in ("-d", "--data", "--data-binary", "-F", "--form"):
            sends = True
        if a == "-I":
            method = "HEAD"
    for a in args:
        url = re.match(r"^(?:\$URL|\$\{URL\}|https?://[^/\s]+)(/[^\s]*)?$", a)
        if url:
            problem = api_path_problem(url.group(1) or "/", method or ("POST" if sends else "GET"))
            if problem:
                problems.append(problem)
    return problems


def check_python(args: list[str]) -> list[str]:
    if args[:2] == ["-m", "venv"]:
        return []
    if args[:2] == ["-m", "pip"]:
        return check_pip(args[2:])
    if args[:2] in (["-m", "zipfile"], ["-m", "tarfile"]):  # archives made of the repository's files
        return [p for p in map(repo_path_problem, args[2:]) if p]
    if args[:1] == ["-c"] and len(args) > 1:
        try:
            compile(args[1], "<python -c>", "exec")
        except SyntaxError as e:
            return [f"python -c: {e}"]
        return []
    if args[:2] == ["-m", "pytest"]:
        problems = []
        rest = args[2:]
        k = 0
        while k < len(rest):
            a = rest[k]
            if a in ("-m", "-k"):
                if a == "-m":
                    words = set(re.findall(r"[A-Za-z_]\w*", rest[k + 1])) - {"and", "or", "not"}
                    problems += [f"pytest -m: no marker {w!r} (pyproject.toml)" for w in words - markers()]
                k += 2
                continue
            if not a.startswith("-") and not (ROOT / a.split("::")[0]).exists():
                problems.append(f"pytest {a}: no such test path")
            k += 1
        return problems
    if args and args[0].endswith(".py"):
        script = ROOT / args[0]
        if not script.is_file():
            return [f"python {args[0]}: no such script"]
        text = script.read_text(encoding="utf-8")
        return [f"{args[0]} {a}: the script has no such flag" for a in args[1:] if a.startswith("--") and f'"{a.split("=")[0]}"' not in text]
    return [f"python {' '.join(args)}: a form tests/test_docs.py does not know how to check"]


def check_pip(args: list[str]) -> list[str]:
    if not args or args[0] != "install":
        return [f"pip {' '.join(args)}: only `pip install` is checked"]
    extras = set(pyproject()["project"]["optional-dependencies"])
    problems = []
    skip = False
    for a in args[1:]:
        if skip:
            skip = False
            continue
        if a in ("--target", "-t", "-r"):
            skip = True
            continue
        spec = re.fullmatch(r"(\.|kinserve)(?:\[([\w,]+)\])?", a)
        if spec and spec.group(2):
            problems += [f"pip install {a}: no extra {e!r} in pyproject.toml" for e in spec.group(2).split(",") if e not in extras]
    return problems


@cache
def dockerfile() -> str:
    return read("Dockerfile")


def check_docker(args: list[str]) -> list[str]:
    problems = []
    if args[:1] == ["build"]:
        if "--format" in args and args[args.index("--format") + 1] != "docker":
            problems.append("podman build: --format docker keeps the Dockerfile's HEALTHCHECK (OCI images have none)")
        if args[-1] != "." or not (ROOT / "Dockerfile").is_file():
            problems.append("docker build: expected the repository's root as the context")
    elif args[:1] == ["run"]:
        for k, a in enumerate(args[:-1]):
            value = args[k + 1]
            if a in ("-p", "--publish") and f"EXPOSE {value.split(':')[-1]}" not in dockerfile():
                problems.append(f"docker run -p {value}: the image exposes no such port")
            if a in ("-v", "--volume") and f"KINSERVE_DATA_DIR={value.split(':')[-1]}" not in dockerfile():
                problems.append(f"docker run -v {value}: the image keeps its robots elsewhere")
            if a in ("-e", "--env"):
                problems += check_command([value, "true"])
    elif args[:1] == ["compose"]:
        rest = args[1:]
        file = "compose.yaml"
        if rest[:1] == ["-f"]:
            file, rest = rest[1], rest[2:]
        if not (ROOT / file).is_file():
            problems.append(f"docker compose: no {file}")
        if rest[:1] not in (["up"], ["down"], ["ps"], ["logs"]):
            problems.append(f"docker compose {' '.join(rest)}: not checked")
    else:
        problems.append(f"docker {' '.join(args)}: not checked")
    return problems


def block_problems(block: Block) -> list[str]:
    if block.lang in PYTHON:
        try:
            compile(block.code, block.id, "exec")
        except SyntaxError as e:
            return [f"{block.id}: {e}"]
        return []
    return [f"{block.id}: {p}" for words in shell_commands(block.code, block.lang == "console") for p in check_command(words)]


# ---------------------------------------------------------------------------------------------- the pages


def test_every_block_says_its_language_and_every_marker_sits_on_a_block() -> None:
    problems = []
    for b in all_blocks():
        if b.lang not in SHELL | PYTHON | SHOWN:
            problems.append(f"{b.id}: a block in {b.lang or 'no language'}; use one of {sorted(SHELL | PYTHON | SHOWN)}")
        if (b.not_run is not None or b.answers is not None) and b.lang not in SHELL | PYTHON:
            problems.append(f"{b.id}: a marker on a block that is never run")
    for page in PAGES:
        lines = read(page).splitlines()
        for k, line in enumerate(lines):
            if MARKER.fullmatch(line.strip()) and not (k + 1 < len(lines) and lines[k + 1].startswith(("```", "~~~"))):
                problems.append(f"{page}:{k + 1}: a marker that is not on the line just before a block")
            elif line.lstrip().startswith("<!--") and re.search("not run|answers", line) and not MARKER.fullmatch(line.strip()):
                problems.append(f"{page}:{k + 1}: a malformed marker (write `<!-- not run: why -->`)")
    assert not problems, "\n".join(problems)


def test_census() -> None:
    """Every block is run, shown, or marked not run with its reason: listed here, and counted."""
    listing = "\n".join(f"  {b.id} ({b.lang}): not run: {b.not_run}" for b in NOT_RUN)
    print(f"\n{len(RUN_SHELL)} shell and {len(RUN_PYTHON)} Python blocks run; {len(NOT_RUN)} not run:\n{listing}")
    assert all(b.not_run for b in NOT_RUN), "a `not run` marker needs its reason"
    assert len(NOT_RUN) == NOT_RUN_BLOCKS, (
        f"{len(NOT_RUN)} blocks are marked not run, NOT_RUN_BLOCKS says {NOT_RUN_BLOCKS}: run the new ones, or count "
        f"them here if they cannot run\n{listing}"
    )
    assert RUN_SHELL and RUN_PYTHON


@pytest.mark.parametrize("block", NOT_RUN, ids=lambda b: b.id)
def test_a_block_not_run_is_checked_command_by_command(block: Block) -> None:
    assert shell_commands(block.code, block.lang == "console") or block.lang in PYTHON
    assert not block_problems(block), "\n".join(block_problems(block))


def test_the_readme_keeps_the_test_commands() -> None:
    """.ci/run runs "the README's test command": the README's must stay `python -m pytest`, beside the quick one."""
    readme = [words for b in page_blocks("README.md") if b.lang in SHELL for words in shell_commands(b.code)]
    assert ["python", "-m", "pytest"] in readme
    assert "`python -m pytest -m \"not slow\"`" in read("README.md")
    assert [line for line in read(".ci/run").splitlines() if re.search(r"\bpython -m pytest$", line)]


def test_settings_named_exist() -> None:
    named = {(page, n) for page in PAGES for n in re.findall(r"\bKINSERVE_[A-Z0-9_]*[A-Z0-9]", read(page))}
    unknown = sorted(f"{page}: {n}" for page, n in named if n not in settings_variables() | TEST_VARIABLES)
    assert not unknown, "not settings of app/config.py:\n" + "\n".join(unknown)
    files = [p for d in ("tests", "bench") for p in (ROOT / d).rglob("*.py") if p != Path(__file__).resolve()]
    sources = "".join(p.read_text(encoding="utf-8") for p in files) + read(".ci/run") + read("tests/docker_smoke.sh")
    unread = sorted(v for v in TEST_VARIABLES if v not in sources)
    assert not unread, f"test variables nothing reads: {unread}"


def test_the_configuration_table_lists_every_setting_with_its_default() -> None:
    rows = [line for line in read("docs/configuration.md").splitlines() if line.startswith("| `KINSERVE_")]
    listed: set[str] = set()
    problems = []
    for row in rows:
        names_cell, default_cell = (c.strip() for c in row.strip("|").split("|")[:2])
        names = re.findall(r"`(KINSERVE_[A-Z0-9_]+)`", names_cell)
        listed |= set(names)
        shown = re.sub(r"\s*\([^)]*\)", "", default_cell)
        if not re.fullmatch(r"`[^`]*`( / `[^`]*`)*", shown):
            continue  # a default said in words ("unset", "cores ÷ …", "`1` on two or more cores, else `0`")
        values = re.findall(r"`([^`]*)`", shown)
        for k, name in enumerate(names):
            field = Settings.model_fields.get(name.removeprefix("KINSERVE_").lower())
            if field is None:
                continue
            default = field.get_default(call_default_factory=True)
            if default is None:
                continue
            want = values[k] if len(values) == len(names) else values[0]
            if isinstance(default, bool):
                have = str(default).lower()
            elif isinstance(default, float) and default.is_integer():
                have = str(int(default))
            elif isinstance(default, list):
                have = json.dumps(default)
            else:
                have = str(default)
            if have != want:
                problems.append(f"{name}: the table says {want}, Settings says {have}")
    missing = sorted(settings_variables() - listed)
    assert not missing, f"settings missing from docs/configuration.md: {missing}"
    assert not sorted(listed - settings_variables()), "rows for settings that do not exist"
    assert not problems, "\n".join(problems)


def test_api_paths_named_exist() -> None:
    problems = []
    for page in PAGES:
        for span in code_spans(page):
            named = re.fullmatch(r"(?:([A-Z]+) )?(/[^\s`]*)", span)
            if named is None or named.group(2).startswith(FILESYSTEM) or (named.group(1) and named.group(1) not in METHODS):
                continue
            problem = api_path_problem(named.group(2), named.group(1))
            if problem:
                problems.append(f"{page}: {problem}")
    assert not problems, "\n".join(problems)


def test_repository_paths_named_exist() -> None:
    problems = [f"{page}: {p}" for page in PAGES for span in code_spans(page) for t in span.split() if (p := repo_path_problem(t))]
    assert not problems, "\n".join(problems)


def test_commands_named_in_the_text_are_checked() -> None:
    """A code span that is a command (`kinserve --port 8001`, `python bench/ik.py`, `docker compose up -d`…)
    passes the same checks as a block's; a bare flag (`--workers`) is kinserve's or a script's."""
    starts = r"(?:[A-Z_]+=\S+\s+)*(?:kinserve|python3?|bash|docker|kubectl|pip|kubernetes-validate)(?:\s|$)"
    flags = {o for a in kinserve_parser()._actions for o in a.option_strings}
    scripts = "".join(p.read_text(encoding="utf-8") for d in ("bench", "scripts") for p in (ROOT / d).rglob("*.py"))
    problems = []
    for page in PAGES:
        for span in code_spans(page):
            if re.match(starts, span) and (" " in span or span == "kinserve"):
                problems += [f"{page}: `{span}`: {p}" for words in shell_commands(span) for p in check_command(words)]
            elif re.fullmatch(r"--[a-z][a-z-]*", span) and span not in flags and f'"{span}"' not in scripts:
                problems.append(f"{page}: `{span}`: neither a kinserve flag nor a bench or script flag")
    assert not problems, "\n".join(problems)


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lowercase, markup and punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[`*_]|\[([^\]]*)\]\([^)]*\)", lambda m: m.group(1) or "", heading.strip().lower())
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def test_links_reach_a_page_and_a_heading() -> None:
    problems = []
    for page in PAGES:
        for target in re.findall(r"\]\(([^)\s]+)\)", prose(page)):
            if re.match(r"^[a-z]+:", target):
                continue
            file, _, anchor = target.partition("#")
            linked = (ROOT / page).parent / file if file else ROOT / page
            if not linked.exists():
                problems.append(f"{page}: ({target}): no such file")
                continue
            if anchor and linked.suffix == ".md":
                headings = [slug(h) for h in re.findall(r"^#+ (.*)$", prose(linked.relative_to(ROOT).as_posix()), flags=re.M)]
                if anchor not in headings:
                    problems.append(f"{page}: ({target}): no heading #{anchor} in {file or page}")
    assert not problems, "\n".join(problems)


def test_no_page_points_at_readme_sections_that_moved() -> None:
    """The README keeps the overview; the rest moved to docs/. Nothing in the code points at a README section."""
    sections = "Configuration|Conventions|Stream|Security|Scaling|Speed|Compiled|Layout|Errors|The page|Deployment|Dynamics"
    old = re.compile(rf"README(?:'s)?\s+[\"“]?({sections})")
    hits = []
    for folder in ("app", "kinserve", "tests", "bench", "deploy"):
        for p in (ROOT / folder).rglob("*"):
            if p.suffix in {".py", ".yaml", ".sh", ".js", ".md"} and "vendor" not in p.parts and p.is_file():
                hits += [f"{p.relative_to(ROOT)}: {m.group(0)}" for m in old.finditer(p.read_text(encoding="utf-8", errors="replace"))]
    hits += [f"Dockerfile: {m.group(0)}" for m in old.finditer(dockerfile())]
    assert not hits, "\n".join(hits)


# ---------------------------------------------------------------------------------------------- running them


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    # no IK or parse worker processes: nothing in the pages needs them, and the server starts faster without
    env = {"KINSERVE_IK_PROCESSES": "0", "KINSERVE_BODY_PARSERS": "0"}
    with live_server(tmp_path_factory.mktemp("docs-data"), env=env) as s:
        yield s


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("docs-cwd")
    (folder / "robots").symlink_to(ROOT / "robots")  # "run from the repository's root": robots/examples/…
    return folder


def block_env(url: str) -> dict[str, str]:
    env = {**os.environ, "URL": url, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])  # python3: this venv's
    return env


def addresses_problem(block: Block) -> str | None:
    """Runnable blocks reach the service through `$URL` (shell) or the docs' address (Python), nothing else."""
    if block.lang in SHELL:
        code = "\n".join(line for line in block.code.splitlines() if not line.lstrip().startswith("URL="))
        if re.search(r"localhost:|127\.0\.0\.1:|https?://", code):
            return f"{block.id}: a shell block names an address; use $URL (set once: URL={DOCS_URL})"
    else:
        others = [u for u in re.findall(r"https?://[^\s\"')]+", block.code) if not u.startswith(DOCS_URL)]
        if others:
            return f"{block.id}: the client connects to {others}; use {DOCS_URL}"
    return None


STATUS = "kinserve-docs-status"


@pytest.mark.parametrize("block", RUN_SHELL, ids=lambda b: b.id)
def test_shell_block(block: Block, server: LiveServer, workdir: Path) -> None:
    assert not addresses_problem(block), addresses_problem(block)
    assert not block_problems(block), "\n".join(block_problems(block))
    if block.answers is None:
        curl = 'curl() { command curl --fail-with-body --show-error "$@"; }'
    else:
        curl = f'curl() {{ command curl --write-out "%{{stderr}}{STATUS} %{{http_code}}\\n" "$@"; }}'
    script = f"set -euo pipefail\n{curl}\n{block.code.replace(DOCS_URL, server.url)}\n"
    done = subprocess.run(["bash", "-c", script], cwd=workdir, env=block_env(server.url), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"{block.id} failed ({done.returncode}):\n{done.stderr[-3000:]}\n{done.stdout[-3000:]}"
    if block.answers is not None:
        statuses = re.findall(rf"^{STATUS} (\d+)$", done.stderr, flags=re.M)
        assert statuses and set(statuses) == {str(block.answers)}, f"{block.id}: answered {statuses}, not {block.answers}"


@pytest.mark.parametrize("block", RUN_PYTHON, ids=lambda b: b.id)
def test_python_block(block: Block, server: LiveServer, workdir: Path) -> None:
    assert not addresses_problem(block), addresses_problem(block)
    code = block.code.replace(DOCS_URL, server.url)
    done = subprocess.run(
        [sys.executable, "-"], input=code, cwd=workdir, env=block_env(server.url), capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, f"{block.id} failed:\n{done.stderr[-4000:]}"
