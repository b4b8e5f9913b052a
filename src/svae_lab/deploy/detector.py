"""The streaming detector: one scan and the wheel speeds in, probabilities and a decision out.

    from svae_lab.deploy import Detector
    detector = Detector("bundles/svae")                     # optional: robot="terrasentia"
    out = detector.step(ranges, v_left, v_right, t=scan_time_s, reset=False)
    out = detector.step(ranges, t=scan_time_s)             # a LiDAR-only robot's bundle
    out.probs, out.raw_class, out.decision, out.held         # (C,), int, int, bool

`ranges` are the scan's H ranges in metres as the driver gives them (REP 117): +inf is no return,
-inf closer than the scanner measures. NaN is an invalid reading, which the model never saw in
training: by default (`inputs.nan_ranges = "reject"` in detector.json) such a scan raises
`ScanError` and leaves the detector's state as it was, so the caller skips it; with `"no_return"`
NaN reads as +inf. Negative finite ranges, a scan of the wrong length and non-finite wheel speeds
always raise `ScanError`. A bundle of a LiDAR-only robot (no `wheel_speeds` among its graph's
inputs, `DetectorSpec.wheel_speeds`) takes no speeds: speeds given to it, or none given to a
bundle that takes them, raise `ValueError` (a caller's mistake, not a scan to skip).

The decision is `deploy.decision.DecisionState` with the bundle's settings: a `reset`, or a gap in
`t` larger than `decision.max_gap_s`, holds the previous decision (paper appendix B); optionally a
k-of-n debounce. Without `t`, steps are one system period (1 / robot.system_rate_hz) apart.

`step` and `predict_proba` run the graph on ONNX Runtime: `step` on input and output buffers
bound once (`InferenceSession.io_binding()`), so a scan allocates no tensor; `predict_proba`
through `InferenceSession.run` on whole batches.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import onnxruntime as ort

from svae_lab.deploy.bundle import check_graph_file, compare_with_graph, read_spec
from svae_lab.deploy.decision import DecisionState
from svae_lab.deploy.spec import METADATA_KEY, SPEC_FILE, BundleError, DetectorSpec, tensor_shapes

if TYPE_CHECKING:
    from svae_lab.core.robot import RobotConfig

FLOAT32_INF_BITS = np.float32(np.inf).view(np.uint32)
"""+inf as a uint32 (0x7F800000): the largest bit pattern of a float32 range >= 0."""


class ScanError(ValueError):
    """A scan or wheel speed the detector cannot score; the message says which value and why."""


@dataclass(slots=True)
class StepOutput:
    """What `Detector.step` returns for one scan."""

    probs: np.ndarray  # (C,) class probabilities
    raw_class: int  # the most probable class
    decision: int  # the held (and debounced) decision
    held: bool  # the decision is held from before a discontinuity
    mu: np.ndarray | None = None  # (d,) mean of q(z | x) (generative methods)
    log_var: np.ndarray | None = None  # (d,) log σ² of q(z | x)


def check_scans(ranges: np.ndarray, n_beams: int, nan_ranges: str, where: str) -> np.ndarray:
    """(N, H) or (H,) ranges → (N, H) float32 the graph accepts; ScanError names row and beam."""
    scans = np.asarray(ranges, dtype=np.float32)
    if scans.ndim == 1:
        scans = scans[None]
    if scans.ndim != 2 or scans.shape[1] != n_beams:
        got = scans.shape[-1] if scans.ndim else 0
        raise ScanError(f"{where}: {got} ranges per scan, the bundle's robot has {n_beams} beams")
    if (scans >= 0).all():  # the common case in one pass: no NaN, no negative range
        return scans
    nan = np.isnan(scans)
    if nan.any() and nan_ranges == "no_return":
        scans = np.where(nan, np.float32(np.inf), scans)
        nan = np.zeros_like(nan)
    if nan.any():
        row, beam = np.argwhere(nan)[0]
        raise ScanError(
            f"{where}: row {row}, beam {beam}: NaN range ({int(nan[row].sum())} in that scan). "
            "REP 117 makes NaN an invalid reading and this bundle rejects it "
            "(detector.json inputs.nan_ranges = 'reject'; 'no_return' reads it as +inf)"
        )
    negative = (scans < 0) & np.isfinite(scans)
    if negative.any():
        row, beam = np.argwhere(negative)[0]
        raise ScanError(
            f"{where}: row {row}, beam {beam}: negative range {scans[row, beam]} m "
            "(ranges are metres >= 0; -inf means too close, +inf no return)"
        )
    return scans


def open_session(bundle: str | Path, threads: int = 1) -> tuple[DetectorSpec, ort.InferenceSession]:
    """Validate a bundle and open its graph under ONNX Runtime (CPU, `threads` intra-op)."""
    bundle = Path(bundle)
    spec = read_spec(bundle)
    path = check_graph_file(bundle, spec)
    options = ort.SessionOptions()
    # One scan is too small to share between threads: every op runs on the calling thread, in
    # graph order, with the graph fused and folded as far as ONNX Runtime goes.
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.log_severity_level = 3
    # Unpacked weights: for one scan ONNX Runtime then takes its one-row kernels over the
    # (N, K) weights export stores (deploy/folding.py) instead of its packed matrix kernel, and
    # batches are not slower. A scan and a batch row then agree to float32 rounding (about
    # 1e-7) rather than bit for bit.
    options.add_session_config_entry("session.disable_prepacking", "1")
    try:
        session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    except Exception as error:  # onnxruntime raises its own exception types
        raise BundleError(f"{path}: ONNX Runtime cannot load it: {error}") from None
    metadata = session.get_modelmeta().custom_metadata_map.get(METADATA_KEY)
    compare_with_graph(bundle / SPEC_FILE, spec, metadata)
    _check_io(path, spec, session)
    return spec, session


def _check_io(path: Path, spec: DetectorSpec, session: ort.InferenceSession) -> None:
    declared = {"inputs": spec.model.inputs, "outputs": spec.model.outputs}
    actual = {
        "inputs": {arg.name: arg.shape for arg in session.get_inputs()},
        "outputs": {arg.name: arg.shape for arg in session.get_outputs()},
    }
    latent_dim = spec.latent_dim if spec.generative else None
    expected = tensor_shapes(spec.robot.n_beams, spec.n_classes, latent_dim, spec.wheel_speeds)
    for side in ("inputs", "outputs"):
        shapes = {name: [d if isinstance(d, int) else None for d in shape]
                  for name, shape in actual[side].items()}  # fmt: skip
        if shapes != declared[side] or shapes != expected[side]:
            raise BundleError(
                f"{path}: graph {side} {shapes} do not match detector.json (key 'model.{side}' "
                f"{declared[side]}; its robot and classes need {expected[side]})"
            )


def output_names(spec: DetectorSpec) -> list[str]:
    """The graph's outputs in the order `predict_proba` returns them."""
    return ["probs", "mu", "log_var"] if spec.generative else ["probs"]


