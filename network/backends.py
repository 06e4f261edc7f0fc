"""Inference backends: run an ONNX model with onnxruntime or with OpenCV's DNN module.

A decoder never talks to a runtime directly; it gets an :class:`InferenceBackend` that
knows the model's input (name, the ``1x3xHxW`` shape it will be fed) and its outputs
(names and concrete shapes, in the model's graph order) and turns a blob into the list
of output arrays in that same order. Both backends report the same order, so a decoder
(and the layout matcher in :mod:`objecttracker.network.layouts`) works unchanged on either.

``Network.InputSize`` is handled here, because only the backend can change what the
model accepts: OpenCV DNN takes any input size directly; for onnxruntime a model whose
input is declared static is rewritten at load time (the ``onnx`` package) with its
input height/width and all output dimensions made symbolic. Whenever the declared
output shapes no longer describe what the model produces (symbolic dimensions, or a
different input size) they are measured once by running a zero blob.

Every problem the user can fix (unreadable file, unknown provider, a size the model
cannot run at) is a one-line :class:`~objecttracker.core.errors.UserError`.
"""

from __future__ import annotations

import abc
import logging
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from objecttracker.core.errors import UserError
from objecttracker.core.extras import require
from objecttracker.core.paths import native_path

if TYPE_CHECKING:
    import onnxruntime as ort

log = logging.getLogger(__name__)

#: ``Network.Backend`` values.
BACKENDS: tuple[str, ...] = ("onnxruntime", "opencv", "openvino")
#: ``Network.Precision``: the arithmetic inference runs in. Only OpenVINO takes other
#: than float32 (bfloat16 where the CPU has bf16 units, else it runs float32).
PRECISIONS: tuple[str, ...] = ("f32", "bf16")

#: ``Network.OpencvBackend`` names -> ``cv2.dnn`` constant names.
OPENCV_BACKENDS: dict[str, str] = {
    "default": "DNN_BACKEND_DEFAULT",
    "opencv": "DNN_BACKEND_OPENCV",
    "openvino": "DNN_BACKEND_INFERENCE_ENGINE",
    "cuda": "DNN_BACKEND_CUDA",
    "vulkan": "DNN_BACKEND_VKCOM",
    "cann": "DNN_BACKEND_CANN",
    "timvx": "DNN_BACKEND_TIMVX",
    "webnn": "DNN_BACKEND_WEBNN",
}

#: ``Network.OpencvTarget`` names -> ``cv2.dnn`` constant names.
OPENCV_TARGETS: dict[str, str] = {
    "cpu": "DNN_TARGET_CPU",
    "cpu_fp16": "DNN_TARGET_CPU_FP16",
    "opencl": "DNN_TARGET_OPENCL",
    "opencl_fp16": "DNN_TARGET_OPENCL_FP16",
    "cuda": "DNN_TARGET_CUDA",
    "cuda_fp16": "DNN_TARGET_CUDA_FP16",
    "vulkan": "DNN_TARGET_VULKAN",
    "myriad": "DNN_TARGET_MYRIAD",
    "hddl": "DNN_TARGET_HDDL",
    "fpga": "DNN_TARGET_FPGA",
    "npu": "DNN_TARGET_NPU",
}

CPU_PROVIDER = "CPUExecutionProvider"
DEFAULT_INPUT_SIZE = 640  # for a model with dynamic input when nothing else says

Shape = tuple[int, ...]


def _dims(shape: Sequence[object]) -> tuple[int | None, ...]:
    """A runtime's declared shape with every symbolic/unknown dimension as ``None``."""
    return tuple(d if isinstance(d, int) and d > 0 else None for d in shape)


def load_error(model: str | Path, exc: BaseException) -> UserError:
    """The one-line :class:`UserError` for a model a runtime could not load."""
    return UserError(f"cannot load model {model}: {short_reason(exc)}")


