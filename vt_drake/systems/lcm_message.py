"""What an LCM subscriber hands our decoders: a received message, or none yet; and the error a bad one raises."""


class MessageError(ValueError):
    """A message that no part of the loop may act on: it names the channel and the field."""


class Received:
    """A subscriber's newest message (``message``: the LCM type's object), or none yet (``message`` None).

    Never mutated, so never copied: a Context's copy of the subscriber's state (pydrake deep-copies Python
    values, each 1 kHz status about 0.1 ms) shares it."""

    __slots__ = ("message",)

    def __init__(self, message=None):
        self.message = message

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self


def received_type(lcm_type, channel: str):
    """The type an ``LcmSubscriberSystem`` decodes ``channel`` into (Drake's Python serializer calls ``decode``,
    and the type itself for the value before any message): ``Received`` of ``lcm_type``. A message that does
    not decode as ``lcm_type`` raises a ``MessageError`` naming the channel."""

    class Message(Received):
        __slots__ = ()

        @staticmethod
        def decode(data: bytes) -> "Message":
            try:
                return Message(lcm_type.decode(data))
            except (ValueError, TypeError, OverflowError) as error:  # lcm-gen: "Decode error", struct errors
                raise MessageError(f"{channel}: not a {lcm_type.__name__} message ({error})") from None

        def encode(self) -> bytes:
            return self.message.encode()

    Message.__name__ = f"Received_{lcm_type.__name__}"
    return Message
