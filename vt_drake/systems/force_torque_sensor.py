"""ForceTorqueSensor: the wrist F/T reading from the weld between sensor and peg."""

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

_RAW = 9  # per sample: Drake's reaction [τ; f] (6) and the peg's weight in S, R_SW m g_W (3)


def oldest_first(ring: np.ndarray, count: int) -> np.ndarray:
    """The rows of a ring buffer (row ``count`` mod W takes the next sample), oldest first; before it is
    full, the rows not yet written come first (all 0)."""
    size = len(ring)
    return np.roll(ring, size - 1 - (count - 1) % size, axis=0)


class ForceTorqueSensor(LeafSystem):
    """Samples the weld joint's reaction wrench at 1 kHz and keeps a window.

    The peg P is welded to the sensor's tool face S. The plant reports the
    reaction F_PS_S: the spatial force the sensor applies to the peg, at S,
    expressed in S. The reading is the wrench the peg's surroundings (contact)
    apply to it, about S, in S, with the peg's weight removed:

        w = −F_PS_S − W_g,S,   W_g,S = [m R_SW g_W ; p_SPcm × (m R_SW g_W)]

    so that free space at rest reads ≈ 0 (accelerating the peg adds its
    inertial wrench, as on a real tared sensor). S's z axis runs along the peg
    towards its tip, so pushing the tip down onto a surface (peg pointing
    down) reads a negative f_z.

    Every ``period`` a sample is taken. The discrete state is a ring of the
    last W raw samples (F_PS_S and the weight in S, taken at the sample time)
    and the number of samples taken; the readings are computed from it when an
    output is evaluated (the 1 kHz update only copies 9 numbers). ``window``
    is the last W readings, oldest first (rows not yet sampled read 0);
    ``wrench`` is the newest.

    | port            | dir | size   | units            | frame |
    |-----------------|-----|--------|------------------|-------|
    | reaction_forces | in  | abstract (plant's per-joint SpatialForce) | N, N·m | joint frames |
    | body_poses      | in  | abstract (plant's per-body RigidTransform) | m | W |
    | wrench          | out | 6      | N, N·m (f_x f_y f_z τ_x τ_y τ_z) | S |
    | window          | out | 6·W    | N, N·m, row-major W×6, oldest row first | S |
    """

    def __init__(self, plant, weld, period: float, window: int):
        """``weld``: the WeldJoint whose child frame is the peg body frame P = S."""
        super().__init__()
        if weld.frame_on_child().body().body_frame().index() != weld.frame_on_child().index():
            raise ValueError("ForceTorqueSensor: the weld's child frame must be the peg's body frame")
        peg = weld.child_body()
        inertia = peg.default_spatial_inertia()
        self._weld = int(weld.index())  # the reaction port is indexed by JointIndex
        self._peg = int(peg.index())
        self._size = window
        self._weight_W = inertia.get_mass() * plant.gravity_field().gravity_vector()
        px, py, pz = inertia.get_com()  # p_SPcm
        # The closed form on a raw sample r = [τ; f; R_SW m g_W] is w = K r, with
        # K = −[swap of Drake's [τ; f] to [f; τ] | [I; [p_SPcm]×]].
        swap = np.block([[np.zeros((3, 3)), np.eye(3)], [np.eye(3), np.zeros((3, 3))]])
        self._reading_map = -np.hstack([swap, np.vstack([np.eye(3), [[0, -pz, py], [pz, 0, -px], [-py, px, 0]]])])
        self._reaction = self.DeclareAbstractInputPort(
            "reaction_forces", plant.get_reaction_forces_output_port().Allocate()
        )
        self._poses = self.DeclareAbstractInputPort("body_poses", plant.get_body_poses_output_port().Allocate())
        # One discrete state vector: the ring (W rows of _RAW), then the samples taken (the next goes to
        # row count mod W); one access per sample, each a Python call.
        self.DeclareDiscreteState(_RAW * window + 1)
        self.DeclareVectorOutputPort(
            "wrench",
            6,
            lambda context, out: out.SetFromVector(self._reading_map @ self._raw(context)[self._newest(context)]),
            prerequisites_of_calc={self.xd_ticket()},
        )
        self.DeclareVectorOutputPort(
            "window",
            6 * window,
            lambda context, out: out.SetFromVector(self.readings(context).ravel()),
            prerequisites_of_calc={self.xd_ticket()},
        )
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._sample)

    def _raw(self, context) -> np.ndarray:
        return context.get_discrete_state_vector().value()[:-1].reshape(self._size, _RAW)

    def _newest(self, context) -> int:
        """The ring row of the newest sample (row W−1 before the first: all rows are 0 then)."""
        return (int(context.get_discrete_state_vector().GetAtIndex(_RAW * self._size)) - 1) % self._size

    def readings(self, context) -> np.ndarray:
        """The window's readings (W×6), oldest first."""
        count = int(context.get_discrete_state_vector().GetAtIndex(_RAW * self._size))
        return oldest_first(self._raw(context), count) @ self._reading_map.T

    def _sample(self, context, discrete_state):
        F_PS_S = self._reaction.Eval(context)[self._weld]
        R_WS = self._poses.Eval(context)[self._peg].rotation()
        state = discrete_state.get_mutable_value(0)
        count = int(state[-1])
        row = _RAW * (count % self._size)
        state[row : row + 6] = F_PS_S.get_coeffs()
        state[row + 6 : row + _RAW] = self._weight_W @ R_WS.matrix()  # = R_WSᵀ m g_W
        state[-1] = count + 1
        return EventStatus.Succeeded()
