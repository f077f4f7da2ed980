"""The defaults of the paper's procedure, defined once (the CLI, build_som, CaptureSettings and manipulate use these)."""
from __future__ import annotations

#: Map cell size in metres (the paper's 5 cm).
RESOLUTION = 0.05
#: Objects are components of ``p_c >= TAU`` (manipulate), of at least ``MIN_AREA_CELLS`` cells.
TAU = 0.5
MIN_AREA_CELLS = 16
#: The height band of DESIGN.md above the floor: points above ``H_MAX`` are not projected; above
#: ``H_OBSTACLE`` they vote for their class.
H_MAX = 1.5
H_OBSTACLE = 0.2
#: The agent (Habitat's NavMeshSettings defaults): height, radius, step and slope it can climb.
AGENT_HEIGHT = 1.5
AGENT_RADIUS = 0.1
MAX_CLIMB = 0.2
MAX_SLOPE_DEG = 45.0
#: The capture camera.
CAMERA_HEIGHT = 1.25
HFOV = 90.0
IMAGE_SIZE = (128, 128)
MAX_DEPTH = 10.0
#: The paper's time budget T, in agent steps.
TIME_BUDGET = 1000
#: The agents' sensors: the reach of the map they make (the paper's 2.5 m local map; the depth camera's
#: projection range), and the depth camera's image side (pixels) and noise model.
SENSOR_RANGE = 2.5
DEPTH_IMAGE_SIZE = 128
DEPTH_NOISE = "none"
#: The ray engines by name (somgen.capture.engines): in the order ``auto`` tries them, then those taken only
#: when named (their maps depend on the CPU). The CLI's ``--engine`` offers ``auto`` and these.
RAY_ENGINES = ("warp", "embree-packet", "embree", "open3d")
OPT_IN_ENGINES = ("embree-native",)
