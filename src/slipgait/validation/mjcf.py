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
    solref : tuple of float
        (time constant s, damping ratio) of the contact (MuJoCo ``solref``); the time constant
        must be at least twice the timestep (0.2 ms for the 0.1 ms step): a hard contact
        against the 68 ms stance (MuJoCo's default, 20 ms, would be a spring as soft as the
        SLIP's).
    solimp : tuple of float
        MuJoCo ``solimp`` (d0, dwidth, width m, midpoint, power): an impedance of 0.9999 (the
        largest MuJoCo allows) makes the contact hard from the first micrometre.
    cone : str
        ``"elliptic"`` or ``"pyramidal"`` friction cone.
    """

    friction: float = 1.0
    foot_radius: float = 1e-5
    solref: tuple[float, float] = (2e-4, 1.0)
    solimp: tuple[float, float, float, float, float] = (0.9999, 0.9999, 1e-4, 0.5, 2.0)
    cone: str = "elliptic"

    def __post_init__(self) -> None:
        for key in ("friction", "foot_radius"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"contact.{key}", f"must be a positive finite number, got {v!r}")
        if len(self.solref) != 2 or not all(math.isfinite(v) for v in self.solref):
            raise ConfigError("contact.solref", f"expected 2 finite numbers, got {self.solref!r}")
        if len(self.solimp) != 5 or not all(math.isfinite(v) for v in self.solimp):
            raise ConfigError("contact.solimp", f"expected 5 finite numbers, got {self.solimp!r}")
        if self.cone not in ("elliptic", "pyramidal"):
            raise ConfigError("contact.cone", f"expected elliptic or pyramidal, got {self.cone!r}")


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
                f'<geom name="foot" type="sphere" size="{_num(radius)}" {collide} '
                f'condim="3" friction="{_num(contact.friction)} 0.005 0.0001" '
                f'solref="{_vec(contact.solref)}" solimp="{_vec(contact.solimp)}" '
                'rgba="0.8 0.2 0.2 1"/>'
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
    ground = (
        f'<geom name="ground" type="plane" size="0 0 0.01" pos="0 0 {_num(-radius)}" '
        f'{collide} condim="3" friction="{_num(contact.friction)} 0.005 0.0001" '
        f'solref="{_vec(contact.solref)}" solimp="{_vec(contact.solimp)}" '
        'rgba="0.85 0.85 0.85 1"/>'
    )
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
        f"     Foot: sphere of radius {radius:g} m; ground plane {radius:g} m below the foot "
        f"joint,\n     friction {contact.friction:g}, solref {_vec(contact.solref)}, solimp "
        f"{_vec(contact.solimp)}. -->\n"
    )
    return (
        f"{header}<mujoco model={quoteattr(model_name)}>\n"
        '  <compiler angle="radian" inertiafromgeom="false"/>\n'
        f'  <option timestep="{_num(timestep)}" integrator="{integrator}" '
        f'gravity="0 0 {_num(-g)}" cone="{contact.cone}"/>\n'
        f"  <worldbody>\n    {ground}\n{body}  </worldbody>\n"
        f"  <actuator>{motors}\n  </actuator>{key}\n</mujoco>\n"
    )
