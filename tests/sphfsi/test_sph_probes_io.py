"""Probes against exact fields and O(N) oracles; HDF5/XDMF output read back."""

import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest
import sph_oracles as oracles

import sphfsi
from sphfsi.io import ParticleWriter


def _still_water(dim=2, dx=0.02, H=0.3, W=0.4):
    cfg = sphfsi.SPHConfig(dim=dim, dx=dx, c0=20.0, gravity=(0.0,) * (dim - 1) + (-9.81,))
    hi = [W] * (dim - 1) + [H]
    fl = sphfsi.lattice_box([0.0] * dim, hi, dx)
    rho = sphfsi.hydrostatic_density(H - fl[:, -1], rho0=1000.0, c0=20.0)
    return sphfsi.Simulation(cfg, fl, density=rho), H


@pytest.mark.parametrize("dim", [2, 3])
def test_pressure_probe_exact_on_hydrostatic_field(dim):
    """With the body-force correction, a hydrostatic field is read exactly, on a wall too."""
    sim, H = _still_water(dim=dim, dx=0.02 if dim == 2 else 0.05)
    W = 0.4
    pts = np.array([[0.5 * W] * (dim - 1) + [y] for y in (0.0, 0.05, 0.1, 0.2)])
    pts = np.vstack([pts, [[0.0] * (dim - 1) + [0.1]]])  # on the side wall
    p = sphfsi.pressure_at(sim, pts)
    rho_true = sim.fluid.rho
    # what the particles carry is Tait's p(rho(y)) = rho0 g (H - y); the probe extrapolates
    # with rho_f g, so the exact answer differs from rho0 g (H - y0) by O((rho/rho0 - 1) g 2h)
    ref = 1000 * 9.81 * (H - pts[:, -1])
    tol = (rho_true.max() / 1000 - 1) * 1000 * 9.81 * 2 * sim.h + 1e-9
    np.testing.assert_allclose(p, ref, atol=tol)


def test_pressure_probe_matches_oracle_sum():
    sim, _ = _still_water()
    rng = np.random.default_rng(0)
    pts = rng.uniform([0, 0], [0.4, 0.3], size=(5, 2))
    x, pf, rho, m = sim.fluid.x, sim.fluid.p, sim.fluid.rho, sim.fluid.m
    g = np.array(sim.config.gravity)
    for hyd in (True, False):
        got = sphfsi.pressure_at(sim, pts, hydrostatic=hyd)
        for n, x0 in enumerate(pts):
            num = den = 0.0
            for f in range(len(x)):
                w = oracles.kernel_w(np.linalg.norm(x0 - x[f]), sim.h, 2) * m[f] / rho[f]
                num += (pf[f] + (rho[f] * g @ (x0 - x[f]) if hyd else 0.0)) * w
                den += w
            assert got[n] == pytest.approx(num / den, rel=1e-10)
    assert sphfsi.pressure_at(sim, [[5.0, 5.0]])[0] == 0.0


@pytest.mark.parametrize("dim", [2, 3])
def test_water_height_and_front_of_a_block(dim):
    dx = 0.02 if dim == 2 else 0.05
    sim, H = _still_water(dim=dim, dx=dx)
    mid = [0.2] * (dim - 1)
    assert sphfsi.water_height(sim, mid) == pytest.approx(H, abs=0.1 * dx)
    assert sphfsi.water_height(sim, [dx / 2] * (dim - 1), method="particles") == pytest.approx(H)
    assert sphfsi.water_height(sim, [3.0] * (dim - 1)) == 0.0
    assert sphfsi.surge_front(sim) == pytest.approx(0.4)


def test_surge_front_ignores_isolated_drops():
    dx = 0.02
    fl = sphfsi.lattice_box([0, 0], [0.2, 0.1], dx)
    fl = np.vstack([fl, [[0.5, 0.01]]])
    sim = sphfsi.Simulation(sphfsi.SPHConfig(dx=dx), fl)
    assert sphfsi.surge_front(sim) == pytest.approx(0.2)
    assert sphfsi.surge_front(sim, isolated_distance=None) == pytest.approx(0.5 + dx / 2)


