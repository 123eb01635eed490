"""The bad-input corpus (bad_inputs.yaml): exit status 2 and one line on stderr, every case."""

from __future__ import annotations

import copy
import os
import subprocess
from pathlib import Path
from typing import Any

import pytest
import yaml

from wifi_nmpc_bringup.config.scenario import scenario_path

CORPUS_FILE = Path(__file__).with_name("bad_inputs.yaml")
CORPUS: list[dict[str, Any]] = yaml.safe_load(CORPUS_FILE.read_text())
# a path nobody can create (not even root): /proc takes no new entries
UNWRITABLE = "/proc/wifi_nmpc_unwritable/out"
MIN_CASES = 40


def _scenario_text(spec: dict[str, Any]) -> str:
    if "text" in spec:
        return str(spec["text"])
    data = yaml.safe_load(scenario_path(spec["base"]).read_text())
    data = copy.deepcopy(data)
    for key in spec.get("delete", []):
        data.pop(key)
    for dotted, value in spec.get("set", {}).items():
        *parents, leaf = dotted.split(".")
        target = data
        for parent in parents:
            target = target[parent]
        target[leaf] = value
    return yaml.safe_dump(data, sort_keys=False) + spec.get("append", "")


def _substitute(text: str, values: dict[str, str]) -> str:
    for key, value in values.items():
        text = text.replace("{" + key + "}", value)
    return text


def test_corpus_size_and_ids() -> None:
    ids = [case["id"] for case in CORPUS]
    assert len(ids) >= MIN_CASES
    assert len(set(ids)) == len(ids)


@pytest.mark.parametrize("case", CORPUS, ids=[case["id"] for case in CORPUS])
def test_bad_input_is_refused_in_one_line(
    case: dict[str, Any], tmp_path: Path, ros_env: dict[str, str]
) -> None:
    work = tmp_path / "work"
    work.mkdir()
    a_file = tmp_path / "a_file"
    a_file.write_text("not a directory\n")
    random_bag = tmp_path / "random_bag"
    random_bag.mkdir()
    (random_bag / "random_bag_0.mcap").write_bytes(os.urandom(64 * 1024))
    values = {
        "tmp": str(work),
        "unwritable": UNWRITABLE,
        "file": str(a_file),
        "random_bag": str(random_bag),
        "lib": str(Path(ros_env["AMENT_PREFIX_PATH"].split(os.pathsep)[0]) / "lib"),
    }
    if "scenario" in case:
        scenario = tmp_path / "scenario.yaml"
        scenario.write_text(_scenario_text(case["scenario"]), encoding="utf-8")
        values["scenario"] = str(scenario)
    command = [_substitute(str(part), values) for part in case["command"]]
    before = sorted(p.name for p in random_bag.iterdir())
    done = subprocess.run(
        command, env=ros_env, capture_output=True, text=True, timeout=120, cwd=tmp_path, check=False
    )
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert "Traceback" not in done.stderr, done.stderr
    assert done.returncode == 2, (done.returncode, done.stdout[-2000:], done.stderr[-2000:])
    assert len(lines) == 1, done.stderr
    assert _substitute(case["expect"], values).lower() in lines[0].lower(), lines[0]
    # what is refused is left as it was
    assert sorted(p.name for p in random_bag.iterdir()) == before
