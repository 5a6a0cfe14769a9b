"""A cable simulated by MuJoCo 4.2, as a plant for the dlo planner.

MuJoCo 4 has no ``<composite>`` cable any more; the cable here is a 1D ``flexcomp``
discrete elastic rod (``<elasticity>`` bending and torsion, ``<edge equality>`` for
stretch) integrated by ``integrator="discrete"``: a 200 mm cable of 21 vertices, its
first edge clamped to a fixed mount by ``<pin id="0 1"/>``, the other end held by a
mocap body, the gripper, through two ``connect`` equalities on the last two vertices,
so that the gripper's position moves the end and its yaw turns the end edge (the
cable may roll freely in the gripper). Gravity is on and the task is 3D.

Units are the planner's: millimetres and radians. The gripper configuration is
``r = (x, y, z, yaw)``; the observation is the 20 vertices after the clamped one,
``(20, 3)`` in mm (the first of them is the pinned vertex 1, which never moves).

One sample (``apply(dr)``) interpolates the mocap pose from the old to the new
configuration over ``move_steps`` steps, then lets the cable settle for
``settle_steps`` steps. ``delay`` makes ``observe`` return the cable as it was
``delay`` samples ago (a slow tracker), for the "under-settled" variant.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from delayed import DelayedView

#: The mount is at (0, 0, MOUNT_Z_MM) and the cable starts along +x from it.
MOUNT_Z_MM = 100.0


def _cable_xml(vertices: int, length: float, timestep: float) -> str:
    """The MJCF of the cable scene: mount, flexcomp rod, mocap gripper, two connects."""
    spacing = length / (vertices - 1)
    z = MOUNT_Z_MM / 1000.0
    return f"""
<mujoco model="dlo_cable">
  <compiler autolimits="true"/>
  <option gravity="0 0 -9.81" timestep="{timestep}" integrator="discrete"
          solver="Newton" tolerance="1e-8"/>
  <worldbody>
    <body name="mount" pos="0 0 {z}">
      <flexcomp name="cable" type="grid" dim="1" count="{vertices} 1 1"
                pos="{length / 2} 0 0" spacing="{spacing} 1 1" radius="0.002" mass="0.02">
        <pin id="0 1"/>
        <edge equality="true" solref="0.003 1" solimp="0.99 0.999 0.001"/>
        <elasticity young="5e7" shear="2e7" damping="0.002" section="circle"/>
        <contact condim="1" selfcollide="none" contype="0" conaffinity="0"/>
      </flexcomp>
    </body>
    <body name="grip" mocap="true" pos="{length} 0 {z}"/>
  </worldbody>
  <equality>
    <connect body1="grip" body2="cable_{vertices - 1}" anchor="0 0 0" solref="0.002 1"/>
    <connect body1="grip" body2="cable_{vertices - 2}" anchor="{-spacing} 0 0" solref="0.002 1"/>
  </equality>
