"""How each source skeleton's joints map onto ours (used by ``retarget.py``).

A :class:`JointMap` lists, for our joints,
- ``positions``: (our joint, source joint or blend, weight): our FK joint
  should sit on the (scaled) source point. Only joints that mean the same
  point on the body are mapped; the reported retarget error is the mean
  distance over those of weight > 0.
- ``rotations``: (our joint, source joint): our joint's global rotation should
  follow the source joint's (a weak term, after a rest-pose calibration, that
  mostly fixes the twist of limbs which positions leave free).
- ``legs``: source (hip, knee, ankle) per leg: the root trajectory (and any
  bone not between mapped joints) is scaled by our / their leg length.

Our joints not mapped by position are filled by the optimisation (collars,
spine3, neck; wrists / hands / toes where the source lacks them) with a weak
pull of their local rotation towards rest, so a bend spreads over the spine
and hands follow the forearm.

Before fitting, the source is given our proportions bone by bone
(``retarget.proportioned_positions``): the source bones between two mapped
joints are scaled so that the chord matches ours. Entries of weight 0 are
anchors for this only (e.g. CMU's root sits ~5 cm behind its hips, ours
above them: it anchors the scaling of the spine but is not fitted).

Per skeleton:

CMU ASF (one joint per bone, at the bone's start)
    pelvis <- root (anchor); spine2 <- thorax (anchor); head <- head (start
    of the head bone); l_hip <- lfemur; l_knee <- ltibia; l_ankle <- lfoot;
    l_foot <- ltoes (ball of the foot); l_shoulder <- lhumerus; l_elbow <-
    lradius; l_wrist <- 1/4 lwrist + 3/4 lhand (CMU splits the forearm into
    "radius" and "wrist" bones); l_hand <- middle of the fingers bone; same on
    the right. Rotations: every CMU bone onto the joint at its start (spine1
    <- upperback, neck <- upperneck, l_collar <- lclavicle, ...); spine3 is
    left to the fit.
CMU BVH (cgspeed conversion, joints named after the segment they start)
    as the ASF: pelvis <- Hips and spine2 <- Chest2 (anchors), head <- Head,
    l_hip <- LeftHip, l_knee <- LeftKnee, l_ankle <- LeftAnkle, l_foot <-
    LeftToe, l_shoulder <- LeftShoulder, l_elbow <- LeftElbow, l_wrist <-
    LeftWrist, l_hand <- LFingers_end. Subject 131's conversion has no thorax
    length (shoulders 0.31 m above the root vs 0.41 in the ASF subjects), so
    its shoulders are the largest residual.
DeepMimic humanoid / AMP humanoid (the same 15-body character)
    positions: hips, knees, ankles and toes (end site we add) only:
    l_hip <- left_hip / left_thigh, l_knee <- left_knee / left_shin, l_ankle
    <- left_ankle / left_foot, l_foot <- left_toe. Its root sits at hip
    height and its torso has no point in common with ours, so the upper body
    follows rotations: pelvis <- root, spine3 <- chest (spine1/2 share the
    bend through the rest prior), collars <- chest, neck and head <- neck,
    shoulders / elbows <- shoulders / elbows, wrists and hands <- the elbow
    (DeepMimic has no wrist joint; AMP's hand is fixed).
SMPL / AMASS
    identity (same topology and order); positions are our FK already.
"""

from __future__ import annotations

import dataclasses

from mjxmocap.body import skeleton as sk


@dataclasses.dataclass(frozen=True)
class JointMap:
    skeleton: str
    # (our joint, source joint or ((source joint, fraction), ...) blend, weight)
    positions: tuple[tuple[str, str | tuple[tuple[str, float], ...], float], ...]
    rotations: tuple[tuple[str, str], ...]
    legs: tuple[tuple[str, str, str], ...]

    def __post_init__(self):
        for ours, *_ in self.positions + self.rotations:
            if ours not in sk.JOINT_ID:
                raise ValueError(f"{self.skeleton}: {ours!r} is not one of our joints")


def _right(src: str) -> str:
    """Right-side name of a left source joint; central joints (chest, torso) stay."""
    rs = src.replace("left", "right").replace("Left", "Right").replace("LF", "RF")
    if rs == src and src.startswith("l"):
        rs = "r" + src[1:]  # CMU ASF: lfemur -> rfemur
    return rs


def _sides(pairs):
    """Expand entries written for the left side ('l_x', 'left_x', ...) to both sides."""
    out = []
    for ours, src, *rest in pairs:
        out.append((ours, src, *rest))
        if ours.startswith("l_"):
            rsrc = _right(src) if isinstance(src, str) else tuple((_right(n), f) for n, f in src)
            out.append(("r_" + ours[2:], rsrc, *rest))
    return tuple(out)


