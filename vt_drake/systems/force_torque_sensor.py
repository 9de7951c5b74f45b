"""The wrist F/T sensor's closed form: a reading from the weld between sensor and peg (``PlantMonitor`` samples
it at 1 kHz)."""

import numpy as np


def oldest_first(ring: np.ndarray, count: int) -> np.ndarray:
    """The rows of a ring buffer (row ``count`` mod W takes the next sample), oldest first; before it is
    full, the rows not yet written come first (all 0)."""
    size = len(ring)
    return np.roll(ring, size - 1 - (count - 1) % size, axis=0)


class ForceTorqueReading:
    """The reading of a wrist F/T sensor from the weld joint's reaction wrench.

    The peg P is welded to the sensor's tool face S. The plant reports the
    reaction F_PS_S: the spatial force the sensor applies to the peg, at S,
    expressed in S. The reading is the wrench the peg's surroundings (contact)
    apply to it, about S, in S, with the peg's weight removed:

        w = −F_PS_S − W_g,S,   W_g,S = [m R_SW g_W ; p_SPcm × (m R_SW g_W)]

    so that free space at rest reads ≈ 0 (accelerating the peg adds its
    inertial wrench, as on a real tared sensor). S's z axis runs along the peg
    towards its tip, so pushing the tip down onto a surface (peg pointing
    down) reads a negative f_z.

    A raw sample r (``RAW`` numbers) is Drake's reaction [τ; f] (6) and the peg's
    weight in S, R_SW m g_W (3), both taken at the sample time; the reading is
    w = K r (``of``), ordered f_x f_y f_z τ_x τ_y τ_z."""

    RAW = 9

    def __init__(self, plant, weld):
        """``weld``: the WeldJoint whose child frame is the peg body frame P = S."""
        if weld.frame_on_child().body().body_frame().index() != weld.frame_on_child().index():
            raise ValueError("ForceTorqueReading: the weld's child frame must be the peg's body frame")
        inertia = weld.child_body().default_spatial_inertia()
        self._weight_W = inertia.get_mass() * plant.gravity_field().gravity_vector()
        px, py, pz = inertia.get_com()  # p_SPcm
        # K = −[swap of Drake's [τ; f] to [f; τ] | [I; [p_SPcm]×]].
        swap = np.block([[np.zeros((3, 3)), np.eye(3)], [np.eye(3), np.zeros((3, 3))]])
        self._map = -np.hstack([swap, np.vstack([np.eye(3), [[0, -pz, py], [pz, 0, -px], [-py, px, 0]]])])

    def weight_in_S(self, X_WS) -> np.ndarray:
        """The raw sample's weight part, R_SW m g_W (N), from the peg's pose X_WS."""
        return self._weight_W @ X_WS.rotation().matrix()  # = R_WSᵀ m g_W

    def of(self, raw: np.ndarray) -> np.ndarray:
        """The reading (6,) of one raw sample (RAW,), or the readings (n×6) of rows of raw samples (n×RAW)."""
        return self._map @ raw if raw.ndim == 1 else raw @ self._map.T
