"""Named read-outs of the simulated robot and door (dm_control-style accessors).

Ids are looked up once by name (see :mod:`hexdoor_env.constants`).  Positions and
poses are returned in the paper's frames (GCS/RCS) unless the name says
``world``; the conversion goes through :mod:`hexdoor_env.frames` only.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import mujoco
import numpy as np
from numpy.typing import NDArray

from hexdoor_env import constants as C
from hexdoor_env import frames

FloatArray = NDArray[np.float64]


class DataViews(NamedTuple):
    """Arrays of one ``MjData``, looked up once.

    Each ``data.qpos``-style attribute access builds a new numpy view of MjData's fixed buffers,
    which the per-step code would otherwise pay a dozen times per step.
    """

    qpos: FloatArray
    qvel: FloatArray
    ctrl: FloatArray
    sensordata: FloatArray
    site_xpos: FloatArray
    site_xmat: FloatArray
    warning_number: NDArray[np.int32]

    @classmethod
    def of(cls, data: mujoco.MjData) -> DataViews:
        """The views of ``data``."""
        return cls(
            data.qpos,
            data.qvel,
            data.ctrl,
            data.sensordata,
            data.site_xpos,
            data.site_xmat,
            data.warning.number,
        )


class HexdoorPhysics:
    """Accessors on a compiled hexdoor model and its data."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData | None = None) -> None:
        self.model = model
        self.data = data if data is not None else mujoco.MjData(model)
        m = model
        self.torso_id = m.body(C.TORSO).id
        self.tool_id = m.body(C.TOOL_BODY).id
        self.door_id = m.body(C.DOOR_BODY).id
        root = m.joint(C.ROOT_JOINT)
        self.root_qpos = int(root.qposadr[0])
        self.root_dof = int(root.dofadr[0])
        self.slide_qpos = np.array([m.joint(n).qposadr[0] for n in C.SLIDE_JOINTS])
        self.slide_dof = np.array([m.joint(n).dofadr[0] for n in C.SLIDE_JOINTS])
        self.actuator_ids = np.array([m.actuator(n).id for n in C.ACTUATORS])
        self.foot_site_ids = np.array([m.site(n).id for n in C.FOOT_SITES])
        self.foot_geom_ids = np.array([m.geom(n).id for n in C.FOOT_GEOMS])
        self.tip_site_ids = np.array([m.site(n).id for n in C.STRUT_TIP_SITES])
        self.anchor_site_ids = np.array([m.site(n).id for n in C.ANCHOR_SITES])
        self.ft_site_id = m.site(C.FT_SITE).id
        self.tool_tip_site_id = m.site(C.TOOL_TIP_SITE).id
        self.handle_axis_site_id = m.site(C.HANDLE_AXIS_SITE).id
        force = m.sensor(C.FT_FORCE_SENSOR)
        torque = m.sensor(C.FT_TORQUE_SENSOR)
        self.ft_force_adr = int(force.adr[0])
        self.ft_torque_adr = int(torque.adr[0])
        self.length_sensor_adr = np.array([m.sensor(n).adr[0] for n in C.LENGTH_SENSORS])
        # The per-step read-outs use slices where the ids are consecutive (views, not gathers).
        self.length_sensors = _as_slice(self.length_sensor_adr)
        self.actuators = _as_slice(self.actuator_ids)
        self._nq_nv = m.nq + m.nv
        self._gap_pairs = list(zip(self.tip_site_ids.tolist(), self.anchor_site_ids.tolist(), strict=True))
        self.door_qpos = int(m.joint(C.DOOR_HINGE).qposadr[0])
        self.handle_qpos = int(m.joint(C.HANDLE_HINGE).qposadr[0])
        self.bolt_qpos = int(m.joint(C.BOLT_SLIDE).qposadr[0]) if _has_joint(m, C.BOLT_SLIDE) else -1
        self.tool_geom_ids = np.array([m.geom(n).id for n in C.TOOL_GEOMS])
        # The door's moving geoms (leaf, handle, bolts: the door body's subtree) and the robot's geoms
        # whose contact forces the F/T sensor does not carry (the torso's subtree less the tool's,
        # less the feet), as masks over the geoms: :meth:`leaf_body_force` reads them.
        door_geoms = _subtree_geom_mask(m, self.door_id)
        body_geoms = _subtree_geom_mask(m, self.torso_id) & ~_subtree_geom_mask(m, self.tool_id)
        body_geoms[self.foot_geom_ids] = False
        self.door_geom_mask: NDArray[np.bool_] = door_geoms
        self.body_geom_mask: NDArray[np.bool_] = body_geoms
        self._force6 = np.zeros(6)
        # Mass and centre of mass of everything behind the sensor, in the sensor (RCS) frame,
        # as a calibration of the real tool would give them.
        self.tool_mass = float(m.body_subtreemass[self.tool_id])
        d0 = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d0)
        mujoco.mj_comPos(m, d0)
        com_world = d0.subtree_com[self.tool_id]
        site_rot = d0.site_xmat[self.ft_site_id].reshape(3, 3)
        self.tool_com_rcs = site_rot.T @ (com_world - d0.site_xpos[self.ft_site_id])

    def state_is_finite(self) -> bool:
        """Whether ``qpos`` and ``qvel`` hold no NaN or infinity."""
        v = self.views
        return np.count_nonzero(np.isfinite(v.qpos)) + np.count_nonzero(np.isfinite(v.qvel)) == self._nq_nv

    @property
    def data(self) -> mujoco.MjData:
        """The simulation state; assigning another ``MjData`` refreshes :attr:`views`."""
        return self._data

    @data.setter
    def data(self, data: mujoco.MjData) -> None:
        self._data = data
        self.views = DataViews.of(data)

    # -- robot -----------------------------------------------------------
    def chain_lengths(self) -> FloatArray:
        """Measured chain lengths l_ij (m), shape (6, 3): the resolvers."""
        return self.views.sensordata[self.length_sensors].reshape(6, 3).copy()

    def set_chain_length_targets(self, lengths: FloatArray) -> None:
        """Set the 18 servo set-points (m), shape (6, 3)."""
        self.data.ctrl[self.actuators] = np.asarray(lengths).ravel()

    def body_pose(self) -> FloatArray:
        """True body pose ``^G_R T`` (4x4, GCS) from the free joint."""
        q = self.data.qpos[self.root_qpos : self.root_qpos + 7]
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, q[3:7])
        return frames.body_pose_to_paper(q[:3], rot.reshape(3, 3))

    def body_height(self) -> float:
        """Body-centre height above the floor (m)."""
        return float(self.views.qpos[self.root_qpos + 2])

    def body_tilt(self) -> float:
        """Angle between the body's up axis and the world's (rad)."""
        _, x, y, _ = self.views.qpos[self.root_qpos + 3 : self.root_qpos + 7].tolist()
        # z-component of the body z axis: 1 - 2(x^2 + y^2) for a unit quaternion (w, x, y, z).
        up_z = 1.0 - 2.0 * (x * x + y * y)
        if up_z != up_z:  # NaN: what np.arccos gives (math.acos would raise)
            return math.nan
        return math.acos(min(max(up_z, -1.0), 1.0))

    def feet(self) -> FloatArray:
        """True foot centres S_i1 in the GCS, shape (6, 3)."""
        return frames.point_world_to_gcs(self.data.site_xpos[self.foot_site_ids])

    def feet_world(self) -> FloatArray:
        """True foot centres in the MuJoCo world, shape (6, 3)."""
        return self.views.site_xpos[self.foot_site_ids]  # a gather: already a copy

    def loop_gap(self) -> float:
        """Largest distance between the two halves of any S joint (m)."""
        # Python floats on 12 pairs of 3-vectors: it runs every step, where numpy's per-call
        # overhead would be the cost.  The max of the norms is the sqrt of the max squared norm
        # (sqrt is monotonic), and a NaN gap makes the result NaN, as np.max would.
        xpos = self.views.site_xpos.tolist()
        worst = 0.0
        for tip, anchor in self._gap_pairs:
            (x1, y1, z1), (x2, y2, z2) = xpos[tip], xpos[anchor]
            dx, dy, dz = x1 - x2, y1 - y2, z1 - z2
            gap2 = dx * dx + dy * dy + dz * dz
            if gap2 > worst or gap2 != gap2:
                worst = gap2
        return math.sqrt(worst)

    def tool_tip(self) -> FloatArray:
        """Tool end point Q in the GCS."""
        return frames.point_world_to_gcs(self.data.site_xpos[self.tool_tip_site_id])

    def ft_raw(self) -> tuple[FloatArray, FloatArray]:
        """MuJoCo's raw force and torque at the RCS-aligned sensor site."""
        s = self.views.sensordata
        return (
            s[self.ft_force_adr : self.ft_force_adr + 3].copy(),
            s[self.ft_torque_adr : self.ft_torque_adr + 3].copy(),
        )

    def tool_contact_force_world(self) -> FloatArray:
        """Sum of contact forces on the tool geoms, world frame (ground truth)."""
        m, d = self.model, self.data
        total = np.zeros(3)
        buf = np.zeros(6)
        tool = set(self.tool_geom_ids.tolist())
        for i in range(d.ncon):
            con = d.contact[i]
            g1, g2 = int(con.geom1), int(con.geom2)
            if g1 not in tool and g2 not in tool:
                continue
            mujoco.mj_contactForce(m, d, i, buf)
            frame = con.frame.reshape(3, 3)
            f_world = frame.T @ buf[:3]  # force on geom2 from geom1 ... sign fixed below
            total += f_world if g2 in tool else -f_world
        return total

    def leaf_body_force(self) -> float:
        """Largest contact normal force (N) between the door and one robot geom the F/T sensor misses.

        The door is the door body's geoms (leaf, handle, bolts); the robot's geoms are those of
        the torso's subtree except the tool's (behind the sensor: the sensor carries their
        forces) and the feet: the deck, cabinet, skirt, leg struts and U joints.  Per robot geom
        the normal forces of its contacts with the door are summed; the largest sum is returned,
        0.0 without such a contact.  A push door's leaf meets only the deck, cabinet, tool and
        feet; a pull door's also the legs, skirt and sensor housing (``scene.PULL_LEAF_BIT``).
        Read after ``mj_step`` (or ``mj_forward``): the forces of the contacts it computed.
        """
        d = self.data
        n = d.ncon
        if n == 0:
            return 0.0
        pairs = d.contact.geom[:n]
        g1, g2 = pairs[:, 0], pairs[:, 1]
        door, body = self.door_geom_mask, self.body_geom_mask
        hits = np.flatnonzero((door[g1] & body[g2]) | (body[g1] & door[g2]))
        if hits.size == 0:
            return 0.0
        m, buf = self.model, self._force6
        per_geom: dict[int, float] = {}
        for i, a, b in zip(hits.tolist(), g1[hits].tolist(), g2[hits].tolist(), strict=True):
            mujoco.mj_contactForce(m, d, i, buf)
            geom = b if body[b] else a
            per_geom[geom] = per_geom.get(geom, 0.0) + float(buf[0])
        return max(per_geom.values())

    # -- door --------------------------------------------------------------
    def door_angle(self) -> float:
        """Door opening angle (rad), 0 closed, positive open (away from the robot; toward it if pulled)."""
        return float(self.views.qpos[self.door_qpos])

    def handle_angle(self) -> float:
        """Handle turn (rad), 0 at rest, positive turned down."""
        return float(self.views.qpos[self.handle_qpos])

    def bolt_retraction(self) -> float:
        """Latch bolt retraction (m), 0 fully out; 0 if the door has no latch."""
        return float(self.views.qpos[self.bolt_qpos]) if self.bolt_qpos >= 0 else 0.0

    def handle_axis(self) -> FloatArray:
        """Point on the handle axis at the lever's mid-plane, GCS (ground truth)."""
        return frames.point_world_to_gcs(self.data.site_xpos[self.handle_axis_site_id])


def _as_slice(ids: NDArray[np.int64]) -> slice | NDArray[np.int64]:
    """``ids`` as an equivalent slice if they are consecutive and ascending, else unchanged."""
    if len(ids) and np.array_equal(ids, np.arange(ids[0], ids[0] + len(ids))):
        return slice(int(ids[0]), int(ids[0]) + len(ids))
    return ids


def _subtree_geom_mask(model: mujoco.MjModel, root: int) -> NDArray[np.bool_]:
    """Which geoms belong to body ``root`` or one of its descendants."""
    inside = np.zeros(model.nbody, dtype=bool)
    inside[root] = True
    for b in range(root + 1, model.nbody):  # MuJoCo numbers a body after its parent
        inside[b] = inside[model.body_parentid[b]]
    return inside[model.geom_bodyid]


def _has_joint(model: mujoco.MjModel, name: str) -> bool:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) >= 0
