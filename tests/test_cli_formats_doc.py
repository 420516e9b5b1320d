"""docs/formats.md names every key the parsers accept (derived from the code, so a new
key without documentation fails here)."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "formats.md"


def documented() -> set[str]:
    """Every `backticked` word of the page outside the examples (split on dots, brackets,
    commas, so `stations[].kind` names `stations` and `kind`)."""
    text = re.sub(r"```.*?```", "", DOC.read_text(encoding="utf-8"), flags=re.S)
    words: set[str] = set()
    for code in re.findall(r"`([^`]+)`", text):
        words.add(code)
        words.update(re.split(r"[\s.,\[\]{}:=()/]+", code))
    return words


def layout_keys() -> set[str]:
    from thor_sim.world import layout

    return (
        set(layout._TOP_KEYS)
        | set(layout.STATION_KINDS)
        | set(layout.AREA_KINDS)
        | {
            "polygon",
            "position",
            "bounds",
        }
    )


def map_keys() -> set[str]:
    from thor_sim.world.occupancy import MAGNI_KEYS, ROS_KEYS

    return set(ROS_KEYS) | set(MAGNI_KEYS)


def spec_keys() -> set[str]:
    from envs.spec import KNOWN

    return set(KNOWN) | {"name", "params"}


def sweep_keys() -> set[str]:
    from agents.experiments.sweep.config import SWEEP_KEYS, VARIANT_FORBIDDEN

    return set(SWEEP_KEYS) | set(VARIANT_FORBIDDEN) | {"name", "label", "params", "episode"}


def env_keys() -> set[str]:
    from envs.config import REWARD_TERMS, ROBOT_MODELS, EnvConfig

    return {f.name for f in dataclasses.fields(EnvConfig)} | set(REWARD_TERMS) | set(ROBOT_MODELS)


def policy_json_keys() -> set[str]:
    from agents.policy_files.files import LOADABLE_ALGOS
    from agents.policy_files.metadata import PolicyMetadata

    fields = {f.name for f in dataclasses.fields(PolicyMetadata)} - {"raw"}
    return fields | {"format", "train_config", "env_config"} | set(LOADABLE_ALGOS)


def checkpoint_keys() -> set[str]:
    from predictors.checkpoint import FORMAT, REQUIRED_KEYS, TRAINING_RECORDINGS
    from predictors.specs import MODEL_SPECS, ModelConfig

    model = {f.name for f in dataclasses.fields(ModelConfig)}
    return (
        set(REQUIRED_KEYS)
        | {"format", "version", "extra", TRAINING_RECORDINGS, FORMAT}
        | model
        | set(MODEL_SPECS)
    )


def data_keys() -> set[str]:
    from thor_sim.data.formats import act, lhmp, runs, tracks
    from thor_sim.data.vocab import ACTIONS, AGENT_CLASSES

    return (
        set(act.COLUMNS)
        | set(act.REQUIRED_COLUMNS)
        | set(lhmp.REQUIRED_COLUMNS)
        | {"map_name", "frame_id"}
        | set(runs.REQUIRED_COLUMNS)
        | set(runs.ACTION_COLUMNS)
        | {runs.ACTIONS_FILE}
        | set(tracks.REQUIRED_COLUMNS)
        | set(tracks.OPTIONAL_COLUMNS)
        | {tracks.DEFAULT_CLASS}
        | set(ACTIONS)
        | set(AGENT_CLASSES)
    )


@pytest.mark.parametrize(
    "keys",
    [
        layout_keys,
        map_keys,
        spec_keys,
        sweep_keys,
        env_keys,
        policy_json_keys,
        checkpoint_keys,
        data_keys,
    ],
    ids=lambda f: f.__name__,
)
def test_every_key_is_documented(keys) -> None:
    missing = sorted(keys() - documented())
    assert not missing, f"docs/formats.md does not mention {missing}"


def test_the_check_can_fail() -> None:
    assert "no_such_key" not in documented()
    assert "walls" in documented() and "qtm_frame_act" in documented()


def _spec_section() -> str:
    text = DOC.read_text(encoding="utf-8")
    return text.split("## Episode specs", 1)[1].split("\n## ", 1)[0]


def test_spec_table_names_the_required_keys_the_parser_requires() -> None:
    from envs.spec import REQUIRED

    rows = re.findall(r"^\| `(\w+)` \|[^|]*\|([^\n]*)$", _spec_section(), flags=re.M)
    required = {key for key, meaning in rows if re.search(r"(?<!`name` )\(required", meaning)}
    assert required == set(REQUIRED)  # time_limit, not its old name duration


def test_spec_example_parses_without_the_old_name_warning(caplog) -> None:
    import yaml

    from envs.spec import parse_spec

    (example,) = re.findall(r"```yaml\n(.*?)```", _spec_section(), flags=re.S)
    with caplog.at_level("WARNING", logger="envs.spec"):
        spec = parse_spec(yaml.safe_load(example), "docs/formats.md")
    assert spec.time_limit == 20.0
    assert "old name" not in caplog.text
