"""MJCF generation: a simulated humanoid for a given body shape.

One MuJoCo body per skeleton joint, placed at the joint's rest offset with
its frame aligned with the world at rest (so MuJoCo body frames are the
frames of :func:`mjxmocap.body.kinematics.forward_kinematics`). The root has a
free joint; every other joint has three hinges about its local x, y, z axes,
in that order, which compose as ``R = Rx Ry Rz`` (intrinsic xyz Euler).

Geoms are primitives sized from the skeleton (capsule limbs, box feet and
toes, sphere head), with segment masses from de Leva (1996) scaled to the
shape's total mass. Contacts are explicit pairs: every body geom against the
floor, plus the few self-collisions that really happen (legs by default).
Position actuators (PD servos) drive every hinge with per-joint gains.

Optional mesh-hull variant: ``build(config, hulls=...)`` with per-part convex
hulls (see :func:`mjxmocap.body.hulls.part_hulls`) replaces a body's
primitive by its hulls, as mesh geoms ``<joint>_geom``, ``<joint>_geom1``...
sharing the body's mass, each with its own floor pair (self pairs take every
geom of both bodies). The feet (``KEEP_PRIMITIVE``) stay boxes even then:
sole contact, the rest-pose sole height and the penetration metrics
(``foot_geom_ids``, read as box half-sizes) rely on flat box soles.
"""

from __future__ import annotations

import dataclasses
from xml.etree import ElementTree as ET

import mujoco
import numpy as np
from ml_collections import ConfigDict

from mjxmocap.body import skeleton as sk

AXES = ("x", "y", "z")
# Bodies that keep their primitive box geoms even with hulls (see module doc).
KEEP_PRIMITIVE = ("l_ankle", "r_ankle", "l_foot", "r_foot")
NUM_HINGES = 3 * (sk.NUM_JOINTS - 1)  # 69
QPOS_SIZE = 7 + NUM_HINGES  # 76
QVEL_SIZE = 6 + NUM_HINGES  # 75

# Share of total body mass per body (de Leva 1996 segments, split over our
# bodies; sums to 1: trunk 0.435, head + neck 0.069, arms 2 x 0.0494, legs
# 2 x 0.1986).
MASS_FRACTION = {
    "pelvis": 0.142, "spine1": 0.080, "spine2": 0.100, "spine3": 0.083,
    "neck": 0.014, "head": 0.055,
    "l_collar": 0.015, "l_shoulder": 0.0271, "l_elbow": 0.0162, "l_wrist": 0.0045, "l_hand": 0.0016,
    "l_hip": 0.1416, "l_knee": 0.0433, "l_ankle": 0.0110, "l_foot": 0.0027,
}  # fmt: skip

# Joint ranges in degrees for the left side and the centre, per hinge axis
# (x = about forward, y = about left, z = about up). The right side mirrors
# the left: x and z ranges flip sign, y stays. Signs: hip y < 0 flexes the
# thigh forward, knee y > 0 bends the knee, ankle y > 0 points the toes down,
# shoulder x < 0 lowers the left arm, elbow z < 0 bends the left elbow.
RANGES_DEG = {
    "l_hip": ((-40, 80), (-145, 40), (-50, 50)),
    "l_knee": ((-15, 15), (-5, 165), (-30, 30)),
    "l_ankle": ((-40, 40), (-50, 70), (-40, 40)),
    "l_foot": ((-15, 15), (-60, 45), (-15, 15)),
    "spine1": ((-35, 35), (-35, 70), (-40, 40)),
    "spine2": ((-35, 35), (-35, 60), (-40, 40)),
    "spine3": ((-35, 35), (-35, 60), (-40, 40)),
    "neck": ((-45, 45), (-50, 70), (-70, 70)),
    "head": ((-35, 35), (-45, 45), (-45, 45)),
    "l_collar": ((-30, 40), (-30, 30), (-40, 40)),
    "l_shoulder": ((-140, 140), (-110, 110), (-150, 70)),
    "l_elbow": ((-25, 25), (-110, 110), (-165, 10)),
    "l_wrist": ((-70, 70), (-80, 80), (-70, 70)),
    "l_hand": ((-30, 30), (-30, 30), (-30, 30)),
}

