"""Every dimension of the hexapod in one dataclass.

The paper gives none of these numbers except a robot width of about 1 m; each
value below is an assumption, documented with its reason in
``hexdoor_env/assets/README.md``.  The same :class:`RobotGeometry` instance feeds
the MJCF generator (:mod:`hexdoor_env.scene`) and the paper's kinematics
(:mod:`hexdoor_env.kinematics`), so the two cannot drift apart.

Conventions
-----------
* Primitive layout values (azimuths, heights, tool offsets) are given in the
  MuJoCo body frame (x forward, y left, z up) because that is how a person
  reads a drawing of the robot.  Everything the paper's equations use is
  exposed in the paper's frames (RCS / LCS) through the derived properties,
  converted with :mod:`hexdoor_env.frames`.
* Legs are numbered 1..6 clockwise seen from above, starting front right:
  1 front-right, 2 middle-right, 3 rear-right, 4 rear-left, 5 middle-left,
  6 front-left.  Tripods are {1, 3, 5} and {2, 4, 6}.
* Each leg's frame LCS (paper Sec. 3.1) sits at the UP chain's U joint.  Its
  ``X`` axis points along the UP chain when both U angles are zero, which is
  chosen to be the ``home`` stance, so that the MJCF reference configuration
  (all hinge angles zero) is the home keyframe.  ``Y`` is the first U axis (in
  the leg's radial-vertical plane, pointing up and outward), ``Z = X x Y`` the
  second U axis (horizontal, tangential).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from hexdoor_env import frames

FloatArray = NDArray[np.float64]

NUM_LEGS = 6
TRIPODS: tuple[tuple[int, ...], tuple[int, ...]] = ((1, 3, 5), (2, 4, 6))


@dataclass(frozen=True)
class RobotGeometry:
    """Dimensions (SI units) of the six-parallel-legged robot and its tool."""

    # --- body -------------------------------------------------------------
    body_radius: float = 0.26  # m, hexagonal deck approximated by a cylinder
    body_thickness: float = 0.12  # m
    body_mass: float = 45.0  # kg, deck + frame
    cabinet_size: tuple[float, float, float] = (0.34, 0.30, 0.20)  # m, on top
    cabinet_mass: float = 25.0  # kg, battery + computer + drivers
    # --- leg layout (body frame) ------------------------------------------
    leg_azimuth_deg: tuple[float, ...] = (-30.0, -90.0, -150.0, 150.0, 90.0, 30.0)
    mount_radius: float = 0.24  # m, horizontal distance of U_i1 from the centre
    mount_height: float = -0.04  # m, height of U_i1 relative to the body centre
    # --- home stance --------------------------------------------------------
    home_body_height: float = 0.55  # m, body centre above the floor
    home_foot_radius: float = 0.42  # m, horizontal distance of S_i1 from the centre
    foot_radius: float = 0.03  # m, sphere radius; S_i1 is the sphere centre
    # --- one leg (paper Fig. 3; identical for all legs) --------------------
    s: float = 0.20  # m, |O_iA S_i1|
    d_u: float = 0.08  # m, half of |U_i2 U_i3|
    d_s: float = 0.05  # m, half of |S_i2 S_i3|
    h_u: float = 0.10  # m, distance of O_iL from line U_i2 U_i3
    h_s: float = 0.05  # m, distance of O_iA from line S_i2 S_i3
    # Stroke limits: wide enough for the body to crouch ~15 cm (turning a low handle) and
    # still lift a foot.
    stroke_up: tuple[float, float] = (0.30, 0.66)  # m, limits of l_i1
    stroke_ups: tuple[float, float] = (0.12, 0.48)  # m, limits of l_i2, l_i3
    u_joint_limit: float = 0.6  # rad, |theta_i1|, |theta_i2| of U_i1
    ups_u_joint_limit: float = 0.8  # rad, both angles of U_i2 and U_i3
    up_cylinder_mass: float = 1.6  # kg
    up_rod_mass: float = 1.0  # kg, includes the foot
    ups_cylinder_mass: float = 0.6  # kg
    ups_rod_mass: float = 0.4  # kg
    # --- tool (inverted L, 0-DOF) behind the F/T sensor ---------------------
    sensor_mount: tuple[float, float, float] = (0.26, 0.0, 0.06)  # m, body frame
    tool_post_height: float = 0.45  # m, vertical post from the sensor up
    tool_reach: float = 0.50  # m, horizontal rod length along the sagittal axis
    tool_drop: float = 0.10  # m, vertical rod length hanging down from its end
    tool_rod_radius: float = 0.01  # m
    tool_mass: float = 1.2  # kg
    sensor_mass: float = 0.35  # kg, ATI Mini58 with adapter plates

    def __post_init__(self) -> None:
        positive = {
            "body_radius": self.body_radius,
            "body_thickness": self.body_thickness,
            "body_mass": self.body_mass,
            "mount_radius": self.mount_radius,
            "home_body_height": self.home_body_height,
            "home_foot_radius": self.home_foot_radius,
            "foot_radius": self.foot_radius,
            "s": self.s,
            "d_u": self.d_u,
            "d_s": self.d_s,
            "h_u": self.h_u,
            "h_s": self.h_s,
            "tool_post_height": self.tool_post_height,
            "tool_reach": self.tool_reach,
            "tool_drop": self.tool_drop,
            "tool_rod_radius": self.tool_rod_radius,
            "tool_mass": self.tool_mass,
        }
        for name, value in positive.items():
            if not np.isfinite(value) or value <= 0.0:
                raise ValueError(f"RobotGeometry.{name}={value!r} must be > 0 (m or kg)")
        if len(self.leg_azimuth_deg) != NUM_LEGS:
            raise ValueError(
                f"RobotGeometry.leg_azimuth_deg has {len(self.leg_azimuth_deg)} entries, needs 6"
            )
        for name, (lo, hi) in (("stroke_up", self.stroke_up), ("stroke_ups", self.stroke_ups)):
            if not 0.0 < lo < hi:
                raise ValueError(f"RobotGeometry.{name}={(lo, hi)!r} must satisfy 0 < min < max")
        home = self.home_lengths
        for name, (lo, hi), values in (
            ("stroke_up", self.stroke_up, home[:, 0]),
            ("stroke_ups", self.stroke_ups, home[:, 1:]),
        ):
            if np.any(values <= lo) or np.any(values >= hi):
                raise ValueError(
                    f"home chain lengths {np.round(values.ravel(), 4).tolist()} m fall outside "
                    f"RobotGeometry.{name}={(lo, hi)!r}"
                )

    # ------------------------------------------------------------------
    # Derived quantities in the MuJoCo body frame (used by the scene builder)
    # ------------------------------------------------------------------
    @cached_property
    def azimuths(self) -> FloatArray:
        """Leg azimuths (rad), counter-clockwise from forward, shape (6,)."""
        return np.deg2rad(np.asarray(self.leg_azimuth_deg, dtype=np.float64))

    @cached_property
    def mounts_body(self) -> FloatArray:
        """U_i1 positions in the body frame, shape (6, 3)."""
        a = self.azimuths
        r = self.mount_radius
        return np.stack([r * np.cos(a), r * np.sin(a), np.full(NUM_LEGS, self.mount_height)], axis=1)

    @cached_property
    def home_feet_body(self) -> FloatArray:
        """Home foot centres S_i1 in the body frame, shape (6, 3)."""
        a = self.azimuths
        r = self.home_foot_radius
        z = self.foot_radius - self.home_body_height
        return np.stack([r * np.cos(a), r * np.sin(a), np.full(NUM_LEGS, z)], axis=1)

    @cached_property
    def leg_rotations_body(self) -> FloatArray:
        """LCS axes (as columns) in the body frame, shape (6, 3, 3)."""
        out = np.empty((NUM_LEGS, 3, 3))
        up = np.array([0.0, 0.0, 1.0])
        for i in range(NUM_LEGS):
            x = self.home_feet_body[i] - self.mounts_body[i]
            x /= np.linalg.norm(x)
            y = up - (up @ x) * x
            y /= np.linalg.norm(y)
            z = np.cross(x, y)
            out[i] = np.stack([x, y, z], axis=1)
        return out

    # ------------------------------------------------------------------
    # Derived quantities in the paper's frames (used by the kinematics)
    # ------------------------------------------------------------------
    @cached_property
    def leg_transforms(self) -> FloatArray:
        """The paper's ``^R_iL T`` for the six legs (RCS), shape (6, 4, 4)."""
        out = np.empty((NUM_LEGS, 4, 4))
        for i in range(NUM_LEGS):
            rot = frames.RCS_IN_BODY.T @ self.leg_rotations_body[i]
            out[i] = frames.homogeneous(rot, frames.vec_body_to_rcs(self.mounts_body[i]))
        return out

    @cached_property
    def u_points(self) -> FloatArray:
        """Columns ``[U_i1 U_i2 U_i3]`` in the LCS (paper Eq. 2), shape (3, 3)."""
        return np.array([[0.0, 0.0, 0.0], [0.0, self.h_u, self.h_u], [0.0, self.d_u, -self.d_u]])

    @cached_property
    def s_points(self) -> FloatArray:
        """Columns ``[S_i1 S_i2 S_i3]`` in the ACS (paper Eq. 2), shape (3, 3)."""
        return np.array([[self.s, 0.0, 0.0], [0.0, self.h_s, self.h_s], [0.0, self.d_s, -self.d_s]])

    @cached_property
    def home_feet_rcs(self) -> FloatArray:
        """Home foot centres in the RCS, shape (6, 3)."""
        return frames.vec_body_to_rcs(self.home_feet_body)

    @cached_property
    def home_lengths(self) -> FloatArray:
        """Chain lengths l_ij of the home stance (all U angles zero), shape (6, 3)."""
        l1 = np.linalg.norm(self.home_feet_body - self.mounts_body, axis=1)
        p = l1 - self.s
        l_ups = np.sqrt(p**2 + (self.h_s - self.h_u) ** 2 + (self.d_s - self.d_u) ** 2)
        return np.stack([l1, l_ups, l_ups], axis=1)

    @cached_property
    def stroke_min(self) -> FloatArray:
        """Lower stroke limit of each chain, shape (6, 3)."""
        return np.tile([self.stroke_up[0], self.stroke_ups[0], self.stroke_ups[0]], (NUM_LEGS, 1))

    @cached_property
    def stroke_max(self) -> FloatArray:
        """Upper stroke limit of each chain, shape (6, 3)."""
        return np.tile([self.stroke_up[1], self.stroke_ups[1], self.stroke_ups[1]], (NUM_LEGS, 1))

    @property
    def robot_width(self) -> float:
        """Lateral extent of the home stance including the feet (m): the paper's w_R."""
        y = self.home_feet_body[:, 1]
        return float(y.max() - y.min() + 2.0 * self.foot_radius)

    @property
    def robot_length(self) -> float:
        """Longitudinal extent of the home stance including the feet (m): the paper's l_R."""
        x = self.home_feet_body[:, 0]
        return float(x.max() - x.min() + 2.0 * self.foot_radius)

    @property
    def tool_tip_body(self) -> FloatArray:
        """Tool end point Q (bottom of the vertical rod) in the body frame."""
        sx, sy, sz = self.sensor_mount
        return np.array([sx + self.tool_reach, sy, sz + self.tool_post_height - self.tool_drop])

    @property
    def tool_tip_rcs(self) -> FloatArray:
        """Tool end point Q in the RCS (the paper's ``^R Q``)."""
        return frames.vec_body_to_rcs(self.tool_tip_body)

    @property
    def tool_rod_height_range(self) -> tuple[float, float]:
        """Heights above the floor (m) spanned by the vertical rod at the home stance."""
        top = self.home_body_height + self.sensor_mount[2] + self.tool_post_height
        return (top - self.tool_drop, top)

    @property
    def total_mass(self) -> float:
        """Mass of the whole robot (kg)."""
        leg = self.up_cylinder_mass + self.up_rod_mass + 2 * (self.ups_cylinder_mass + self.ups_rod_mass)
        return self.body_mass + self.cabinet_mass + NUM_LEGS * leg + self.tool_mass + self.sensor_mass


DEFAULT_GEOMETRY = RobotGeometry()
