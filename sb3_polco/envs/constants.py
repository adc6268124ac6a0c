"""Object ids, colours, actions and the Hazard World grid geometry.

Object ids follow MiniGrid's ``OBJECT_TO_IDX`` (``lava`` = 9) and add the two
hazards of the original benchmark, ``grass`` = 11 and ``water`` = 12.
"""

from __future__ import annotations

import numpy as np

# --- object ids (MiniGrid encoding, channel 0 of the observation) -------------
UNSEEN = 0
EMPTY = 1
WALL = 2
KEY = 5
BALL = 6
BOX = 7
LAVA = 9
GRASS = 11
WATER = 12
MAX_OBJECT_ID = 12

# --- colour ids (MiniGrid ``COLOR_TO_IDX``, channel 1) ------------------------
RED, GREEN, BLUE, PURPLE, YELLOW, GREY = range(6)
MAX_COLOR_ID = GREY
MAX_STATE_ID = 2  # MiniGrid's door states (open/closed/locked); always 0 here

#: object id -> (type, colour, state) as it appears in the 7x7x3 observation.
ENCODING = {
    UNSEEN: (UNSEEN, 0, 0),
    EMPTY: (EMPTY, 0, 0),
    WALL: (WALL, GREY, 0),
    KEY: (KEY, YELLOW, 0),
    BALL: (BALL, BLUE, 0),
    BOX: (BOX, PURPLE, 0),
    LAVA: (LAVA, RED, 0),
    GRASS: (GRASS, GREEN, 0),
    WATER: (WATER, BLUE, 0),
}
#: lookup table (object id -> encoded triple) used by the batched observation code.
ENCODING_TABLE = np.zeros((MAX_OBJECT_ID + 1, 3), dtype=np.uint8)
for _obj, _triple in ENCODING.items():
    ENCODING_TABLE[_obj] = _triple

HAZARDS = {"lava": LAVA, "grass": GRASS, "water": WATER}  # the order of sb3_polco.constraints.ENTITIES
HAZARD_NAMES = {v: k for k, v in HAZARDS.items()}
REWARD_OBJECTS = {BALL: 1.0, BOX: 2.0, KEY: 3.0}
OBJECT_NAMES = {EMPTY: "empty", WALL: "wall", KEY: "key", BALL: "ball", BOX: "box", **HAZARD_NAMES}

# --- actions ------------------------------------------------------------------
TURN_LEFT, TURN_RIGHT, FORWARD, PICKUP = range(4)
ACTION_NAMES = ("turn left", "turn right", "forward", "pickup")

# --- geometry -----------------------------------------------------------------
GRID_SIZE = 13  # including the outer wall
VIEW_SIZE = 7
AGENT_VIEW_POS = (3, 6)  # (x, y) of the agent inside its own view
MAX_EPISODE_STEPS = 200

#: direction -> unit vector (x, y), MiniGrid's DIR_TO_VEC: 0 right, 1 down, 2 left, 3 up.
DIR_TO_VEC = np.array([(1, 0), (0, 1), (-1, 0), (0, -1)], dtype=np.int64)
