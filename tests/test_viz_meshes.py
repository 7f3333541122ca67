"""Playback with the arm's own meshes (sim.viz.meshes): every visual placed on its chain body
equals Pinocchio's placement of that geometry in the visuals' own URDF (an independent
forward kinematics), the exported scene holds mesh objects for a UR5 run, and a robot without
meshes falls back to primitives with a note."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

pytest.importorskip("meshcat")

from pin_dem import SMModel, chain_from_urdf  # noqa: E402
from pin_dem.examples import urdf_path, visual_urdf  # noqa: E402
from pin_dem.sim.viz.meshes import find_visuals, visuals_from_urdf  # noqa: E402
from pin_dem.sim.viz.replay import body_placements  # noqa: E402


@pytest.mark.slow
@pytest.mark.parametrize("arm", ["ur5", "kinova", "xarm7"])
def test_visuals_sit_where_pinocchio_puts_them(arm: str) -> None:
    text = visual_urdf(arm)
    assert text is not None
    chain = chain_from_urdf(urdf_path(f"{arm}_sm"))
    sm = SMModel(chain)
    visuals, missing = visuals_from_urdf(text, [b.name for b in chain.bodies])
    assert not missing and sum(v.kind == "mesh" for v in visuals) >= chain.n
    # the reference: Pinocchio's own model and visual geometry of the URDF with its meshes
    model = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
    geom = pin.buildGeomFromUrdfString(model, text, pin.GeometryType.VISUAL)
    assert model.nv == sm.model.nv
    rng = np.random.default_rng(0)
    for _ in range(3):
        quat = rng.normal(size=4)
        base = np.concatenate([rng.normal(size=3), quat / np.linalg.norm(quat)])
        theta = rng.uniform(-2.0, 2.0, size=model.nv - 6)
        q = np.concatenate([base, theta])  # the chain's model: one coordinate per joint
        # the URDF's own: continuous joints as (cos, sin)
        q_ref = np.concatenate([base, *[[np.cos(a), np.sin(a)] if j.nq == 2 else [a]
                                        for a, j in zip(theta, model.joints[2:], strict=True)]])
        data, gdata = model.createData(), pin.GeometryData(geom)
        pin.forwardKinematics(model, data, q_ref)
        pin.updateGeometryPlacements(model, data, geom, gdata)
        oMb, _, _ = body_placements(sm.model, sm.data, chain, q[None, :])
        ours = [(v.path, oMb[v.body][0] @ v.bMv) for v in visuals if v.kind == "mesh"]
        for g, oMg in zip(geom.geometryObjects, gdata.oMg, strict=True):
            if not Path(g.meshPath).is_file():  # a primitive ("BOX": the spacecraft)
                continue
            T = oMg.homogeneous @ np.diag([*g.meshScale, 1.0])
            err = min(np.abs(M - T).max() for p, M in ours if p == g.meshPath)
            assert err < 1e-9, (g.name, err)


def test_ur5_run_plays_with_its_meshes(tmp_path) -> None:
    """A UR5 run's exported scene has one mesh object per URDF mesh visual, under the SM's
    bodies, and no link cylinders on the SM."""
    import meshcat
    import umsgpack
    from meshcat.servers.tree import walk

    from pin_dem.sim.loop.run import simulate
    from pin_dem.sim.reporting.outputs import write_run
    from pin_dem.sim.setup.scenario import load_scenario
    from pin_dem.sim.viz.recording import RecordingWindow
    from pin_dem.sim.viz.replay import load_replay
    from pin_dem.sim.viz.scene import Scene

    res = simulate(load_scenario("ur5_press").replace(sim={"duration": 0.05}))
    write_run(res, tmp_path / "ur5")
    replay = load_replay(tmp_path / "ur5")
    visuals, note = find_visuals(replay)
    assert note is None and visuals
    window = RecordingWindow()
    Scene(replay, visuals=visuals).build(meshcat.Visualizer(window=window))
    kinds = []
    for node in walk(window.tree):
        if node.object is not None:
            obj = umsgpack.unpackb(node.object)
            kinds.append((obj["path"], obj["object"]["geometries"][0]["type"]))
    mesh_paths = [p for p, kind in kinds if kind == "_meshfile"]
    assert len(mesh_paths) == sum(v.kind == "mesh" for v in visuals)
    assert all(p.startswith("/meshcat/pin_dem/sm/") for p in mesh_paths)
    assert not [p for p, _ in kinds if p.startswith("/meshcat/pin_dem/sm/") and
                p.endswith("/link")]


def test_no_meshes_falls_back_with_a_note(tmp_path) -> None:
    from pin_dem.sim.loop.run import simulate
    from pin_dem.sim.reporting.outputs import write_run
    from pin_dem.sim.setup.scenario import load_scenario
    from pin_dem.sim.viz.replay import load_replay

    res = simulate(load_scenario("paper_nominal").replace(sim={"duration": 0.02}))
    write_run(res, tmp_path / "uarm")
    replay = load_replay(tmp_path / "uarm")
    visuals, note = find_visuals(replay)
    assert visuals == [] and note is not None and "--urdf" in note
    from pin_dem.errors import PinDemError

    with pytest.raises(PinDemError, match="no such file"):
        find_visuals(replay, str(tmp_path / "missing.urdf"))
    with pytest.raises(PinDemError, match="no visual on the run's bodies"):  # a UR5 on a UARM
        find_visuals(replay, visual_urdf("ur5"))


def test_screenshot_without_a_browser_is_one_error_line(tmp_path, monkeypatch, capsys) -> None:
    """``pin-dem viz --screenshot`` with no Chromium: ``pin-dem: error: ...`` and exit 2 (it
    was a traceback), naming the package to install; the HTML is written all the same."""
    from pin_dem.sim.cli import main as cli
    from pin_dem.sim.loop.run import simulate
    from pin_dem.sim.reporting.outputs import write_run
    from pin_dem.sim.setup.scenario import load_scenario
    from pin_dem.sim.viz import chromium

    write_run(simulate(load_scenario("paper_nominal").replace(sim={"duration": 0.02})),
              tmp_path / "run")
    monkeypatch.setattr(chromium, "find_chromium", lambda: None)
    code = cli.main(["viz", str(tmp_path / "run"), "-o", str(tmp_path / "a.html"),
                     "--screenshot", str(tmp_path / "a.png")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") <= 2, err
    assert "pin-dem: error: --screenshot: no chromium executable" in err
    assert "apt-get install chromium" in err
    assert (tmp_path / "a.html").is_file() and not (tmp_path / "a.png").exists()


def test_shipped_meshes_only_for_the_shipped_robot(tmp_path) -> None:
    """A user's own DEM file that happens to be called ur5_dem.urdf is not given the shipped
    UR5's meshes (its mount may differ); the shipped name and file are."""
    from pin_dem.sim.viz.meshes import _shipped

    own = tmp_path / "ur5_dem.urdf"
    own.write_text(urdf_path("ur5_dem").read_text())
    assert _shipped("ur5_dem") and _shipped(str(urdf_path("ur5_dem")))
    assert not _shipped(str(own)) and not _shipped("")
