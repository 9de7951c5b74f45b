"""TaskReward: the staged peg-insertion reward and the episode's outcome stage."""

import enum

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

from vt_drake.scenario import RewardConfig
from vt_drake.systems.proprioception import quaternion_near


class Stage(enum.IntEnum):
    """Outcome categories of spec.md section 3, ordered."""

    FAILED = 0  # never touched the box
    TOUCHED = 1  # the peg touched the box
    INSERTED = 2  # the tip went below the rim, inside the hole
    COMPLETED = 3  # the tip reached the bottom


# Every outcome an episode can end in: the furthest stage (best first), or a protective stop that ended it
# (systems/plant_monitor.py), which counts as none of the stages.
OUTCOMES = (*(s.name.lower() for s in reversed(Stage)), "stopped")


def staged_reward(s, hole_depth: float, config: RewardConfig) -> float:
    """Reward of the peg-tip position s = p_HE (m, hole frame H at the rim's centre, z up).

    With d = |s_xy|, target (0, 0, −h_d):
      completion  ``config.completion`` (10)       if d ≤ ε₁, s_z < 0, h_d − |s_z| ≤ ε₂
      insertion   4 − 2 s_z / (h_d − ε₂)  ∈ [4, 6) if d ≤ ε₁, s_z < 0
      alignment   2 − c_a d − tanh(c_h max(s_z, 0))        if d ≤ ε₁ (above the rim)
      reaching    c_r − (c_r/2)(tanh(λ|s|) + tanh(λ d))  ∈ (0, c_r]  otherwise
    The paper's terms, with "inside the hole" (d ≤ ε₁) added to insertion and
    completion so that a tip beside the box is never rewarded as inserted.
    Defaults (c_r=1, c_a=50/m, ε₁=1 cm, λ=10/m, ε₂=3 mm) keep every stage's
    range above the one before: (0,1] < [1.5,2] < [4,6) < 10.
    c_h = ``config.height_gain`` is 0 in the paper (alignment flat in height, in
    [1.5, 2]); > 0 makes descending while aligned pay (a documented shaping).
    """
    s = np.asarray(s, dtype=float)
    d = float(np.hypot(s[0], s[1]))
    if d <= config.eps_align and s[2] < 0:
        if hole_depth - abs(s[2]) <= config.eps_bottom:
            return config.completion
        return 4.0 - 2.0 * s[2] / (hole_depth - config.eps_bottom)
    if d <= config.eps_align:
        return 2.0 - config.c_a * d - np.tanh(config.height_gain * max(s[2], 0.0))
    lam, c_r = config.lam, config.c_r
    return c_r - c_r / 2 * (np.tanh(lam * np.linalg.norm(s)) + np.tanh(lam * d))


def landing_penalty(s, v_down: float, step_force: float, hole_depth: float, half_clearance: float, config) -> float:
    """The gentle-landing terms of ``config`` (0 in the paper's reward), subtracted from a step's reward.

    ``force_penalty · max(0, F − force_threshold)`` with F = ``step_force``, the largest net contact
    force on the peg during the step (N); and ``speed_penalty · max(0, v_down − v_allowed(h))`` with
    v_down the tip's downward speed (m/s) and v_allowed(h) = approach_speed + h / approach_time, h the
    tip's height above the surface below it: the hole's bottom (s_z = −h_d) when the tip is inside the
    hole or over it (|s_xy| ≤ ``half_clearance``, where the peg can enter), else the rim (s_z = 0).
    """
    s = np.asarray(s, dtype=float)
    over_hole = s[2] < 0 or float(np.hypot(s[0], s[1])) <= half_clearance
    height = max(s[2] + hole_depth if over_hole else s[2], 0.0)
    allowed = config.approach_speed + height / config.approach_time
    return config.force_penalty * max(step_force - config.force_threshold, 0.0) + config.speed_penalty * max(
        v_down - allowed, 0.0
    )


def normalized_return(reward_sum: float, steps: int, horizon: int, completed: bool, completion: float) -> float:
    """The paper's normalised episode reward: Σ reward / the highest attainable sum over the horizon.

    An episode of ``horizon`` policy steps can earn at most ``horizon · completion``.
    An episode stopped at its completion after ``steps`` < ``horizon`` steps is
    counted as staying completed: each step it did not run earns ``completion``
    (the paper's convention for post-completion steps).
    """
    if horizon <= 0:
        raise ValueError(f"normalized_return: horizon {horizon} must be positive")
    remaining = max(horizon - steps, 0) if completed else 0
    return (reward_sum + remaining * completion) / (horizon * completion)


def stage_of(s, touching: bool, hole_depth: float, config: RewardConfig) -> Stage:
    """The instantaneous stage of tip position s (hole frame) and contact flag."""
    d = float(np.hypot(s[0], s[1]))
    if d <= config.eps_align and hole_depth - abs(s[2]) <= config.eps_bottom and s[2] < 0:
        return Stage.COMPLETED
    if d <= config.eps_align and s[2] < -config.insert_depth:
        return Stage.INSERTED
    return Stage.TOUCHED if touching else Stage.FAILED