# PD gains (kp N m/rad, kd N m s/rad) per joint for a 70 kg body, as used by
# SMPLSim / ProtoMotions' stable PD (TRACKING_NOTES); scaled with mass.
GAINS = {
    "l_hip": (800, 80), "l_knee": (800, 80), "l_ankle": (800, 80), "l_foot": (500, 50),
    "spine1": (1000, 100), "spine2": (1000, 100), "spine3": (1000, 100),
    "neck": (500, 50), "head": (500, 50), "l_collar": (500, 50), "l_shoulder": (500, 50),
    "l_elbow": (500, 50), "l_wrist": (300, 30), "l_hand": (300, 30),
}  # fmt: skip


# Hinge order per joint (intrinsic Euler order of the three hinges). The
# middle angle of an Euler chart is confined to +-90 deg, so it must be the
# axis with the smallest range: knees bend 165 deg and hips flex 145 deg about
# y, so legs, spine and head use y-x-z; elbows bend about z and twist about
# the forearm (y), so z-x-y; shoulders, collars and wrists keep x-y-z.
EULER_ORDER = {
    "l_hip": "yxz", "l_knee": "yxz", "l_ankle": "yxz", "l_foot": "yxz",
    "spine1": "yxz", "spine2": "yxz", "spine3": "yxz", "neck": "yxz", "head": "yxz",
    "l_collar": "xyz", "l_shoulder": "xyz", "l_elbow": "zxy", "l_wrist": "xyz", "l_hand": "xyz",
}  # fmt: skip


def _left(name: str) -> str:
    return "l_" + name[2:] if name.startswith("r_") else name


def joint_ranges_deg() -> np.ndarray:
    """[24, 3, 2] hinge ranges in degrees (row 0, the free root, is unused)."""
    out = np.zeros((sk.NUM_JOINTS, 3, 2))
    for j, name in enumerate(sk.JOINT_NAMES[1:], start=1):
        r = np.array(RANGES_DEG[_left(name)], dtype=np.float64)
        if name.startswith("r_"):
            r[0] = -r[0, ::-1]
            r[2] = -r[2, ::-1]
        out[j] = r
    return out


def default_config() -> ConfigDict:
    c = ConfigDict()
    c.shape = tuple(float(v) for v in sk.DEFAULT_SHAPE)
    c.sim_hz = 120.0
    c.integrator = "implicitfast"  # stiff PD at 120 Hz is stable only implicitly
    c.solver = "newton"
    c.iterations = 4
    c.ls_iterations = 6
    c.jacobian = "auto"  # "dense" | "sparse" | "auto"
    c.cone = "pyramidal"
    c.joint_limits = True
    c.self_collision = "legs"  # "none" | "legs" | "limbs"
    c.friction = 1.0
    c.armature = 0.02
    c.damping = 0.5  # passive joint damping, on top of the servos' kd
    c.gain_scale = 1.0
    c.torque_limit = 1.0  # |tau| <= torque_limit * kp (N m); 0 = unlimited
    return c.lock()


@dataclasses.dataclass(frozen=True)
class HumanoidSpec:
    """A compiled humanoid plus the name -> id maps, resolved once.

    All index arrays follow our joint order (skeleton.JOINT_NAMES).
    """

    xml: str
    model: mujoco.MjModel
    shape: np.ndarray
    body_ids: np.ndarray  # [24] MuJoCo body id of each joint
    hinge_qpos_adr: np.ndarray  # [23, 3] qpos address of joint j+1's x/y/z hinge
    hinge_dof_adr: np.ndarray  # [23, 3]
    actuator_ids: np.ndarray  # [23, 3]
    hinge_range: np.ndarray  # [23, 3, 2] radians
    geom_body: np.ndarray  # [G] our joint index of each body geom (floor excluded)
    floor_geom: int
    foot_geom_ids: np.ndarray  # [4] geoms of l_ankle, r_ankle, l_foot, r_foot


def _fmt(v) -> str:
    return " ".join(f"{x:.6g}" for x in np.atleast_1d(v))


def _capsule_between(a: np.ndarray, b: np.ndarray, radius: float, shrink: float = 0.0):
    """Capsule fromto a -> b, pulled in by `shrink` at each end (so joints overlap less)."""
    d = b - a
    n = np.linalg.norm(d)
    if n < 1e-6:
        return ("sphere", {"size": _fmt(radius), "pos": _fmt(a)})
    u = d / n
    s = min(shrink, 0.45 * n)
    return ("capsule", {"size": _fmt(radius), "fromto": _fmt(np.concatenate([a + s * u, b - s * u]))})


