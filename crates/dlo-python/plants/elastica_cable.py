"""A cable simulated by PyElastica 1.0 (a Cosserat rod), as a plant for the dlo planner.

The same task as ``mujoco_cable``: a 200 mm cable of 20 elements along +x from a
fixed mount at (0, 0, 100) mm (``OneEndFixedBC`` on the first node and element),
its other end clamped by a 4-DOF gripper, gravity along -z, 3D. The gripper is a
boundary condition of our own (``GripperClamp``) that imposes the last node's
position and the last element's directors (the rest frame turned by the yaw about
+z); unlike MuJoCo's two connects it also holds the cable's roll, as a clamp does.
Damping is PyElastica's ``AnalyticalLinearDamper`` (uniform constant).

PyElastica integrates explicitly (position Verlet), so its step is bounded by the
rod's fastest modes. Two standard choices keep one sample at milliseconds without
touching the statics of bending: the stretch and shear stiffness are scaled down
(``stretch_shear_scale``: the cable stretches 0.2 % when taut under its own weight
and shortens about 2 % when buckled at the start pose, against 0.1 % and 0.6 % for
the MuJoCo cable) and the elements' rotary inertia is scaled up
(``rotary_inertia_scale``: negligible in a slender rod's low modes, but it sets the
rotational modes that limit the step). With them a 0.5 ms step is stable where
0.1 ms was the limit, and one sample (210 steps) costs about 11 ms.

Units are the planner's: millimetres and radians; ``r = (x, y, z, yaw)``; the
observation is nodes 1..20 (20 points, ``(20, 3)`` in mm; node 0 is the clamped one).
One sample interpolates the gripper over ``move_steps`` steps, then settles
``settle_steps`` steps; ``delay`` makes ``observe`` return the cable as it was that
many samples ago.
"""

from __future__ import annotations

import time

import elastica as ea
import numpy as np

from delayed import DelayedView

#: The mount is at (0, 0, MOUNT_Z_MM) and the cable starts along +x from it.
MOUNT_Z_MM = 100.0


def _yaw_matrix(yaw: float) -> np.ndarray:
    """The rotation by ``yaw`` about +z."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class GripperTarget:
    """The pose the gripper clamp imposes: a position (m) and directors (rows d1, d2, d3)."""

    def __init__(self, position: np.ndarray, directors: np.ndarray) -> None:
        self.position = np.array(position, dtype=float)
        self.rest_directors = np.array(directors, dtype=float)
        self.directors = self.rest_directors.copy()

    def set(self, r: np.ndarray) -> None:
        """Sets the target from a gripper configuration ``(x, y, z, yaw)`` in mm and rad."""
        self.position[:] = np.asarray(r[:3], dtype=float) / 1000.0
        # A director matrix's rows are the frame's axes: turning the frame by R is Q R^T.
        self.directors[:] = self.rest_directors @ _yaw_matrix(float(r[3])).T


class GripperClamp(ea.ConstraintBase):
    """Clamps the rod's last node and last element to a ``GripperTarget`` (values and rates)."""

    def __init__(self, end_position, end_directors, target: GripperTarget, **kwargs) -> None:
        super().__init__(**kwargs)
        self.target = target

    def constrain_values(self, system, time: np.float64) -> None:
        """Puts the last node and the last element's directors at the target."""
        system.position_collection[..., -1] = self.target.position
        system.director_collection[..., -1] = self.target.directors

    def constrain_rates(self, system, time: np.float64) -> None:
        """Holds the clamped node and element still between the imposed poses."""
        system.velocity_collection[..., -1] = 0.0
        system.omega_collection[..., -1] = 0.0


class _Simulator(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping):
    """The PyElastica system collection: constraints, gravity and damping."""


