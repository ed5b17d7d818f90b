"""The MuJoCo model of N quadrotors over a ground plane, built with ``mujoco.MjSpec``.

No XML: :func:`build_spec` adds, to an empty spec,

- a ground plane at z = 0 (``"ground"``), the only thing a UAV collides with;
- per UAV k (scenario order), a body ``"uav<k>"`` whose origin is its centre of mass, with
  a free joint ``"uav<k>/free"``, an explicit inertial (mass and diagonal inertia exactly
  ``params``; geoms add nothing), a box ``"uav<k>/frame"`` of half sizes
  ``FRAME_HALF_SIZE_M`` that collides with the ground only, and four visual-only cylinder
  *sites* ``"uav<k>/rotor1".."rotor4"`` at the motor positions of :mod:`corral.plant.mixer`
  (sites have no mass and never collide). Body k has body id k + 1 (the world is 0);
  free joint k owns ``qpos[7k:7k+7]`` (position, quaternion wxyz) and ``qvel[6k:6k+6]``
  (linear velocity in the world frame, angular velocity in the body frame).

There are no actuators: the plant applies each UAV's thrust and moment through
``data.xfrc_applied`` (see ``corral/plant/README.md`` for why and for the provenance of every
number here).

Collisions: UAV frames do not collide with each other (contype 2 / conaffinity 1 against
the ground's 1 / 2). The paper's law has no collision avoidance and the formation offsets
keep the vehicles apart; contacts between bodies in the air would only add cost and
spurious impulses when two formations cross. The frame's half height
``FRAME_HALF_SIZE_M[2]`` = 0.01 m: a UAV whose centre starts below that intersects the
ground (the scenario's problem, not checked here).

Integrator: RK4 by default (``INTEGRATOR``); see ``corral/plant/README.md`` for the measurement.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco

from corral.plant.mixer import MOTOR_POSITIONS_ARM
from corral.vehicle import GRAVITY_M_S2, VehicleParams

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

FRAME_HALF_SIZE_M = (0.046, 0.046, 0.01)  # collision box of the frame, half sizes x, y, z
ROTOR_RADIUS_M = 0.0225  # visual only: 45 mm Crazyflie propeller
ROTOR_HALF_HEIGHT_M = 0.002  # visual only
ROTOR_HEIGHT_M = 0.012  # visual only: rotor disc centre above the centre of mass
INTEGRATOR = mujoco.mjtIntegrator.mjINT_RK4

# Contact bits: the ground (1, 2) and a frame (2, 1) collide; two frames (2 & 1 = 0) do not.
GROUND_CONTYPE, GROUND_CONAFFINITY = 1, 2
FRAME_CONTYPE, FRAME_CONAFFINITY = 2, 1

_FRAME_RGBA = (0.15, 0.15, 0.18, 1.0)
_ROTOR_RGBA = ((0.9, 0.2, 0.2, 0.6), (0.3, 0.3, 0.3, 0.6))  # front, rear


def uav_name(index: int) -> str:
    """Body name of the UAV at scenario index ``index``."""
    return f"uav{index}"


def _add_uav(
    spec: mujoco.MjSpec, index: int, params: VehicleParams, pos_world_m: Vec3, quat_wxyz: Quat
) -> mujoco.MjsBody:
    name = uav_name(index)
    body = spec.worldbody.add_body(name=name, pos=list(pos_world_m), quat=list(quat_wxyz))
    body.explicitinertial = True  # mass/inertia from here, never from the geoms
    body.mass = params.mass_kg
    body.ipos = [0.0, 0.0, 0.0]  # body origin = centre of mass
    body.iquat = [1.0, 0.0, 0.0, 0.0]  # principal axes = body axes
    body.inertia = list(params.inertia_kg_m2)
    body.add_freejoint(name=f"{name}/free")
    body.add_geom(
        name=f"{name}/frame",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=list(FRAME_HALF_SIZE_M),
        contype=FRAME_CONTYPE,
        conaffinity=FRAME_CONAFFINITY,
        rgba=list(_FRAME_RGBA),
        group=0,
    )
    a = params.arm_m
    for k, (x_arm, y_arm) in enumerate(MOTOR_POSITIONS_ARM):
        # Sites, not geoms: drawn by MuJoCo's renderers like a geom, but never part of
        # collision detection (visual geoms with contype = conaffinity = 0 still cost
        # about 20 % of mj_step in the broad phase) nor of the inertia.
        body.add_site(
            name=f"{name}/rotor{k + 1}",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[ROTOR_RADIUS_M, ROTOR_HALF_HEIGHT_M, 0.0],
            pos=[x_arm * a, y_arm * a, ROTOR_HEIGHT_M],
            rgba=list(_ROTOR_RGBA[0 if x_arm > 0 else 1]),
            group=2,
        )
    return body


def build_spec(
    n_uav: int,
    params: VehicleParams,
    *,
    physics_dt_s: float,
    initial_positions: Sequence[Vec3],
    initial_quats_wxyz: Sequence[Quat],
    integrator: mujoco.mjtIntegrator = INTEGRATOR,
) -> mujoco.MjSpec:
    """A spec of ``n_uav`` quadrotors with ``params``; UAV k starts at rest with its centre
    of mass at ``initial_positions[k]`` (world, m) and attitude ``initial_quats_wxyz[k]``
    (wxyz, body to world), so the compiled ``qpos0`` is the initial state. ``integrator``
    is there for measurements (``bench/plant_step.py``); the plant uses the default."""
    if n_uav < 1:
        raise ValueError(f"n_uav must be >= 1, got {n_uav}")
    if len(initial_positions) != n_uav or len(initial_quats_wxyz) != n_uav:
        raise ValueError(
            f"need {n_uav} initial positions and quaternions, got "
            f"{len(initial_positions)} and {len(initial_quats_wxyz)}"
        )
    spec = mujoco.MjSpec()
    spec.modelname = f"corral_{n_uav}_quadrotors"
    spec.option.timestep = physics_dt_s
    spec.option.gravity = [0.0, 0.0, -GRAVITY_M_S2]
    spec.option.integrator = integrator
    spec.worldbody.add_geom(
        name="ground",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.0, 0.0, 0.05],  # infinite plane; 0.05 m grid spacing when rendered
        contype=GROUND_CONTYPE,
        conaffinity=GROUND_CONAFFINITY,
        rgba=[0.6, 0.65, 0.7, 1.0],
    )
    spec.worldbody.add_light(pos=[0.0, 0.0, 6.0], dir=[0.0, 0.0, -1.0])
    for k in range(n_uav):
        _add_uav(spec, k, params, tuple(initial_positions[k]), tuple(initial_quats_wxyz[k]))
    return spec


def build_model(
    n_uav: int,
    params: VehicleParams,
    *,
    physics_dt_s: float,
    initial_positions: Sequence[Vec3],
    initial_quats_wxyz: Sequence[Quat],
    integrator: mujoco.mjtIntegrator = INTEGRATOR,
) -> mujoco.MjModel:
    """The compiled model of :func:`build_spec`; checks the body layout the plant relies on."""
    spec = build_spec(
        n_uav,
        params,
        physics_dt_s=physics_dt_s,
        initial_positions=initial_positions,
        initial_quats_wxyz=initial_quats_wxyz,
        integrator=integrator,
    )
    model = spec.compile()
    assert model.nbody == n_uav + 1 and model.nq == 7 * n_uav and model.nv == 6 * n_uav
    assert model.nu == 0
    return model
