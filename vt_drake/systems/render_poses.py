"""RenderPoses: the plant's body poses as frame poses of the camera's private SceneGraph."""

from pydrake.common.value import AbstractValue
from pydrake.geometry import FramePoseVector
from pydrake.systems.framework import LeafSystem


class RenderPoses(LeafSystem):
    """Feeds a render-only SceneGraph with the plant's current body poses.

    The camera renders from its own SceneGraph (see ``station.add_camera``) so
    that the simulation's SceneGraph carries no render engine: a render engine
    there would have its poses updated at every 1 kHz plant step. This output
    is computed lazily, i.e. only when the camera renders.

    | port        | dir | size | units | frame |
    |-------------|-----|------|-------|-------|
    | body_poses  | in  | abstract (plant's per-body RigidTransform) | m | W |
    | frame_poses | out | abstract FramePoseVector (one frame per rendered body) | m | W |
    """

    def __init__(self, plant, frames: dict):
        """``frames``: body index (int) -> FrameId in the render SceneGraph."""
        super().__init__()
        self._frames = dict(frames)
        self._poses = self.DeclareAbstractInputPort("body_poses", plant.get_body_poses_output_port().Allocate())
        self.DeclareAbstractOutputPort("frame_poses", lambda: AbstractValue.Make(FramePoseVector()), self._calc)

    def _calc(self, context, output):
        poses = self._poses.Eval(context)
        frame_poses = output.get_mutable_value()
        for body, frame_id in self._frames.items():
            frame_poses.set_value(frame_id, poses[body])
