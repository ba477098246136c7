"""A small XDF writer for the tests (the format's chunks: FileHeader, StreamHeader,
Samples, ClockOffset, StreamFooter; https://github.com/sccn/xdf/wiki/Specifications),
so that the importer's tests do not need LabRecorder.  Not shipped."""
from __future__ import annotations

import struct
from xml.sax.saxutils import escape


def _varlen(n: int) -> bytes:
    if n < 256:
        return b"\x01" + struct.pack("<B", n)
    if n < 2 ** 32:
        return b"\x04" + struct.pack("<I", n)
    return b"\x08" + struct.pack("<Q", n)


def _chunk(tag: int, content: bytes) -> bytes:
    body = struct.pack("<H", tag) + content
    return _varlen(len(body)) + body


def _header_xml(s: dict) -> bytes:
    desc = "".join(f"<{k}>{escape(v)}</{k}>" for k, v in s.get("desc", {}).items())
    chans = "".join(f"<channel><label>{escape(c)}</label></channel>" for c in s["labels"])
    xml = (f'<?xml version="1.0"?><info><name>{s["name"]}</name><type>{s["type"]}</type>'
           f'<channel_count>{len(s["labels"])}</channel_count><nominal_srate>{s.get("rate", 0)}</nominal_srate>'
           f'<channel_format>{s["format"]}</channel_format><source_id>{s["name"]}</source_id>'
           f'<created_at>0</created_at><desc>{desc}<channels>{chans}</channels></desc></info>')
    return xml.encode()


def _sample(fmt: str, ts: float, values) -> bytes:
    out = b"\x08" + struct.pack("<d", ts)
    if fmt == "string":
        for v in values:
            b = str(v).encode()
            out += _varlen(len(b)) + b
    else:
        out += struct.pack(f"<{len(values)}d", *[float(v) for v in values])
    return out


def write_xdf(path, streams: list[dict]) -> None:
    """``streams``: dicts with name, type, format ("double64" or "string"), labels,
    rate, desc ({tag: text}), samples [(timestamp, values)] and clock_offsets
    [(collection_time, offset)] (the offset that takes this stream's clock to the
    recorder's, as LSL's time_correction gives it)."""
    data = b"XDF:" + _chunk(1, b'<?xml version="1.0"?><info><version>1.0</version></info>')
    for sid, s in enumerate(streams, start=1):
        data += _chunk(2, struct.pack("<I", sid) + _header_xml(s))
    for sid, s in enumerate(streams, start=1):
        for k in range(0, len(s["samples"]), 50):
            part = s["samples"][k:k + 50]
            body = struct.pack("<I", sid) + _varlen(len(part)) + b"".join(_sample(s["format"], t, v) for t, v in part)
            data += _chunk(3, body)
        for when, offset in s.get("clock_offsets", []):
            data += _chunk(4, struct.pack("<I", sid) + struct.pack("<dd", when, offset))
    for sid, s in enumerate(streams, start=1):
        ts = [t for t, _ in s["samples"]] or [0.0]
        footer = (f'<?xml version="1.0"?><info><first_timestamp>{ts[0]}</first_timestamp><last_timestamp>{ts[-1]}'
                  f'</last_timestamp><sample_count>{len(s["samples"])}</sample_count></info>')
        data += _chunk(6, struct.pack("<I", sid) + footer.encode())
    with open(path, "wb") as f:
        f.write(data)
