"""ImageDecoder: the policy's RGB image from a camera's ``lcmt_image_array`` (hardware)."""

import zlib

import numpy as np
from drake import lcmt_image
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem
from pydrake.systems.sensors import ImageRgb8U

from vt_drake.systems.lcm_message import MessageError, Received

_CHANNELS = {lcmt_image.PIXEL_FORMAT_RGB: 3, lcmt_image.PIXEL_FORMAT_RGBA: 4}
_COMPRESSIONS = (lcmt_image.COMPRESSION_METHOD_NOT_COMPRESSED, lcmt_image.COMPRESSION_METHOD_ZLIB)


def decode_rgb(image: lcmt_image, channel: str, width: int, height: int) -> np.ndarray:
    """An 8-bit RGB or RGBA ``lcmt_image`` (raw or zlib) as a height×width×3 array, or a ``MessageError``
    naming ``channel`` and what does not fit the scenario's camera (size, format, length)."""
    if (image.width, image.height) != (width, height):
        raise MessageError(
            f"{channel}: a {image.width}x{image.height} image, the scenario's camera is {width}x{height}"
        )
    channels = _CHANNELS.get(image.pixel_format)
    if channels is None or image.channel_type != lcmt_image.CHANNEL_TYPE_UINT8:
        raise MessageError(
            f"{channel}: pixel format {image.pixel_format}, channel type {image.channel_type}: "
            "an 8-bit RGB or RGBA image is needed"
        )
    if image.compression_method not in _COMPRESSIONS:
        raise MessageError(f"{channel}: compression {image.compression_method}: raw or zlib is needed")
    data = image.data
    if image.compression_method == lcmt_image.COMPRESSION_METHOD_ZLIB:
        try:
            data = zlib.decompress(data, bufsize=width * height * channels)
        except zlib.error as error:
            raise MessageError(f"{channel}: the zlib data does not decompress ({error})") from None
    if len(data) != width * height * channels or image.row_stride != width * channels:
        raise MessageError(
            f"{channel}: {len(data)} bytes with row stride {image.row_stride}, "
            f"a {width}x{height}x{channels} image has {width * height * channels}"
        )
    return np.frombuffer(data, np.uint8).reshape(height, width, channels)[:, :, :3]


class ImageDecoder(LeafSystem):
    """The first image of the newest camera message as the ``camera.rgb`` the policy reads (black before the
    first). Every ``period`` it looks at the newest message's header time: a new one arrived then (by this
    side's clock), and ``image_age`` says how long ago (inf: none yet), so that a late or missing camera is
    seen (``StaleGate``). An image that does not fit the scenario's camera raises a ``MessageError``
    (``decode_rgb``).

    | port             | dir | size               | units | frame    |
    |------------------|-----|--------------------|-------|----------|
    | lcmt_image_array | in  | abstract (``Received`` drake.lcmt_image_array) | 0-255 | camera C |
    | rgb_image        | out | ImageRgb8U H×W×3   | 0-255 | camera C |
    | image_age        | out | 1                  | s (since the newest image arrived; inf: none yet) | — |
    """

    def __init__(self, channel: str, width: int, height: int, period: float):
        super().__init__()
        self._channel, self._size = channel, (width, height)
        self._message = self.DeclareAbstractInputPort("lcmt_image_array", AbstractValue.Make(Received()))
        self.DeclareAbstractOutputPort("rgb_image", lambda: AbstractValue.Make(ImageRgb8U(width, height)), self._calc)
        self.DeclareDiscreteState([-1.0, -np.inf])  # [the newest image's header time, when it arrived]
        self.DeclareVectorOutputPort(
            "image_age",
            1,
            lambda c, out: out.SetAtIndex(0, c.get_time() - c.get_discrete_state_vector().GetAtIndex(1)),
            {self.xd_ticket(), self.time_ticket()},
        )
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._watch)
        self.DeclareInitializationDiscreteUpdateEvent(self._watch)

    def _calc(self, context, output):
        message = self._message.Eval(context).message
        if message is None or message.num_images == 0:
            output.get_mutable_value().mutable_data[:] = 0
            return
        output.get_mutable_value().mutable_data[:] = decode_rgb(message.images[0], self._channel, *self._size)

    def _watch(self, context, discrete_state):
        message = self._message.Eval(context).message
        if message is None or not message.num_images:
            return EventStatus.DidNothing()
        stamp = message.header.utime * 1e-6
        if stamp == context.get_discrete_state_vector().GetAtIndex(0):
            return EventStatus.DidNothing()
        discrete_state.get_mutable_vector().SetFromVector([stamp, context.get_time()])
        return EventStatus.Succeeded()
