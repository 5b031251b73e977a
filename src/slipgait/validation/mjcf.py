r"""MJCF (MuJoCo XML) export of the planar chain, for an independent physics engine.

The biped moves in MuJoCo's x-z plane (x the direction of travel, z up; the package's ``y`` is
MuJoCo's ``z``).  Every hinge turns about ``+y``: a positive rotation about ``+y`` turns ``+z``
toward ``+x``, so a positive hinge angle tilts the link's distal end toward ``+x``, as the
package's angles do.  MuJoCo's hinge angles are *relative* to the parent body::

    q_rel1 = q1 (shank from the vertical, hinge at the foot)
    q_rel2 = q2 - q1 (knee),   q_rel3 = q3 - q2 (hip),   i.e.  q = S q_rel,  S = tril(ones)

so ``D_rel = S^T D S`` and ``bias_rel = S^T bias``, and the package's generalized forces
``T = (-tau_knee, tau_knee - tau_hip, tau_hip)`` become ``S^T T = (0, tau_knee, tau_hip)``: a
motor of gear 1 on each of the knee and hip hinges applies exactly the package's joint torque.

Two models (``foot=``):

* ``"pinned"``: the shank hinges on the world at the origin (stance with the foot held; the
  chain's stance dynamics, eq. 4).  qpos = q_rel.
* ``"free"``: a slide along x (``foot_x``), a slide along z (``foot_z``), then the shank hinge:
  qpos = (x_f, y_f, q_rel).  The foot is a small sphere that touches a ground plane with
  Coulomb friction; the plane lies one foot radius below the foot joint, so the foot joint is at
  z = 0 (the package's ``y_f = 0``) when the sphere rests on it.  A sphere fixed to the shank
  rolls: without slip the foot joint moves ``foot_radius * q1'`` along x (10 micrometres x
  6 rad/s = 0.06 mm/s by default), the price of a point foot in a contact engine.

Bodies: the mass, CoM offset (along the link, ``d_i`` from the proximal joint) and inertia of
each :class:`~slipgait.models.chain.Link`.  MuJoCo needs a full, positive 3 x 3 inertia: the
in-plane (y) axis carries the link's inertia, the two out-of-plane axes (x, z) the same value
(isotropic; they do not enter planar motion).  A link with zero inertia (Table 1's "negligible")
gets :data:`~slipgait.models.chain.NEGLIGIBLE_INERTIA` = 1e-6 kg m^2, stated in a comment of the
file; the package's paper chain already uses that value, so the two models are the same bodies.
Geometry (capsules along the links) is visual only: ``inertiafromgeom="false"`` and collisions
are off for everything but the foot sphere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

import numpy as np

from slipgait.errors import ConfigError
from slipgait.models.chain import NEGLIGIBLE_INERTIA, PlanarChain

__all__ = [
    "ContactParameters",
    "CONTACT_PRESETS",
    "MUJOCO_DEFAULT_SOLREF",
    "MUJOCO_DEFAULT_SOLIMP",
    "Terrain",
    "terrain_window",
    "chain_to_mjcf",
    "hinge_names",
    "actuator_names",
    "relative_map",
    "DEFAULT_TIMESTEP",
    "MJCF_SIGNATURE",
]

DEFAULT_TIMESTEP = 1e-4
"""s, MuJoCo's step (RK4)."""


