"""CPU seconds of `spinestudy --help` and of every subcommand's `--help`: a command must answer at once.

Each `--help` runs in a fresh process (as a user's would), several times; the figure is the median of
the child's user + system CPU time, which a busy machine inflates far less than wall time. Target: every
one at or under 0.5 s. The subcommands are those `spinestudy --help` lists, found by walking the click
group, so a new command is measured without editing this file.

    .venv/bin/python bench/cli.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

TARGET_CPU_S = 0.5
REPO = Path(__file__).resolve().parents[1]
# run from the checkout, not from bench/, whose render.py would shadow the render package
LIST_COMMANDS = """
import json, click
from spinestudy.cli import cli

def paths(group, prefix=()):
    out = [prefix]
    context = click.Context(group)
    for name in group.list_commands(context):
        command = group.get_command(context, name)
        out += paths(command, (*prefix, name)) if isinstance(command, click.Group) else [(*prefix, name)]
    return out

print(json.dumps(paths(cli)))
"""


def command_paths() -> list[tuple[str, ...]]:
    """Every command path of `spinestudy`: () for the group itself, then ("survey", "serve") and so on."""
    listed = subprocess.run([sys.executable, "-c", LIST_COMMANDS], cwd=REPO, capture_output=True, text=True, check=True)
    return [tuple(path) for path in json.loads(listed.stdout)]


def help_cpu_s(executable: str, path: tuple[str, ...]) -> float:
    """CPU seconds (user + system) of one `spinestudy PATH --help` in a new process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run([executable, *path, "--help"], check=True, stdout=subprocess.DEVNULL)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    executable = shutil.which("spinestudy", path=str(Path(sys.executable).parent)) or "spinestudy"
    env_note = f"PYTHONDONTWRITEBYTECODE={os.environ.get('PYTHONDONTWRITEBYTECODE', 'unset')}"
    print(f"median CPU of `--help` over {args.repeat} processes each ({env_note}); target <= {TARGET_CPU_S} s")
    worst = 0.0
    for path in command_paths():
        median = statistics.median(help_cpu_s(executable, path) for _ in range(args.repeat))
        worst = max(worst, median)
        flag = "" if median <= TARGET_CPU_S else "  OVER TARGET"
        print(f"  spinestudy {' '.join(path) + ' ' if path else ''}--help: {median:.3f} s{flag}")
    print(f"slowest: {worst:.3f} s")


if __name__ == "__main__":
    main()
