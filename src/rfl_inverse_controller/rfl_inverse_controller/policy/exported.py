"""The policy wrapper: an exported controller (``NAME.onnx`` + ``NAME.json`` sidecar).

The sidecar names the regressor (signals, delays, units), the architecture, the training data
and the metrics; the controller node, the offline simulator and the analysis all load a
controller through :func:`load_policy`, so one node runs any exported model.

Sidecar (JSON)::

    {
      "format": "rfl-hil-controller", "version": 1,
      "name": "lqr", "kind": "lqr" | "mlp_inverse" | "pid" | ...,
      "onnx": "lqr.onnx",
      "regressor": {"terms": [{"signal": "theta", "delay": 0, "unit": "deg"}, ...], "length": 6},
      "output": {"name": "voltage", "unit": "V"},
      "architecture": {...}, "training": {...}, "metrics": {...}, "description": "..."
    }
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_inverse_controller.policy.errors import PolicyError
from rfl_inverse_controller.policy.onnx_io import INPUT_NAME, OUTPUT_NAME
from rfl_inverse_controller.policy.regressor import RegressorError, RegressorSpec
from rfl_plant_sim.common.bounds import MAX_ONNX_BYTES, check_file_size
from rfl_plant_sim.common.files import read_json_file, write_atomic

__all__ = [
    "SIDECAR_FORMAT",
    "OnnxPolicy",
    "PolicyError",
    "Sidecar",
    "load_policy",
    "models_dir",
    "resolve_controller",
    "write_sidecar",
]

SIDECAR_FORMAT = "rfl-hil-controller"
SIDECAR_VERSION = 1

FloatArray = NDArray[np.float64]

#: The output's rank: batch x 1.
_OUTPUT_RANK = 2
#: The output's shape for one regressor.
_ONE_VOLTAGE = (1, 1)


@dataclass(frozen=True)
class Sidecar:
    """The parsed sidecar of an exported controller."""

    name: str
    kind: str
    onnx_file: str
    regressor: RegressorSpec
    architecture: dict[str, Any] = field(default_factory=dict)
    training: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)
    description: str = ""

    def to_dict(self) -> dict[str, Any]:
        """The JSON content of the sidecar."""
        return {
            "format": SIDECAR_FORMAT,
            "version": SIDECAR_VERSION,
            "name": self.name,
            "kind": self.kind,
            "onnx": self.onnx_file,
            "description": self.description,
            "regressor": self.regressor.to_dict(),
            "output": {"name": OUTPUT_NAME, "unit": "V"},
            "architecture": self.architecture,
            "training": self.training,
            "metrics": self.metrics,
        }

    @classmethod
    def read(cls, path: Path) -> Sidecar:
        """Parse and validate a sidecar file; errors name the file and the field."""
        data = read_json_file(path, "sidecar", PolicyError)
        if not isinstance(data, dict) or data.get("format") != SIDECAR_FORMAT:
            raise PolicyError(f"{path}: field 'format' must be {SIDECAR_FORMAT!r}")
        for key in ("name", "onnx", "regressor"):
            if key not in data:
                raise PolicyError(f"{path}: missing field '{key}'")
        try:
            spec = RegressorSpec.from_dict(data["regressor"])
        except RegressorError as exc:
            raise PolicyError(f"{path}: field 'regressor': {exc}") from exc
        return cls(
            name=str(data["name"]),
            kind=str(data.get("kind", "unknown")),
            onnx_file=str(data["onnx"]),
            regressor=spec,
            architecture=dict(data.get("architecture") or {}),
            training=dict(data.get("training") or {}),
            metrics=dict(data.get("metrics") or {}),
            description=str(data.get("description", "")),
        )


def write_sidecar(sidecar: Sidecar, path: str | Path) -> Path:
    """Write ``sidecar`` as indented JSON (atomically, creating its folder)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, json.dumps(sidecar.to_dict(), indent=2) + "\n")
    return path


