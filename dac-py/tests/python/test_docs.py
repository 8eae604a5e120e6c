"""Every Python snippet and shell command of docs/python.md and of the
README's "From Python" section runs (commands in a tiny version)."""

import os
import pathlib
import re
import shlex
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[3]

# What a tiny version appends to each example script (the last flag wins).
TINY = {
    "examples/python/sac_pendulum.py": [
        "--steps", "600", "--initial-steps", "200", "--eval-every", "600",
        "--eval-episodes", "1", "--hidden", "16", "--batch-size", "32",
    ],
    "examples/python/benchmark.py": ["--quick"],
}


def blocks(text, lang):
    return re.findall(rf"```{lang}\n(.*?)```", text, flags=re.S)


def readme_section():
    text = (ROOT / "README.md").read_text()
    start = text.index("## From Python")
    end = text.find("\n## ", start + 1)
    return text[start:end if end > 0 else None]


def sources():
    return [("docs/python.md", (ROOT / "docs/python.md").read_text()), ("README.md", readme_section())]


SNIPPETS = [(name, i, code) for name, text in sources() for i, code in enumerate(blocks(text, "python"))]
COMMANDS = [
    (name, line.strip())
    for name, text in sources()
    for block in blocks(text, "sh")
    for line in block.splitlines()
    if line.strip() and not line.strip().startswith("#")
]


def test_the_docs_have_snippets_and_commands():
    assert len(SNIPPETS) >= 6 and len(COMMANDS) >= 4


@pytest.mark.parametrize("name,index,code", SNIPPETS, ids=[f"{n}#{i}" for n, i, _ in SNIPPETS])
def test_python_snippet_runs(name, index, code, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exec(compile(code, f"{name} snippet {index}", "exec"), {"__name__": "__doc_snippet__"})


@pytest.mark.parametrize("name,line", COMMANDS, ids=[c for _, c in COMMANDS])
def test_command_runs(name, line, tmp_path):
    words = shlex.split(line)
    if words[0] == "./scripts/setup.sh" or words[0] == "./scripts/python-setup.sh":
        # What dac-cli/tests/python_package.rs ran to build this very venv.
        assert (ROOT / words[0]).is_file()
        return
    if words[0] == "source":
        assert words[1].endswith("bin/activate")
        return
    assert words[0] == "python", f"{name}: teach test_docs.py to run {line!r}"
    script = words[1]
    assert script in TINY, f"{name}: no tiny version of {script}"
    subprocess.run(
        [sys.executable, str(ROOT / script), *words[2:], *TINY[script]],
        check=True, cwd=tmp_path, capture_output=True,
    )
