"""Control laws, one axis each and one file per law; the controllers (`qsmc.controllers`) compose them.

| file | law | [Z25] |
|---|---|---|
| `tsmc.py` | NTSM, `TSMCAxis` | eqs. 20-21 (z axis of the proposed controller; every axis of TSMC) |
| `statsmc.py` | super-twisting adaptive TSM, `STATSMCAxis` | eqs. 35-38 (x, y) |
| `stabatsmc.py` | super-twisting backstepping adaptive TSM, `STABATSMCAxis` | eqs. 41-55 (attitude) |
| `btsm.py` | backstepping integral TSM, `BTSMCAxis` | Section 4 (BTSMC baseline) |
| `aibs.py` | adaptive integral backstepping `AIBSAxis`, ABFNITSM `ABFNITSMAxis` | reconstruction of [J24] |

Each law declares `LAW_ID`, `PARAMS` and `STATE` for the compiled loop (docs/loop.md).
"""
