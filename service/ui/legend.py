"""The legend of the audit pages: what the variables and terms of a world's rules abbreviate
(thesis §7.3.1 and its list of abbreviations; docs/fuzzy.md's defaults; §4.6, §4.8.1 and §5.5.1
for the crisp mode's)."""

from __future__ import annotations

from dataclasses import dataclass

from service.core.knowledge.encoding import FeatureSpace

DISTANCE_TERMS = {
    "VF": "very far",
    "SF": "slightly far",
    "SC": "slightly close",
    "CL": "close",
    "VC": "very close",
}
FUZZY_GOAL_TERMS = {
    "LB": "left big (behind, on the left)",
    "LE": "left",
    "SL": "slightly left",
    "FR": "front",
    "SR": "slightly right",
    "RI": "right",
    "RB": "right big (behind, on the right)",
}
CRISP_GOAL_TERMS = {
    "N": "ahead",
    "NW": "ahead left",
    "W": "left",
    "SW": "behind left",
    "SE": "behind right",
    "E": "right",
    "NE": "ahead right",
    "north": "ahead",
    "n_west": "ahead left",
    "west": "left",
    "s_west": "behind left",
    "south": "behind",
    "s_east": "behind right",
    "east": "right",
    "n_east": "ahead right",
}
WALL_TERMS = {"LE": "the wall is on the left", "RI": "the wall is on the right"}


def sensor_states(threshold: int) -> dict[str, str]:
    """What a crisp rule's ``S3 is Y`` / ``N`` tests: the bare threshold (§4.8.1, 750 by
    default), not whether the sensor counted towards the world (above threshold + band)."""
    return {"Y": f"the reading is {threshold} or more", "N": f"below {threshold}"}


FUZZY_TURN_TERMS = {
    "TLB": "turn left big",
    "TLE": "turn left",
    "TSL": "turn slightly left",
    "TFW": "turn forward (go straight)",
    "TSR": "turn slightly right",
    "TRI": "turn right",
    "TRB": "turn right big",
}
CRISP_TURN_TERMS = {
    "F": "front",
    "FL": "front left",
    "L": "left",
    "BL": "back left",
    "BR": "back right",
    "R": "right",
    "FR": "front right",
}


@dataclass(frozen=True)
class LegendRow:
    """One variable (or the six sensors' alike) of a legend, and its terms with their meaning
    ("" for a term named by a knowledge base's own memberships)."""

    names: str
    meaning: str
    terms: tuple[tuple[str, str], ...]


def _terms(names: tuple[str, ...], meanings: dict[str, str]) -> tuple[tuple[str, str], ...]:
    return tuple((name, meanings.get(name, "")) for name in names)


def legend(space: FeatureSpace, world: int) -> list[LegendRow]:
    """The rows of ``world``'s legend: its sensors (w1..w4), GRL, WallLoc (w4) and the turn,
    each with the terms of this knowledge base in term order.

    >>> from service.core.knowledge import KBConfig
    >>> [row.names for row in legend(FeatureSpace(KBConfig()), 4)]
    ['D0 … D5', 'GRL', 'WallLoc', 'turn']
    >>> legend(FeatureSpace(KBConfig(mode="crisp")), 0)[1].terms[:2]
    (('F', 'front'), ('FL', 'front left'))
    """
    fuzzy = space.mode == "fuzzy"
    features = space.feature_names(world)
    rows = []
    sensors = [f for f in features if f in space.sensor_names]
    if sensors:
        first, last = sensors[0], sensors[-1]
        if fuzzy:
            meaning = "the distance of what IR sensor S0 (leftmost) … S5 senses"
        else:
            meaning = "IR sensor S0 (leftmost) … S5"
        # in term order; a knowledge base's own memberships may name one sensor's otherwise
        names = tuple(dict.fromkeys(t for f in sensors for t in space.domain(f)))
        states = DISTANCE_TERMS if fuzzy else sensor_states(space.config.crisp_threshold)
        terms = _terms(names, states)
        rows.append(LegendRow(f"{first} … {last}", meaning, terms))
    goal = FUZZY_GOAL_TERMS if fuzzy else CRISP_GOAL_TERMS
    rows.append(
        LegendRow(
            "GRL",
            "the goal's location relative to the robot (+ = left)",
            _terms(space.domain("GRL"), goal),
        )
    )
    if "WallLoc" in features:
        rows.append(
            LegendRow(
                "WallLoc",
                "the side of the wall followed (w4)",
                _terms(space.domain("WallLoc"), WALL_TERMS),
            )
        )
    rows.append(
        LegendRow(
            "turn",
            "the turn to take (θ)" if fuzzy else "the direction to move in",
            _terms(space.classes, FUZZY_TURN_TERMS if fuzzy else CRISP_TURN_TERMS),
        )
    )
    return rows
