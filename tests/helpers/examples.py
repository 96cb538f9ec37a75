"""Run the console examples of README.md and docs/*.md and compare their output.

An example is a line ``$ collabslam ...`` (or ``$ ls ...``, ``$ printf ...``) inside a fenced
block, continued by lines ending in ``\\``; the lines after it, up to the next ``$``, are
the output it shows (stdout and stderr together; a command shown without output is a
step whose output is not compared). Commands run in order, per file, in a
scratch folder that links ``scenarios/`` and ``maps/`` of the repository and ``../shared``,
so ``runs/...`` and ``docs/figures/...`` outputs go to the scratch folder. Other commands
(``nice python bench/...``) are not run.

Comparison, so that the examples can be shortened for people but not go stale:

- whitespace runs (line breaks included) count as one space, and the box-drawing
  characters of rich's tables are dropped, so wrapped lines and tables match;
- ``...`` stands for any text (within or across lines); a line that is only a remark in
  parentheses, ``(then the best hypotheses, ...)``, stands for any lines, and a remark at
  the end of a line after three spaces, ``   (stderr)`` or ``   (exit 3)``, is dropped;
- timings are masked on both sides: ``in 8.7 s``, ``; 1.2 s``, ``9.4 ms``,
  ``(35x real time)``, ``(34 frames/s)`` and JSON ``"time_s"``/``"wall_s"``/``"cpu_s"``.

``python -m tests.helpers.examples README.md docs/*.md`` runs them and lists each example
that differs (exit 1 if any); with ``-v`` it prints every command with its actual output
(to update a stale example).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
RUN = ("collabslam", "ls", "printf", "cat")

_TIMINGS = [
    (re.compile(r"(?<=\bin )\d+(\.\d+)? s\b"), "<T> s"),
    (re.compile(r"(?<=; )\d+(\.\d+)? s\b"), "<T> s"),
    (re.compile(r"\b\d+(\.\d+)? ms\b"), "<T> ms"),
    (re.compile(r"\(\d+x real time\)"), "(<T>x real time)"),
    (re.compile(r"\(\d+ frames/s\)"), "(<T> frames/s)"),
    (re.compile(r'"(time_s|wall_s|cpu_s)": [-+0-9.e]+'), r'"\1": <T>'),
]
_REMARK = re.compile(r"\s{3,}\([^()]*\)\s*$")


@dataclass
class Example:
    """One command of a doc and the output it shows."""

    source: str  # "README.md:61"
    command: str
    expected: list[str]

    @property
    def runs(self) -> bool:
        return self.command.split()[0] in RUN


def parse(path: Path) -> list[Example]:
    """The examples of a Markdown file, in order."""
    out: list[Example] = []
    lines = path.read_text(encoding="utf-8").splitlines()
    fenced, kind = False, ""
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.startswith("```"):
            fenced, kind = (not fenced), line[3:].strip()
            i += 1
            continue
        if fenced and kind not in ("bash", "python", "json", "yaml") and line.startswith("$ "):
            start = i
            command = line[2:]
            while command.endswith("\\") and i + 1 < len(lines):
                i += 1
                command = command[:-1] + " " + lines[i].strip()
            out.append(Example(f"{path.name}:{start + 1}", command.strip(), []))
        elif fenced and out and _in_block(lines, i):
            out[-1].expected.append(line)
        i += 1
    return out


def _in_block(lines: list[str], i: int) -> bool:
    """Whether line ``i`` follows a ``$`` line in the same fenced block."""
    for j in range(i - 1, -1, -1):
        if lines[j].startswith("```"):
            return False
        if lines[j].startswith("$ "):
            return True
    return False


def mask(text: str) -> str:
    for pattern, repl in _TIMINGS:
        text = pattern.sub(repl, text)
    return text


def pattern(expected: list[str]) -> re.Pattern[str]:
    """The regular expression the actual output must match in full (module docstring)."""
    parts: list[str] = []
    for line in expected:
        stripped = line.strip()
        if stripped.startswith("(") and stripped.endswith(")") or stripped == "...":
            parts.append("\0")
            continue
        parts.append(_REMARK.sub("", mask(line)).translate(_BOX))
    text = " ".join(" ".join(parts).split())
    regex = []
    for piece in re.split(r"(\.\.\.|\0)", text):
        if piece in ("...", "\0"):
            regex.append(".*?")
        elif piece.strip():
            regex.append(re.escape(piece.strip()))
    return re.compile(r"\s?".join(regex) if regex else "", re.DOTALL)


#: Box-drawing characters (U+2500..U+257F) of rich's tables: the docs show tables without
#: the boxes.
_BOX = {code: None for code in range(0x2500, 0x2580)}


def normalise(output: str) -> str:
    return " ".join(mask(output).translate(_BOX).split())


def scratch() -> Path:
    """A folder laid out like the repository for the examples (see module docstring)."""
    root = Path(tempfile.mkdtemp(prefix="examples-"))
    work = root / "repo"
    work.mkdir()
    for name in ("scenarios", "maps", "bench"):
        (work / name).symlink_to(REPO / name)
    (work / "docs" / "figures").mkdir(parents=True)
    shared = (REPO / ".." / "shared").resolve()
    if shared.exists():
        (root / "shared").symlink_to(shared)
    return work


def run(example: Example, cwd: Path) -> tuple[int, str]:
    """Run one command (a shell line) in ``cwd``; returns its exit code and output."""
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["COLUMNS"] = "100"
    env.pop("FORCE_COLOR", None)
    env["NO_COLOR"] = "1"
    proc = subprocess.run(
        example.command,
        shell=True,
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        timeout=600,
        check=False,
    )
    return proc.returncode, proc.stdout


def check(path: Path, *, verbose: bool = False) -> list[str]:
    """Run every example of ``path``; returns one message per mismatch."""
    cwd = scratch()
    problems = []
    for example in parse(path):
        if not example.runs:
            continue
        code, output = run(example, cwd)
        # a command shown without output is a step (its output is not compared)
        ok = not example.expected or pattern(example.expected).fullmatch(normalise(output))
        if verbose:
            print(
                f"{'ok  ' if ok else 'DIFF'} {example.source}: $ {example.command}  [exit {code}]"
            )
            print("     " + output.rstrip().replace("\n", "\n     "))
        if not ok:
            problems.append(
                f"{example.source}: $ {example.command}\n  shows:  "
                + " ".join(example.expected)
                + f"\n  prints: {output.strip()}"
            )
    return problems


if __name__ == "__main__":
    verbose = "-v" in sys.argv[1:]
    problems = []
    for name in (a for a in sys.argv[1:] if a != "-v"):
        problems += check(REPO / name, verbose=verbose)
    for problem in problems:
        print(problem)
    print(f"{len(problems)} examples differ from what the docs show")
    sys.exit(1 if problems else 0)
