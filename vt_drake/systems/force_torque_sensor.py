"""ForceTorqueSensor: the wrist F/T reading from the weld between sensor and peg."""

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem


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

    Every ``period`` the new reading is appended to the window (discrete
    state), oldest first; ``wrench`` is the newest row.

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
        self._weight_W = inertia.get_mass() * plant.gravity_field().gravity_vector()
        px, py, pz = inertia.get_com()  # p_SPcm
        # The closed form as w = A [τ; f] + B (R_SW m g_W), two constant matrices, so that a sample
        # (at 1 kHz) is two small products: A = −(swap of Drake's [τ; f] to [f; τ]) and
        # B = −[I; [p_SPcm]×], which maps the weight in S to its wrench about S.
        self._negate_swap = -np.block([[np.zeros((3, 3)), np.eye(3)], [np.eye(3), np.zeros((3, 3))]])
        self._negate_gravity_map = -np.vstack([np.eye(3), [[0, -pz, py], [pz, 0, -px], [-py, px, 0]]])
        self._reaction = self.DeclareAbstractInputPort(
            "reaction_forces", plant.get_reaction_forces_output_port().Allocate()
        )
        self._poses = self.DeclareAbstractInputPort("body_poses", plant.get_body_poses_output_port().Allocate())
        self._samples = self.DeclareDiscreteState(6 * window)
        self.DeclareVectorOutputPort(
            "wrench",
            6,
            lambda c, out: out.SetFromVector(c.get_discrete_state(self._samples).value()[-6:]),
            prerequisites_of_calc={self.xd_ticket()},
        )
        self.DeclareStateOutputPort("window", self._samples)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._sample)

    def reading(self, F_PS_S, R_WS) -> np.ndarray:
        """The closed form of the class docstring, on plain arrays."""
        # self._weight_W @ R_WS = R_WSᵀ · m g_W = R_SW · m g_W
        return self._negate_swap @ F_PS_S.get_coeffs() + self._negate_gravity_map @ (self._weight_W @ R_WS.matrix())

    def _sample(self, context, discrete_state):
        F_PS_S = self._reaction.Eval(context)[self._weld]
        R_WS = self._poses.Eval(context)[self._peg].rotation()
        window = discrete_state.get_mutable_value(self._samples)  # starts as a copy of the current window
        window[:-6] = window[6:]  # numpy buffers overlapping copies
        window[-6:] = self.reading(F_PS_S, R_WS)
        return EventStatus.Succeeded()