# Weight 0 marks an anchor: used to carry our proportions onto the source
# (see retarget.proportioned_positions) but not fitted nor counted in the error.
CMU_ASF = JointMap(
    skeleton="cmu_asf",
    positions=_sides([
        ("pelvis", "root", 0.0), ("spine2", "thorax", 0.0), ("head", "head", 0.5),
        ("l_hip", "lfemur", 1.0), ("l_knee", "ltibia", 1.0), ("l_ankle", "lfoot", 1.0), ("l_foot", "ltoes", 1.0),
        ("l_shoulder", "lhumerus", 1.0), ("l_elbow", "lradius", 1.0),
        # CMU splits the forearm in two bones (radius, "wrist"); our wrist is ~3/4 along.
        ("l_wrist", (("lwrist", 0.25), ("lhand", 0.75)), 1.0),
        ("l_hand", (("lfingers", 0.5), ("lfingers_end", 0.5)), 0.5),
    ]),
    rotations=_sides([
        ("pelvis", "root"), ("spine1", "upperback"), ("spine2", "thorax"), ("neck", "upperneck"), ("head", "head"),
        ("l_hip", "lfemur"), ("l_knee", "ltibia"), ("l_ankle", "lfoot"), ("l_foot", "ltoes"),
        ("l_collar", "lclavicle"), ("l_shoulder", "lhumerus"), ("l_elbow", "lradius"), ("l_wrist", "lwrist"),
        ("l_hand", "lhand"),
    ]),
    legs=(("lfemur", "ltibia", "lfoot"), ("rfemur", "rtibia", "rfoot")),
)

CMU_BVH = JointMap(
    skeleton="cmu_bvh",
    positions=_sides([
        ("pelvis", "Hips", 0.0), ("spine2", "Chest2", 0.0), ("head", "Head", 0.5),
        ("l_hip", "LeftHip", 1.0), ("l_knee", "LeftKnee", 1.0), ("l_ankle", "LeftAnkle", 1.0),
        ("l_foot", "LeftToe", 1.0), ("l_shoulder", "LeftShoulder", 1.0), ("l_elbow", "LeftElbow", 1.0),
        ("l_wrist", "LeftWrist", 1.0), ("l_hand", "LFingers_end", 0.5),
    ]),
    rotations=_sides([
        ("pelvis", "Hips"), ("spine1", "Chest"), ("spine2", "Chest2"), ("neck", "Neck"), ("head", "Head"),
        ("l_hip", "LeftHip"), ("l_knee", "LeftKnee"), ("l_ankle", "LeftAnkle"), ("l_foot", "LeftToe"),
        ("l_collar", "LeftCollar"), ("l_shoulder", "LeftShoulder"), ("l_elbow", "LeftElbow"),
        ("l_wrist", "LeftWrist"), ("l_hand", "lhand"),
    ]),
    legs=(("LeftHip", "LeftKnee", "LeftAnkle"), ("RightHip", "RightKnee", "RightAnkle")),
)

# The DeepMimic / AMP character's root sits at hip height and its torso has no
# point in common with ours: the upper body follows rotations only.
DEEPMIMIC = JointMap(
    skeleton="deepmimic_humanoid",
    positions=_sides([
        ("l_hip", "left_hip", 1.0), ("l_knee", "left_knee", 1.0), ("l_ankle", "left_ankle", 1.0),
        ("l_foot", "left_toe", 0.5),
    ]),
    rotations=_sides([
        ("pelvis", "root"), ("spine3", "chest"), ("neck", "neck"), ("head", "neck"), ("l_collar", "chest"),
        ("l_hip", "left_hip"), ("l_knee", "left_knee"), ("l_ankle", "left_ankle"), ("l_foot", "left_ankle"),
        ("l_shoulder", "left_shoulder"), ("l_elbow", "left_elbow"), ("l_wrist", "left_elbow"),
        ("l_hand", "left_elbow"),
    ]),
    legs=(("left_hip", "left_knee", "left_ankle"), ("right_hip", "right_knee", "right_ankle")),
)

AMP_HUMANOID = JointMap(
    skeleton="amp_humanoid",
    positions=_sides([
        ("l_hip", "left_thigh", 1.0), ("l_knee", "left_shin", 1.0), ("l_ankle", "left_foot", 1.0),
        ("l_foot", "left_toe", 0.5),
    ]),
    rotations=_sides([
        ("pelvis", "pelvis"), ("spine3", "torso"), ("neck", "head"), ("head", "head"), ("l_collar", "torso"),
        ("l_hip", "left_thigh"), ("l_knee", "left_shin"), ("l_ankle", "left_foot"), ("l_foot", "left_foot"),
        ("l_shoulder", "left_upper_arm"), ("l_elbow", "left_lower_arm"), ("l_wrist", "left_hand"),
        ("l_hand", "left_hand"),
    ]),
    legs=(("left_thigh", "left_shin", "left_foot"), ("right_thigh", "right_shin", "right_foot")),
)

SMPL = JointMap(
    skeleton="smpl",
    positions=tuple((n, n, 1.0) for n in sk.JOINT_NAMES),
    rotations=tuple((n, n) for n in sk.JOINT_NAMES),
    legs=(("l_hip", "l_knee", "l_ankle"), ("r_hip", "r_knee", "r_ankle")),
)

JOINT_MAPS: dict[str, JointMap] = {m.skeleton: m for m in (CMU_ASF, CMU_BVH, DEEPMIMIC, AMP_HUMANOID, SMPL)}


def joint_map_for(skeleton: str) -> JointMap:
    try:
        return JOINT_MAPS[skeleton]
    except KeyError:
        raise ValueError(f"no joint map for source skeleton {skeleton!r}; known: {sorted(JOINT_MAPS)}") from None
