"""Reading an ONNX file's graph without the ``onnx`` package: the messages a controller uses.

Importing ``onnx`` costs every process about 1.5 s of CPU (its ``ml_dtypes`` extension registers
its number types with numpy at import), more than starting a node. A controller's graph needs
only a few of the ONNX messages, so this module declares them (same names, field numbers and
types as ``onnx.proto``; fields it does not declare are kept as unknown fields and skipped) in a
descriptor pool of its own and parses the file with ``protobuf``, which ``onnx`` is built on.

:func:`read_model` parses a file, :func:`tensor_array` turns a ``TensorProto`` into a numpy array
and :func:`attribute_value` reads an ``AttributeProto``. Both accept ``onnx``'s own messages too.
A tensor of a type numpy has no dtype for (bfloat16, the float8 / float4 / int4 families,
strings) or with its data in an external file is handed to ``onnx.numpy_helper``, the one case
that still imports ``onnx``.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message, message_factory

from rfl_inverse_controller.policy.errors import PolicyError

__all__ = ["attribute_value", "read_model", "tensor_array"]

_F = descriptor_pb2.FieldDescriptorProto
_ONE, _MANY = _F.LABEL_OPTIONAL, _F.LABEL_REPEATED
#: message -> (field, number, type or message name, label), as in onnx.proto.
_SCHEMA: dict[str, tuple[tuple[str, int, int | str, int], ...]] = {
    "TensorProto": (
        ("dims", 1, _F.TYPE_INT64, _MANY), ("data_type", 2, _F.TYPE_INT32, _ONE),
        ("float_data", 4, _F.TYPE_FLOAT, _MANY), ("int32_data", 5, _F.TYPE_INT32, _MANY),
        ("string_data", 6, _F.TYPE_BYTES, _MANY), ("int64_data", 7, _F.TYPE_INT64, _MANY),
        ("name", 8, _F.TYPE_STRING, _ONE), ("raw_data", 9, _F.TYPE_BYTES, _ONE),
        ("double_data", 10, _F.TYPE_DOUBLE, _MANY), ("uint64_data", 11, _F.TYPE_UINT64, _MANY),
        ("data_location", 14, _F.TYPE_INT32, _ONE),
    ),
    "AttributeProto": (
        ("name", 1, _F.TYPE_STRING, _ONE), ("f", 2, _F.TYPE_FLOAT, _ONE),
        ("i", 3, _F.TYPE_INT64, _ONE), ("s", 4, _F.TYPE_BYTES, _ONE),
        ("t", 5, "TensorProto", _ONE), ("floats", 7, _F.TYPE_FLOAT, _MANY),
        ("ints", 8, _F.TYPE_INT64, _MANY), ("type", 20, _F.TYPE_INT32, _ONE),
    ),
    "NodeProto": (
        ("input", 1, _F.TYPE_STRING, _MANY), ("output", 2, _F.TYPE_STRING, _MANY),
        ("name", 3, _F.TYPE_STRING, _ONE), ("op_type", 4, _F.TYPE_STRING, _ONE),
        ("attribute", 5, "AttributeProto", _MANY),
    ),
    "ValueInfoProto": (("name", 1, _F.TYPE_STRING, _ONE),),
    "GraphProto": (
        ("node", 1, "NodeProto", _MANY), ("name", 2, _F.TYPE_STRING, _ONE),
        ("initializer", 5, "TensorProto", _MANY), ("input", 11, "ValueInfoProto", _MANY),
        ("output", 12, "ValueInfoProto", _MANY),
    ),
    "ModelProto": (("graph", 7, "GraphProto", _ONE),),
}
_PACKAGE = "rfl_onnx_subset"

#: TensorProto.DataType -> little-endian numpy dtype of its ``raw_data``.
_RAW_DTYPES = {
    1: "<f4", 2: "u1", 3: "i1", 4: "<u2", 5: "<i2", 6: "<i4", 7: "<i8", 9: "?", 10: "<f2",
    11: "<f8", 12: "<u4", 13: "<u8", 14: "<c8", 15: "<c16",
}
#: TensorProto.DataType -> the typed field that holds its values when ``raw_data`` is empty.
_TYPED_FIELDS = {
    1: "float_data", 14: "float_data", 11: "double_data", 15: "double_data",
    7: "int64_data", 12: "uint64_data", 13: "uint64_data",
    2: "int32_data", 3: "int32_data", 4: "int32_data", 5: "int32_data", 6: "int32_data",
    9: "int32_data", 10: "int32_data",
}
_FLOAT16 = 10
_COMPLEX = (14, 15)
_EXTERNAL = 1  # TensorProto.DataLocation.EXTERNAL
#: AttributeProto.AttributeType -> the field that holds it (FLOAT, INT, STRING, TENSOR, ...).
_ATTRIBUTE_FIELDS = {1: "f", 2: "i", 3: "s", 4: "t", 6: "floats", 7: "ints"}


@cache
def _model_class() -> type[message.Message]:
    """The ``ModelProto`` class of the subset, built once in a descriptor pool of its own."""
    file = descriptor_pb2.FileDescriptorProto(name="rfl_onnx_subset.proto", package=_PACKAGE,
                                              syntax="proto2")
    for name, fields in _SCHEMA.items():
        msg = file.message_type.add(name=name)
        for field, number, kind, label in fields:
            entry = msg.field.add(name=field, number=number, label=label)
            if isinstance(kind, str):
                entry.type, entry.type_name = _F.TYPE_MESSAGE, f".{_PACKAGE}.{kind}"
            else:
                entry.type = kind
    pool = descriptor_pool.DescriptorPool()
    pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(f"{_PACKAGE}.ModelProto"))


def read_model(path: str | Path) -> Any:
    """The ``ModelProto`` of the ONNX file at ``path`` (its graph, nodes, initializers, names).

    Raises
    ------
    PolicyError
        The file cannot be read or is not a protobuf message.
    """
    try:
        return _model_class().FromString(Path(path).read_bytes())
    except (OSError, message.DecodeError) as exc:
        raise PolicyError(f"{path}: cannot read the ONNX model ({exc})") from exc


def tensor_array(tensor: Any, base_dir: str | Path = "") -> np.ndarray:
    """The values of a ``TensorProto`` as a numpy array of its shape.

    ``base_dir`` is the model's folder, where a tensor with external data finds its file.
    """
    dtype = _RAW_DTYPES.get(tensor.data_type)
    if dtype is None or tensor.data_location == _EXTERNAL:
        return _onnx_tensor_array(tensor, base_dir)
    shape = tuple(int(d) for d in tensor.dims)
    if tensor.raw_data:
        return np.frombuffer(tensor.raw_data, dtype=dtype).reshape(shape)
    values = np.asarray(getattr(tensor, _TYPED_FIELDS[tensor.data_type]))
    if tensor.data_type == _FLOAT16:  # its bits, one per int32
        return values.astype(np.uint16).view(np.float16).reshape(shape)
    if tensor.data_type in _COMPLEX:  # real and imaginary parts, interleaved
        return values.astype(np.dtype(dtype).char.lower()).view(dtype).reshape(shape)
    return values.astype(dtype).reshape(shape)


def attribute_value(attr: Any, base_dir: str | Path = "") -> Any:
    """The value of an ``AttributeProto``: a float, int, bytes, array or list of numbers."""
    field = _ATTRIBUTE_FIELDS.get(attr.type)
    if field is None:
        import onnx  # graphs, sparse tensors, type protos: onnx's own reader

        return onnx.helper.get_attribute_value(
            onnx.AttributeProto.FromString(attr.SerializeToString()))
    if field == "t":
        return tensor_array(attr.t, base_dir)
    value = getattr(attr, field)
    return list(value) if field in ("floats", "ints") else value


def _onnx_tensor_array(tensor: Any, base_dir: str | Path) -> np.ndarray:
    """``onnx.numpy_helper.to_array`` of ``tensor`` (the types numpy has no dtype for)."""
    import onnx
    from onnx import numpy_helper

    proto = onnx.TensorProto.FromString(tensor.SerializeToString())
    return numpy_helper.to_array(proto, str(base_dir))
