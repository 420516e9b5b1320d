"""Policy files written before agents/ had subpackages still load and evaluate identically.

``tests/fixtures/former_policy`` was trained and evaluated by that version (``policy train
--timesteps 64 --n-envs 2 --n-steps 32 --n-epochs 1 --seed 3 --extractor flat --action-prior
goal --predictor none --env n_people=1 --env n_rays=4``; ``policy eval --episodes 3``); its
zip pickles ``agents.prior_policy.GoalPriorPolicy``. ``tests/fixtures/former_ppo_cvm`` (the
``ppo-cvm`` that version shipped) pickles the former names of the reference prior, the set
extractor and the learning-rate schedule.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path

import pytest

from agents.episodes import EpisodeSet, evaluate_policy_on_set, summarise
from agents.models.extractor import PeopleSetExtractor
from agents.models.prior_policy import GoalPriorPolicy, ReferencePriorPolicy
from agents.policy_files.allowlist import allowed_class
from agents.policy_files.archive import pickled_global, read_model_archive
from agents.policy_files.files import PolicyFileError
from agents.policy_files.trained import load_trained_policy, trained_env_overrides
from envs.config import EnvConfig

FORMER = Path(__file__).parent / "fixtures" / "former_policy"
FORMER_PPO_CVM = Path(__file__).parent / "fixtures" / "former_ppo_cvm"


def _pickled_policy_class(zip_path: Path) -> str | None:
    archive = read_model_archive(zip_path)
    return pickled_global(archive.data["policy_class"][":serialized:"])


def test_the_fixtures_pickle_the_former_names() -> None:
    """Otherwise the tests below would not exercise the former names at all."""
    assert _pickled_policy_class(FORMER / "model.zip") == "agents.prior_policy.GoalPriorPolicy"
    shipped = FORMER_PPO_CVM / "model.zip"  # the ppo-cvm shipped by the previous version
    assert _pickled_policy_class(shipped) == "agents.prior_policy.ReferencePriorPolicy"
    data = read_model_archive(shipped).data["policy_kwargs"][":serialized:"]
    assert b"agents.extractor" in base64.b64decode(data)
    schedule = read_model_archive(shipped).data["learning_rate"][":serialized:"]
    assert b"agents.recipe" in base64.b64decode(schedule)


@pytest.mark.parametrize("trust_pickle", [False, True], ids=["safe", "trust-pickle"])
def test_a_former_zip_evaluates_as_it_did(trust_pickle: bool, tmp_path: Path) -> None:
    expected = json.loads((FORMER / "expected_eval.json").read_text())
    overrides = trained_env_overrides(str(FORMER / "model.zip"), predictor=None)
    overrides.setdefault("predictor", "cvm")
    assert overrides["predictor"] == expected["predictor"]
    policy = load_trained_policy(
        str(FORMER / "model.zip"),
        env_config=EnvConfig.from_kwargs(**overrides),
        trust_pickle=trust_pickle or None,
    )
    assert isinstance(policy.policy, GoalPriorPolicy)
    results = evaluate_policy_on_set(
        overrides, policy, EpisodeSet(expected["episodes"], expected["seed"])
    )
    assert json.loads(json.dumps(summarise(results))) == expected["summary"]


def test_the_allow_list_accepts_former_names_for_its_own_classes_only() -> None:
    assert allowed_class("policy", "agents.prior_policy.GoalPriorPolicy", "f") is GoalPriorPolicy
    assert (
        allowed_class("policy", "agents.prior_policy.ReferencePriorPolicy", "f")
        is ReferencePriorPolicy
    )
    assert (
        allowed_class("features_extractor", "agents.extractor.PeopleSetExtractor", "f")
        is PeopleSetExtractor
    )
    assert (
        allowed_class("policy", "agents.models.prior_policy.GoalPriorPolicy", "f")
        is GoalPriorPolicy
    )
    for kind, name in [
        ("policy", "agents.prior_policy.PeopleSetExtractor"),
        ("policy", "agents.extractor.GoalPriorPolicy"),
        ("features_extractor", "agents.prior_policy.PeopleSetExtractor"),
        ("policy", "agents.registry.GoalPriorPolicy"),
    ]:
        with pytest.raises(PolicyFileError, match="not on the safe loader's allow-list"):
            allowed_class(kind, name, "f")


def test_the_former_modules_stay_importable_for_trust_pickle() -> None:
    import agents.extractor
    import agents.prior_policy
    import agents.recipe
    from agents.training.recipe import LinearSchedule

    assert agents.recipe.LinearSchedule is LinearSchedule
    assert agents.prior_policy.GoalPriorPolicy is GoalPriorPolicy
    assert agents.prior_policy.ReferencePriorPolicy is ReferencePriorPolicy
    assert agents.extractor.PeopleSetExtractor is PeopleSetExtractor


def test_trust_pickle_on_a_thor_sim_policy_file_says_to_load_it_safely(tmp_path: Path) -> None:
    """thor-sim writes model.zip without the optimizer state SB3's own load needs: with
    trust_pickle that is a one-line PolicyFileError naming the file (it was SB3's
    KeyError 'policy.optimizer'), and the same file loads with the safe loader."""
    from agents.policy_files.shipped import shipped_policy_dir

    shipped = shipped_policy_dir("ppo-cvm")
    with pytest.raises(PolicyFileError) as err:
        load_trained_policy(shipped, trust_pickle=True)
    message = str(err.value)
    assert message.startswith(f"{shipped / 'model.zip'}: has no optimizer state")
    assert "loads without --trust-pickle" in message and "\n" not in message
    assert load_trained_policy(shipped, trust_pickle=False).trusted is False
    broken = tmp_path / "model.zip"
    broken.write_bytes(b"not a zip")
    (tmp_path / "policy.json").write_text((shipped / "policy.json").read_text())
    with pytest.raises(PolicyFileError, match="not a readable zip archive"):
        load_trained_policy(tmp_path, trust_pickle=True)