def short_reason(exc: BaseException) -> str:
    """The useful part of an onnxruntime / OpenCV / onnx error message, on one line."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    if "failed:" in text:
        # "[ONNXRuntimeError] : 7 : INVALID_PROTOBUF : Load model from X failed:Protobuf ..."
        text = text.split("failed:", 1)[1].strip()
    else:
        text = re.sub(r"^\[ONNXRuntimeError\]\s*:\s*\d+\s*:\s*[A-Z_]+\s*:\s*", "", text)
        # "Non-zero status code returned while running Reshape node. Name:'R' Status
        # Message: /src/x.h:91 f(...) cond was false. The input tensor cannot be ..."
        node = re.match(r"^.*?running (\S+) node\. Name:'([^']*)' Status Message: (.*)$", text)
        if node:
            detail = node.group(3).split(" was false. ", 1)[-1]
            text = f"{node.group(1)} node '{node.group(2)}': {detail}"
        # "OpenCV(5.1.0) /path/file.cpp:397: error: (-210:...) Failed to parse ... in function 'f'"
        match = re.match(r"^OpenCV\([^)]*\).*? error: \([^)]*\)\s*(.*?)(?: in function '[^']*')?$",
                         text)
        if match:
            text = match.group(1) or text
    return text[:200]


class InferenceBackend(abc.ABC):
    """One loaded model: its input, its outputs, and ``run`` (blob -> outputs).

    ``input_shape`` is the ``(1, C, H, W)`` the model is fed (after ``Network.InputSize``
    and the dynamic-size fallback), ``output_shapes`` the concrete shapes it produces
    at that size, both lists in the graph's output order, which ``run`` keeps.
    """

    #: The ``Network.Backend`` name.
    name: str = ""

    def __init__(self, model: Path) -> None:
        self.model = model
        self.input_name: str = ""
        self.input_shape: Shape = ()
        self.output_names: list[str] = []
        self.output_shapes: list[Shape] = []

    @property
    def input_hw(self) -> tuple[int, int]:
        """``(height, width)`` of the network input."""
        return self.input_shape[2], self.input_shape[3]

    @abc.abstractmethod
    def run(self, blob: np.ndarray) -> list[np.ndarray]:
        """Run the model on a ``1xCxHxW`` float32 ``blob``; outputs in graph order."""

    def describe(self) -> str:
        """A short human description (backend and device), for logs and benchmarks."""
        return self.name

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release the runtime's resources."""

    # -- shared set-up --------------------------------------------------------------
    def _settle_shapes(
        self,
        declared_input: Sequence[object],
        declared_outputs: Sequence[Sequence[object]],
        input_size: int | None,
        fallback_size: int,
    ) -> bool:
        """Fix ``input_shape`` and ``output_shapes``; return whether the size changed.

        The input side is ``input_size`` when given, else the model's own when static,
        else ``fallback_size``. Output shapes are the declared ones when they are
        concrete and the input is the model's own; otherwise one zero blob is run to
        measure them (a model that cannot run at that size is a :class:`UserError`).
        """
        dims = _dims(declared_input)
        if len(dims) != 4:
            raise UserError(
                f"model {self.model} has input shape {list(declared_input)}, expected 1x3xHxW")
        channels = dims[1] or 3
        declared_hw = (dims[2], dims[3])
        if input_size:
            hw = (int(input_size), int(input_size))
        elif None not in declared_hw:
            hw = (int(declared_hw[0]), int(declared_hw[1]))  # type: ignore[arg-type]
        else:
            hw = (fallback_size, fallback_size)
        resized = None not in declared_hw and hw != declared_hw
        self.input_shape = (1, channels, hw[0], hw[1])
        outputs = [_dims(shape) for shape in declared_outputs]
        if resized or any(None in shape for shape in outputs):
            self.output_shapes = self._probe()
        else:
            self.output_shapes = [tuple(int(d or 0) for d in shape) for shape in outputs]
        return resized

    def _probe(self) -> list[Shape]:
        """Run a zero blob once and return the output shapes it produced."""
        try:
            outs = self._run_probe(np.zeros(self.input_shape, dtype=np.float32))
        except Exception as exc:  # noqa: BLE001 - runtimes raise their own types
            h, w = self.input_hw
            raise UserError(
                f"model {self.model} cannot run at input {h}x{w} (its graph may fix the "
                f"input size): {short_reason(exc)}") from None
        return [tuple(int(d) for d in out.shape) for out in outs]

    def _run_probe(self, blob: np.ndarray) -> list[np.ndarray]:
        """``run`` for the shape probe; a backend may silence its own error log here."""
        return self.run(blob)


