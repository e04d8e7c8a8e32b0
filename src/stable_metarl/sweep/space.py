"""Search spaces over any config key, read from YAML and checked before any trial runs.

A space file maps dotted config keys to a distribution::

    sac.hidden:            {type: categorical, choices: [64, 128, 256]}
    encoder.lr:            {type: logfloat, low: 1.0e-4, high: 3.0e-3}
    sac.target_entropy_factor: {type: float, low: 0.5, high: 2.0}
    train.eval_interval:   {type: int, low: 1, high: 4}

``grid`` (optional) lists the values the grid sampler visits for a numeric parameter; without
it, ints use every value in [low, high] (by ``step``) and floats 3 points (log-spaced for
``logfloat``).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stable_metarl.config import ConfigError, ExperimentConfig, apply_overrides, flatten, read_yaml

KINDS = ("categorical", "int", "float", "logfloat")
SPACE_DIR = Path(__file__).parent / "spaces"


def resolve_space_path(name_or_path: str) -> Path:
    """A YAML path, or the name of a shipped space (``toy1d_report``)."""
    path = Path(name_or_path)
    if path.suffix:
        return path
    shipped = SPACE_DIR / f"{name_or_path}.yaml"
    if not shipped.exists():
        known = sorted(p.stem for p in SPACE_DIR.glob("*.yaml"))
        raise ConfigError(f"search space {name_or_path!r} not found: expected a YAML path or one of {known}")
    return shipped


@dataclass(frozen=True)
class Param:
    key: str
    kind: str
    choices: tuple = ()
    low: float = 0.0
    high: float = 0.0
    step: int = 1
    grid: tuple = ()

    def distribution(self):
        import optuna

        if self.kind == "categorical":
            return optuna.distributions.CategoricalDistribution(list(self.choices))
        if self.kind == "int":
            return optuna.distributions.IntDistribution(int(self.low), int(self.high), step=self.step)
        return optuna.distributions.FloatDistribution(self.low, self.high, log=self.kind == "logfloat")

    def grid_values(self) -> list:
        if self.kind == "categorical":
            return list(self.choices)
        if self.grid:
            return list(self.grid)
        if self.kind == "int":
            return list(range(int(self.low), int(self.high) + 1, self.step))
        if self.kind == "logfloat":
            return [float(v) for v in np.geomspace(self.low, self.high, 3)]
        return [float(v) for v in np.linspace(self.low, self.high, 3)]

    def contains(self, value: Any) -> bool:
        if self.kind == "categorical":
            return value in self.choices
        if self.kind == "int" and (value - self.low) % self.step:
            return False
        return self.low <= value <= self.high


def _number(key: str, field: str, value: Any, integer: bool) -> float:
    # PyYAML reads "1e-4" (no dot) as a string; accept it, reject anything else that is not a number
    if isinstance(value, bool):
        raise ConfigError(f"search space {key}.{field}={value!r}: expected a number")
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            raise ConfigError(f"search space {key}.{field}={value!r}: expected a number") from None
    if not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"search space {key}.{field}={value!r}: expected a finite number")
    if integer and float(value) != int(value):
        raise ConfigError(f"search space {key}.{field}={value!r}: expected an integer for type int")
    return int(value) if integer else float(value)


def parse_param(key: str, spec: Any) -> Param:
    if not isinstance(spec, dict) or "type" not in spec:
        raise ConfigError(f"search space {key}: expected a mapping with 'type' (one of {list(KINDS)})")
    kind = spec["type"]
    if kind not in KINDS:
        raise ConfigError(f"search space {key}.type={kind!r}: expected one of {list(KINDS)}")
    allowed = {"type", "choices"} if kind == "categorical" else {"type", "low", "high", "step", "grid"}
    extra = set(spec) - allowed
    if extra:
        raise ConfigError(
            f"search space {key}: unknown field(s) {sorted(extra)} for type {kind} (allowed: {sorted(allowed)})"
        )
    if kind == "categorical":
        choices = spec.get("choices")
        if not isinstance(choices, list) or not choices:
            raise ConfigError(f"search space {key}.choices: expected a non-empty list")
        return Param(key, kind, choices=tuple(choices))
    for field in ("low", "high"):
        if field not in spec:
            raise ConfigError(f"search space {key}: type {kind} needs '{field}'")
    integer = kind == "int"
    low, high = _number(key, "low", spec["low"], integer), _number(key, "high", spec["high"], integer)
    if not low < high:
        raise ConfigError(f"search space {key}: empty range low={low} >= high={high}")
    if kind == "logfloat" and low <= 0:
        raise ConfigError(f"search space {key}.low={low}: a logfloat range must be positive")
    step = int(_number(key, "step", spec.get("step", 1), True))
    if step < 1:
        raise ConfigError(f"search space {key}.step={step}: expected an integer >= 1")
    grid = spec.get("grid", [])
    if not isinstance(grid, list):
        raise ConfigError(f"search space {key}.grid: expected a list of values")
    grid = tuple(_number(key, "grid", v, integer) for v in grid)
    for v in grid:
        if not low <= v <= high:
            raise ConfigError(f"search space {key}.grid value {v} is outside [{low}, {high}]")
    return Param(key, kind, low=low, high=high, step=step, grid=grid)


def check_against_config(params: list[Param], base: ExperimentConfig) -> None:
    """Every key exists and every value a trial can draw is valid for it: every choice, every
    integer of an int range (a rule such as "a multiple of |G|" can fail inside it), and the ends
    and grid of a float range (the ranges of float keys are intervals)."""
    for p in params:
        if p.kind == "categorical":
            probes = list(p.choices)
        elif p.kind == "int" and (p.high - p.low) / p.step <= 10_000:
            probes = [*range(int(p.low), int(p.high) + 1, p.step), *p.grid]
        else:
            probes = [p.low, p.high, *p.grid]
        for value in probes:
            try:
                apply_overrides(copy.deepcopy(base), {p.key: value}).validate()
            except ConfigError as err:
                raise ConfigError(f"search space {p.key}: value {value!r} is not valid: {err}") from None


def load_space(path: str | Path, base: ExperimentConfig | None = None) -> list[Param]:
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"search space file {str(path)!r} not found")
    data = read_yaml(path, "search space")
    if not isinstance(data, dict) or not data:
        raise ConfigError(f"search space {path}: expected a non-empty mapping of config keys to distributions")
    params = [parse_param(str(k), v) for k, v in data.items()]
    check_against_config(params, base if base is not None else ExperimentConfig())
    return params


def base_values(params: list[Param], base: ExperimentConfig) -> dict[str, Any] | None:
    """The base config's own value of every parameter, or None if one lies outside the space."""
    flat = flatten(base.to_dict())
    values = {p.key: flat[p.key] for p in params}
    return values if all(p.contains(values[p.key]) for p in params) else None


def suggest(trial, params: list[Param]) -> dict[str, Any]:
    """The trial's value for every parameter (optuna define-by-run)."""
    out = {}
    for p in params:
        if p.kind == "categorical":
            out[p.key] = trial.suggest_categorical(p.key, list(p.choices))
        elif p.kind == "int":
            out[p.key] = trial.suggest_int(p.key, int(p.low), int(p.high), step=p.step)
        else:
            out[p.key] = trial.suggest_float(p.key, p.low, p.high, log=p.kind == "logfloat")
    return out