</mujoco>"""


class MujocoCable:
    """A MuJoCo flexcomp cable with one end clamped and the other in a 4-DOF gripper.

    Parameters
    ----------
    settle_steps:
        Integrator steps after each sample's move (60 steps of 2 ms by default).
    move_steps:
        Steps over which one sample's gripper increment is interpolated.
    delay:
        Observation delay in samples: ``observe`` returns the cable as it was this
        many samples ago (0: the current cable).
    start:
        The gripper configuration ``(x, y, z, yaw)`` (mm, rad) the plant is driven to
        and settled at when made; ``START`` by default, a little slack.
    vertices, length, timestep:
        The rod's vertex count, its length in metres and the integrator's step in s.
    teach_speed:
        The gripper's speed in mm per step (and ``teach_speed / 50`` rad per step)
        when ``teach`` drives it.
    teach_settle_steps:
        Steps ``teach`` (and the start) waits for the cable to come to rest.

    The plant is deterministic (MuJoCo's integrator is), so it takes no seed; a noisy
    tracker is the harness's.
    """

    #: The default start configuration: 20 mm short of the straight cable's end.
    START = (180.0, 0.0, MOUNT_Z_MM, 0.0)

    def __init__(
        self,
        settle_steps: int = 60,
        move_steps: int = 10,
        delay: int = 0,
        start: tuple[float, float, float, float] | None = None,
        vertices: int = 21,
        length: float = 0.2,
        timestep: float = 0.002,
        teach_speed: float = 0.1,
        teach_settle_steps: int = 1500,
    ) -> None:
        if settle_steps < 0 or move_steps < 1 or delay < 0:
            raise ValueError("settle_steps >= 0, move_steps >= 1 and delay >= 0 are required")
        self.settle_steps = settle_steps
        self.move_steps = move_steps
        self.delay = delay
        self._view = DelayedView(delay)
        self.teach_speed = teach_speed
        self.teach_settle_steps = teach_settle_steps
        self.model = mujoco.MjModel.from_xml_string(_cable_xml(vertices, length, timestep))
        self.data = mujoco.MjData(self.model)
        #: The gripper configuration the plant was last commanded to (mm, rad).
        self.r = np.array([1000.0 * length, 0.0, MOUNT_Z_MM, 0.0])
        #: Samples executed by ``apply`` (teaching excluded).
        self.samples = 0
        #: Integrator steps taken, teaching and the start included.
        self.sim_steps = 0
        #: Wall time spent inside ``apply`` and ``observe``, in seconds.
        self.seconds = 0.0
        #: Wall time spent making the plant and teaching, in seconds.
        self.teach_seconds = 0.0
        started = time.perf_counter()
        self._settle(teach_settle_steps)
        self._drive(np.asarray(self.START if start is None else start, dtype=float))
        self._view.reset(self.points(), self.r)
        self.teach_seconds += time.perf_counter() - started

    @property
    def dof(self) -> int:
        """Gripper DOF m (x, y, z, yaw)."""
        return 4

    def points(self) -> np.ndarray:
        """The cable's true tracked points now, ``(20, 3)`` in mm (no delay)."""
        # mj_step leaves the positions' derived quantities at the step's start: update them.
        mujoco.mj_fwdPosition(self.model, self.data)
        return 1000.0 * self.data.flexvert_xpos[1:].copy()

    def observe(self) -> np.ndarray:
        """The tracked points as the tracker reports them: ``delay`` samples old, in mm."""
        started = time.perf_counter()
        points = self._view.points()
        self.seconds += time.perf_counter() - started
        return points

    def observed_pose(self) -> np.ndarray:
        """The gripper pose when the cable of ``observe`` was captured (``delay`` samples
        ago), as a tracker's timestamp gives it: what the planner must be given with the
        points, so that each sample pairs a cable motion with the motion that caused it."""
        return self._view.pose()

    def apply(self, dr) -> None:
        """Executes one sample: the gripper moved by ``dr`` over move_steps, then settle_steps."""
        started = time.perf_counter()
        target = self.r + np.asarray(dr, dtype=float)
        self._move(target, self.move_steps)
        self._settle(self.settle_steps)
        self._view.record(self.points(), self.r)
        self.samples += 1
        self.seconds += time.perf_counter() - started

    def teach(self, r) -> np.ndarray:
        """Drives the gripper slowly to ``r``, lets the cable come to rest, returns its points."""
        started = time.perf_counter()
        self._drive(np.asarray(r, dtype=float))
        self._view.reset(self.points(), self.r)
        self.teach_seconds += time.perf_counter() - started
        return self._view.points()

    def _drive(self, target: np.ndarray) -> None:
        """Moves the gripper to ``target`` at teach_speed, then settles teach_settle_steps."""
        delta = target - self.r
        steps = int(np.ceil(max(np.linalg.norm(delta[:3]) / self.teach_speed,
                                abs(delta[3]) / (self.teach_speed / 50.0), 1.0)))
        self._move(target, steps)
        self._settle(self.teach_settle_steps)

    def _move(self, target: np.ndarray, steps: int) -> None:
        """Interpolates the mocap pose linearly (yaw included) to ``target`` over ``steps``."""
        start = self.r.copy()
        for k in range(1, steps + 1):
            self._set_pose(start + (target - start) * (k / steps))
            mujoco.mj_step(self.model, self.data)
        self.sim_steps += steps
        self.r = target.copy()

    def _settle(self, steps: int) -> None:
        """Steps the simulation with the gripper still."""
        for _ in range(steps):
            mujoco.mj_step(self.model, self.data)
        self.sim_steps += steps

    def _set_pose(self, r: np.ndarray) -> None:
        """Sets the mocap gripper to configuration ``r`` (mm, rad about +z)."""
        self.data.mocap_pos[0] = r[:3] / 1000.0
        half = 0.5 * r[3]
        self.data.mocap_quat[0] = [np.cos(half), 0.0, 0.0, np.sin(half)]
