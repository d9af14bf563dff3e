"""The UDP rig link (docs/rig-link.md): frames, the worker's real-time loop pieces, the rig emulator's PLC rules.

`protocol` uses the standard library only (struct, zlib), so a small process can speak the link
without numpy or numba (the watchdog kill test and benchmark use that).
"""