def _geoms_for(name: str, off: np.ndarray, k: float, rest: np.ndarray) -> list[tuple[str, dict]]:
    """Primitive geoms of one body in its local frame (== world axes at rest)."""
    j = sk.JOINT_ID
    child = lambda n: off[j[n]]  # noqa: E731
    side = 1.0 if name.startswith("l_") else -1.0
    if name == "pelvis":
        hip = child("l_hip")
        a = np.array([0.0, hip[1] * 0.8, -0.04 * k])
        return [_capsule_between(a, a * [1, -1, 1], 0.09 * k)]
    if name in ("l_hip", "r_hip"):
        return [_capsule_between(np.zeros(3), child(name[:2] + "knee"), 0.065 * k, 0.06 * k)]
    if name in ("l_knee", "r_knee"):
        return [_capsule_between(np.zeros(3), child(name[:2] + "ankle"), 0.048 * k, 0.05 * k)]
    if name in ("l_ankle", "r_ankle"):
        # Box from the heel to the toe joint, sole at the floor when standing.
        sole = -(rest[j[name], 2])
        toe = child(name[:2] + "foot")
        toe_top = toe[2] + 0.01 * k
        x0, x1 = -0.075 * k, toe[0]
        z0, z1 = sole, min(toe_top, sole + 0.07 * k)
        pos = np.array([(x0 + x1) / 2, toe[1] / 2, (z0 + z1) / 2])
        half = np.array([(x1 - x0) / 2, 0.045 * k, (z1 - z0) / 2])
        return [("box", {"size": _fmt(half), "pos": _fmt(pos)})]
    if name in ("l_foot", "r_foot"):
        sole = -(rest[j[name], 2])
        x1 = 0.085 * k
        z1 = sole + 0.03 * k
        pos = np.array([x1 / 2, 0.0, (sole + z1) / 2])
        half = np.array([x1 / 2, 0.045 * k, (z1 - sole) / 2])
        return [("box", {"size": _fmt(half), "pos": _fmt(pos)})]
    if name == "spine1":
        c = child("spine2") * 0.5
        return [_capsule_between(c + [0, 0.075 * k, 0], c - [0, 0.075 * k, 0], 0.085 * k)]
    if name == "spine2":
        c = child("spine3") * 0.5
        return [_capsule_between(c + [0, 0.085 * k, 0], c - [0, 0.085 * k, 0], 0.095 * k)]
    if name == "spine3":
        c = 0.5 * child("neck") + [-0.01 * k, 0, -0.03 * k]
        return [_capsule_between(c + [0, 0.09 * k, 0], c - [0, 0.09 * k, 0], 0.09 * k)]
    if name == "neck":
        return [_capsule_between(np.zeros(3), child("head"), 0.05 * k, 0.0)]
    if name == "head":
        return [("sphere", {"size": _fmt(0.10 * k), "pos": _fmt(np.array([0.025, 0.0, 0.06]) * k)})]
    if name in ("l_collar", "r_collar"):
        return [_capsule_between(np.zeros(3), child(name[:2] + "shoulder"), 0.05 * k, 0.02 * k)]
    if name in ("l_shoulder", "r_shoulder"):
        return [_capsule_between(np.zeros(3), child(name[:2] + "elbow"), 0.048 * k, 0.045 * k)]
    if name in ("l_elbow", "r_elbow"):
        return [_capsule_between(np.zeros(3), child(name[:2] + "wrist"), 0.04 * k, 0.04 * k)]
    if name in ("l_wrist", "r_wrist"):
        return [_capsule_between(np.zeros(3), child(name[:2] + "hand"), 0.032 * k, 0.0)]
    if name in ("l_hand", "r_hand"):
        return [_capsule_between(np.zeros(3), np.array([0.0, side * 0.06 * k, 0.0]), 0.025 * k, 0.0)]
    raise KeyError(name)


