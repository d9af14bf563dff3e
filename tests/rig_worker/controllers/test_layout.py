"""The shared parameter / state vectors: no two named slots overlap and every slot fits its vector."""

from __future__ import annotations

import pytest

from rig_worker.controllers import layout as L
from rig_worker.controllers.identifier import MAX_DELAY

# named multi-entry slots and their widths (everything else in layout is one entry wide)
WIDTHS = {
    "CS_THETA": 3, "BS_G1": 3, "BS_LO": 3, "BS_HI": 3, "BSS_CORR": 3, "IDS_Z": 15,
    "IDS_UHIST": MAX_DELAY + 1, "IDS_P": 9, "BS_PF_B0": 5, "BSS_PF_Z": 2,
    **{name: L.ID_FILT_SIZE for name in ("ID_F_DPL", "ID_F_PL", "ID_F_DX", "ID_F_Q", "ID_F_SPOOL")},
}  # fmt: skip
SHADOWED = {"BS_G2", "BS_G3"}  # entries of BS_G1's slot named for readability


def _slots(prefixes: tuple[str, ...]) -> dict[str, range]:
    out = {}
    for name in dir(L):
        if name.startswith(prefixes) and name not in SHADOWED and isinstance(getattr(L, name), int):
            if name in ("ID_FILT_SIZE",):
                continue
            start = getattr(L, name)
            out[name] = range(start, start + WIDTHS.get(name, 1))
    return out


@pytest.mark.parametrize(
    ("kind", "prefixes", "size"),
    [
        ("pid params", ("CP_", "PID_"), L.CP_SIZE),
        ("pid state", ("CS_", "PIDS_"), L.CS_SIZE),
        ("backstepping params", ("CP_", "BS_", "ID_"), L.CP_SIZE),
        ("backstepping state", ("CS_", "BSS_", "IDS_"), L.CS_SIZE),
    ],
)
def test_slots_do_not_overlap_and_fit(kind: str, prefixes: tuple[str, ...], size: int) -> None:
    slots = _slots(prefixes)
    slots.pop("CP_SIZE", None)
    slots.pop("CS_SIZE", None)
    owner: dict[int, str] = {}
    for name, idx in slots.items():
        assert idx.stop <= size, f"{kind}: {name} {idx} does not fit in {size}"
        for i in idx:
            assert i not in owner, f"{kind}: {name} and {owner[i]} share index {i}"
            owner[i] = name
