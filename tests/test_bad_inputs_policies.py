"""Bad-input corpus: malformed trained-policy files through `thor-sim policy eval`.

Every case exits 2 before any episode with a one-line message naming the file and the
problem; none runs code from the file.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest
import torch
from policy_files import (
    build_policy_dir,
    copy_policy,
    edit_data,
    edit_weights,
    poison_serialized,
    poison_weights,
    read_zip,
    write_zip,
)
from typer.testing import CliRunner

from thor_sim.cli.main import app

runner = CliRunner()
FIRST = "mlp_extractor.policy_net.0.weight"


@pytest.fixture(scope="module")
def good_dir(tmp_path_factory) -> Path:
    return build_policy_dir(tmp_path_factory.mktemp("good") / "run")


def _zip_bytes(d: Path, edit: Callable[[bytes], bytes]) -> None:
    z = d / "model.zip"
    z.write_bytes(edit(z.read_bytes()))


def _drop_entry(d: Path, name: str) -> None:
    entries = read_zip(d / "model.zip")
    del entries[name]
    write_zip(d / "model.zip", entries)


def _corrupt_weights_entry(d: Path) -> None:
    """Flip bytes inside the (stored, uncompressed) policy.pth: its CRC no longer matches."""
    raw = (d / "model.zip").read_bytes()
    pth = read_zip(d / "model.zip")["policy.pth"]
    start = raw.index(pth) + len(pth) // 2
    (d / "model.zip").write_bytes(
        raw[:start] + bytes(b ^ 0xFF for b in raw[start : start + 8]) + raw[start + 8 :]
    )


def _set_tensor(name: str, value: Callable[[torch.Tensor], torch.Tensor]) -> Callable[[Path], None]:
    def edit(d: Path) -> None:
        def change(state: dict) -> None:
            state[name] = value(state[name])

        edit_weights(d, change)

    return edit


def _data(change: Callable[[dict], None]) -> Callable[[Path], None]:
    return lambda d: edit_data(d, change)


def _space_field(space: str, key: str, value) -> Callable[[dict], None]:
    def change(data: dict) -> None:
        data[space][key] = value

    return change


def _kwargs(extra: dict) -> Callable[[dict], None]:
    def change(data: dict) -> None:
        data["policy_kwargs"] = {
            ":type:": "<class 'dict'>",
            ":serialized:": "",
            "net_arch": [8, 8],
            **extra,
        }

    return change


def _meta(change: Callable[[dict], None] | str) -> Callable[[Path], None]:
    def edit(d: Path) -> None:
        if isinstance(change, str):
            (d / "policy.json").write_text(change)
            return
        meta = json.loads((d / "policy.json").read_text())
        change(meta)
        (d / "policy.json").write_text(json.dumps(meta))

    return edit


def _remove(name: str) -> Callable[[Path], None]:
    return lambda d: (d / name).unlink()


CASES: list[tuple[str, Callable[[Path], None], str]] = [
    (
        "not-a-zip",
        lambda d: (d / "model.zip").write_bytes(b"PK? no, just text\n"),
        "not a readable zip archive",
    ),
    ("truncated-zip", lambda d: _zip_bytes(d, lambda b: b[:100]), "not a readable zip archive"),
    # Cut inside the stored policy.pth (a zip itself): zipfile would read that inner archive.
    (
        "truncated-to-inner-zip",
        lambda d: _zip_bytes(d, lambda b: b[: len(b) * 3 // 5]),
        "its entries start at byte",
    ),
    (
        "corrupt-entry",
        _corrupt_weights_entry,
        "entry 'policy.pth' cannot be read (BadZipFile: Bad CRC-32",
    ),
    ("no-data-entry", lambda d: _drop_entry(d, "data"), "no 'data' entry in the archive"),
    (
        "no-weights-entry",
        lambda d: _drop_entry(d, "policy.pth"),
        "no 'policy.pth' entry in the archive",
    ),
    (
        "data-not-json",
        lambda d: write_zip(
            d / "model.zip", {**read_zip(d / "model.zip"), "data": b'{"policy_class": '}
        ),
        "entry 'data' is not valid JSON (line 1 column 18",
    ),
    (
        "data-not-object",
        lambda d: write_zip(d / "model.zip", {**read_zip(d / "model.zip"), "data": b"[1, 2]"}),
        "entry 'data' must be a JSON object, got list",
    ),
    (
        "nan-weights",
        _set_tensor(FIRST, lambda t: t.index_fill(0, torch.tensor([1]), float("nan"))),
        f"tensor '{FIRST}' has 456 non-finite value(s) (NaN/inf)",
    ),
    (
        "inf-weights",
        _set_tensor("log_std", lambda t: torch.full_like(t, float("inf"))),
        "tensor 'log_std' has 2 non-finite value(s)",
    ),
    (
        "wrong-shape",
        _set_tensor(FIRST, lambda t: torch.zeros(4, 456)),
        f"tensor '{FIRST}' has shape (4, 456), the policy for this env expects (8, 456)",
    ),
    (
        "missing-tensor",
        lambda d: edit_weights(d, lambda s: s.pop("action_net.bias")),
        "missing ['action_net.bias']",
    ),
    (
        "integer-tensor",
        _set_tensor("log_std", lambda t: t.long()),
        "tensor 'log_std' has dtype torch.int64; expected floating point",
    ),
    (
        "wrong-obs-shape",
        _data(_space_field("observation_space", "_shape", [100])),
        "observation_space shape (100,) differs from the env's (456,)",
    ),
    (
        "wrong-obs-dtype",
        _data(_space_field("observation_space", "dtype", "float64")),
        "observation_space dtype 'float64' differs from the env's 'float32'",
    ),
    (
        "wrong-action-bounds",
        _data(_space_field("action_space", "high", "[2. 2.]")),
        "action_space high[0] is 2.0 in the file but 1.0 in the env",
    ),
    (
        "dict-obs-space",
        _data(_space_field("observation_space", ":type:", "<class 'gymnasium.spaces.dict.Dict'>")),
        "the safe loader reads Box spaces",
    ),
    (
        "unknown-activation",
        _data(_kwargs({"activation_fn": "<class 'torch.nn.modules.activation.Hardshrink'>"})),
        "activation 'torch.nn.modules.activation.Hardshrink' is not on the safe loader's allow-list",
    ),
    (
        "unknown-kwarg",
        _data(_kwargs({"features_extractor_kwargs": "{'cls': <class 'x.Y'>}"})),
        "must be plain JSON",
    ),
    (
        "unsupported-kwarg",
        _data(_kwargs({"lstm_hidden_size": 8})),
        "keyword 'lstm_hidden_size' is not supported by the safe loader",
    ),
    (
        "unknown-policy-class",
        _meta(lambda m: m.update(policy_class="RecurrentActorCriticPolicy")),
        "policy 'RecurrentActorCriticPolicy' is not on the safe loader's allow-list",
    ),
    (
        "meta-activation",
        _meta(lambda m: m["policy_kwargs"].update(activation_fn="os.system")),
        "activation 'os.system' is not on the safe loader's allow-list",
    ),
    (
        "meta-not-json",
        _meta("{not json"),
        "policy.json: expected JSON with 'algo' and 'observation_keys' (line 1 column 2",
    ),
    (
        "meta-wrong-keys",
        _meta(lambda m: m.update(observation_keys=["robot", "ranges", "bogus"])),
        "the env has no ['bogus']",
    ),
    (  # fewer entries than the model was built for: its input size gives it away
        "meta-fewer-keys",
        _meta(lambda m: m.update(observation_keys=["robot", "ranges"])),
        "observation_space shape",
    ),
    (
        "meta-bad-env",
        _meta(lambda m: m["env_config"].update(bogus=1)),
        "policy.json: env_config: unknown env config key(s) ['bogus']",
    ),
    # read as a plain SB3 zip, checked against the default env (the policy's is smaller)
    ("no-policy-json", _remove("policy.json"), "no policy.json beside it"),
    ("no-model-zip", _remove("model.zip"), "no trained policy at"),
]


@pytest.mark.parametrize(("edit", "phrase"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_policy_file_exits_2(good_dir, tmp_path, edit, phrase):
    bad = copy_policy(good_dir, tmp_path / "bad")
    edit(bad)
    result = runner.invoke(app, ["policy", "eval", "--policy", str(bad), "--episodes", "1"])
    assert result.exit_code == 2, result.output
    message = result.stderr.strip()
    assert phrase in message
    assert message.startswith("error: ") and "\n" not in message and "Traceback" not in message
    assert str(bad) in message


@pytest.mark.parametrize("where", ["policy_class", "weights"])
def test_pickle_payload_is_refused_and_never_runs(good_dir, tmp_path, where):
    bad = copy_policy(good_dir, tmp_path / "bad")
    marker = tmp_path / "code_ran"
    if where == "weights":
        poison_weights(bad, marker)
        phrase = "entry 'policy.pth' is not a tensors-only torch file (UnpicklingError"
    else:
        poison_serialized(bad, marker, policy_class=True)
        phrase = "policy_class is not a plain reference to a class"
    result = runner.invoke(app, ["policy", "eval", "--policy", str(bad), "--episodes", "1"])
    assert result.exit_code == 2, result.output
    assert phrase in result.stderr and str(bad) in result.stderr
    assert not marker.exists()


def test_env_override_that_changes_the_observation_is_refused(good_dir):
    result = runner.invoke(
        app, ["policy", "eval", "--policy", str(good_dir), "--episodes", "1", "--env", "n_people=3"]
    )
    assert result.exit_code == 2, result.output
    assert (
        "observation entry 'forecast' has shape (48,) in the env the policy was trained in "
        "but (72,) in this env"
    ) in result.stderr
