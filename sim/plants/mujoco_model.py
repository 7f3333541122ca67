"""The MuJoCo model of the MuJoCo plant (:mod:`sim.plants.mujoco_plant`): the MJCF spec of
the free-floating SM and of the surface, and the compiled model's options.

Model. The SM URDF (the DEM of the scenario mapped by :func:`pin_dem.dem_to_sm`) is read by
MuJoCo's own URDF import (``mujoco.MjSpec.from_string``, ``fusestatic`` off so that the
end-effector link survives as a body). Through the spec: a free joint on the spacecraft base,
gravity zero, the plant's (perturbed) masses, centres of mass, inertias and joint origins,
joint damping/armature, the collision sphere on the end-effector and the surface.

Surface. A fixed body of the world where the DEM's constraint is: the constraint restricts
the end-effector point, which is the centre of the collision sphere of radius r, so the surface
is the constraint's set moved by r towards the side where phi < 0 (line or plane: a plane geom
whose normal is J_c / |J_c|; circle: a solid cylinder of radius rho - r). The sphere centre on
phi = 0 just touches; phi > 0 is free space.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pin_dem import chain_to_urdf
from pin_dem.description import Chain
from pin_dem.errors import ScenarioError

try:
    import mujoco
except ImportError as exc:  # pragma: no cover - exercised by the no-extra test
    from pin_dem.install import install_hint

    raise ScenarioError("plant.kind", "the MuJoCo plant needs the mujoco extra: "
                        f"{install_hint('mujoco')}") from exc

Array = NDArray[np.float64]

_INTEGRATORS = {"RK4": mujoco.mjtIntegrator.mjINT_RK4,
                "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}
_CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL,
          "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}


@dataclass(frozen=True)
class ContactSettings:
    """Contact and integration settings of the MuJoCo plant (see
    :class:`sim.setup.scenario.MuJoCoConfig` for the meaning and defaults)."""

    timestep: float = 1e-3
    integrator: str = "RK4"
    ee_radius: float = 0.005
    friction: float = 0.0
    solref: tuple[float, ...] = (0.02, 1.0)
    solimp: tuple[float, ...] = (0.9, 0.95, 0.001, 0.5, 2.0)
    cone: str = "pyramidal"
    damping: float = 0.0
    armature: float = 0.0
    separation_tolerance: float = 2e-4
    slip_tolerance: float = 1e-4
    arm_contacts: bool = False


def sm_urdf_for_mujoco(chain: Chain) -> str:
    """URDF text of an SM chain with MuJoCo's URDF extension: keep fixed-joint links as bodies
    (``fusestatic="false"``: the end-effector link carries the collision sphere)."""
    text = chain_to_urdf(chain)
    end = text.index(">", text.index("<robot")) + 1  # end of the <robot ...> tag
    return (text[:end] + '\n  <mujoco><compiler fusestatic="false" discardvisual="true"/>'
            '</mujoco>' + text[end:])


def build_spec(nominal_sm: Chain, plant_sm: Chain, settings: ContactSettings,
               surface: dict[str, object] | None) -> mujoco.MjSpec:
    """The MuJoCo spec: ``nominal_sm``'s URDF through MuJoCo's importer, then ``plant_sm``'s
    (perturbed) inertial parameters and joint origins, free joint, the end-effector sphere and
    the surface (``None``: free flight) applied to the spec (options: :func:`compile_model`)."""
    spec = mujoco.MjSpec.from_string(sm_urdf_for_mujoco(nominal_sm))
    # the perturbed plant: body i carries plant_sm.bodies[i], its frame at joint i-1's origin
    for i, body in enumerate(plant_sm.bodies):
        b = _body(spec, body.name)
        b.mass = body.mass
        b.ipos = np.asarray(body.com)
        I = np.asarray(body.inertia)
        b.fullinertia = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
        b.explicitinertial = True
        if i > 0:
            jt = plant_sm.joints[i - 1]
            b.pos = np.asarray(jt.translation)
            b.quat = _quat_wxyz(np.asarray(jt.rotation))
    ee = _body(spec, plant_sm.ee_name)
    ee.pos = np.asarray(plant_sm.ee_translation)
    ee.quat = _quat_wxyz(np.asarray(plant_sm.ee_rotation))
    for j in spec.joints:
        j.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        j.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
        _set_scalar(j, "damping", settings.damping)
        _set_scalar(j, "armature", settings.armature)
    if not settings.arm_contacts:  # the links' own collision geometry (if any) stays clear
        for g in spec.geoms:
            g.contype, g.conaffinity = 0, 0
    _body(spec, plant_sm.bodies[0].name).add_freejoint()
    friction = [settings.friction, 0.0, 0.0]
    condim = 3 if settings.friction > 0 else 1
    sphere = ee.add_geom()
    sphere.name = "ee_sphere"
    sphere.type = mujoco.mjtGeom.mjGEOM_SPHERE
    sphere.size = [settings.ee_radius, 0.0, 0.0]
    sphere.density = 0.0  # the sphere adds no mass: the chain's inertials are the truth
    sphere.contype, sphere.conaffinity = 2, 2
    sphere.condim = condim
    sphere.friction = friction
    sphere.solref = list(settings.solref)
    sphere.solimp = list(settings.solimp)
    if surface is not None:
        body = spec.worldbody.add_body()
        body.name = "surface"
        g = body.add_geom()
        g.name = "surface"
        g.contype, g.conaffinity = 2, 2
        g.condim = condim
        g.friction = friction
        g.solref = list(settings.solref)
        g.solimp = list(settings.solimp)
        g.rgba = [0.6, 0.6, 0.7, 0.5]
        r = settings.ee_radius
        if surface["kind"] == "circle":
            centre = np.asarray(surface["center"], dtype=float)
            g.type = mujoco.mjtGeom.mjGEOM_CYLINDER
            g.size = [float(surface["radius"]) - r, 1.0, 0.0]  # type: ignore[arg-type]
            body.pos = centre
        else:
            normal = np.asarray(surface["normal"], dtype=float)
            normal = normal / np.linalg.norm(normal)
            g.type = mujoco.mjtGeom.mjGEOM_PLANE
            g.size = [0.0, 0.0, 1.0]  # infinite plane (its +z side is free space)
            body.pos = np.asarray(surface["point"], dtype=float) - r * normal
            quat = np.zeros(4)
            mujoco.mju_quatZ2Vec(quat, normal)
            body.quat = quat
    return spec


def compile_model(spec: mujoco.MjSpec, settings: ContactSettings) -> mujoco.MjModel:
    """The compiled model with the simulation options: gravity zero, ``timestep``, integrator,
    friction cone (set on ``MjModel.opt``, MuJoCo's run-time options)."""
    m = spec.compile()
    m.opt.gravity[:] = 0.0
    m.opt.timestep = settings.timestep
    m.opt.integrator = int(_INTEGRATORS[settings.integrator])
    m.opt.cone = int(_CONES[settings.cone])
    return m


def _body(spec: mujoco.MjSpec, name: str):  # noqa: ANN202 - an MjsBody
    """The spec's body ``name`` (``spec.body`` in recent MuJoCo, ``find_body`` in 3.2.7)."""
    find = getattr(spec, "body", None) or spec.find_body
    b = find(name)
    if b is None:
        raise ScenarioError("robot.dem", f"MuJoCo's URDF import has no body {name!r}")
    return b


def _set_scalar(obj, name: str, value: float) -> None:
    """Set a scalar spec attribute (MuJoCo 4 made joint damping a 3-vector: (linear, 0, 0))."""
    try:
        setattr(obj, name, value)
    except TypeError:
        setattr(obj, name, [value, 0.0, 0.0])


def _quat_wxyz(R: Array) -> Array:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).ravel())
    return q


def surface_of(constraint) -> dict[str, object]:
    """Where the surface goes, from the constraint in the inertial frame (3-vectors)."""
    def pad(x) -> Array:
        x = np.asarray(x, dtype=float).ravel()
        return np.pad(x, (0, 3 - x.size))

    if hasattr(constraint, "radius") and hasattr(constraint, "center"):
        return {"kind": "circle", "center": pad(constraint.center),
                "radius": float(constraint.radius)}
    return {"kind": "plane", "point": pad(constraint.point), "normal": pad(constraint.normal)}
