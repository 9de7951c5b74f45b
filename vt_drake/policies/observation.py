"""What a learned policy observes: one definition shared by training (``rl.env``) and deployment (``TorchPolicy``).

Kinds (``OBSERVATIONS``), each a float32 vector computed from station outputs:

| kind                    | size     | contents                                                          |
|-------------------------|----------|-------------------------------------------------------------------|
| representation          | z_dim    | the frozen encoder's z of (camera.rgb, ft.window, ee pose, ee velocity) |
| representation_proprio  | z_dim+13 | z, then proprio: p_WE (m), quaternion R_WE (wxyz), v_WE (m/s), ω_WE (rad/s) |
| representation_proprio_ft | z_dim+19 | representation_proprio, then the newest F/T sample (N, N·m, S)  |
| representation_head     | z_dim+12 | as representation_located, the hole from z: p_WE − (head(z), 0), v_WE, F/T |
| representation_head_lead | z_dim+15 | representation_head, then the command's lead p_WT − p_WE (m, W)    |
| representation_head_first_lead | z_dim+15 | the same, with the head's hole of the episode's first observation |
| representation_head_first_search | z_dim+17 | that, then p_WT − p_WH (xy, the target from that hole), ±1 cm |
| representation_located  | z_dim+12 | z, then p_WE − p̂_WH (m, W: tip from the located hole), v_WE (m/s), newest F/T |
| located                 | 12       | the locator alone: representation_located without z              |
| head_first_search       | 17       | representation_head_first_search without z (z's head alone)      |
| state                   | 12       | privileged: p_HE (m, hole H), v_HE (m/s, in H), newest F/T sample (N, N·m, S) |

``state`` is the oracle: it reads the plant's ground truth of where the hole
is (``task.peg_in_hole``), which no sensor gives; it needs no rendering and
no representation. A representation whose modalities exclude vision is given
a black image instead of a render (the encoder zeroes the image code anyway).
``representation_located`` is ``state`` with the hole placed by the checkpoint's
hole locator (``learning.locator``, a departure from the paper) instead of the
plant, beside z; masked as the encoder masks: without vision the hole is the
locator's prior (the training mean), without haptics the F/T sample is zero.
``located`` is that without z (the ablation's "locator alone" row: what the
located hole and touch give a policy without the representation).
``head_first_search`` is ``representation_head_first_search`` without z: the hole z's head places, the
arm's kinematics and touch, without the other dimensions of z (the ablation's "No z" row).
``representation_head`` is the same vector with the hole placed by z itself: the representation's hole
head (``ModelConfig.hole_head``, trained on the robot's own measurements, no plant truth) gives the
xy; the height is the table top's (W's z = 0), so the third entry is the tip's height.
``representation_proprio_ft`` adds the newest F/T sample to ``representation_proprio``.
``representation_head_lead`` adds where the robot's own command stands, the trajectory generator's target
T (``control.target``, the sum of the policy's clipped actions) from the tip: what the DAgger teacher's
labels depend on (``HeuristicPolicy`` with ``follow_target``) and a memoryless policy cannot otherwise know.
``representation_head_first_lead`` places the hole where the head put it from the episode's first
observation and holds it (``hole_memory``): the belief of a teacher on the head (``rl.env``'s
``expert_belief="head"``), which the per-step estimate leaves by millimetres once the peg nears the box.
``representation_head_first_search`` adds the sum of two of its entries, the command's target from the believed
hole (xy, clipped to ``SEARCH_WINDOW``): the point a search by touch moves, on the millimetre scale of the
search, where the tip's offset alone spans the whole approach (a normalised input too coarse to carry a
0.01 mm radial step).
With a locator ``memory`` of K > 1 the hole is the median of the last K
estimates of the episode (``hole_memory``: NaN where there is none yet).
"""

import numpy as np
import torch
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RotationMatrix

OBSERVATIONS = (
    "representation",
    "representation_proprio",
    "representation_proprio_ft",
    "representation_located",
    "representation_head",
    "representation_head_lead",
    "representation_head_first_lead",
    "representation_head_first_search",
    "located",
    "head_first_search",
    "state",
)
LOCATED = ("representation_located", "located")  # the kinds that read the checkpoint's hole locator
SEARCH = ("representation_head_first_search", "head_first_search")  # the kinds with the target's offset
FIRST = ("representation_head_first_lead", *SEARCH)  # the kinds that hold the first hole
LEAD = ("representation_head_lead", *FIRST)  # the kinds that read the command's lead
SEARCH_WINDOW = 0.01  # m, the clip of representation_head_first_search's target offset (spiral_max is 8 mm)
HEADED = ("representation_head", *LEAD)  # the kinds that read the hole head
STATE_SIZE = 12
BLACK = np.zeros((128, 128, 3), dtype=np.uint8)


def observation_ports(kind: str, encoder=None) -> tuple[str, ...]:
    """The station outputs ``observe`` reads for ``kind``."""
    if kind not in OBSERVATIONS:
        raise ValueError(f"observation {kind!r}: expected one of {OBSERVATIONS}")
    if kind == "state":
        return ("task.peg_in_hole", "robot.ee_pose", "robot.ee_velocity", "ft.window")
    if encoder is None:
        raise ValueError(f"observation {kind!r} needs a representation checkpoint")
    if kind in LOCATED and encoder.locator is None:
        raise ValueError(f"observation {kind!r} needs a checkpoint with a hole locator (vt-train-locator)")
    if kind in HEADED and not encoder.config.hole_head:
        raise ValueError(f"observation {kind!r} needs a representation with a hole head (vt-train-repr --hole-locator)")
    vision = ("camera.rgb",) if encoder.use_vision else ()
    lead = ("control.target",) if kind in LEAD else ()
    return (*vision, "ft.window", "robot.ee_pose", "robot.ee_velocity", *lead)