@dataclass(frozen=True)
class ContactParameters:
    """Foot-ground contact of the free model (MuJoCo's soft contact).

    Attributes
    ----------
    friction : float
        Coulomb coefficient of the foot on the ground (the default gait needs 0.02; default 1).
    foot_radius : float
        m, radius of the foot sphere (the point foot): 10 micrometres, so that the rolling of a
        sphere fixed to the shank moves the foot joint by 1e-5 m/rad only.
    solref : tuple of float or None
        (time constant s, damping ratio) of the contact (MuJoCo ``solref``); the time constant
        must be at least twice the timestep (0.2 ms for the 0.1 ms step): a hard contact
        against the 68 ms stance (MuJoCo's default, 20 ms, is a spring as soft as the
        SLIP's).  None: not written, MuJoCo's default (0.02 s, 1).
    solimp : tuple of float or None
        MuJoCo ``solimp`` (d0, dwidth, width m, midpoint, power): an impedance of 0.9999 (the
        largest MuJoCo allows) makes the contact hard from the first micrometre.  None: not
        written, MuJoCo's default (0.9, 0.95, 0.001, 0.5, 2).
    cone : str
        ``"elliptic"`` or ``"pyramidal"`` friction cone.
    """

    friction: float = 1.0
    foot_radius: float = 1e-5
    solref: tuple[float, float] | None = (2e-4, 1.0)
    solimp: tuple[float, float, float, float, float] | None = (0.9999, 0.9999, 1e-4, 0.5, 2.0)
    cone: str = "elliptic"

    def __post_init__(self) -> None:
        for key in ("friction", "foot_radius"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"contact.{key}", f"must be a positive finite number, got {v!r}")
        if self.solref is not None and (
            len(self.solref) != 2 or not all(math.isfinite(v) for v in self.solref)
        ):
            raise ConfigError("contact.solref", f"expected 2 finite numbers, got {self.solref!r}")
        if self.solimp is not None and (
            len(self.solimp) != 5 or not all(math.isfinite(v) for v in self.solimp)
        ):
            raise ConfigError("contact.solimp", f"expected 5 finite numbers, got {self.solimp!r}")
        if self.cone not in ("elliptic", "pyramidal"):
            raise ConfigError("contact.cone", f"expected elliptic or pyramidal, got {self.cone!r}")

    @property
    def time_constant(self) -> float:
        """s, the contact's time constant (``solref[0]``; MuJoCo's default 0.02 s if unset)."""
        return MUJOCO_DEFAULT_SOLREF[0] if self.solref is None else float(self.solref[0])

    def attributes(self) -> str:
        """The ``friction``/``solref``/``solimp`` attributes of a contact geom (the unset ones
        omitted: MuJoCo's defaults)."""
        out = f'condim="3" friction="{_num(self.friction)} 0.005 0.0001"'
        if self.solref is not None:
            out += f' solref="{_vec(self.solref)}"'
        if self.solimp is not None:
            out += f' solimp="{_vec(self.solimp)}"'
        return out

    def describe(self) -> dict:
        """The settings as written into a model (MuJoCo's defaults spelt out)."""
        return {
            "friction": self.friction,
            "foot_radius_m": self.foot_radius,
            "solref": list(MUJOCO_DEFAULT_SOLREF if self.solref is None else self.solref),
            "solimp": list(MUJOCO_DEFAULT_SOLIMP if self.solimp is None else self.solimp),
            "solref_solimp_source": "MuJoCo's defaults (not written)"
            if self.solref is None and self.solimp is None
            else "set in the model",
            "cone": self.cone,
        }


MUJOCO_DEFAULT_SOLREF = (0.02, 1.0)
"""MuJoCo's default ``solref`` (time constant s, damping ratio), used when none is written."""
MUJOCO_DEFAULT_SOLIMP = (0.9, 0.95, 0.001, 0.5, 2.0)
"""MuJoCo's default ``solimp`` (d0, dwidth, width m, midpoint, power)."""

CONTACT_PRESETS = {
    "default": ContactParameters(solref=None, solimp=None),
    "firm": ContactParameters(solref=(1e-3, 1.0), solimp=None),
    "stiff": ContactParameters(solref=(1e-4, 1.0), solimp=(0.9999, 0.9999, 1e-4, 0.5, 2.0)),
}
"""Named contacts: ``default`` is MuJoCo's own soft contact (solref 0.02 s: a spring about as
soft as the SLIP's leg; the 0.9 kg biped's foot sinks 1-5 mm under its 30-50 N), ``firm``
MuJoCo's default impedance with a 1 ms time constant (the foot sinks about 0.01 mm; runs at
the default 5e-4 s step), ``stiff`` the hard contact of the feed-forward replay (time constant
0.1 ms, impedance 0.9999; needs a step of 5e-5 s or finer)."""


