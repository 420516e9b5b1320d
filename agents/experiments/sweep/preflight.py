"""Preflight: resolve everything a sweep names before any episode runs.

:func:`preflight` takes the sweep's env configs as :func:`~agents.experiments.sweep.config.parse_sweep`
made them (checked there), resolves their data and layout, every predictor, policy and
policy parameter, builds an env per predictor, resets it once and lets every policy act on
the first observation. Any problem raises :class:`~agents.experiments.sweep.config.SweepError` naming
the sweep key (``predictors[1] 'cvmm': ...``). On success it returns the
:class:`SweepIdentity`: the fingerprint components of every cell.

Each step hands what it raised to :func:`_refused`: a user error by the rule of
:mod:`thor_sim.errors` (anything raised in the user's own plugin source included) becomes
the SweepError, and so does plugin code calling ``sys.exit`` or raising
``KeyboardInterrupt``; a real SIGINT/SIGTERM (the handler's flag) is the sweep's
interruption; anything else is a bug and propagates (exit code 70, never 2).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.experiments.sweep.config import Cell, Key, PolicyEntry, SweepConfig, SweepError
from agents.experiments.sweep.identity import (
    digest,
    file_sha256,
    plugin_description,
    source_sha256,
    tree_sha256,
)
from agents.experiments.sweep.provenance_check import (
    CellSample,
    cell_samples,
    policy_training,
    warn_in_sample,
)
from envs.config import EnvConfig
from thor_sim.errors import (
    UserError,
    describe_exit,
    is_user_error,
    raised_in_user_code,
    raised_where,
)
from thor_sim.interrupt import Interrupted, received

logger = logging.getLogger(__name__)

_USER_ERRORS = (ValueError, LookupError, TypeError, OSError)
"""What a bad name, parameter or file can raise while being resolved; whether it is the
user's is decided by :func:`_refused` (never catch these and raise a SweepError directly:
a bug's ValueError would become exit code 2)."""
_CAUGHT = (Exception, SystemExit, KeyboardInterrupt, Interrupted)
"""What a preflight step catches and hands to :func:`_refused` (which tells the sweep's
own interruption by the signal handler's flag, not by the exception's type)."""


def _refused(where: str, exc: BaseException) -> BaseException:
    """What to raise when the preflight step ``where`` raised ``exc``.

    * SIGINT/SIGTERM arrived (the signal handler's flag, whatever plugin code made of
      it): the sweep's interruption;
    * ``SystemExit``/``KeyboardInterrupt`` raised by code (plugin code exiting on import or
      when called): a :class:`SweepError` naming ``where`` and the line;
    * a user error by the rule of :mod:`thor_sim.errors` (including anything raised in
      the user's own plugin source): a :class:`SweepError` naming ``where``;
    * anything else is a bug: ``exc`` itself (exit code 70 with its traceback).
    """
    signum = received()
    if signum is not None:
        return Interrupted(signum)
    if isinstance(exc, SystemExit | KeyboardInterrupt | Interrupted):  # no signal: code's
        return SweepError(
            f"{where}: {describe_exit(exc)}: a plugin must raise an exception, not exit or "
            "interrupt the process"
        )
    if not is_user_error(exc, lookup_and_type=True, plugin=True):
        return exc
    if raised_in_user_code(exc) and not isinstance(exc, UserError):
        return SweepError(f"{where}: {type(exc).__name__}: {exc} (raised at {raised_where(exc)})")
    return SweepError(f"{where}: {exc}")


@dataclass(frozen=True)
class SweepIdentity:
    """Fingerprint components of a sweep's cells (digests, see :mod:`agents.experiments.sweep.identity`).

    Attributes:
        shared: ``code``, ``env``, ``data``, ``layout`` → digest.
        predictors: predictor spec → digest.
        policies: policy label → digest.
        descriptions: component → digest → what was hashed (JSON-able), for messages.
        seed: the sweep's base seed (episode i has seed + i).
        variants: variant name → digest of its resolved env config (the ``env``
            component of its cells); empty without ``variants``.
        samples: cell → whether its predictor and policy were trained on the cell's
            recordings (:mod:`agents.experiments.sweep.provenance_check`; no part of
            any fingerprint).
    """

    shared: dict[str, str]
    predictors: dict[str, str]
    policies: dict[str, str]
    descriptions: dict[str, dict[str, Any]]
    seed: int
    variants: dict[str, str] = field(default_factory=dict)
    samples: dict[Cell, CellSample] = field(default_factory=dict, compare=False)

    def fingerprint(self, key: Key) -> dict[str, Any]:
        """The record fingerprint of ``key``: component digests, ``seed`` and ``id``
        (the digest of all of them)."""
        pred, label, episode = key[:3]
        parts: dict[str, Any] = {
            **self.shared,
            "predictor": self.predictors[pred],
            "policy": self.policies[label],
            "seed": self.seed + int(episode),
        }
        if len(key) > 3:
            parts["env"] = self.variants[str(key[3])]
        return {**parts, "id": digest(parts)}

    @property
    def sweep_digest(self) -> str:
        """One digest of the whole sweep (every cell's components and the base seed)."""
        if self.variants:
            return digest([self.shared, self.predictors, self.policies, self.seed, self.variants])
        return digest([self.shared, self.predictors, self.policies, self.seed])


