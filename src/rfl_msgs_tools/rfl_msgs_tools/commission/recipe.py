"""The commission recipe (``rfl_inverse_controller/config/commission.yaml``).

Its sections: ``identification`` (orders, confidences, the checks of the excitation bag),
``training`` (the base training recipe, the warm start, how the budget sets the rounds),
``monte_carlo`` and ``lp_bound``. :func:`load_commission_recipe` names the file and the field
of any error; :func:`training_recipe` builds the robust training recipe over a profile file.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from rfl_inverse_controller.training.specialized_recipe import (
    SpecializedRecipe,
    load_specialized_recipe,
)
from rfl_msgs_tools.commission.errors import CommissionError
from rfl_plant_sim.common.files import package_data_dir, read_yaml_mapping
from rfl_reference.scenarios import PAPER_SCENARIOS

__all__ = ["DEFAULT_RECIPE", "CommissionRecipe", "load_commission_recipe", "planned_rounds",
           "training_recipe"]

#: The shipped recipe's file name (``rfl_inverse_controller/config``).
DEFAULT_RECIPE = "commission.yaml"

_FIELDS: dict[str, dict[str, type | tuple[type, ...]]] = {
    "identification": {"orders": list, "confidence": float, "profile_confidence": float,
                       "split": float, "min_seconds": float, "max_saturated_fraction": float,
                       "min_alpha_to_noise": float},
    "training": {"base": str, "name": str, "warm_start_from": str,
                 "seconds_per_round": float, "max_rounds": int, "training_share": float,
                 "evaluate_rounds": bool, "settle_target_of_start": (float, type(None)),
                 "overrides": dict},
    "monte_carlo": {"plants": int, "seed": int, "workers": (int, type(None))},
    "lp_bound": {"preview_samples": int, "scenarios": list},
}


@dataclass(frozen=True)
class CommissionRecipe:
    """The four sections of the recipe as read (YAML fields, their units in the file)."""

    identification: dict[str, Any]
    training: dict[str, Any]
    monte_carlo: dict[str, Any]
    lp_bound: dict[str, Any]
    source: Path

    def with_plants(self, plants: int) -> CommissionRecipe:
        """A copy with ``monte_carlo.plants`` replaced."""
        return replace(self, monte_carlo={**self.monte_carlo, "plants": int(plants)})


def _check(path: Path, section: str, data: Any) -> dict[str, Any]:
    if not isinstance(data, Mapping):
        raise CommissionError(f"{path}: {section} must be a mapping, got {data!r}")
    fields = _FIELDS[section]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise CommissionError(f"{path}: {section}: unknown field '{unknown[0]}'")
    out: dict[str, Any] = {}
    for name, kind in fields.items():
        if name not in data:
            raise CommissionError(f"{path}: {section}: missing field '{name}'")
        value = data[name]
        if float in (kind if isinstance(kind, tuple) else (kind,)) \
                and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if (isinstance(value, bool) and kind is not bool) or not isinstance(value, kind):
            raise CommissionError(f"{path}: {section}.{name} has the wrong type: {value!r}")
        out[name] = value
    return out


def load_commission_recipe(path: str | Path | None = None) -> CommissionRecipe:
    """Read a :class:`CommissionRecipe` (None: the shipped one); every field is required.

    Raises
    ------
    CommissionError
        The file is missing or malformed, or a value is out of its range (the message names the
        file and the field).
    """
    path = Path(path) if path is not None else \
        package_data_dir("rfl_inverse_controller", "config") / DEFAULT_RECIPE
    data = read_yaml_mapping(path, "commission recipe", CommissionError)
    unknown = sorted(set(data) - set(_FIELDS))
    if unknown:
        raise CommissionError(f"{path}: unknown section '{unknown[0]}'")
    sections = {s: _check(path, s, data.get(s)) for s in _FIELDS}
    ident, train, mc = sections["identification"], sections["training"], sections["monte_carlo"]
    checks = [
        ("identification.confidence", 0.0 < ident["confidence"] < 1.0),
        ("identification.profile_confidence", 0.0 < ident["profile_confidence"] < 1.0),
        ("identification.split", 0.0 < ident["split"] < 1.0),
        ("identification.min_seconds", ident["min_seconds"] > 0.0),
        ("identification.max_saturated_fraction", 0.0 <= ident["max_saturated_fraction"] < 1.0),
        ("identification.min_alpha_to_noise", ident["min_alpha_to_noise"] >= 0.0),
        ("identification.orders", bool(ident["orders"]) and all(
            isinstance(n, int) and not isinstance(n, bool) and 2 <= n <= 12
            for n in ident["orders"])),
        ("training.seconds_per_round", train["seconds_per_round"] > 0.0),
        ("training.max_rounds", train["max_rounds"] >= 1),
        ("training.training_share", 0.0 < train["training_share"] <= 1.0),
        ("training.settle_target_of_start", train["settle_target_of_start"] is None
         or 0.5 <= train["settle_target_of_start"] <= 1.0),
        ("monte_carlo.plants", mc["plants"] >= 1),
        ("monte_carlo.seed", mc["seed"] >= 0),
        ("monte_carlo.workers", mc["workers"] is None or mc["workers"] >= 1),
        ("lp_bound.preview_samples", sections["lp_bound"]["preview_samples"] >= 0),
        ("lp_bound.scenarios", all(
            s in PAPER_SCENARIOS for s in sections["lp_bound"]["scenarios"])),
    ]
    for name, ok in checks:
        if not ok:
            section, field = name.split(".")
            raise CommissionError(f"{path}: {name} is out of range: {sections[section][field]!r}")
    return CommissionRecipe(source=path, **sections)


def planned_rounds(recipe: CommissionRecipe, seconds: float) -> int:
    """Training rounds that fit in ``seconds`` at ``seconds_per_round``: 1 to ``max_rounds``."""
    t = recipe.training
    return max(1, min(int(t["max_rounds"]), int(seconds // float(t["seconds_per_round"]))))


def _merged(base: Any, override: Any) -> Any:
    """``override`` laid over ``base``: mappings field by field, at every depth; anything else
    (a list, a number) replaced.
    """
    if isinstance(base, Mapping) and isinstance(override, Mapping):
        return {**base, **{k: _merged(base.get(k), v) for k, v in override.items()}}
    return override


def training_recipe(recipe: CommissionRecipe, profile_file: str | Path,
                    rounds: int) -> SpecializedRecipe:
    """The base training recipe with the overrides (merged field by field into its mappings,
    lists replaced), trained over ``profile_file``.

    The base's stages are kept and their rounds scaled so that they sum to ``rounds`` (each
    stage at least one); ``robust.profile`` is the file, ``robust.warm_start_from`` the recipe's.

    Raises
    ------
    CommissionError
        The base is not a robust recipe, or an override is invalid.
    """
    t = recipe.training
    base = t["base"]
    shipped = package_data_dir("rfl_inverse_controller", "config")
    base_path = shipped / f"{base}.yaml" if base in ("robust", "specialized") else \
        (recipe.source.parent / base if not Path(base).is_absolute() else Path(base))
    try:
        spec = load_specialized_recipe(base_path)
        data = spec.to_dict()
        for key, value in dict(t["overrides"]).items():
            if key not in data:
                raise CommissionError(f"{recipe.source}: training.overrides: unknown field "
                                      f"'{key}'")
            data[key] = _merged(data[key], value)
        if data.get("robust") is None:
            raise CommissionError(f"{recipe.source}: training.base {base} has no robust "
                                  "section: commissioning trains over the identified profile")
        stages = list(data["lbfgs"].get("stages") or [{"rounds": data["lbfgs"]["rounds"]}])
        total = sum(int(st["rounds"]) for st in stages)
        scaled = [max(1, round(int(st["rounds"]) * rounds / total)) for st in stages]
        scaled[-1] = max(1, scaled[-1] + rounds - sum(scaled))
        data["lbfgs"] = {**data["lbfgs"],
                         "stages": [{**st, "rounds": n} for st, n in zip(stages, scaled)]}
        data["robust"] = {**data["robust"], "profile": str(profile_file),
                          "warm_start_from": t["warm_start_from"]}
        data["name"] = t["name"]
        data["model_file"] = None
        return SpecializedRecipe(**data)
    except CommissionError:
        raise
    except Exception as exc:  # SpecializedError, TypeError of a bad override
        raise CommissionError(f"{recipe.source}: training: {exc}") from None
