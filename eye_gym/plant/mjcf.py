"""The eye plant as a MuJoCo model: an independent check of the cable geometry and dynamics.

:func:`mjcf` writes an MJCF document from :class:`~eye_gym.params.PlantParams` (plain text; this
module imports without MuJoCo). :class:`MujocoEye` compiles it with the optional ``mujoco``
package (``pip install eye_gym[mujoco]``) and runs it as :class:`~eye_gym.plant.EyePlant` does.

The model (world frame = head frame, body frame = eye frame):

* body ``eye`` on a ball joint at the origin, its centre of mass there, principal moments
  ``inertia`` along the body axes (the eye frame's), joint damping ``damping`` (per degree of
  freedom; MuJoCo's ball-joint velocity is the angular velocity in the body frame, as our omega);
* a sphere geom ``globe`` of radius ``eye_radius`` (no contacts, no mass: the explicit inertial
  sets the body's inertia);
* per cable, a site at the insertion E (on the eye) and one at the routing point H (world), and
  a spatial tendon E -> H, wrapping on ``globe`` for ``cable_path="wrapped"``. MuJoCo's sphere
  wrap takes the shortest path that does not enter the sphere (without a sidesite it wraps only
  where the straight segment enters the sphere and picks the shorter of the two great-circle
  wraps), the path of :func:`eye_gym.plant.kernels.wrapped_geometry`; a sidesite would force a
  wrap even where the straight segment clears the sphere, so none is set;
* the cable's elasticity as the tendon's spring with a dead band: stiffness ``k / l0`` (N/m) and
  ``springlength = (0, l0 - d - r u)``, so the tension is ``k max(0, L - (l0 - d - r u)) / l0 =
  k max(0, L + d + r u - l0) / l0`` (L the tendon length E -> H), zero when slack. The motor
  angle enters as the upper spring length, which :meth:`MujocoEye.set_command` updates before
  each step (the command is held over the step, as in our integrators);
* no gravity, no contacts, RK4 at ``dt``. The dead zone (static friction) has no counterpart:
  compare with ``deadzone=False``.
"""

from __future__ import annotations

import numpy as np

from eye_gym.params import CABLES, DEFAULT_PARAMS, PlantParams


def _fmt(v) -> str:
    """Numbers as MJCF text, exactly (repr of a float64 round-trips)."""
    return " ".join(repr(float(x)) for x in np.atleast_1d(v))


def mjcf(params: PlantParams | None = None) -> str:
    """The MJCF document (str) of the eye with ``params`` (default: the reference simulator's).

    The spring lengths hold the motor angle 0 (``l0 - d``); :class:`MujocoEye` sets them per
    command. Anisotropic damping is set per degree of freedom after compiling (MJCF gives a
    ball joint one damping value; the document carries the first).
    """
    p = DEFAULT_PARAMS if params is None else params
    if not isinstance(p, PlantParams):
        raise TypeError(f"params must be a PlantParams, got {type(p).__name__}")
    l0 = p.rest_length
    free0 = l0 - p.extra_length
    a = p.eye_radius
    mass = 2.5 * float(np.mean(p.inertia)) / a**2  # a solid sphere of that inertia (no effect)
    wrap = p.cable_path == "wrapped"
    heads = "\n".join(f'    <site name="H_{c}" pos="{_fmt(p.head_points[m])}" size="0.002"/>'
                      for m, c in enumerate(CABLES))
    eyes = "\n".join(f'      <site name="E_{c}" pos="{_fmt(p.eye_points[m])}" size="0.002"/>'
                     for m, c in enumerate(CABLES))
    tendons = []
    for m, c in enumerate(CABLES):
        geom = '\n      <geom geom="globe"/>' if wrap else ""
        tendons.append(
            f'    <spatial name="{c}" stiffness="{_fmt(p.cable_k / l0[m])}" '
            f'springlength="0 {_fmt(free0[m])}" width="0.001">\n'
            f'      <site site="E_{c}"/>{geom}\n      <site site="H_{c}"/>\n    </spatial>')
    tendon_xml = "\n".join(tendons)
    return f"""<mujoco model="bioeye_{p.cable_path}">
  <!-- eye_gym.plant.mjcf from PlantParams digest {p.digest()} (cable_path {p.cable_path}) -->
  <compiler angle="radian"/>
  <option timestep="{_fmt(p.dt)}" integrator="RK4" gravity="0 0 0">
    <flag contact="disable"/>
  </option>
  <worldbody>
{heads}
    <body name="eye" pos="0 0 0">
      <joint name="globe" type="ball" damping="{_fmt(p.damping[0])}"/>
      <inertial pos="0 0 0" mass="{_fmt(mass)}" diaginertia="{_fmt(p.inertia)}"/>
      <geom name="globe" type="sphere" size="{_fmt(a)}" contype="0" conaffinity="0" mass="0"/>
{eyes}
    </body>
  </worldbody>
  <tendon>
{tendon_xml}
  </tendon>
</mujoco>
"""


