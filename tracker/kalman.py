"""A constant-velocity Kalman filter for one box, on OpenCV's ``cv2.KalmanFilter``.

State ``[cx, cy, w, h, vx, vy, vw, vh]`` (per frame), measurement ``[cx, cy, w, h]``.
As in DeepSORT/ByteTrack, the noise scales with the box height, so a large, near
pedestrian may move more pixels per frame than a small, far one.
"""

from __future__ import annotations

import cv2
import numpy as np

from objecttracker.core.types import Box

_POSITION_STD = 1.0 / 20.0  # of the box height, per frame
_VELOCITY_STD = 1.0 / 160.0


def _to_measurement(box: Box) -> np.ndarray:
    x, y, w, h = box
    return np.array([[x + w / 2.0], [y + h / 2.0], [w], [h]], np.float32)


class BoxKalman:
    """Predicts where a box will be next frame and folds in observed boxes."""

    def __init__(self, box: Box) -> None:
        kf = cv2.KalmanFilter(8, 4)
        kf.transitionMatrix = np.eye(8, dtype=np.float32)
        kf.transitionMatrix[:4, 4:] = np.eye(4, dtype=np.float32)
        kf.measurementMatrix = np.eye(4, 8, dtype=np.float32)
        kf.statePost = np.vstack([_to_measurement(box), np.zeros((4, 1), np.float32)])
        h = max(box[3], 1.0)
        std = np.array([2 * _POSITION_STD * h] * 4 + [10 * _VELOCITY_STD * h] * 4, np.float32)
        kf.errorCovPost = np.diag(std ** 2).astype(np.float32)
        self._kf = kf

    def _height(self) -> float:
        return max(float(self._kf.statePost[3, 0]), 1.0)

    def predict(self) -> Box:
        """Advance one frame; returns the predicted box."""
        h = self._height()
        std = np.array([_POSITION_STD * h] * 4 + [_VELOCITY_STD * h] * 4, np.float32)
        self._kf.processNoiseCov = np.diag(std ** 2).astype(np.float32)
        state = self._kf.predict()
        # A predicted size must stay positive however the velocities drifted.
        state[2, 0], state[3, 0] = max(state[2, 0], 1.0), max(state[3, 0], 1.0)
        self._kf.statePost = state.copy()
        return self.box

    def correct(self, box: Box, noise_scale: float = 1.0) -> None:
        """Fold in an observed box (``noise_scale`` > 1 trusts it less than a detection)."""
        std = _POSITION_STD * max(box[3], 1.0) * noise_scale
        self._kf.measurementNoiseCov = np.eye(4, dtype=np.float32) * np.float32(std ** 2)
        self._kf.statePre = self._kf.statePost.copy()
        self._kf.errorCovPre = self._kf.errorCovPost.copy()
        self._kf.correct(_to_measurement(box))

    @property
    def velocity(self) -> tuple[float, float]:
        """The centre's estimated motion, pixels per frame ``(vx, vy)``."""
        return float(self._kf.statePost[4, 0]), float(self._kf.statePost[5, 0])

    @property
    def spread(self) -> tuple[float, float]:
        """The standard deviations of the centre's position (px) and of its velocity
        (px per frame), the larger of x and y: how far off the next predictions may be."""
        cov = self._kf.errorCovPost
        return (float(max(cov[0, 0], cov[1, 1])) ** 0.5,
                float(max(cov[4, 4], cov[5, 5])) ** 0.5)

    @property
    def position(self) -> tuple[np.ndarray, np.ndarray]:
        """The centre's estimate ``(cx, cy)`` and how far, in x and y, a detection of it
        may lie from there (px): the standard deviations of the estimate and of a
        measurement together, for gating a detection far from the prediction."""
        state, cov = self._kf.statePost, self._kf.errorCovPost
        measurement = (_POSITION_STD * self._height()) ** 2
        return (np.array([state[0, 0], state[1, 0]], np.float64),
                np.sqrt([cov[0, 0] + measurement, cov[1, 1] + measurement]))

    @property
    def box(self) -> Box:
        cx, cy, w, h = (float(v) for v in self._kf.statePost[:4, 0])
        return (cx - w / 2.0, cy - h / 2.0, w, h)
