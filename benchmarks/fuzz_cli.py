"""The long run of the command-line fuzzer (tests/hardening/test_cli_fuzz.py): fresh random cases
(not the CI's derandomized ones), many more of them.

    python benchmarks/fuzz_cli.py [--examples 400] [--seed N]

Runs the same properties as CI (never a traceback, never a file outside the output folder
changed, every refusal one line naming the bad value or file) under the ``cli-fuzz-long``
Hypothesis profile and prints the pytest summary; exit code is pytest's.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    ap.add_argument("--examples", type=int, default=400, help="examples per property (default 400)")
    ap.add_argument("--seed", type=int, help="Hypothesis seed (default: a fresh one)")
    args = ap.parse_args()
    env = {
        **os.environ,
        "TEACHBOT_FUZZ_PROFILE": "cli-fuzz-long",
        "TEACHBOT_FUZZ_EXAMPLES": str(args.examples),
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "osmesa"),
        "PYOPENGL_PLATFORM": os.environ.get("PYOPENGL_PLATFORM", "osmesa"),
    }
    cmd = [
        sys.executable,
        "-m",
        "pytest",
        str(ROOT / "tests/hardening/test_cli_fuzz.py"),
        "-q",
        "-p",
        "no:cacheprovider",
    ]
    if args.seed is not None:
        cmd += [f"--hypothesis-seed={args.seed}"]
    return subprocess.call(cmd, env=env, cwd=ROOT)


if __name__ == "__main__":
    sys.exit(main())
