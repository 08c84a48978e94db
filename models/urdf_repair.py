"""URDF defects found before the tools trip on them, and repaired where the robot file asks.

* **Inertias** (:func:`bad_inertias`): a link with mass whose inertia tensor is not positive
  definite (zero, or an eigenvalue at or below :data:`MIN_EIGENVALUE`) is a point mass that MuJoCo
  refuses ("inertia must have positive eigenvalues"). The robot file names such links with their
  tensor, unless ``[urdf] repair_inertia`` says how to replace it (:func:`repair_inertias`):

  - ``"geometry"``: the inertia of the link's collision geometry (box, cylinder, sphere or mesh;
    meshes through MuJoCo's own computation), taken as a uniform solid of the link's mass, about
    the geometry's centre, expressed in the link's ``<inertial>`` axes;
  - ``"twin"``: the tensor of the link's mirror twin (``left`` <-> ``right``, ``l_`` <-> ``r_``,
    a leading ``L`` <-> ``R``), reflected through the robot's sagittal (x-z) plane:
    I_xy and I_yz change sign.

* **Empty textures** (:func:`drop_empty_textures`): ``<texture />`` without a ``filename`` is
  legal URDF that Rerun refuses ("missing field `filename`"); it says nothing and is dropped.
* **Mesh paths** (:func:`absolute_meshes`): every mesh ``filename`` rewritten to the file it
  means (``package://`` in the robot's package folders, relative paths from the URDF's folder),
  so a copy of the text read from another folder finds the same meshes.
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

#: [kg m^2] smallest principal moment of a link with mass; MuJoCo's own bound is 1e-15.
MIN_EIGENVALUE = 1e-12
REPAIRS = ("geometry", "twin")
_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


@dataclass(frozen=True)
class BadInertia:
    """A link with mass and an inertia tensor that is not positive definite."""

    link: str
    mass: float  #: [kg]
    tensor: np.ndarray  #: (3, 3) [kg m^2], in the ``<inertial>`` frame
    unrepaired: str | None = None  #: why ``repair_inertia = "geometry"`` could not repair it, if it was asked

    def describe(self) -> str:
        t = self.tensor
        eig = np.linalg.eigvalsh(t)
        return (f"link {self.link!r} ({self.mass:g} kg) has inertia ixx={t[0, 0]:g} ixy={t[0, 1]:g} ixz={t[0, 2]:g} "
                f"iyy={t[1, 1]:g} iyz={t[1, 2]:g} izz={t[2, 2]:g} (eigenvalues {', '.join(f'{e:.3g}' for e in eig)})"
                + (f", not repaired from its geometry: {self.unrepaired}" if self.unrepaired else ""))


def _tensor(inertia: ET.Element) -> np.ndarray:
    v = {k: float(inertia.get(k, 0.0)) for k in _INERTIA_KEYS}
    return np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]], [v["ixz"], v["iyz"], v["izz"]]])


def _set_tensor(inertia: ET.Element, t: np.ndarray) -> None:
    for k, (i, j) in zip(_INERTIA_KEYS, ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))):
        inertia.set(k, f"{t[i, j]:.12g}")


def moving_links(root: ET.Element, model) -> set:
    """The links of ``root`` that are bodies of their own in MuJoCo and Pinocchio: the root link and
    every child of a joint that moves, whose inertia with its fixed children's (Pinocchio's
    ``model.inertias``, the free-flyer ``model``) has mass and is not positive definite. A link fixed
    to another is merged into it by both, so its own tensor may be zero."""
    child = {j.get("name"): j.find("child").get("link") for j in root.findall("joint")}
    children = set(child.values())
    root_link = next(link.get("name") for link in root.findall("link") if link.get("name") not in children)
    out = set()
    for j in range(1, model.njoints):
        inertia = model.inertias[j]
        if inertia.mass > 0 and np.linalg.eigvalsh(inertia.inertia)[0] <= MIN_EIGENVALUE:
            out.add(root_link if j == 1 else child.get(model.names[j]))
    # MuJoCo reads a tensor with a product of inertia as given (fullinertia) and checks it before it
    # merges a fixed link: a link with off-diagonal terms and no positive definite tensor is refused
    # even where it is merged (iCub's l_ankle_2: ixz = 1.4e-20, the rest 0; named only after a first
    # round of repairs before). A diagonal tensor of zeros is merged in silence (Talos's ft links).
    for bad in bad_inertias(root):
        if np.any(bad.tensor[np.triu_indices(3, 1)] != 0.0):
            out.add(bad.link)
    return out


def bad_inertias(root: ET.Element, links: set | None = None) -> list[BadInertia]:
    """Links of the URDF ``root`` (among ``links``, if given) with mass > 0 and an inertia tensor that
    is not positive definite."""
    out = []
    for link in root.findall("link"):
        if links is not None and link.get("name") not in links:
            continue
        inertial = link.find("inertial")
        if inertial is None or inertial.find("mass") is None:
            continue
        mass = float(inertial.find("mass").get("value", 0.0))
        inertia = inertial.find("inertia")
        tensor = _tensor(inertia) if inertia is not None else np.zeros((3, 3))
        if mass > 0 and np.linalg.eigvalsh(tensor)[0] <= MIN_EIGENVALUE:
            out.append(BadInertia(link.get("name"), mass, tensor))
    return out


def _origin_rotation(element: ET.Element | None) -> tuple[np.ndarray, np.ndarray]:
    origin = None if element is None else element.find("origin")

    def vector(key: str) -> np.ndarray:
        text = None if origin is None else origin.get(key)
        return np.array([float(v) for v in text.split()]) if text else np.zeros(3)

    return vector("xyz"), pin.rpy.rpyToMatrix(*vector("rpy"))


def _shape_inertia(geometry: ET.Element, mass: float, resolve_uri) -> np.ndarray | None:
    """(3, 3) inertia [kg m^2] of a uniform solid of ``mass`` shaped as ``geometry``, about its centre
    in the geometry's frame; None for a shape it cannot read."""
    shape = next(iter(geometry), None)
    if shape is None:
        return None
    if shape.tag == "box":
        a, b, c = (float(v) for v in shape.get("size").split())
        return mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    if shape.tag == "cylinder":
        r, h = float(shape.get("radius")), float(shape.get("length"))
        side = mass * (3 * r * r + h * h) / 12.0
        return np.diag([side, side, mass * r * r / 2.0])
    if shape.tag == "sphere":
        r = float(shape.get("radius"))
        return np.eye(3) * (2.0 / 5.0 * mass * r * r)
    if shape.tag == "mesh":
        import mujoco  # lazily: only a mesh needs it

        path = Path(resolve_uri(shape.get("filename")))
        scale = [float(v) for v in shape.get("scale", "1 1 1").split()]
        spec = mujoco.MjSpec()
        spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_TRUE
        mesh = spec.add_mesh()
        mesh.name, mesh.file, mesh.scale = "shape", str(path), scale
        body = spec.worldbody.add_body()
        body.add_freejoint()
        geom = body.add_geom()
        geom.type, geom.meshname, geom.mass = mujoco.mjtGeom.mjGEOM_MESH, "shape", mass
        try:
            m = spec.compile()
        except ValueError:
            return None
        # MuJoCo places the body's inertia frame at the mesh's centroid, along its principal axes.
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, m.body_iquat[1])
        R = R.reshape(3, 3)
        return R @ np.diag(m.body_inertia[1]) @ R.T
    return None


