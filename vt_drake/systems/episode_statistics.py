"""EpisodeStatistics: what an episode took, from the plant's ground truth (peak contact force, saturation)."""

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem


def peg_contact_force(results, peg_geometries, peg_body: int) -> np.ndarray:
    """Net contact force on the peg (N, W) in a ``ContactResults``: hydroelastic surfaces and point pairs."""
    force = np.zeros(3)
    for i in range(results.num_hydroelastic_contacts()):
        info = results.hydroelastic_contact_info(i)
        surface = info.contact_surface()
        f = info.F_Ac_W().translational()  # on the body of geometry M
        if surface.id_M() in peg_geometries:
            force += f
        elif surface.id_N() in peg_geometries:
            force -= f
    for i in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(i)
        if int(info.bodyB_index()) == peg_body:
            force += info.contact_force()  # on body B
        elif int(info.bodyA_index()) == peg_body:
            force -= info.contact_force()
    return force


class EpisodeStatistics(LeafSystem):
    """Running statistics of an episode, for tables that must not hide a crash.

    Every plant step (``contact_period``) it reads the plant's contact results
    and keeps the largest magnitude of the net contact force on the peg; every
    control period it counts the samples whose torque command was scaled at a
    limit (``saturation`` > 0). Reset with the Context (state starts at 0).

    | port               | dir | size | units                                   | frame |
    |--------------------|-----|------|-----------------------------------------|-------|
    | contact_results    | in  | abstract (plant's ContactResults)          | N | W |
    | saturation         | in  | 1    | — (OSC's 1 − s)                         | —     |
    | peak_contact_force | out | 1    | N (largest |net contact force| on the peg so far) | W |
    | saturation_share   | out | 1    | — (share of control samples saturated so far) | — |
    """

    def __init__(self, plant, peg_geometries, peg_body: int, contact_period: float, control_period: float):
        super().__init__()
        self._peg_geometries = frozenset(peg_geometries)
        self._peg_body = peg_body
        self._contacts = self.DeclareAbstractInputPort(
            "contact_results", plant.get_contact_results_output_port().Allocate()
        )
        self._saturation = self.DeclareVectorInputPort("saturation", 1)
        self._peak = self.DeclareDiscreteState(1)
        self._counts = self.DeclareDiscreteState(2)  # [saturated samples, control samples]
        self.DeclareStateOutputPort("peak_contact_force", self._peak)
        self.DeclareVectorOutputPort(
            "saturation_share",
            1,
            self._calc_share,
            prerequisites_of_calc={self.discrete_state_ticket(self._counts)},
        )
        self.DeclarePeriodicDiscreteUpdateEvent(contact_period, 0.0, self._update_peak)
        self.DeclarePeriodicDiscreteUpdateEvent(control_period, 0.0, self._update_counts)

    def _update_peak(self, context, discrete_state):
        force = peg_contact_force(self._contacts.Eval(context), self._peg_geometries, self._peg_body)
        peak = context.get_discrete_state(self._peak).GetAtIndex(0)
        discrete_state.get_mutable_vector(self._peak).SetAtIndex(0, max(peak, float(np.linalg.norm(force))))
        return EventStatus.Succeeded()

    def _update_counts(self, context, discrete_state):
        saturated, samples = context.get_discrete_state(self._counts).value()
        now = float(self._saturation.Eval(context)[0] > 0.0)
        discrete_state.get_mutable_vector(self._counts).SetFromVector([saturated + now, samples + 1.0])
        return EventStatus.Succeeded()

    def _calc_share(self, context, output):
        saturated, samples = context.get_discrete_state(self._counts).value()
        output.SetAtIndex(0, saturated / samples if samples else 0.0)
