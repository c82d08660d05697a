"""Published body-segment data the humanoid builder scales to a height and mass.

Sources (see ``docs/presets.md``):

* Segment lengths, mass fractions, centre-of-mass positions and radii of
  gyration: P. de Leva, "Adjustments to Zatsiorsky-Seluyanov's segment
  inertia parameters", J. Biomechanics 29(9):1223-1230, 1996, Table 4
  (male values; reference stature 1.741 m, mass 73.0 kg).
* Ankle height: D. A. Winter, "Biomechanics and Motor Control of Human
  Movement", 4th ed., Wiley 2009, Fig. 4.1 (0.039 of stature).
* Normal ranges of motion: American Academy of Orthopaedic Surgeons,
  "Joint Motion: Method of Measuring and Recording", 1965 (as tabulated by
  Greene and Heckman, 1994).
* Peak joint torques: rounded adult-male isometric values from
  K. S. Anderson et al. 2007, J. Biomechanics 40:3105 (hip, knee, ankle) and
  H. Harbo et al. 2012, Eur. J. Appl. Physiol. 112:267 (shoulder, elbow,
  wrist); trunk and neck from Kumar 2001 and Vasavada et al. 2001.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

REFERENCE_HEIGHT_M = 1.741
REFERENCE_MASS_KG = 73.0
ANKLE_HEIGHT_FRACTION = 0.039


@dataclass(frozen=True)
class Segment:
    """de Leva (1996) parameters of one body segment (male).

    Attributes:
        length_m: Segment length at the reference stature, m.
        mass_fraction: Fraction of total body mass.
        com_fraction: Centre of mass from the proximal end, fraction of length.
        r_sagittal: Radius of gyration about the antero-posterior axis, fraction of length.
        r_transverse: Radius of gyration about the medio-lateral axis, fraction of length.
        r_longitudinal: Radius of gyration about the long axis, fraction of length.
    """

    length_m: float
    mass_fraction: float
    com_fraction: float
    r_sagittal: float
    r_transverse: float
    r_longitudinal: float


# Proximal end: for the trunk and head the superior end, for limbs the one nearer the trunk.
DE_LEVA_MALE: dict[str, Segment] = {
    "head": Segment(0.2429, 0.0694, 0.5002, 0.303, 0.315, 0.261),  # vertex - C7
    "upper_trunk": Segment(0.1707, 0.1596, 0.5066, 0.505, 0.320, 0.465),  # C7 - xiphoid
    "middle_trunk": Segment(0.2155, 0.1633, 0.4502, 0.482, 0.383, 0.468),  # xiphoid - omphalion
    "lower_trunk": Segment(0.1457, 0.1117, 0.6115, 0.615, 0.551, 0.587),  # omphalion - mid-hip
    "upper_arm": Segment(0.2817, 0.0271, 0.5772, 0.285, 0.269, 0.158),
    "forearm": Segment(0.2689, 0.0162, 0.4574, 0.276, 0.265, 0.121),
    "hand": Segment(0.0862, 0.0061, 0.7900, 0.628, 0.513, 0.401),
    "thigh": Segment(0.4222, 0.1416, 0.4095, 0.329, 0.329, 0.149),
    "shank": Segment(0.4340, 0.0433, 0.4459, 0.255, 0.249, 0.103),
    "foot": Segment(0.2581, 0.0137, 0.4415, 0.257, 0.245, 0.124),  # heel - toe tip
}

# Normal ranges of motion (AAOS), degrees, as (low, high) per rotation-vector
# component in the rest frame of a left-side or midline joint of the T-pose
# builder (Y up, facing +Z, left = +X). Right-side joints mirror these.
ROM_DEG: dict[str, dict[str, tuple[float, float]]] = {
    # thoracolumbar spine totals: flexion 80 (+X), extension 25, lateral bend 35, rotation 45
    "spine_total": {"rotX": (-25.0, 80.0), "rotY": (-45.0, 45.0), "rotZ": (-35.0, 35.0)},
    # cervical totals: flexion 45, extension 45, lateral bend 45, rotation 60
    "neck_total": {"rotX": (-45.0, 45.0), "rotY": (-60.0, 60.0), "rotZ": (-45.0, 45.0)},
    # sternoclavicular: axial rotation, protraction/retraction, elevation/depression
    "clavicle": {"rotX": (-15.0, 30.0), "rotY": (-25.0, 25.0), "rotZ": (-10.0, 30.0)},
    # glenohumeral from the T-pose: axial rotation (internal +), horizontal
    # flexion 130 (-Y) / extension 45, elevation 90 above (+Z) / 100 down
    "shoulder": {"rotX": (-90.0, 70.0), "rotY": (-130.0, 45.0), "rotZ": (-100.0, 90.0)},
    "elbow": {"angle": (0.0, 150.0)},
    # wrist (forearm pronation/supination folded in): rotX 80/80,
    # radial (-Y) 20 / ulnar 30, flexion (-Z) 80 / extension 70
    "wrist": {"rotX": (-80.0, 80.0), "rotY": (-20.0, 30.0), "rotZ": (-80.0, 70.0)},
    # hip: flexion 120 (-X) / extension 30, rotation 45/45, abduction 45 (+Z) / adduction 30
    "hip": {"rotX": (-120.0, 30.0), "rotY": (-45.0, 45.0), "rotZ": (-30.0, 45.0)},
    "knee": {"angle": (0.0, 135.0)},
    # ankle and subtalar: plantarflexion 50 (+X) / dorsiflexion 20,
    # abduction/adduction 25, inversion 35 (+Z) / eversion 15
    "ankle": {"rotX": (-20.0, 50.0), "rotY": (-25.0, 25.0), "rotZ": (-15.0, 35.0)},
    # first metatarsophalangeal: flexion 40 (+), extension 70
    "toe": {"angle": (-70.0, 40.0)},
}

# Peak joint torque, N m, for a 75 kg, 1.75 m adult male (rounded).
MAX_TORQUE_NM: dict[str, float] = {
    "root": 0.0,
    "spine": 300.0,
    "neck": 60.0,
    "head": 30.0,
    "clavicle": 100.0,
    "shoulder": 100.0,
    "elbow": 80.0,
    "wrist": 20.0,
    "hip": 250.0,
    "knee": 250.0,
    "ankle": 200.0,
    "toe": 30.0,
}
TORQUE_REFERENCE_MASS_KG = 75.0
TORQUE_REFERENCE_HEIGHT_M = 1.75


def segment_inertia_kgm2(
    segment: Segment, mass_kg: float, length_m: float, long_axis: int, ap_axis: int
) -> np.ndarray:
    """Diagonal inertia tensor of a segment about its centre of mass.

    ``I = m (r L)^2`` about each principal axis, with the radii of gyration
    of de Leva (1996) as fractions of the segment length ``L``.

    Args:
        segment: The segment's table row.
        mass_kg: Segment mass, kg.
        length_m: Segment length, m.
        long_axis: Index (0, 1, 2 = X, Y, Z) of the segment's long axis in its frame.
        ap_axis: Index of its antero-posterior axis.

    Returns:
        3x3 diagonal inertia tensor, kg m^2.
    """
    ml_axis = 3 - long_axis - ap_axis
    moments = np.zeros(3)
    moments[long_axis] = mass_kg * (segment.r_longitudinal * length_m) ** 2
    moments[ap_axis] = mass_kg * (segment.r_sagittal * length_m) ** 2
    moments[ml_axis] = mass_kg * (segment.r_transverse * length_m) ** 2
    return np.diag(moments)


def combine_bodies(
    masses_kg: np.ndarray, coms_m: np.ndarray, inertias_kgm2: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray]:
    """Lump rigid bodies expressed in one frame into one body.

    Uses the parallel-axis theorem ``I = sum_i I_i + m_i (|d_i|^2 E - d_i d_i^T)``
    with ``d_i`` the offset of body ``i``'s centre of mass from the combined one.

    Args:
        masses_kg: (n,) masses.
        coms_m: (n, 3) centres of mass.
        inertias_kgm2: (n, 3, 3) inertias about each body's own centre of mass.

    Returns:
        Total mass, combined centre of mass, inertia about it.
    """
    masses_kg = np.asarray(masses_kg, dtype=float)
    total = float(masses_kg.sum())
    com = (masses_kg[:, None] * coms_m).sum(axis=0) / total
    d = coms_m - com
    shift = masses_kg[:, None, None] * (
        np.einsum("ni,ni->n", d, d)[:, None, None] * np.eye(3) - np.einsum("ni,nj->nij", d, d)
    )
    return total, com, (inertias_kgm2 + shift).sum(axis=0)