class ElasticaCable:
    """A PyElastica Cosserat-rod cable with one end fixed and the other in a 4-DOF gripper.

    Parameters
    ----------
    settle_steps:
        Integrator steps after each sample's move (200 steps of 0.5 ms by default).
    move_steps:
        Steps over which one sample's gripper increment is interpolated.
    delay:
        Observation delay in samples (0: the current cable).
    start:
        The gripper configuration ``(x, y, z, yaw)`` (mm, rad) the plant is driven to
        and settled at when made; ``START`` by default, a little slack.
    elements, length, radius, mass, youngs_modulus:
        The rod: 20 elements, 0.2 m, 2 mm radius, 20 g, E = 5e7 Pa (the MuJoCo cable's
        material); the shear modulus is E / 3 (Poisson's ratio 0.5).
    stretch_shear_scale, rotary_inertia_scale:
        The step-enabling scalings described in the module's docstring (0.05, 100).
    damping:
        The uniform damping constant in 1/s of ``AnalyticalLinearDamper``.
    dt:
        The integrator's step in s.
    teach_speed:
        The gripper's speed in mm per step (and ``teach_speed / 50`` rad per step)
        when ``teach`` drives it.
    teach_settle_steps:
        Steps ``teach`` (and the start) waits for the cable to come to rest.

    The plant is deterministic, so it takes no seed; a noisy tracker is the harness's.
    The first plant made in a process compiles PyElastica's numba kernels (cached on
    disk by numba after the first time).
    """

    #: The default start configuration: 20 mm short of the straight cable's end.
    START = (180.0, 0.0, MOUNT_Z_MM, 0.0)

    def __init__(
        self,
        settle_steps: int = 200,
        move_steps: int = 10,
        delay: int = 0,
        start: tuple[float, float, float, float] | None = None,
        elements: int = 20,
        length: float = 0.2,
        radius: float = 0.002,
        mass: float = 0.02,
        youngs_modulus: float = 5e7,
        stretch_shear_scale: float = 0.05,
        rotary_inertia_scale: float = 100.0,
        damping: float = 60.0,
        dt: float = 5e-4,
        teach_speed: float = 0.025,
        teach_settle_steps: int = 4000,
    ) -> None:
        if settle_steps < 0 or move_steps < 1 or delay < 0:
            raise ValueError("settle_steps >= 0, move_steps >= 1 and delay >= 0 are required")
        started = time.perf_counter()
        self.settle_steps = settle_steps
        self.move_steps = move_steps
        self.delay = delay
        self._view = DelayedView(delay)
        self.dt = np.float64(dt)
        self.teach_speed = teach_speed
        self.teach_settle_steps = teach_settle_steps
        self._simulator = _Simulator()
        density = mass / (length * np.pi * radius**2)
        rod = ea.CosseratRod.straight_rod(
            elements,
            np.array([0.0, 0.0, MOUNT_Z_MM / 1000.0]),
            np.array([1.0, 0.0, 0.0]),
            np.array([0.0, 0.0, 1.0]),
            length,
            radius,
            density,
            youngs_modulus=youngs_modulus,
            shear_modulus=youngs_modulus / 3.0,
        )
        rod.shear_matrix *= stretch_shear_scale
        rod.mass_second_moment_of_inertia *= rotary_inertia_scale
        rod.inv_mass_second_moment_of_inertia /= rotary_inertia_scale
        self.rod = rod
        self._target = GripperTarget(rod.position_collection[:, -1], rod.director_collection[..., -1])
        self._simulator.append(rod)
        self._simulator.constrain(rod).using(
            ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
        )
        self._simulator.constrain(rod).using(
            GripperClamp,
            constrained_position_idx=(-1,),
            constrained_director_idx=(-1,),
            target=self._target,
        )
        self._simulator.add_forcing_to(rod).using(
            ea.GravityForces, acc_gravity=np.array([0.0, 0.0, -9.81])
        )
        self._simulator.dampen(rod).using(
            ea.AnalyticalLinearDamper, uniform_damping_constant=damping, time_step=self.dt
        )
        self._simulator.finalize()
        self._stepper = ea.PositionVerlet()
        self._time = np.float64(0.0)
        #: The gripper configuration the plant was last commanded to (mm, rad).
        self.r = np.array([1000.0 * length, 0.0, MOUNT_Z_MM, 0.0])
        #: Samples executed by ``apply`` (teaching excluded).
        self.samples = 0
        #: Integrator steps taken, teaching and the start included.
        self.sim_steps = 0
        #: Wall time spent inside ``apply`` and ``observe``, in seconds.
        self.seconds = 0.0
        #: Wall time spent making the plant (numba's compilation included) and teaching.
        self.teach_seconds = 0.0
        self._settle(teach_settle_steps)
        self._drive(np.asarray(self.START if start is None else start, dtype=float))
        self._view.reset(self.points(), self.r)
        self.teach_seconds += time.perf_counter() - started

    @property
    def dof(self) -> int:
        """Gripper DOF m (x, y, z, yaw)."""
        return 4

    def points(self) -> np.ndarray:
        """The cable's true tracked points now, nodes 1..20 as ``(20, 3)`` in mm."""
        return 1000.0 * self.rod.position_collection[:, 1:].T.copy()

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
        """Executes one sample: the gripper moved by ``dr`` over move_steps, then settle_steps.

        Raises ``FloatingPointError`` if the rod's state is no longer finite.
        """
        started = time.perf_counter()
        self._move(self.r + np.asarray(dr, dtype=float), self.move_steps)
        self._settle(self.settle_steps)
        points = self.points()
        if not np.isfinite(points).all():
            raise FloatingPointError("the PyElastica rod's state is not finite")
        self._view.record(points, self.r)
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
        """Interpolates the clamp's pose linearly (yaw included) to ``target`` over ``steps``."""
        start = self.r.copy()
        for k in range(1, steps + 1):
            self._target.set(start + (target - start) * (k / steps))
            self._step()
        self.sim_steps += steps
        self.r = target.copy()

    def _settle(self, steps: int) -> None:
        """Steps the simulation with the gripper still."""
        for _ in range(steps):
            self._step()
        self.sim_steps += steps

    def _step(self) -> None:
        """One position-Verlet step of the whole system."""
        self._time = self._stepper.step(self._simulator, self._time, self.dt)