def _self_pairs(mode: str) -> list[tuple[str, str]]:
    if mode == "none":
        return []
    legs = [("l_knee", "r_knee"), ("l_ankle", "r_ankle"), ("l_foot", "r_foot"), ("l_ankle", "r_knee"),
            ("r_ankle", "l_knee"), ("l_ankle", "r_foot"), ("r_ankle", "l_foot")]  # fmt: skip
    if mode == "legs":
        return legs
    if mode == "limbs":
        arms = []
        for s in ("l_", "r_"):
            for hand in (s + "wrist", s + "elbow"):
                for body in ("pelvis", "spine1", "spine2", "l_hip", "r_hip"):
                    arms.append((hand, body))
        return legs + arms
    raise ValueError(f"self_collision must be 'none', 'legs' or 'limbs', got {mode!r}")


def _check_hulls(hulls) -> list[list[np.ndarray]]:
    """Hulls as 24 lists of [n, 3] float arrays, or ValueError."""
    if len(hulls) != sk.NUM_JOINTS:
        raise ValueError(f"hulls must have one list per joint ({sk.NUM_JOINTS}), got {len(hulls)}")
    out = []
    for name, parts in zip(sk.JOINT_NAMES, hulls, strict=True):
        arrs = [np.asarray(p, np.float64) for p in parts]
        for a in arrs:
            if a.ndim != 2 or a.shape[1] != 3 or len(a) < 4 or not np.all(np.isfinite(a)):
                raise ValueError(f"hull of {name} must be finite [n >= 4, 3] vertices, got shape {a.shape}")
        out.append(arrs)
    return out


