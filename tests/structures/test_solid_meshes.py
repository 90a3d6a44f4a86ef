"""gmsh builders and import keep boundary names; unknown names list the known ones."""

import numpy as np
import pytest
from mpi4py import MPI

from structures import meshes


@pytest.mark.parametrize(
    "builder, kw, names, cell",
    [
        (meshes.clamped_strip, dict(length=1, thickness=0.05, h=0.025),
         {"clamped", "free", "top", "bottom"}, "triangle"),
        (meshes.clamped_strip, dict(length=1, thickness=0.05, h=0.025, cell="quadrilateral"),
         {"clamped", "free", "top", "bottom"}, "quadrilateral"),
        (meshes.elastic_gate, dict(h=0.0025), {"clamped", "free", "wetted", "dry"}, "triangle"),
        (meshes.clamped_plate, dict(h=0.025), {"clamped", "top", "bottom"}, "triangle"),
        (meshes.turek_hron_beam, dict(h=0.01), {"attached", "tip", "top", "bottom"}, "triangle"),
        (meshes.turek_hron_beam, dict(h=0.01, cell="quadrilateral"),
         {"attached", "tip", "top", "bottom"}, "quadrilateral"),
        (meshes.wedge_panel, dict(h=0.02), {"keel", "end", "wetted", "dry"}, "triangle"),
        (meshes.box, dict(lx=1, ly=0.2, lz=0.1, h=0.1),
         {"xmin", "xmax", "ymin", "ymax", "zmin", "zmax"}, "tetrahedron"),
        (meshes.plate_3d, dict(h=0.05, cell="hexahedron"),
         {"clamped", "top", "bottom", "sides"}, "hexahedron"),
    ],
)
def test_builder_names_every_boundary(builder, kw, names, cell):
    sm = builder(**kw)
    assert set(sm.boundaries) == names
    assert sm.mesh.topology.cell_type.name == cell
    # every exterior facet carries exactly one name
    import dolfinx

    tdim = sm.mesh.topology.dim
    sm.mesh.topology.create_connectivity(tdim - 1, tdim)
    ext = dolfinx.mesh.exterior_facet_indices(sm.mesh.topology)
    tagged = np.concatenate([sm.facets(n) for n in names])
    assert len(tagged) == len(np.unique(tagged))
    assert set(tagged) == set(ext)


def test_unknown_boundary_lists_known_names():
    sm = meshes.clamped_strip(1, 0.05, 0.05)
    with pytest.raises(ValueError, match=r"'wet'.*\['bottom', 'clamped', 'free', 'top'\]"):
        sm.facets("wet")


def test_turek_hron_geometry():
    sm = meshes.turek_hron_beam(h=0.005)
    x = sm.mesh.geometry.x
    assert np.isclose(x[:, 0].max(), 0.6) and np.isclose(x[:, 1].min(), 0.19)
    # the attached edge lies on the cylinder r = 0.05 around (0.2, 0.2)
    import dolfinx

    sm.mesh.topology.create_connectivity(1, 0)
    f2v = sm.mesh.topology.connectivity(1, 0)
    verts = np.unique(np.concatenate([f2v.links(f) for f in sm.facets("attached")]))
    r = np.hypot(x[verts, 0] - 0.2, x[verts, 1] - 0.2)
    assert np.allclose(r, 0.05, atol=1e-9)
    assert dolfinx  # noqa


def test_wedge_panel_deadrise():
    sm = meshes.wedge_panel(width=0.6, thickness=0.04, h=0.04, deadrise_deg=10)
    x = sm.mesh.geometry.x
    # the wetted face runs from the keel (0, 0) to (0.6, 0.6 tan 10°)
    end = np.array([0.6, 0.6 * np.tan(np.radians(10))])
    assert np.min(np.linalg.norm(x[:, :2], axis=1)) < 1e-12
    assert np.min(np.linalg.norm(x[:, :2] - end, axis=1)) < 1e-12


def test_bad_parameters():
    with pytest.raises(ValueError, match="h must be a positive"):
        meshes.rectangle(1, 1, -0.1)
    with pytest.raises(ValueError, match="cell must be one of"):
        meshes.rectangle(1, 1, 0.5, cell="hex")


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="file written by one process")
def test_read_msh_keeps_names(tmp_path):
    import gmsh

    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("u")
    gmsh.model.occ.addRectangle(0, 0, 0, 2, 1)
    gmsh.model.occ.synchronize()
    curves = [c for _, c in gmsh.model.getEntities(1)]
    gmsh.model.addPhysicalGroup(1, curves[:1], 7)
    gmsh.model.setPhysicalName(1, 7, "wall")
    gmsh.model.addPhysicalGroup(2, [1], 3)
    gmsh.model.setPhysicalName(2, 3, "body")
    gmsh.option.setNumber("Mesh.CharacteristicLengthMax", 0.5)
    gmsh.model.mesh.generate(2)
    gmsh.write(str(tmp_path / "u.msh"))
    gmsh.finalize()
    sm = meshes.read_mesh(tmp_path / "u.msh")
    assert sm.boundaries == {"wall": 7} and sm.subdomains == {"body": 3}
    assert sm.gdim == 2 and len(sm.facets("wall")) > 0
    with pytest.raises(ValueError, match="does not exist"):
        meshes.read_mesh(tmp_path / "nope.msh")


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="file written by one process")
def test_read_meshio_format_keeps_names(tmp_path):
    import meshio

    pts = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
    cells = [("triangle", np.array([[0, 1, 2], [0, 2, 3]])), ("line", np.array([[0, 1]]))]
    m = meshio.Mesh(pts, cells, cell_sets={"solid": [np.array([0, 1]), np.array([], int)],
                                           "base": [np.array([], int), np.array([0])]})
    path = tmp_path / "sq.inp"
    meshio.write(path, m)
    sm = meshes.read_mesh(path, gdim=2)
    assert set(sm.boundaries) == {"base"} and set(sm.subdomains) == {"solid"}
    assert len(sm.facets("base")) == 1