class MujocoEye:
    """The MuJoCo model of :func:`mjcf`, compiled, with our plant's interface conventions.

    State: ``qpos`` is the quaternion (w, x, y, z) eye -> head, ``qvel`` the angular velocity
    (rad/s, eye frame): the plant state's first 7 entries.

    Args:
        params: plant parameters (default: the reference simulator's).

    Raises:
        ImportError: without the optional ``mujoco`` package.
    """

    def __init__(self, params: PlantParams | None = None) -> None:
        from eye_gym._mujoco import import_mujoco  # MUJOCO_GL chosen before the first import

        mujoco = import_mujoco()

        self.mujoco = mujoco
        self.params = DEFAULT_PARAMS if params is None else params
        self.xml = mjcf(self.params)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.model.dof_damping[:] = self.params.damping
        self.data = mujoco.MjData(self.model)
        p = self.params
        self._free0 = p.rest_length - p.extra_length  # the spring's upper length at u = 0
        self._r = p.spindle_radius
        m = self.model
        self._rows = [np.asarray(m.ten_J_colind[m.ten_J_rowadr[i]:m.ten_J_rowadr[i]
                                                + m.ten_J_rownnz[i]]) for i in range(6)]

    def set_command(self, u) -> None:
        """Motor angles (6,) rad: the springs' upper lengths ``l0 - d - r u``."""
        self.model.tendon_lengthspring[:, 1] = self._free0 - self._r * np.asarray(u, float)

    def set_state(self, quat, omega=(0.0, 0.0, 0.0)) -> None:
        """Orientation (w, x, y, z) and angular velocity (rad/s, eye frame)."""
        self.data.qpos[:] = quat
        self.data.qvel[:] = omega

    def geometry(self, quat) -> tuple[np.ndarray, np.ndarray]:
        """(tendon lengths (6,) m, moment arms (3, 6) m) at ``quat``: ``ten_length`` and minus
        the tendon Jacobian (d length / d omega, omega in the eye frame), i.e. the torque per
        unit tension in the eye frame, as :meth:`eye_gym.plant.EyePlant.moment_arms`."""
        mj, m, d = self.mujoco, self.model, self.data
        d.qpos[:] = quat
        mj.mj_kinematics(m, d)
        mj.mj_comPos(m, d)
        mj.mj_tendon(m, d)
        J = np.zeros((6, m.nv))
        for i in range(6):
            a = m.ten_J_rowadr[i]
            J[i, self._rows[i]] = d.ten_J[a:a + m.ten_J_rownnz[i]]
        return d.ten_length.copy(), -J.T

    def rollout(self, commands, quat=(1.0, 0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0)):
        """``mj_step`` over ``commands`` (T, 6) rad, one row per step (held over the step);
        returns (quat (T, 4) with w >= 0, omega (T, 3)) after each row."""
        U = np.asarray(commands, float)
        self.set_state(quat, omega)
        q = np.empty((len(U), 4))
        w = np.empty((len(U), 3))
        step = self.mujoco.mj_step
        m, d = self.model, self.data
        for t, u in enumerate(U):
            self.set_command(u)
            step(m, d)
            q[t] = d.qpos if d.qpos[0] >= 0 else -d.qpos
            w[t] = d.qvel
        return q, w