def _twin(name: str) -> list[str]:
    pairs = [("left", "right"), ("Left", "Right"), ("LEFT", "RIGHT")]
    out = []
    for a, b in pairs:
        if a in name:
            out.append(name.replace(a, b))
        if b in name:
            out.append(name.replace(b, a))
    for a, b in (("l_", "r_"), ("L", "R")):
        if name.startswith(a):
            out.append(b + name[len(a):])
        if name.startswith(b):
            out.append(a + name[len(b):])
    return out


def repair_inertias(root: ET.Element, how: str, resolve_uri, only: set | None = None, placements: dict | None = None
                     ) -> tuple[list[str], list[BadInertia]]:
    """Replace the bad inertias of ``root`` (in place; of the links ``only``, if given) by ``how``
    (:data:`REPAIRS`); returns (one line per link repaired, the links it could not repair).

    ``placements`` (link -> ``pin.SE3`` in the world, every joint at zero, where the two sides are
    mirror images) is needed by ``"twin"``: the twin's tensor is turned into the world, reflected
    through the plane half-way between the two links (normal along the line joining them) and
    turned back into the link's inertial frame."""
    done, left = [], []
    links = {link.get("name"): link for link in root.findall("link")}
    good = {n: t for n, t in ((n, lk.find("inertial/inertia")) for n, lk in links.items()) if t is not None}
    bad_names = {b.link for b in bad_inertias(root)}
    for bad in bad_inertias(root, only):
        link = links[bad.link]
        inertial = link.find("inertial")
        tensor, unrepaired = None, None  # (unrepaired: why "geometry" could not repair it)
        if how == "geometry":
            unread = []  # the collision shapes it could not read
            for collision in link.findall("collision"):
                geometry = collision.find("geometry")
                shape = None if geometry is None else _shape_inertia(geometry, bad.mass, resolve_uri)
                if shape is not None:
                    _, Rg = _origin_rotation(collision)
                    _, Ri = _origin_rotation(inertial)
                    tensor = Ri.T @ (Rg @ shape @ Rg.T) @ Ri
                    source = f"its collision {next(iter(geometry)).tag}"
                    break
                first = None if geometry is None else next(iter(geometry), None)
                unread.append("an empty <geometry>" if first is None else
                              f"the mesh {Path(first.get('filename', '')).name!r}, which MuJoCo cannot read"
                              if first.tag == "mesh" else f"a <{first.tag}>")
            if tensor is None:
                unrepaired = ("it has no collision geometry" if not unread else
                              "its collision geometry is " + ", ".join(unread))
        else:
            twin = next((t for t in _twin(bad.link) if t in good and t not in bad_names), None)
            if twin is not None and placements and bad.link in placements and twin in placements:
                tensor = _mirrored(links, placements, twin, bad.link)
                source = f"its twin {twin!r}, mirrored"
        if tensor is None:
            left.append(dataclasses.replace(bad, unrepaired=unrepaired))
            continue
        inertia = inertial.find("inertia")
        if inertia is None:
            inertia = ET.SubElement(inertial, "inertia")
        _set_tensor(inertia, tensor)
        eig = np.linalg.eigvalsh(tensor)
        done.append(f"inertia of link {bad.link!r} ({bad.mass:g} kg) repaired from {source}: principal moments "
                    f"{', '.join(f'{e:.3g}' for e in eig)} kg m^2")
    return done, left