class OnnxRuntimeBackend(InferenceBackend):
    """onnxruntime with the configured execution providers and intra-op threads.

    ``spin_wait`` lets the intra-op threads busy-wait for work between runs
    (onnxruntime's default): the fastest when inference runs back to back, but a run
    every few frames leaves them spinning on cores the decoder and the visual trackers
    need (see docs/performance.md).

    Providers may be given by full name (``CUDAExecutionProvider``) or short name
    (``CUDA``, case-insensitive). The CPU provider is always appended as the last
    resort. A provider onnxruntime knows but this installation cannot use (not
    installed, or failed to initialise) is skipped with one warning line; a name
    onnxruntime does not know at all is a :class:`UserError` (a typo).
    """

    name = "onnxruntime"

    def __init__(
        self,
        model: Path,
        *,
        providers: Sequence[str] = (CPU_PROVIDER,),
        threads: int = 0,
        spin_wait: bool = True,
        input_size: int | None = None,
        fallback_size: int = DEFAULT_INPUT_SIZE,
    ) -> None:
        import onnxruntime as ort

        super().__init__(model)
        chosen, missing = resolve_providers(providers)
        self._options = ort.SessionOptions()
        self._options.intra_op_num_threads = int(threads)
        self._options.add_session_config_entry("session.intra_op.allow_spinning",
                                               "1" if spin_wait else "0")
        self._options.log_severity_level = 3  # errors only: we report provider fallback
        self._providers = chosen
        self._session = self._open(str(model))

        inp = self._session.get_inputs()[0]
        self.input_name = inp.name
        self.output_names = [o.name for o in self._session.get_outputs()]
        declared_outputs = [o.shape for o in self._session.get_outputs()]
        if self._needs_rewrite(inp.shape, input_size):
            self._session = self._open(_symbolic_size_model(model))
            declared_outputs = [o.shape for o in self._session.get_outputs()]
        self._settle_shapes(inp.shape, declared_outputs, input_size, fallback_size)

        active = self._session.get_providers()
        missing += [p for p in chosen if p not in active and p not in missing]
        if missing:
            log.warning(
                "objecttracker: warning: onnxruntime execution provider%s %s not available "
                "here; running on %s", "s" if len(missing) > 1 else "", ", ".join(missing),
                ", ".join(active))

    @staticmethod
    def _needs_rewrite(declared: Sequence[object], input_size: int | None) -> bool:
        """Whether a static-input model must be rewritten to run at ``input_size``."""
        dims = _dims(declared)
        return (bool(input_size) and len(dims) == 4 and None not in dims[2:]
                and dims[2:] != (input_size, input_size))

    def _open(self, model: str | bytes) -> ort.InferenceSession:
        import onnxruntime as ort

        try:
            return ort.InferenceSession(model, sess_options=self._options,
                                        providers=self._providers)
        except Exception as exc:  # onnxruntime raises its own pybind exception types
            raise load_error(self.model, exc) from None

    def run(self, blob: np.ndarray) -> list[np.ndarray]:
        """One ``InferenceSession.run`` over every output."""
        return self._session.run(None, {self.input_name: blob})

    def _run_probe(self, blob: np.ndarray) -> list[np.ndarray]:
        import onnxruntime as ort

        quiet = ort.RunOptions()
        quiet.log_severity_level = 4  # the failure becomes our UserError, not a red log
        return self._session.run(None, {self.input_name: blob}, quiet)

    def describe(self) -> str:
        return f"onnxruntime ({', '.join(self._session.get_providers())})"

    def close(self) -> None:
        """Drop the session (it frees its memory and threads when collected)."""
        self._session = None  # type: ignore[assignment]