def _checkpoint_path(spec: str) -> Path | None:
    """The checkpoint file behind a predictor spec (None for untrained baselines)."""
    from predictors.registry import (
        available_predictors,
        default_checkpoint_path,
        trained_model_names,
    )

    if spec in trained_model_names():
        return default_checkpoint_path(spec)  # never trains: a missing one is a clear error
    if spec in available_predictors():
        return None
    path = Path(spec)
    return path if path.is_file() else None


def _is_predictor_plugin(spec: str) -> bool:
    from predictors.registry import is_predictor_plugin

    return is_predictor_plugin(spec)


def _policy_plugin(spec: str) -> dict[str, Any] | None:
    """The fingerprint description of a plugin policy (None for other policies)."""
    from agents.registry import is_policy_plugin

    return plugin_description(spec, "policy") if is_policy_plugin(spec) else None


def _policy_files(entry: PolicyEntry) -> list[Path]:
    """Model files of a trained policy spec (``DIR``, ``DIR/model.zip`` or a shipped
    policy's name: the files of the directory it resolves to)."""
    from agents.policy_files.shipped import SHIPPED_POLICIES, shipped_policy_dir
    from agents.registry import is_policy_path

    if str(entry.spec) in SHIPPED_POLICIES:
        path = shipped_policy_dir(str(entry.spec))
    elif not is_policy_path(entry.spec):
        return []
    else:
        path = Path(entry.spec)
    if path.is_dir():
        return sorted(p for p in path.iterdir() if p.name in ("model.zip", "policy.json"))
    meta = path.parent / "policy.json"
    return [p for p in (path, meta) if p.is_file()]


