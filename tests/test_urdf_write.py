"""chain_to_urdf writes its text directly: the same text, byte for byte, as the yourdfpy
objects and lxml's pretty printer it replaced (the reference below is that code), so every
model Pinocchio parses from it, every run directory's URDF and every cache key stay as
they were."""

from __future__ import annotations

import numpy as np
import pytest
import yourdfpy
from lxml import etree

from pin_dem.description import Body, Chain, Joint
from pin_dem.examples import EXAMPLES, RECIPES
from pin_dem.sim.setup.scenario import UncertaintyConfig
from pin_dem.sim.setup.uncertainty import perturb_dem
from pin_dem.urdf_write import _LIMIT, chain_to_urdf, xml_comment_text
from pin_dem.urdf_xml import MARKER
from tests.pin_dem_chains import random_chain, random_rotation, rot_z


def _origin(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    tf = np.eye(4)
    tf[:3, :3] = rotation
    tf[:3, 3] = translation
    return tf


def reference_urdf(chain: Chain, comment: str | None = None, role: str | None = None) -> str:
    """The former chain_to_urdf: yourdfpy's writer and lxml's pretty printer."""
    links = [yourdfpy.Link(name=b.name, inertial=yourdfpy.Inertial(
        origin=_origin(np.eye(3), np.asarray(b.com)), mass=b.mass,
        inertia=np.asarray(b.inertia))) for b in chain.bodies]
    links.append(yourdfpy.Link(name=chain.ee_name))
    joints = [yourdfpy.Joint(
        name=j.name, type="revolute", parent=chain.bodies[i].name,
        child=chain.bodies[i + 1].name, origin=_origin(j.rotation, j.translation),
        axis=np.asarray(j.axis),
        limit=yourdfpy.Limit(effort=_LIMIT, velocity=_LIMIT, lower=-_LIMIT, upper=_LIMIT))
        for i, j in enumerate(chain.joints)]
    joints.append(yourdfpy.Joint(name=f"{chain.ee_name}_fixed", type="fixed",
                                 parent=chain.bodies[-1].name, child=chain.ee_name,
                                 origin=_origin(chain.ee_rotation, chain.ee_translation)))
    root = yourdfpy.URDF(robot=yourdfpy.Robot(name=chain.name, links=links, joints=joints),
                         build_scene_graph=False, load_meshes=False).write_xml()
    if role is not None:
        root.getroot().append(etree.Element(MARKER, role=role))
    if comment:
        root.getroot().insert(0, etree.Comment(f" {xml_comment_text(comment)} "))
    text = etree.tostring(root, pretty_print=True, encoding="unicode")
    return '<?xml version="1.0"?>\n' + text.replace("-0.0 ", "0.0 ").replace('-0.0"', '0.0"')


def _perturbed(chain: Chain, rng: np.random.Generator) -> Chain:
    nb = len(chain.bodies)

    def f() -> tuple[float, ...]:
        return tuple(rng.uniform(0.3, 2.0, nb))

    return perturb_dem(chain, UncertaintyConfig(
        mass=rng.uniform(0.5, 1.5), inertia=rng.uniform(0.5, 1.5),
        length=rng.uniform(0.5, 1.5), com=rng.uniform(0.5, 1.5), link_mass=f(),
        link_inertia=f(), link_length=f(), link_com=f()))


@pytest.mark.parametrize("recipe", RECIPES, ids=[r.filename for r in RECIPES])
def test_the_shipped_chains_and_random_perturbations_write_the_same_text(recipe) -> None:
    """Every shipped robot (SM and DEM), perturbed as a campaign trial is."""
    rng = np.random.default_rng(3)
    chain = recipe.make()
    for k in range(8):
        ch = chain if k == 0 else _perturbed(chain, rng)
        assert chain_to_urdf(ch) == reference_urdf(ch)
    for role in ("dem", "sm"):
        assert chain_to_urdf(chain, comment="pin-dem sm x.urdf --base-mass 5-",
                             role=role) == reference_urdf(chain, "pin-dem sm x.urdf "
                                                          "--base-mass 5-", role)


@pytest.mark.parametrize("seed", range(12))
def test_random_chains_write_the_same_text(seed: int) -> None:
    chain = random_chain(seed, 1 + seed % 7, planar=seed % 3 == 0)
    assert chain_to_urdf(chain) == reference_urdf(chain)


def test_signed_zeros_tiny_numbers_gimbal_lock_and_odd_names() -> None:
    """-0.0 written 0.0, exponents, the roll-pitch-yaw branch at pitch +-pi/2, names that
    need escaping and a comment over several lines."""
    rng = np.random.default_rng(0)
    lock = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # pitch +pi/2
    bodies = (Body('b<0>&"', 1e-7, np.array([-0.0, 1e-12, 3e20]), np.eye(3) * 1e-9),
              Body("b\t1", 2.5, np.array([0.1, -0.2, -0.0]),
                   np.diag([1.0, 2.0, 2.5])),
              Body("b2", 3.0, np.zeros(3), np.diag([1.0, 1.0, 1.5])))
    joints = (Joint("j'1", lock, np.array([-0.0, 0.5, -1e-30]), np.array([0.0, 0.0, -1.0])),
              Joint("j2", random_rotation(rng), np.array([0.3, -0.0, 0.0]),
                    np.array([1.0, 2.0, 3.0])))
    chain = Chain("odd & <name>", bodies, joints, "ee\n", rot_z(-np.pi / 2),
                  np.array([-0.0, -0.0, 0.1]))
    comment = "line one\nline -- two <&>"
    assert chain_to_urdf(chain, comment, "dem") == reference_urdf(chain, comment, "dem")


def test_a_wrong_role_is_refused() -> None:
    with pytest.raises(ValueError, match="role must be 'dem' or 'sm'"):
        chain_to_urdf(EXAMPLES["uarm_dem"](), role="dm")