class OpenVINOBackend(InferenceBackend):
    """OpenVINO's CPU plugin with the latency hint (one frame at a time, as the network
    stage runs), threads not pinned to cores, ``threads`` inference threads (0:
    OpenVINO's choice) and ``precision`` ``f32`` (default) or ``bf16``.

    float32 by default, although OpenVINO itself picks bfloat16 on CPUs with bf16 units:
    bfloat16's detections differ from the other backends' (scores by up to ~1 %), so it
    is the user's choice. On a CPU without bf16 units ``bf16`` runs float32.

    The model is reshaped to its one input size (``Network.InputSize``, the model's own,
    or ``fallback_size`` for a dynamic input) before it is compiled, so it runs static.
    """

    name = "openvino"

    def __init__(
        self,
        model: Path,
        *,
        threads: int = 0,
        precision: str = "f32",
        input_size: int | None = None,
        fallback_size: int = DEFAULT_INPUT_SIZE,
    ) -> None:
        ov = require("openvino", "Network.Backend openvino")
        super().__init__(model)
        core = ov.Core()
        try:
            graph = core.read_model(str(model))
        except Exception as exc:  # noqa: BLE001 - OpenVINO raises its own types
            raise load_error(model, exc) from None
        first = graph.inputs[0]
        self.input_name = first.get_any_name()
        declared_input = [d.get_length() if d.is_static else -1
                          for d in first.get_partial_shape()]
        dims = _dims(declared_input)
        if len(dims) != 4:
            raise UserError(f"model {model} has input shape {declared_input}, expected 1x3xHxW")
        side = (int(input_size),) * 2 if input_size else (
            (dims[2], dims[3]) if None not in dims[2:] else (fallback_size,) * 2)
        # No core pinning: the plugin pins each compiled model's threads from the first
        # core on, so two network workers, or the tracker thread beside one, share a
        # core while the other idles (every_frame on 2 cores: 22.1 s pinned, 13.7 s not).
        config: dict[str, object] = {"PERFORMANCE_HINT": "LATENCY",
                                     "INFERENCE_PRECISION_HINT": precision,
                                     "ENABLE_CPU_PINNING": False}
        if threads:
            config["INFERENCE_NUM_THREADS"] = int(threads)
        try:
            graph.reshape({self.input_name: [1, dims[1] or 3, side[0], side[1]]})
            self._compiled = core.compile_model(graph, "CPU", config)
        except Exception as exc:  # noqa: BLE001 - a graph that fixes its input size
            raise UserError(f"model {model} cannot run at input {side[0]}x{side[1]} on "
                            f"OpenVINO: {short_reason(exc)}") from None
        self._request = self._compiled.create_infer_request()
        #: what the plugin runs in (``bf16`` falls back to ``f32`` without bf16 units)
        self.precision = "bf16" if "bfloat16" in str(
            self._compiled.get_property("INFERENCE_PRECISION_HINT")) else "f32"
        self.output_names = [o.get_any_name() for o in self._compiled.outputs]
        self._settle_shapes(declared_input, [list(o.get_partial_shape().to_shape())
                                             for o in self._compiled.outputs],
                            input_size, fallback_size)

    def run(self, blob: np.ndarray) -> list[np.ndarray]:
        """One synchronous inference; the outputs are copied (the request reuses its
        buffers on the next run)."""
        self._request.infer({0: blob})
        return [np.array(self._request.get_output_tensor(i).data, copy=True)
                for i in range(len(self.output_names))]

    def describe(self) -> str:
        return f"openvino (CPU, {self.precision})"

    def close(self) -> None:
        """Drop the compiled model and its request (freed when collected)."""
        self._request = self._compiled = None  # type: ignore[assignment]


def resolve_providers(requested: Sequence[str]) -> tuple[list[str], list[str]]:
    """Split configured provider names into ``(usable, unavailable)`` full names.

    ``usable`` always ends with the CPU provider. Raises :class:`UserError` for a name
    onnxruntime does not know, listing the known ones.
    """
    import onnxruntime as ort

    known = {p.lower(): p for p in ort.get_all_providers()}
    known.update({p.lower().removesuffix("executionprovider"): p for p in ort.get_all_providers()})
    available = set(ort.get_available_providers())
    usable: list[str] = []
    missing: list[str] = []
    for name in requested:
        full = known.get(str(name).strip().lower())
        if full is None:
            short = sorted(p.removesuffix("ExecutionProvider") for p in ort.get_all_providers())
            raise UserError(
                f"unknown onnxruntime execution provider '{name}'; known: {', '.join(short)}")
        target = usable if full in available else missing
        if full not in target:
            target.append(full)
    if CPU_PROVIDER not in usable:
        usable.append(CPU_PROVIDER)
    return usable, missing