def _data_description(config: EnvConfig, src: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """(data, layout) descriptions: path and content SHA-256."""
    from envs.sources import layout_file, layout_source
    from thor_sim.data.builtin import builtin_split, default_data_dir
    from thor_sim.world.layout import layout_path
    from thor_sim.world.occupancy import AUTO_MARGIN, AUTO_MIN_SIZE, layout_files

    split = builtin_split(config.data, default="eval")  # which split joins the identity
    if split is not None:
        data_path, data_name = Path(default_data_dir(split)), f"builtin:{split}"
    else:
        data_path, data_name = Path(str(config.data)), str(config.data)
    try:
        data = {"path": data_name, "sha256": tree_sha256(data_path)}
    except OSError as exc:
        raise SweepError(f"{src}: env.data {data_name!r}: cannot read ({exc})") from None
    source = layout_source(config.layout, config.data)
    if source == "auto":  # built from the data, whose digest is part of the identity
        return data, {"path": "auto", "margin": AUTO_MARGIN, "min_size": AUTO_MIN_SIZE}
    try:
        layout = layout_file(config.layout, config.data) or layout_path()
        files = layout_files(layout)
        lay = {"path": config.layout, "sha256": file_sha256(layout)}
        if len(files) > 1:
            lay["image_sha256"] = file_sha256(files[1])
    except OSError as exc:
        raise SweepError(f"{src}: env.layout {config.layout!r}: cannot read ({exc})") from None
    return data, lay


def _load_scene(config: EnvConfig, src: str) -> None:
    """Load and check the recordings and the layout before any predictor or policy uses
    them (all cached), so that their errors are blamed on ``env.data`` / ``env.layout``
    (not on the first predictor or policy that happens to read them)."""
    from envs.sources import get_layout, get_recordings, resolve_scene

    try:
        get_recordings(config.data)
    except _CAUGHT as exc:
        raise _refused(f"{src}: env.data {config.data!r}", exc) from None
    try:
        get_layout(config.layout, config.data)
    except _CAUGHT as exc:
        raise _refused(f"{src}: env.layout {config.layout!r}", exc) from None
    try:
        resolve_scene(config)
    except _CAUGHT as exc:
        raise _refused(
            f"{src}: env (data {config.data!r}, layout {config.layout!r})", exc
        ) from None


def _check_recording(config: EnvConfig, where: str) -> None:
    """A variant's ``recording`` selection looked up in the sweep's recordings (loaded)."""
    from envs.sources import get_recordings, select_recordings

    try:
        select_recordings(get_recordings(config.data), config.recording)
    except _CAUGHT as exc:
        raise _refused(where, exc) from None


def _samples(
    sweep: SweepConfig, loaded: dict[str, Any], trained: dict[str, Any], warn: bool
) -> dict[Cell, CellSample]:
    """Every cell's in-sample marks (:func:`~agents.experiments.sweep.provenance_check.cell_samples`),
    warned about unless ``allow_in_sample``."""
    from envs.sources import get_recordings, select_recordings

    recs = get_recordings(sweep.env.data)  # loaded and checked by _load_scene
    by_variant = {
        v: select_recordings(recs, sweep.env_for(v).recording) for v in sweep.variant_names
    }
    try:
        samples = cell_samples(sweep.cells(), by_variant, loaded, trained)
    except _CAUGHT as exc:
        raise _refused(f"{sweep.source}: predictors", exc) from None
    if warn:
        warn_in_sample(samples, allowed=sweep.allow_in_sample, source=sweep.source)
    return samples


def _data_has_action_labels(config: EnvConfig, src: str) -> bool:
    """Whether the sweep's recordings carry any action label (loads them, cached)."""
    from envs.sources import get_recordings, has_action_labels

    try:
        return has_action_labels(get_recordings(config.data))
    except _CAUGHT as exc:
        raise _refused(f"{src}: env.data {config.data!r}", exc) from None


def _probe(predictor: Any, config: EnvConfig, sweep: SweepConfig, where: str) -> None:
    """Run ``predictor`` once on a probe batch of the sweep's data and check its forecast
    (:func:`envs.forecast_probe.probe_predictor`); log its per-call time and the projected
    predictor time of the sweep (a warning above ``SLOW_CALL_SECONDS`` per call)."""
    from envs.forecast_probe import SLOW_CALL_SECONDS, probe_batch, probe_predictor

    try:
        batch = probe_batch(config, bool(predictor.needs_future))
    except _USER_ERRORS as exc:
        if not is_user_error(exc, lookup_and_type=True):
            raise  # a bug building the probe batch is not skipped silently
        return  # the data's own problem: the env built below reports it, naming env.data
    try:
        probe = probe_predictor(predictor, config, batch)
    except _CAUGHT as exc:
        raise _refused(where, exc) from None
    calls = (config.max_steps + 1) * sweep.n_episodes * len(sweep.policies)
    calls *= len(sweep.variant_names)
    projected = probe.seconds * calls
    message = (
        f"{where}: {probe.seconds * 1e3:.3g} ms per call on a probe batch of "
        f"{probe.n_people} people; at most {calls} calls, about {projected:.3g} s of "
        "predictor time for this sweep"
    )
    if probe.slow:
        logger.warning("%s (slow: more than %g ms per call)", message, SLOW_CALL_SECONDS * 1e3)
    else:
        logger.info("%s", message)
    if probe.n_implausible:
        logger.warning(
            "%s: %d of %d probe forecasts are implausible (counted per episode in "
            "n_forecasts_implausible, used as given)",
            where,
            probe.n_implausible,
            probe.n_people,
        )


def preflight(sweep: SweepConfig, *, warn: bool = True) -> SweepIdentity:
    """Resolve and try everything the sweep names; raises :class:`SweepError` on the
    first problem (naming the sweep key), else returns the sweep's identity. ``warn``
    False: no in-sample warnings (a finished run's configuration checked again)."""
    from envs.in_sample import checked_by_caller

    with checked_by_caller():  # its envs do not warn: the cells are warned about here
        return _preflight(sweep, warn)


def _preflight(sweep: SweepConfig, warn: bool) -> SweepIdentity:
    """:func:`preflight`."""
    from agents.episodes import _cached_predictor, check_policy_output, make_env, resolve_policy

    src = sweep.source
    config = sweep.env  # checked when the sweep was made (its predictor a placeholder)
    env_desc = config.to_dict()
    env_desc.pop("predictor", None)
    data_desc, layout_desc = _data_description(config, src)
    _load_scene(config, src)
    descriptions: dict[str, dict[str, Any]] = {c: {} for c in ("code", "env", "data", "layout")}
    descriptions.update(predictor={}, policy={})
    shared: dict[str, str] = {}
    for name, desc in (
        ("code", {"sha256": source_sha256()}),
        ("env", env_desc),
        ("data", data_desc),
        ("layout", layout_desc),
    ):
        shared[name] = digest(desc)
        descriptions[name][shared[name]] = desc

    variants: dict[str, str] = {}
    for name, _ in sweep.variants:
        _check_recording(sweep.env_for(name), f"{src}: variants.{name}")
        vdesc = sweep.env_for(name).to_dict()
        vdesc.pop("predictor", None)
        variants[name] = digest(vdesc)
        descriptions["env"][variants[name]] = vdesc

    predictors: dict[str, str] = {}
    loaded: dict[str, Any] = {}  # spec → predictor
    trained: dict[str, Any] = {}  # policy label → its training recordings
    labelled: bool | None = None  # whether the data carries action labels (loaded lazily)
    for i, spec in enumerate(sweep.predictors):
        try:
            predictor = _cached_predictor(spec)
            ckpt = _checkpoint_path(spec)
            desc = {"spec": spec, "checkpoint_sha256": file_sha256(ckpt) if ckpt else None}
            if _is_predictor_plugin(spec):
                desc["plugin"] = plugin_description(spec, "predictor")
        except _CAUGHT as exc:
            raise _refused(f"{src}: predictors[{i}] {spec!r}", exc) from None
        if predictor.needs_actions:
            if labelled is None:
                labelled = _data_has_action_labels(config, src)
            if not labelled:
                raise SweepError(
                    f"{src}: predictors[{i}] {spec!r} observes action labels, but env.data "
                    f"{config.data!r} has no action labels (format B / LHMP files carry "
                    "none; their actions are unknown): drop the predictor or use one that "
                    "does not need actions (e.g. cvm, tf, tf-agent, mtl-agent)"
                )
        _probe(predictor, config, sweep, f"{src}: predictors[{i}] {spec!r}")
        loaded[spec] = predictor
        predictors[spec] = digest(desc)
        descriptions["predictor"][predictors[spec]] = desc

    policies: dict[str, str] = {}
    resolved = []
    for j, entry in enumerate(sweep.policies):
        where = f"{src}: policies[{j}] {entry.label!r}"
        try:
            resolved.append(resolve_policy(entry.spec, config, dict(entry.params)))
            paths = _policy_files(entry)
            files = {p.name: file_sha256(p) for p in paths}
            plugin = _policy_plugin(entry.spec)
            meta = next((p for p in paths if p.name == "policy.json"), None)
            trained[entry.label] = policy_training(meta)
        except _CAUGHT as exc:
            raise _refused(where, exc) from None
        desc = {"spec": entry.spec, "params": dict(entry.params), "files_sha256": files}
        if plugin is not None:
            desc["plugin"] = plugin
        policies[entry.label] = digest(desc)
        descriptions["policy"][policies[entry.label]] = desc

    for i, spec in enumerate(sweep.predictors):
        where = f"{src}: env with predictors[{i}] {spec!r} (reset seed {sweep.seed})"
        try:
            env = make_env(sweep.cell_env(spec))
        except _CAUGHT as exc:
            raise _refused(where, exc) from None
        try:
            try:
                obs, _ = env.reset(seed=sweep.seed)
            except _CAUGHT as exc:
                raise _refused(where, exc) from None
            if i == 0:
                for j, policy in enumerate(resolved):
                    label = sweep.policies[j].label
                    try:
                        check_policy_output(policy.predict(obs, deterministic=True), label)
                    except _CAUGHT as exc:
                        where_j = (
                            f"{src}: policies[{j}] {label!r} cannot act on the env's observation"
                        )
                        raise _refused(where_j, exc) from None
        finally:
            env.close()
    for name, _ in sweep.variants:
        where = f"{src}: env of variants.{name} (reset seed {sweep.seed})"
        try:
            env = make_env(sweep.cell_env(sweep.predictors[0], name))
        except _CAUGHT as exc:
            raise _refused(where, exc) from None
        try:
            env.reset(seed=sweep.seed)
        except _CAUGHT as exc:
            raise _refused(where, exc) from None
        finally:
            env.close()
    samples = _samples(sweep, loaded, trained, warn)
    logger.info("preflight ok: %d predictors x %d policies", len(predictors), len(policies))
    return SweepIdentity(
        shared=shared,
        predictors=predictors,
        policies=policies,
        descriptions=descriptions,
        seed=sweep.seed,
        variants=variants,
        samples=samples,
    )
