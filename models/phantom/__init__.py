"""Parametric scoliotic spine phantom: vertebrae, soft tissue, skin and ground truth.

**Patient frame P** (used by every part of SonoSpine that talks about the patient): origin on the midline at
the L5 spinous-process tip; x to the patient's RIGHT, y CRANIAL (towards the head), z POSTERIOR (out of the
back, towards the probe). The patient lies prone; the skin is a height field z = skin(x, y). ``truth.json``
and the spec are in millimetres; the methods the robot side uses (``Phantom.skin_height_m``,
``Phantom.skin_normal``, ``contact_stiffness_n_m``, ``contact_damping_n_s_m``) and ``skin.obj`` are SI.

Use::

    spec = load_spec(Path("spec.json"))      # or parse_spec(dict); bad input -> SpecError naming the field
    phantom = build_phantom(spec)            # deterministic
    phantom.save(Path("out/phantom"))        # spec.json, truth.json, skin.obj, ...
    phantom = load_phantom(Path("out/phantom"))
"""

from models.phantom.phantom import Phantom, Vertebra, build_phantom, load_phantom
from models.phantom.spec import SPEC_SCHEMA, CurveSpec, LevelRange, PhantomSpec, load_spec, parse_spec
from models.phantom.tissue import ContactModel, TissueLayers
from models.phantom.truth import TRUTH_SCHEMA, Truth

__all__ = [
    "SPEC_SCHEMA",
    "TRUTH_SCHEMA",
    "ContactModel",
    "CurveSpec",
    "LevelRange",
    "Phantom",
    "PhantomSpec",
    "TissueLayers",
    "Truth",
    "Vertebra",
    "build_phantom",
    "load_phantom",
    "load_spec",
    "parse_spec",
]
