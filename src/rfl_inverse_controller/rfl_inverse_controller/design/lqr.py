"""LQR baseline with reference feed-forward, exported through the same ONNX + sidecar path.

The law is linear in the regressor ``phi = [theta(k), alpha(k), theta_dot(k), alpha_dot(k),
u(k-1), theta_ref(k)]`` (deg, deg/s, V):

    x_hat(k) = M^-1 [y(k); ydot(k) - C B u(k-1)],   M = [C; C A]
    u(k)     = -K x_hat(k) + N theta_ref(k)

with K the discrete LQR gain of the model's integrator and N the feed-forward that gives unit
DC gain from theta_ref to theta. ``[C; C A]`` has full rank for the RFL model
(docs/conventions.md, Sample timing: the rates are from the left).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import control
import numpy as np
from numpy.typing import NDArray

from rfl_inverse_controller.policy.exported import Sidecar, write_sidecar
from rfl_inverse_controller.policy.mlp import linear_law
from rfl_inverse_controller.policy.onnx_export import export_onnx
from rfl_inverse_controller.policy.regressor import RegressorSpec
from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.common.files import read_yaml_mapping
from rfl_plant_sim.plant.model import PlantModel, load_model_file, paper_model_path

__all__ = ["LQR_REGRESSOR", "LqrDesign", "LqrError", "design_lqr", "export_lqr", "load_lqr_config"]

FloatArray = NDArray[np.float64]

LQR_REGRESSOR = RegressorSpec.parse(
    ["theta@0", "alpha@0", "theta_dot@0", "alpha_dot@0", "u@1", "theta_ref@0"]
)


class LqrError(RflError):
    """The LQR configuration is invalid or the design fails."""


@dataclass(frozen=True)
class LqrDesign:
    """A designed LQR: state gain ``K`` (1, n), feed-forward ``N``, and the regressor weights."""

    K: FloatArray
    N: float
    weights: FloatArray
    closed_loop_poles: NDArray[np.complex128]
    q_output: tuple[float, ...]
    r_input: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary for the sidecar."""
        return {
            "K": self.K.ravel().tolist(),
            "N": self.N,
            "regressor_weights": self.weights.tolist(),
            "closed_loop_poles_z": [[p.real, p.imag] for p in self.closed_loop_poles],
            "spectral_radius": float(np.max(np.abs(self.closed_loop_poles))),
            "q_output": list(self.q_output),
            "r_input": self.r_input,
        }


def design_lqr(model: PlantModel, q_output: tuple[float, ...], r_input: float) -> LqrDesign:
    """Design the discrete LQR on the model's own integrator (Euler by default)."""
    q = np.asarray(q_output, dtype=np.float64)
    if q.shape != (4,) or np.any(q < 0) or not np.all(np.isfinite(q)):
        raise LqrError(f"q_output must be 4 non-negative numbers, got {list(q_output)}")
    if not (np.isfinite(r_input) and r_input > 0):
        raise LqrError(f"r_input must be positive, got {r_input}")
    if model.order != 4:
        raise LqrError(f"the output-feedback LQR needs a 4th-order model, got n={model.order}")
    A, B, C = model.A, model.B, model.C
    Ad, Bd = model.discrete()
    M = np.vstack([C, C @ A])
    if np.linalg.matrix_rank(M) < 4:
        raise LqrError("[C; C A] is singular: the state cannot be rebuilt from y and ydot")
    Q = M.T @ np.diag(q) @ M
    K, _, poles = control.dlqr(Ad, Bd, (Q + Q.T) / 2.0, np.array([[r_input]]))
    K = np.asarray(K, dtype=np.float64)
    N = 1.0 / float((C[0] @ np.linalg.solve(np.eye(4) - Ad + Bd @ K, Bd))[0])
    Minv = np.linalg.inv(M)
    state_weights = -(K @ Minv).ravel()  # acts on [theta, alpha, theta_dot', alpha_dot']
    cb = (C @ B).ravel()
    u_prev_weight = -float(state_weights[2] * cb[0] + state_weights[3] * cb[1])
    weights = np.concatenate([state_weights, [u_prev_weight, N]])
    return LqrDesign(K, N, weights, np.asarray(poles), tuple(map(float, q)), float(r_input))


def load_lqr_config(path: str | Path) -> dict[str, Any]:
    """Read the LQR YAML (``q_output``, ``r_input``, ``model_file``, ``name``)."""
    path = Path(path)
    data = read_yaml_mapping(path, "LQR configuration", LqrError)
    for key in ("q_output", "r_input"):
        if key not in data:
            raise LqrError(f"{path}: missing field '{key}'")
    return data


def export_lqr(config_path: str | Path, out_dir: str | Path) -> Path:
    """Design the LQR of ``config_path`` and write ``NAME.onnx`` + ``NAME.json`` to ``out_dir``."""
    cfg = load_lqr_config(config_path)
    model_file = cfg.get("model_file") or paper_model_path()
    model = load_model_file(model_file)
    design = design_lqr(model, tuple(cfg["q_output"]), float(cfg["r_input"]))
    name = str(cfg.get("name", "lqr"))
    out_dir = Path(out_dir)
    export_onnx(linear_law(design.weights), out_dir / f"{name}.onnx", name=name)
    sidecar = Sidecar(
        name=name,
        kind="lqr",
        onnx_file=f"{name}.onnx",
        regressor=LQR_REGRESSOR,
        architecture={"type": "linear", "layers": [{"size": 1, "activation": "linear"}]},
        training={
            "method": "discrete LQR (python-control dlqr) with reference feed-forward",
            "model": model.name,
            "discretization": model.discretization,
            "dt": model.dt,
            **design.to_dict(),
        },
        description="LQR on (theta, alpha, theta_dot, alpha_dot) with feed-forward; baseline.",
    )
    return write_sidecar(sidecar, out_dir / f"{name}.json")