def _mirrored(links: dict, placements: dict, twin: str, link: str) -> np.ndarray | None:
    """The inertia tensor of ``twin`` reflected onto ``link``, in ``link``'s inertial frame."""
    normal = placements[link].translation - placements[twin].translation
    if np.linalg.norm(normal) < 1e-9:
        return None
    normal = normal / np.linalg.norm(normal)
    S = np.eye(3) - 2.0 * np.outer(normal, normal)
    R_twin = placements[twin].rotation @ _origin_rotation(links[twin].find("inertial"))[1]
    R_link = placements[link].rotation @ _origin_rotation(links[link].find("inertial"))[1]
    world = S @ (R_twin @ _tensor(links[twin].find("inertial/inertia")) @ R_twin.T) @ S
    return R_link.T @ world @ R_link


def drop_empty_textures(root: ET.Element) -> int:
    """Remove every ``<texture>`` without a ``filename`` (in place); returns how many."""
    n = 0
    for parent in root.iter():
        for texture in parent.findall("texture"):
            if not texture.get("filename"):
                parent.remove(texture)
                n += 1
    return n


def absolute_meshes(root: ET.Element, resolve_uri) -> None:
    """Every mesh ``filename`` of ``root`` as the absolute path ``resolve_uri`` gives (in place)."""
    for element in root.iter():
        if element.get("filename") is not None and element.tag in ("mesh", "texture"):
            element.set("filename", str(Path(resolve_uri(element.get("filename"))).resolve()))
