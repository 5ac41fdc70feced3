"""Write snakesense.dbc, the snakesense CAN protocol (docs/can.md) as a DBC file.

    python tools/make_dbc.py      # rewrites src/snakesense/data/snakesense.dbc

A DBC message has one CAN identifier, so the file has one message per kind and node:
4 kinds x 64 nodes = 256 messages, 0x100..0x1FF, all DLC 8, sent by NODE_k to HOST.
tests/test_can.py checks that the shipped file is what this script writes and that
cantools decodes it exactly as the C code (snakesense._core.can_pack) encodes.
"""

from __future__ import annotations

import sys
from pathlib import Path

NODES = 64
BITRATE = 1_000_000

# kind, first id, message comment, signals: (name, scale, unit, comment); then counter and status
KINDS = (
    ("euler", 0x100, "WT901 Euler angles, R = Rz(yaw) Ry(pitch) Rx(roll), sensor to world",
     (("roll_deg", "180/32768", "deg", "roll about x"), ("pitch_deg", "180/32768", "deg", "pitch about y"),
      ("yaw_deg", "180/32768", "deg", "yaw about z"))),
    ("quaternion", 0x140, "WT901 unit quaternion, sensor to world",
     (("qw", "1/32768", "", "w"), ("qx", "1/32768", "", "x"), ("qy", "1/32768", "", "y"),
      ("qz", "1/32768", "", "z"))),
    ("gyro", 0x180, "WT901 angular rate in the sensor's axes",
     (("rate_x_dps", "2000/32768", "deg/s", "about x"), ("rate_y_dps", "2000/32768", "deg/s", "about y"),
      ("rate_z_dps", "2000/32768", "deg/s", "about z"))),
    ("accel", 0x1C0, "WT901 acceleration in the sensor's axes",
     (("accel_x_g", "16/32768", "g", "along x"), ("accel_y_g", "16/32768", "g", "along y"),
      ("accel_z_g", "16/32768", "g", "along z"))),
)
SCALES = {"180/32768": 180 / 32768, "1/32768": 1 / 32768, "2000/32768": 2000 / 32768, "16/32768": 16 / 32768}
COUNTER_COMMENT = "sample counter, +1 per sample, wraps at 256"
STATUS_COMMENT = ("status bit flags: bit 0 (1) sensor timeout on the node, bit 1 (2) WT901 checksum errors "
                  "since the previous frame, bit 2 (4) bytes skipped to resynchronise since the previous frame")


def _number(x: float) -> str:
    """Shortest text that reads back as x exactly (the scales are exact binary fractions)."""
    return repr(float(x))


def message_name(kind: str, node: int) -> str:
    return f"{kind}_node{node}"


def dbc_text() -> str:
    nodes = " ".join(f"NODE_{k}" for k in range(NODES))
    lines = ['VERSION "snakesense 1"', "", "NS_ :", "", "BS_:", "", f"BU_: HOST {nodes}", ""]
    comments = []
    for kind, first_id, message_comment, signals in KINDS:
        for node in range(NODES):
            can_id, name = first_id + node, message_name(kind, node)
            lines.append(f"BO_ {can_id} {name}: 8 NODE_{node}")
            for k, (signal, scale_text, unit, comment) in enumerate(signals):
                scale = SCALES[scale_text]
                low, high = _number(-32768 * scale), _number(32767 * scale)
                lines.append(f' SG_ {signal} : {16 * k}|16@1- ({_number(scale)},0) [{low}|{high}] "{unit}" HOST')
                comments.append(f'CM_ SG_ {can_id} {signal} "{comment}, int16 LE, raw * {scale_text}";')
            if kind != "quaternion":
                lines.append(' SG_ counter : 48|8@1+ (1,0) [0|255] "" HOST')
                lines.append(' SG_ status : 56|8@1+ (1,0) [0|255] "" HOST')
                comments.append(f'CM_ SG_ {can_id} counter "{COUNTER_COMMENT}";')
                comments.append(f'CM_ SG_ {can_id} status "{STATUS_COMMENT}";')
            comments.append(f'CM_ BO_ {can_id} "{message_comment}, node {node}";')
            lines.append("")
    lines.append('CM_ "snakesense CAN protocol (docs/can.md): node k = 0..63 sends 0x100+k Euler, '
                 '0x140+k quaternion, 0x180+k angular rate, 0x1C0+k acceleration; default 1 Mbit/s";')
    lines += comments
    lines += ['BA_DEF_ "BusType" STRING ;', 'BA_DEF_ "Baudrate" INT 10000 1000000;',
              'BA_DEF_DEF_ "BusType" "CAN";', f'BA_DEF_DEF_ "Baudrate" {BITRATE};',
              'BA_ "BusType" "CAN";', f'BA_ "Baudrate" {BITRATE};', ""]
    return "\n".join(lines)


def main() -> int:
    target = Path(__file__).resolve().parents[1] / "src" / "snakesense" / "data" / "snakesense.dbc"
    target.write_text(dbc_text(), encoding="ascii", newline="\n")
    print(f"wrote {target}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