def build_xml(config: ConfigDict | None = None, hulls: list | None = None) -> str:
    """The MJCF text of the humanoid for ``config`` (see :func:`default_config`).

    ``hulls``: optional 24 lists of [n, 3] convex-hull vertices in each body's
    frame (from :func:`mjxmocap.body.hulls.part_hulls`); a non-empty list
    replaces that body's primitive geom, except for ``KEEP_PRIMITIVE``.
    """
    c = config or default_config()
    hulls = None if hulls is None else _check_hulls(hulls)
    shape = sk.validate_shape(c.shape)
    off = sk.scaled_offsets(shape)
    k = sk.body_scale(shape)
    rest = sk.rest_positions(shape)
    mass_total = float(shape[4])
    mass_ratio = mass_total / sk.DEFAULT_MASS
    ranges = joint_ranges_deg()

    root = ET.Element("mujoco", model="mjxmocap_humanoid")
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    solvers = {"newton": "Newton", "cg": "CG", "pgs": "PGS"}
    if c.solver.lower() not in solvers or c.jacobian not in ("dense", "sparse", "auto"):
        raise ValueError(f"solver must be one of {sorted(solvers)} and jacobian dense/sparse/auto, "
                         f"got {c.solver!r} / {c.jacobian!r}")  # fmt: skip
    jac = c.jacobian
    opt = ET.SubElement(
        root, "option", timestep=f"{1.0 / c.sim_hz:.8g}", integrator=c.integrator, solver=solvers[c.solver.lower()],
        iterations=str(c.iterations), ls_iterations=str(c.ls_iterations), jacobian=jac, cone=c.cone,
    )  # fmt: skip
    ET.SubElement(opt, "flag", eulerdamp="disable")
    size = ET.SubElement(root, "size")
    size.set("memory", "8M")
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "joint", armature=f"{c.armature:g}", damping=f"{c.damping * mass_ratio:g}",
                  limited="true" if c.joint_limits else "false")  # fmt: skip
    ET.SubElement(default, "geom", contype="0", conaffinity="0", condim="3", friction=f"{c.friction:g} 0.005 0.0001",
                  rgba="0.8 0.6 0.45 1")  # fmt: skip
    asset = ET.SubElement(root, "asset")
    ET.SubElement(asset, "texture", name="grid", type="2d", builtin="checker", rgb1=".25 .3 .35", rgb2=".35 .4 .45",
                  width="256", height="256")  # fmt: skip
    ET.SubElement(asset, "material", name="grid", texture="grid", texrepeat="8 8", reflectance="0.1")
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "light", pos="0 0 4", dir="0 0 -1", directional="true")
    ET.SubElement(world, "geom", name="floor", type="plane", size="0 0 0.05", material="grid")

    bodies: dict[int, ET.Element] = {}
    geom_names: dict[str, list[str]] = {}
    for j, name in enumerate(sk.JOINT_NAMES):
        parent_el = world if j == 0 else bodies[int(sk.PARENTS[j])]
        pos = rest[0] if j == 0 else off[j]
        b = ET.SubElement(parent_el, "body", name=name, pos=_fmt(pos))
        bodies[j] = b
        if j == 0:
            ET.SubElement(b, "freejoint", name="root")
        else:
            for axis in EULER_ORDER[_left(name)]:
                a = AXES.index(axis)
                lo, hi = np.deg2rad(ranges[j, a])
                ET.SubElement(b, "joint", name=f"{name}_{axis}", type="hinge", axis=_fmt(np.eye(3)[a]),
                              range=f"{lo:.6g} {hi:.6g}")  # fmt: skip
        if hulls is not None and hulls[j] and name not in KEEP_PRIMITIVE:
            geoms = []
            for hi, verts in enumerate(hulls[j]):
                ET.SubElement(asset, "mesh", name=f"{name}_hull{hi}", vertex=_fmt(verts.reshape(-1)))
                geoms.append(("mesh", {"mesh": f"{name}_hull{hi}"}))
        else:
            geoms = _geoms_for(name, off, k, rest)
        m = MASS_FRACTION[_left(name)] * mass_total / len(geoms)
        geom_names[name] = [f"{name}_geom{gi}" if gi else f"{name}_geom" for gi in range(len(geoms))]
        for gname, (gtype, attrs) in zip(geom_names[name], geoms, strict=True):
            ET.SubElement(b, "geom", name=gname, type=gtype, mass=f"{m:.6g}", **attrs)

    contact = ET.SubElement(root, "contact")
    for name in sk.JOINT_NAMES:
        for g in geom_names[name]:
            ET.SubElement(contact, "pair", geom1="floor", geom2=g)
    for a, b in _self_pairs(c.self_collision):
        for ga in geom_names[a]:
            for gb in geom_names[b]:
                ET.SubElement(contact, "pair", geom1=ga, geom2=gb)

    act = ET.SubElement(root, "actuator")
    for j, name in enumerate(sk.JOINT_NAMES[1:], start=1):
        kp, kd = GAINS[_left(name)]
        kp, kd = kp * c.gain_scale * mass_ratio, kd * c.gain_scale * mass_ratio
        for a, axis in enumerate(AXES):
            lo, hi = np.deg2rad(ranges[j, a])
            attrs = dict(name=f"{name}_{axis}", joint=f"{name}_{axis}", kp=f"{kp:g}", kv=f"{kd:g}",
                         ctrlrange=f"{lo:.6g} {hi:.6g}")  # fmt: skip
            if c.torque_limit > 0:
                attrs["forcerange"] = f"{-c.torque_limit * kp:g} {c.torque_limit * kp:g}"
            ET.SubElement(act, "position", **attrs)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


def build(config: ConfigDict | None = None, hulls: list | None = None) -> HumanoidSpec:
    """Compile the humanoid (optionally with mesh hulls, see :func:`build_xml`) and resolve names to ids once."""
    c = config or default_config()
    xml = build_xml(c, hulls)
    model = mujoco.MjModel.from_xml_string(xml)
    body_ids = np.array([model.body(n).id for n in sk.JOINT_NAMES], dtype=np.int32)
    hq = np.zeros((sk.NUM_JOINTS - 1, 3), np.int32)
    hd = np.zeros_like(hq)
    ha = np.zeros_like(hq)
    hr = np.zeros((sk.NUM_JOINTS - 1, 3, 2))
    for j, name in enumerate(sk.JOINT_NAMES[1:]):
        for a, axis in enumerate(AXES):
            jid = model.joint(f"{name}_{axis}").id
            hq[j, a] = model.jnt_qposadr[jid]
            hd[j, a] = model.jnt_dofadr[jid]
            ha[j, a] = model.actuator(f"{name}_{axis}").id
            hr[j, a] = model.jnt_range[jid]
    floor = model.geom("floor").id
    geom_body = np.full(model.ngeom, -1, np.int32)
    inv = {int(b): j for j, b in enumerate(body_ids)}
    for g in range(model.ngeom):
        if g != floor:
            geom_body[g] = inv[int(model.geom_bodyid[g])]
    feet = np.array([model.geom(f"{n}_geom").id for n in ("l_ankle", "r_ankle", "l_foot", "r_foot")], np.int32)
    return HumanoidSpec(
        xml=xml, model=model, shape=np.asarray(c.shape, np.float64), body_ids=body_ids, hinge_qpos_adr=hq,
        hinge_dof_adr=hd, actuator_ids=ha, hinge_range=hr, geom_body=geom_body, floor_geom=floor, foot_geom_ids=feet,
    )  # fmt: skip


