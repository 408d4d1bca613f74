"""Model files and engine exports.

* :func:`save_model` / :func:`load_model` - safetensors + JSON model files
  (:mod:`gfnn.io.modelfile`; :func:`read_model_file` is torch-free).
* :func:`export_onnx` - ONNX graph with normalisation and gamma inside
  (:mod:`gfnn.io.onnx_export`).
* :func:`export_bin` - raw little-endian ``.bin`` weights + JSON manifest
  (:mod:`gfnn.io.raw_export`).

Importing this package does not import torch; the torch-using functions import it
when called.
"""

from gfnn.io.modelfile import (
    FORMAT_VERSION,
    ModelFileError,
    load_model,
    model_paths,
    read_model_file,
    save_model,
)


def export_onnx(*args, **kwargs):
    from gfnn.io.onnx_export import export_onnx as f

    return f(*args, **kwargs)


def export_bin(*args, **kwargs):
    from gfnn.io.raw_export import export_bin as f

    return f(*args, **kwargs)


export_onnx.__doc__ = "See :func:`gfnn.io.onnx_export.export_onnx`."
export_bin.__doc__ = "See :func:`gfnn.io.raw_export.export_bin`."

__all__ = [
    "FORMAT_VERSION",
    "ModelFileError",
    "export_bin",
    "export_onnx",
    "load_model",
    "model_paths",
    "read_model_file",
    "save_model",
]
