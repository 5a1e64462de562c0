"""The held-out objects suite: a fixed, seeded set of objects no policy trained on, by family.

Each object is an MJCF file written from draws wider than any training range (`FAMILIES`),
replayed from `STARTS` random starts in CPU MuJoCo and, optionally, in batched MJX. Its geoms
take precedence in their contacts (`priority="1"`), so the drawn friction is the grip's and the
table's: without it MuJoCo would take the larger of the object's and the pad's (1). The other
contact settings are the finger pads' (condim 4, torsional 0.02, rolling 0.0001).
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
from pathlib import Path
from typing import Any, Callable

import numpy as np

from mjx_grasp import evaluation
from mjx_grasp.config import override
from mjx_grasp.policy_file import NumpyPolicy

#: The suite's seed: the same objects in every run.
SEED = 2026
PER_FAMILY = 4
#: Random starts per object (seeds 0..STARTS-1): joint noise up to 2% of each joint's range, the
#: object anywhere within +-2 cm of the nominal start and turned up to +-45 degrees about z.
STARTS = 20
START = {"joint_noise": 0.02, "object_xy_range": (0.02, 0.02), "object_yaw_range": math.pi / 4}
MASS_KG = (0.04, 0.4)
FRICTION = (0.5, 1.2)
#: Per family, the uniform ranges of its dimensions in metres. "width" is across the fingers
#: (at most 6 cm, so that it fits the 8 cm opening turned 45 degrees where it has corners).
FAMILIES: dict[str, dict[str, tuple[float, float]]] = {
    "box": {"width": (0.035, 0.05), "depth": (0.035, 0.05), "height": (0.035, 0.08)},
    "cylinder": {"width": (0.035, 0.07), "height": (0.035, 0.08)},  # standing; width = diameter
    "cylinder lying": {"width": (0.035, 0.06), "length": (0.05, 0.08)},  # along x
    "sphere": {"width": (0.035, 0.07)},
    "capsule": {"width": (0.035, 0.06), "height": (0.06, 0.08)},  # standing, caps included
    "tool": {"width": (0.03, 0.045), "length": (0.06, 0.1)},  # a handle and a thin shaft along x
}


@dataclasses.dataclass(frozen=True)
class HeldOutObject:
    family: str
    name: str
    dims: dict[str, float]  # metres
    mass: float  # kg
    friction: float

    def geoms(self) -> tuple[float, list[str]]:
        """(the body's rest height, its geoms as MJCF elements, attributes after the type)."""
        d, c = self.dims, 'contype="0" conaffinity="3"'
        contact = (f'{c} condim="4" priority="1" friction="{self.friction:.4f} 0.02 0.0001"')
        r = d["width"] / 2
        if self.family == "box":
            sx, sy, sz = d["depth"] / 2, r, d["height"] / 2
            return sz, [f'type="box" size="{sx:.4f} {sy:.4f} {sz:.4f}" mass="{self.mass:.4f}" {contact}']
        if self.family == "cylinder":
            h = d["height"] / 2
            return h, [f'type="cylinder" size="{r:.4f} {h:.4f}" mass="{self.mass:.4f}" {contact}']
        if self.family == "cylinder lying":
            x = d["length"] / 2
            return r, [f'type="cylinder" fromto="{-x:.4f} 0 0 {x:.4f} 0 0" size="{r:.4f}" '
                       f'mass="{self.mass:.4f}" {contact}']
        if self.family == "sphere":
            return r, [f'type="sphere" size="{r:.4f}" mass="{self.mass:.4f}" {contact}']
        if self.family == "capsule":
            half = d["height"] / 2 - r
            return d["height"] / 2, [f'type="capsule" size="{r:.4f} {half:.4f}" '
                                     f'mass="{self.mass:.4f}" {contact}']
        # tool: the handle (2/3 of the mass) centred on the body origin, the shaft beyond it
        x, shaft_r = d["length"] / 2, 0.004
        return r, [f'type="capsule" fromto="{-x:.4f} 0 0 {x:.4f} 0 0" size="{r:.4f}" '
                   f'mass="{self.mass * 2 / 3:.4f}" {contact}',
                   f'type="capsule" fromto="{x:.4f} 0 {shaft_r - r:.4f} {2 * x:.4f} 0 '
                   f'{shaft_r - r:.4f}" size="{shaft_r}" mass="{self.mass / 3:.4f}" {contact}']

    def xml(self) -> str:
        z, geoms = self.geoms()
        body = "\n".join(f'      <geom name="part{i}" {g}/>' for i, g in enumerate(geoms))
        return (f'<mujoco model="{self.name}">\n  <worldbody>\n'
                f'    <body name="object" pos="0 0 {z:.4f}">\n      <freejoint/>\n{body}\n'
                f'    </body>\n  </worldbody>\n</mujoco>\n')


def held_out_objects(seed: int = SEED, per_family: int = PER_FAMILY) -> list[HeldOutObject]:
    """The suite's objects: `per_family` of each family, drawn from `seed`."""
    rng = np.random.default_rng(seed)
    objects = []
    for family, ranges in FAMILIES.items():
        for k in range(per_family):
            dims = {name: float(rng.uniform(*span)) for name, span in ranges.items()}
            objects.append(HeldOutObject(family, f"{family.replace(' ', '_')}_{k}", dims,
                                         float(rng.uniform(*MASS_KG)),
                                         float(rng.uniform(*FRICTION))))
    return objects


def run(policy: NumpyPolicy, with_mjx: bool = False, starts: int | None = None,
        per_family: int | None = None,
        progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Every held-out object from `starts` (default STARTS) random starts in CPU MuJoCo (and
    MJX): per object and per family, successes and rates."""
    starts = STARTS if starts is None else starts
    per_family = PER_FAMILY if per_family is None else per_family
    config0 = evaluation.saved_task_config(policy)
    rows, programs = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for obj in held_out_objects(per_family=per_family):
            if progress:
                progress(obj.name)
            path = Path(tmp) / f"{obj.name}.xml"
            path.write_text(obj.xml())
            config = override(config0, {"object_xml": str(path), "objects": (),
                                        "object_offset": (0.0, 0.0), **START})
            seeds = range(starts)
            cpu = [t.success for t in evaluation.replay(policy, config, seeds)]
            row = {"family": obj.family, "object": obj.name, "dims_m": obj.dims,
                   "mass_kg": obj.mass, "friction": obj.friction, "trials": starts,
                   "cpu_successes": int(sum(cpu))}
            if with_mjx:
                row["mjx_successes"] = int(evaluation.mjx_replay(policy, config, seeds,
                                                                 programs)["success"].sum())
            rows.append(row)
    return {"seed": SEED, "starts_per_object": starts, "start": START, "objects": rows,
            "families": by_family(rows)}


def by_family(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per family: trials and successes summed over its objects, with the CPU-MJX gap."""
    families = []
    for family in dict.fromkeys(r["family"] for r in rows):
        mine = [r for r in rows if r["family"] == family]
        n = sum(r["trials"] for r in mine)
        out = {"family": family, "objects": len(mine), "trials": n,
               "cpu_successes": sum(r["cpu_successes"] for r in mine)}
        out["cpu_rate"] = out["cpu_successes"] / n
        if all("mjx_successes" in r for r in mine):
            out["mjx_successes"] = sum(r["mjx_successes"] for r in mine)
            out["mjx_rate"] = out["mjx_successes"] / n
            out["gap_points"] = 100 * (out["mjx_rate"] - out["cpu_rate"])
        families.append(out)
    return families


def format_table(result: dict[str, Any]) -> str:
    """The per-family table as Markdown."""
    with_mjx = all("mjx_rate" in f for f in result["families"])
    head = "| family | objects | CPU MuJoCo |" + (" MJX | MJX - CPU |" if with_mjx else "")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for f in result["families"]:
        line = f"| {f['family']} | {f['objects']} | {f['cpu_successes']}/{f['trials']} |"
        if with_mjx:
            line += f" {f['mjx_successes']}/{f['trials']} | {f['gap_points']:+.0f} points |"
        lines.append(line)
    lines.append(f"\nHeld-out objects (seed {result['seed']}), each from {result['starts_per_object']} random starts: "
                 "joint noise 2%, object +-2 cm and +-45 degrees; masses 40-400 g, friction "
                 "0.5-1.2 (mjx_grasp/suite.py).")
    return "\n".join(lines)