def servo_lead_s(spec: HumanoidSpec) -> np.ndarray:
    """kv / kp (s) of each hinge's servo, hinges in ``actuator_ids`` order [69].

    A position actuator's torque is kp (ctrl - q) - kv qdot (gainprm[0] = kp,
    biasprm[2] = -kv): following a joint moving at qdot needs ctrl led by
    about (kv / kp) qdot."""
    m, act = spec.model, np.asarray(spec.actuator_ids).reshape(-1)
    return -m.actuator_biasprm[act, 2] / m.actuator_gainprm[act, 0]


def _orders():
    """Per non-root joint: its Euler order, and the axis slot of each angle."""
    orders = [EULER_ORDER[_left(n)] for n in sk.JOINT_NAMES[1:]]
    slots = np.array([[AXES.index(ax) for ax in o] for o in orders], np.int32)  # [23, 3]
    return orders, slots


def _local_to_angles(rotmats_local):
    """[..., 23, 3, 3] -> hinge angles [..., 23, 3] in x/y/z slots."""
    import jax.numpy as jnp

    from mjxmocap.body import rotations as rot

    orders, slots = _orders()
    out = jnp.zeros(rotmats_local.shape[:-2] + (3,), rotmats_local.dtype)
    for order in sorted(set(orders)):
        js = np.array([j for j, o in enumerate(orders) if o == order])
        e = rot.matrix_to_euler(rotmats_local[..., js, :, :], order)  # angles in chart order
        out = out.at[..., js[:, None], slots[js]].set(e)
    return out


def _angles_to_local(angles):
    """Hinge angles [..., 23, 3] (x/y/z slots) -> local rotations [..., 23, 3, 3]."""
    import jax.numpy as jnp

    from mjxmocap.body import rotations as rot

    orders, slots = _orders()
    out = jnp.zeros(angles.shape[:-1] + (3, 3), angles.dtype)
    for order in sorted(set(orders)):
        js = np.array([j for j, o in enumerate(orders) if o == order])
        e = angles[..., js[:, None], slots[js]]
        out = out.at[..., js, :, :].set(rot.euler_to_matrix(e, order))
    return out


def qpos_from_pose(spec: HumanoidSpec, rotmats, root_trans):
    """MuJoCo qpos [..., 76] from local rotations [..., 24, 3, 3] and root [..., 3].

    Hinge angles are each joint's Euler angles in its hinge order
    (EULER_ORDER); the middle angle's chart is +-90 deg, which the orders keep
    on small-range axes.
    """
    import jax.numpy as jnp

    from mjxmocap.body import rotations as rot

    quat = rot.matrix_to_quat(rotmats[..., 0, :, :])
    angles = _local_to_angles(rotmats[..., 1:, :, :])  # [..., 23, 3]
    batch = root_trans.shape[:-1]
    qpos = jnp.zeros((*batch, spec.model.nq), root_trans.dtype)
    qpos = qpos.at[..., 0:3].set(root_trans).at[..., 3:7].set(quat)
    return qpos.at[..., jnp.asarray(spec.hinge_qpos_adr.reshape(-1))].set(angles.reshape(*batch, -1))


def pose_from_qpos(spec: HumanoidSpec, qpos):
    """Inverse of :func:`qpos_from_pose`: (rotmats [..., 24, 3, 3], root [..., 3])."""
    import jax.numpy as jnp

    from mjxmocap.body import rotations as rot

    root = qpos[..., 0:3]
    r0 = rot.quat_to_matrix(qpos[..., 3:7])
    angles = qpos[..., jnp.asarray(spec.hinge_qpos_adr)]  # [..., 23, 3]
    rl = _angles_to_local(angles)
    return jnp.concatenate([r0[..., None, :, :], rl], axis=-3), root
