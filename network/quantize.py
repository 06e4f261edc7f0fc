"""int8 quantization of an ONNX detector with onnxruntime's quantization tools.

    python -m objecttracker.network.quantize MODEL OUT [--calibration IMAGES_DIR] [--arch yolox]
                               [--max-images N] [--input-size S] [--ops conv|all]
                               [--method minmax|percentile|entropy] [--per-tensor]

Without ``--calibration`` the weights are quantized ahead of time and the activations
at run time (``quantize_dynamic``: ``ConvInteger`` with ``DynamicQuantizeLinear``).
With it, activation ranges are calibrated on up to ``--max-images`` frames of that
folder (evenly spaced over its sorted images), each preprocessed exactly as the
detector does it (the registered architecture's own ``preprocess``), and the model is
written in QDQ format (``quantize_static``), which onnxruntime fuses into
``QLinearConv`` & co. at load time.

Choices, each measured on YOLOX-nano (docs/results/detectors.md has the figures):

- weights int8 **per channel** (per output channel of each Conv): per-tensor weights
  lose every detection of YOLOX-nano, whose depthwise convolutions have per-channel
  ranges far apart. Per-channel ``DequantizeLinear`` needs opset 13, so older models
  are converted first (``onnx.version_converter``).
- static: activations uint8 asymmetric (int8 symmetric activations also lose every
  detection), MinMax calibration; only the weight-bearing ops (Conv, MatMul, Gemm)
  by default, since quantizing the SiLU/Sigmoid/Mul chains too (``--ops all``) makes
  the model slower still on CPU without gaining accuracy.
- dynamic: weights uint8 (int8 weights run ``ConvInteger`` on a slow path); the
  depthwise convolutions (``group > 1``) and the first convolution (raw pixels) stay
  float, as quantizing them dynamically destroys YOLOX-nano's detections.

Errors the user can fix (missing model or folder, no images, an architecture without
a preprocess, a file onnxruntime cannot load) are one line on stderr and exit 2.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from objecttracker.core.errors import UserError

PROG = "objecttracker.network.quantize"
EXIT_OK, EXIT_BAD_INPUT = 0, 2
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp")
WEIGHT_OPS = ("Conv", "MatMul", "Gemm")
MIN_OPSET = 13  # per-channel QuantizeLinear/DequantizeLinear (axis attribute)
DEFAULT_MAX_IMAGES = 32


# ----------------------------------------------------------------------- model helpers
def _load_onnx(path: Path) -> Any:
    import onnx

    if not path.is_file():
        raise UserError(f"model not found: {path}")
    try:
        return onnx.load(str(path))
    except Exception as exc:  # protobuf DecodeError and friends
        reason = " ".join(str(exc).split())[:160] or type(exc).__name__
        raise UserError(f"cannot read {path} as an ONNX model: {reason}") from None


def _opset(model: Any) -> int:
    return max((o.version for o in model.opset_import if o.domain in ("", "ai.onnx")), default=0)


def _graph_input(model: Any) -> str:
    """The name of the model's single image input (initializers listed as inputs aside)."""
    initializers = {t.name for t in model.graph.initializer}
    inputs = [i.name for i in model.graph.input if i.name not in initializers]
    if len(inputs) != 1:
        raise UserError(f"expected a model with one image input, found {len(inputs)}: "
                        f"{', '.join(inputs) or 'none'}")
    return inputs[0]


def _conv_group(node: Any) -> int:
    return next((a.i for a in node.attribute if a.name == "group"), 1)


def dynamic_exclusions(model: Any) -> list[str]:
    """Conv nodes kept in float by dynamic quantization: the first, and every depthwise one."""
    convs = [n for n in model.graph.node if n.op_type == "Conv"]
    excluded = [n.name for n in convs if _conv_group(n) > 1]
    if convs and convs[0].name not in excluded:
        excluded.append(convs[0].name)
    return excluded


def _prepare(model: Any, work: Path) -> Path:
    """Write ``model`` to ``work`` at opset >= 13, every node named (exclusions use names)."""
    import onnx
    from onnx import version_converter

    if _opset(model) < MIN_OPSET:
        try:
            model = version_converter.convert_version(model, MIN_OPSET)
        except Exception as exc:
            raise UserError(f"cannot convert the model from opset {_opset(model)} to "
                            f"{MIN_OPSET} (needed for per-channel int8): "
                            f"{' '.join(str(exc).split())[:160]}") from None
    for i, node in enumerate(model.graph.node):
        if not node.name:
            node.name = f"{node.op_type}_{i}"
    path = work / "prepared.onnx"
    onnx.save(model, str(path))
    return path