def observation_size(kind: str, encoder=None) -> int:
    observation_ports(kind, encoder)  # checks kind and encoder
    extra = {
        "representation": 0,
        "representation_proprio": 13,
        "representation_proprio_ft": 19,
        "representation_located": STATE_SIZE,
        "representation_head": STATE_SIZE,
        "representation_head_lead": STATE_SIZE + 3,
        "representation_head_first_lead": STATE_SIZE + 3,
        "representation_head_first_search": STATE_SIZE + 5,
        "located": STATE_SIZE,
        "head_first_search": STATE_SIZE + 5,
        "state": STATE_SIZE,
    }
    return z_size(kind, encoder) + extra[kind]


def z_size(kind: str, encoder=None) -> int:
    """How many entries of z open ``kind``'s vector (0 for the kinds without z): the index of the tip's offset."""
    return 0 if kind in ("state", "located", "head_first_search") else encoder.config.z_dim


def state_vector(peg_in_hole, ee_pose, ee_velocity, ft_window) -> np.ndarray:
    """[p_HE, v_HE, newest F/T sample] (12): v_HE = R_HE R_WEᵀ v_WE."""
    R_HE = RotationMatrix(Quaternion(np.asarray(peg_in_hole[3:7], dtype=float)))
    R_WE = RotationMatrix(Quaternion(np.asarray(ee_pose[3:7], dtype=float)))
    v_HE = (R_HE @ R_WE.inverse()).multiply(np.asarray(ee_velocity[:3], dtype=float))
    newest = np.asarray(ft_window, dtype=float).reshape(-1, 6)[-1]
    return np.concatenate([peg_in_hole[:3], v_HE, newest]).astype(np.float32)


def hole_memory(kind: str, encoder=None) -> np.ndarray | None:
    """A new episode's memory of hole estimates for ``observe`` ((K, 2), NaN), or None when it keeps none:
    the first estimate for the ``FIRST`` kinds (K = 1), a locator's last K."""
    if kind in FIRST:
        return np.full((1, 2), np.nan, dtype=np.float32)
    if kind not in LOCATED or encoder.locator.config.memory <= 1:
        return None
    return np.full((encoder.locator.config.memory, 2), np.nan, dtype=np.float32)


def head_hole(encoder, z: np.ndarray) -> np.ndarray:
    """Where z's hole head (``ModelConfig.hole_head``) places the hole: p_WH (m; the head gives x and y, z 0)."""
    with torch.no_grad():
        return np.array([*encoder.locate_hole(torch.from_numpy(z)[None])[0].numpy(), 0.0], dtype=np.float32)


def encode(values: dict, encoder) -> np.ndarray:
    """z of the station output values by port name (the camera black for an encoder without vision)."""
    rgb = values["camera.rgb"] if encoder.use_vision else BLACK
    return encoder.encode_observation(rgb, values["ft.window"], values["robot.ee_pose"], values["robot.ee_velocity"])


def observe(kind: str, values: dict, encoder=None, memory: np.ndarray | None = None) -> np.ndarray:
    """The observation of ``kind`` from station output values by port name (``observation_ports``);
    ``memory`` (``hole_memory``, one per episode) is updated in place with this step's estimate."""
    if kind == "state":
        return state_vector(*(values[name] for name in observation_ports("state")))
    observation_ports(kind, encoder)
    rgb = values["camera.rgb"] if encoder.use_vision else BLACK
    z = np.zeros(0, dtype=np.float32) if kind == "located" else encode(values, encoder)
    if kind == "representation":
        return z
    newest = np.asarray(values["ft.window"], dtype=np.float32).reshape(-1, 6)[-1] * float(encoder.use_haptics)
    if kind in (*LOCATED, *HEADED):
        if kind in HEADED:
            p_WH = head_hole(encoder, z)
        else:
            p_WH = encoder.locator.locate(rgb[None])[0] if encoder.use_vision else encoder.locator.prior
        if kind in FIRST:
            if memory is None:
                raise ValueError(f"observation {kind!r} needs the episode's memory (hole_memory)")
            if np.isnan(memory).any():  # the episode's first observation
                memory[0] = p_WH[:2]
            p_WH = np.array([*memory[0], p_WH[2]], dtype=np.float32)
        elif memory is not None:
            memory[:-1], memory[-1] = memory[1:].copy(), p_WH[:2]
            p_WH = np.array([*np.nanmedian(memory, axis=0), p_WH[2]], dtype=np.float32)
        p_WE = np.asarray(values["robot.ee_pose"][:3], dtype=np.float32)
        located = [z, p_WE - p_WH, np.asarray(values["robot.ee_velocity"][:3], dtype=np.float32), newest]
        if kind in LEAD:
            located.append(np.asarray(values["control.target"], dtype=np.float32) - p_WE)
        if kind in SEARCH:
            located.append(np.clip(located[1][:2] + located[-1][:2], -SEARCH_WINDOW, SEARCH_WINDOW))
        return np.concatenate(located[1:] if kind == "head_first_search" else located)
    proprio = np.concatenate([values["robot.ee_pose"], values["robot.ee_velocity"]]).astype(np.float32)
    return np.concatenate([z, proprio, newest] if kind == "representation_proprio_ft" else [z, proprio])