class OnnxPolicy:
    """Runs an exported controller with onnxruntime: regressor (deg, deg/s, V) -> voltage (V).

    Parameters
    ----------
    sidecar_path
        The ``NAME.json`` file; its ``onnx`` field is resolved relative to it.

    Raises
    ------
    PolicyError
        At load, naming the file: the sidecar or the ONNX file is missing, unreadable or
        larger than its bound (:mod:`rfl_plant_sim.common.bounds`); the
        input is not one float64 ``regressor`` as wide as the sidecar's regressor; the output
        is not one ``voltage``, batch x 1; an initializer holds NaN or inf; or the voltage at a
        zero regressor is not finite.
    """

    def __init__(self, sidecar_path: str | Path) -> None:
        import onnxruntime as ort

        self.sidecar_path = Path(sidecar_path)
        self.sidecar = Sidecar.read(self.sidecar_path)
        self.onnx_path = self.sidecar_path.parent / self.sidecar.onnx_file
        if not self.onnx_path.is_file():
            raise PolicyError(f"{self.onnx_path}: ONNX model not found")
        check_file_size(self.onnx_path, MAX_ONNX_BYTES, "ONNX model", PolicyError)
        options = ort.SessionOptions()
        options.intra_op_num_threads = 1
        options.inter_op_num_threads = 1
        try:
            self._session = ort.InferenceSession(
                str(self.onnx_path), options, providers=["CPUExecutionProvider"]
            )
        except Exception as exc:  # onnxruntime raises its own exception types
            raise PolicyError(f"{self.onnx_path}: cannot load ONNX model ({exc})") from exc
        inputs = self._session.get_inputs()
        if len(inputs) != 1 or inputs[0].name != INPUT_NAME:
            raise PolicyError(f"{self.onnx_path}: expected one input named '{INPUT_NAME}'")
        width = inputs[0].shape[-1]
        if width != len(self.sidecar.regressor):
            raise PolicyError(
                f"{self.sidecar_path}: regressor has {len(self.sidecar.regressor)} terms but "
                f"{self.onnx_path.name} takes {width} inputs"
            )
        if inputs[0].type != "tensor(double)":
            raise PolicyError(f"{self.onnx_path}: input must be float64, got {inputs[0].type}")
        self._check_output()
        self._check_constants()
        self._buffer = np.zeros((1, width))
        self._check_zero_regressor()

    def _check_output(self) -> None:
        """Refuse an output other than one ``voltage``, batch x 1 (a symbolic batch is fine)."""
        outputs = self._session.get_outputs()
        names = ", ".join(repr(o.name) for o in outputs)
        if len(outputs) != 1 or outputs[0].name != OUTPUT_NAME:
            raise PolicyError(
                f"{self.onnx_path}: expected one output named '{OUTPUT_NAME}', got {names}"
            )
        shape = list(outputs[0].shape)
        fixed_wider = any(isinstance(d, int) and d != 1 for d in shape[1:])
        if fixed_wider or len(shape) != _OUTPUT_RANK:
            raise PolicyError(
                f"{self.onnx_path}: output '{OUTPUT_NAME}' has shape {shape}, expected batch x 1"
            )

    def _check_constants(self) -> None:
        """Refuse an initializer or ``Constant`` node that holds NaN or inf."""
        from rfl_inverse_controller.policy.onnx_graph import check_finite_constants
        from rfl_inverse_controller.policy.onnx_proto import read_model

        check_finite_constants(read_model(self.onnx_path).graph, str(self.onnx_path))

    def _check_zero_regressor(self) -> None:
        """Evaluate once at a zero regressor: one finite voltage or a :class:`PolicyError`."""
        try:
            out = np.asarray(
                self._session.run([OUTPUT_NAME], {INPUT_NAME: np.zeros_like(self._buffer)})[0]
            )
        except Exception as exc:  # onnxruntime raises its own exception types
            first_line = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise PolicyError(
                f"{self.onnx_path}: cannot evaluate at a zero regressor ({first_line})"
            ) from exc
        if out.shape != _ONE_VOLTAGE:
            raise PolicyError(
                f"{self.onnx_path}: output '{OUTPUT_NAME}' is {out.shape} for one regressor, "
                f"expected {_ONE_VOLTAGE}"
            )
        if not np.all(np.isfinite(out)):
            raise PolicyError(
                f"{self.onnx_path}: the voltage at a zero regressor is {float(out[0, 0])}, "
                "expected a finite value"
            )

    @property
    def name(self) -> str:
        """The controller's name from its sidecar."""
        return self.sidecar.name

    @property
    def regressor(self) -> RegressorSpec:
        """The regressor the model expects."""
        return self.sidecar.regressor

    def __call__(self, phi: FloatArray) -> float:
        """One voltage (V) for one regressor vector."""
        self._buffer[0, :] = phi
        out = self._session.run([OUTPUT_NAME], {INPUT_NAME: self._buffer})[0]
        return float(out[0, 0])

    def batch(self, X: FloatArray) -> FloatArray:
        """Voltages (V) for a (batch, L) matrix of regressors."""
        X = np.ascontiguousarray(X, dtype=np.float64)
        return np.asarray(self._session.run([OUTPUT_NAME], {INPUT_NAME: X})[0][:, 0])


def models_dir() -> Path:
    """The shipped models folder of rfl_inverse_controller."""
    from rfl_plant_sim.common.files import package_data_dir

    return package_data_dir("rfl_inverse_controller", "models")


def resolve_controller(name_or_path: str | Path) -> Path:
    """The sidecar path for a shipped controller name (``lqr``, ``C5``) or a path.

    A path may name the ``.json`` sidecar, the ``.onnx`` file, or the stem of both.
    """
    candidate = Path(name_or_path)
    if candidate.suffix in (".json", ".onnx"):
        sidecar = candidate.with_suffix(".json")
    elif candidate.parent != Path(".") or candidate.exists():
        sidecar = candidate.with_suffix(".json")
    else:
        sidecar = models_dir() / f"{name_or_path}.json"
        if not sidecar.is_file():
            known = sorted(p.stem for p in models_dir().glob("*.json"))
            raise PolicyError(
                f"unknown controller {str(name_or_path)!r}; shipped: {', '.join(known)}"
            )
    if not sidecar.is_file():
        raise PolicyError(f"{sidecar}: sidecar not found")
    return sidecar


def load_policy(name_or_path: str | Path) -> OnnxPolicy:
    """Load a controller by shipped name or path (see :func:`resolve_controller`)."""
    return OnnxPolicy(resolve_controller(name_or_path))