# ----------------------------------------------------------------------- calibration
def calibration_images(folder: str | Path, max_images: int = DEFAULT_MAX_IMAGES) -> list[Path]:
    """Up to ``max_images`` images of ``folder`` (or its ``img1/``), evenly spaced, sorted."""
    folder = Path(folder).expanduser()
    if not folder.is_dir():
        raise UserError(f"calibration folder not found: {folder}")
    if (folder / "img1").is_dir():  # a MOTChallenge sequence folder
        folder = folder / "img1"
    images = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not images:
        raise UserError(f"no images ({', '.join(IMAGE_SUFFIXES)}) in calibration folder "
                        f"{folder}")
    if len(images) > max_images:
        picks = np.linspace(0, len(images) - 1, max_images).round().astype(int)
        images = [images[i] for i in dict.fromkeys(picks.tolist())]
    return images


def preprocessor(arch: str, model: Path, input_size: int | None = None):  # -> callable
    """The registered ``arch`` detector's own ``preprocess``, returning only the blob.

    The detector is built on the float model with the COCO label list, as the
    pipeline would build it; only its preprocessing is used.
    """
    from objecttracker.network.registry import DetectorSettings, create_detector

    detector = create_detector(DetectorSettings.of(model, arch, confidence=0.5, nms=0.5,
                                                   input_size=input_size, classes=[],
                                                   dataset="COCO"))
    preprocess = getattr(detector, "preprocess", None)
    if not callable(preprocess):
        detector.close()
        raise UserError(f"architecture '{arch}' has no preprocess() to calibrate with; "
                        "quantize without --calibration (dynamic)")

    def blob(image: np.ndarray) -> np.ndarray:
        out = preprocess(image)
        if isinstance(out, tuple):  # (blob, scale, ...) as YOLOX returns it
            out = next(x for x in out if isinstance(x, np.ndarray))
        return np.ascontiguousarray(out, dtype=np.float32)

    blob.close = detector.close  # type: ignore[attr-defined]
    return blob


def _reader(input_name: str, images: list[Path], blob) -> Any:
    import cv2
    from onnxruntime.quantization import CalibrationDataReader

    class FrameReader(CalibrationDataReader):
        """Feeds each calibration image, preprocessed by the detector, once."""

        def __init__(self) -> None:
            self._items: Iterator[Path] = iter(images)

        def get_next(self) -> dict[str, np.ndarray] | None:
            path = next(self._items, None)
            if path is None:
                return None
            image = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if image is None:
                raise UserError(f"cannot read calibration image {path}")
            return {input_name: blob(image)}

    return FrameReader()


# ----------------------------------------------------------------------- quantization
@dataclass(frozen=True)
class QuantizeOptions:
    """How to quantize: dynamic without ``calibration`` images, static QDQ with them
    (``arch`` preprocesses them at ``input_size``; at most ``max_images``), ``ops``
    ``conv`` or ``all``, calibration ``method`` minmax, percentile or entropy."""

    calibration: str | Path | None = None
    arch: str = "yolox"
    max_images: int = DEFAULT_MAX_IMAGES
    input_size: int | None = None
    ops: str = "conv"
    method: str = "minmax"
    per_channel: bool = True


CALIBRATION_METHODS = ("minmax", "percentile", "entropy")


def _check_request(model: Path, out: Path, options: QuantizeOptions) -> None:
    if out.resolve() == model.resolve():
        raise UserError(f"output {out} is the input model; choose another file")
    if out.is_dir():
        raise UserError(f"output {out} is a folder; give a file name such as "
                        f"{out / (model.stem + '_int8.onnx')}")
    if options.ops not in ("conv", "all"):
        raise UserError(f"--ops must be conv or all, got {options.ops!r}")
    if options.method not in CALIBRATION_METHODS:
        raise UserError(f"--method must be one of {', '.join(CALIBRATION_METHODS)}, "
                        f"got {options.method!r}")
    if options.max_images < 1:
        raise UserError(f"--max-images must be at least 1, got {options.max_images}")


def _quantize_static(prepared: Path, out: Path, model: Path, input_name: str,
                     images: list[Path], options: QuantizeOptions) -> None:
    from onnxruntime.quantization import CalibrationMethod, QuantFormat, QuantType, quantize_static

    methods = {"minmax": CalibrationMethod.MinMax, "percentile": CalibrationMethod.Percentile,
               "entropy": CalibrationMethod.Entropy}
    blob = preprocessor(options.arch, model, options.input_size)
    try:
        quantize_static(
            prepared, out, _reader(input_name, images, blob),
            quant_format=QuantFormat.QDQ, per_channel=options.per_channel,
            activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
            calibrate_method=methods[options.method],
            op_types_to_quantize=list(WEIGHT_OPS) if options.ops == "conv" else None,
            extra_options={"ActivationSymmetric": False, "WeightSymmetric": True})
    finally:
        blob.close()


