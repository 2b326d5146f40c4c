"""The recipe of specialized (closed-loop) inverse learning (``config/specialized.yaml``).

:class:`SpecializedRecipe` lists everything
:func:`~rfl_inverse_controller.training.specialized.train_specialized` does: the preview
offsets and hidden layers of the network, the warm start, the step episodes, the closed-loop
loss and the L-BFGS stages. :func:`load_specialized_recipe`
reads it from YAML and names the file and the field of any error.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.common.files import read_yaml_mapping

__all__ = ["SpecializedError", "SpecializedRecipe", "load_specialized_recipe"]


class SpecializedError(RflError):
    """The specialized-training configuration is invalid."""


@dataclass(frozen=True)
class SpecializedRecipe:
    """Everything :func:`train_specialized` does, as read from ``config/specialized.yaml``.

    Angles in deg, voltages in V, times in s. See the YAML file for what each field means.
    """

    name: str = "S200"
    model_file: str | None = None
    preview_offsets: tuple[int, ...] = (0, 6, 12, 25, 50, 75, 100, 125, 150, 175, 200)
    hidden: tuple[int, ...] = (32, 32)
    seed: int = 0
    warm_start: dict[str, Any] = field(default_factory=lambda: {
        "teacher": "P50", "episodes": 96, "adam_steps": 800, "adam_lr": 3e-3,
        "lbfgs_samples": 60000, "lbfgs_rounds": 6})
    episodes: dict[str, Any] = field(default_factory=lambda: {
        "pre_s": 0.4, "post_s": 3.0, "step_sizes_deg": [10, 15, 20, 25, 30],
        "start_levels_deg": [-20, -10, 0, 10, 20], "level_limit_deg": 22.0,
        "extra_pairs_deg": []})
    loss: dict[str, Any] = field(default_factory=lambda: {
        "settle_after_s": 1.85, "band_margin": 0.7, "band_before_deg": 0.2,
        "overshoot_free_pct": 1.0, "ess_scale_deg": 0.1,
        "weights": {"iae": 10.0, "settle": 20.0, "before": 100.0, "overshoot": 50.0,
                    "ess": 1.0, "du": 1e-3}})
    lbfgs: dict[str, Any] = field(default_factory=lambda: {
        "rounds": 30, "max_iter": 20, "history": 30})
    input_half_ranges: dict[str, float] | None = None
    robust: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        if self.input_half_ranges is not None:
            need = ("theta_ref", "theta", "alpha", "theta_dot", "alpha_dot", "u")
            bad = [k for k in need if not float(self.input_half_ranges.get(k, 0)) > 0]
            if bad:
                raise SpecializedError(f"input_half_ranges.{bad[0]} must be a positive number")
        offsets = tuple(int(p) for p in self.preview_offsets)
        if not offsets or min(offsets) < 0 or len(set(offsets)) != len(offsets):
            raise SpecializedError(
                f"preview_offsets must be distinct whole numbers >= 0, got {self.preview_offsets}")
        object.__setattr__(self, "preview_offsets", offsets)
        hidden = tuple(int(h) for h in self.hidden)
        if not hidden or min(hidden) < 1:
            raise SpecializedError(f"hidden must list positive layer sizes, got {self.hidden}")
        object.__setattr__(self, "hidden", hidden)
        for section, keys in (
            ("warm_start", ("teacher", "episodes", "adam_steps", "adam_lr", "lbfgs_samples",
                            "lbfgs_rounds")),
            ("episodes", ("pre_s", "post_s", "step_sizes_deg", "start_levels_deg",
                          "level_limit_deg")),
            ("loss", ("settle_after_s", "band_margin", "band_before_deg", "overshoot_free_pct",
                      "ess_scale_deg", "weights")),
            ("lbfgs", ("max_iter", "history")),
        ):
            value = getattr(self, section)
            if not isinstance(value, Mapping):
                raise SpecializedError(f"{section} must be a mapping, got {value!r}")
            missing = [k for k in keys if k not in value]
            if missing:
                raise SpecializedError(f"{section}: missing field '{missing[0]}'")
        if self.robust is not None:
            self._check_robust(self.robust)
        w = self.loss["weights"]
        for key in ("iae", "settle", "before", "overshoot", "ess", "du"):
            if key not in w or not float(w[key]) >= 0:
                raise SpecializedError(f"loss.weights.{key} must be a number >= 0")
        post = float(self.episodes["post_s"])
        robust_loss = dict((self.robust or {}).get("loss") or {})
        for st in self.stages():
            settle = max(float(st["loss"]["settle_after_s"]),
                         float(robust_loss.get("settle_after_s", 0.0)))
            if not (post > 1.0 and post > settle >= 0.0):
                raise SpecializedError(
                    f"episodes.post_s ({post}) must exceed 1 s (the e_ss window) and "
                    f"loss.settle_after_s ({settle})")

    @staticmethod
    def _check_robust(robust: Any) -> None:
        """The ``robust`` section: its fields, and numbers where numbers belong."""
        if not isinstance(robust, Mapping):
            raise SpecializedError(f"robust must be a mapping, got {robust!r}")
        known = {"profile", "seed", "plants_per_episode", "corner_pairs_deg", "weight",
                 "warm_start_from", "margin_projection", "loss", "margins"}
        unknown = sorted(set(robust) - known)
        if unknown:
            raise SpecializedError(f"robust: unknown field '{unknown[0]}'")
        missing = [k for k in ("profile", "seed", "plants_per_episode", "weight", "margins")
                   if k not in robust]
        if missing:
            raise SpecializedError(f"robust: missing field '{missing[0]}'")
        projection = robust.get("margin_projection")
        if projection is not None and (not isinstance(projection, Mapping) or any(
                k not in projection for k in ("rounds", "weight", "samples"))):
            raise SpecializedError("robust.margin_projection needs rounds, weight, samples")
        if projection is not None and not robust.get("warm_start_from"):
            raise SpecializedError("robust.margin_projection needs robust.warm_start_from")
        if not int(robust["plants_per_episode"]) >= 1:
            raise SpecializedError("robust.plants_per_episode must be >= 1")
        margins = robust["margins"]
        need = ("levels_deg", "modulus_min", "crossover_modulus_min", "weight")
        if not isinstance(margins, Mapping) or any(k not in margins for k in need):
            raise SpecializedError(f"robust.margins needs {', '.join(need)}")
        for key in ("modulus_min", "crossover_modulus_min"):
            if not 0.0 < float(margins[key]) < 2.0:
                raise SpecializedError(f"robust.margins.{key} must be in (0, 2)")

    def stages(self) -> list[dict[str, Any]]:
        """The closed-loop training stages: ``lbfgs.stages`` (each ``rounds``, optional
        ``saturation_leak`` and ``loss`` overrides merged onto ``loss``), or one stage of
        ``lbfgs.rounds`` rounds.

        A stage with ``adam: {steps, lr}`` takes that many Adam steps per round instead of one
        L-BFGS round: Adam does not need the line search that stalls where the loss has kinks
        (a saturated command, a plateau entering its band).
        """
        raw = self.lbfgs.get("stages") or [{"rounds": self.lbfgs.get("rounds", 0)}]
        out = []
        for j, st in enumerate(raw):
            if not isinstance(st, Mapping) or not int(st.get("rounds", 0)) >= 1:
                raise SpecializedError(f"lbfgs.stages[{j}] needs rounds >= 1")
            unknown = sorted(set(st) - {"rounds", "saturation_leak", "loss", "adam"})
            if unknown:
                raise SpecializedError(f"lbfgs.stages[{j}]: unknown field '{unknown[0]}'")
            adam = st.get("adam")
            if adam is not None and not (
                    isinstance(adam, Mapping) and int(adam.get("steps", 0)) >= 1
                    and float(adam.get("lr", 0.0)) > 0.0):
                raise SpecializedError(
                    f"lbfgs.stages[{j}].adam needs steps >= 1 and lr > 0, got {adam!r}")
            loss = {**self.loss, **dict(st.get("loss") or {})}
            if "weights" in (st.get("loss") or {}):
                loss["weights"] = {**self.loss["weights"], **st["loss"]["weights"]}
            out.append({"rounds": int(st["rounds"]),
                        "saturation_leak": float(st.get("saturation_leak", 0.0)),
                        "loss": loss,
                        "adam": None if adam is None else {"steps": int(adam["steps"]),
                                                           "lr": float(adam["lr"])}})
        return out

    @property
    def preview(self) -> int:
        """Samples of reference preview the deployed controller needs (the largest offset)."""
        return max(self.preview_offsets)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (recorded in the sidecar)."""
        d = asdict(self)
        d["preview_offsets"] = list(self.preview_offsets)
        d["hidden"] = list(self.hidden)
        return d


def load_specialized_recipe(path: str | Path) -> SpecializedRecipe:
    """Read a :class:`SpecializedRecipe` from YAML; unknown fields are an error."""
    path = Path(path)
    data = read_yaml_mapping(path, "specialized-training configuration", SpecializedError)
    known = set(SpecializedRecipe.__dataclass_fields__)
    unknown = sorted(set(data) - known)
    if unknown:
        raise SpecializedError(f"{path}: unknown field '{unknown[0]}'")
    defaults = SpecializedRecipe()
    merged: dict[str, Any] = {}
    for key, value in data.items():
        default = getattr(defaults, key)
        merged[key] = {**default, **value} if isinstance(default, dict) and \
            isinstance(value, Mapping) else value
    try:
        return SpecializedRecipe(**merged)
    except SpecializedError as exc:
        raise SpecializedError(f"{path}: {exc}") from exc
    except (TypeError, ValueError) as exc:
        raise SpecializedError(f"{path}: {exc}") from exc
