"""The driver's and the emulator's MX-28 control tables were written independently from the e-manual;
they must agree on every register both know (address, size, sign, access, EEPROM/RAM), the model numbers
and the baud-rate codes (the emulator holds the exact 1.0 rates, the driver the nominal ones)."""

import pytest

from drivers import control_table as drv
from sim_backend import control_table as emu


def _snake(name: str) -> str:
    return name.lower().replace(" ", "_")


@pytest.mark.parametrize(
    ("protocol", "d", "e"), [(2, drv.MX28_P2, emu.MX28_P2), (1, drv.MX28_P1, emu.MX28_P1)]
)
def test_tables_agree(protocol: int, d: drv.ControlTable, e: emu.ControlTable) -> None:
    by_name = {_snake(r.name): r for r in e.registers}
    assert set(d.registers) <= set(by_name), "the driver uses registers the emulator does not have"
    assert d.model_number == e.model_number
    for name, a in d.registers.items():
        b = by_name[name]
        assert (a.address, a.size) == (b.addr, b.size), name
        assert a.writable == b.writable, name
        assert (a.area is drv.Area.EEPROM) == (b.addr < e.eeprom_end), name
        if a.encoding is not drv.Encoding.BIT10:
            assert (a.encoding is drv.Encoding.TWOS) == b.signed, name
    for code, bps in d.baud_codes.items():
        assert emu.baud_from_code(protocol, code) == pytest.approx(bps, rel=0.03), code
