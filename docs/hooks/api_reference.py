"""mkdocs hook: expand `<!-- jaxrot-api -->` in api.md into the full API reference.

The reference lists every name of `jaxrot.__all__`, grouped by the private module that
defines it (one module per concept), so it can never fall behind the exports.
`tests/test_api.py` checks the generated text.
"""

from __future__ import annotations

import importlib

PLACEHOLDER = "<!-- jaxrot-api -->"

# Section titles, in reading order; a module not listed here gets a section at the end.
# Modules with the same title share one section (in the order listed here).
SECTIONS = {
    "jaxrot._representations._linalg": "Linear algebra",
    "jaxrot._representations._so2": "SO(2)",
    "jaxrot._representations._elementary": "Elementary rotations",
    "jaxrot._representations._euler": "Euler angles",
    "jaxrot._representations._davenport": "Davenport angles",
    "jaxrot._representations._axis_angle": "Axis-angle and rotation vectors",
    "jaxrot._representations._mrp": "Modified Rodrigues parameters",
    "jaxrot._representations._vectors": "Rotations between directions",
    "jaxrot._representations._quaternion": "Quaternions",
    "jaxrot._representations._groups": "Rotation groups",
    "jaxrot._analysis._jacobian": "Jacobians, gimbal lock and SO(3) tangent maps",
    "jaxrot._analysis._kinematics": "Kinematics: angular velocity and rates",
    "jaxrot._fitting._closed_form": "Fitting rotations to points",
    "jaxrot._fitting._align": "Fitting rotations to points",
    "jaxrot._fitting._solve": "Fitting rotations to points",
    "jaxrot._fitting._status": "Fitting rotations to points",
    "jaxrot._fitting._degeneracy": "Fitting rotations to points",
    "jaxrot._lie._so3": "Lie groups: SO(3)",
    "jaxrot._lie._se3": "Lie groups: SE(3)",
    "jaxrot._lie._sim3": "Lie groups: Sim(3)",
    "jaxrot._lie._plane": "Lie groups: SO(2) and SE(2)",
    "jaxrot._objects._rotation": "Rotation objects",
    "jaxrot._objects._rigid_transform": "Rigid transforms",
    "jaxrot._manifold._averaging": "Rotation averaging",
    "jaxrot._manifold._synchronization": "Rotation synchronisation",
    "jaxrot._tools._detective": "Convention detective",
    "jaxrot._tools._interop": "Interop (SciPy, jaxlie)",
}


def api_markdown() -> str:
    """The markdown of the API reference: one `::: jaxrot.NAME` block per public name."""
    jaxrot = importlib.import_module("jaxrot")
    groups: dict[str, list[str]] = {}
    for name in jaxrot.__all__:
        module = getattr(getattr(jaxrot, name), "__module__", "jaxrot")
        groups.setdefault(module, []).append(name)
    order = [m for m in SECTIONS if m in groups] + sorted(m for m in groups if m not in SECTIONS)
    lines = []
    title = None
    for module in order:
        new_title = SECTIONS.get(
            module, module.removeprefix("jaxrot.").strip("_").replace("_", " ")
        )
        if new_title != title:
            title = new_title
            lines += [f"## {title}", ""]
        # Keep the module's own order (its source order), not the alphabetical __all__.
        mod = importlib.import_module(module)
        source_order = list(vars(mod))
        names = sorted(
            groups[module], key=lambda n: source_order.index(n) if n in source_order else 0
        )
        for name in names:
            lines += [f"::: jaxrot.{name}", ""]
    return "\n".join(lines)


def on_page_markdown(markdown, page, config, files):  # noqa: ARG001 - mkdocs signature
    if PLACEHOLDER in markdown:
        return markdown.replace(PLACEHOLDER, api_markdown())
    return markdown