class Detector:
    """A bundle, stepped one scan at a time (see the module docstring).

    Args:
        bundle: the bundle folder (`model.onnx` + `detector.json`).
        robot: if given (a name, path or `RobotConfig`), refuse a bundle made for another robot.
        threads: ONNX Runtime intra-op threads (1 is fastest for one scan).

    Not thread-safe: one Detector holds one run's decision state and one set of I/O buffers.
    """

    def __init__(
        self,
        bundle: str | Path,
        robot: str | Path | RobotConfig | None = None,
        threads: int = 1,
    ) -> None:
        self.bundle = Path(bundle)
        self.spec, self.session = open_session(self.bundle, threads)
        if robot is not None:
            # Only here: reading a robot config needs OmegaConf, which running a bundle does not
            # (tests/unit/deploy/test_deploy_imports.py).
            from svae_lab.core.robot import load_robot

            self.spec.check_robot(
                load_robot(robot), where=f"robot '{getattr(robot, 'name', robot)}'"
            )
        self.class_names = list(self.spec.class_names)
        self.n_beams = self.spec.robot.n_beams
        self.state = DecisionState(
            self.spec.decision, period_s=1.0 / self.spec.robot.system_rate_hz
        )
        self._outputs = output_names(self.spec)
        self._where = f"scan for bundle {self.bundle}"
        self._takes = (
            "takes the wheel speeds" if self.spec.wheel_speeds
            else "is LiDAR-only: its graph takes no wheel_speeds (detector.json model.inputs)"
        )  # fmt: skip
        self._bind_buffers()

    def _bind_buffers(self) -> None:
        """(1, n) float32 arrays bound once as the session's inputs and outputs: `step` writes a
        scan into them and reads the outputs back, ONNX Runtime allocates nothing per scan."""
        inputs = {"ranges": np.zeros((1, self.n_beams), np.float32)}
        if self.spec.wheel_speeds:
            inputs["wheel_speeds"] = np.zeros((1, 2), np.float32)
        outputs = {name: np.zeros((1, self.spec.model.outputs[name][1]), np.float32)
                   for name in self._outputs}  # fmt: skip
        self._binding = self.session.io_binding()
        # The OrtValues share the arrays' memory; they are kept so the binding never outlives them.
        self._bound = []
        for name, array in inputs.items():
            self._bound.append(ort.OrtValue.ortvalue_from_numpy(array))
            self._binding.bind_ortvalue_input(name, self._bound[-1])
        for name, array in outputs.items():
            self._bound.append(ort.OrtValue.ortvalue_from_numpy(array))
            self._binding.bind_ortvalue_output(name, self._bound[-1])
        # `run_with_iobinding` reads the run's "gpu_graph_id" on every call and, where the entry
        # is missing, raises and catches an exception inside onnxruntime's Python wrapper: a
        # large share of a small network's step. Set to -1, the documented "no graph capture"
        # that a CPU session does anyway, the read is a plain lookup.
        self._run_options = ort.RunOptions()
        self._run_options.add_run_config_entry("gpu_graph_id", "-1")
        # Row views of the bound buffers, made once: `step` indexes nothing per scan.
        self._scan = inputs["ranges"][0]  # (H,)
        speeds = inputs.get("wheel_speeds")
        self._speed_pair = None if speeds is None else speeds[0]  # (2,); None: LiDAR-only
        self._scan_bits = self._scan.view(np.uint32)  # (H,) the same memory
        self._probs = outputs["probs"][0]  # (C,)
        self._latent = [outputs[name][0] for name in self._outputs[1:]]  # [mu, log_var]

    def clear(self) -> None:
        """Forget the decision state: the next scan starts a new run."""
        self.state.clear()

    def step(
        self,
        ranges: np.ndarray,
        v_left: float | None = None,
        v_right: float | None = None,
        t: float | None = None,
        reset: bool = False,
    ) -> StepOutput:
        """Score one scan (H ranges in metres) with the wheel speeds (m/s; none for a LiDAR-only
        robot's bundle) at time `t` (s).

        Raises:
            ScanError: for a scan or speed the model cannot score; the state is left unchanged.
            ValueError: speeds given to a LiDAR-only bundle, or none to one that takes them.
        """
        pair = self._speed_pair
        if (v_left is None) != (v_right is None) or (v_left is None) == (pair is not None):
            raise self._speeds_error(f"step got v_left={v_left}, v_right={v_right}")
        # The common scan, a float (H,) array of ranges >= 0 or +inf, costs one copy into the
        # bound buffer and one argmax: as unsigned integers, float32 values from +0 to +inf are
        # the bit patterns 0 to 0x7F800000, and every NaN and negative value lies above. An
        # argmax is a cheaper numpy pass than a ufunc reduction such as min(); everything else
        # goes through `check_scans`, which names what is wrong.
        scan = self._scan
        common = type(ranges) is np.ndarray and ranges.shape == scan.shape
        if common and ranges.dtype.kind == "f":
            np.copyto(scan, ranges)  # cast to float32 as np.asarray(dtype=np.float32) does
            bits = self._scan_bits
            common = bits[bits.argmax()] <= FLOAT32_INF_BITS
        if not common:
            scans = check_scans(ranges, self.n_beams, self.spec.inputs.nan_ranges, self._where)
            if scans.shape[0] != 1:
                raise ScanError(f"{self._where}: step takes one scan, got {scans.shape[0]}")
            np.copyto(scan, scans[0])
        if pair is not None:
            if not (math.isfinite(v_left) and math.isfinite(v_right)):
                raise ScanError(
                    f"{self._where}: wheel speeds must be finite, got {v_left}, {v_right}"
                )
            pair[0] = v_left
            pair[1] = v_right
        self.session.run_with_iobinding(self._binding, self._run_options)
        raw_class = int(self._probs.argmax())
        decision = self.state.step(raw_class, t, reset)
        probs = self._probs.copy()  # copies: the buffers are overwritten by the next scan
        if self._latent:
            mu, log_var = self._latent
            return StepOutput(
                probs, raw_class, decision, self.state.holding, mu.copy(), log_var.copy()
            )
        return StepOutput(probs, raw_class, decision, self.state.holding)

    def predict_proba(
        self, ranges: np.ndarray, wheel_speeds: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """A batch: (N, H) ranges and (N, 2) speeds (None for a LiDAR-only robot's bundle) →
        {"probs": (N, C), ["mu", "log_var"]}; ValueError where the speeds do not fit the bundle."""
        if (wheel_speeds is None) == self.spec.wheel_speeds:
            given = "none" if wheel_speeds is None else f"shape {np.shape(wheel_speeds)}"
            raise self._speeds_error(f"predict_proba got wheel_speeds {given}")
        scans = check_scans(ranges, self.n_beams, self.spec.inputs.nan_ranges, self._where)
        feeds = {"ranges": scans}
        if wheel_speeds is not None:
            speeds = np.asarray(wheel_speeds, dtype=np.float32)
            if speeds.shape != (scans.shape[0], 2) or not np.isfinite(speeds).all():
                raise ScanError(
                    f"{self._where}: wheel speeds must be finite, shape ({len(scans)}, 2)"
                )
            feeds["wheel_speeds"] = speeds
        outputs = self.session.run(self._outputs, feeds)
        return dict(zip(self._outputs, outputs))

    def _speeds_error(self, got: str) -> ValueError:
        return ValueError(f"bundle {self.bundle} {self._takes}; {got}")