@dataclass(frozen=True)
class Terrain:
    """A ground of flat tiles at random heights along x, for a run of any length.

    Tile ``j`` (an integer) spans ``[(j - 1/2) L, (j + 1/2) L)`` with ``L = tile_length`` (m);
    its top is at ``height_of(j)``: 0 for tile 0 (where the robot starts), otherwise uniform in
    ``[-step_height / 2, step_height / 2]`` (numpy's default_rng(seed)), so that the ground a
    hop lands on is within +-``step_height`` of the one it took off from.  The model holds a
    window of :attr:`window` tiles (boxes on mocap bodies) that the runner moves along with the
    robot (:func:`terrain_window`): the cost of a step does not grow with the distance run.
    """

    step_height: float = 0.005
    tile_length: float = 0.05
    seed: int = 0
    window: int = 24
    behind: int = 6

    def __post_init__(self) -> None:
        for name in ("step_height", "tile_length"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"--{name.replace('_', '-')}", f"must be positive, got {v!r}")
        if self.step_height > 0.05:
            raise ConfigError("--step-height", f"must be at most 0.05 m, got {self.step_height}")
        if not 0.01 <= self.tile_length <= 1.0:
            raise ConfigError("--tile-length", f"must lie in [0.01, 1] m, got {self.tile_length}")
        if not (4 <= self.window <= 200 and 1 <= self.behind < self.window - 1):
            raise ConfigError("terrain.window", "4..200 tiles with 1..window-2 behind the foot")
        rng = np.random.default_rng(self.seed)
        heights = rng.uniform(-0.5 * self.step_height, 0.5 * self.step_height, 2 * _TILES + 1)
        heights[_TILES] = 0.0
        heights.setflags(write=False)
        object.__setattr__(self, "_heights", heights)

    def index_at(self, x: float) -> int:
        """The tile under ``x`` (m)."""
        return int(math.floor(x / self.tile_length + 0.5))

    def height_of(self, j) -> np.ndarray | float:
        """m, the top of tile(s) ``j`` (beyond +-100,000 tiles: 0)."""
        j = np.asarray(j)
        inside = np.abs(j) <= _TILES
        out = np.where(inside, self._heights[np.clip(j, -_TILES, _TILES) + _TILES], 0.0)
        return float(out) if out.ndim == 0 else out

    def height_at(self, x: float) -> float:
        """m, the ground's height at ``x``."""
        return float(self.height_of(self.index_at(x)))

    def window_tiles(self, x: float) -> np.ndarray:
        """The tile held by each of the model's :attr:`window` boxes when the foot is at
        ``x``: box ``b`` holds the tile ``j = b (mod window)`` of the window that starts
        :attr:`behind` tiles behind the foot's."""
        start = self.index_at(x) - self.behind
        b = np.arange(self.window)
        return start + np.mod(b - start, self.window)

    def describe(self) -> dict:
        return {
            "kind": "steps",
            "step_height_m": self.step_height,
            "tile_length_m": self.tile_length,
            "seed": self.seed,
            "heights": "tile 0 (the start) at 0, the others uniform in +-step_height/2",
            "window_tiles": self.window,
        }


_TILES = 100_000
"""Tiles on each side of the start with drawn heights (5 km at the default 5 cm)."""


def terrain_window(terrain: Terrain, x: float, radius: float, depth: float = 0.05):
    """Positions (window, 3) of the mocap bodies of the terrain's boxes for the foot at ``x``:
    box centres at the tiles' centres, their tops one foot radius below the tiles' heights."""
    j = terrain.window_tiles(x)
    top = terrain.height_of(j) - radius
    return j, np.column_stack((j * terrain.tile_length, np.zeros(j.size), top - depth / 2))


def hinge_names(chain: PlanarChain) -> list[str]:
    """Names of the hinges from the foot up: ``ankle, knee, hip`` for the 3-link biped."""
    if chain.n == 3:
        return ["ankle", "knee", "hip"]
    return ["ankle"] + [f"joint{j + 2}" for j in range(chain.n - 1)]


def actuator_names(chain: PlanarChain) -> list[str]:
    """Names of the motors (the actuated hinges, all but the ankle)."""
    return hinge_names(chain)[1:]


def relative_map(n: int) -> np.ndarray:
    """S (n x n, lower-triangular ones): absolute angles q = S q_rel; absolute rates likewise."""
    return np.tril(np.ones((n, n)))


MJCF_SIGNATURE = "<!-- slipgait:"
"""How every model :func:`chain_to_mjcf` writes begins (``export mjcf`` replaces only such a
file)."""


def _comment(text: str) -> str:
    """``text`` safe inside an XML comment (which may not contain ``--``)."""
    while "--" in text:
        text = text.replace("--", "- -")
    return text.rstrip("-")


def _num(v: float) -> str:
    return repr(float(v))


def _vec(values) -> str:
    return " ".join(_num(v) for v in values)


