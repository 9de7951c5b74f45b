"""Perturbations of an episode (``scenario.perturbations``): camera occlusion and pushes.

Both follow a schedule that is a function of the Context's time alone, and a
push's random direction comes from a Drake ``RandomSource`` in the station
(seeded by the Context), so perturbed runs repeat exactly. The station adds
them only when enabled: nothing costs anything when they are off.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem
from pydrake.systems.sensors import ImageRgb8U

from vt_drake.scenario import NoiseConfig, OcclusionConfig, PushConfig

TIME_TOLERANCE = 1e-9  # s: times this close to a boundary are on it (t = 0.3 is 0.2 + 0.1, not 0.2 + 0.0999...)


def in_schedule(t: float, period: float, phase: float, duration: float, times) -> bool:
    """Whether t falls in a scheduled interval [start, start + duration): the periodic starts
    phase + k·period (k ≥ 0; none when period is 0) and the listed ``times``."""
    eps = TIME_TOLERANCE
    if period > 0 and t >= phase - eps:
        into = (t - phase + eps) % period  # time since the latest start, up to eps late
        if into < duration:
            return True
    return any(start - eps <= t < start + duration - eps for start in times)


class CameraOcclusion(LeafSystem):
    """The camera image as occluded on schedule: blanked (black), or a black square patch.

    | port      | dir | size              | units | frame |
    |-----------|-----|-------------------|-------|-------|
    | rgb_image | in  | ImageRgb8U H×W×3  | 0-255 | camera C |
    | rgb_image | out | ImageRgb8U H×W×3  | 0-255 (the input, occluded while scheduled) | camera C |
    | occluded  | out | 1                 | 1 while occluded, else 0 | — |
    """

    def __init__(self, width: int, height: int, config: OcclusionConfig):
        super().__init__()
        if config.kind not in ("blank", "patch"):
            raise ValueError(f"perturbations.occlusion.kind {config.kind!r}: expected 'blank' or 'patch'")
        self._config = config
        self._input = self.DeclareAbstractInputPort("rgb_image", AbstractValue.Make(ImageRgb8U(width, height)))
        self.DeclareAbstractOutputPort("rgb_image", lambda: AbstractValue.Make(ImageRgb8U(width, height)), self._calc)
        self.DeclareVectorOutputPort("occluded", 1, self._calc_occluded)

    def occluded(self, t: float) -> bool:
        c = self._config
        return in_schedule(t, c.period, c.phase, c.duration, c.times)

    def _calc(self, context, output):
        image = output.get_mutable_value().mutable_data
        image[:] = self._input.Eval(context).data
        if not self.occluded(context.get_time()):
            return
        if self._config.kind == "blank":
            image[:] = 0
            return
        u, v = self._config.patch_center
        half = self._config.patch_size // 2
        image[max(int(v) - half, 0) : int(v) + half, max(int(u) - half, 0) : int(u) + half] = 0

    def _calc_occluded(self, context, output):
        output.SetAtIndex(0, float(self.occluded(context.get_time())))


class Push(LeafSystem):
    """Force pulses on one body, applied at its origin through the plant's applied spatial force input.

    While a push is scheduled (``in_schedule``) the force is ``config.force`` N along the push's
    direction: ``config.direction`` (W, normalised), or, when that is empty, a horizontal direction
    drawn at each push's start from the ``noise`` input (two standard normals).

    | port           | dir | size | units | frame |
    |----------------|-----|------|-------|-------|
    | noise          | in  | 2    | standard normal | — |
    | spatial_forces | out | abstract list of ExternallyAppliedSpatialForce | N, N·m | W |
    | force          | out | 3    | N, the force applied now (0 between pushes) | W |
    """

    def __init__(self, body_index, config: PushConfig):
        super().__init__()
        self._config, self._body = config, body_index
        fixed = np.asarray(config.direction, dtype=float)
        if fixed.size not in (0, 3) or (fixed.size == 3 and not np.linalg.norm(fixed) > 0):
            raise ValueError("perturbations.push.direction: 3 values, not all zero (or none: a random direction)")
        self._fixed = fixed / np.linalg.norm(fixed) if fixed.size else None
        self._noise = self.DeclareVectorInputPort("noise", 2)
        self._direction = self.DeclareDiscreteState(np.array([1.0, 0.0, 0.0]) if self._fixed is None else self._fixed)
        starts = [(config.period, config.phase)] if config.period > 0 else []
        for period, phase in starts:
            self.DeclarePeriodicUnrestrictedUpdateEvent(period, phase, self._draw)
        for time in config.times:  # a one-off start: a periodic event whose period outlasts any episode
            self.DeclarePeriodicUnrestrictedUpdateEvent(1e9, time, self._draw)
        self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_forces,
            {self.time_ticket(), self.xd_ticket()},
        )
        self.DeclareVectorOutputPort("force", 3, self._calc_force, {self.time_ticket(), self.xd_ticket()})

    def _draw(self, context, state):
        if self._fixed is None:
            xy = np.asarray(self._noise.Eval(context), dtype=float)
            norm = np.linalg.norm(xy)
            direction = np.array([xy[0] / norm, xy[1] / norm, 0.0]) if norm > 0 else np.array([1.0, 0.0, 0.0])
            state.get_mutable_discrete_state(self._direction).SetFromVector(direction)
        return EventStatus.Succeeded()

    def force(self, context) -> np.ndarray:
        c = self._config
        if not in_schedule(context.get_time(), c.period, c.phase, c.duration, c.times):
            return np.zeros(3)
        return c.force * context.get_discrete_state(self._direction).CopyToVector()

    def _calc_force(self, context, output: BasicVector):
        output.SetFromVector(self.force(context))

    def _calc_forces(self, context, output):
        applied = ExternallyAppliedSpatialForce()
        applied.body_index = self._body
        applied.p_BoBq_B = np.zeros(3)
        applied.F_Bq_W = SpatialForce(np.zeros(3), self.force(context))
        output.set_value([applied])


class ForceTorqueNoise(LeafSystem):
    """Noise on the F/T reading, as the policy and the recorder see it: ``wrench`` and ``window`` of
    the sensor plus, per 1 kHz sample, an independent Gaussian draw of std ``config.ft_std`` and a
    bias that drifts as a random walk from zero at t = 0 (each period it steps by a Gaussian of std
    ``config.ft_drift``·√period, so at time t its std is ``ft_drift``·√t), per channel (N, N·m).
    Its ring of W offsets (draw + bias) is taken at the sensor's own times (period, from t = 0), so
    a sample keeps its noise as it moves through the window. Either part may be left out (empty).

    | port         | dir | size | units | frame |
    |--------------|-----|------|-------|-------|
    | noise        | in  | 12   | standard normal, re-drawn every period (6 draw, 6 bias step) | — |
    | wrench       | in  | 6    | N, N·m (ForceTorqueSensor) | S |
    | window       | in  | 6·W  | N, N·m, oldest row first | S |
    | wrench       | out | 6    | the newest noisy reading | S |
    | window       | out | 6·W  | the noisy window, oldest row first | S |

    State: the ring (6·W offsets, oldest first) and the bias (6).
    """

    def __init__(self, period: float, window: int, config: NoiseConfig):
        super().__init__()
        for name in ("ft_std", "ft_drift"):
            values = getattr(config, name)
            if values and (len(values) != 6 or min(values) < 0):
                raise ValueError(f"perturbations.noise.{name}: 6 values >= 0 (f_x f_y f_z τ_x τ_y τ_z)")
        self._std = np.asarray(config.ft_std or [0.0] * 6, dtype=float)
        self._step = np.asarray(config.ft_drift or [0.0] * 6, dtype=float) * np.sqrt(period)
        self._size = window
        self._noise = self.DeclareVectorInputPort("noise", 12)
        self._wrench = self.DeclareVectorInputPort("wrench", 6)
        self._window = self.DeclareVectorInputPort("window", 6 * window)
        self._ring = self.DeclareDiscreteState(6 * window)  # offsets, oldest first
        self._bias = self.DeclareDiscreteState(6)
        self.DeclareVectorOutputPort("wrench", 6, self._calc_wrench)
        self.DeclareVectorOutputPort("window", 6 * window, self._calc_window)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._sample)

    def _sample(self, context, discrete_state):
        ring = context.get_discrete_state(self._ring).value().reshape(self._size, 6)
        noise = np.asarray(self._noise.Eval(context))
        bias = context.get_discrete_state(self._bias).value() + self._step * noise[6:]
        discrete_state.set_value(self._bias, bias)
        discrete_state.set_value(self._ring, np.vstack([ring[1:], self._std * noise[:6] + bias]).ravel())
        return EventStatus.Succeeded()

    def _calc_wrench(self, context, output):
        newest = context.get_discrete_state(self._ring).value()[-6:]
        output.SetFromVector(np.asarray(self._wrench.Eval(context)) + newest)

    def _calc_window(self, context, output):
        output.SetFromVector(np.asarray(self._window.Eval(context)) + context.get_discrete_state(self._ring).value())


class ProprioceptionNoise(LeafSystem):
    """Gaussian noise on the proprioception the policy and the recorder see (the controllers read the
    exact values): p_WE plus std ``config.position_std`` (m) and v_WE plus ``config.velocity_std``
    (m/s) per axis, from the ``noise`` input (six standard normals, re-drawn every control period);
    the orientation and ω_WE pass unchanged.

    | port        | dir | size | units | frame |
    |-------------|-----|------|-------|-------|
    | noise       | in  | 6    | standard normal | — |
    | ee_pose     | in  | 7    | m, quaternion wxyz | W |
    | ee_velocity | in  | 6    | m/s, rad/s | W |
    | ee_pose     | out | 7    | the pose with noisy p_WE | W |
    | ee_velocity | out | 6    | the velocity with noisy v_WE | W |
    """

    def __init__(self, config: NoiseConfig):
        super().__init__()
        self._position_std, self._velocity_std = config.position_std, config.velocity_std
        self._noise = self.DeclareVectorInputPort("noise", 6)
        self._pose = self.DeclareVectorInputPort("ee_pose", 7)
        self._velocity = self.DeclareVectorInputPort("ee_velocity", 6)
        self.DeclareVectorOutputPort("ee_pose", 7, self._calc_pose)
        self.DeclareVectorOutputPort("ee_velocity", 6, self._calc_velocity)

    def _calc_pose(self, context, output):
        pose = np.array(self._pose.Eval(context), dtype=float)
        pose[:3] += self._position_std * np.asarray(self._noise.Eval(context))[:3]
        output.SetFromVector(pose)

    def _calc_velocity(self, context, output):
        velocity = np.array(self._velocity.Eval(context), dtype=float)
        velocity[:3] += self._velocity_std * np.asarray(self._noise.Eval(context))[3:]
        output.SetFromVector(velocity)


class ImageNoise(LeafSystem):
    """Gaussian pixel noise on the camera image (std ``config.image_std`` intensity levels, clipped to
    0-255). Each frame's noise comes from a generator seeded by the ``seed`` input (a uniform draw of
    the station's seeded RandomSource, re-drawn every policy period) and the frame's time, so a
    frame's noise is the same however often it is evaluated.

    | port      | dir | size             | units | frame |
    |-----------|-----|------------------|-------|-------|
    | seed      | in  | 1                | uniform [0, 1) | — |
    | rgb_image | in  | ImageRgb8U H×W×3 | 0-255 | camera C |
    | rgb_image | out | ImageRgb8U H×W×3 | 0-255, noisy | camera C |
    """

    def __init__(self, width: int, height: int, config: NoiseConfig):
        super().__init__()
        self._std = config.image_std
        self._seed = self.DeclareVectorInputPort("seed", 1)
        self._input = self.DeclareAbstractInputPort("rgb_image", AbstractValue.Make(ImageRgb8U(width, height)))
        self.DeclareAbstractOutputPort("rgb_image", lambda: AbstractValue.Make(ImageRgb8U(width, height)), self._calc)

    def _calc(self, context, output):
        seed = int(self._seed.Eval(context)[0] * 2**31), round(context.get_time() * 1e6)
        rng = np.random.default_rng(seed)
        image = self._input.Eval(context).data.astype(float)
        noisy = image + self._std * rng.standard_normal(image.shape)
        output.get_mutable_value().mutable_data[:] = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