def _symbolic_size_model(model: Path) -> bytes:
    """``model`` serialised with input H/W and every output dimension made symbolic.

    Intermediate shape annotations are dropped so onnxruntime re-infers them. Needs the
    ``onnx`` package; without it, a static model cannot change size on onnxruntime.
    """
    try:
        import onnx
    except ImportError:
        raise UserError(
            f"Network.InputSize on fixed-size model {model} needs the 'onnx' package "
            "with onnxruntime (pip install onnx), or Network.Backend: opencv") from None
    try:
        proto = onnx.load(str(model))
    except Exception as exc:  # noqa: BLE001 - protobuf/onnx errors
        raise load_error(model, exc) from None
    graph = proto.graph
    initializers = {init.name for init in graph.initializer}
    inputs = [v for v in graph.input if v.name not in initializers]
    for k, dim in enumerate(inputs[0].type.tensor_type.shape.dim):
        if k >= 2:
            dim.dim_param = f"input_{'hw'[k - 2]}"
    for i, value in enumerate(graph.output):
        for k, dim in enumerate(value.type.tensor_type.shape.dim):
            dim.dim_param = f"output{i}_d{k}"
    del graph.value_info[:]
    return proto.SerializeToString()


class OpenCVBackend(InferenceBackend):
    """OpenCV DNN (``cv2.dnn.readNetFromONNX``) with a preferable backend and target.

    OpenCV does not expose the graph's output shapes or a fixed output order, so the
    names and declared shapes come from onnxruntime's metadata for the same file
    (graph optimisations off: milliseconds), and ``run`` asks OpenCV for the outputs by
    those names, i.e. in onnxruntime's order. A backend/target pair this OpenCV build
    cannot run falls back to the default CPU path with one warning line.
    ``Network.Threads`` does not apply: OpenCV's thread pool is process-wide.
    """

    name = "opencv"

    def __init__(
        self,
        model: Path,
        *,
        backend: str = "default",
        target: str = "cpu",
        input_size: int | None = None,
        fallback_size: int = DEFAULT_INPUT_SIZE,
    ) -> None:
        import cv2

        super().__init__(model)
        try:
            self._net = cv2.dnn.readNetFromONNX(str(model))
        except cv2.error as exc:
            raise load_error(model, exc) from None
        self.backend_name, self.target_name = self._select(backend, target)
        if (self.backend_name, self.target_name) != ("default", "cpu"):
            # Only when asked: OpenCV 5's new graph engine warns on any setPreferableTarget.
            self._net.setPreferableBackend(getattr(cv2.dnn, OPENCV_BACKENDS[self.backend_name]))
            self._net.setPreferableTarget(getattr(cv2.dnn, OPENCV_TARGETS[self.target_name]))

        declared_input, declared_outputs = self._graph_signature(model)
        self._settle_shapes(declared_input, declared_outputs, input_size, fallback_size)

    @staticmethod
    def _select(backend: str, target: str) -> tuple[str, str]:
        """Validated ``(backend, target)`` names, or ``("default", "cpu")`` with a warning."""
        import cv2

        backend, target = backend.strip().lower(), target.strip().lower()
        for value, table, key in ((backend, OPENCV_BACKENDS, "Network.OpencvBackend"),
                                  (target, OPENCV_TARGETS, "Network.OpencvTarget")):
            if value not in table:
                raise UserError(f"unknown {key} '{value}'; valid: {', '.join(table)}")
        backend_id = getattr(cv2.dnn, OPENCV_BACKENDS[backend], None)
        target_id = getattr(cv2.dnn, OPENCV_TARGETS[target], None)
        try:
            usable = backend_id is not None and target_id is not None and \
                target_id in tuple(cv2.dnn.getAvailableTargets(backend_id))
        except cv2.error:
            usable = False
        if not usable:
            log.warning("objecttracker: warning: OpenCV DNN backend %s with target %s is not "
                        "available in this OpenCV build; running on default/cpu", backend, target)
            return "default", "cpu"
        return backend, target

    def _graph_signature(self, model: Path) -> tuple[list[object], list[list[object]]]:
        """Input shape, and output names (in graph order) and shapes, from the file."""
        import onnxruntime as ort

        options = ort.SessionOptions()
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
        options.log_severity_level = 3
        try:
            meta = ort.InferenceSession(str(model), sess_options=options,
                                        providers=[CPU_PROVIDER])
        except Exception as exc:  # noqa: BLE001
            raise load_error(model, exc) from None
        inp = meta.get_inputs()[0]
        self.input_name = inp.name
        self.output_names = [o.name for o in meta.get_outputs()]
        return list(inp.shape), [list(o.shape) for o in meta.get_outputs()]

    def run(self, blob: np.ndarray) -> list[np.ndarray]:
        """``setInput`` then ``forward`` by output name (graph order)."""
        self._net.setInput(blob)
        outs = self._net.forward(self.output_names)
        return [np.asarray(out) for out in outs]

    def describe(self) -> str:
        return f"opencv ({self.backend_name}/{self.target_name})"

    def close(self) -> None:
        self._net = None  # type: ignore[assignment]