class TaskReward(LeafSystem):
    """Peg pose in the hole frame, the staged reward, and the furthest stage so far.

    The hole frame H is fixed on the box body at the rim's centre, z up; E is
    the peg tip. ``reward`` is the staged reward less the gentle-landing terms of
    ``config`` (``landing_penalty``; 0 in the paper's reward), which read the
    tip's velocity and ``step_contact_force``. ``stage`` is discrete state updated every ``period`` (the
    control rate): the maximum of its previous value and the instantaneous
    stage, so it never goes backwards within an episode. "Touched" is any
    contact (hydroelastic or point) between a peg geometry and a box geometry.
    The quaternion of R_HE takes the sign nearest ``R_HE_reference`` (the peg
    pointing down into the hole), as ``Proprioception`` does for R_WE.

    | port            | dir | size | units                            | frame |
    |-----------------|-----|------|----------------------------------|-------|
    | body_poses      | in  | abstract (plant's per-body RigidTransform) | m | W |
    | contact_results | in  | abstract (plant's ContactResults)          | — | W |
    | body_spatial_velocities | in | abstract (plant's per-body SpatialVelocity) | m/s | W |
    | step_contact_force | in | 1  | N (largest net contact force on the peg this policy step) | W |
    | contact_torque  | in  | 7    | N·m (the plant's generalized contact forces on the arm's joints) | joints |
    | reward          | out | 1    | — (staged_reward − landing_penalty) | —  |
    | stage           | out | 1    | Stage code 0..3                  | —     |
    | peg_in_hole     | out | 7    | m, quaternion wxyz (p_HE, R_HE; sign: q · q_ref ≥ 0) | H |
    | contact         | out | 1    | 1 if the peg touches anything (ground truth) | — |
    """

    def __init__(
        self,
        plant,
        frame_E,
        frame_H,
        peg_geometries,
        box_geometries,
        hole_depth: float,
        config: RewardConfig,
        period: float,
        R_HE_reference,
        half_clearance: float = 0.0,
    ):
        super().__init__()
        self._q_reference = R_HE_reference.ToQuaternion().wxyz()
        self._peg_body = int(frame_E.body().index())
        self._box_body = int(frame_H.body().index())
        self._X_PE = frame_E.GetFixedPoseInBodyFrame()
        self._X_BH = frame_H.GetFixedPoseInBodyFrame()
        self._peg_geometries = frozenset(peg_geometries)
        self._box_geometries = frozenset(box_geometries)
        self._pair_bodies = {(self._peg_body, self._box_body), (self._box_body, self._peg_body)}
        self._hole_depth = hole_depth
        self._half_clearance = half_clearance
        self._config = config
        self._shaped = config.force_penalty > 0 or config.speed_penalty > 0
        self._poses = self.DeclareAbstractInputPort("body_poses", plant.get_body_poses_output_port().Allocate())
        self._velocities = self.DeclareAbstractInputPort(
            "body_spatial_velocities", plant.get_body_spatial_velocities_output_port().Allocate()
        )
        self._step_force = self.DeclareVectorInputPort("step_contact_force", 1)
        self._contacts = self.DeclareAbstractInputPort(
            "contact_results", plant.get_contact_results_output_port().Allocate()
        )
        self._contact_torque = self.DeclareVectorInputPort("contact_torque", 7)
        self._stage = self.DeclareDiscreteState(1)
        self.DeclareVectorOutputPort("reward", 1, self._calc_reward)
        self.DeclareStateOutputPort("stage", self._stage)
        self.DeclareVectorOutputPort("peg_in_hole", 7, self._calc_peg_in_hole)
        self.DeclareVectorOutputPort(
            "contact", 1, lambda context, output: output.SetAtIndex(0, float(self.peg_contacts(context)[1]))
        )
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update_stage)

    def X_HE(self, context):
        poses = self._poses.Eval(context)
        return (poses[self._box_body] @ self._X_BH).inverse() @ poses[self._peg_body] @ self._X_PE

    def peg_contacts(self, context) -> tuple[bool, bool]:
        """(the peg touches the box, the peg touches anything), from the contact results; while the plant's
        generalized contact forces on the arm are all zero nothing touches the peg, and the contact results (a
        costly output) are not read."""
        if not self._contact_torque.Eval(context).any():
            return False, False
        results = self._contacts.Eval(context)
        with_box = with_any = False
        for i in range(results.num_hydroelastic_contacts()):
            surface = results.hydroelastic_contact_info(i).contact_surface()
            ids = {surface.id_M(), surface.id_N()}
            if ids & self._peg_geometries:
                with_any = True
                with_box |= bool(ids & self._box_geometries)
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            bodies = (int(info.bodyA_index()), int(info.bodyB_index()))
            if self._peg_body in bodies:
                with_any = True
                with_box |= bodies in self._pair_bodies
        return with_box, with_any

    def touching(self, context) -> bool:
        return self.peg_contacts(context)[0]

    def _calc_reward(self, context, output):
        s = self.X_HE(context).translation()
        reward = staged_reward(s, self._hole_depth, self._config)
        if self._shaped:
            poses, velocities = self._poses.Eval(context), self._velocities.Eval(context)
            p_PE_W = poses[self._peg_body].rotation() @ self._X_PE.translation()
            v_WE = velocities[self._peg_body].Shift(p_PE_W).translational()  # the peg is rigid
            step_force = self._step_force.Eval(context)[0]
            reward -= landing_penalty(s, -v_WE[2], step_force, self._hole_depth, self._half_clearance, self._config)
        output.SetAtIndex(0, reward)

    def _calc_peg_in_hole(self, context, output):
        X_HE = self.X_HE(context)
        output.SetFromVector(np.concatenate([X_HE.translation(), quaternion_near(X_HE.rotation(), self._q_reference)]))

    def _update_stage(self, context, discrete_state):
        now = stage_of(self.X_HE(context).translation(), self.touching(context), self._hole_depth, self._config)
        previous = context.get_discrete_state(self._stage).GetAtIndex(0)
        discrete_state.set_value(self._stage, [max(previous, float(now))])
        return EventStatus.Succeeded()
