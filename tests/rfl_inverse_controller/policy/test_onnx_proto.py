"""The ONNX reader without ``onnx`` agrees with ``onnx`` itself: the same field numbers and types
as onnx.proto, the same arrays from every tensor encoding, the same attribute values; and a
process that loads a policy does not import ``onnx``.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from rfl_inverse_controller.policy.errors import PolicyError
from rfl_inverse_controller.policy.onnx_proto import (
    _SCHEMA,
    attribute_value,
    read_model,
    tensor_array,
)

_KINDS = {
    "TYPE_INT64": 3, "TYPE_INT32": 5, "TYPE_FLOAT": 2, "TYPE_BYTES": 12, "TYPE_STRING": 9,
    "TYPE_DOUBLE": 1, "TYPE_UINT64": 4,
}


@pytest.mark.parametrize("name", sorted(_SCHEMA))
def test_the_subset_has_onnx_numbers_and_wire_types(name: str) -> None:
    theirs = getattr(onnx, name).DESCRIPTOR
    for field, number, kind, label in _SCHEMA[name]:
        their = theirs.fields_by_name[field]
        assert their.number == number, (name, field)
        assert their.is_repeated == (label == 3), (name, field)
        if isinstance(kind, str):
            assert their.message_type.name == kind, (name, field)
        elif their.enum_type is not None:  # an enum is a varint on the wire, read as int32
            assert kind == 5, (name, field)
        else:
            assert their.type == kind, (name, field)


def _model(tmp_path: Path, tensors: list[TensorProto], attrs: dict) -> Path:
    node = helper.make_node("Constant", [], ["c"], **attrs)
    graph = helper.make_graph([node], "g", [], [helper.make_tensor_value_info(
        "c", TensorProto.FLOAT, None)], initializer=tensors)
    path = tmp_path / "m.onnx"
    onnx.save(helper.make_model(graph), str(path))
    return path


_ARRAYS = [
    np.array([[1.5, -2.0], [np.inf, 3.0]], dtype=np.float32),
    np.arange(6, dtype=np.float64).reshape(3, 2) / 7.0,
    np.array([1, -2, 3], dtype=np.int8), np.array([250, 3], dtype=np.uint8),
    np.array([-30000, 7], dtype=np.int16), np.array([65000, 1], dtype=np.uint16),
    np.array([-(2**31), 5], dtype=np.int32), np.array([2**40, -1], dtype=np.int64),
    np.array([2**32 + 1, 2], dtype=np.uint64),
    np.array([4_000_000_000], dtype=np.uint32), np.array([True, False]),
    np.array([0.5, np.nan, -65504.0], dtype=np.float16),
    np.array([1 + 2j, -3j], dtype=np.complex64), np.array([1e300 + 1j], dtype=np.complex128),
    np.array(2.5, dtype=np.float64),
]


@pytest.mark.parametrize("raw", [True, False], ids=["raw_data", "typed_fields"])
@pytest.mark.parametrize("array", _ARRAYS, ids=lambda a: f"{a.dtype}{a.shape}")
def test_tensor_arrays_equal_onnx_numpy_helper(tmp_path: Path, array: np.ndarray,
                                               raw: bool) -> None:
    dtype = helper.np_dtype_to_tensor_dtype(array.dtype)
    values = array.ravel() if raw else array.ravel().tolist()
    if raw:
        tensor = helper.make_tensor("x", dtype, array.shape, array.tobytes(), raw=True)
    else:
        tensor = helper.make_tensor("x", dtype, array.shape, values)
    path = _model(tmp_path, [tensor], {"value_float": 1.0})
    (mine,) = read_model(path).graph.initializer
    expected = numpy_helper.to_array(onnx.load(str(path)).graph.initializer[0])
    got = tensor_array(mine, tmp_path)
    assert got.dtype == expected.dtype and got.shape == expected.shape
    np.testing.assert_array_equal(got, expected)


def test_types_numpy_lacks_and_external_data_go_through_onnx(tmp_path: Path) -> None:
    bf16 = helper.make_tensor("b", TensorProto.BFLOAT16, [2], [1.0, -2.0])
    big = numpy_helper.from_array(np.linspace(0, 1, 4096), "big")
    graph = helper.make_graph([], "g", [], [], initializer=[bf16, big])
    path = tmp_path / "ext.onnx"
    onnx.save(helper.make_model(graph), str(path), save_as_external_data=True,
              location="ext.data", size_threshold=1024)
    mine = {t.name: t for t in read_model(path).graph.initializer}
    theirs = {t.name: t for t in onnx.load(str(path)).graph.initializer}
    for name in ("b", "big"):
        np.testing.assert_array_equal(tensor_array(mine[name], tmp_path),
                                      numpy_helper.to_array(theirs[name]))


@pytest.mark.parametrize("attrs", [
    {"value_float": 2.5}, {"value_floats": [1.0, np.inf]}, {"value_int": 7},
    {"value_ints": [1, -2]}, {"value_string": "volt"},
    {"value": numpy_helper.from_array(np.array([[1.0, 2.0]]), "v")},
], ids=lambda a: next(iter(a)))
def test_attribute_values_equal_onnx_helper(tmp_path: Path, attrs: dict) -> None:
    path = _model(tmp_path, [], attrs)
    (mine,) = read_model(path).graph.node[0].attribute
    (theirs,) = onnx.load(str(path)).graph.node[0].attribute
    got, expected = attribute_value(mine), helper.get_attribute_value(theirs)
    if isinstance(expected, TensorProto):
        expected = numpy_helper.to_array(expected)
    np.testing.assert_array_equal(got, expected)


def test_a_file_that_is_not_protobuf_names_itself(tmp_path: Path) -> None:
    path = tmp_path / "junk.onnx"
    path.write_bytes(b"\xff" * 64)
    with pytest.raises(PolicyError, match="junk.onnx: cannot read the ONNX model"):
        read_model(path)


def test_loading_every_kind_of_policy_does_not_import_onnx() -> None:
    code = ("import sys\n"
            "from rfl_inverse_controller.policy.exported import load_policy\n"
            "from rfl_inverse_controller.policy.numpy_eval import NumpyOnnxPolicy\n"
            "for name in ('lqr', 'C1', 'S200'):\n"
            "    load_policy(name)\n"
            "    NumpyOnnxPolicy(load_policy(name).onnx_path)\n"
            "print('onnx' in sys.modules, 'ml_dtypes' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120)
    assert out.stdout.split() == ["False", "False"], out.stderr