def quantize(model: str | Path, out: str | Path, options: QuantizeOptions = QuantizeOptions(),
             **changes: Any) -> dict[str, Any]:
    """Quantize ``model`` to int8 into ``out``; returns what was done (for the summary line).

    ``options`` with ``changes`` to its fields (``quantize(m, o, calibration=folder)``);
    dynamic without calibration images, static QDQ with them (see the module
    docstring).  Raises :class:`UserError` for anything the user can fix.
    """
    from onnxruntime.quantization import QuantType, quantize_dynamic

    options = replace(options, **changes)
    model, out = Path(model).expanduser(), Path(out).expanduser()
    source = _load_onnx(model)
    _check_request(model, out, options)
    input_name = _graph_input(source)
    images = calibration_images(options.calibration, options.max_images) \
        if options.calibration is not None else []
    out.parent.mkdir(parents=True, exist_ok=True)
    info: dict[str, Any] = {"model": str(model), "out": str(out),
                            "mode": "static" if images else "dynamic",
                            "per_channel": options.per_channel, "opset_from": _opset(source)}
    with tempfile.TemporaryDirectory(prefix="objecttracker-quantize-") as work:
        prepared = _prepare(source, Path(work))
        try:
            if not images:
                excluded = dynamic_exclusions(source)
                quantize_dynamic(prepared, out, weight_type=QuantType.QUInt8,
                                 per_channel=options.per_channel,
                                 op_types_to_quantize=list(WEIGHT_OPS), nodes_to_exclude=excluded)
                info["excluded"] = len(excluded)
            else:
                _quantize_static(prepared, out, model, input_name, images, options)
                info.update(images=len(images), calibration=str(options.calibration),
                            method=options.method, ops=options.ops, arch=options.arch)
        except UserError:
            raise
        except Exception as exc:
            reason = " ".join(str(exc).split())[:200] or type(exc).__name__
            raise UserError(f"quantization of {model} failed: {reason}") from None
    _check_loads(out)
    info["size_in"], info["size_out"] = model.stat().st_size, out.stat().st_size
    return info


def _check_loads(path: Path) -> None:
    """Open the result once in onnxruntime, so a bad file is reported here, not later."""
    import onnxruntime as ort

    try:
        ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    except Exception as exc:
        reason = " ".join(str(exc).split())[:200]
        raise UserError(f"the quantized model {path} does not load in onnxruntime: "
                        f"{reason}") from None


def summary_line(info: dict[str, Any]) -> str:
    size = f"{info['size_in'] / 1e6:.1f} MB -> {info['size_out'] / 1e6:.1f} MB"
    weights = "per-channel" if info["per_channel"] else "per-tensor"
    if info["mode"] == "static":
        how = (f"static int8 QDQ, {weights} weights, {info['ops']} ops, {info['method']} "
               f"calibration on {info['images']} images of {info['calibration']} "
               f"({info['arch']} preprocessing)")
    else:
        how = f"dynamic int8, {weights} weights, {info['excluded']} conv nodes kept float"
    return f"wrote {info['out']} ({how}; {size})"


# ----------------------------------------------------------------------- command line
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=f"python -m {PROG}",
        description="Quantize an ONNX detector to int8 with onnxruntime: dynamic without "
                    "--calibration, static (QDQ, calibrated) with it.")
    parser.add_argument("model", metavar="MODEL", help="float ONNX model")
    parser.add_argument("out", metavar="OUT", help="int8 ONNX file to write")
    parser.add_argument("--calibration", metavar="IMAGES_DIR",
                        help="folder of calibration images (or a MOT sequence folder with "
                             "img1/): static quantization")
    parser.add_argument("--arch", default="yolox",
                        help="registered architecture whose preprocess feeds calibration "
                             "(default: yolox)")
    parser.add_argument("--max-images", type=int, default=DEFAULT_MAX_IMAGES, metavar="N",
                        help=f"calibration images used, evenly spaced (default: "
                             f"{DEFAULT_MAX_IMAGES})")
    parser.add_argument("--input-size", type=int, default=None, metavar="S",
                        help="network input side for dynamic-input models (calibration)")
    parser.add_argument("--ops", choices=("conv", "all"), default="conv",
                        help="static: quantize Conv/MatMul/Gemm only (default) or every op "
                             "onnxruntime can")
    parser.add_argument("--method", choices=("minmax", "percentile", "entropy"),
                        default="minmax", help="static calibration method (default: minmax)")
    parser.add_argument("--per-tensor", action="store_true",
                        help="one weight scale per tensor instead of per output channel")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")
    # onnxruntime's quantizer logs advice ("consider pre-processing") on the root logger.
    logging.getLogger().setLevel(logging.ERROR)
    args = build_parser().parse_args(argv)
    try:
        info = quantize(args.model, args.out, calibration=args.calibration, arch=args.arch,
                        max_images=args.max_images, input_size=args.input_size, ops=args.ops,
                        method=args.method, per_channel=not args.per_tensor)
    except UserError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    print(summary_line(info))
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
