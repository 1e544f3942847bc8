"""Shared bootstrap of the oracles' virtual environment (requirements.txt beside this file).

`ensure_venv(script)` re-executes `script` inside SMSNAV_ORACLE_VENV (default
$CARGO_TARGET_DIR/oracle-venv), creating or refreshing it when requirements.txt changed.
"""

import os
import subprocess
import sys
import venv
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent


def ensure_venv(script: str) -> None:
    target = os.environ.get("CARGO_TARGET_DIR", str(REPO / "target"))
    env_dir = Path(os.environ.get("SMSNAV_ORACLE_VENV", Path(target) / "oracle-venv"))
    python = env_dir / "bin" / "python"
    if Path(sys.prefix).resolve() == env_dir.resolve():
        return
    stamp = env_dir / ".requirements"
    wanted = (HERE / "requirements.txt").read_text()
    if not python.exists() or not stamp.exists() or stamp.read_text() != wanted:
        print(f"oracle: creating virtual environment {env_dir}", flush=True)
        venv.EnvBuilder(with_pip=True, clear=True).create(env_dir)
        subprocess.check_call([str(python), "-m", "pip", "install", "-q", "-r", str(HERE / "requirements.txt")])
        stamp.write_text(wanted)
    os.execv(str(python), [str(python), script, *sys.argv[1:]])
