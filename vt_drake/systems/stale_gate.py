"""StaleGate: the policy's action, held at zero while a sensor it reads is late."""

import numpy as np
from pydrake.systems.framework import LeafSystem


class StaleGate(LeafSystem):
    """Passes the policy's Δx on, or zero (hold the target) while the newest F/T reading is more than
    ``ft_timeout`` s old or, for a policy that reads the camera (``camera``), the newest image more than
    ``camera_timeout`` s old (ages by this side's clock: ``ForceTorqueWindow``, ``ImageDecoder``): a policy
    never acts on an observation the cell did not deliver. A sensor that has not delivered at all (age inf)
    counts as late.

    | port       | dir | size | units                             | frame |
    |------------|-----|------|-----------------------------------|-------|
    | action     | in  | 3    | m (Δx per step, the policy's)     | W     |
    | ft_age     | in  | 1    | s (since the newest F/T reading arrived; inf: none) | — |
    | image_age  | in  | 1    | s (since the newest image arrived; inf: none)       | — |
    | gated      | out | 3    | m (Δx per step, to the trajectory interpolator) | W |
    | stale      | out | 2    | — (1 where late: F/T, camera)     | —     |
    """

    def __init__(self, ft_timeout: float, camera_timeout: float, camera: bool):
        super().__init__()
        self.reads_camera = camera
        self._timeouts = np.array([ft_timeout, camera_timeout if camera else np.inf])
        self._action = self.DeclareVectorInputPort("action", 3)
        self._ft_age = self.DeclareVectorInputPort("ft_age", 1)
        self._image_age = self.DeclareVectorInputPort("image_age", 1)
        self.DeclareVectorOutputPort("gated", 3, self._calc_gated)
        self.DeclareVectorOutputPort("stale", 2, lambda c, out: out.SetFromVector(self.stale(c).astype(float)))

    def stale(self, context) -> np.ndarray:
        ages = np.array([self._ft_age.Eval(context)[0], self._image_age.Eval(context)[0]])
        return (ages > self._timeouts + 1e-9) & np.isfinite(self._timeouts)

    def _calc_gated(self, context, output):
        output.SetFromVector(np.zeros(3) if self.stale(context).any() else self._action.Eval(context))