def chain_to_mjcf(
    chain: PlanarChain,
    *,
    foot: str = "pinned",
    contact: ContactParameters | None = None,
    timestep: float = DEFAULT_TIMESTEP,
    integrator: str = "RK4",
    keyframe: tuple[np.ndarray, np.ndarray] | None = None,
    servo_gains: tuple[float, float] | None = None,
    model_name: str = "slipgait_biped",
    terrain: Terrain | None = None,
) -> str:
    """MJCF text of ``chain`` (see the module docstring for frames and conventions).

    Parameters
    ----------
    chain : PlanarChain
    foot : str
        ``"pinned"`` (shank hinged on the world) or ``"free"`` (slides x, z, then the hinges;
        the foot sphere on a ground plane with friction).
    contact : ContactParameters, optional
        Foot and ground contact (the sphere is also present, without collisions, when pinned).
    timestep : float
        s, ``<option timestep>``.
    integrator : str
        MuJoCo integrator, ``RK4`` by default.
    keyframe : (q, q'), optional
        Absolute angles (rad) and rates (rad/s) written as keyframe ``touchdown`` (relative
        hinge coordinates; the foot at the origin, at rest).
    servo_gains : (kp, kd), optional
        N m/rad and N m s/rad: adds a position servo ``<name>_pd`` on each actuated hinge,
        ``kp (ctrl - q_rel) - kd q_rel'``, beside the motor (used by the replay's joint PD;
        MuJoCo evaluates it at every RK4 stage).  The motors come first in ``ctrl``.
    model_name : str
    terrain : Terrain, optional
        Box tiles at the terrain's heights instead of the flat ground plane (free foot only).

    Returns
    -------
    str
        The XML document.

    Examples
    --------
    >>> xml = chain_to_mjcf(PlanarChain.paper(), foot="free")
    >>> "<motor" in xml
    True
    """
    if foot not in ("pinned", "free"):
        raise ConfigError("foot", f"expected 'pinned' or 'free', got {foot!r}")
    if not (math.isfinite(timestep) and timestep > 0):
        raise ConfigError("timestep", f"must be positive, got {timestep!r}")
    contact = ContactParameters() if contact is None else contact
    n = chain.n
    names = hinge_names(chain)
    g = float(chain.gravity)
    radius = contact.foot_radius
    substituted = [lk.name for lk in chain.links if lk.inertia <= 0]
    collide = 'contype="0" conaffinity="0"' if foot == "pinned" else 'contype="1" conaffinity="1"'
    foot_collide = collide if terrain is None else 'contype="1" conaffinity="3"'

    body = ""
    for i in reversed(range(n)):
        lk = chain.links[i]
        pad = "  " * (i + 2)
        inner = pad + "  "
        lines = []
        if i == 0 and foot == "free":
            lines.append('<joint name="foot_x" type="slide" axis="1 0 0"/>')
            lines.append('<joint name="foot_z" type="slide" axis="0 0 1"/>')
        lines.append(f'<joint name="{names[i]}" type="hinge" axis="0 1 0"/>')
        inertia = lk.inertia if lk.inertia > 0 else NEGLIGIBLE_INERTIA
        lines.append(
            f'<inertial pos="0 0 {_num(lk.com_distance)}" mass="{_num(lk.mass)}" '
            f'diaginertia="{_vec([inertia] * 3)}"/>'
        )
        if i == 0:
            lines.append(
                f'<geom name="foot" type="sphere" size="{_num(radius)}" {foot_collide} '
                f'{contact.attributes()} rgba="0.8 0.2 0.2 1"/>'
            )
        lines.append(
            f'<geom name={quoteattr(lk.name + "_visual")} type="capsule" '
            f'fromto="0 0 0 0 0 {_num(lk.length)}" '
            f'size="{_num(0.012 if i == n - 1 else 0.008)}" contype="0" conaffinity="0" '
            'group="1" rgba="0.3 0.45 0.7 1"/>'
        )
        pos = "0 0 0" if i == 0 else f"0 0 {_num(chain.length[i - 1])}"
        body = (
            f'{pad}<body name={quoteattr(lk.name)} pos="{pos}">\n'
            + "".join(f"{inner}{line}\n" for line in lines)
            + body
            + f"{pad}</body>\n"
        )
    if terrain is None:
        ground = (
            f'<geom name="ground" type="plane" size="0 0 0.01" pos="0 0 {_num(-radius)}" '
            f'{collide} {contact.attributes()} rgba="0.85 0.85 0.85 1"/>'
        )
    else:
        if foot != "free":
            raise ConfigError("terrain", "a terrain needs the free foot")
        # the window of tiles: boxes on mocap bodies that the runner moves with the robot
        # (tops one foot radius below the tiles' heights: the foot joint's height when the
        # sphere rests on them); a plane 5 cm below the lowest catches a fall.  The tiles
        # collide with the foot only (tiles contype 2, conaffinity 0; the foot 1 and 3)
        depth = 0.05
        _, pos = terrain_window(terrain, 0.0, radius, depth)
        half = (terrain.tile_length / 2, 0.1, depth / 2)
        tiles = []
        for i, p in enumerate(pos):
            shade = 0.7 + 0.15 * (i % 2)
            tiles.append(
                f'<body name="tile{i}" mocap="true" pos="{_vec(p)}"><geom name="tile{i}" '
                f'type="box" size="{_vec(half)}" contype="2" conaffinity="0" '
                f'{contact.attributes()} rgba="{shade:.2f} {shade:.2f} {shade:.2f} 1"/></body>'
            )
        low = -0.5 * terrain.step_height - depth - radius
        tiles.append(
            f'<geom name="ground" type="plane" size="0 0 0.01" pos="0 0 {_num(low)}" '
            f'{collide} {contact.attributes()} rgba="0.6 0.6 0.6 1"/>'
        )
        ground = "\n    ".join(tiles)
    motors = "".join(
        f'\n    <motor name="{a}" joint="{a}" gear="1" ctrllimited="false"/>'
        for a in actuator_names(chain)
    )
    if servo_gains is not None:
        kp, kd = (float(v) for v in servo_gains)
        if not (math.isfinite(kp) and math.isfinite(kd) and kp >= 0 and kd >= 0):
            raise ConfigError("servo_gains", f"must be finite and >= 0, got {servo_gains!r}")
        motors += "".join(
            f'\n    <position name="{a}_pd" joint="{a}" gear="1" kp="{_num(kp)}" '
            f'kv="{_num(kd)}" ctrllimited="false"/>'
            for a in actuator_names(chain)
        )
    key = ""
    if keyframe is not None:
        q, dq = (np.asarray(v, float) for v in keyframe)
        if q.shape != (n,) or dq.shape != (n,):
            raise ConfigError("keyframe", f"expected {n} angles and {n} rates")
        qrel = np.r_[q[0], np.diff(q)]
        dqrel = np.r_[dq[0], np.diff(dq)]
        if foot == "free":
            qrel = np.r_[0.0, 0.0, qrel]
            dqrel = np.r_[0.0, 0.0, dqrel]
        key = (
            f'\n  <keyframe>\n    <key name="touchdown" qpos="{_vec(qrel)}" '
            f'qvel="{_vec(dqrel)}"/>\n  </keyframe>'
        )
    solref = "MuJoCo's default" if contact.solref is None else _vec(contact.solref)
    solimp = "MuJoCo's default" if contact.solimp is None else _vec(contact.solimp)
    inertia_note = (
        f"links with zero inertia ({_comment(', '.join(substituted))}) use "
        f"{NEGLIGIBLE_INERTIA:g} kg m^2"
        if substituted
        else "every link's inertia as given"
    )
    header = (
        f"{MJCF_SIGNATURE} planar {n}-link biped "
        f"({_comment(', '.join(lk.name for lk in chain.links))}), "
        f"foot {foot}.\n"
        "     Motion in x-z (z up), hinges about +y: a positive angle tilts the link toward +x;\n"
        "     hinge angles are relative (q_rel1 = q1, q_rel2 = q2 - q1, q_rel3 = q3 - q2).\n"
        f'     Inertias (kg m^2, about the link CoM): {inertia_note}; Table 1\'s "negligible"\n'
        f"     shank and thigh inertias are {NEGLIGIBLE_INERTIA:g} kg m^2. The out-of-plane axes\n"
        "     carry the same value (they do not enter planar motion).\n"
        f"     Foot: sphere of radius {radius:g} m; ground {radius:g} m below the foot "
        f"joint,\n     friction {contact.friction:g}, solref {solref}, solimp "
        f"{solimp}. -->\n"
    )
    return (
        f"{header}<mujoco model={quoteattr(model_name)}>\n"
        '  <compiler angle="radian" inertiafromgeom="false"/>\n'
        f'  <option timestep="{_num(timestep)}" integrator="{integrator}" '
        f'gravity="0 0 {_num(-g)}" cone="{contact.cone}"/>\n'
        f"  <worldbody>\n    {ground}\n{body}  </worldbody>\n"
        f"  <actuator>{motors}\n  </actuator>{key}\n</mujoco>\n"
    )