def test_particle_writer_hdf5_xdmf(tmp_path):
    sim, _ = _still_water()
    sim.add_wall("floor", sphfsi.lattice_box([0, -0.06], [0.4, 0.0], 0.02))
    with ParticleWriter(tmp_path / "particles", every=2e-4, walls=True) as w:
        w.maybe_write(sim)
        while sim.t < 1e-3:
            sim.step()
            w.maybe_write(sim)
        n = w.n_written
    assert n >= 2
    with h5py.File(tmp_path / "particles.h5") as f:
        g = f["fluid/000000"]
        assert g["x"].shape == (sim.n_fluid, 3)
        for key in ("v", "p", "rho", "id"):
            assert g[key].shape[0] == sim.n_fluid
        assert f["walls/000000/x"].shape == (sim.n_wall, 3)
        ts = [f[f"fluid/{k:06d}"].attrs["t"] for k in range(n)]
    assert np.all(np.diff(ts) > 0)
    root = ET.parse(tmp_path / "particles.xdmf").getroot()
    grids = root.findall("./Domain/Grid")
    assert [g.get("Name") for g in grids] == ["fluid", "walls"]
    assert len(grids[0].findall("Grid")) == n
    names = {a.get("Name") for a in grids[0].find("Grid").findall("Attribute")}
    assert {"velocity", "pressure", "density"} <= names
    # every DataItem points at an HDF5 dataset of the declared shape
    with h5py.File(tmp_path / "particles.h5") as f:
        for item in root.iter("DataItem"):
            fname, path = item.text.split(":")
            assert fname == "particles.h5"
            dims = tuple(int(d) for d in item.get("Dimensions").split())
            assert f[path].shape == dims


def test_geometry_helpers():
    dx = 0.1
    box = sphfsi.lattice_box([0, 0], [1.0, 0.5], dx)
    assert box.shape == (50, 2) and box.min() == pytest.approx(0.05)
    tri = sphfsi.lattice_polygon([[0, 0], [1, 0], [0, 1]], dx)
    assert np.all(tri.sum(axis=1) < 1.0) and 40 <= len(tri) <= 55
    walls = sphfsi.box_walls([0, 0], [1.0, 1.0], dx, 3)
    assert len(walls) == (10 + 6) * 3 + 2 * 3 * 10
    assert not np.any(np.all((walls > 0) & (walls < 1), axis=1))
    w3 = sphfsi.box_walls([0, 0, 0], [1.0, 1.0, 1.0], dx, 2)
    assert len(w3) == 14 * 14 * 12 - 10 * 10 * 10
    with pytest.raises(ValueError, match="dx"):
        sphfsi.lattice_box([0, 0], [1, 1], 0.0)
    # a side that is not a whole number of dx: never beyond hi, or exactly filled with fit
    odd = sphfsi.lattice_box([0, 0], [1.0, 0.55], 0.04)
    assert odd[:, 1].max() + 0.02 <= 0.55 and odd.shape == (25 * 13, 2)
    fit = sphfsi.lattice_box([0, 0], [1.0, 0.55], 0.04, fit=True)
    vol = sphfsi.lattice_cell_volume([0, 0], [1.0, 0.55], 0.04)
    assert len(fit) * vol == pytest.approx(0.55)
    assert fit[:, 1].max() + 0.5 * 0.55 / 14 == pytest.approx(0.55)
    # walls sit dx/2 outside each face even when the box is not a whole number of dx
    w = sphfsi.box_walls([0, 0], [1.03, 0.55], 0.1, 3)
    assert np.min(np.abs(w[w[:, 0] > 1.03, 0] - 1.03)) == pytest.approx(0.05)
