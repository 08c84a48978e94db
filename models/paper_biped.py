"""The paper's robot: Kang, Park, Yim (2005), Table 1 and Fig. 2.

Numbers from Table 1 (length, mass, inertia of bodies 1-7). Where the paper is silent the
project's conventions (``docs/conventions.md``) fill in: centres of mass at mid-link, hips at the bottom of
the trunk, the foot link from the ankle straight down to a 0.20 m sole centred under the
ankle. The foot width is not in the paper (planar model); 0.10 m is chosen for the 3D contact
boxes of the MuJoCo check and has no effect on the planar planner.
"""

from walkgen.models.description import SIDE_PREFIX, SIDES, Link, PlanarBiped
from walkgen.models.root import PLANAR_BASE

PAPER_BIPED = PlanarBiped(
    name="paper_biped",
    trunk=Link("trunk", length=0.2, mass=10.0, inertia=1e-4),  # body 1
    thigh=Link("thigh", length=0.4, mass=5.0, inertia=1e-4),  # bodies 2, 5
    shank=Link("shank", length=0.4, mass=5.0, inertia=1e-4),  # bodies 3, 6
    foot=Link("foot", length=0.05, mass=3.0, inertia=1e-4),  # bodies 4, 7
    sole_length=0.20,  # docs/conventions.md
    foot_width=0.10,  # not in the paper: contact boxes only
    source="Kang, Park, Yim, KSME Int. J. 19(2), 2005, Table 1",
)

#: The paper biped's leg joints (its URDF's, ``models/robots/paper_biped.urdf``), in q order.
LEG_JOINTS = tuple(f"{SIDE_PREFIX[s]}_{j}" for s in SIDES for j in ("hip", "knee", "ankle"))
#: Its configuration vector's coordinates, which are also its plan.csv columns.
PLANAR_COORDINATES = (*PLANAR_BASE, *LEG_JOINTS)

# The replay's gains, armature and stabilizer settings are the robot file's [replay] table
# (models/robots/paper_biped.toml), as any robot's: one source, read by the robot file reader.
#: [N m] effort limits of the paper biped's drives, per leg joint (the paper gives none; the
#: MuJoCo replay saturates each actuator at its limit). Chosen from the robot's class, an electric
#: humanoid of 36 kg on 0.8 m legs, between two such robots with published limits: the Unitree G1
#: (33.3 kg, 0.64 m legs; hip pitch 88, knee 139, ankle pitch 35 N m), scaled by mass x leg length
#: (x 1.35: 119, 187, 47 N m), and the Unitree H1 (47 kg, 0.8 m legs; 200, 300, 40 N m), scaled
#: by mass (x 0.77: 153, 230, 31 N m). The ankle's 50 N m is 1.4 times what holds the whole weight
#: at the sole's tip (353 N x 0.10 m). The paper's walk (4 x 0.36 m) asks at most 0.75 of these
#: (hip 113 N m in the replay).
DEFAULT_EFFORT = {"hip": 150.0, "knee": 200.0, "ankle": 50.0}
