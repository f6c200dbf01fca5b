"""[materials.<group>] in case files: per-group properties mixed into pair models."""
from pathlib import Path

import numpy as np
import pytest

from seepdem.io import case as C

CASES = Path(__file__).resolve().parents[2] / "cases"
CONTACTS = """[[contacts]]                 # every pair, walls included
normal = { model = "linear", kn = 1e5, kratio = 2.0 }
damping = { model = "viscous", normal = 0.2 }
tangential = { model = "linear", friction = 0.5 }
"""


def case_text(materials: str, contacts: str = "") -> str:
    text = (CASES / "validation" / "settle_column.toml").read_text()
    assert CONTACTS in text
    return text.replace(CONTACTS, contacts + materials)


def load(tmp_path, text):
    p = tmp_path / "c.toml"
    p.write_text(text)
    return C.load_case(p)[0]


MATS = """
[materials.small]
kn = 2e5
friction = 0.3
restitution = 0.5

[materials.big]
kn = 6e5
friction = 0.6
restitution = 0.5

[materials.wall]
kn = 1e6
friction = 0.1
restitution = 0.5
"""


def test_materials_replace_contacts_and_mix(tmp_path):
    case = load(tmp_path, case_text(MATS))
    built = C.build_case(case, threads=1)
    m = built.model
    sb = m.pair_model("small", "big")
    assert sb.normal.kn == pytest.approx(2e5 * 6e5 / 8e5)
    assert sb.tangential.friction == 0.3
    assert m.pair_model("big", "wall").normal.kn == pytest.approx(6e5 * 1e6 / 1.6e6)
    assert m.pair_model("wall", "small").tangential.friction == 0.1


def test_a_named_pair_overrides_the_mix(tmp_path):
    named = CONTACTS.replace("[[contacts]]                 # every pair, walls included",
                             '[[contacts]]\nbetween = ["small", "big"]')
    case = load(tmp_path, case_text(MATS, named))
    m = C.build_case(case, threads=1).model
    assert m.pair_model("small", "big").normal.kn == pytest.approx(1e5)
    assert m.pair_model("small", "small").normal.kn == pytest.approx(1e5)   # 2e5 in series with itself


@pytest.mark.parametrize("mats, match", [
    (MATS.replace("[materials.wall]", "[materials.wal]"), r"materials\.wal: group 'wal' is unknown; did you mean"),
    (MATS.split("[materials.wall]")[0], r"groups 'big' and 'wall' have no contact model: give \[materials.wall\]"),
    (MATS.replace("kn = 1e6", "young = 1e9\npoisson = 0.3"), r"no mixing rule between material of '\w+' \(\w+\) "
                                                           r"and '\w+'"),
    (MATS.replace("kn = 2e5", "kn = 2e5\nyoung = 1e9"), r"materials.small: Material: give either kn"),
    (MATS.replace("kn = 2e5", "kn = -2e5"), r"materials.small.kn = -200000.0"),
    (MATS.replace("friction = 0.3", "frictoin = 0.3"), r"materials.small.frictoin: unknown key; did you mean "
                                                      r"'friction'"),
])
def test_bad_materials_give_one_line_errors(tmp_path, mats, match):
    with pytest.raises(C.CaseError, match=match):
        load(tmp_path, case_text(mats))


def test_group_body_force_adds_to_gravity(tmp_path):
    """groups.<name>.body_force: a free ball of that group feels m (g + b), the others m g."""
    text = case_text(MATS).replace('[groups.small]\nradius = 0.001', '[groups.small]\nradius = 0.001\n'
                                   'body_force = [0.0, 0.0, -9.81]')
    m = C.build_case(load(tmp_path, text), threads=1).model
    c = m.contacts()
    touching = set(c["i1"].tolist()) | set(c["i2"][c["i2"] >= 0].tolist())
    free = np.array([i not in touching for i in range(len(m.balls))])
    small = m.balls.group == m.group_index("small")
    fz = m.balls.force[:, 2] / (m.balls.mass * 9.81)
    assert free[small].sum() > 10 and free[~small].sum() > 0
    assert np.allclose(fz[free & small], -2.0, rtol=1e-12)
    assert np.allclose(fz[free & ~small], -1.0, rtol=1e-12)


def test_override_of_an_absent_array_entry_names_the_count():
    with pytest.raises(C.CaseError, match=r"--set servos.0: no entry 0 \(the case has 0 \[\[servos\]\] tables\)"):
        C.load_case(CASES / "validation" / "settle_column.toml", overrides=["servos.0.stress=1e6"])
    case, _ = C.load_case(CASES / "goaf" / "goaf_small.toml", overrides=["servos.0.stress=2e6"])
    assert case["servos"][0]["stress"] == 2e6