@dataclass(frozen=True)
class BackendSettings:
    """Which inference runtime runs a model, and how (the ``Network.*`` keys of it).

    ``providers``/``threads``/``spin_wait`` apply to onnxruntime (``threads`` also to
    OpenVINO), ``precision`` (:data:`PRECISIONS`) to OpenVINO (the others run only
    ``f32``), ``opencv_backend``/``opencv_target`` to OpenCV.
    """

    name: str = "onnxruntime"
    providers: tuple[str, ...] = (CPU_PROVIDER,)
    threads: int = 0
    spin_wait: bool = True
    precision: str = "f32"
    opencv_backend: str = "default"
    opencv_target: str = "cpu"


def open_backend(model: str | Path, settings: BackendSettings = BackendSettings(), *,
                 input_size: int | None = None,
                 fallback_size: int = DEFAULT_INPUT_SIZE) -> InferenceBackend:
    """Load ``model`` on the backend ``settings`` name (``onnxruntime``, ``opencv`` or
    ``openvino``).

    ``input_size`` (``Network.InputSize``) runs the model at that square side;
    ``fallback_size`` is the side for a dynamic-input model when no ``input_size`` is
    given. Raises :class:`UserError` for anything the user can fix.
    """
    name, precision = settings.name, settings.precision
    providers, threads = settings.providers, settings.threads
    spin_wait = settings.spin_wait
    opencv_backend, opencv_target = settings.opencv_backend, settings.opencv_target
    path = Path(model)
    key = name.strip().lower()
    if precision not in PRECISIONS:
        raise UserError(f"unknown precision '{precision}'; valid: {', '.join(PRECISIONS)}")
    if precision != "f32" and key != "openvino":
        raise UserError(f"precision {precision} needs backend openvino ({name} runs f32)")
    if key not in BACKENDS:
        raise UserError(f"unknown inference backend '{name}'; valid: {', '.join(BACKENDS)}")
    with native_path(path) as loadable:  # each backend reads the whole model here
        if key == "onnxruntime":
            return OnnxRuntimeBackend(Path(loadable), providers=providers, threads=threads,
                                      spin_wait=spin_wait, input_size=input_size,
                                      fallback_size=fallback_size)
        if key == "opencv":
            return OpenCVBackend(Path(loadable), backend=opencv_backend,
                                 target=opencv_target, input_size=input_size,
                                 fallback_size=fallback_size)
        return OpenVINOBackend(Path(loadable), threads=threads, precision=precision,
                               input_size=input_size, fallback_size=fallback_size)
