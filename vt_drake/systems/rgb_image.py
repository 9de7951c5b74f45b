"""RgbImage: the camera's RGBA render as the 3-channel RGB image the model reads."""

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgb8U, ImageRgba8U


class RgbImage(LeafSystem):
    """Drops the alpha channel of RgbdSensor's colour image (lazily, on demand).

    | port        | dir | size               | units | frame |
    |-------------|-----|--------------------|-------|-------|
    | rgba_image  | in  | ImageRgba8U H×W×4  | 0-255 | camera C |
    | rgb_image   | out | ImageRgb8U H×W×3   | 0-255 | camera C |
    """

    def __init__(self, width: int, height: int):
        super().__init__()
        self._rgba = self.DeclareAbstractInputPort("rgba_image", AbstractValue.Make(ImageRgba8U(width, height)))
        self.DeclareAbstractOutputPort("rgb_image", lambda: AbstractValue.Make(ImageRgb8U(width, height)), self._calc)

    def _calc(self, context, output):
        image = output.get_mutable_value()
        image.mutable_data[:] = self._rgba.Eval(context).data[:, :, :3]
