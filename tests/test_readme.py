"""Every ```python block and every ``pursuit …`` command line of README.md runs as written.

The blocks run in document order in one temporary folder (relative outputs land there),
Python blocks sharing one namespace, so a later block may use what an earlier one made
(``obs``, ``runs/a2``). Command lines run at smoke size through :data:`SMOKE`, a table of
substitutions applied to each line before it runs (flag → smaller value); nothing else in
a line changes. A block that cannot run here (an optional extra, a GPU, a cluster) is
marked in the README by an HTML comment on the line right before its fence::

    <!-- readme-test: skip (why) -->

New blocks are picked up automatically.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path
from typing import Any

import pytest

from pursuit.cli import main

README = Path(__file__).resolve().parents[1] / "README.md"
SKIP = "<!-- readme-test: skip"
SMALL_TRAIN = [
    "--set",
    "train.num_envs=10",
    "--set",
    "train.batch_size=32",
    "--set",
    "train.buffer_size=2000",
    "--set",
    "train.warmup=200",
    "--set",
    "train.threads=1",
    "--no-progress",
]

#: (command, flag) → the smoke-size value that replaces the flag's value.
SMOKE: dict[tuple[str, str], str] = {
    ("train", "--episodes"): "20",
    ("train", "--preset"): "smoke",
    ("evaluate", "--episodes"): "8",
    ("rollout", "--episodes"): "2",
    ("reproduce", "--scale"): "smoke",
    ("reproduce", "--seeds"): "1",
    ("robustness", "--episodes"): "4",
    ("crossplay", "--episodes"): "4",
    # one process: a worker pool takes seconds to start, and tests/experiments holds the
    # rows of N workers to those of one
    ("robustness", "--workers"): "1",
    ("crossplay", "--workers"): "1",
    ("replay", "--episodes"): "1",
    ("train", "--seeds"): "0-1",
}
#: Experiments a reproduction line runs at smoke size: exp3 trains exp1's runs only.
SMOKE_EXPERIMENTS = ["exp3"]


def blocks() -> list[tuple[int, str, str]]:
    """(line number, language, code) of every fenced python/bash block not marked skip."""
    lines = README.read_text().splitlines()
    out, i = [], 0
    while i < len(lines):
        m = re.match(r"^```(\w+)\s*$", lines[i])
        if not m:
            i += 1
            continue
        start, lang = i, m.group(1)
        j = i + 1
        while not lines[j].startswith("```"):
            j += 1
        skipped = start > 0 and lines[start - 1].strip().startswith(SKIP)
        if lang in ("python", "bash") and not skipped:
            out.append((start + 1, lang, "\n".join(lines[start + 1 : j])))
        i = j + 1
    return out


def smoke_argv(line: str) -> list[str]:
    """A README command line (without ``pursuit``) at smoke size, per :data:`SMOKE`."""
    argv = shlex.split(line, comments=True)[1:]
    cmd = argv[0]
    for k, a in enumerate(argv[:-1]):
        if (cmd, a) in SMOKE:
            argv[k + 1] = SMOKE[(cmd, a)]
    if cmd == "train":
        argv += SMALL_TRAIN
    if cmd == "reproduce":
        k = next(i for i, a in enumerate(argv) if a.startswith("--"))
        argv = [cmd, *SMOKE_EXPERIMENTS, *argv[k:], "--no-progress"]
    if cmd == "compare":  # the committed results, wherever the test runs
        argv = [str(README.parent / a) if a.startswith("docs/") else a for a in argv]
    if cmd in ("evaluate", "rollout", "robustness", "crossplay", "replay") and (
        "--no-progress" not in argv
    ):
        argv.append("--no-progress")
    return argv


BLOCKS = blocks()


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("readme")


@pytest.fixture(scope="module")
def namespace() -> dict[str, Any]:
    return {"__name__": "readme"}


def test_the_readme_has_runnable_blocks() -> None:
    langs = [lang for _, lang, _ in BLOCKS]
    assert langs.count("python") >= 4 and langs.count("bash") >= 4
    assert SKIP in README.read_text()  # the marker works (the Ray line is marked)


@pytest.mark.parametrize(("line", "lang", "code"), BLOCKS, ids=[f"L{b[0]}" for b in BLOCKS])
def test_readme_block_runs_as_written(
    line: int, lang: str, code: str, workdir: Path, namespace: dict, monkeypatch
) -> None:
    monkeypatch.chdir(workdir)
    if lang == "python":
        exec(compile(code, f"README.md:{line}", "exec"), namespace)
        return
    for cmd in code.replace("\\\n", " ").splitlines():  # a trailing backslash continues
        if not cmd.startswith("pursuit "):
            continue  # make targets, comments
        argv = smoke_argv(cmd)
        assert main(argv) == 0, f"README.md:{line}: {cmd!r} (run as {argv})"


def test_no_doc_cites_a_file_users_do_not_have() -> None:
    root = README.parent
    files = [README, *root.glob("docs/*.md"), *root.glob("src/pursuit/**/*.py")]
    bad = [str(f.relative_to(root)) for f in files if "SPEC §" in f.read_text()]
    assert not bad, f"cite docs/spec.md §N, not SPEC §N: {bad}"


def exit_code_table(doc: Path) -> dict[int, str]:
    """The "meaning" column of ``doc``'s exit-code table (``| code | meaning | …``), by
    code, its Markdown code spans as plain text."""
    rows: dict[int, str] = {}
    lines = doc.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| code | meaning |"))
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[int(cells[0])] = cells[1].replace("`", "")
    return rows


@pytest.mark.parametrize("doc", [README, README.parent / "docs" / "reliability.md"])
def test_exit_code_tables_say_what_the_source_says(doc: Path) -> None:
    from pursuit.errors import EXIT_MEANINGS

    assert exit_code_table(doc) == dict(EXIT_MEANINGS)


def test_help_lists_every_exit_code_as_the_readme(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    for code, meaning in exit_code_table(README).items():
        assert f" {code} {meaning}" in text, code
