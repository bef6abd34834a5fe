#!/usr/bin/env python3
"""Decodes a candump log with cantools and a DBC file: the HIL suite's independent reader of
the bus (it shares no code with the project's codecs).

Usage: candump_decode.py FILE.dbc LOG [ID_HEX ...]
LOG: `candump -L` lines, "(1718000000.123456) vcan0 111#0190000000000000".
Only the given ids (default: every id in the DBC) are decoded.
Output: one line per frame, "T_UNIX ID_HEX NAME Signal=value ..." (physical values, scaling
applied); frames of ids the DBC does not know are skipped; a frame cantools cannot decode is
"T_UNIX ID_HEX ERROR reason" (the suite fails on it).
"""
import sys

import cantools


def main() -> int:
    db = cantools.database.load_file(sys.argv[1])
    wanted = {int(x, 16) for x in sys.argv[3:]} or {m.frame_id for m in db.messages}
    out = sys.stdout
    with open(sys.argv[2]) as log:
        for line in log:
            parts = line.split()
            if len(parts) < 3 or "#" not in parts[2]:
                continue
            t = parts[0].strip("()")
            id_hex, _, data_hex = parts[2].partition("#")
            can_id = int(id_hex, 16)
            if can_id not in wanted:
                continue
            try:
                msg = db.get_message_by_frame_id(can_id)
            except KeyError:
                continue
            data = bytes.fromhex(data_hex)
            try:
                sig = msg.decode(data, decode_choices=False, scaling=True)
            except Exception as e:  # reported, the suite fails on it
                reason = f"{type(e).__name__}: {e}".replace("\n", " ")
                out.write(f"{t} {can_id:03X} ERROR {reason}\n")
                continue
            fields = " ".join(f"{k}={float(v)!r}" for k, v in sorted(sig.items()))
            out.write(f"{t} {can_id:03X} {msg.name} {fields}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
