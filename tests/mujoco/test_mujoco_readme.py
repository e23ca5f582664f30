"""The README's "Your own MuJoCo robot" section runs as written."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

from mj_helpers import needs_general_filter

README = Path(__file__).resolve().parents[2] / "README.md"


def _section_code() -> str:
    text = README.read_text()
    start = text.index("## Your own MuJoCo robot")
    end = text.index("\n## ", start + 5)
    blocks = re.findall(r"```python\n(.*?)```", text[start:end], flags=re.S)
    assert len(blocks) == 1, "expected one python block in the section"
    return blocks[0]


@needs_general_filter
def test_readme_mujoco_section_runs_as_written(capsys):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ns: dict = {}
        exec(compile(_section_code(), "README.md#your-own-mujoco-robot", "exec"), ns)
    env, info = ns["env"], ns["info"]
    assert info["cost"] == 0.0 and info["h_min"] > 0.0
    assert env.unwrapped.ticks_per_step == 2 and "safety" in info
    assert capsys.readouterr().out.strip()
